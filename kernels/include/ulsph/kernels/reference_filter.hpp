/// The filter of the filtered reference update (docs/METHOD_STUDY.md, "filtered reference") as a
/// pure function over plain arrays, like total_lagrangian.hpp: the linear-MLS filter of the
/// current positions x over the old reference x^r, exact on affine motion. With
/// d_j = x^r_j - x^r_i and omega_j = V^r_j W(|d_j|) over the pairs of i, the moments
/// m0 = V^r_i W(0) + sum_j omega_j, m1 = sum_j omega_j d_j, M2 = sum_j omega_j d_j d_j^T, and
/// c = -M2^-1 m1, a = 1 / (m0 + c . m1):
///   x~_i = x_i + sum_j phi_j (x_j - x_i),  phi_j = omega_j a (1 + c . d_j)
/// (the first row of the inverse of the (D+1) moment matrix, by its Schur complement); x~_i = x_i
/// where M2 is singular or a is not finite. Writes the particles of the range only. Its scalar
/// twin (the full weighted least squares, brute force) is
/// kernels/reference/ulsph/kernels/reference_filter_reference.hpp.
#pragma once

#include "ulsph/kernels/smoothing.hpp"
#include "ulsph/kernels/total_lagrangian.hpp"

namespace ulsph::kernels {

template <int D>
void reference_filter(const Kernel<D>& kernel, PairLists pl, VecIn<D> x, VecIn<D> xr, const double* Vr,
                      ParticleRange r, VecOut<D> filtered);

}  // namespace ulsph::kernels
