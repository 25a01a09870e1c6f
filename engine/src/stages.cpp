#include "ulsph/stages.hpp"

#include "loop_helpers.hpp"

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

template <int D>
void incremental_gradient(StepContext<D>& ctx, Field reference, bool times_ref_F, MatView<D> out, AlignedBuffer& pack) {
    auto& s = ctx.state;
    const auto& nl = s.neighbours;
    const auto& cps = s.particles;
    const auto x = cps.vec(Field::Position);
    const auto X = cps.vec(reference);
    const auto L = cps.mat(Field::Correction);
    const auto Fr = times_ref_F ? cps.mat(Field::RefDefGrad) : MatView<D, const double>{};
    const double* w = std::as_const(s.pairs).scalar(Field::PairWeight);
    const NeighbourIndex* idx = nl.indices.data();
    const Index* off = nl.offsets.data();
    // Gather cache: the SoA components of a neighbour live in 2D separate arrays; packing them
    // per particle first turns 2D scattered loads per pair into one cache line (measured 1.2x on one core).
    constexpr int stride = DeformationGradient<D>::pack_stride;
    if (pack.size() != stride * s.n) pack.resize(stride * s.n);
    double* pk = pack.data();
    ctx.pool.for_ranges(s.n, [&](Index b, Index e) {
        for (Index i = b; i < e; ++i)
            for (int a = 0; a < D; ++a) {
                pk[stride * i + a] = x.c[a][i];
                pk[stride * i + D + a] = X.c[a][i];
            }
    });
    ctx.pool.for_ranges(s.n, [&](Index b, Index e) {
        for (Index i = b; i < e; ++i) {
            double xi[D], Xi[D], A[D][D] = {};
            for (int a = 0; a < D; ++a) {
                xi[a] = x.c[a][i];
                Xi[a] = X.c[a][i];
            }
            for (Index p = off[i]; p < off[i + 1]; ++p) {
                const double* q = pk + stride * static_cast<Index>(idx[p]);
                const double wij = w[p];
                double dx[D], dX[D];
                for (int a = 0; a < D; ++a) {
                    dx[a] = wij * (q[a] - xi[a]);
                    dX[a] = Xi[a] - q[D + a];
                }
                for (int a = 0; a < D; ++a)
                    for (int c = 0; c < D; ++c) A[a][c] += dx[a] * dX[c];
            }
            double f[D][D];
            for (int a = 0; a < D; ++a)
                for (int c = 0; c < D; ++c) {
                    double v = 0.0;
                    for (int k = 0; k < D; ++k) v += A[a][k] * L.c[D * k + c][i];
                    f[a][c] = v;
                }
            for (int a = 0; a < D; ++a)
                for (int c = 0; c < D; ++c) {
                    double v = f[a][c];
                    if (times_ref_F) {
                        v = 0.0;
                        for (int k = 0; k < D; ++k) v += f[a][k] * Fr.c[D * k + c][i];
                    }
                    out.c[D * a + c][i] = v;
                }
        }
    });
}

template <int D>
void DeformationGradient<D>::run(StepContext<D>& ctx) {
    incremental_gradient<D>(ctx, ref_, updated(), ctx.state.particles.mat(Field::DefGrad), pack_);
}

template <int D>
void StressUpdate<D>::run(StepContext<D>& ctx) {
    auto& s = ctx.state;
    const auto F = std::as_const(s.particles).mat(Field::DefGrad);
    const auto L = std::as_const(s.particles).mat(Field::Correction);
    const auto Fr = updated_ ? std::as_const(s.particles).mat(Field::RefDefGrad) : MatView<D, const double>{};
    const auto Lambda = s.particles.mat(Field::StressCorrection);
    const auto Pout = store_piola_ ? s.particles.mat(Field::Piola) : MatView<D>{};
    const double* V0 = updated_ ? std::as_const(s.particles).scalar(Field::Volume) : nullptr;
    const double* Vr = updated_ ? std::as_const(s.particles).scalar(Field::RefVolume) : nullptr;
    std::visit(
        [&](const auto& law) {
            const Index bad = ctx.pool.template reduce<Index>(
                s.n, Index(-1),
                [&](Index b, Index e) {
                    Index first = -1;
                    for (Index i = b; i < e; ++i) {
                        const Mat<D> Fi = F.get(i);
                        const double J = Fi.determinant();
                        if (!(J > 0.0) || !std::isfinite(J) || !Fi.allFinite()) {
                            if (first < 0) first = i;
                            Lambda.set(i, Mat<D>::Zero());
                            if (store_piola_) Pout.set(i, Mat<D>::Zero());
                            continue;
                        }
                        Mat<D> P = law.template piola<D>(Fi, J, Fi.inverse());
                        if (updated_) P = (P * Fr.get(i).transpose() * (V0[i] / Vr[i])).eval();
                        Lambda.set(i, P * L.get(i));
                        if (store_piola_) Pout.set(i, P);
                    }
                    return first;
                },
                [](Index acc, Index part) { return acc >= 0 ? acc : part; });
            if (bad >= 0) {
                const double J = F.get(bad).determinant();
                std::ostringstream why;
                if (std::isfinite(J))
                    why << "J = det F = " << J << " <= 0 (the particle is inverted)";
                else
                    why << "the deformation gradient is not finite (NaN or infinity)";
                throw make_failure(s, bad, why.str());
            }
        },
        material_);
}

template <int D>
void InternalForce<D>::run(StepContext<D>& ctx) {
    auto& s = ctx.state;
    const auto& nl = s.neighbours;
    const auto& cps = s.particles;
    const auto X = cps.vec(ref_);
    const auto Lam = cps.mat(Field::StressCorrection);
    const auto beta = cps.vec(Field::GradSum);
    const double* V = cps.scalar(vol_);
    const double* w = std::as_const(s.pairs).scalar(Field::PairWeight);
    const NeighbourIndex* idx = nl.indices.data();
    const Index* off = nl.offsets.data();
    const auto f = s.particles.vec(Field::Force);
    if (pack_.size() != pack_stride * s.n) pack_.resize(pack_stride * s.n);
    double* pk = pack_.data();
    ctx.pool.for_ranges(s.n, [&](Index b, Index e) {
        for (Index i = b; i < e; ++i) {
            for (int a = 0; a < D * D; ++a) pk[pack_stride * i + a] = Lam.c[a][i];
            for (int a = 0; a < D; ++a) pk[pack_stride * i + D * D + a] = X.c[a][i];
        }
    });
    ctx.pool.for_ranges(s.n, [&](Index b, Index e) {
        for (Index i = b; i < e; ++i) {
            double Xi[D], acc[D] = {};
            for (int a = 0; a < D; ++a) Xi[a] = X.c[a][i];
            // Each pair's product is formed apart from the accumulator: one add per component
            // on the loop-carried chain instead of D dependent FMAs (measured ~1.5x).
            for (Index p = off[i]; p < off[i + 1]; ++p) {
                const double* q = pk + pack_stride * static_cast<Index>(idx[p]);
                const double wij = w[p];
                double dX[D];
                for (int a = 0; a < D; ++a) dX[a] = wij * (Xi[a] - q[D * D + a]);
                for (int a = 0; a < D; ++a) {
                    double t = q[D * a] * dX[0];
                    for (int c = 1; c < D; ++c) t += q[D * a + c] * dX[c];
                    acc[a] += t;
                }
            }
            for (int a = 0; a < D; ++a) {
                double self = 0.0;
                for (int c = 0; c < D; ++c) self += Lam.c[D * a + c][i] * beta.c[c][i];
                f.c[a][i] = V[i] * (acc[a] + self);
            }
        }
    });
}

template <int D>
void ApplyExternalForce<D>::run(StepContext<D>& ctx) {
    auto& s = ctx.state;
    const auto e = std::as_const(s.particles).vec(Field::ExternalForce);
    const auto f = s.particles.vec(Field::Force);
    ctx.pool.for_ranges(s.n, [&](Index b, Index end) {
        for (int a = 0; a < D; ++a)
            for (Index i = b; i < end; ++i) f.c[a][i] += e.c[a][i];
    });
}

template <int D>
void Kick<D>::run(StepContext<D>& ctx) {
    auto& s = ctx.state;
    const auto f = std::as_const(s.particles).vec(Field::Force);
    const double* m = std::as_const(s.particles).scalar(Field::Mass);
    const auto v = s.particles.vec(Field::Velocity);
    // Leap-frog with a variable step: v^{n+1/2} = v^{n-1/2} + (dt^{n-1/2} + dt^{n+1/2}) / 2 a^n.
    const double dt = s.step == 0 ? 0.5 * s.dt : 0.5 * (s.dt_prev + s.dt);
    ctx.pool.for_ranges(s.n, [&](Index b, Index e) {
        for (int a = 0; a < D; ++a)
            for (Index i = b; i < e; ++i) v.c[a][i] += dt * f.c[a][i] / m[i];
    });
}

template <int D>
void Drift<D>::run(StepContext<D>& ctx) {
    auto& s = ctx.state;
    const auto v = std::as_const(s.particles).vec(Field::Velocity);
    const auto x = s.particles.vec(Field::Position);
    const double dt = s.dt;
    ctx.pool.for_ranges(s.n, [&](Index b, Index e) {
        for (int a = 0; a < D; ++a)
            for (Index i = b; i < e; ++i) x.c[a][i] += dt * v.c[a][i];
    });
}

template <int D>
void FixedConstraint<D>::constrain(VecView<D> v) const {
    for (Index i : particles_)
        for (int a = 0; a < D; ++a) v.c[a][i] = 0.0;
}

template <int D>
void FixedConstraint<D>::remap(const std::vector<Index>& internal_of_original) {
    for (Index& i : particles_) i = internal_of_original[static_cast<std::size_t>(i)];
}

template <int D>
void FixedConstraint<D>::add(const std::vector<Index>& internal) {
    particles_.insert(particles_.end(), internal.begin(), internal.end());
}

template <int D>
void SymmetryConstraint<D>::constrain(VecView<D> v) const {
    for (Index i : particles_) {
        const Vec<D> vi = v.get(i);
        v.set(i, vi - vi.dot(normal_) * normal_);
    }
}

template <int D>
void SymmetryConstraint<D>::remap(const std::vector<Index>& internal_of_original) {
    for (Index& i : particles_) i = internal_of_original[static_cast<std::size_t>(i)];
}

template <int D>
std::vector<Vec<D>> corrected_weights(const State<D>& s, Index i) {
    const auto X = s.particles.vec(s.particles.has(Field::RefPosition) ? Field::RefPosition : Field::InitialPosition);
    const Mat<D> L = s.particles.mat(Field::Correction).get(i);
    const double* w = s.pairs.scalar(Field::PairWeight);
    std::vector<Vec<D>> g;
    for (Index p = s.neighbours.begin(i); p < s.neighbours.end(i); ++p)
        g.push_back(L * (w[p] * (X.get(i) - X.get(s.neighbours.indices[static_cast<std::size_t>(p)]))));
    return g;
}

template <int D>
Vec<D> corrected_gradient(const State<D>& s, Index i, const double* psi) {
    const auto g = corrected_weights<D>(s, i);
    Vec<D> grad = Vec<D>::Zero(), self = Vec<D>::Zero();
    for (std::size_t k = 0; k < g.size(); ++k) {
        grad += psi[s.neighbours.indices[static_cast<std::size_t>(s.neighbours.begin(i)) + k]] * g[k];
        self -= g[k];
    }
    return grad + psi[i] * self;
}

#define ULSPH_INSTANTIATE(D)                  \
    template void incremental_gradient<D>(StepContext<D>&, Field, bool, MatView<D>, AlignedBuffer&); \
    template Vec<D> corrected_gradient<D>(const State<D>&, Index, const double*); \
    template std::vector<Vec<D>> corrected_weights<D>(const State<D>&, Index); \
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
