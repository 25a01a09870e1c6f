/// Hourglass control for the forms on a fixed reference (total Lagrangian, the stabilized operator
/// without updates): Ganzenmüller's pair force (Ganzenmüller, Comput. Methods Appl. Mech. Engrg. 286
/// (2015) 87; docs/METHOD_STUDY.md, section 10). For the pair (i, j), with X_ij = X_j - X_i and
/// x_ij = x_j - x_i, the error of the pair against the two particles' affine prediction,
///
///   gamma_ij = 1/2 (F_i + F_j) X_ij - x_ij,        e_ij = x_ij / |x_ij|,
///
/// drives a spring along the pair:
///
///   f_i = - sum_j c_ij (gamma_ij . e_ij) e_ij,     c_ij = alpha mu V_i V_j W(|X_ij|) / |X_ij|^2,
///
/// alpha the strength in units of the shear modulus mu. gamma vanishes on every affine motion
/// x = A X + b (the corrected F is A there), so the term does too; gamma_ji = -gamma_ij and
/// e_ji = -e_ij make f_ji = -f_ij along the pair, so momentum and angular momentum are kept on
/// symmetric pair lists. It is not the gradient of an energy: the engine records its work.
#pragma once

#include "ulsph/kernels/smoothing.hpp"
#include "ulsph/kernels/total_lagrangian.hpp"

namespace ulsph::kernels {

/// c_ij = modulus V_i V_j W(|X_ij|) / |X_ij|^2 (modulus = alpha mu) for the pairs of the particles
/// of r (zero for coincident particles): once per reference.
template <int D>
void hourglass_coefficients(PairLists pl, const Kernel<D>& kernel, VecIn<D> X, const double* V, double modulus,
                            ParticleRange r, double* c);

/// The gather record of the hourglass force: particle j's x_j (lanes 0..D), X_j (lanes D..2D) and F_j
/// by rows (lanes 2D..2D+D*D), zero-padded: one 64-byte line per particle in 2-D, two in 3-D.
namespace hourglass_record {
template <int D> inline constexpr int stride = D == 2 ? 8 : 16;
/// Writes x, X and F of [r.begin, r.end): every step (x and F change).
template <int D> void pack(VecIn<D> x, VecIn<D> X, MatIn<D> F, ParticleRange r, double* rec);
}  // namespace hourglass_record

/// Adds f_i = -sum_j c_ij (gamma_ij . e_ij) e_ij to f for the particles of r, from the records
/// `rec`, and writes it alone to hg when hg[0] is given. Pairs in list order, so the result does
/// not depend on the ranges.
template <int D>
void hourglass_force(PairLists pl, const double* c, const double* rec, ParticleRange r, VecOut<D> f, VecOut<D> hg);

}  // namespace ulsph::kernels
