// HourglassForce (stages.hpp): the pair force of kernels/hourglass.hpp over the CSR lists, or over a
// lattice body's offsets (kernels/stencil.hpp), its coefficients once per reference, and the energy
// it takes out.
#include "loop_helpers.hpp"
#include "ulsph/kernels/hourglass.hpp"
#include "ulsph/kernels/stencil.hpp"
#include "ulsph/stages.hpp"

#include <algorithm>
#include <stdexcept>

namespace ulsph {

using detail::in;
using detail::pair_lists;

template <int D>
void HourglassForce<D>::run(StepContext<D>& ctx) {
    auto& s = ctx.state;
    if (ctx.distribution && plain_)  // comm::distributed_unavailable refuses it before the set-up
        throw std::logic_error("HourglassForce: the plain gradient's term is not distributed");
    const auto& cps = std::as_const(s.particles);
    const auto X = in<D>(cps.vec(Field::InitialPosition));
    const auto x = in<D>(cps.vec(Field::Position));
    const auto F = in<D>(cps.mat(Field::DefGrad));
    const double* V = cps.scalar(Field::Volume);
    const std::size_t n = static_cast<std::size_t>(s.n);
    const kernels::Stencil<D> st = stencil_ ? s.lattice.view() : kernels::Stencil<D>{};
    const auto pl = pair_lists(s.neighbours);
    const std::size_t coefficients = stencil_ ? static_cast<std::size_t>(st.taps()) : s.neighbours.indices.size();
    if (generation_ != s.reference_generation || c_.size() != coefficients) {
        c_.assign(coefficients, 0.0);
        const kernels::Kernel<D> kernel(ctx.settings.kernel, ctx.settings.smoothing_length());
        const double modulus = ctx.settings.hourglass * ctx.settings.material.shear_modulus;
        if (stencil_) {
            // A lattice body's volumes are all equal (lattice.hpp): c_o = alpha mu V^2 W(r_o) / r_o^2.
            const double V2 = s.n > 0 ? V[0] * V[0] : 0.0;
            for (std::size_t t = 0; t < coefficients; ++t)
                c_[t] = modulus * V2 * kernel.value(st.r[t]) / (st.r[t] * st.r[t]);
        } else {
            ctx.pool.for_ranges(s.n, [&](Index b, Index e) {
                kernels::hourglass_coefficients<D>(pl, kernel, X, V, modulus, {b, e}, c_.data());
            });
        }
        if (stencil_) {
            occupied_.resize(st.cells);
            kernels::stencil_occupancy<D>(st, s.lattice.particle_of_cell(), occupied_.data());
        }
        generation_ = s.reference_generation;
        hg_.assign(D * n, 0.0);
        hg_prev_.assign(D * n, 0.0);
        x_prev_.assign(D * n, 0.0);
        step_ = -1;
    }
    kernels::MatIn<D> Fg = F;
    if (plain_) {
        // gamma's F from the plain corrected gradient: F_i = [sum_j w_ij (x_j - x_i) (x) dX_ij] L_i.
        constexpr int G = kernels::gradient_record::stride;
        const bool fresh = gradient_record_.size() != static_cast<Index>(G * n);
        if (fresh) gradient_record_.resize(static_cast<Index>(G * n));
        kernels::MatOut<D> Fo{};
        for (int k = 0; k < D * D; ++k) {
            if (plain_F_[k].size() != s.n) plain_F_[k].resize(s.n);
            Fo[k] = plain_F_[k].data();
            Fg[k] = plain_F_[k].data();
        }
        const double* w = std::as_const(s.pairs).scalar(Field::PairWeight);
        const auto L = in<D>(cps.mat(Field::Correction));
        ctx.pool.for_ranges(s.n, [&](Index b, Index e) {
            if (fresh) kernels::gradient_record::pack_reference<D>(X, {b, e}, gradient_record_.data());
            kernels::gradient_record::pack_positions<D>(x, {b, e}, gradient_record_.data());
        });
        ctx.pool.for_ranges(s.n, [&](Index b, Index e) {
            kernels::deformation_gradient<D>(pl, w, gradient_record_.data(), L, kernels::MatIn<D>{}, {b, e}, Fo);
        });
    }
    kernels::VecOut<D> hg{};
    for (int a = 0; a < D; ++a) hg[a] = hg_.data() + a * n;
    const auto f = s.particles.vec(Field::Force).c;
    if (stencil_) {
        // x and F of every particle into the stencil's grids, then the force of the own particles.
        for (auto& g : grid_)
            if (g.size() != st.cells) g.resize(st.cells);
        std::array<double*, D + D * D> grid{};
        for (int k = 0; k < D + D * D; ++k) grid[k] = grid_[k].data();
        ctx.pool.for_ranges(s.n, [&](Index b, Index e) {
            kernels::stencil_pack<D>(st, x.data(), nullptr, D, {b, e}, grid.data());
            kernels::stencil_pack<D>(st, Fg.data(), nullptr, D * D, {b, e}, grid.data() + D);
        });
        kernels::VecIn<D> xg;
        kernels::MatIn<D> Fgg;
        for (int a = 0; a < D; ++a) xg[a] = grid[a];
        for (int k = 0; k < D * D; ++k) Fgg[k] = grid[D + k];
        ctx.for_owned([&](Index b, Index e) {
            kernels::stencil_hourglass_force<D>(st, occupied_.data(), c_.data(), xg, Fgg, {b, e}, f, hg);
        });
    } else {
        constexpr int S = kernels::hourglass_record::stride<D>;
        if (record_.size() != static_cast<Index>(S * n)) record_.resize(static_cast<Index>(S * n));
        ctx.pool.for_ranges(s.n, [&](Index b, Index e) { kernels::hourglass_record::pack<D>(x, X, Fg, {b, e}, record_.data()); });
        ctx.for_owned([&](Index b, Index e) { kernels::hourglass_force<D>(pl, c_.data(), record_.data(), {b, e}, f, hg); });
    }
    // The work of the term over the last step, 1/2 (f^{n-1} + f^n) . (x^n - x^{n-1}), from the
    // first evaluation of each step (the time-step bound's evaluations at perturbed positions
    // come after it in the same step, and a restarted Evaluate in a step is the same state).
    if (s.step == step_) return;
    // Each own particle's share of the work, accumulated per particle (State::hourglass_work:
    // Solver::hourglass_energy sums it exactly when asked, so its bits are the same on any number
    // of threads and processes, and a step does no reduction); then x^n kept as the next step's
    // x^{n-1}.
    if (s.hourglass_work.size() != n) s.hourglass_work.assign(n, 0.0);
    double* w = s.hourglass_work.data();
    const bool first = step_ < 0;
    ctx.for_owned([&](Index b, Index e) {
        for (int a = 0; a < D; ++a) {
            const double* xa = x[a];
            const double* h0 = hg_prev_.data() + a * n;
            const double* h1 = hg_.data() + a * n;
            double* xp = x_prev_.data() + a * n;
            if (!first)
                for (Index i = b; i < e; ++i) w[i] += 0.5 * (h0[i] + h1[i]) * (xa[i] - xp[i]);
            std::copy(xa + b, xa + e, xp + b);
        }
    });
    hg_prev_.swap(hg_);
    step_ = s.step;
}

template <int D>
std::size_t HourglassForce<D>::bytes() const {
    std::size_t b = sizeof(double) * (c_.size() + hg_.size() + hg_prev_.size() + x_prev_.size()) + record_.bytes() +
                    gradient_record_.bytes() + occupied_.bytes();
    for (const auto& g : grid_) b += g.bytes();
    for (const auto& g : plain_F_) b += g.bytes();
    return b;
}

template class HourglassForce<2>;
template class HourglassForce<3>;

}  // namespace ulsph
