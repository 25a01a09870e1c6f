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

    // Pass 1: f0_i = [sum_j w_ij (x_j - x_i) (x) dX_ij] L_i, the plain incremental gradient.
    incremental_gradient<D>(ctx, Field::RefPosition, false, f0, pack1_);
    // Pass 2: f_i = f0_i + eta [sum_j (x_j - x_i) (x) Hhat_j(x_i) h - sum_j (f0_j - f0_i) (g_j(x_i).h)]
    // (the self weights drop out of both sums because sum_j Hhat_j = 0 and sum_j g_j = 0).
    // Neighbour data is gathered from a per-particle cache [x, x^r, V, f0] (one or two lines).
    constexpr int S = 2 * D + 1 + D * D;
    if (pack_.size() != S * s.n) pack_.resize(S * s.n);
    double* pk = pack_.data();
    const auto f0c = std::as_const(s.particles).mat(Field::IncDefGrad0);
    ctx.pool.for_ranges(s.n, [&](Index b, Index e) {
        for (Index i = b; i < e; ++i) {
            double* q = pk + S * i;
            for (int a = 0; a < D; ++a) {
                q[a] = x.c[a][i];
                q[D + a] = X.c[a][i];
            }
            q[2 * D] = V[i];
            for (int a = 0; a < D * D; ++a) q[2 * D + 1 + a] = f0c.c[a][i];
        }
    });
    ctx.pool.for_ranges(s.n, [&](Index b, Index e) {
        for (Index i = b; i < e; ++i) {
            const double* qi = pk + S * i;
            double Ahi[D][D], li[D], acc[D][D] = {};
            for (int a = 0; a < D; ++a) {
                li[a] = ell.c[a][i];
                for (int c = 0; c < D; ++c) Ahi[a][c] = Ah.c[D * a + c][i];
            }
            for (Index p = off[i]; p < off[i + 1]; ++p) {
                const double* qj = pk + S * static_cast<Index>(idx[p]);
                double dX[D], dx[D], sumdX = 0.0, dXl = 0.0;
                for (int a = 0; a < D; ++a) {
                    dX[a] = qi[D + a] - qj[D + a];
                    dx[a] = qj[a] - qi[a];
                    sumdX += dX[a];
                    dXl += dX[a] * li[a];
                }
                const double wh = w[p] * hc, wadh = wa[p] * sumdX * hc, Vj = qj[2 * D];
                const double gh = w[p] * dXl;
                double Hh[D];
                for (int a = 0; a < D; ++a) {
                    double t = 0.0;
                    for (int c = 0; c < D; ++c) t += Ahi[a][c] * dX[c];
                    Hh[a] = wadh * dX[a] + wh + Vj * t;
                }
                for (int a = 0; a < D; ++a)
                    for (int c = 0; c < D; ++c)
                        acc[a][c] += dx[a] * Hh[c] - gh * (qj[2 * D + 1 + D * a + c] - qi[2 * D + 1 + D * a + c]);
            }
            double fi[D][D];
            for (int a = 0; a < D; ++a)
                for (int c = 0; c < D; ++c) fi[a][c] = qi[2 * D + 1 + D * a + c] + eta * acc[a][c];
            for (int a = 0; a < D; ++a)
                for (int c = 0; c < D; ++c) {
                    double v = 0.0;
                    for (int k = 0; k < D; ++k) v += fi[a][k] * Fr.c[D * k + c][i];
                    F.c[D * a + c][i] = v;
                }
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
    // Gather caches: [P, l, x^r] for the Q pass, [Lambda', P, Gamma, x^r] for pass 2.
    constexpr int SQ = D * D + 2 * D;
    constexpr int ST = 3 * D * D + D;
    if (lambda_.size() != SQ * s.n) lambda_.resize(SQ * s.n);
    if (gamma_.size() != ST * s.n) gamma_.resize(ST * s.n);
    double* pq = lambda_.data();
    double* pt = gamma_.data();
    ctx.pool.for_ranges(s.n, [&](Index b, Index e) {
        for (Index i = b; i < e; ++i) {
            double* q = pq + SQ * i;
            for (int a = 0; a < D * D; ++a) q[a] = P.c[a][i];
            for (int a = 0; a < D; ++a) {
                q[D * D + a] = ell.c[a][i];
                q[D * D + D + a] = X.c[a][i];
            }
        }
    });
    // Q pass: Lambda'_i = (P_i + eta Qs_i) L_i, Qs_i = sum_j w_ij (dX_ij . l_j) P_j + (beta_i . l_i) P_i;
    // Gamma_i = V_i P_i Ah_i.
    ctx.pool.for_ranges(s.n, [&](Index b, Index e) {
        for (Index i = b; i < e; ++i) {
            const double* qi = pq + SQ * i;
            double bl = 0.0;
            for (int a = 0; a < D; ++a) bl += beta.c[a][i] * ell.c[a][i];
            double Qs[D * D];
            for (int a = 0; a < D * D; ++a) Qs[a] = bl * qi[a];
            for (Index p = off[i]; p < off[i + 1]; ++p) {
                const double* qj = pq + SQ * static_cast<Index>(idx[p]);
                double t = 0.0;
                for (int a = 0; a < D; ++a) t += (qi[D * D + D + a] - qj[D * D + D + a]) * qj[D * D + a];
                const double c = w[p] * t;
                for (int a = 0; a < D * D; ++a) Qs[a] += c * qj[a];
            }
            double* o = pt + ST * i;
            for (int a = 0; a < D; ++a)
                for (int c = 0; c < D; ++c) {
                    double lam = 0.0, gam = 0.0;
                    for (int k = 0; k < D; ++k) {
                        lam += (qi[D * a + k] + eta * Qs[D * a + k]) * L.c[D * k + c][i];
                        gam += qi[D * a + k] * Ah.c[D * k + c][i];
                    }
                    o[D * a + c] = lam;
                    o[D * D + D * a + c] = qi[D * a + c];
                    o[2 * D * D + D * a + c] = V[i] * gam;
                }
            for (int a = 0; a < D; ++a) o[3 * D * D + a] = X.c[a][i];
        }
    });
    // Pass 2.
    ctx.pool.for_ranges(s.n, [&](Index b, Index e) {
        for (Index i = b; i < e; ++i) {
            const double* qi = pt + ST * i;
            double plain[D], stab[D];
            for (int a = 0; a < D; ++a) {
                double u = 0.0, v = 0.0;
                for (int c = 0; c < D; ++c) {
                    u += qi[D * a + c] * beta.c[c][i];
                    v += qi[D * D + D * a + c] * self.c[c][i];
                }
                plain[a] = u;
                stab[a] = v;
            }
            for (Index p = off[i]; p < off[i + 1]; ++p) {
                const double* qj = pt + ST * static_cast<Index>(idx[p]);
                double dX[D], sumdX = 0.0;
                for (int a = 0; a < D; ++a) {
                    dX[a] = qi[3 * D * D + a] - qj[3 * D * D + a];
                    sumdX += dX[a];
                }
                const double wij = w[p], wadh = wa[p] * sumdX * hc, wh = wij * hc;
                double hv[D];
                for (int a = 0; a < D; ++a) hv[a] = wadh * dX[a] + wh;
                for (int a = 0; a < D; ++a) {
                    double u = 0.0, v = 0.0;
                    for (int c = 0; c < D; ++c) {
                        u += qj[D * a + c] * dX[c];
                        v += qj[D * D + D * a + c] * hv[c] - qj[2 * D * D + D * a + c] * dX[c];
                    }
                    plain[a] += wij * u;
                    stab[a] += v;
                }
            }
            for (int a = 0; a < D; ++a) f.c[a][i] = V[i] * (plain[a] - eta * stab[a]);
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
