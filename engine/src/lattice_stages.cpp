// The total Lagrangian stages of a lattice body (ARCHITECTURE.md, "Lattice stencils"): they hand
// particle ranges of the pool to the stencil kernels of kernels/stencil.hpp.
#include "ulsph/kernels/stencil.hpp"
#include "ulsph/stages.hpp"

#include "loop_helpers.hpp"

#include <numeric>
#include <sstream>

namespace ulsph {

using detail::in;

template <int D>
void LatticeSetup<D>::run(StepContext<D>& ctx) {
    auto& s = ctx.state;
    auto& ps = s.particles;
    s.lattice.build(std::as_const(ps).vec(Field::InitialPosition), std::as_const(ps).scalar(Field::Volume), s.n,
                    ctx.settings);
    const kernels::Stencil<D> st = s.lattice.view();
    std::vector<double> condition(static_cast<std::size_t>(s.n), 1.0);
    std::vector<std::int32_t> neighbours(static_cast<std::size_t>(s.n), 0);
    const kernels::CorrectionOptions opt{false, 0.0, KernelCorrection<D>::min_condition_ratio};
    kernels::CorrectionOutputs<D> out;
    out.L = ps.mat(Field::Correction).c;
    out.beta = ps.vec(Field::GradSum).c;
    out.condition = condition.data();
    // Every particle of a part (ghosts too): the force reads a ghost's beta nowhere, but its L
    // would otherwise be left zero.
    ctx.pool.for_ranges(s.n, [&](Index b, Index e) {
        kernels::stencil_correction<D>(st, s.lattice.particle_of_cell(), opt, {b, e}, out, neighbours.data());
    });
    const double pairs = std::accumulate(neighbours.begin() + s.owned_begin, neighbours.begin() + s.owned_end(), 0.0);
    s.lattice.set_mean_neighbours(s.owned_end() > s.owned_begin ? pairs / double(s.owned_end() - s.owned_begin) : 0.0);
    const Index bad = detail::first_failure(ctx.pool, s.owned_begin, s.owned_end(), [&](Index i) {
        return !(condition[static_cast<std::size_t>(i)] > KernelCorrection<D>::min_condition_ratio);
    });
    if (bad >= 0) {
        std::ostringstream why;
        why << "the moment matrix is singular or ill-conditioned (eigenvalue ratio "
            << condition[static_cast<std::size_t>(bad)] << ", " << neighbours[static_cast<std::size_t>(bad)]
            << " neighbours) in the initial configuration: the particle's neighbours do not span the space "
               "(raise discretization.h_over_dx)";
        throw make_failure(s, bad, why.str());
    }
}

namespace {

/// Sizes a grid of the stencil (zeros where no particle is) on first use.
template <std::size_t N>
std::array<double*, N> grid_of(std::array<AlignedBuffer, N>& grid, std::int64_t cells) {
    std::array<double*, N> out{};
    for (std::size_t k = 0; k < N; ++k) {
        if (grid[k].size() != cells) grid[k].resize(cells);
        out[k] = grid[k].data();
    }
    return out;
}

template <std::size_t N>
std::size_t bytes_of(const std::array<AlignedBuffer, N>& grid) {
    std::size_t b = 0;
    for (const auto& g : grid) b += g.bytes();
    return b;
}

}  // namespace

template <int D>
void StencilDeformationGradient<D>::run(StepContext<D>& ctx) {
    auto& s = ctx.state;
    const auto& cps = s.particles;
    const kernels::Stencil<D> st = s.lattice.view();
    const auto xg = grid_of(grid_, st.cells);
    const auto x = in<D>(cps.vec(Field::Position));
    const auto X = in<D>(cps.vec(Field::InitialPosition));
    // Every particle's u = x - X into the grid (a part's ghosts too), then F of the own particles.
    ctx.pool.for_ranges(s.n, [&](Index b, Index e) {
        kernels::stencil_pack<D>(st, x.data(), X.data(), D, {b, e}, xg.data());
    });
    kernels::VecIn<D> xgc;
    for (int a = 0; a < D; ++a) xgc[a] = xg[a];
    const auto beta = in<D>(cps.vec(Field::GradSum));
    const auto L = in<D>(cps.mat(Field::Correction));
    const auto F = s.particles.mat(Field::DefGrad).c;
    ctx.for_owned([&](Index b, Index e) {
        kernels::stencil_deformation_gradient<D>(st, xgc, beta, L, kernels::MatIn<D>{}, {b, e}, F);
    });
}

template <int D>
std::size_t StencilDeformationGradient<D>::bytes() const {
    return bytes_of(grid_);
}

template <int D>
void StencilInternalForce<D>::run(StepContext<D>& ctx) {
    auto& s = ctx.state;
    const auto& cps = s.particles;
    const kernels::Stencil<D> st = s.lattice.view();
    const auto lg = grid_of(grid_, st.cells);
    const auto Lam = in<D>(cps.mat(Field::StressCorrection));
    ctx.pool.for_ranges(s.n, [&](Index b, Index e) {
        kernels::stencil_pack<D>(st, Lam.data(), nullptr, D * D, {b, e}, lg.data());
    });
    kernels::MatIn<D> lgc;
    for (int k = 0; k < D * D; ++k) lgc[k] = lg[k];
    const auto beta = in<D>(cps.vec(Field::GradSum));
    const double* V = cps.scalar(Field::Volume);
    const auto f = s.particles.vec(Field::Force).c;
    ctx.for_owned([&](Index b, Index e) { kernels::stencil_internal_force<D>(st, lgc, beta, V, {b, e}, f); });
}

template <int D>
std::size_t StencilInternalForce<D>::bytes() const {
    return bytes_of(grid_);
}

template class LatticeSetup<2>;
template class LatticeSetup<3>;
template class StencilDeformationGradient<2>;
template class StencilDeformationGradient<3>;
template class StencilInternalForce<2>;
template class StencilInternalForce<3>;

}  // namespace ulsph
