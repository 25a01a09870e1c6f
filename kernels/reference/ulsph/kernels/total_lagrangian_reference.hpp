/// Scalar references of the pair kernels of total_lagrangian.hpp, written straight from the
/// formulas pair by pair over the plain SoA arrays (no gather records, Eigen arithmetic). For the
/// tests that check the SIMD forms; test-only, not installed.
#pragma once

#include "ulsph/kernels/material.hpp"
#include "ulsph/kernels/soa.hpp"
#include "ulsph/kernels/total_lagrangian.hpp"

#include <Eigen/Core>
#include <Eigen/LU>

namespace ulsph::kernels::reference {

template <int D> using V = Eigen::Matrix<double, D, 1>;
template <int D> using M = Eigen::Matrix<double, D, D>;

template <int D>
V<D> get(VecIn<D> v, std::int64_t i) {
    return load<V<D>>(v, i);
}
template <int D>
M<D> get(MatIn<D> m, std::int64_t i) {
    return load<M<D>>(m, i);
}

/// F_i = [sum_j w_ij (x_j - x_i) (x) (X_i - X_j)] L_i (F^r_i).
template <int D>
M<D> deformation_gradient(PairLists pl, const double* w, VecIn<D> x, VecIn<D> X, MatIn<D> L, MatIn<D> Fr,
                          std::int64_t i) {
    M<D> A = M<D>::Zero();
    for (std::int64_t p = pl.offsets[i]; p < pl.offsets[i + 1]; ++p) {
        const std::int64_t j = pl.indices[p];
        A += w[p] * (get<D>(x, j) - get<D>(x, i)) * (get<D>(X, i) - get<D>(X, j)).transpose();
    }
    M<D> F = A * get<D>(L, i);
    if (Fr[0]) F = (F * get<D>(Fr, i)).eval();
    return F;
}

/// Lambda_i = P(F_i) L_i, P relative to the reference when ref.Fr is given.
template <int D, class Law>
M<D> stress_correction(const Law& law, const M<D>& F, const M<D>& L, const ReferenceState<D>& ref, std::int64_t i) {
    const kernels::Mat<D> Fi = F;
    M<D> P = law.template piola<D>(Fi, Fi.determinant(), Fi.inverse());
    if (ref.Fr[0]) P = (P * get<D>(ref.Fr, i).transpose() * (ref.V0[i] / ref.Vr[i])).eval();
    return P * L;
}

/// -T_i = V_i [sum_j w_ij Lambda_j (X_i - X_j) + Lambda_i beta_i].
template <int D>
V<D> internal_force(PairLists pl, const double* w, VecIn<D> X, MatIn<D> Lambda, VecIn<D> beta, const double* Vol,
                    std::int64_t i) {
    V<D> acc = V<D>::Zero();
    for (std::int64_t p = pl.offsets[i]; p < pl.offsets[i + 1]; ++p) {
        const std::int64_t j = pl.indices[p];
        acc += w[p] * (get<D>(Lambda, j) * (get<D>(X, i) - get<D>(X, j)));
    }
    return Vol[i] * (acc + get<D>(Lambda, i) * get<D>(beta, i));
}

}  // namespace ulsph::kernels::reference
