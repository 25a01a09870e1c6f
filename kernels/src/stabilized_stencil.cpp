// The stabilized stencil kernels of stabilized_stencil.hpp on xsimd batches, in the register loops of
// the total Lagrangian stencil kernels (stencil_loops.hpp). The odd terms (differences of opposite
// cells times c_o or dX_o) run class by class with the nonzero components of the class fixed at
// compile time; the even ones (sums times e_o, nonzero in every component) over every tap. Each
// product of a pass has an accumulator per component pair, so that the chain of one tap's FMAs
// into one register is short; with 16 registers (AVX2) F pass 1 splits its two odd sums into two
// loops over the taps, with 32 (AVX-512) it keeps them in one.
#include "ulsph/kernels/stabilized_stencil.hpp"

#include "stencil_loops.hpp"

#include <vector>

namespace ulsph::kernels {

namespace {

using namespace stencil_loops;

/// e_o = wa_o (dX_o . h) dX_o + w_o h per tap (h = hc (1, ..., 1)), times `scale`, by component.
template <int D>
std::array<std::vector<double>, D> hessian_taps(const Stencil<D>& st, double hc, double scale) {
    std::array<std::vector<double>, D> e;
    const std::int64_t taps = st.taps();
    for (int c = 0; c < D; ++c) e[c].resize(static_cast<std::size_t>(taps));
    for (std::int64_t t = 0; t < taps; ++t) {
        double sum = 0.0;
        for (int a = 0; a < D; ++a) sum += st.dX[a][t];
        const double s = st.wa[t] * (hc * sum);
        for (int c = 0; c < D; ++c) e[c][static_cast<std::size_t>(t)] = scale * (s * st.dX[c][t] + st.w[t] * hc);
    }
    return e;
}

template <int D>
std::array<const double*, D> pointers(const std::array<std::vector<double>, D>& v) {
    std::array<const double*, D> p{};
    for (int c = 0; c < D; ++c) p[c] = v[c].data();
    return p;
}

template <std::size_t N, class... Arrays>
std::array<const double*, N> concat(const Arrays&... arrays) {
    std::array<const double*, N> out{};
    std::size_t k = 0;
    ((std::copy(arrays.begin(), arrays.end(), out.begin() + static_cast<std::ptrdiff_t>(k)), k += arrays.size()), ...);
    return out;
}

template <std::size_t N>
std::array<const double*, N> one(const double* p) {
    return {p};
}

/// acc[k][a][c] += (u_a(i+o) - u_a(i-o)) coef[k][c]_o over the taps of class Mask, c in the class.
template <int D, unsigned Mask, std::size_t K>
inline void odd_taps(const Stencil<D>& st, VecIn<D> ug, const std::array<std::array<const double*, D>, K>& coef,
                     std::int64_t g, const std::array<B (*)[D], K>& acc) {
    for (std::int64_t t = st.class_begin[Mask]; t < st.class_begin[Mask + 1]; ++t) {
        const std::int64_t d = st.delta[t];
        B diff[D];
        for (int a = 0; a < D; ++a) diff[a] = at(ug[a], g + d) - at(ug[a], g - d);
        for (std::size_t k = 0; k < K; ++k)
            for (int c = 0; c < D; ++c) {
                if (!((Mask >> c) & 1u)) continue;
                const B cc(coef[k][c][t]);
                for (int a = 0; a < D; ++a) acc[k][a][c] = xsimd::fma(diff[a], cc, acc[k][a][c]);
            }
    }
}

}  // namespace

template <int D>
void stabilized_stencil_increment(const Stencil<D>& st, VecIn<D> ug, VecIn<D> beta, MatIn<D> L, MatIn<D> Ah,
                                  VecIn<D> self, const double* V, double eta, double hc, ParticleRange r, MatOut<D> f0,
                                  MatOut<D> f0g, MatOut<D> F) {
    constexpr std::size_t nin = 2 * D + 2 * D * D + 1;
    const auto src = concat<nin>(beta, L, Ah, self, one<1>(V));
    constexpr int ib = 0, iL = D, iA = D + D * D, is = D + 2 * D * D, iV = 2 * D + 2 * D * D;
    const auto e = hessian_taps<D>(st, hc, 1.0);
    const std::array<const double*, D> ep = pointers<D>(e);
    const std::array<std::array<const double*, D>, 2> odd{st.c, st.dX};
    const std::int64_t taps = st.taps();
    for_registers<D>(st, r, src, [&](std::int64_t p, std::int64_t g, const Lanes<nin>& in, std::int64_t count, bool whole,
                                     B (&)[D][D]) {
        // odd[0]: sum_o u_(i+o) (x) c_o, odd[1]: sum_o u_(i+o) (x) dX_o; even: sum_o u_(i+o) (x) e_o.
        B acc[2][D][D], even[D][D];
        for (int a = 0; a < D; ++a)
            for (int c = 0; c < D; ++c) acc[0][a][c] = acc[1][a][c] = even[a][c] = B(0.0);
        for_each_class<D>([&](auto m) {
            constexpr unsigned Mask = decltype(m)::value;
            if constexpr (W >= 8) {
                odd_taps<D, Mask, 2>(st, ug, odd, g, {acc[0], acc[1]});
            } else {
                odd_taps<D, Mask, 1>(st, ug, {odd[0]}, g, {acc[0]});
                odd_taps<D, Mask, 1>(st, ug, {odd[1]}, g, {acc[1]});
            }
        });
        for (std::int64_t t = 0; t < taps; ++t) {
            const std::int64_t d = st.delta[t];
            B sum[D];
            for (int a = 0; a < D; ++a) sum[a] = at(ug[a], g + d) + at(ug[a], g - d);
            for (int c = 0; c < D; ++c) {
                const B ec(ep[c][t]);
                for (int a = 0; a < D; ++a) even[a][c] = xsimd::fma(sum[a], ec, even[a][c]);
            }
        }
        auto lane = [&](int k) { return B::load_unaligned(in.in[static_cast<std::size_t>(k)]); };
        B ui[D];
        for (int a = 0; a < D; ++a) ui[a] = at(ug[a], g);
        const B Vi = lane(iV), etab(eta);
        B outf0[D * D], outF[D * D];
        for (int a = 0; a < D; ++a) {
            // A = sum_o u_(i+o) (x) c_o - u_i (x) beta_i, then f0 = I + A L.
            B A[D];
            for (int k = 0; k < D; ++k) A[k] = xsimd::fnma(ui[a], lane(ib + k), acc[0][a][k]);
            for (int c = 0; c < D; ++c) {
                B v(a == c ? 1.0 : 0.0);
                for (int k = 0; k < D; ++k) v = xsimd::fma(A[k], lane(iL + D * k + c), v);
                // S1 = even + V (sum_o u (x) dX_o) Ah^T + u_i (x) Hself.
                B m = acc[1][a][0] * lane(iA + D * c);
                for (int k = 1; k < D; ++k) m = xsimd::fma(acc[1][a][k], lane(iA + D * c + k), m);
                const B s1 = xsimd::fma(Vi, m, xsimd::fma(ui[a], lane(is + c), even[a][c]));
                outf0[D * a + c] = v;
                outF[D * a + c] = xsimd::fma(etab, s1, v);
            }
        }
        std::array<double*, D * D> df0{}, dgrid{}, dF{};
        for (int k = 0; k < D * D; ++k) df0[k] = f0[k], dgrid[k] = f0g[k], dF[k] = F[k];
        store<D * D>(df0, p, count, whole, outf0);
        store<D * D>(dgrid, g, count, whole, outf0);
        store<D * D>(dF, p, count, whole, outF);
    });
}

template <int D>
void stabilized_stencil_gradient(const Stencil<D>& st, MatIn<D> f0g, VecIn<D> beta, VecIn<D> l, double eta,
                                 ParticleRange r, MatOut<D> F) {
    constexpr std::size_t nin = 2 * D + D * D;
    MatIn<D> Fin;
    for (int k = 0; k < D * D; ++k) Fin[k] = F[k];
    const auto src = concat<nin>(beta, l, Fin);
    for_registers<D>(st, r, src, [&](std::int64_t p, std::int64_t g, const Lanes<nin>& in, std::int64_t count, bool whole,
                                     B (&)[D][D]) {
        auto lane = [&](int k) { return B::load_unaligned(in.in[static_cast<std::size_t>(k)]); };
        B li[D];
        for (int c = 0; c < D; ++c) li[c] = lane(D + c);
        // acc = sum_o f0_(i+o) (c_o . l_i).
        B acc[D * D];
        for (int k = 0; k < D * D; ++k) acc[k] = B(0.0);
        for_each_class<D>([&](auto m) {
            constexpr unsigned Mask = decltype(m)::value;
            for (std::int64_t t = st.class_begin[Mask]; t < st.class_begin[Mask + 1]; ++t) {
                const std::int64_t d = st.delta[t];
                B s(0.0);
                bool first = true;
                for (int c = 0; c < D; ++c) {
                    if (!((Mask >> c) & 1u)) continue;
                    s = first ? B(st.c[c][t]) * li[c] : xsimd::fma(B(st.c[c][t]), li[c], s);
                    first = false;
                }
                for (int k = 0; k < D * D; ++k) acc[k] = xsimd::fma(at(f0g[k], g + d) - at(f0g[k], g - d), s, acc[k]);
            }
        });
        B bl = lane(0) * li[0];
        for (int c = 1; c < D; ++c) bl = xsimd::fma(lane(c), li[c], bl);
        const B etab(eta);
        B out[D * D];
        for (int k = 0; k < D * D; ++k) out[k] = xsimd::fnma(etab, xsimd::fnma(at(f0g[k], g), bl, acc[k]), lane(2 * D + k));
        std::array<double*, D * D> dF{};
        for (int k = 0; k < D * D; ++k) dF[k] = F[k];
        store<D * D>(dF, p, count, whole, out);
    }, false);
}

template <int D>
void stabilized_stencil_stress_factor(const Stencil<D>& st, MatIn<D> Pg, VecIn<D> lg, VecIn<D> beta, MatIn<D> L,
                                      MatIn<D> Ah, const double* V, double eta, ParticleRange r, MatOut<D> Lamg,
                                      MatOut<D> Gamg, MatOut<D> Lam, MatOut<D> Gam) {
    constexpr std::size_t nin = D + 2 * D * D + 1;
    const auto src = concat<nin>(beta, L, Ah, one<1>(V));
    constexpr int ib = 0, iL = D, iA = D + D * D, iV = D + 2 * D * D;
    const bool particles = Lam[0] != nullptr;
    for_registers<D>(st, r, src, [&](std::int64_t p, std::int64_t g, const Lanes<nin>& in, std::int64_t count, bool whole,
                                     B (&)[D][D]) {
        auto lane = [&](int k) { return B::load_unaligned(in.in[static_cast<std::size_t>(k)]); };
        // acc = sum_o (c_o . l_(i+o)) P_(i+o).
        B acc[D * D];
        for (int k = 0; k < D * D; ++k) acc[k] = B(0.0);
        for_each_class<D>([&](auto m) {
            constexpr unsigned Mask = decltype(m)::value;
            for (std::int64_t t = st.class_begin[Mask]; t < st.class_begin[Mask + 1]; ++t) {
                const std::int64_t d = st.delta[t];
                B sp(0.0), sm(0.0);
                bool first = true;
                for (int c = 0; c < D; ++c) {
                    if (!((Mask >> c) & 1u)) continue;
                    const B cc(st.c[c][t]);
                    sp = first ? cc * at(lg[c], g + d) : xsimd::fma(cc, at(lg[c], g + d), sp);
                    sm = first ? cc * at(lg[c], g - d) : xsimd::fma(cc, at(lg[c], g - d), sm);
                    first = false;
                }
                for (int k = 0; k < D * D; ++k)
                    acc[k] = xsimd::fnma(sm, at(Pg[k], g - d), xsimd::fma(sp, at(Pg[k], g + d), acc[k]));
            }
        });
        B Pi[D * D], bl = lane(ib) * at(lg[0], g);
        for (int k = 0; k < D * D; ++k) Pi[k] = at(Pg[k], g);
        for (int c = 1; c < D; ++c) bl = xsimd::fma(lane(ib + c), at(lg[c], g), bl);
        const B etab(eta), Vi = lane(iV);
        B lam[D * D], gam[D * D];
        for (int a = 0; a < D; ++a) {
            // M = P_i + eta (acc + (beta_i . l_i) P_i); Lambda' = M L, Gamma = V P_i Ah.
            B M[D];
            for (int k = 0; k < D; ++k) M[k] = xsimd::fma(etab, xsimd::fma(bl, Pi[D * a + k], acc[D * a + k]), Pi[D * a + k]);
            for (int c = 0; c < D; ++c) {
                B u = M[0] * lane(iL + c), v = Pi[D * a] * lane(iA + c);
                for (int k = 1; k < D; ++k) {
                    u = xsimd::fma(M[k], lane(iL + D * k + c), u);
                    v = xsimd::fma(Pi[D * a + k], lane(iA + D * k + c), v);
                }
                lam[D * a + c] = u;
                gam[D * a + c] = Vi * v;
            }
        }
        std::array<double*, D * D> lg_out{}, gg_out{}, lp{}, gp{};
        for (int k = 0; k < D * D; ++k) lg_out[k] = Lamg[k], gg_out[k] = Gamg[k], lp[k] = Lam[k], gp[k] = Gam[k];
        store<D * D>(lg_out, g, count, whole, lam);
        store<D * D>(gg_out, g, count, whole, gam);
        if (particles) {
            store<D * D>(lp, p, count, whole, lam);
            store<D * D>(gp, p, count, whole, gam);
        }
    });
}

template <int D>
void stabilized_stencil_force(const Stencil<D>& st, MatIn<D> Lamg, MatIn<D> Gamg, MatIn<D> Pg, VecIn<D> beta,
                              VecIn<D> self, const double* V, double eta, double hc, ParticleRange r, VecOut<D> f) {
    constexpr std::size_t nin = 2 * D + 1;
    const auto src = concat<nin>(beta, self, one<1>(V));
    // eta dX_o and -eta e_o per tap.
    std::array<std::vector<double>, D> edX;
    for (int c = 0; c < D; ++c) {
        edX[c].assign(st.dX[c], st.dX[c] + st.taps());
        for (double& v : edX[c]) v *= eta;
    }
    const auto e = hessian_taps<D>(st, hc, -eta);
    const auto edXp = pointers<D>(edX), ep = pointers<D>(e);
    // One sweep per row a of the factors: it reads 3 D grids (row a of Lambda', Gamma and P)
    // where all rows at once read 3 D^2, whose cells between the farthest taps do not stay in
    // the core's cache (measured: the force 1.7 times faster in 3-D). A row's operations are the
    // same, in the same order, as in one sweep.
    for (int a = 0; a < D; ++a) {
        for_registers<D>(st, r, src, [&](std::int64_t p, std::int64_t g, const Lanes<nin>& in, std::int64_t count,
                                         bool whole, B (&accs)[D][D]) {
            auto lane = [&](int k) { return B::load_unaligned(in.in[static_cast<std::size_t>(k)]); };
            B(&acc)[D] = accs[0];
            for_each_class<D>([&](auto m) {
                constexpr unsigned Mask = decltype(m)::value;
                for (std::int64_t t = st.class_begin[Mask]; t < st.class_begin[Mask + 1]; ++t) {
                    const std::int64_t d = st.delta[t];
                    for (int c = 0; c < D; ++c) {
                        const int k = D * a + c;
                        B v = xsimd::fma(at(Pg[k], g + d) + at(Pg[k], g - d), B(ep[c][t]), acc[c]);
                        if ((Mask >> c) & 1u) {
                            v = xsimd::fma(at(Lamg[k], g + d) - at(Lamg[k], g - d), B(st.c[c][t]), v);
                            v = xsimd::fma(at(Gamg[k], g + d) - at(Gamg[k], g - d), B(edXp[c][t]), v);
                        }
                        acc[c] = v;
                    }
                }
            });
            B sum = acc[0], plain = at(Lamg[D * a], g) * lane(0), stab = at(Pg[D * a], g) * lane(D);
            for (int c = 1; c < D; ++c) {
                sum = sum + acc[c];
                plain = xsimd::fma(at(Lamg[D * a + c], g), lane(c), plain);
                stab = xsimd::fma(at(Pg[D * a + c], g), lane(D + c), stab);
            }
            const B out[1] = {lane(2 * D) * xsimd::fnma(B(eta), stab, sum + plain)};
            store<1>(std::array<double*, 1>{f[a]}, p, count, whole, out);
        });
    }
}

#define ULSPH_INSTANTIATE(D)                                                                                          \
    template void stabilized_stencil_increment<D>(const Stencil<D>&, VecIn<D>, VecIn<D>, MatIn<D>, MatIn<D>, VecIn<D>, \
                                                  const double*, double, double, ParticleRange, MatOut<D>, MatOut<D>,  \
                                                  MatOut<D>);                                                         \
    template void stabilized_stencil_gradient<D>(const Stencil<D>&, MatIn<D>, VecIn<D>, VecIn<D>, double,             \
                                                 ParticleRange, MatOut<D>);                                           \
    template void stabilized_stencil_stress_factor<D>(const Stencil<D>&, MatIn<D>, VecIn<D>, VecIn<D>, MatIn<D>,      \
                                                      MatIn<D>, const double*, double, ParticleRange, MatOut<D>,      \
                                                      MatOut<D>, MatOut<D>, MatOut<D>);                               \
    template void stabilized_stencil_force<D>(const Stencil<D>&, MatIn<D>, MatIn<D>, MatIn<D>, VecIn<D>, VecIn<D>,    \
                                              const double*, double, double, ParticleRange, VecOut<D>);
ULSPH_INSTANTIATE(2)
ULSPH_INSTANTIATE(3)
#undef ULSPH_INSTANTIATE

}  // namespace ulsph::kernels
