// Updated Lagrangian reference handling (METHOD.md section 5) and the Hessian-difference
// stabilized F and forces (section 6; paper eq. 17-20). Notation as in stages.hpp, with the
// reference configuration x^r, V^r: dX_ij = x^r_i - x^r_j, w_ij = V_j W'/r,
// wa_ij = V_j (W'' - W'/r)/r^2, l_i = L_i h, Ah_i = A_i h, so that
//   g_j(x_i) = L_i w_ij dX_ij,
//   Hhat_j(x_i) h = wa_ij (dX_ij . h) dX_ij + w_ij h + V_j Ah_i dX_ij   (j != i).
#include "ulsph/stages.hpp"

#include <sstream>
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
}

template <int D>
void StabilizedDeformationGradient<D>::run(StepContext<D>& ctx) {
    auto& s = ctx.state;
    const auto& nl = s.neighbours;
    const auto& cps = s.particles;
    const auto x = cps.vec(Field::Position);
    const auto X = cps.vec(Field::RefPosition);
    const double* V = cps.scalar(Field::RefVolume);
    const auto L = cps.mat(Field::Correction);
    const auto ell = cps.vec(Field::CorrectedH);
    const auto Ah = cps.mat(Field::HessianA);
    const auto Fr = cps.mat(Field::RefDefGrad);
    const double* w = std::as_const(s.pairs).scalar(Field::PairWeight);
    const double* wa = std::as_const(s.pairs).scalar(Field::HessianPairWeight);
    const NeighbourIndex* idx = nl.indices.data();
    const Index* off = nl.offsets.data();
    const auto f0 = s.particles.mat(Field::IncDefGrad0);
    const auto F = s.particles.mat(Field::DefGrad);
    const double eta = ctx.settings.eta;
    const double hc = ctx.settings.stabilization_component();

    // Pass 1: f0_i = [sum_j w_ij (x_j - x_i) (x) dX_ij] L_i.
    ctx.pool.for_ranges(s.n, [&](Index b, Index e) {
        for (Index i = b; i < e; ++i) {
            double A[D][D] = {};
            for (Index p = off[i]; p < off[i + 1]; ++p) {
                const Index j = idx[p];
                double dx[D], dX[D];
                for (int a = 0; a < D; ++a) {
                    dx[a] = w[p] * (x.c[a][j] - x.c[a][i]);
                    dX[a] = X.c[a][i] - X.c[a][j];
                }
                for (int a = 0; a < D; ++a)
                    for (int c = 0; c < D; ++c) A[a][c] += dx[a] * dX[c];
            }
            for (int a = 0; a < D; ++a)
                for (int c = 0; c < D; ++c) {
                    double v = 0.0;
                    for (int k = 0; k < D; ++k) v += A[a][k] * L.c[D * k + c][i];
                    f0.c[D * a + c][i] = v;
                }
        }
    });
    // Pass 2: f_i = f0_i + eta [sum_j (x_j - x_i) (x) Hhat_j(x_i) h - sum_j (f0_j - f0_i) (g_j(x_i).h)]
    // (the self weights drop out of both sums because sum_j Hhat_j = 0 and sum_j g_j = 0).
    const auto f0c = std::as_const(s.particles).mat(Field::IncDefGrad0);
    ctx.pool.for_ranges(s.n, [&](Index b, Index e) {
        for (Index i = b; i < e; ++i) {
            const Mat<D> Ahi = Ah.get(i);
            const Vec<D> li = ell.get(i);
            const Mat<D> f0i = f0c.get(i);
            Mat<D> S = Mat<D>::Zero();
            for (Index p = off[i]; p < off[i + 1]; ++p) {
                const Index j = idx[p];
                Vec<D> dX, dx;
                for (int a = 0; a < D; ++a) {
                    dX[a] = X.c[a][i] - X.c[a][j];
                    dx[a] = x.c[a][j] - x.c[a][i];
                }
                const Vec<D> Hh = (wa[p] * dX.sum() * hc) * dX + Vec<D>::Constant(w[p] * hc) + V[j] * (Ahi * dX);
                const double gh = w[p] * dX.dot(li);
                S.noalias() += dx * Hh.transpose() - gh * (f0c.get(j) - f0i);
            }
            const Mat<D> fi = f0i + eta * S;
            F.set(i, fi * Fr.get(i));
        }
    });
}

template <int D>
void StabilizedForce<D>::run(StepContext<D>& ctx) {
    auto& s = ctx.state;
    const auto& nl = s.neighbours;
    const auto& cps = s.particles;
    const auto X = cps.vec(Field::RefPosition);
    const double* V = cps.scalar(Field::RefVolume);
    const auto P = cps.mat(Field::Piola);
    const auto L = cps.mat(Field::Correction);
    const auto ell = cps.vec(Field::CorrectedH);
    const auto Ah = cps.mat(Field::HessianA);
    const auto self = cps.vec(Field::HessianSelf);
    const auto beta = cps.vec(Field::GradSum);
    const double* w = std::as_const(s.pairs).scalar(Field::PairWeight);
    const double* wa = std::as_const(s.pairs).scalar(Field::HessianPairWeight);
    const NeighbourIndex* idx = nl.indices.data();
    const Index* off = nl.offsets.data();
    const auto f = s.particles.vec(Field::Force);
    const double eta = ctx.settings.eta;
    const double hc = ctx.settings.stabilization_component();
    if (lambda_.size() != D * D * s.n) lambda_.resize(D * D * s.n);
    if (gamma_.size() != D * D * s.n) gamma_.resize(D * D * s.n);
    double* lam = lambda_.data();
    double* gam = gamma_.data();
    auto put = [](double* dst, Index i, const Mat<D>& m) {
        for (int a = 0; a < D; ++a)
            for (int c = 0; c < D; ++c) dst[D * D * i + D * a + c] = m(a, c);
    };
    auto get = [](const double* src, Index i) {
        Mat<D> m;
        for (int a = 0; a < D; ++a)
            for (int c = 0; c < D; ++c) m(a, c) = src[D * D * i + D * a + c];
        return m;
    };
    // Q pass: Lambda'_i = (P_i + eta Qs_i) L_i, Qs_i = sum_j w_ij (dX_ij . l_j) P_j + (beta_i . l_i) P_i;
    // and Gamma_i = V_i P_i Ah_i.
    ctx.pool.for_ranges(s.n, [&](Index b, Index e) {
        for (Index i = b; i < e; ++i) {
            const Mat<D> Pi = P.get(i);
            Mat<D> Qs = beta.get(i).dot(ell.get(i)) * Pi;
            for (Index p = off[i]; p < off[i + 1]; ++p) {
                const Index j = idx[p];
                double t = 0.0;
                for (int a = 0; a < D; ++a) t += (X.c[a][i] - X.c[a][j]) * ell.c[a][j];
                Qs.noalias() += (w[p] * t) * P.get(j);
            }
            put(lam, i, (Pi + eta * Qs) * L.get(i));
            put(gam, i, V[i] * Pi * Ah.get(i));
        }
    });
    // Pass 2.
    ctx.pool.for_ranges(s.n, [&](Index b, Index e) {
        for (Index i = b; i < e; ++i) {
            const Vec<D> h = Vec<D>::Constant(hc);
            Vec<D> plain = get(lam, i) * beta.get(i);
            Vec<D> stab = P.get(i) * self.get(i);
            for (Index p = off[i]; p < off[i + 1]; ++p) {
                const Index j = idx[p];
                Vec<D> dX;
                for (int a = 0; a < D; ++a) dX[a] = X.c[a][i] - X.c[a][j];
                plain.noalias() += w[p] * (get(lam, j) * dX);
                const Vec<D> hv = (wa[p] * dX.dot(h)) * dX + w[p] * h;
                stab.noalias() += P.get(j) * hv - get(gam, j) * dX;
            }
            f.set(i, V[i] * (plain - eta * stab));
        }
    });
}

template class ReferenceInit<2>;
template class ReferenceInit<3>;
template class ReferenceUpdate<2>;
template class ReferenceUpdate<3>;
template class StabilizedDeformationGradient<2>;
template class StabilizedDeformationGradient<3>;
template class StabilizedForce<2>;
template class StabilizedForce<3>;

}  // namespace ulsph
