#include "ulsph/stages.hpp"

#include "loop_helpers.hpp"
#include "ulsph/kernels/stabilized.hpp"
#include "ulsph/kernels/total_lagrangian.hpp"

#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <cmath>
#include <sstream>
#include <utility>

namespace ulsph {

Material make_material(const MaterialSettings& m) {
    if (m.model == MaterialModel::NeoHookean)
        return kernels::NearlyIncompressibleNeoHookean{m.shear_modulus, m.bulk_modulus};
    return kernels::CompressibleNeoHookean{m.shear_modulus, m.bulk_modulus - 2.0 * m.shear_modulus / 3.0};
}


template <int D>
void NeighbourSearch<D>::run(StepContext<D>& ctx) {
    auto& s = ctx.state;
    const auto& ps = s.particles;
    // The initial configuration is searched once; a moving reference reuses Verlet candidates.
    if (reference_ == Field::InitialPosition)
        build_neighbours<D>(ps.vec(reference_), s.n, ctx.settings.support_radius(), ctx.pool, s.neighbours);
    else
        builder_.build(ps.vec(reference_), s.n, ctx.settings.support_radius(), ctx.pool, s.neighbours);
}

using detail::in;
using detail::pair_lists;

template <int D>
void incremental_gradient(StepContext<D>& ctx, Field reference, bool times_ref_F, MatView<D> out, AlignedBuffer& pack) {
    auto& s = ctx.state;
    const auto& cps = s.particles;
    const auto x = in<D>(cps.vec(Field::Position));
    const auto X = in<D>(cps.vec(reference));
    const auto L = in<D>(cps.mat(Field::Correction));
    const auto Fr = times_ref_F ? in<D>(cps.mat(Field::RefDefGrad)) : kernels::MatIn<D>{};
    const double* w = std::as_const(s.pairs).scalar(Field::PairWeight);
    const auto pl = pair_lists(s.neighbours);
    // Gather records: a neighbour's [x_j, X_j] in one cache line, one vector register.
    constexpr int stride = kernels::gradient_record::stride;
    if (pack.size() != stride * s.n) pack.resize(stride * s.n);
    double* rec = pack.data();
    ctx.pool.for_ranges(s.n, [&](Index b, Index e) {
        kernels::gradient_record::pack_reference<D>(X, {b, e}, rec);
        kernels::gradient_record::pack_positions<D>(x, {b, e}, rec);
    });
    ctx.for_owned([&](Index b, Index e) { kernels::deformation_gradient<D>(pl, w, rec, L, Fr, {b, e}, out.c); });
}

template <int D>
void DeformationGradient<D>::run(StepContext<D>& ctx) {
    auto& s = ctx.state;
    // Updated Lagrangian, first evaluation after a reference update with x = x^r bit for bit (the
    // flag is only a hint): f = I, so F = F^r exactly (the pass would give I to round-off).
    if (updated() && s.positions_at_reference && detail::positions_equal_reference(ctx)) {
        const auto F = s.particles.mat(Field::DefGrad);
        const auto Fr = std::as_const(s.particles).mat(Field::RefDefGrad);
        ctx.pool.for_ranges(s.n, [&](Index b, Index e) {
            for (Index i = b; i < e; ++i) F.set(i, Fr.get(i));
        });
        return;
    }
    incremental_gradient<D>(ctx, ref_, updated(), s.particles.mat(Field::DefGrad), pack_);
}

template <int D>
void StressUpdate<D>::run(StepContext<D>& ctx) {
    auto& s = ctx.state;
    const auto& cps = s.particles;
    const auto F = in<D>(cps.mat(Field::DefGrad));
    const auto L = in<D>(cps.mat(Field::Correction));
    kernels::ReferenceState<D> ref;
    if (updated_) ref = {in<D>(cps.mat(Field::RefDefGrad)), cps.scalar(Field::Volume), cps.scalar(Field::RefVolume)};
    const auto Lambda = s.particles.mat(Field::StressCorrection).c;
    const auto Pout = store_piola_ ? s.particles.mat(Field::Piola).c : kernels::MatOut<D>{};
    // The force stage's records take Lambda (or P^r, stabilized) straight from here once it has made them.
    double* prec = s.stress_record.size() == kernels::force_record::stride * s.n ? s.stress_record.data() : nullptr;
    const auto what = store_piola_ ? kernels::StressRecord::Piola : kernels::StressRecord::Lambda;
    const Index bad = std::visit(
        [&](const auto& law) {
            return ctx.pool.template reduce<Index>(
                s.owned_begin, s.owned_end(), Index(-1),
                [&](Index b, Index e) {
                    return kernels::stress<D>(law, F, L, ref, {b, e}, Lambda, Pout, prec, what);
                },
                [](Index acc, Index part) { return acc >= 0 ? acc : part; });
        },
        material_);
    if (bad >= 0) {
        const double J = cps.mat(Field::DefGrad).get(bad).determinant();
        std::ostringstream why;
        if (std::isfinite(J))
            why << "J = det F = " << J << " <= 0 (the particle is inverted)";
        else
            why << "the deformation gradient is not finite (NaN or infinity)";
        throw make_failure(s, bad, why.str());
    }
}

template <int D>
void InternalForce<D>::run(StepContext<D>& ctx) {
    auto& s = ctx.state;
    const auto& cps = s.particles;
    const auto X = in<D>(cps.vec(ref_));
    const auto Lam = in<D>(cps.mat(Field::StressCorrection));
    const auto beta = in<D>(cps.vec(Field::GradSum));
    const double* V = cps.scalar(vol_);
    const double* w = std::as_const(s.pairs).scalar(Field::PairWeight);
    const auto pl = pair_lists(s.neighbours);
    const auto f = s.particles.vec(Field::Force).c;
    // X is packed once per reference, Lambda then too; StressUpdate writes Lambda on the other steps.
    if (packed_generation_ != s.reference_generation || s.stress_record.size() != pack_stride * s.n) {
        s.stress_record.resize(pack_stride * s.n);
        ctx.pool.for_ranges(s.n, [&](Index b, Index e) {
            kernels::force_record::pack_reference<D>(X, {b, e}, s.stress_record.data());
            kernels::force_record::pack_stress<D>(Lam, {b, e}, s.stress_record.data());
        });
        packed_generation_ = s.reference_generation;
    }
    const double* rec = s.stress_record.data();
    ctx.for_owned([&](Index b, Index e) { kernels::internal_force<D>(pl, w, rec, beta, V, {b, e}, f); });
}

template <int D>
void ApplyExternalForce<D>::run_range(StepContext<D>& ctx, Index begin, Index end) {
    auto& s = ctx.state;
    const auto e = std::as_const(s.particles).vec(Field::ExternalForce);
    const auto f = s.particles.vec(Field::Force);
    for (int a = 0; a < D; ++a)
        for (Index i = begin; i < end; ++i) f.c[a][i] += e.c[a][i];
}

template <int D>
void Kick<D>::run_range(StepContext<D>& ctx, Index begin, Index end) {
    auto& s = ctx.state;
    const auto f = std::as_const(s.particles).vec(Field::Force);
    const double* m = std::as_const(s.particles).scalar(Field::Mass);
    const auto v = s.particles.vec(Field::Velocity);
    // Leap-frog with a variable step: v^{n+1/2} = v^{n-1/2} + (dt^{n-1/2} + dt^{n+1/2}) / 2 a^n.
    const double dt = s.step == 0 ? 0.5 * s.dt : 0.5 * (s.dt_prev + s.dt);
    for (int a = 0; a < D; ++a)
        for (Index i = begin; i < end; ++i) v.c[a][i] += dt * f.c[a][i] / m[i];
}

template <int D>
void Drift<D>::run_range(StepContext<D>& ctx, Index begin, Index end) {
    auto& s = ctx.state;
    const auto v = std::as_const(s.particles).vec(Field::Velocity);
    const auto x = s.particles.vec(Field::Position);
    const double dt = s.dt;
    for (int a = 0; a < D; ++a)
        for (Index i = begin; i < end; ++i) x.c[a][i] += dt * v.c[a][i];
}

template <int D>
void FixedConstraint<D>::constrain(VecView<D> v) const {
    for (Index i : particles_)
        for (int a = 0; a < D; ++a) v.c[a][i] = 0.0;
}

namespace {

/// The part of an ascending list of particles that lies in [begin, end).
std::pair<const Index*, const Index*> in_range(const std::vector<Index>& sorted, Index begin, Index end) {
    const Index* first = std::lower_bound(sorted.data(), sorted.data() + sorted.size(), begin);
    return {first, std::lower_bound(first, sorted.data() + sorted.size(), end)};
}

}  // namespace

template <int D>
void FixedConstraint<D>::constrain(VecView<D> v, Index begin, Index end) const {
    const auto [first, last] = in_range(particles_, begin, end);
    for (const Index* i = first; i != last; ++i)
        for (int a = 0; a < D; ++a) v.c[a][*i] = 0.0;
}

template <int D>
void FixedConstraint<D>::remap(const std::vector<Index>& internal_of_original) {
    for (Index& i : particles_) i = internal_of_original[static_cast<std::size_t>(i)];
    sort();
}

template <int D>
void FixedConstraint<D>::add(const std::vector<Index>& internal) {
    particles_.insert(particles_.end(), internal.begin(), internal.end());
    sort();
}

template <int D>
void SymmetryConstraint<D>::constrain(VecView<D> v) const {
    for (Index i : particles_) {
        const Vec<D> vi = v.get(i);
        v.set(i, vi - vi.dot(normal_) * normal_);
    }
}

template <int D>
void SymmetryConstraint<D>::constrain(VecView<D> v, Index begin, Index end) const {
    const auto [first, last] = in_range(particles_, begin, end);
    for (const Index* i = first; i != last; ++i) {
        const Vec<D> vi = v.get(*i);
        v.set(*i, vi - vi.dot(normal_) * normal_);
    }
}

template <int D>
void SymmetryConstraint<D>::remap(const std::vector<Index>& internal_of_original) {
    for (Index& i : particles_) i = internal_of_original[static_cast<std::size_t>(i)];
    std::sort(particles_.begin(), particles_.end());
}

#define ULSPH_INSTANTIATE(D)                  \
    template void incremental_gradient<D>(StepContext<D>&, Field, bool, MatView<D>, AlignedBuffer&); \
    template class NeighbourSearch<D>;        \
    template class DeformationGradient<D>;    \
    template class StressUpdate<D>;           \
    template class InternalForce<D>;          \
    template class ApplyExternalForce<D>;     \
    template class Kick<D>;                   \
    template class Drift<D>;                  \
    template class FixedConstraint<D>;        \
    template class SymmetryConstraint<D>;
ULSPH_INSTANTIATE(2)
ULSPH_INSTANTIATE(3)
#undef ULSPH_INSTANTIATE

}  // namespace ulsph
