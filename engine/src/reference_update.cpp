// The updated Lagrangian's reference (METHOD.md section 5): the initial reference at set-up and
// the plain reference update (the filtered one is filtered_reference.cpp): x^r = x, F^r = F,
// V^r = det F V^0.
#include "ulsph/stages.hpp"

#include <utility>

namespace ulsph {

template <int D>
void ReferenceInit<D>::run(StepContext<D>& ctx) {
    auto& ps = ctx.state.particles;
    const auto X = std::as_const(ps).vec(Field::InitialPosition);
    const double* V = std::as_const(ps).scalar(Field::Volume);
    const auto xr = ps.vec(Field::RefPosition);
    const auto Fr = ps.mat(Field::RefDefGrad);
    double* Vr = ps.scalar(Field::RefVolume);
    for (Index i = 0; i < ctx.state.n; ++i) {
        xr.set(i, X.get(i));
        Fr.set(i, Mat<D>::Identity());
        Vr[i] = V[i];
    }
    ++ctx.state.reference_generation;
    ctx.state.positions_at_reference = true;
}

template <int D>
void ReferenceUpdate<D>::run(StepContext<D>& ctx) {
    auto& s = ctx.state;
    auto& ps = s.particles;
    const auto x = std::as_const(ps).vec(Field::Position);
    const auto F = std::as_const(ps).mat(Field::DefGrad);
    const double* V = std::as_const(ps).scalar(Field::Volume);
    const auto xr = ps.vec(Field::RefPosition);
    const auto Fr = ps.mat(Field::RefDefGrad);
    double* Vr = ps.scalar(Field::RefVolume);
    ctx.pool.for_ranges(s.n, [&](Index b, Index e) {
        for (Index i = b; i < e; ++i) {
            const Mat<D> Fi = F.get(i);
            xr.set(i, x.get(i));
            Fr.set(i, Fi);
            Vr[i] = Fi.determinant() * V[i];
        }
    });
    ++s.reference_generation;
    s.positions_at_reference = true;
}

template class ReferenceInit<2>;
template class ReferenceInit<3>;
template class ReferenceUpdate<2>;
template class ReferenceUpdate<3>;

}  // namespace ulsph
