// The stabilized pair kernels of stabilized.hpp without hardware gathers. With AVX-512 a record
// line is one register, as in total_lagrangian.cpp: a pair's differences come from one
// subtraction, its scalars (dX . h, dX . l) from in-register lane sums or lane broadcasts, its
// outer products and matrix-vector products from FMAs lane by lane; the parts linear in a
// per-particle matrix (Ah_i dX in F) are accumulated as moments and contracted once per particle.
// Each particle's pairs are summed in `chains` interleaved chains combined in a fixed order.
// With AVX2 and FMA (x86-64-v3) a record row is one 4-wide register and the pair's scalars are
// formed in scalar registers; otherwise the same sums run as a portable loop over the same records.
#include "ulsph/kernels/stabilized.hpp"

#include "records.hpp"

#if defined(__AVX512F__)
#define ULSPH_STAB_AVX512 1
#include <immintrin.h>
#elif defined(__AVX2__) && defined(__FMA__)
#define ULSPH_STAB_AVX2 1
#include <immintrin.h>
#endif

namespace ulsph::kernels {

namespace stabilized_gradient_record {
template <int D>
void pack_reference(VecIn<D> Xr, const double* Vr, ParticleRange r, double* rec) {
    detail::pack_zeroed<D>(Xr, stride, 4, r, rec);
    for (std::int64_t i = r.begin; i < r.end; ++i) rec[stride * i + 3] = Vr[i];
}
template <int D>
void pack_positions(VecIn<D> x, ParticleRange r, double* rec) {
    for (std::int64_t i = r.begin; i < r.end; ++i)
        for (int a = 0; a < D; ++a) rec[stride * i + a] = x[a][i];
}
template <int D>
void pack_increment(MatIn<D> f0, ParticleRange r, double* rec) {
    for (std::int64_t i = r.begin; i < r.end; ++i)
        for (int k = 0; k < D * D; ++k) rec[stride * i + (k < 8 ? 8 + k : 7)] = f0[k][i];
}
}  // namespace stabilized_gradient_record

namespace stabilized_stress_record {
template <int D>
void pack_reference(VecIn<D> Xr, VecIn<D> l, ParticleRange r, double* rec) {
    detail::pack_zeroed<D>(Xr, stride, 12, r, rec);
    for (std::int64_t i = r.begin; i < r.end; ++i)
        for (int a = 0; a < D; ++a) rec[stride * i + 4 * a + 3] = l[a][i];
}
template <int D>
void pack_stress(MatIn<D> P, ParticleRange r, double* rec) {
    for (std::int64_t i = r.begin; i < r.end; ++i)
        for (int a = 0; a < D; ++a)
            for (int c = 0; c < D; ++c) rec[stride * i + 4 * a + c] = P[D * a + c][i];
}
}  // namespace stabilized_stress_record

namespace stabilized_force_record {
template <int D>
void pack_reference(VecIn<D> Xr, ParticleRange r, double* rec) {
    detail::pack_zeroed<D>(Xr, stride, position, r, rec);
}
}  // namespace stabilized_force_record

namespace {

#if ULSPH_STAB_AVX512 || ULSPH_STAB_AVX2
inline constexpr int chains = 2;
/// Pairs [b, e) split into `chains` interleaved chains (pair p in chain (p - b) mod chains).
template <class Pair>
inline void over_pairs(std::int64_t b, std::int64_t e, Pair&& pair) {
    std::int64_t p = b;
    for (; p + chains <= e; p += chains)
        for (int u = 0; u < chains; ++u) pair(p + u, u);
    for (int u = 0; p < e; ++p, ++u) pair(p, u);
}
/// Sums the chains' accumulators acc[0..chains) of register type R with add, in chain order.
template <class R, class Add>
inline R chain_sum(const R* acc, Add&& add) {
    R s = acc[0];
    for (int u = 1; u < chains; ++u) s = add(s, acc[u]);
    return s;
}
#endif
#if ULSPH_STAB_AVX512
inline __m512d lane(__m512d v, int k) { return _mm512_permutexvar_pd(_mm512_set1_epi64(k), v); }
/// Lanes 4..7 copied to both halves.
inline __m512d upper_twice(__m512d v) { return _mm512_permutexvar_pd(_mm512_set_epi64(7, 6, 5, 4, 7, 6, 5, 4), v); }
/// Every lane of each 256-bit half holds (v0 + v1) + (v2 + v3) of that half.
inline __m512d half_sums(__m512d v) {
    const __m512d t = _mm512_add_pd(v, _mm512_permute_pd(v, 0x55));
    return _mm512_add_pd(t, _mm512_permutex_pd(t, 0x4E));
}
#endif

}  // namespace

template <int D>
void stabilized_gradient(PairLists pl, const double* w, const double* wa, const double* rec, VecIn<D> l, MatIn<D> Ah,
                         MatIn<D> Fr, double eta, double hc, ParticleRange r, MatOut<D> F) {
    constexpr int S = stabilized_gradient_record::stride;
    for (std::int64_t i = r.begin; i < r.end; ++i) {
        const std::int64_t b = pl.offsets[i], e = pl.offsets[i + 1];
        detail::prefetch_pairs(w, wa, pl.indices, b, e);
        const double* qi = rec + S * i;
        double f0i[D][D], acc[D][D];
        for (int a = 0; a < D; ++a)
            for (int c = 0; c < D; ++c) {
                const int k = D * a + c;
                f0i[a][c] = qi[k < 8 ? 8 + k : 7];
            }
#if ULSPH_STAB_AVX512
        // d = [x_j - x_i, *, x^r_j - x^r_i = -dX, f0 entry 8 difference], e = f0 entries 0..7
        // differences. Per pair: s1 = wa (dX . 1), s2 = -w (dX . l_i); u = [s1 dx | V_j dx]; for
        // each c, M_c += u (-dX_c): lanes 0..D give wa (dX.1) dx_a dX_c, lanes 4..4+D -V_j dx_a dX_c;
        // mw += w d (lanes 0..D: w dx); G += s2 (f0_j - f0_i).
        const __m512d Ri0 = _mm512_load_pd(qi), Ri1 = _mm512_load_pd(qi + 8);
        __m512d li[D];
        for (int a = 0; a < D; ++a) li[a] = _mm512_set1_pd(l[a][i]);
        __m512d M[chains][D], mw[chains], G01[chains], G2[chains];
        for (int u = 0; u < chains; ++u) {
            for (int c = 0; c < D; ++c) M[u][c] = _mm512_setzero_pd();
            mw[u] = G01[u] = G2[u] = _mm512_setzero_pd();
        }
        const __m512i low_twice = _mm512_set_epi64(3, 2, 1, 0, 3, 2, 1, 0);
        over_pairs(b, e, [&](std::int64_t q, int u) {
            const double* rj = rec + S * std::int64_t(pl.indices[q]);
            const __m512d Rj0 = _mm512_load_pd(rj);
            const __m512d d = _mm512_sub_pd(Rj0, Ri0);
            const __m512d df = _mm512_sub_pd(_mm512_load_pd(rj + 8), Ri1);
            __m512d bc[D];
            for (int c = 0; c < D; ++c) bc[c] = lane(d, 4 + c);
            __m512d negsum = bc[0], negdl = _mm512_mul_pd(li[0], bc[0]);
            for (int c = 1; c < D; ++c) {
                negsum = _mm512_add_pd(negsum, bc[c]);
                negdl = _mm512_fmadd_pd(li[c], bc[c], negdl);
            }
            const __m512d wq = _mm512_set1_pd(w[q]);
            const __m512d s1 = _mm512_mul_pd(_mm512_set1_pd(wa[q]), negsum);
            const __m512d s2 = _mm512_mul_pd(wq, negdl);
            const __m512d coef = _mm512_mask_blend_pd(0xF0, s1, lane(Rj0, 3));
            const __m512d uu = _mm512_mul_pd(coef, _mm512_permutexvar_pd(low_twice, d));
            for (int c = 0; c < D; ++c) M[u][c] = _mm512_fmadd_pd(uu, bc[c], M[u][c]);
            mw[u] = _mm512_fmadd_pd(wq, d, mw[u]);
            G01[u] = _mm512_fmadd_pd(s2, df, G01[u]);
            if constexpr (D == 3) G2[u] = _mm512_fmadd_pd(s2, d, G2[u]);
        });
        alignas(64) double tM[D][8], tw[8], tG[16];
        for (int c = 0; c < D; ++c) {
            __m512d s = M[0][c];
            for (int u = 1; u < chains; ++u) s = _mm512_add_pd(s, M[u][c]);
            _mm512_store_pd(tM[c], s);
        }
        {
            __m512d s = mw[0], g01 = G01[0], g2 = G2[0];
            for (int u = 1; u < chains; ++u)
                s = _mm512_add_pd(s, mw[u]), g01 = _mm512_add_pd(g01, G01[u]), g2 = _mm512_add_pd(g2, G2[u]);
            _mm512_store_pd(tw, s);
            _mm512_store_pd(tG, g01);
            _mm512_store_pd(tG + 8, g2);
        }
        for (int a = 0; a < D; ++a)
            for (int c = 0; c < D; ++c) {
                double v = 0.0;
                for (int k = 0; k < D; ++k) v -= Ah[D * c + k][i] * tM[k][4 + a];  // sum_j V_j dx_a (Ah_i dX)_c
                const int k = D * a + c;
                acc[a][c] = hc * (tM[c][a] + tw[a]) + v + (k < 8 ? tG[k] : tG[8 + 7]);
            }
#elif ULSPH_STAB_AVX2
        // Rows of 4 lanes: dXv = [dX, f0_8,i - f0_8,j], dxv = [dx, *]; per pair the scalars
        // s1 = wa (dX . 1), s2 = w (dX . l_i), then row a of M += (s1 dX) dx_a, of MV += (V_j dX) dx_a,
        // G += s2 (f0_i - f0_j) over the f0 lanes.
        const __m256d Xi = _mm256_load_pd(qi + 4), xi4 = _mm256_load_pd(qi);
        const __m256d fi0 = _mm256_load_pd(qi + 8), fi1 = _mm256_load_pd(qi + 12);
        __m256d xi[D];
        double li[D];
        for (int a = 0; a < D; ++a) xi[a] = _mm256_set1_pd(qi[a]), li[a] = l[a][i];
        __m256d M[chains][D], MV[chains][D], mw[chains], G0[chains], G1[chains], G8[chains];
        for (int u = 0; u < chains; ++u) {
            for (int a = 0; a < D; ++a) M[u][a] = MV[u][a] = _mm256_setzero_pd();
            mw[u] = G0[u] = G1[u] = G8[u] = _mm256_setzero_pd();
        }
        over_pairs(b, e, [&](std::int64_t q, int u) {
            const double* rj = rec + S * std::int64_t(pl.indices[q]);
            double sumdX = 0.0, dXl = 0.0;
            for (int c = 0; c < D; ++c) {
                const double d = qi[4 + c] - rj[4 + c];
                sumdX += d;
                dXl += d * li[c];
            }
            const __m256d dXv = _mm256_sub_pd(Xi, _mm256_load_pd(rj + 4));
            const __m256d s2 = _mm256_set1_pd(w[q] * dXl);
            const __m256d us = _mm256_mul_pd(_mm256_set1_pd(wa[q] * sumdX), dXv);
            const __m256d uV = _mm256_mul_pd(_mm256_broadcast_sd(rj + 3), dXv);
            for (int a = 0; a < D; ++a) {
                const __m256d dxa = _mm256_sub_pd(_mm256_broadcast_sd(rj + a), xi[a]);
                M[u][a] = _mm256_fmadd_pd(dxa, us, M[u][a]);
                MV[u][a] = _mm256_fmadd_pd(dxa, uV, MV[u][a]);
            }
            mw[u] = _mm256_fmadd_pd(_mm256_broadcast_sd(w + q), _mm256_sub_pd(_mm256_load_pd(rj), xi4), mw[u]);
            G0[u] = _mm256_fmadd_pd(s2, _mm256_sub_pd(fi0, _mm256_load_pd(rj + 8)), G0[u]);
            if constexpr (D == 3) {
                G1[u] = _mm256_fmadd_pd(s2, _mm256_sub_pd(fi1, _mm256_load_pd(rj + 12)), G1[u]);
                G8[u] = _mm256_fmadd_pd(s2, dXv, G8[u]);
            }
        });
        const auto add = [](__m256d x, __m256d y) { return _mm256_add_pd(x, y); };
        alignas(32) double tM[D][4], tV[D][4], tw[4], tG[12];
        for (int a = 0; a < D; ++a) {
            __m256d m = M[0][a], v = MV[0][a];
            for (int u = 1; u < chains; ++u) m = _mm256_add_pd(m, M[u][a]), v = _mm256_add_pd(v, MV[u][a]);
            _mm256_store_pd(tM[a], m);
            _mm256_store_pd(tV[a], v);
        }
        _mm256_store_pd(tw, chain_sum(mw, add));
        _mm256_store_pd(tG, chain_sum(G0, add));
        _mm256_store_pd(tG + 4, chain_sum(G1, add));
        _mm256_store_pd(tG + 8, chain_sum(G8, add));
        for (int a = 0; a < D; ++a)
            for (int c = 0; c < D; ++c) {
                double v = 0.0;
                for (int k = 0; k < D; ++k) v += Ah[D * c + k][i] * tV[a][k];
                const int k = D * a + c;
                acc[a][c] = hc * (tM[a][c] + tw[a]) + v + (k < 8 ? tG[k] : tG[8 + 3]);
            }
#else
        double M[D][D] = {}, MV[D][D] = {}, mw[D] = {}, G[D][D] = {};
        for (std::int64_t p = b; p < e; ++p) {
            const double* qj = rec + S * std::int64_t(pl.indices[p]);
            double dX[D], dx[D], sumdX = 0.0, dXl = 0.0;
            for (int a = 0; a < D; ++a) {
                dX[a] = qi[4 + a] - qj[4 + a];
                dx[a] = qj[a] - qi[a];
                sumdX += dX[a];
                dXl += dX[a] * l[a][i];
            }
            const double s1 = wa[p] * sumdX, s2 = w[p] * dXl, Vj = qj[3];
            for (int a = 0; a < D; ++a) {
                mw[a] += w[p] * dx[a];
                for (int c = 0; c < D; ++c) {
                    const int k = D * a + c;
                    M[a][c] += s1 * dx[a] * dX[c];
                    MV[a][c] += Vj * dx[a] * dX[c];
                    G[a][c] -= s2 * (qj[k < 8 ? 8 + k : 7] - f0i[a][c]);
                }
            }
        }
        for (int a = 0; a < D; ++a)
            for (int c = 0; c < D; ++c) {
                double v = 0.0;
                for (int k = 0; k < D; ++k) v += Ah[D * c + k][i] * MV[a][k];
                acc[a][c] = hc * (M[a][c] + mw[a]) + v + G[a][c];
            }
#endif
        double fi[D][D];
        for (int a = 0; a < D; ++a)
            for (int c = 0; c < D; ++c) fi[a][c] = f0i[a][c] + eta * acc[a][c];
        for (int a = 0; a < D; ++a)
            for (int c = 0; c < D; ++c) {
                double v = 0.0;
                for (int k = 0; k < D; ++k) v += fi[a][k] * Fr[D * k + c][i];
                F[D * a + c][i] = v;
            }
    }
}

template <int D>
void stabilized_stress_factor(PairLists pl, const double* w, const double* rec, VecIn<D> beta, MatIn<D> L,
                              MatIn<D> Ah, const double* V, double eta, ParticleRange r, double* out) {
    constexpr int S = stabilized_stress_record::stride;
    namespace fr = stabilized_force_record;
    for (std::int64_t i = r.begin; i < r.end; ++i) {
        const std::int64_t b = pl.offsets[i], e = pl.offsets[i + 1];
        detail::prefetch_pairs(w, nullptr, pl.indices, b, e);
        const double* qi = rec + S * i;
        double Q[D][D];  // sum_j w_ij (dX_ij . l_j) P_j
#if ULSPH_STAB_AVX512
        // Lines [P row 0, l_0 | P row 1, l_1] and [P row 2, l_2 | x^r, 0]: dX from the second
        // line's difference, l_j gathered from lanes 3, 7, 11 of the record, their dot product as
        // a lane sum in every lane, then c P_j lane by lane.
        const __m512d Ri1 = _mm512_load_pd(qi + 8);
        const __m512i l_lanes = _mm512_set_epi64(15, 11, 7, 3, 15, 11, 7, 3);
        __m512d q01[chains], q2[chains];
        for (int u = 0; u < chains; ++u) q01[u] = q2[u] = _mm512_setzero_pd();
        over_pairs(b, e, [&](std::int64_t q, int u) {
            const double* rj = rec + S * std::int64_t(pl.indices[q]);
            const __m512d Rj0 = _mm512_load_pd(rj), Rj1 = _mm512_load_pd(rj + 8);
            const __m512d dX = upper_twice(_mm512_sub_pd(Ri1, Rj1));
            const __m512d lj = _mm512_permutex2var_pd(Rj0, l_lanes, Rj1);
            const __m512d c = _mm512_mul_pd(_mm512_set1_pd(w[q]), half_sums(_mm512_mul_pd(dX, lj)));
            q01[u] = _mm512_fmadd_pd(c, Rj0, q01[u]);
            if constexpr (D == 3) q2[u] = _mm512_fmadd_pd(c, Rj1, q2[u]);
        });
        __m512d s01 = q01[0], s2 = q2[0];
        for (int u = 1; u < chains; ++u) s01 = _mm512_add_pd(s01, q01[u]), s2 = _mm512_add_pd(s2, q2[u]);
        alignas(64) double t[16];
        _mm512_store_pd(t, s01);
        _mm512_store_pd(t + 8, s2);
        for (int a = 0; a < D; ++a)
            for (int c = 0; c < D; ++c) Q[a][c] = t[4 * a + c];
#elif ULSPH_STAB_AVX2
        // c = w (dX . l_j) as a scalar, then row a of Q += c P_j row a (4 lanes, lane 3 unused).
        __m256d qa[chains][D];
        for (int u = 0; u < chains; ++u)
            for (int a = 0; a < D; ++a) qa[u][a] = _mm256_setzero_pd();
        over_pairs(b, e, [&](std::int64_t q, int u) {
            const double* rj = rec + S * std::int64_t(pl.indices[q]);
            double t = 0.0;
            for (int a = 0; a < D; ++a) t += (qi[12 + a] - rj[12 + a]) * rj[4 * a + 3];
            const __m256d c = _mm256_set1_pd(w[q] * t);
            for (int a = 0; a < D; ++a) qa[u][a] = _mm256_fmadd_pd(c, _mm256_load_pd(rj + 4 * a), qa[u][a]);
        });
        for (int a = 0; a < D; ++a) {
            __m256d sum = qa[0][a];
            for (int u = 1; u < chains; ++u) sum = _mm256_add_pd(sum, qa[u][a]);
            alignas(32) double t[4];
            _mm256_store_pd(t, sum);
            for (int c = 0; c < D; ++c) Q[a][c] = t[c];
        }
#else
        for (int a = 0; a < D; ++a)
            for (int c = 0; c < D; ++c) Q[a][c] = 0.0;
        for (std::int64_t p = b; p < e; ++p) {
            const double* qj = rec + S * std::int64_t(pl.indices[p]);
            double t = 0.0;
            for (int a = 0; a < D; ++a) t += (qi[12 + a] - qj[12 + a]) * qj[4 * a + 3];
            const double c = w[p] * t;
            for (int a = 0; a < D; ++a)
                for (int k = 0; k < D; ++k) Q[a][k] += c * qj[4 * a + k];
        }
#endif
        double bl = 0.0;
        for (int a = 0; a < D; ++a) bl += beta[a][i] * qi[4 * a + 3];
        double* o = out + fr::stride * i;
        for (int a = 0; a < 3; ++a)
            for (int c = 0; c < 4; ++c) {
                o[fr::a_row + 4 * a + c] = 0.0;
                o[fr::gamma_row + 4 * a + c] = 0.0;
                o[fr::piola_row + 4 * a + c] = 0.0;
            }
        for (int a = 0; a < D; ++a) {
            double rowsum = 0.0;
            for (int c = 0; c < D; ++c) {
                double lam = 0.0, gam = 0.0;
                for (int k = 0; k < D; ++k) {
                    const double Pak = qi[4 * a + k];
                    lam += (Pak + eta * (Q[a][k] + bl * Pak)) * L[D * k + c][i];
                    gam += Pak * Ah[D * k + c][i];
                }
                o[fr::a_row + 4 * a + c] = lam;
                o[fr::gamma_row + 4 * a + c] = V[i] * gam;
                o[fr::piola_row + 4 * a + c] = qi[4 * a + c];
                rowsum += qi[4 * a + c];
            }
            o[fr::a_row + 4 * a + 3] = rowsum;
        }
    }
}

namespace {
/// The force's second pass after its vector sums: lanes 0..D of row a of A (plain), G and P
/// summed in lane order, and lane 3 of A (rsum). Shared by the AVX-512 and AVX2 forms.
template <int D>
[[maybe_unused]] inline void sum_force_rows(const double* ta, const double* tg, const double* tp, int a, double* plain, double* rsum,
                           double* gd, double* pd) {
    double x = ta[0], y = tg[0], z = tp[0];
    for (int c = 1; c < D; ++c) x += ta[c], y += tg[c], z += tp[c];
    plain[a] = x;
    rsum[a] = ta[3];
    gd[a] = y;
    pd[a] = z;
}
}  // namespace

template <int D>
void stabilized_force(PairLists pl, const double* w, const double* wa, const double* rec, VecIn<D> beta,
                      VecIn<D> self, const double* V, double eta, double hc, ParticleRange r, VecOut<D> f) {
    constexpr int S = stabilized_force_record::stride;
    namespace fr = stabilized_force_record;
    for (std::int64_t i = r.begin; i < r.end; ++i) {
        const std::int64_t b = pl.offsets[i], e = pl.offsets[i + 1];
        detail::prefetch_pairs(w, wa, pl.indices, b, e);
        const double* qi = rec + S * i;
        // Per row a: plain = sum_j w Lambda'_j dX, rsum = sum_j w (P_j 1), pd = sum_j wa (dX.1) P_j dX,
        // gd = sum_j Gamma_j dX.
        double plain[D], rsum[D], pd[D], gd[D];
#if ULSPH_STAB_AVX512
        // Lines: [A0 | A1], [A2 | x^r], [G0 | G1], [G2 | P0], [P1 | P2] (rows of 4 lanes). With
        // v = [dX, 0 | dX, 0], v1 = v with lanes 3 and 7 set to 1 (A's row-sum lane), s = wa (dX.1):
        // A += (w v1) A_j, G += v G_j, P += (s v) P_j lane by lane; rows are summed per particle.
        const __m512d Ri1 = _mm512_load_pd(qi + 8);
        const __m512d ones = _mm512_set1_pd(1.0);
        __m512d a01[chains], a2[chains], g01[chains], gp[chains], p12[chains];
        for (int u = 0; u < chains; ++u) a01[u] = a2[u] = g01[u] = gp[u] = p12[u] = _mm512_setzero_pd();
        over_pairs(b, e, [&](std::int64_t q, int u) {
            const double* rj = rec + S * std::int64_t(pl.indices[q]);
            const __m512d Rj1 = _mm512_load_pd(rj + 8);
            const __m512d v = upper_twice(_mm512_sub_pd(Ri1, Rj1));
            const __m512d wv1 = _mm512_mul_pd(_mm512_set1_pd(w[q]), _mm512_mask_blend_pd(0x88, v, ones));
            const __m512d sv = _mm512_mul_pd(_mm512_mul_pd(_mm512_set1_pd(wa[q]), half_sums(v)), v);
            a01[u] = _mm512_fmadd_pd(_mm512_load_pd(rj), wv1, a01[u]);
            a2[u] = _mm512_fmadd_pd(Rj1, wv1, a2[u]);
            g01[u] = _mm512_fmadd_pd(_mm512_load_pd(rj + 16), v, g01[u]);
            gp[u] = _mm512_fmadd_pd(_mm512_load_pd(rj + 24), _mm512_mask_blend_pd(0xF0, v, sv), gp[u]);
            p12[u] = _mm512_fmadd_pd(_mm512_load_pd(rj + 32), sv, p12[u]);
        });
        __m512d s[5] = {a01[0], a2[0], g01[0], gp[0], p12[0]};
        for (int u = 1; u < chains; ++u) {
            s[0] = _mm512_add_pd(s[0], a01[u]);
            s[1] = _mm512_add_pd(s[1], a2[u]);
            s[2] = _mm512_add_pd(s[2], g01[u]);
            s[3] = _mm512_add_pd(s[3], gp[u]);
            s[4] = _mm512_add_pd(s[4], p12[u]);
        }
        alignas(64) double t[40];
        for (int k = 0; k < 5; ++k) _mm512_store_pd(t + 8 * k, s[k]);
        for (int a = 0; a < D; ++a)
            sum_force_rows<D>(t + fr::a_row + 4 * a, t + fr::gamma_row + 4 * a, t + fr::piola_row + 4 * a, a,
                              plain, rsum, gd, pd);
#elif ULSPH_STAB_AVX2
        // Rows of 4 lanes: v = [dX, 0], v1 = [dX, 1]; row a of A += (w v1) A_j, of G += v Gamma_j,
        // of P += (s v) P_j, s = wa (dX . 1); rows are summed per particle.
        const __m256d Xi = _mm256_load_pd(qi + fr::position);
        const __m256d one3 = _mm256_set_pd(1.0, 0.0, 0.0, 0.0);
        __m256d ra[chains][D], rg[chains][D], rp[chains][D];
        for (int u = 0; u < chains; ++u)
            for (int a = 0; a < D; ++a) ra[u][a] = rg[u][a] = rp[u][a] = _mm256_setzero_pd();
        over_pairs(b, e, [&](std::int64_t q, int u) {
            const double* rj = rec + S * std::int64_t(pl.indices[q]);
            double sumdX = 0.0;
            for (int c = 0; c < D; ++c) sumdX += qi[fr::position + c] - rj[fr::position + c];
            const __m256d v = _mm256_sub_pd(Xi, _mm256_load_pd(rj + fr::position));
            const __m256d wv1 = _mm256_mul_pd(_mm256_broadcast_sd(w + q), _mm256_add_pd(v, one3));
            const __m256d sv = _mm256_mul_pd(_mm256_set1_pd(wa[q] * sumdX), v);
            for (int a = 0; a < D; ++a) {
                ra[u][a] = _mm256_fmadd_pd(_mm256_load_pd(rj + fr::a_row + 4 * a), wv1, ra[u][a]);
                rg[u][a] = _mm256_fmadd_pd(_mm256_load_pd(rj + fr::gamma_row + 4 * a), v, rg[u][a]);
                rp[u][a] = _mm256_fmadd_pd(_mm256_load_pd(rj + fr::piola_row + 4 * a), sv, rp[u][a]);
            }
        });
        for (int a = 0; a < D; ++a) {
            __m256d sa = ra[0][a], sg = rg[0][a], sp = rp[0][a];
            for (int u = 1; u < chains; ++u)
                sa = _mm256_add_pd(sa, ra[u][a]), sg = _mm256_add_pd(sg, rg[u][a]), sp = _mm256_add_pd(sp, rp[u][a]);
            alignas(32) double ta[4], tg[4], tp[4];
            _mm256_store_pd(ta, sa);
            _mm256_store_pd(tg, sg);
            _mm256_store_pd(tp, sp);
            sum_force_rows<D>(ta, tg, tp, a, plain, rsum, gd, pd);
        }
#else
        for (int a = 0; a < D; ++a) plain[a] = rsum[a] = pd[a] = gd[a] = 0.0;
        for (std::int64_t p = b; p < e; ++p) {
            const double* qj = rec + S * std::int64_t(pl.indices[p]);
            double dX[D], sumdX = 0.0;
            for (int a = 0; a < D; ++a) {
                dX[a] = qi[fr::position + a] - qj[fr::position + a];
                sumdX += dX[a];
            }
            const double s = wa[p] * sumdX;
            for (int a = 0; a < D; ++a) {
                double x = 0.0, y = 0.0, z = 0.0;
                for (int c = 0; c < D; ++c) {
                    x += qj[fr::a_row + 4 * a + c] * dX[c];
                    y += qj[fr::gamma_row + 4 * a + c] * dX[c];
                    z += qj[fr::piola_row + 4 * a + c] * dX[c];
                }
                plain[a] += w[p] * x;
                rsum[a] += w[p] * qj[fr::a_row + 4 * a + 3];
                gd[a] += y;
                pd[a] += s * z;
            }
        }
#endif
        for (int a = 0; a < D; ++a) {
            double u = 0.0, v = 0.0;
            for (int c = 0; c < D; ++c) {
                u += qi[fr::a_row + 4 * a + c] * beta[c][i];
                v += qi[fr::piola_row + 4 * a + c] * self[c][i];
            }
            const double stab = v + hc * (pd[a] + rsum[a]) - gd[a];
            f[a][i] = V[i] * (u + plain[a] - eta * stab);
        }
    }
}

#define ULSPH_INSTANTIATE(D)                                                                                       \
    template void stabilized_gradient_record::pack_reference<D>(VecIn<D>, const double*, ParticleRange, double*); \
    template void stabilized_gradient_record::pack_positions<D>(VecIn<D>, ParticleRange, double*);                \
    template void stabilized_gradient_record::pack_increment<D>(MatIn<D>, ParticleRange, double*);                \
    template void stabilized_stress_record::pack_reference<D>(VecIn<D>, VecIn<D>, ParticleRange, double*);        \
    template void stabilized_stress_record::pack_stress<D>(MatIn<D>, ParticleRange, double*);                     \
    template void stabilized_force_record::pack_reference<D>(VecIn<D>, ParticleRange, double*);                   \
    template void stabilized_gradient<D>(PairLists, const double*, const double*, const double*, VecIn<D>,        \
                                         MatIn<D>, MatIn<D>, double, double, ParticleRange, MatOut<D>);           \
    template void stabilized_stress_factor<D>(PairLists, const double*, const double*, VecIn<D>, MatIn<D>,        \
                                              MatIn<D>, const double*, double, ParticleRange, double*);           \
    template void stabilized_force<D>(PairLists, const double*, const double*, const double*, VecIn<D>,           \
                                      VecIn<D>, const double*, double, double, ParticleRange, VecOut<D>);
ULSPH_INSTANTIATE(2)
ULSPH_INSTANTIATE(3)
#undef ULSPH_INSTANTIATE

}  // namespace ulsph::kernels
