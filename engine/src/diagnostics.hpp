// What a solver reports of an evaluated state: synchronised velocities, stresses, energies, the
// zero-energy-mode indicator and the incremental strain (not installed).
#pragma once

#include "ulsph/body.hpp"
#include "ulsph/neighbours.hpp"
#include "ulsph/stages.hpp"
#include "ulsph/state.hpp"

#include <Eigen/Core>
#include <vector>

namespace ulsph::diagnostics {

/// v at the integer time level: v^{n-1/2} + dt/2 F/m (the internal force, plus the external one,
/// once `evaluated`), the constraints applied; by internal index.
template <int D>
std::vector<Vec<D>> synchronized_velocity(const State<D>& s, bool evaluated, const std::vector<Constraint<D>*>& constraints);

/// The full 3x3 Cauchy stress of F (plane strain adds sigma_33).
template <int D>
Eigen::Matrix3d cauchy_stress(const Material& material, const Mat<D>& F);

/// Kinetic energy of the velocities v and, with `strain`, sum V^0 Psi(F): sums over chunks
/// combined in chunk order (the same bits at any thread count, and over processes).
template <int D>
Energies energies(StepContext<D>& ctx, const Material& material, const std::vector<Vec<D>>& v, bool strain);

/// e_i = sum_j W_ij |x_j - x_i - F_i (X_j - X_i)| / sum_j W_ij |X_j - X_i| over the lists `initial`.
template <int D>
std::vector<double> mode_indicator(const State<D>& s, const NeighbourList& initial, const Settings& settings,
                                   ThreadPool& pool);

/// The same over a lattice body's stencil (kernels::stencil_mode_indicator).
template <int D>
std::vector<double> mode_indicator(const State<D>& s, const LatticeStencil<D>& lattice, const Settings& settings,
                                   ThreadPool& pool);

/// max_i |f_i - I| (Frobenius), f_i = F_i (F^r_i)^-1, over the own particles.
template <int D>
double max_incremental_strain(StepContext<D>& ctx);

}  // namespace ulsph::diagnostics
