// The filtered reference update and the rebase of F^r (METHOD_STUDY.md, "filtered reference").
// Why: rebuilding the weights on the current positions makes them respond to short-wavelength
// perturbations, which under prestress is a negative geometric stiffness (the tensile and
// compressive instability of Eulerian-kernel SPH; tools/linear_stability). Taking the reference
// geometry from a filter that keeps affine motion exactly and removes most zig-zag content leaves
// that content as displacement, which the stabilization keeps seeing as strain across updates.
#include "ulsph/stages.hpp"

#include "loop_helpers.hpp"
#include "ulsph/kernels/reference_filter.hpp"

#include <Eigen/LU>
#include <sstream>
#include <utility>

namespace ulsph {

template <int D>
void FilteredReferenceUpdate<D>::run(StepContext<D>& ctx) {
    auto& s = ctx.state;
    const auto& nl = s.neighbours;
    auto& ps = s.particles;
    const auto x = std::as_const(ps).vec(Field::Position);
    const auto F = std::as_const(ps).mat(Field::DefGrad);
    const double* V0 = std::as_const(ps).scalar(Field::Volume);
    const auto xr = std::as_const(ps).vec(Field::RefPosition);
    const double* Vr = std::as_const(ps).scalar(Field::RefVolume);
    const kernels::Kernel<D> kernel(ctx.settings.kernel, ctx.settings.smoothing_length());
    for (auto& c : filtered_) c.resize(static_cast<std::size_t>(s.n));
    kernels::VecOut<D> out;
    for (int k = 0; k < D; ++k) out[k] = filtered_[k].data();
    // The filter of the current positions over the old reference (kernels/reference_filter.hpp); a
    // particle whose old neighbours do not span the space keeps its position, and the corrections
    // on the new reference then report it if it is still isolated.
    const auto pl = detail::pair_lists(nl);
    ctx.pool.for_ranges(s.n, [&](Index b, Index e) {
        kernels::reference_filter<D>(kernel, pl, detail::in<D>(x), detail::in<D>(xr), Vr, {b, e}, out);
    });
    const auto xr_out = ps.vec(Field::RefPosition);
    const auto Fr = ps.mat(Field::RefDefGrad);
    double* Vr_out = ps.scalar(Field::RefVolume);
    ctx.pool.for_ranges(s.n, [&](Index b, Index e) {
        for (Index i = b; i < e; ++i) {
            for (int k = 0; k < D; ++k) xr_out.c[k][i] = filtered_[k][static_cast<std::size_t>(i)];
            const Mat<D> Fi = F.get(i);
            Fr.set(i, Fi);
            Vr_out[i] = Fi.determinant() * V0[i];
        }
    });
    ++s.reference_generation;
    s.positions_at_reference = false;  // x^r is the filtered x
}

template <int D>
void ReferenceRebase<D>::run(StepContext<D>& ctx) {
    auto& s = ctx.state;
    auto& ps = s.particles;
    const auto Fr = ps.mat(Field::RefDefGrad);
    const auto Fout = ps.mat(Field::DefGrad);
    F_.resize(static_cast<std::size_t>(D * D * s.n));
    for (Index i = 0; i < s.n; ++i) {
        const Mat<D> Fi = Fr.get(i);  // F before the update (FilteredReferenceUpdate put it there)
        for (int a = 0; a < D * D; ++a) F_[static_cast<std::size_t>(D * D * i + a)] = Fi(a / D, a % D);
        Fr.set(i, Mat<D>::Identity());
    }
    gradient_->run(ctx);  // DefGrad = f_u, the increment relative to the filtered reference
    const Index bad = detail::first_failure(ctx.pool, s.n, [&](Index i) {
        const double J = Fout.get(i).determinant();
        return !(J > 0.0) || !std::isfinite(J);
    });
    if (bad >= 0)
        throw make_failure(s, bad, "the filtered reference update gives det f = " +
                                       std::to_string(Fout.get(bad).determinant()) +
                                       " <= 0 (formulation.reference = \"filtered\")");
    ctx.pool.for_ranges(s.n, [&](Index b, Index e) {
        for (Index i = b; i < e; ++i) {
            Mat<D> F;
            for (int a = 0; a < D * D; ++a) F(a / D, a % D) = F_[static_cast<std::size_t>(D * D * i + a)];
            Fr.set(i, Fout.get(i).inverse() * F);
            Fout.set(i, F);
        }
    });
}

template class FilteredReferenceUpdate<2>;
template class FilteredReferenceUpdate<3>;
template class ReferenceRebase<2>;
template class ReferenceRebase<3>;

}  // namespace ulsph
