/// Scalar twin of mode_indicator (mode_indicator.hpp): the same sums written from the definition
/// over every particle within the kernel's support 2h of X_i (no pair lists), for the tests;
/// not installed.
#pragma once

#include "ulsph/kernels/mode_indicator.hpp"
#include "ulsph/kernels/total_lagrangian_reference.hpp"

namespace ulsph::kernels::reference {

/// e_i over the n particles within 2h of X_i (i itself excluded).
template <int D>
double mode_indicator(const Kernel<D>& kernel, std::int64_t n, VecIn<D> x, VecIn<D> X, MatIn<D> F, std::int64_t i) {
    double num = 0.0, den = 0.0;
    for (std::int64_t j = 0; j < n; ++j) {
        const V<D> dX = get<D>(X, j) - get<D>(X, i);
        if (j == i || !(dX.norm() < 2.0 * kernel.h())) continue;
        const double W = kernel.value(dX.norm());
        const V<D> affine = get<D>(F, i) * dX;  // where the local affine map puts j
        num += W * (get<D>(x, j) - get<D>(x, i) - affine).norm();
        den += W * dX.norm();
    }
    return den > 0.0 ? num / den : 0.0;
}

}  // namespace ulsph::kernels::reference
