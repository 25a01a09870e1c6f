/// The stabilized operator without reference updates (METHOD.md section 6, formulation.update_every
/// = 0) as stencils over the offsets of a lattice, the kernels of stabilized.hpp on the grid of
/// stencil.hpp (ARCHITECTURE.md, "Lattice stencils"). The reference is X forever, so every pair
/// weight depends on the offset o = k_j - k_i alone: w_o, wa_o, dX_o = -o dx, c_o = w_o dX_o, and
/// with h = hc (1, ..., 1) the offset part of the factored Hessian weight
///
///   Hhat_j(x_i) h = e_o + V Ah_i dX_o,   e_o = wa_o (dX_o . h) dX_o + w_o h,   g_j(x_i) . h = c_o . l_i.
///
/// e_o is even in o and dX_o, c_o odd, so each pass runs over the half stencil (o > 0) on sums or
/// differences of the two opposite cells, as the total Lagrangian kernels do. Per particle (the
/// Hessian correction over the offsets, stencil_correction with o.hessian): L, beta, l = L h,
/// Ah = A h and Hself = Hhat_i(x_i) h. The passes (the two-pass form of METHOD.md section 6):
///
///   F pass 1: f0_i = I + [sum_o u_(i+o) (x) c_o - u_i (x) beta_i] L_i                  (u = x - X)
///             F1_i = f0_i + eta [sum_o u_(i+o) (x) e_o + V (sum_o u_(i+o) (x) dX_o) Ah_i^T + u_i (x) Hself_i]
///   F pass 2: F_i  = F1_i - eta [sum_o f0_(i+o) (c_o . l_i) - f0_i (beta_i . l_i)]
///   Q pass:   Qs_i = sum_o (c_o . l_(i+o)) P_(i+o) + (beta_i . l_i) P_i,
///             Lambda'_i = (P_i + eta Qs_i) L_i,  Gamma_i = V P_i Ah_i
///   force:    -T_i = V [sum_o (Lambda'_(i+o) c_o + eta Gamma_(i+o) dX_o - eta P_(i+o) e_o)
///                       + Lambda'_i beta_i - eta P_i Hself_i]
///
/// F pass 1 is sum_j (x_j - x_i) (x) Hhat_j(x_i) h with the displacement: the linear part
/// X_j - X_i drops out exactly in the method (the Hessian of a linear field is zero, A's
/// condition) and the u_i terms sum to u_i (x) Hself_i (sum_j Hhat_j = 0, B's condition), so a
/// surface particle's sum does not cancel terms of the size of x. Missing neighbours read zeros
/// in the padded grids. The reference has no F^r (F = f). Every particle of a range goes through
/// the same vector code (stencil.hpp), so results are the same bits at any thread count and split.
#pragma once

#include "ulsph/kernels/stencil.hpp"

namespace ulsph::kernels {

/// F pass 1 for the particles of r from the displacements' grid ug: f0 into `f0` (particle
/// arrays) and into its grid `f0g` (the particles' cells), F1 into F.
template <int D>
void stabilized_stencil_increment(const Stencil<D>& st, VecIn<D> ug, VecIn<D> beta, MatIn<D> L, MatIn<D> Ah,
                                  VecIn<D> self, const double* V, double eta, double hc, ParticleRange r, MatOut<D> f0,
                                  MatOut<D> f0g, MatOut<D> F);

/// F pass 2 for the particles of r from f0's grid (every particle's, ghosts too): F = F1 - eta [...], in place.
template <int D>
void stabilized_stencil_gradient(const Stencil<D>& st, MatIn<D> f0g, VecIn<D> beta, VecIn<D> l, double eta,
                                 ParticleRange r, MatOut<D> F);

/// The Q pass for the particles of r from the grids of P and l: Lambda' and Gamma into their
/// grids (the particles' cells), and into the particle arrays Lam and Gam when those are given
/// (Lam[0] not null: a distributed body's exchange reads them).
template <int D>
void stabilized_stencil_stress_factor(const Stencil<D>& st, MatIn<D> Pg, VecIn<D> lg, VecIn<D> beta, MatIn<D> L,
                                      MatIn<D> Ah, const double* V, double eta, ParticleRange r, MatOut<D> Lamg,
                                      MatOut<D> Gamg, MatOut<D> Lam, MatOut<D> Gam);

/// The force's second pass for the particles of r from the grids of Lambda', Gamma and P:
/// f_i = -T_i.
template <int D>
void stabilized_stencil_force(const Stencil<D>& st, MatIn<D> Lamg, MatIn<D> Gamg, MatIn<D> Pg, VecIn<D> beta,
                              VecIn<D> self, const double* V, double eta, double hc, ParticleRange r, VecOut<D> f);

/// Useful flops per particle of the passes with `taps` half-stencil taps and `nonzero` nonzero
/// components of c_o over them (bench_stencil's counters): per tap the sums or differences of the
/// two cells, then 2 flops per product; then the per-particle algebra.
template <int D>
struct StabilizedStencilCost {
    static double increment_flops(double taps, double nonzero) {
        return 2.0 * D * taps + 4.0 * D * nonzero + 2.0 * D * D * taps + 4.0 * D * D * D + 8.0 * D * D;
    }
    static double gradient_flops(double taps, double nonzero) {
        return 3.0 * D * D * taps + 2.0 * nonzero + 4.0 * D * D + 2.0 * D;
    }
    static double stress_factor_flops(double taps, double nonzero) {
        return 4.0 * D * D * taps + 4.0 * nonzero + 4.0 * D * D * D + 5.0 * D * D + 2.0 * D;
    }
    static double force_flops(double taps, double nonzero) {
        return 3.0 * D * D * taps + 6.0 * D * nonzero + 5.0 * D * D + 3.0 * D;
    }
};

}  // namespace ulsph::kernels
