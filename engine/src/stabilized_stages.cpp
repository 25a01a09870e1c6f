// The stages of the stabilized updated Lagrangian's Hessian difference in the paper's form: the
// stabilized F and forces (METHOD.md section 6; paper eq. 17-20), in two passes each, handing
// particle ranges to the kernels of kernels/stabilized.hpp. Notation as in stages.hpp, with the
// reference configuration x^r, V^r: dX_ij = x^r_i - x^r_j, w_ij = V_j W'/r,
// wa_ij = V_j (W'' - W'/r)/r^2, l_i = L_i h, Ah_i = A_i h, so that
//   g_j(x_i) = L_i w_ij dX_ij,
//   Hhat_j(x_i) h = wa_ij (dX_ij . h) dX_ij + w_ij h + V_j Ah_i dX_ij   (j != i).
#include "ulsph/stages.hpp"

#include "loop_helpers.hpp"
#include "ulsph/kernels/stabilized.hpp"

#include <utility>

namespace ulsph {

template <int D>
void StabilizedIncrement<D>::run(StepContext<D>& ctx) {
    auto& s = ctx.state;
    const auto& cps = s.particles;
    const auto f0 = s.particles.mat(Field::IncDefGrad0);
    // The first evaluation after a reference update, x = x^r exactly (checked bit for bit, the
    // flag is only a hint): the incremental gradient of a zero displacement is f0 = f = I, so
    // F = F^r (StabilizedDeformationGradient). Computing it would give I only to round-off, so
    // results differ at round-off from the full passes.
    if (s.positions_at_reference && detail::positions_equal_reference(ctx)) {
        ctx.pool.for_ranges(s.n, [&](Index b, Index e) {
            for (Index i = b; i < e; ++i) f0.set(i, Mat<D>::Identity());
        });
        return;
    }
    const auto x = detail::in<D>(cps.vec(Field::Position));
    const auto Xr = detail::in<D>(cps.vec(Field::RefPosition));
    const double* Vr = cps.scalar(Field::RefVolume);
    const auto L = detail::in<D>(cps.mat(Field::Correction));
    const double* w = std::as_const(s.pairs).scalar(Field::PairWeight);
    const auto pl = detail::pair_lists(s.neighbours);
    namespace gr = kernels::gradient_record;
    namespace sr = kernels::stabilized_gradient_record;
    // x^r and V^r are packed once per reference; x and f0 every step.
    const bool repack = packed_generation_ != s.reference_generation || s.gradient_record.size() != sr::stride * s.n ||
                        pack1_.size() != gr::stride * s.n;
    if (repack) {
        pack1_.resize(gr::stride * s.n);
        s.gradient_record.resize(sr::stride * s.n);
        ctx.pool.for_ranges(s.n, [&](Index b, Index e) {
            gr::pack_reference<D>(Xr, {b, e}, pack1_.data());
            sr::pack_reference<D>(Xr, Vr, {b, e}, s.gradient_record.data());
        });
        packed_generation_ = s.reference_generation;
    }
    ctx.pool.for_ranges(s.n, [&](Index b, Index e) {
        gr::pack_positions<D>(x, {b, e}, pack1_.data());
        sr::pack_positions<D>(x, {b, e}, s.gradient_record.data());
    });
    // Pass 1: f0_i = [sum_j w_ij (x_j - x_i) (x) dX_ij] L_i, into the field and the pass-2 records
    // (a distributed body's ghosts: by exchange).
    const auto f0in = detail::in<D>(cps.mat(Field::IncDefGrad0));
    ctx.for_owned([&](Index b, Index e) {
        kernels::deformation_gradient<D>(pl, w, pack1_.data(), L, {}, {b, e}, f0.c);
        sr::pack_increment<D>(f0in, {b, e}, s.gradient_record.data());
    });
}

template <int D>
void StabilizedDeformationGradient<D>::run(StepContext<D>& ctx) {
    auto& s = ctx.state;
    const auto& cps = s.particles;
    const auto F = s.particles.mat(Field::DefGrad);
    const auto Fr = cps.mat(Field::RefDefGrad);
    if (s.positions_at_reference && detail::positions_equal_reference(ctx)) {  // as StabilizedIncrement
        ctx.pool.for_ranges(s.n, [&](Index b, Index e) {
            for (Index i = b; i < e; ++i) F.set(i, Fr.get(i));
        });
        return;
    }
    const auto ell = detail::in<D>(cps.vec(Field::CorrectedH));
    const auto Ah = detail::in<D>(cps.mat(Field::HessianA));
    const double* w = std::as_const(s.pairs).scalar(Field::PairWeight);
    const double* wa = std::as_const(s.pairs).scalar(Field::HessianPairWeight);
    const auto pl = detail::pair_lists(s.neighbours);
    const double eta = ctx.settings.eta;
    const double hc = ctx.settings.stabilization_component();
    // Pass 2 (kernels/stabilized.hpp): f = f0 + eta [...], F = f F^r.
    ctx.for_owned([&](Index b, Index e) {
        kernels::stabilized_gradient<D>(pl, w, wa, s.gradient_record.data(), ell, Ah, detail::in<D>(Fr), eta, hc,
                                        {b, e}, F.c);
    });
}

template <int D>
void StabilizedStressFactor<D>::run(StepContext<D>& ctx) {
    auto& s = ctx.state;
    const auto& cps = s.particles;
    const auto Xr = detail::in<D>(cps.vec(Field::RefPosition));
    const double* Vr = cps.scalar(Field::RefVolume);
    const auto P = detail::in<D>(cps.mat(Field::Piola));
    const auto L = detail::in<D>(cps.mat(Field::Correction));
    const auto ell = detail::in<D>(cps.vec(Field::CorrectedH));
    const auto Ah = detail::in<D>(cps.mat(Field::HessianA));
    const auto beta = detail::in<D>(cps.vec(Field::GradSum));
    const double* w = std::as_const(s.pairs).scalar(Field::PairWeight);
    const auto pl = detail::pair_lists(s.neighbours);
    const double eta = ctx.settings.eta;
    namespace qr = kernels::stabilized_stress_record;
    namespace fr = kernels::stabilized_force_record;
    // Q records [P, l, x^r] live in the state, where StressUpdate writes P; l and x^r (and x^r of
    // the pass-2 records) are packed once per reference, P here only then (the stress wrote it
    // on the steps between, and wrote nothing before these records existed).
    if (packed_generation_ != s.reference_generation || s.stress_record.size() != qr::stride * s.n ||
        s.force_record.size() != fr::stride * s.n) {
        s.stress_record.resize(qr::stride * s.n);
        s.force_record.resize(fr::stride * s.n);
        ctx.pool.for_ranges(s.n, [&](Index b, Index e) {
            qr::pack_reference<D>(Xr, ell, {b, e}, s.stress_record.data());
            qr::pack_stress<D>(P, {b, e}, s.stress_record.data());
            fr::pack_reference<D>(Xr, {b, e}, s.force_record.data());
        });
        packed_generation_ = s.reference_generation;
    }
    // Q pass: Lambda'_i = (P_i + eta Qs_i) L_i and Gamma_i = V_i P_i Ah_i, into the pass-2 records.
    const double* qrec = s.stress_record.data();
    ctx.for_owned([&](Index b, Index e) {
        kernels::stabilized_stress_factor<D>(pl, w, qrec, beta, L, Ah, Vr, eta, {b, e}, s.force_record.data());
    });
}

template <int D>
void StabilizedForce<D>::run(StepContext<D>& ctx) {
    auto& s = ctx.state;
    const auto& cps = s.particles;
    const double* Vr = cps.scalar(Field::RefVolume);
    const auto self = detail::in<D>(cps.vec(Field::HessianSelf));
    const auto beta = detail::in<D>(cps.vec(Field::GradSum));
    const double* w = std::as_const(s.pairs).scalar(Field::PairWeight);
    const double* wa = std::as_const(s.pairs).scalar(Field::HessianPairWeight);
    const auto pl = detail::pair_lists(s.neighbours);
    const auto f = s.particles.vec(Field::Force).c;
    const double eta = ctx.settings.eta;
    const double hc = ctx.settings.stabilization_component();
    ctx.for_owned([&](Index b, Index e) {
        kernels::stabilized_force<D>(pl, w, wa, s.force_record.data(), beta, self, Vr, eta, hc, {b, e}, f);
    });
}

template class StabilizedIncrement<2>;
template class StabilizedIncrement<3>;
template class StabilizedDeformationGradient<2>;
template class StabilizedDeformationGradient<3>;
template class StabilizedStressFactor<2>;
template class StabilizedStressFactor<3>;
template class StabilizedForce<2>;
template class StabilizedForce<3>;

}  // namespace ulsph
