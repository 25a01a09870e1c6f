/// Scalar references of the lattice-stencil kernels of stencil.hpp, written straight from the
/// pair formulas over every offset o (both halves) whose cell holds a particle, from the particle
/// arrays (no grid copies, no differences of opposite taps, Eigen arithmetic). For the tests that
/// check the SIMD forms; test-only, not installed.
#pragma once

#include "ulsph/kernels/stabilized_reference.hpp"
#include "ulsph/kernels/stencil.hpp"
#include "ulsph/kernels/total_lagrangian_reference.hpp"

#include <Eigen/Core>
#include <cstdint>
#include <functional>
#include <type_traits>

namespace ulsph::kernels::reference {

/// The grid cell of particle i (from the runs).
template <int D>
std::int64_t cell_of(const Stencil<D>& st, std::int64_t i) {
    for (std::int64_t k = 0; k < st.run_count; ++k) {
        const StencilRun& r = st.runs[k];
        if (i >= r.particle && i < r.particle + r.length) return r.cell + (i - r.particle);
    }
    return -1;
}

/// Calls f(j, dX_ij, w_ij) for every neighbour j of particle i on the lattice, dX_ij = X_i - X_j
/// (f(j, dX_ij, w_ij, wa_ij) when f takes four arguments).
template <int D, class F>
void for_lattice_neighbours(const Stencil<D>& st, const std::int32_t* particle_of_cell, std::int64_t i, F&& f) {
    const std::int64_t g = cell_of<D>(st, i);
    for (int side = 0; side < 2; ++side)
        for (std::int64_t t = 0; t < st.taps(); ++t) {
            const std::int32_t j = particle_of_cell[g + (side == 0 ? st.delta[t] : -st.delta[t])];
            if (j < 0) continue;
            V<D> dX;
            for (int a = 0; a < D; ++a) dX[a] = (side == 0 ? 1.0 : -1.0) * st.dX[a][t];
            if constexpr (std::is_invocable_v<F&, std::int64_t, const V<D>&, double, double>)
                f(static_cast<std::int64_t>(j), dX, st.w[t], st.wa[t]);
            else
                f(static_cast<std::int64_t>(j), dX, st.w[t]);
        }
}

/// F_i = [sum_j w_ij (x_j - x_i) (x) dX_ij] L_i (F^r_i).
template <int D>
M<D> stencil_deformation_gradient(const Stencil<D>& st, const std::int32_t* particle_of_cell, VecIn<D> x, MatIn<D> L,
                                  MatIn<D> Fr, std::int64_t i) {
    M<D> A = M<D>::Zero();
    for_lattice_neighbours<D>(st, particle_of_cell, i, [&](std::int64_t j, const V<D>& dX, double w) {
        A += w * (get<D>(x, j) - get<D>(x, i)) * dX.transpose();
    });
    M<D> F = A * get<D>(L, i);
    if (Fr[0]) F = (F * get<D>(Fr, i)).eval();
    return F;
}

/// -T_i = V_i [sum_j w_ij Lambda_j dX_ij + Lambda_i beta_i].
template <int D>
V<D> stencil_internal_force(const Stencil<D>& st, const std::int32_t* particle_of_cell, MatIn<D> Lambda, VecIn<D> beta,
                            const double* Vol, std::int64_t i) {
    V<D> acc = V<D>::Zero();
    for_lattice_neighbours<D>(st, particle_of_cell, i, [&](std::int64_t j, const V<D>& dX, double w) {
        acc += w * get<D>(Lambda, j) * dX;
    });
    return Vol[i] * (acc + get<D>(Lambda, i) * get<D>(beta, i));
}

/// beta_i = sum_j w_ij dX_ij and M_i = -sum_j w_ij dX_ij dX_ij^T (its inverse is L_i).
template <int D>
void stencil_moments(const Stencil<D>& st, const std::int32_t* particle_of_cell, std::int64_t i, V<D>& beta, M<D>& M) {
    beta.setZero();
    M.setZero();
    for_lattice_neighbours<D>(st, particle_of_cell, i, [&](std::int64_t, const V<D>& dX, double w) {
        beta += w * dX;
        M -= w * dX * dX.transpose();
    });
}

/// The hourglass force of stencil_hourglass_force from its definition (hourglass.hpp) over the
/// lattice's neighbours: f_i = -sum_j c_ij (gamma_ij . e_ij) e_ij, gamma_ij = 1/2 (F_i + F_j) X_ij -
/// x_ij, e_ij = x_ij / |x_ij|, c_ij = modulus V^2 W(|X_ij|) / |X_ij|^2 (X_ij = X_j - X_i = -dX_ij).
template <int D>
V<D> stencil_hourglass_force(const Stencil<D>& st, const std::int32_t* particle_of_cell, const Kernel<D>& kernel,
                             double modulus, VecIn<D> x, MatIn<D> F, std::int64_t i) {
    V<D> f = V<D>::Zero();
    for_lattice_neighbours<D>(st, particle_of_cell, i, [&](std::int64_t j, const V<D>& dX, double) {
        const V<D> Xij = -dX;
        const V<D> xij = get<D>(x, j) - get<D>(x, i);
        const double r0 = Xij.norm();
        const V<D> gamma = 0.5 * (get<D>(F, i) + get<D>(F, j)) * Xij - xij;
        const V<D> e = xij / xij.norm();
        const double c = modulus * st.volume * st.volume * kernel.value(r0) / (r0 * r0);
        f -= c * gamma.dot(e) * e;
    });
    return f;
}

/// The stabilized stencil kernels (stabilized_stencil.hpp) from the pair formulas of
/// stabilized_reference.hpp over the lattice's neighbours: `in` as there (x the positions, Xr
/// unused: dX_ij comes from the offset; V^r_j = st.volume).
/// Hhat_j(x_i) h = wa (dX . h) dX + w h + V Ah_i dX.
template <int D>
V<D> stencil_hessian_weight_h(const Stencil<D>& st, const StabilizedInputs<D>& in, std::int64_t i, const V<D>& dX,
                              double w, double wa) {
    const V<D> h = V<D>::Constant(in.hc);
    return wa * dX.dot(h) * dX + w * h + st.volume * (get<D>(in.Ah, i) * dX);
}

/// F_i = f0_i + eta [sum_j (x_j - x_i) (x) Hhat_j(x_i) h - sum_j (f0_j - f0_i) (g_j(x_i) . h)],
/// g_j(x_i) . h = w_ij (dX_ij . l_i); f0 given.
template <int D>
M<D> stencil_stabilized_gradient(const Stencil<D>& st, const std::int32_t* particle_of_cell,
                                 const StabilizedInputs<D>& in, MatIn<D> f0, std::int64_t i) {
    M<D> acc = M<D>::Zero();
    for_lattice_neighbours<D>(st, particle_of_cell, i, [&](std::int64_t j, const V<D>& dX, double w, double wa) {
        acc += (get<D>(in.x, j) - get<D>(in.x, i)) * stencil_hessian_weight_h<D>(st, in, i, dX, w, wa).transpose() -
               w * dX.dot(get<D>(in.l, i)) * (get<D>(f0, j) - get<D>(f0, i));
    });
    return get<D>(f0, i) + in.eta * acc;
}

/// Lambda'_i = (P_i + eta Qs_i) L_i, Qs_i = sum_j w_ij (dX_ij . l_j) P_j + (beta_i . l_i) P_i;
/// Gamma_i = V_i P_i Ah_i.
template <int D>
M<D> stencil_stabilized_stress_factor(const Stencil<D>& st, const std::int32_t* particle_of_cell,
                                      const StabilizedInputs<D>& in, MatIn<D> P, std::int64_t i, M<D>& Gamma) {
    M<D> Qs = get<D>(in.beta, i).dot(get<D>(in.l, i)) * get<D>(P, i);
    for_lattice_neighbours<D>(st, particle_of_cell, i, [&](std::int64_t j, const V<D>& dX, double w) {
        Qs += w * dX.dot(get<D>(in.l, j)) * get<D>(P, j);
    });
    Gamma = in.Vr[i] * get<D>(P, i) * get<D>(in.Ah, i);
    return (get<D>(P, i) + in.eta * Qs) * get<D>(in.L, i);
}

/// -T_i = V_i [sum_j w_ij Lambda'_j dX_ij + Lambda'_i beta_i]
///        - eta V_i [sum_j (P_j (wa_ij (dX_ij . h) dX_ij + w_ij h) - Gamma_j dX_ij) + P_i Hself_i];
/// Lambda' and Gamma given.
template <int D>
V<D> stencil_stabilized_force(const Stencil<D>& st, const std::int32_t* particle_of_cell, const StabilizedInputs<D>& in,
                              MatIn<D> P, MatIn<D> Lambda2, MatIn<D> Gamma, std::int64_t i) {
    const V<D> h = V<D>::Constant(in.hc);
    V<D> plain = get<D>(Lambda2, i) * get<D>(in.beta, i);
    V<D> stab = get<D>(P, i) * get<D>(in.self, i);
    for_lattice_neighbours<D>(st, particle_of_cell, i, [&](std::int64_t j, const V<D>& dX, double w, double wa) {
        plain += w * (get<D>(Lambda2, j) * dX);
        stab += get<D>(P, j) * (wa * dX.dot(h) * dX + w * h) - get<D>(Gamma, j) * dX;
    });
    return in.Vr[i] * (plain - in.eta * stab);
}

}  // namespace ulsph::kernels::reference
