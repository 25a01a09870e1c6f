/// Scalar references of the pair kernels of stabilized.hpp, written straight from the formulas
/// (those of the engine's stabilized stages before the kernels) pair by pair over the plain SoA arrays: no
/// gather records, Eigen arithmetic. For the tests that check the SIMD forms; test-only, not
/// installed.
#pragma once

#include "ulsph/kernels/stabilized.hpp"
#include "ulsph/kernels/total_lagrangian_reference.hpp"

namespace ulsph::kernels::reference {

/// The per-particle inputs of the stabilized kernels, SoA.
template <int D>
struct StabilizedInputs {
    VecIn<D> x, Xr, l, beta, self;
    const double* Vr;
    MatIn<D> L, Ah, Fr;
    double eta, hc;
};

/// Hhat_j(x_i) h = wa (dX . h) dX + w h + V_j Ah_i dX for the pair p = (i, j).
template <int D>
V<D> hessian_weight_h(const StabilizedInputs<D>& in, const double* w, const double* wa, std::int64_t i,
                      std::int64_t j, std::int64_t p) {
    const V<D> dX = get<D>(in.Xr, i) - get<D>(in.Xr, j);
    const V<D> h = V<D>::Constant(in.hc);
    return wa[p] * dX.dot(h) * dX + w[p] * h + in.Vr[j] * (get<D>(in.Ah, i) * dX);
}

/// f0_i = [sum_j w_ij (x_j - x_i) (x) dX_ij] L_i.
template <int D>
M<D> incremental_gradient(PairLists pl, const double* w, const StabilizedInputs<D>& in, std::int64_t i) {
    return deformation_gradient<D>(pl, w, in.x, in.Xr, in.L, MatIn<D>{}, i);
}

/// F_i = (f0_i + eta [sum_j (x_j - x_i) (x) Hhat_j(x_i) h - sum_j (f0_j - f0_i) (g_j(x_i) . h)]) F^r_i,
/// g_j(x_i) . h = w_ij (dX_ij . l_i). f0 is given (SoA).
template <int D>
M<D> stabilized_gradient(PairLists pl, const double* w, const double* wa, const StabilizedInputs<D>& in, MatIn<D> f0,
                         std::int64_t i) {
    M<D> acc = M<D>::Zero();
    for (std::int64_t p = pl.offsets[i]; p < pl.offsets[i + 1]; ++p) {
        const std::int64_t j = pl.indices[p];
        const V<D> dX = get<D>(in.Xr, i) - get<D>(in.Xr, j);
        const double gh = w[p] * dX.dot(get<D>(in.l, i));
        acc += (get<D>(in.x, j) - get<D>(in.x, i)) * hessian_weight_h<D>(in, w, wa, i, j, p).transpose() -
               gh * (get<D>(f0, j) - get<D>(f0, i));
    }
    return (get<D>(f0, i) + in.eta * acc) * get<D>(in.Fr, i);
}

/// Lambda'_i = (P_i + eta Qs_i) L_i, Qs_i = sum_j w_ij (dX_ij . l_j) P_j + (beta_i . l_i) P_i.
template <int D>
M<D> stabilized_stress_factor(PairLists pl, const double* w, const StabilizedInputs<D>& in, MatIn<D> P,
                              std::int64_t i) {
    M<D> Qs = get<D>(in.beta, i).dot(get<D>(in.l, i)) * get<D>(P, i);
    for (std::int64_t p = pl.offsets[i]; p < pl.offsets[i + 1]; ++p) {
        const std::int64_t j = pl.indices[p];
        Qs += w[p] * (get<D>(in.Xr, i) - get<D>(in.Xr, j)).dot(get<D>(in.l, j)) * get<D>(P, j);
    }
    return (get<D>(P, i) + in.eta * Qs) * get<D>(in.L, i);
}

/// -T_i = V_i [sum_j w_ij Lambda'_j dX_ij + Lambda'_i beta_i]
///        - eta V_i [sum_j (P_j (wa_ij (dX_ij . h) dX_ij + w_ij h) - Gamma_j dX_ij) + P_i Hself_i],
/// Gamma_j = V_j P_j Ah_j; Lambda' given (SoA).
template <int D>
V<D> stabilized_force(PairLists pl, const double* w, const double* wa, const StabilizedInputs<D>& in, MatIn<D> P,
                      MatIn<D> Lambda2, std::int64_t i) {
    const V<D> h = V<D>::Constant(in.hc);
    V<D> plain = get<D>(Lambda2, i) * get<D>(in.beta, i);
    V<D> stab = get<D>(P, i) * get<D>(in.self, i);
    for (std::int64_t p = pl.offsets[i]; p < pl.offsets[i + 1]; ++p) {
        const std::int64_t j = pl.indices[p];
        const V<D> dX = get<D>(in.Xr, i) - get<D>(in.Xr, j);
        const M<D> Gamma = in.Vr[j] * get<D>(P, j) * get<D>(in.Ah, j);
        plain += w[p] * (get<D>(Lambda2, j) * dX);
        stab += get<D>(P, j) * (wa[p] * dX.dot(h) * dX + w[p] * h) - Gamma * dX;
    }
    return in.Vr[i] * (plain - in.eta * stab);
}

}  // namespace ulsph::kernels::reference
