// The stages of a lattice body (ARCHITECTURE.md, "Lattice stencils"), total Lagrangian and the
// stabilized operator without updates: they hand particle ranges of the pool to the stencil
// kernels of kernels/stencil.hpp and kernels/stabilized_stencil.hpp.
#include "ulsph/kernels/stabilized_stencil.hpp"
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
    const kernels::CorrectionOptions opt{hessian_, ctx.settings.stabilization_component(),
                                         KernelCorrection<D>::min_condition_ratio};
    kernels::CorrectionOutputs<D> out;
    out.L = ps.mat(Field::Correction).c;
    out.beta = ps.vec(Field::GradSum).c;
    if (hessian_) {
        out.Ah = ps.mat(Field::HessianA).c;
        out.Lh = ps.vec(Field::CorrectedH).c;
        out.self = ps.vec(Field::HessianSelf).c;
    }
    out.condition = condition.data();
    // Every particle of a part (ghosts too): the force reads a ghost's beta nowhere, but its L
    // would otherwise be left zero (a ghost's l, which the stabilized Q pass reads, comes by exchange).
    ctx.pool.for_ranges(s.n, [&](Index b, Index e) {
        kernels::stencil_correction<D>(st, s.lattice.particle_of_cell(), opt, {b, e}, out, neighbours.data());
    });
    // The own particles' (a part's ghosts have part of their neighbours).
    std::int64_t pairs = 0;
    const std::vector<IndexRange> all{{0, s.n}};
    for (const IndexRange& r : s.is_part() ? s.owned : all)
        pairs = std::accumulate(neighbours.begin() + r.begin, neighbours.begin() + r.end, pairs);
    s.lattice.set_neighbour_pairs(pairs, s.own_count());
    const Index bad = detail::first_owned_failure(ctx, [&](Index i) {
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

template <int D>
std::size_t StabilizedStencilGrids<D>::bytes() const {
    return bytes_of(f0) + bytes_of(P) + bytes_of(lam) + bytes_of(gam) + bytes_of(l);
}

namespace {

/// The particles of a part that are not its own (none on one process): State::ghosts.
template <int D, class Body>
void for_ghosts(StepContext<D>& ctx, Body&& body) {
    for (const IndexRange& r : ctx.state.ghosts) ctx.pool.for_ranges(r.begin, r.end, body);
}

template <std::size_t N>
std::array<const double*, N> const_grid(const std::array<double*, N>& g) {
    std::array<const double*, N> out{};
    for (std::size_t k = 0; k < N; ++k) out[k] = g[k];
    return out;
}

}  // namespace

template <int D>
void StencilStabilizedIncrement<D>::run(StepContext<D>& ctx) {
    auto& s = ctx.state;
    const auto& cps = s.particles;
    const kernels::Stencil<D> st = s.lattice.view();
    const auto ug = grid_of(u_, st.cells);
    const auto f0g = grid_of(grids_->f0, st.cells);
    const auto x = in<D>(cps.vec(Field::Position));
    const auto X = in<D>(cps.vec(Field::InitialPosition));
    ctx.pool.for_ranges(s.n, [&](Index b, Index e) { kernels::stencil_pack<D>(st, x.data(), X.data(), D, {b, e}, ug.data()); });
    const auto beta = in<D>(cps.vec(Field::GradSum));
    const auto L = in<D>(cps.mat(Field::Correction));
    const auto Ah = in<D>(cps.mat(Field::HessianA));
    const auto self = in<D>(cps.vec(Field::HessianSelf));
    const double* V = cps.scalar(Field::Volume);
    const auto f0 = s.particles.mat(Field::IncDefGrad0).c;
    const auto F = s.particles.mat(Field::DefGrad).c;
    const double eta = ctx.settings.eta, hc = ctx.settings.stabilization_component();
    ctx.for_owned([&](Index b, Index e) {
        kernels::stabilized_stencil_increment<D>(st, const_grid(ug), beta, L, Ah, self, V, eta, hc, {b, e}, f0, f0g, F);
    });
}

template <int D>
std::size_t StencilStabilizedIncrement<D>::bytes() const {
    return bytes_of(u_) + grids_->bytes();
}

template <int D>
void StencilStabilizedDeformationGradient<D>::run(StepContext<D>& ctx) {
    auto& s = ctx.state;
    const auto& cps = s.particles;
    const kernels::Stencil<D> st = s.lattice.view();
    const auto f0g = grid_of(grids_->f0, st.cells);
    const auto f0 = in<D>(cps.mat(Field::IncDefGrad0));
    for_ghosts(ctx, [&](Index b, Index e) { kernels::stencil_pack<D>(st, f0.data(), nullptr, D * D, {b, e}, f0g.data()); });
    const auto beta = in<D>(cps.vec(Field::GradSum));
    const auto l = in<D>(cps.vec(Field::CorrectedH));
    const auto F = s.particles.mat(Field::DefGrad).c;
    const double eta = ctx.settings.eta;
    ctx.for_owned([&](Index b, Index e) {
        kernels::stabilized_stencil_gradient<D>(st, const_grid(f0g), beta, l, eta, {b, e}, F);
    });
}

template <int D>
void StencilStabilizedStressFactor<D>::run(StepContext<D>& ctx) {
    auto& s = ctx.state;
    const auto& cps = s.particles;
    const kernels::Stencil<D> st = s.lattice.view();
    auto& gr = *grids_;
    const auto Pg = grid_of(gr.P, st.cells);
    const auto lg = grid_of(gr.l, st.cells);
    const auto lamg = grid_of(gr.lam, st.cells);
    const auto gamg = grid_of(gr.gam, st.cells);
    const auto P = in<D>(cps.mat(Field::Piola));
    const auto l = in<D>(cps.vec(Field::CorrectedH));
    // l is the reference's (a part's ghosts' by the set-up's exchange, after the correction): once.
    const bool pack_l = !gr.l_packed;
    ctx.pool.for_ranges(s.n, [&](Index b, Index e) {
        kernels::stencil_pack<D>(st, P.data(), nullptr, D * D, {b, e}, Pg.data());
        if (pack_l) kernels::stencil_pack<D>(st, l.data(), nullptr, D, {b, e}, lg.data());
    });
    gr.l_packed = true;
    const auto beta = in<D>(cps.vec(Field::GradSum));
    const auto L = in<D>(cps.mat(Field::Correction));
    const auto Ah = in<D>(cps.mat(Field::HessianA));
    const double* V = cps.scalar(Field::Volume);
    kernels::MatOut<D> lam{}, gam{};
    if (exchanged_) lam = s.particles.mat(Field::StabilizedStress).c, gam = s.particles.mat(Field::HessianStress).c;
    const double eta = ctx.settings.eta;
    ctx.for_owned([&](Index b, Index e) {
        kernels::stabilized_stencil_stress_factor<D>(st, const_grid(Pg), const_grid(lg), beta, L, Ah, V, eta, {b, e},
                                                     lamg, gamg, lam, gam);
    });
}

template <int D>
void StencilStabilizedForce<D>::run(StepContext<D>& ctx) {
    auto& s = ctx.state;
    const auto& cps = s.particles;
    const kernels::Stencil<D> st = s.lattice.view();
    auto& gr = *grids_;
    const auto Pg = grid_of(gr.P, st.cells);
    const auto lamg = grid_of(gr.lam, st.cells);
    const auto gamg = grid_of(gr.gam, st.cells);
    if (exchanged_) {
        const auto lam = in<D>(cps.mat(Field::StabilizedStress));
        const auto gam = in<D>(cps.mat(Field::HessianStress));
        for_ghosts(ctx, [&](Index b, Index e) {
            kernels::stencil_pack<D>(st, lam.data(), nullptr, D * D, {b, e}, lamg.data());
            kernels::stencil_pack<D>(st, gam.data(), nullptr, D * D, {b, e}, gamg.data());
        });
    }
    const auto beta = in<D>(cps.vec(Field::GradSum));
    const auto self = in<D>(cps.vec(Field::HessianSelf));
    const double* V = cps.scalar(Field::Volume);
    const auto f = s.particles.vec(Field::Force).c;
    const double eta = ctx.settings.eta, hc = ctx.settings.stabilization_component();
    ctx.for_owned([&](Index b, Index e) {
        kernels::stabilized_stencil_force<D>(st, const_grid(lamg), const_grid(gamg), const_grid(Pg), beta, self, V, eta, hc,
                                             {b, e}, f);
    });
}

template class LatticeSetup<2>;
template class LatticeSetup<3>;
template class StencilDeformationGradient<2>;
template class StencilDeformationGradient<3>;
template class StencilInternalForce<2>;
template class StencilInternalForce<3>;
template struct StabilizedStencilGrids<2>;
template struct StabilizedStencilGrids<3>;
template class StencilStabilizedIncrement<2>;
template class StencilStabilizedIncrement<3>;
template class StencilStabilizedDeformationGradient<2>;
template class StencilStabilizedDeformationGradient<3>;
template class StencilStabilizedStressFactor<2>;
template class StencilStabilizedStressFactor<3>;
template class StencilStabilizedForce<2>;
template class StencilStabilizedForce<3>;

}  // namespace ulsph
