// The lattice-stencil kernels of stencil.hpp on xsimd batches (8 lanes with AVX-512, 4 with AVX2).
// A range of particles is cut at the runs; a run of at least one register's width is covered by
// whole registers, the last one ending at the run's end (it overlaps the one before and writes
// the same bits again), so every load and store of particle data stays inside the run. A shorter
// run goes through a register-sized copy of its inputs and outputs. Each tap class is a loop of its
// own with its nonzero components fixed at compile time, so no FMA is spent on a zero of c_o.
#include "ulsph/kernels/stencil.hpp"

#include "stencil_loops.hpp"

#include <algorithm>
#include <cmath>
#include <utility>

namespace ulsph::kernels {

namespace {

using namespace stencil_loops;

/// acc[a][c] += (x_a(i+o) - x_a(i-o)) c_o[c] over the taps of class Mask.
template <int D, unsigned Mask>
inline void gradient_class(const Stencil<D>& st, VecIn<D> xg, std::int64_t g, B (&acc)[D][D]) {
    for (std::int64_t t = st.class_begin[Mask]; t < st.class_begin[Mask + 1]; ++t) {
        const std::int64_t d = st.delta[t];
        B diff[D];
        for (int a = 0; a < D; ++a) diff[a] = at(xg[a], g + d) - at(xg[a], g - d);
        for (int c = 0; c < D; ++c) {
            if (!((Mask >> c) & 1u)) continue;
            const B cc(st.c[c][t]);
            for (int a = 0; a < D; ++a) acc[a][c] = xsimd::fma(diff[a], cc, acc[a][c]);
        }
    }
}

/// acc[a][c] += (Lambda_ac(i+o) - Lambda_ac(i-o)) c_o[c] over the taps of class Mask.
template <int D, unsigned Mask>
inline void force_class(const Stencil<D>& st, MatIn<D> Lg, std::int64_t g, B (&acc)[D][D]) {
    for (std::int64_t t = st.class_begin[Mask]; t < st.class_begin[Mask + 1]; ++t) {
        const std::int64_t d = st.delta[t];
        for (int c = 0; c < D; ++c) {
            if (!((Mask >> c) & 1u)) continue;
            const B cc(st.c[c][t]);
            for (int a = 0; a < D; ++a)
                acc[a][c] = xsimd::fma(at(Lg[D * a + c], g + d) - at(Lg[D * a + c], g - d), cc, acc[a][c]);
        }
    }
}

template <int D, unsigned Mask>
struct GradientClass {
    static void run(const Stencil<D>& st, VecIn<D> xg, std::int64_t g, B (&acc)[D][D]) { gradient_class<D, Mask>(st, xg, g, acc); }
};
template <int D, unsigned Mask>
struct ForceClass {
    static void run(const Stencil<D>& st, MatIn<D> Lg, std::int64_t g, B (&acc)[D][D]) { force_class<D, Mask>(st, Lg, g, acc); }
};

}  // namespace

template <int D>
void stencil_pack(const Stencil<D>& st, const double* const* particles, const double* const* minus, int count,
                  ParticleRange r, double* const* grid) {
    for_run_parts(st.runs, st.run_count, r, [&](const StencilRun& run, std::int64_t b, std::int64_t e) {
        const std::int64_t cell = run.cell + (b - run.particle);
        for (int k = 0; k < count; ++k) {
            if (!minus) {
                std::copy(particles[k] + b, particles[k] + e, grid[k] + cell);
                continue;
            }
            const double* p = particles[k];
            const double* m = minus[k];
            double* g = grid[k] + cell - b;
            for (std::int64_t i = b; i < e; ++i) g[i] = p[i] - m[i];
        }
    });
}

template <int D>
void stencil_deformation_gradient(const Stencil<D>& st, VecIn<D> ug, VecIn<D> beta, MatIn<D> L, MatIn<D> Fr,
                                  ParticleRange r, MatOut<D> F) {
    constexpr std::size_t nin = D + D * D;
    std::array<const double*, nin> src{};
    for (int a = 0; a < D; ++a) src[a] = beta[a];
    for (int k = 0; k < D * D; ++k) src[D + k] = L[k];
    std::array<const double*, D * D> frs{};
    const bool updated = Fr[0] != nullptr;
    for (int k = 0; k < D * D; ++k) frs[k] = Fr[k];
    std::array<double*, D * D> dst{};
    for (int k = 0; k < D * D; ++k) dst[k] = F[k];
    for_registers<D>(st, r, src, [&](std::int64_t p, std::int64_t g, const Lanes<nin>& in, std::int64_t count, bool whole,
                                     B (&acc)[D][D]) {
            every_class<D, GradientClass>(st, ug, g, acc);
            // A = sum_o u_(i+o) (x) c_o - u_i (x) beta_i, then F = I + A L (times F^r).
            B A[D][D];
            for (int a = 0; a < D; ++a) {
                const B ui = at(ug[a], g);
                for (int c = 0; c < D; ++c) A[a][c] = xsimd::fnma(ui, B::load_unaligned(in.in[c]), acc[a][c]);
            }
            B out[D * D];
            for (int a = 0; a < D; ++a)
                for (int c = 0; c < D; ++c) {
                    B v(a == c ? 1.0 : 0.0);
                    for (int k = 0; k < D; ++k) v = xsimd::fma(A[a][k], B::load_unaligned(in.in[D + D * k + c]), v);
                    out[D * a + c] = v;
                }
            if (updated) {
                Lanes<D * D> fr;
                fr.gather(frs, p, count, whole);
                B f[D * D];
                for (int k = 0; k < D * D; ++k) f[k] = out[k];
                for (int a = 0; a < D; ++a)
                    for (int c = 0; c < D; ++c) {
                        B v = f[D * a] * B::load_unaligned(fr.in[c]);
                        for (int k = 1; k < D; ++k) v = xsimd::fma(f[D * a + k], B::load_unaligned(fr.in[D * k + c]), v);
                        out[D * a + c] = v;
                    }
            }
            store<D * D>(dst, p, count, whole, out);
    });
}

template <int D>
void stencil_internal_force(const Stencil<D>& st, MatIn<D> Lg, VecIn<D> beta, const double* V, ParticleRange r,
                            VecOut<D> f) {
    constexpr std::size_t nin = D + 1;
    std::array<const double*, nin> src{};
    for (int a = 0; a < D; ++a) src[a] = beta[a];
    src[D] = V;
    std::array<double*, D> dst{};
    for (int a = 0; a < D; ++a) dst[a] = f[a];
    for_registers<D>(st, r, src, [&](std::int64_t p, std::int64_t g, const Lanes<nin>& in, std::int64_t count, bool whole,
                                     B (&acc)[D][D]) {
            every_class<D, ForceClass>(st, Lg, g, acc);
            B out[D];
            const B Vi = B::load_unaligned(in.in[D]);
            for (int a = 0; a < D; ++a) {
                B sum = acc[a][0], self = at(Lg[D * a], g) * B::load_unaligned(in.in[0]);
                for (int c = 1; c < D; ++c) {
                    sum = sum + acc[a][c];
                    self = xsimd::fma(at(Lg[D * a + c], g), B::load_unaligned(in.in[c]), self);
                }
                out[a] = Vi * (sum + self);
            }
            store<D>(dst, p, count, whole, out);
    });
}

/// f(j, sign, t) for the lattice neighbours j of the particle at cell g: the tap t (sign +1: j at
/// k + o, dX_ij = dX_o) and its opposite (sign -1), both halves in tap order.
template <int D, class F>
void for_neighbours(const Stencil<D>& st, const std::int32_t* particle_of_cell, std::int64_t g, F&& f) {
    const std::int64_t taps = st.taps();
    for (int side = 0; side < 2; ++side)
        for (std::int64_t t = 0; t < taps; ++t) {
            const std::int32_t j = particle_of_cell[g + (side == 0 ? st.delta[t] : -st.delta[t])];
            if (j >= 0) f(j, side == 0 ? 1.0 : -1.0, t);
        }
}

template <int D>
void stencil_correction(const Stencil<D>& st, const std::int32_t* particle_of_cell, const CorrectionOptions& o,
                        ParticleRange r, const CorrectionOutputs<D>& out, std::int32_t* neighbours) {
    constexpr Sym<D> sym;
    for_run_parts(st.runs, st.run_count, r, [&](const StencilRun& run, std::int64_t b, std::int64_t e) {
        for (std::int64_t i = b; i < e; ++i) {
            CorrectionMoments<D> m;
            std::int32_t count = 0;
            for_neighbours<D>(st, particle_of_cell, run.cell + (i - run.particle), [&](std::int32_t, double sign, std::int64_t t) {
                ++count;
                double dX[D];
                for (int a = 0; a < D; ++a) dX[a] = sign * st.dX[a][t];
                for (int k = 0; k < Sym<D>::n2; ++k) {
                    const auto [pa, qa] = sym.two[static_cast<std::size_t>(k)];
                    const double dd = dX[pa] * dX[qa];
                    m.M2[static_cast<std::size_t>(k)] += st.w[t] * dd;
                    if (o.hessian) {
                        m.Mx[static_cast<std::size_t>(k)] += st.volume * dd;
                        m.S2[static_cast<std::size_t>(k)] += st.wa[t] * dd;
                    }
                }
                for (int a = 0; a < D; ++a) m.beta[static_cast<std::size_t>(a)] += st.w[t] * dX[a];
                m.sw += st.w[t];
                if (!o.hessian) return;
                for (int a = 0; a < D; ++a) m.m0[static_cast<std::size_t>(a)] += st.volume * dX[a];
                for (int k = 0; k < Sym<D>::n3; ++k) {
                    const auto [pa, qa, sa] = sym.three[static_cast<std::size_t>(k)];
                    m.S3[static_cast<std::size_t>(k)] += st.wa[t] * dX[pa] * dX[qa] * dX[sa];
                }
            });
            finish_correction<D>(m, st.volume, st.d2_zero, o, i, out);
            if (neighbours) neighbours[i] = count;
        }
    });
}

template <int D>
void stencil_mode_indicator(const Stencil<D>& st, const std::int32_t* particle_of_cell, const Kernel<D>& kernel,
                            VecIn<D> x, MatIn<D> F, ParticleRange r, double* e) {
    for_run_parts(st.runs, st.run_count, r, [&](const StencilRun& run, std::int64_t b, std::int64_t end) {
        for (std::int64_t i = b; i < end; ++i) {
            double num = 0.0, den = 0.0;
            for_neighbours<D>(st, particle_of_cell, run.cell + (i - run.particle), [&](std::int32_t j, double sign, std::int64_t t) {
                // X_j - X_i = -sign dX_o.
                const double W = kernel.value(st.r[t]);
                double err2 = 0.0;
                for (int a = 0; a < D; ++a) {
                    double v = x[a][j] - x[a][i];
                    for (int c = 0; c < D; ++c) v += F[D * a + c][i] * sign * st.dX[c][t];
                    err2 += v * v;
                }
                num += W * std::sqrt(err2);
                den += W * st.r[t];
            });
            e[i] = den > 0.0 ? num / den : 0.0;
        }
    });
}

namespace {

/// 1/r2 without a division (its throughput bounds the loop): the hardware's estimate where there is
/// one (AVX-512's 14 bits; elsewhere xsimd divides) refined by two Newton steps, e = 1 - r2 y,
/// y += y e, to the last bit or two of the quotient.
inline B inverse(const B& r2) {
    B y = xsimd::reciprocal(r2);
    for (int k = 0; k < 2; ++k) y = xsimd::fma(y, xsimd::fnma(r2, y, B(1.0)), y);
    return y;
}

/// acc[a] -= s_ij x_ij[a] over the lattice neighbours j = i + o and i - o of the taps of class
/// Mask (tap order, then the two sides), s_ij = c_o occ_j (gamma_ij . x_ij) / |x_ij|^2 and
/// gamma_ij = 1/2 (F_i + F_j) X_ij - x_ij, X_ij = X_j - X_i = o dx = -dX_o on the side i + o. With
/// T = 1/2 F_i dXo + 1/2 F_j dXo, dXo = o dx (1/2 F_i dXo once per tap), gamma = T - x_ij on the
/// side i + o and -(T + x_ij) on the side i - o, whose sign goes into the last FMA instead. The
/// first term of each sum is a product (an FMA onto zero would cost the same and add nothing).
template <int D, unsigned Mask>
inline void hourglass_class(const Stencil<D>& st, const double* c, const double* occ, VecIn<D> xg, MatIn<D> Fg,
                            std::int64_t g, const B (&xin)[D], const B (&Fin)[D * D], B (&accio)[D]) {
    // Local copies: the grids' loads could alias arrays the caller holds, which would keep them in
    // memory; the two sides add into sums of their own (two chains of FMAs instead of one).
    constexpr int first = Mask & 1u ? 0 : (Mask & 2u ? 1 : 2);  // the class's first nonzero component
    B xi[D], Fi[D * D], acc[2][D];
    for (int a = 0; a < D; ++a) xi[a] = xin[a], acc[0][a] = accio[a], acc[1][a] = B(0.0);
    for (int k = 0; k < D * D; ++k) Fi[k] = Fin[k];
    for (std::int64_t t = st.class_begin[Mask]; t < st.class_begin[Mask + 1]; ++t) {
        // 1/2 o dx (exact halving), its zero components skipped.
        double hX[D];
        for (int q = 0; q < D; ++q) hX[q] = -0.5 * st.dX[q][t];
        B FiX[D];
        for (int a = 0; a < D; ++a) {
            FiX[a] = Fi[D * a + first] * B(hX[first]);
            for (int q = first + 1; q < D; ++q)
                if ((Mask >> q) & 1u) FiX[a] = xsimd::fma(Fi[D * a + q], B(hX[q]), FiX[a]);
        }
        const B ct(c[t]);
        for (int side = 0; side < 2; ++side) {
            const std::int64_t j = g + (side == 0 ? st.delta[t] : -st.delta[t]);
            B dx[D];
            for (int a = 0; a < D; ++a) dx[a] = at(xg[a], j) - xi[a];
            B r2 = dx[0] * dx[0];
            for (int a = 1; a < D; ++a) r2 = xsimd::fma(dx[a], dx[a], r2);
            B gx;
            for (int a = 0; a < D; ++a) {
                B T = FiX[a];
                for (int q = 0; q < D; ++q)
                    if ((Mask >> q) & 1u) T = xsimd::fma(at(Fg[D * a + q], j), B(hX[q]), T);
                const B e = side == 0 ? T - dx[a] : T + dx[a];
                gx = a == 0 ? e * dx[a] : xsimd::fma(e, dx[a], gx);
            }
            // side 0: acc -= s dx with s = c occ gx / r2; side 1: gamma . x = -gx, so acc += ...
            const B s = xsimd::select(r2 > B(0.0), (ct * at(occ, j)) * gx * inverse(r2), B(0.0));
            for (int a = 0; a < D; ++a)
                acc[side][a] = side == 0 ? xsimd::fnma(s, dx[a], acc[side][a]) : xsimd::fma(s, dx[a], acc[side][a]);
        }
    }
    for (int a = 0; a < D; ++a) accio[a] = acc[0][a] + acc[1][a];
}

}  // namespace

template <int D>
void stencil_hourglass_force(const Stencil<D>& st, const double* occupied, const double* c, VecIn<D> xg, MatIn<D> Fg,
                             ParticleRange r, VecOut<D> f, VecOut<D> hg) {
    std::array<const double*, D> src{};
    std::array<double*, D> dst{};
    for (int a = 0; a < D; ++a) src[a] = f[a], dst[a] = f[a];
    const bool alone = hg[0] != nullptr;
    std::array<double*, D> hdst{};
    for (int a = 0; a < D; ++a) hdst[a] = hg[a];
    // f is updated in place: no register overlaps another (for_blocks without overlap).
    for_registers<D>(
        st, r, src,
        [&](std::int64_t p, std::int64_t g, const Lanes<D>& in, std::int64_t count, bool whole, B (&)[D][D]) {
            B xi[D], Fi[D * D], acc[D];
            for (int a = 0; a < D; ++a) xi[a] = at(xg[a], g), acc[a] = B(0.0);
            for (int k = 0; k < D * D; ++k) Fi[k] = at(Fg[k], g);
            for_each_class<D>([&](auto mask) {
                hourglass_class<D, decltype(mask)::value>(st, c, occupied, xg, Fg, g, xi, Fi, acc);
            });
            B out[D];
            for (int a = 0; a < D; ++a) out[a] = B::load_unaligned(in.in[a]) + acc[a];
            store<D>(dst, p, count, whole, out);
            if (alone) store<D>(hdst, p, count, whole, acc);
        },
        false);
}

template <int D>
void stencil_occupancy(const Stencil<D>& st, const std::int32_t* particle_of_cell, double* occupied) {
    for (std::int64_t g = 0; g < st.cells; ++g) occupied[g] = particle_of_cell[g] >= 0 ? 1.0 : 0.0;
}

#define ULSPH_INSTANTIATE(D)                                                                                          \
    template void stencil_pack<D>(const Stencil<D>&, const double* const*, const double* const*, int, ParticleRange,  \
                                  double* const*);                                                                   \
    template void stencil_deformation_gradient<D>(const Stencil<D>&, VecIn<D>, VecIn<D>, MatIn<D>, MatIn<D>,         \
                                                  ParticleRange, MatOut<D>);                                         \
    template void stencil_internal_force<D>(const Stencil<D>&, MatIn<D>, VecIn<D>, const double*, ParticleRange,     \
                                            VecOut<D>);                                                              \
    template void stencil_correction<D>(const Stencil<D>&, const std::int32_t*, const CorrectionOptions&,            \
                                        ParticleRange, const CorrectionOutputs<D>&, std::int32_t*);                  \
    template void stencil_mode_indicator<D>(const Stencil<D>&, const std::int32_t*, const Kernel<D>&, VecIn<D>,      \
                                            MatIn<D>, ParticleRange, double*); \
    template void stencil_hourglass_force<D>(const Stencil<D>&, const double*, const double*, VecIn<D>, MatIn<D>,   \
                                             ParticleRange, VecOut<D>, VecOut<D>);                                  \
    template void stencil_occupancy<D>(const Stencil<D>&, const std::int32_t*, double*);
ULSPH_INSTANTIATE(2)
ULSPH_INSTANTIATE(3)
#undef ULSPH_INSTANTIATE

}  // namespace ulsph::kernels
