// The stages of the quadratic-exact Hessian difference (METHOD.md section 6.2): the weights at
// reference updates, the stabilized F's two passes and the stabilized force's two. Each hands
// particle ranges of the pool to its kernel of kernels/quadratic.hpp, where the formulas and
// their notation are.
#include "ulsph/kernels/quadratic.hpp"
#include "ulsph/stages.hpp"

#include "loop_helpers.hpp"

#include <sstream>
#include <utility>

namespace ulsph {

template <int D>
void QuadraticCorrection<D>::run(StepContext<D>& ctx) {
    static_assert(basis == kernels::quadratic_basis<D>);
    auto& s = ctx.state;
    auto& nl = s.neighbours;
    build_reverse_pairs(nl, ctx.pool);
    s.pairs.allocate_for_overwrite(Field::QuadGrad, nl.pairs());
    s.pairs.allocate_for_overwrite(Field::QuadHessH, nl.pairs());
    const auto& cps = s.particles;
    const auto X = detail::in<D>(cps.vec(Field::RefPosition));
    const double* V = cps.scalar(Field::RefVolume);
    const auto L = detail::in<D>(cps.mat(Field::Correction));
    const auto ell = s.particles.vec(Field::CorrectedH).c;
    const auto G2 = s.pairs.vec(Field::QuadGrad).c;
    const auto H2h = s.pairs.vec(Field::QuadHessH).c;
    const auto pl = detail::pair_lists(nl);
    const kernels::Kernel<D> kernel(ctx.settings.kernel, ctx.settings.smoothing_length());
    const double hc = ctx.settings.stabilization_component();
    std::vector<double> condition(static_cast<std::size_t>(s.n), 1.0);
    // Own particles only: a distributed body's ghosts have part of their neighbours (exchanges fill them).
    ctx.for_owned([&](Index b, Index e) {
        kernels::quadratic_weights<D>(kernel, pl, X, V, L, hc, min_condition_ratio, {b, e}, G2, H2h, ell,
                                      condition.data());
    });
    const Index bad = detail::first_failure(ctx.pool, s.owned_begin, s.owned_end(), [&](Index i) {
        return !(condition[static_cast<std::size_t>(i)] > min_condition_ratio);
    });
    if (bad >= 0) {
        std::ostringstream why;
        why << "the quadratic moment matrix is singular or ill-conditioned (eigenvalue ratio "
            << condition[static_cast<std::size_t>(bad)] << ", " << (nl.end(bad) - nl.begin(bad))
            << " neighbours) in the reference configuration: too few or coplanar neighbours for "
               "formulation.hessian = \"quadratic\" (raise discretization.h_over_dx, or use \"paper\")";
        throw make_failure(s, bad, why.str());
    }
}

template <int D>
void QuadraticStabilizedIncrement<D>::run(StepContext<D>& ctx) {
    auto& s = ctx.state;
    const auto& cps = s.particles;
    const auto x = detail::in<D>(cps.vec(Field::Position));
    const auto G2 = detail::in<D>(std::as_const(s.pairs).vec(Field::QuadGrad));
    const auto pl = detail::pair_lists(s.neighbours);
    const auto f0 = s.particles.mat(Field::IncDefGrad0);
    const auto f2 = s.particles.mat(Field::IncDefGrad2).c;
    // Pass 1: the plain f0 (shared loop) and f2 (the quadratic weights' gradient of x), own particles.
    incremental_gradient<D>(ctx, Field::RefPosition, false, f0, pack_);
    ctx.for_owned([&](Index b, Index e) { kernels::quadratic_increment<D>(pl, G2, x, {b, e}, f2); });
}

template <int D>
void QuadraticStabilizedDeformationGradient<D>::run(StepContext<D>& ctx) {
    auto& s = ctx.state;
    const auto& cps = s.particles;
    const auto x = detail::in<D>(cps.vec(Field::Position));
    const auto X = detail::in<D>(cps.vec(Field::RefPosition));
    const auto ell = detail::in<D>(cps.vec(Field::CorrectedH));
    const auto Fr = detail::in<D>(cps.mat(Field::RefDefGrad));
    const auto f0 = detail::in<D>(cps.mat(Field::IncDefGrad0));
    const auto f2 = detail::in<D>(cps.mat(Field::IncDefGrad2));
    const double* w = std::as_const(s.pairs).scalar(Field::PairWeight);
    const auto H2h = detail::in<D>(std::as_const(s.pairs).vec(Field::QuadHessH));
    const auto pl = detail::pair_lists(s.neighbours);
    const auto F = s.particles.mat(Field::DefGrad).c;
    const double eta = ctx.settings.eta;
    // Pass 2: f = f0 + eta [...] (the bracket of H2 and f2), F = f F^r.
    ctx.for_owned([&](Index b, Index e) {
        kernels::quadratic_gradient<D>(pl, w, H2h, x, X, ell, f0, f2, Fr, eta, {b, e}, F);
    });
}

template <int D>
void QuadraticStabilizedStressFactor<D>::run(StepContext<D>& ctx) {
    auto& s = ctx.state;
    const auto& cps = s.particles;
    const auto X = detail::in<D>(cps.vec(Field::RefPosition));
    const double* V = cps.scalar(Field::RefVolume);
    const auto P = detail::in<D>(cps.mat(Field::Piola));
    const auto ell = detail::in<D>(cps.vec(Field::CorrectedH));
    const auto beta = detail::in<D>(cps.vec(Field::GradSum));
    const double* w = std::as_const(s.pairs).scalar(Field::PairWeight);
    const auto pl = detail::pair_lists(s.neighbours);
    // Q (D x D per particle) lives in State::force_record, which a distributed body exchanges.
    if (s.force_record.size() != static_cast<Index>(D * D) * s.n) s.force_record.resize(D * D * s.n);
    double* Q = s.force_record.data();
    ctx.for_owned([&](Index b, Index e) { kernels::quadratic_stress_factor<D>(pl, w, X, V, P, ell, beta, {b, e}, Q); });
}

template <int D>
void QuadraticStabilizedForce<D>::run(StepContext<D>& ctx) {
    static_assert(sizeof(Index) == sizeof(std::int64_t));
    auto& s = ctx.state;
    const auto& cps = s.particles;
    const auto X = detail::in<D>(cps.vec(Field::RefPosition));
    const double* V = cps.scalar(Field::RefVolume);
    const auto P = detail::in<D>(cps.mat(Field::Piola));
    const auto L = detail::in<D>(cps.mat(Field::Correction));
    const auto beta = detail::in<D>(cps.vec(Field::GradSum));
    const double* w = std::as_const(s.pairs).scalar(Field::PairWeight);
    const auto G2 = detail::in<D>(std::as_const(s.pairs).vec(Field::QuadGrad));
    const auto H2h = detail::in<D>(std::as_const(s.pairs).vec(Field::QuadHessH));
    const auto pl = detail::pair_lists(s.neighbours);
    const std::int64_t* rev = s.neighbours.reverse.data();
    const auto f = s.particles.vec(Field::Force).c;
    const double eta = ctx.settings.eta;
    const double* Q = s.force_record.data();
    // Pass 2, gathered at j.
    ctx.for_owned([&](Index b, Index e) {
        kernels::quadratic_force<D>(pl, rev, w, G2, H2h, X, V, P, L, beta, Q, eta, {b, e}, f);
    });
}

template class QuadraticCorrection<2>;
template class QuadraticCorrection<3>;
template class QuadraticStabilizedIncrement<2>;
template class QuadraticStabilizedIncrement<3>;
template class QuadraticStabilizedDeformationGradient<2>;
template class QuadraticStabilizedDeformationGradient<3>;
template class QuadraticStabilizedStressFactor<2>;
template class QuadraticStabilizedStressFactor<3>;
template class QuadraticStabilizedForce<2>;
template class QuadraticStabilizedForce<3>;

}  // namespace ulsph
