/// The pair kernels of the quadratic-exact Hessian difference (METHOD.md section 6.2) as pure
/// functions over plain arrays, like total_lagrangian.hpp: CSR pair lists, per-pair weights and
/// per-pair vectors, particle SoA spans and a particle range. The weights run at every reference
/// update; the F passes and the force passes every step. Each writes particle i of its range only
/// (the weights: the pairs of i) and sums each particle's pairs in list order, so results do not
/// depend on the ranges. The scalar references the tests compare them with are in
/// kernels/reference/ (test-only, not installed).
///
/// Notation (as stabilized.hpp): in the reference configuration x^r, V^r, for the pair p = (i, j):
/// dX_ij = x^r_i - x^r_j, w_ij = V_j W'/r, and l_i = L_i h with h = hc (1, ..., 1), so that
/// g_j(x_i) = L_i w_ij dX_ij and g_j(x_i) . h = w_ij (dX_ij . l_i). The quadratic weights of the
/// pair are G2 = G2_j(x_i) and H2h = H2_j(x_i) h, D component arrays indexed by p like w; they are
/// built on d_j = x^r_j - x^r_i = -dX_ij. Self weights never appear: every sum is written in
/// differences, since sum_j g_j = sum_j G2_j = sum_j H2_j = 0.
#pragma once

#include "ulsph/kernels/smoothing.hpp"
#include "ulsph/kernels/total_lagrangian.hpp"

namespace ulsph::kernels {

/// The size of the quadratic basis p(d) = [d, d (x) d / 2 (unique entries)]: 5 in 2-D, 9 in 3-D.
template <int D> inline constexpr int quadratic_basis = D + D * (D + 1) / 2;

/// The weights, at every reference update: with omega_j = V_j W(|d_j|) and p evaluated at d_j / h
/// (so that the moment matrix is of order one whatever the spacing),
///   M_i = sum_j omega_j p p^T,  a_j = omega_j M_i^-1 p  (an LDLT solve),
///   G2_j(x_i) = a_j[0..D) / h,  H2_j(x_i) = the symmetric matrix of a_j[D..) / h^2,
/// and l_i = L_i h. condition[i] is lambda_min / lambda_max of M_i (-1 when lambda_max <= 0); a
/// particle whose ratio is not above min_ratio gets zero G2 and H2h (the caller reports it).
template <int D>
void quadratic_weights(const Kernel<D>& kernel, PairLists pl, VecIn<D> Xr, const double* Vr, MatIn<D> L, double hc,
                       double min_ratio, ParticleRange r, VecOut<D> G2, VecOut<D> H2h, VecOut<D> l,
                       double* condition);

/// F pass 1, its quadratic part: f2_i = sum_j (x_j - x_i) (x) G2_j(x_i), the gradient of x by the
/// quadratic weights (the plain f0 is deformation_gradient's).
template <int D>
void quadratic_increment(PairLists pl, VecIn<D> G2, VecIn<D> x, ParticleRange r, MatOut<D> f2);

/// F pass 2:
///   f_i = f0_i + eta [sum_j (x_j - x_i) (x) H2_j(x_i) h - sum_j (f2_j - f2_i) (g_j(x_i) . h)],
///   F_i = f_i F^r_i.
template <int D>
void quadratic_gradient(PairLists pl, const double* w, VecIn<D> H2h, VecIn<D> x, VecIn<D> Xr, VecIn<D> l,
                        MatIn<D> f0, MatIn<D> f2, MatIn<D> Fr, double eta, ParticleRange r, MatOut<D> F);

/// The Q pass of the force: Q_k = sum_i V_i P_i (g_k(x_i) . h) (self included), which with
/// V_i w_ik = V_k w_ki, dX_ik = -dX_ki and g_k(x_k) = -L_k beta_k (L symmetric) is the gather
///   Q_k = -V_k [sum_i w_ki (dX_ki . l_i) P_i + (beta_k . l_k) P_k].
/// Writes Q_k row-major, D x D doubles per particle, at Q + D*D*k.
template <int D>
void quadratic_stress_factor(PairLists pl, const double* w, VecIn<D> Xr, const double* Vr, MatIn<D> P, VecIn<D> l,
                             VecIn<D> beta, ParticleRange r, double* Q);

/// The force, pass 2, gathered at j by virtual work, -T_j = -sum_i V_i P_i s_j(x_i) with
/// s_j(x_i) = g_j(x_i) + eta [H2_j(x_i) h - sum_k G2_j(x_k) (g_k(x_i) . h)]:
///   -T_j = V_j [sum_l w_jl P_l L_l (X_j - X_l) + P_j L_j beta_j]
///          - eta sum_l [V_l P_l H2_j(x_l) h - Q_l G2_j(x_l) - (V_j P_j H2_l(x_j) h - Q_j G2_l(x_j))],
/// the pair (l, j) of the pair p = (j, l) being reverse[p] (the lists are symmetric). Q as
/// quadratic_stress_factor wrote it, for every neighbour too.
template <int D>
void quadratic_force(PairLists pl, const std::int64_t* reverse, const double* w, VecIn<D> G2, VecIn<D> H2h,
                     VecIn<D> Xr, const double* Vr, MatIn<D> P, MatIn<D> L, VecIn<D> beta, const double* Q, double eta,
                     ParticleRange r, VecOut<D> f);

}  // namespace ulsph::kernels
