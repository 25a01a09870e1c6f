/// Scalar references of the lattice-stencil kernels of stencil.hpp, written straight from the
/// pair formulas over every offset o (both halves) whose cell holds a particle, from the particle
/// arrays (no grid copies, no differences of opposite taps, Eigen arithmetic). For the tests that
/// check the SIMD forms; test-only, not installed.
#pragma once

#include "ulsph/kernels/stencil.hpp"
#include "ulsph/kernels/total_lagrangian_reference.hpp"

#include <Eigen/Core>
#include <cstdint>
#include <functional>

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

/// Calls f(j, dX_ij, w_ij) for every neighbour j of particle i on the lattice, dX_ij = X_i - X_j.
template <int D, class F>
void for_lattice_neighbours(const Stencil<D>& st, const std::int32_t* particle_of_cell, std::int64_t i, F&& f) {
    const std::int64_t g = cell_of<D>(st, i);
    for (int side = 0; side < 2; ++side)
        for (std::int64_t t = 0; t < st.taps(); ++t) {
            const std::int32_t j = particle_of_cell[g + (side == 0 ? st.delta[t] : -st.delta[t])];
            if (j < 0) continue;
            V<D> dX;
            for (int a = 0; a < D; ++a) dX[a] = (side == 0 ? 1.0 : -1.0) * st.dX[a][t];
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

}  // namespace ulsph::kernels::reference
