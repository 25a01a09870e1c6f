/// Scalar reference of hourglass.hpp, written from the definition pair by pair with Eigen
/// arithmetic: the error vector gamma_ij, the unit vector e_ij and the coefficient from the kernel
/// value, each computed as the formula reads. Test-only, not installed.
#pragma once

#include "ulsph/kernels/hourglass.hpp"
#include "ulsph/kernels/total_lagrangian_reference.hpp"

namespace ulsph::kernels::reference {

/// f_i = -sum_j alpha mu V_i V_j W(|X_ij|) / |X_ij|^2 (gamma_ij . e_ij) e_ij.
template <int D>
V<D> hourglass_force(PairLists pl, const Kernel<D>& kernel, VecIn<D> X, VecIn<D> x, MatIn<D> F, const double* Vol,
                     double modulus, std::int64_t i) {
    V<D> f = V<D>::Zero();
    for (std::int64_t p = pl.offsets[i]; p < pl.offsets[i + 1]; ++p) {
        const std::int64_t j = pl.indices[p];
        const V<D> Xij = get<D>(X, j) - get<D>(X, i);
        const V<D> xij = get<D>(x, j) - get<D>(x, i);
        const double r0 = Xij.norm();
        if (r0 == 0.0) continue;
        const V<D> gamma = 0.5 * (get<D>(F, i) + get<D>(F, j)) * Xij - xij;
        const V<D> e = xij / xij.norm();
        const double c = modulus * Vol[i] * Vol[j] * kernel.value(r0) / (r0 * r0);
        f -= c * gamma.dot(e) * e;
    }
    return f;
}

}  // namespace ulsph::kernels::reference
