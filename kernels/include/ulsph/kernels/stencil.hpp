/// The total Lagrangian pair kernels of total_lagrangian.hpp as stencils over the offsets of a
/// lattice (METHOD.md section 4; ARCHITECTURE.md, "Lattice stencils"). On a body whose reference
/// configuration is a lattice of spacing dx with equal volumes V, the pair weight depends on the
/// lattice offset o = k_j - k_i alone: w_o = V W'(|o| dx)/(|o| dx), dX_o = X_i - X_j = -o dx, and
/// c_o = w_o dX_o. With the fields of a particle copied into a padded grid (zeros where no particle
/// is), the CSR gathers become contiguous loads, a SIMD register of consecutive particles of a
/// row at a time:
///
///   F_i = [sum_o x_(i+o) (x) c_o - x_i (x) beta_i] L_i                       (paper eq. 9)
///       = I + [sum_o u_(i+o) (x) c_o - u_i (x) beta_i] L_i,  u = x - X
///   -T_i = V [sum_o Lambda_(i+o) c_o + Lambda_i beta_i]                      (eqs. 10-11)
///
/// with beta_i = sum over the offsets that hold a particle of c_o. Since c_(-o) = -c_o exactly, the
/// sums run over half of the offsets (o > 0 in lexicographic order of the axes, last axis first)
/// on differences: sum_(o > 0) (x_(i+o) - x_(i-o)) (x) c_o.
///
/// Layout: particles are numbered as the lattice, row after row, so that a run (consecutive cells of
/// a row that all hold particles) is a run of consecutive particles. The grid numbers cell k as
/// base + k_0 + L_0 (k_1 + L_1 k_2), with L_a = N_a + R the lattice's extent plus the stencil's reach
/// R (cells): each row, and each plane, is followed by R cells of zeros, which are also the padding
/// before the next one, and base and the grid's end leave R planes of zeros and one register of
/// slack. A particle's sums do not depend on which lane it is computed in: every particle of a
/// range goes through the same vector code (a short run through a copy of its inputs), so results
/// are the same bits at any thread count and over any split of the particles into ranges.
#pragma once

#include "ulsph/kernels/correction.hpp"
#include "ulsph/kernels/smoothing.hpp"
#include "ulsph/kernels/total_lagrangian.hpp"

#include <array>
#include <cstdint>

namespace ulsph::kernels {

/// Consecutive cells of a row that hold consecutive particles: the first one's grid index, the
/// first particle and how many.
struct StencilRun {
    std::int64_t cell;
    std::int64_t particle;
    std::int64_t length;
};

/// The lattice and its half stencil, as views of the caller's arrays. Taps are the offsets o > 0,
/// grouped by which of their D components are nonzero: class m (a bit mask, 1 .. 2^D - 1) is taps
/// [class_begin[m], class_begin[m + 1]); c_o is zero outside the class's components.
template <int D>
struct Stencil {
    const StencilRun* runs = nullptr;  ///< in particle order
    std::int64_t run_count = 0;
    std::int64_t cells = 0;                    ///< grid size
    const std::int64_t* delta = nullptr;       ///< per tap: grid index of k + o minus that of k
    std::array<const double*, D> dX{};         ///< per tap: dX_o = -o dx, by component
    std::array<const double*, D> c{};          ///< per tap: c_o = w_o dX_o, by component
    const double* w = nullptr;                 ///< per tap: w_o = V W'(r)/r
    const double* r = nullptr;                 ///< per tap: r = |o| dx
    /// per tap: wa_o = V (W''(r) - W'(r)/r)/r^2, the corrected Hessian's radial weight (the
    /// stabilized kernels and the Hessian correction; null when not built)
    const double* wa = nullptr;
    double volume = 0.0;   ///< V, every particle's volume
    double d2_zero = 0.0;  ///< W''(0), the corrected Hessian's self term
    std::array<std::int64_t, (1 << D) + 1> class_begin{};
    std::int64_t taps() const { return class_begin[1 << D]; }
};

/// Copies `count` particle component arrays into the grid's cells for the particles of r, minus
/// the arrays `minus` when given (the displacement u = x - X for the deformation gradient).
template <int D>
void stencil_pack(const Stencil<D>& st, const double* const* particles, const double* const* minus, int count,
                  ParticleRange r, double* const* grid);

/// F_i = I + [sum_o u_(i+o) (x) c_o - u_i (x) beta_i] L_i for the particles of r, from the
/// displacements' grid ug (u = x - X: the same F as the positions give, since
/// [sum_o (X_(i+o) - X_i) (x) c_o] L_i = M_i L_i = I, without the cancellation of terms of the
/// size of x at a surface). `Fr` as in deformation_gradient (null c[0]: total Lagrangian).
template <int D>
void stencil_deformation_gradient(const Stencil<D>& st, VecIn<D> ug, VecIn<D> beta, MatIn<D> L, MatIn<D> Fr,
                                  ParticleRange r, MatOut<D> F);

/// f_i = V_i [sum_o Lambda_(i+o) c_o + Lambda_i beta_i] (= -T_i) for the particles of r, from
/// Lambda's grid.
template <int D>
void stencil_internal_force(const Stencil<D>& st, MatIn<D> Lambda_grid, VecIn<D> beta, const double* V,
                            ParticleRange r, VecOut<D> f);

/// The kernel correction of kernel_correction (correction.hpp) on the lattice: the moments over the
/// offsets whose cell holds a particle (`particle_of_cell`: the particle of each grid cell, -1 for
/// none) and finish_correction. Writes out.L, out.beta and out.condition for the particles of r,
/// with o.hessian also the Hessian correction's out.Ah, out.Lh and out.self (its moments from
/// st.wa and st.volume, the self term from st.d2_zero); `neighbours` (if given) gets each one's count.
template <int D>
void stencil_correction(const Stencil<D>& st, const std::int32_t* particle_of_cell, const CorrectionOptions& o,
                        ParticleRange r, const CorrectionOutputs<D>& out, std::int32_t* neighbours);

/// The zero-energy-mode indicator over the lattice's neighbours (Solver::mode_indicator):
/// e_i = sum_j W_ij |x_j - x_i - F_i (X_j - X_i)| / sum_j W_ij |X_j - X_i|, X_j - X_i = o dx.
template <int D>
void stencil_mode_indicator(const Stencil<D>& st, const std::int32_t* particle_of_cell, const Kernel<D>& kernel,
                            VecIn<D> x, MatIn<D> F, ParticleRange r, double* e);

/// The hourglass force of hourglass.hpp over the lattice's neighbours, added to f (and written alone
/// to hg when hg[0] is given) for the particles of r: f_i = -sum_j c_o (gamma_ij . e_ij) e_ij with
/// X_j - X_i = o dx and c_o = alpha mu V^2 W(|o| dx) / (|o| dx)^2 per tap (`c`), from the grids of
/// the positions `xg` and of F `Fg` (stencil_pack) and `occupied` (stencil_occupancy: an empty
/// cell's pair is zero). Neighbours by tap class, in tap order, each tap's two sides (i + o, i - o)
/// in sums of their own. f is read and written in place.
template <int D>
void stencil_hourglass_force(const Stencil<D>& st, const double* occupied, const double* c, VecIn<D> xg, MatIn<D> Fg,
                             ParticleRange r, VecOut<D> f, VecOut<D> hg);

/// `occupied` for stencil_hourglass_force: 1 where particle_of_cell holds a particle, 0 elsewhere,
/// over the grid's st.cells cells.
template <int D>
void stencil_occupancy(const Stencil<D>& st, const std::int32_t* particle_of_cell, double* occupied);

/// Useful flops per particle of the stencil loops with `taps` half-stencil taps and `nonzero`
/// nonzero components of c over them (bench_kernels' counters).
template <int D>
struct StencilCost {
    static double gradient_flops(double taps, double nonzero) { return D * (taps + 2.0 * nonzero) + 2.0 * D * D * D + D * D; }
    static double force_flops(double taps, double nonzero) { return D * nonzero * 3.0 + 2.0 * D * D + D; }
};

}  // namespace ulsph::kernels
