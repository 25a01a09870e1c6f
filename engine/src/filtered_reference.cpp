// The filtered reference update and the rebase of F^r (METHOD_STUDY.md, "filtered reference").
// Why: rebuilding the weights on the current positions makes them respond to short-wavelength
// perturbations, which under prestress is a negative geometric stiffness (the tensile and
// compressive instability of Eulerian-kernel SPH; tools/linear_stability). Taking the reference
// geometry from a filter that keeps affine motion exactly and removes most zig-zag content leaves
// that content as displacement, which the stabilization keeps seeing as strain across updates.
#include "ulsph/stages.hpp"

#include "loop_helpers.hpp"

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
    const double w0 = kernel.value(0.0);
    for (auto& c : filtered_) c.resize(static_cast<std::size_t>(s.n));
    ctx.pool.for_ranges(s.n, [&](Index b, Index e) {
        for (Index i = b; i < e; ++i) {
            // Moments of omega_j = V_j W_ij over the old reference, self included (d_i = 0).
            const Vec<D> xri = xr.get(i), xi = x.get(i);
            double m0 = Vr[i] * w0;
            Vec<D> m1 = Vec<D>::Zero();
            Mat<D> M2 = Mat<D>::Zero();
            for (Index p = nl.begin(i); p < nl.end(i); ++p) {
                const Index j = nl.indices[static_cast<std::size_t>(p)];
                const Vec<D> d = xr.get(j) - xri;
                const double w = Vr[j] * kernel.value(d.norm());
                m0 += w;
                m1 += w * d;
                M2 += w * d * d.transpose();
            }
            // phi_j = omega_j a (1 + c . d_j), c = -M2^-1 m1, a = 1 / (m0 + c . m1).
            Vec<D> out = xi;
            bool ok = false;
            const Eigen::FullPivLU<Mat<D>> lu(M2);
            if (lu.isInvertible()) {
                const Vec<D> c = -lu.solve(m1);
                const double a = 1.0 / (m0 + c.dot(m1));
                if (std::isfinite(a)) {
                    ok = true;
                    for (Index p = nl.begin(i); p < nl.end(i); ++p) {
                        const Index j = nl.indices[static_cast<std::size_t>(p)];
                        const Vec<D> d = xr.get(j) - xri;
                        const double phi = Vr[j] * kernel.value(d.norm()) * a * (1.0 + c.dot(d));
                        out += phi * (x.get(j) - xi);
                    }
                }
            }
            // A particle whose old neighbours do not span the space keeps its position; the
            // corrections on the new reference then report it if it is still isolated.
            if (!ok) out = xi;
            for (int k = 0; k < D; ++k) filtered_[k][static_cast<std::size_t>(i)] = out[k];
        }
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
