#include "diagnostics.hpp"

#include "loop_helpers.hpp"
#include "ulsph/kernels/mode_indicator.hpp"

#include <algorithm>
#include <variant>

namespace ulsph::diagnostics {

template <int D>
std::vector<Vec<D>> synchronized_velocity(const State<D>& s, bool evaluated, const std::vector<Constraint<D>*>& constraints) {
    const Index n = s.n;
    FieldStore<D> tmp;
    tmp.allocate(Field::Velocity, n);
    const auto v = tmp.vec(Field::Velocity);
    const auto vh = s.particles.vec(Field::Velocity);
    const double half = s.step == 0 ? 0.0 : 0.5 * s.dt_prev;
    const bool has_force = s.particles.has(Field::Force) && evaluated;
    const bool external = s.particles.has(Field::ExternalForce);
    for (Index i = 0; i < n; ++i) {
        Vec<D> vi = vh.get(i);
        if (has_force && half > 0.0) {
            // Between Evaluate and Advance the force field holds the internal force alone.
            Vec<D> f = s.particles.vec(Field::Force).get(i);
            if (external) f += s.particles.vec(Field::ExternalForce).get(i);
            vi += half * f / s.particles.scalar(Field::Mass)[i];
        }
        v.set(i, vi);
    }
    for (auto* c : constraints) c->constrain(v);
    std::vector<Vec<D>> out(static_cast<std::size_t>(n));
    for (Index i = 0; i < n; ++i) out[static_cast<std::size_t>(i)] = v.get(i);
    return out;
}

template <int D>
Eigen::Matrix3d cauchy_stress(const Material& material, const Mat<D>& F) {
    Eigen::Matrix3d s = Eigen::Matrix3d::Zero();
    std::visit(
        [&](const auto& law) {
            const Mat<D> sd = law.template cauchy<D>(F);
            s.template topLeftCorner<D, D>() = sd;
            if constexpr (D == 2) s(2, 2) = law.cauchy_33_plane_strain(F);
        },
        material);
    return s;
}

template <int D>
Energies energies(StepContext<D>& ctx, const Material& material, const std::vector<Vec<D>>& v, bool strain) {
    const auto& ps = ctx.state.particles;
    const double* m = ps.scalar(Field::Mass);
    const double* V = ps.scalar(Field::Volume);
    const auto F = strain ? ps.mat(Field::DefGrad) : MatView<D, const double>{};
    return std::visit(
        [&](const auto& law) {
            return ctx.reduce_owned(
                Energies{},
                [&](Index b, Index end) {
                    Energies e;
                    for (Index i = b; i < end; ++i) {
                        e.kinetic += 0.5 * m[i] * v[static_cast<std::size_t>(i)].squaredNorm();
                        if (strain) e.strain += V[i] * law.template energy<D>(F.get(i));
                    }
                    return e;
                },
                [](Energies acc, const Energies& e) {
                    acc.kinetic += e.kinetic;
                    acc.strain += e.strain;
                    return acc;
                });
        },
        material);
}

template <int D>
std::vector<double> mode_indicator(const State<D>& s, const NeighbourList& nl, const Settings& settings,
                                   ThreadPool& pool) {
    const kernels::Kernel<D> kernel(settings.kernel, settings.smoothing_length());
    const auto x = detail::in<D>(s.particles.vec(Field::Position));
    const auto X = detail::in<D>(s.particles.vec(Field::InitialPosition));
    const auto F = detail::in<D>(s.particles.mat(Field::DefGrad));
    const auto pl = detail::pair_lists(nl);
    std::vector<double> e(static_cast<std::size_t>(s.n), 0.0);
    pool.for_ranges(s.n, [&](Index b, Index end) { kernels::mode_indicator<D>(kernel, pl, x, X, F, {b, end}, e.data()); });
    return e;
}

template <int D>
std::vector<double> mode_indicator(const State<D>& s, const LatticeStencil<D>& lattice, const Settings& settings,
                                   ThreadPool& pool) {
    const kernels::Kernel<D> kernel(settings.kernel, settings.smoothing_length());
    const kernels::Stencil<D> st = lattice.view();
    kernels::VecIn<D> x;
    kernels::MatIn<D> F;
    const auto xv = s.particles.vec(Field::Position);
    const auto Fv = s.particles.mat(Field::DefGrad);
    for (int a = 0; a < D; ++a) x[a] = xv.c[a];
    for (int k = 0; k < D * D; ++k) F[k] = Fv.c[k];
    std::vector<double> e(static_cast<std::size_t>(s.n), 0.0);
    pool.for_ranges(s.n, [&](Index b, Index end) {
        kernels::stencil_mode_indicator<D>(st, lattice.particle_of_cell(), kernel, x, F, {b, end}, e.data());
    });
    return e;
}

template <int D>
double max_incremental_strain(StepContext<D>& ctx) {
    const auto F = ctx.state.particles.mat(Field::DefGrad);
    const auto Fr = ctx.state.particles.mat(Field::RefDefGrad);
    return ctx.reduce_owned(
        0.0,
        [&](Index b, Index e) {
            double mx = 0.0;
            for (Index i = b; i < e; ++i)
                mx = std::max(mx, (F.get(i) * Fr.get(i).inverse() - Mat<D>::Identity()).norm());
            return mx;
        },
        [](double a, double b) { return std::max(a, b); });
}

#define ULSPH_DIAGNOSTICS(D)                                                                                        \
    template std::vector<Vec<D>> synchronized_velocity<D>(const State<D>&, bool, const std::vector<Constraint<D>*>&); \
    template Eigen::Matrix3d cauchy_stress<D>(const Material&, const Mat<D>&);                                      \
    template Energies energies<D>(StepContext<D>&, const Material&, const std::vector<Vec<D>>&, bool);              \
    template std::vector<double> mode_indicator<D>(const State<D>&, const NeighbourList&, const Settings&,          \
                                                   ThreadPool&);                                                    \
    template std::vector<double> mode_indicator<D>(const State<D>&, const LatticeStencil<D>&, const Settings&,       \
                                                   ThreadPool&);                                                    \
    template double max_incremental_strain<D>(StepContext<D>&);
ULSPH_DIAGNOSTICS(2)
ULSPH_DIAGNOSTICS(3)
#undef ULSPH_DIAGNOSTICS

}  // namespace ulsph::diagnostics
