// Kernel and Hessian corrections (METHOD.md sections 3 and 6): the stage hands particle ranges of
// the pool to the pure kernel of kernels/correction.hpp (or, with simd = false, to its scalar
// reference) and reports the first rejected particle.
#include "ulsph/kernels/correction.hpp"
#include "ulsph/kernels/correction_reference.hpp"
#include "ulsph/stages.hpp"

#include "loop_helpers.hpp"

#include <sstream>
#include <utility>

namespace ulsph {

template <int D>
void KernelCorrection<D>::run(StepContext<D>& ctx) {
    static_assert(sizeof(NeighbourIndex) == sizeof(std::uint32_t) && sizeof(Index) == sizeof(std::int64_t));
    auto& s = ctx.state;
    const auto& nl = s.neighbours;
    auto& ps = s.particles;
    s.pairs.allocate_for_overwrite(Field::PairWeight, nl.pairs());
    if (o_.hessian) s.pairs.allocate_for_overwrite(Field::HessianPairWeight, nl.pairs());
    std::vector<double> condition(static_cast<std::size_t>(s.n), 1.0);
    const kernels::Kernel<D> kernel(ctx.settings.kernel, ctx.settings.smoothing_length());
    const kernels::PairLists pl{nl.offsets.data(), nl.indices.data()};
    const auto X = std::as_const(ps).vec(o_.reference).c;
    const double* V = std::as_const(ps).scalar(o_.volume);
    double* w = s.pairs.scalar(Field::PairWeight);
    double* wa = o_.hessian ? s.pairs.scalar(Field::HessianPairWeight) : nullptr;
    const kernels::CorrectionOptions opt{o_.hessian, ctx.settings.stabilization_component(), min_condition_ratio};
    kernels::CorrectionOutputs<D> out;
    out.L = ps.mat(Field::Correction).c;
    out.beta = ps.vec(Field::GradSum).c;
    if (o_.hessian) {
        out.Ah = ps.mat(Field::HessianA).c;
        out.Lh = ps.vec(Field::CorrectedH).c;
        out.self = ps.vec(Field::HessianSelf).c;
    }
    out.condition = condition.data();
    ctx.for_owned([&](Index b, Index e) {
        if (o_.simd)
            kernels::kernel_correction<D>(kernel, pl, X, V, opt, {b, e}, w, wa, out);
        else
            kernels::reference::kernel_correction<D>(kernel, pl, X, V, opt, {b, e}, w, wa, out);
    });
    // Coincident particles (r = 0) or neighbours that do not span the space: a malformed body.
    const Index bad = detail::first_failure(ctx.pool, s.owned_begin, s.owned_end(), [&](Index i) {
        return !(condition[static_cast<std::size_t>(i)] > min_condition_ratio);
    });
    if (bad >= 0) {
        std::ostringstream why;
        why << "the moment matrix is singular or ill-conditioned (eigenvalue ratio "
            << condition[static_cast<std::size_t>(bad)] << ", " << (nl.end(bad) - nl.begin(bad))
            << " neighbours) in the " << (o_.reference == Field::InitialPosition ? "initial" : "reference")
            << " configuration: the particle's neighbours do not span the space "
               "(raise discretization.h_over_dx, or update the reference less often)";
        throw make_failure(s, bad, why.str());
    }
}

template class KernelCorrection<2>;
template class KernelCorrection<3>;

}  // namespace ulsph
