/// Scalar twin of reference_filter (reference_filter.hpp), written as what the filter is: the
/// value at x^r_i of the affine function fitted to the positions x_j by weighted least squares
/// over every particle within 2h of x^r_i, i itself included (weights V^r_j W(|x^r_j - x^r_i|)),
/// solving the (D+1) x (D+1) normal equations with a full-pivot LU. No pair lists and no Schur
/// complement: for the tests; not installed.
#pragma once

#include "ulsph/kernels/reference_filter.hpp"
#include "ulsph/kernels/total_lagrangian_reference.hpp"

namespace ulsph::kernels::reference {

/// x~_i, or x_i when the normal equations are singular.
template <int D>
V<D> reference_filter(const Kernel<D>& kernel, std::int64_t n, VecIn<D> x, VecIn<D> xr, const double* Vr,
                      std::int64_t i) {
    using P = Eigen::Matrix<double, D + 1, 1>;
    using A = Eigen::Matrix<double, D + 1, D + 1>;
    A normal = A::Zero();
    Eigen::Matrix<double, D + 1, D> rhs = Eigen::Matrix<double, D + 1, D>::Zero();
    for (std::int64_t j = 0; j < n; ++j) {
        const V<D> d = get<D>(xr, j) - get<D>(xr, i);
        if (!(d.norm() < 2.0 * kernel.h())) continue;
        P p;
        p[0] = 1.0;
        p.template tail<D>() = d;
        const double w = Vr[j] * kernel.value(d.norm());
        normal += w * p * p.transpose();
        rhs += w * p * get<D>(x, j).transpose();
    }
    const Eigen::FullPivLU<A> lu(normal);
    if (!lu.isInvertible()) return get<D>(x, i);
    return (lu.solve(rhs)).row(0).transpose();  // the fit's value at d = 0
}

}  // namespace ulsph::kernels::reference
