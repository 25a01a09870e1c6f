// The total Lagrangian pair kernels of total_lagrangian.hpp, without hardware gathers. With AVX-512
// one gather record line is one register: the pair's differences come from one subtraction, the
// outer products from lane broadcasts (vpermpd) and FMAs in registers. With AVX2 and FMA
// (x86-64-v3) a record row is one 4-wide register and the neighbour's scalars come in as broadcast
// memory operands (on the AMD EPYC here about 1.2x slower for F than the AVX-512 form, the same
// for the force). Each particle's pairs are summed in `chains` interleaved chains (pair p in chain
// p mod chains) combined in a fixed order at the end, whatever the ranges. Without AVX2 the same
// sums run as a portable loop.
#include "ulsph/kernels/total_lagrangian.hpp"

#include "records.hpp"
#include "ulsph/kernels/material.hpp"

#include <cmath>

#if defined(__AVX512F__)
#define ULSPH_KERNELS_AVX512 1
#include <immintrin.h>
#elif defined(__AVX2__) && defined(__FMA__)
#define ULSPH_KERNELS_AVX2 1
#include <immintrin.h>
#endif

namespace ulsph::kernels {

namespace gradient_record {
template <int D>
void pack_reference(VecIn<D> X, ParticleRange r, double* rec) {
    detail::pack_zeroed<D>(X, stride, 4, r, rec);
}
template <int D>
void pack_positions(VecIn<D> x, ParticleRange r, double* rec) {
    for (std::int64_t i = r.begin; i < r.end; ++i)
        for (int a = 0; a < D; ++a) rec[stride * i + a] = x[a][i];
}
}  // namespace gradient_record

namespace force_record {
template <int D>
void pack_reference(VecIn<D> X, ParticleRange r, double* rec) {
    detail::pack_zeroed<D>(X, stride, 12, r, rec);
}
template <int D>
void pack_stress(MatIn<D> Lambda, ParticleRange r, double* rec) {
    for (std::int64_t i = r.begin; i < r.end; ++i)
        for (int a = 0; a < D; ++a)
            for (int c = 0; c < D; ++c) rec[stride * i + 4 * a + c] = Lambda[D * a + c][i];
}
}  // namespace force_record

namespace {

/// out = A L (times Fr if given) for particle i, A given as A[a][c].
template <int D>
void finish_gradient(const double (&A)[D][D], MatIn<D> L, MatIn<D> Fr, std::int64_t i, MatOut<D> F) {
    double f[D][D];
    for (int a = 0; a < D; ++a)
        for (int c = 0; c < D; ++c) {
            double v = 0.0;
            for (int k = 0; k < D; ++k) v += A[a][k] * L[D * k + c][i];
            f[a][c] = v;
        }
    for (int a = 0; a < D; ++a)
        for (int c = 0; c < D; ++c) {
            double v = f[a][c];
            if (Fr[0]) {
                v = 0.0;
                for (int k = 0; k < D; ++k) v += f[a][k] * Fr[D * k + c][i];
            }
            F[D * a + c][i] = v;
        }
}

#if ULSPH_KERNELS_AVX512 || ULSPH_KERNELS_AVX2
/// Independent accumulation chains per particle: enough to hide the FMA latency.
inline constexpr int chains = 2;
#endif
#if ULSPH_KERNELS_AVX512
inline __m512d lane(__m512d v, int k) { return _mm512_permutexvar_pd(_mm512_set1_epi64(k), v); }
#endif
#if ULSPH_KERNELS_AVX2
/// lanes 0 + 1 + 2 (+ 3), in that order.
inline double lane_sum(__m256d v) {
    alignas(32) double t[4];
    _mm256_store_pd(t, v);
    return ((t[0] + t[1]) + t[2]) + t[3];
}
#endif

}  // namespace

template <int D>
void deformation_gradient(PairLists pl, const double* w, const double* rec, MatIn<D> L, MatIn<D> Fr,
                          ParticleRange r, MatOut<D> F) {
    constexpr int S = gradient_record::stride;
    for (std::int64_t i = r.begin; i < r.end; ++i) {
        const std::int64_t b = pl.offsets[i], e = pl.offsets[i + 1];
        detail::prefetch_pairs(w, nullptr, pl.indices, b, e);
        double A[D][D];
#if ULSPH_KERNELS_AVX512
        // One record per register: d = [x_j - x_i, 0, X_j - X_i, 0], A[a][c] = -sum w d_a d_{4+c}.
        const __m512d Ri = _mm512_load_pd(rec + S * i);
        __m512d acc[chains][D];
        for (int u = 0; u < chains; ++u)
            for (int c = 0; c < D; ++c) acc[u][c] = _mm512_setzero_pd();
        auto pair = [&](std::int64_t q, __m512d* ac) {
            const __m512d d = _mm512_sub_pd(_mm512_load_pd(rec + S * std::int64_t(pl.indices[q])), Ri);
            const __m512d wd = _mm512_mul_pd(_mm512_set1_pd(w[q]), d);
            for (int c = 0; c < D; ++c) ac[c] = _mm512_fmadd_pd(wd, lane(d, 4 + c), ac[c]);
        };
        std::int64_t p = b;
        for (; p + chains <= e; p += chains)
            for (int u = 0; u < chains; ++u) pair(p + u, acc[u]);
        for (int u = 0; p < e; ++p, ++u) pair(p, acc[u]);
        for (int c = 0; c < D; ++c) {
            __m512d sum = acc[0][c];
            for (int u = 1; u < chains; ++u) sum = _mm512_add_pd(sum, acc[u][c]);
            alignas(64) double t[8];
            _mm512_store_pd(t, sum);
            for (int a = 0; a < D; ++a) A[a][c] = -t[a];
        }
#elif ULSPH_KERNELS_AVX2
        // A[a][:] = sum_j (x_j,a - x_i,a) w_ij (X_i - X_j): row a in the lanes of one register.
        const double* qi = rec + S * i;
        const __m256d Xi = _mm256_load_pd(qi + 4);
        __m256d xi[D], acc[chains][D];
        for (int a = 0; a < D; ++a) xi[a] = _mm256_set1_pd(qi[a]);
        for (int u = 0; u < chains; ++u)
            for (int a = 0; a < D; ++a) acc[u][a] = _mm256_setzero_pd();
        auto pair = [&](std::int64_t q, __m256d* ac) {
            const double* rj = rec + S * std::int64_t(pl.indices[q]);
            const __m256d wy = _mm256_mul_pd(_mm256_broadcast_sd(w + q), _mm256_sub_pd(Xi, _mm256_load_pd(rj + 4)));
            for (int a = 0; a < D; ++a)
                ac[a] = _mm256_fmadd_pd(_mm256_sub_pd(_mm256_broadcast_sd(rj + a), xi[a]), wy, ac[a]);
        };
        std::int64_t p = b;
        for (; p + chains <= e; p += chains)
            for (int u = 0; u < chains; ++u) pair(p + u, acc[u]);
        for (int u = 0; p < e; ++p, ++u) pair(p, acc[u]);
        for (int a = 0; a < D; ++a) {
            __m256d sum = acc[0][a];
            for (int u = 1; u < chains; ++u) sum = _mm256_add_pd(sum, acc[u][a]);
            alignas(32) double t[4];
            _mm256_store_pd(t, sum);
            for (int c = 0; c < D; ++c) A[a][c] = t[c];
        }
#else
        const double* qi = rec + S * i;
        for (int a = 0; a < D; ++a)
            for (int c = 0; c < D; ++c) A[a][c] = 0.0;
        for (std::int64_t p = b; p < e; ++p) {
            const double* q = rec + S * std::int64_t(pl.indices[p]);
            double dx[D], dX[D];
            for (int a = 0; a < D; ++a) {
                dx[a] = q[a] - qi[a];
                dX[a] = w[p] * (qi[4 + a] - q[4 + a]);
            }
            for (int a = 0; a < D; ++a)
                for (int c = 0; c < D; ++c) A[a][c] += dx[a] * dX[c];
        }
#endif
        finish_gradient<D>(A, L, Fr, i, F);
    }
}

template <int D, class Law>
std::int64_t stress(const Law& law, MatIn<D> F, MatIn<D> L, const ReferenceState<D>& ref, ParticleRange r,
                    MatOut<D> Lambda, MatOut<D> P, double* force_rec, StressRecord what) {
    using M = Mat<D>;
    auto get = [](MatIn<D> m, std::int64_t i) {
        M v;
        for (int a = 0; a < D; ++a)
            for (int c = 0; c < D; ++c) v(a, c) = m[D * a + c][i];
        return v;
    };
    auto put = [&](const M& lam, const M& p, std::int64_t i) {
        for (int a = 0; a < D; ++a)
            for (int c = 0; c < D; ++c) {
                Lambda[D * a + c][i] = lam(a, c);
                if (P[0]) P[D * a + c][i] = p(a, c);
                if (force_rec) force_rec[force_record::stride * i + 4 * a + c] = what == StressRecord::Piola ? p(a, c) : lam(a, c);
            }
    };
    std::int64_t first = -1;
    for (std::int64_t i = r.begin; i < r.end; ++i) {
        const M Fi = get(F, i);
        const double J = Fi.determinant();
        if (!(J > 0.0) || !std::isfinite(J) || !Fi.allFinite()) {
            if (first < 0) first = i;
            put(M::Zero(), M::Zero(), i);
            continue;
        }
        M Pi = law.template piola<D>(Fi, J, Fi.inverse());
        if (ref.Fr[0]) Pi = (Pi * get(ref.Fr, i).transpose() * (ref.V0[i] / ref.Vr[i])).eval();
        put(Pi * get(L, i), Pi, i);
    }
    return first;
}

template <int D>
void internal_force(PairLists pl, const double* w, const double* rec, VecIn<D> beta, const double* V,
                    ParticleRange r, VecOut<D> f) {
    constexpr int S = force_record::stride;
    for (std::int64_t i = r.begin; i < r.end; ++i) {
        const std::int64_t b = pl.offsets[i], e = pl.offsets[i + 1];
        detail::prefetch_pairs(w, nullptr, pl.indices, b, e);
        const double* qi = rec + S * i;
        double acc[D];
#if ULSPH_KERNELS_AVX512
        // Record lines [row 0, row 1] and [row 2, X_j]: v = [w dX, w dX] (lanes 4..4+D of the
        // second line's difference), row a of Lambda_j times it lane by lane.
        const __m512d Bi = _mm512_load_pd(qi + 8);
        const __m512i twice = _mm512_set_epi64(7, 6, 5, 4, 7, 6, 5, 4);
        __m512d a01[chains], a2[chains];
        for (int u = 0; u < chains; ++u) a01[u] = a2[u] = _mm512_setzero_pd();
        auto pair = [&](std::int64_t q, __m512d& x01, __m512d& x2) {
            const double* rj = rec + S * std::int64_t(pl.indices[q]);
            const __m512d Bj = _mm512_load_pd(rj + 8);
            const __m512d v = _mm512_mul_pd(_mm512_set1_pd(w[q]), _mm512_permutexvar_pd(twice, _mm512_sub_pd(Bi, Bj)));
            x01 = _mm512_fmadd_pd(_mm512_load_pd(rj), v, x01);
            if constexpr (D == 3) x2 = _mm512_fmadd_pd(Bj, v, x2);
        };
        std::int64_t p = b;
        for (; p + chains <= e; p += chains)
            for (int u = 0; u < chains; ++u) pair(p + u, a01[u], a2[u]);
        for (int u = 0; p < e; ++p, ++u) pair(p, a01[u], a2[u]);
        __m512d s01 = a01[0], s2 = a2[0];
        for (int u = 1; u < chains; ++u) s01 = _mm512_add_pd(s01, a01[u]), s2 = _mm512_add_pd(s2, a2[u]);
        alignas(64) double t01[8], t2[8];
        _mm512_store_pd(t01, s01);
        _mm512_store_pd(t2, s2);
        for (int a = 0; a < D; ++a) {
            const double* t = a < 2 ? t01 + 4 * a : t2;
            double v = t[0];
            for (int c = 1; c < D; ++c) v += t[c];
            acc[a] = v;
        }
#elif ULSPH_KERNELS_AVX2
        // Row a of Lambda_j times w_ij dX_ij, lane by lane; the lanes are summed per particle.
        const __m256d Xi = _mm256_load_pd(qi + 12);
        __m256d ac[chains][D];
        for (int u = 0; u < chains; ++u)
            for (int a = 0; a < D; ++a) ac[u][a] = _mm256_setzero_pd();
        auto pair = [&](std::int64_t q, __m256d* c) {
            const double* rj = rec + S * std::int64_t(pl.indices[q]);
            const __m256d wy = _mm256_mul_pd(_mm256_broadcast_sd(w + q), _mm256_sub_pd(Xi, _mm256_load_pd(rj + 12)));
            for (int a = 0; a < D; ++a) c[a] = _mm256_fmadd_pd(_mm256_load_pd(rj + 4 * a), wy, c[a]);
        };
        std::int64_t p = b;
        for (; p + chains <= e; p += chains)
            for (int u = 0; u < chains; ++u) pair(p + u, ac[u]);
        for (int u = 0; p < e; ++p, ++u) pair(p, ac[u]);
        for (int a = 0; a < D; ++a) {
            __m256d sum = ac[0][a];
            for (int u = 1; u < chains; ++u) sum = _mm256_add_pd(sum, ac[u][a]);
            acc[a] = lane_sum(sum);
        }
#else
        for (int a = 0; a < D; ++a) acc[a] = 0.0;
        for (std::int64_t p = b; p < e; ++p) {
            const double* q = rec + S * std::int64_t(pl.indices[p]);
            double dX[D];
            for (int c = 0; c < D; ++c) dX[c] = w[p] * (qi[12 + c] - q[12 + c]);
            for (int a = 0; a < D; ++a) {
                double t = q[4 * a] * dX[0];
                for (int c = 1; c < D; ++c) t += q[4 * a + c] * dX[c];
                acc[a] += t;
            }
        }
#endif
        for (int a = 0; a < D; ++a) {
            double self = 0.0;
            for (int c = 0; c < D; ++c) self += qi[4 * a + c] * beta[c][i];
            f[a][i] = V[i] * (acc[a] + self);
        }
    }
}

#define ULSPH_INSTANTIATE(D)                                                                                       \
    template void gradient_record::pack_reference<D>(VecIn<D>, ParticleRange, double*);                           \
    template void gradient_record::pack_positions<D>(VecIn<D>, ParticleRange, double*);                           \
    template void force_record::pack_reference<D>(VecIn<D>, ParticleRange, double*);                              \
    template void force_record::pack_stress<D>(MatIn<D>, ParticleRange, double*);                                 \
    template void deformation_gradient<D>(PairLists, const double*, const double*, MatIn<D>, MatIn<D>,            \
                                          ParticleRange, MatOut<D>);                                              \
    template std::int64_t stress<D, NearlyIncompressibleNeoHookean>(                                              \
        const NearlyIncompressibleNeoHookean&, MatIn<D>, MatIn<D>, const ReferenceState<D>&, ParticleRange,       \
        MatOut<D>, MatOut<D>, double*, StressRecord);                                                             \
    template std::int64_t stress<D, CompressibleNeoHookean>(const CompressibleNeoHookean&, MatIn<D>, MatIn<D>,    \
                                                            const ReferenceState<D>&, ParticleRange, MatOut<D>,   \
                                                            MatOut<D>, double*, StressRecord);                    \
    template void internal_force<D>(PairLists, const double*, const double*, VecIn<D>, const double*,             \
                                    ParticleRange, VecOut<D>);
ULSPH_INSTANTIATE(2)
ULSPH_INSTANTIATE(3)
#undef ULSPH_INSTANTIATE

}  // namespace ulsph::kernels
