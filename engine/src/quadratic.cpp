// The quadratic-exact Hessian difference (METHOD.md section 6.2): weights at reference updates,
// the stabilized F and the stabilized force. Notation as in stabilized.cpp: in the reference
// configuration x^r, V^r, dX_ij = x^r_i - x^r_j, w_ij = V_j W'/r, l_i = L_i h, so that
// g_j(x_i) = L_i w_ij dX_ij and g_j(x_i) . h = w_ij (dX_ij . l_i). The quadratic weights G2, H2
// use d_j = x^r_j - x^r_i = -dX_ij. Self weights never appear: every sum is written in
// differences, since sum_j g_j = sum_j G2_j = sum_j H2_j = 0.
#include "ulsph/stages.hpp"

#include "loop_helpers.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <sstream>
#include <utility>

namespace ulsph {
namespace {

/// lambda_min / lambda_max of the symmetric moment matrix, or -1 when lambda_max <= 0. One
/// dynamic-size solver for both dimensions: the fixed-size 5x5 and 9x9 forms doubled this
/// file's compile time for a loop that runs only at reference updates.
double condition_ratio(const Eigen::MatrixXd& M) {
    const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(M, Eigen::EigenvaluesOnly);
    const auto& ev = eig.eigenvalues();
    return ev.maxCoeff() > 0.0 ? ev.minCoeff() / ev.maxCoeff() : -1.0;
}

}  // namespace

template <int D>
void QuadraticCorrection<D>::run(StepContext<D>& ctx) {
    constexpr int m = basis;
    using VecM = Eigen::Matrix<double, m, 1>;
    using MatM = Eigen::Matrix<double, m, m>;
    auto& s = ctx.state;
    auto& nl = s.neighbours;
    build_reverse_pairs(nl, ctx.pool);
    s.pairs.allocate_for_overwrite(Field::QuadGrad, nl.pairs());
    s.pairs.allocate_for_overwrite(Field::QuadHessH, nl.pairs());
    const auto& cps = s.particles;
    const auto X = cps.vec(Field::RefPosition);
    const double* V = cps.scalar(Field::RefVolume);
    const auto L = cps.mat(Field::Correction);
    const auto ell = s.particles.vec(Field::CorrectedH);
    const auto G2 = s.pairs.vec(Field::QuadGrad);
    const auto H2h = s.pairs.vec(Field::QuadHessH);
    const double h = ctx.settings.smoothing_length();
    const Vec<D> hv = Vec<D>::Constant(ctx.settings.stabilization_component());
    const kernels::Kernel<D> kernel(ctx.settings.kernel, h);
    // The basis is built on d / h so that M_i is of order one whatever the spacing.
    auto basis_of = [](const Vec<D>& d) {
        VecM p;
        int k = D;
        for (int a = 0; a < D; ++a) p[a] = d[a];
        for (int a = 0; a < D; ++a)
            for (int b = a; b < D; ++b) p[k++] = a == b ? 0.5 * d[a] * d[a] : d[a] * d[b];
        return p;
    };
    std::vector<double> condition(static_cast<std::size_t>(s.n), 1.0);
    // Own particles only: a distributed body's ghosts have part of their neighbours (exchanges fill them).
    ctx.for_owned([&](Index b, Index e) {
        for (Index i = b; i < e; ++i) {
            ell.set(i, L.get(i) * hv);
            const Vec<D> xi = X.get(i);
            MatM M = MatM::Zero();
            for (Index p = nl.begin(i); p < nl.end(i); ++p) {
                const Index j = nl.indices[static_cast<std::size_t>(p)];
                const Vec<D> d = X.get(j) - xi;
                const VecM q = basis_of(d / h);
                M.noalias() += V[j] * kernel.value(d.norm()) * q * q.transpose();
            }
            const double ratio = condition_ratio(M);
            condition[static_cast<std::size_t>(i)] = ratio;
            if (!(ratio > min_condition_ratio)) {
                for (Index p = nl.begin(i); p < nl.end(i); ++p) {
                    G2.set(p, Vec<D>::Zero());
                    H2h.set(p, Vec<D>::Zero());
                }
                continue;
            }
            const Eigen::LDLT<MatM> solve(M);
            for (Index p = nl.begin(i); p < nl.end(i); ++p) {
                const Index j = nl.indices[static_cast<std::size_t>(p)];
                const Vec<D> d = X.get(j) - xi;
                const VecM a = solve.solve(basis_of(d / h)) * (V[j] * kernel.value(d.norm()));
                Vec<D> g;
                Mat<D> H;
                int k = D;
                for (int u = 0; u < D; ++u) g[u] = a[u] / h;
                for (int u = 0; u < D; ++u)
                    for (int v = u; v < D; ++v) H(u, v) = H(v, u) = a[k++] / (h * h);
                G2.set(p, g);
                H2h.set(p, H * hv);
            }
        }
    });
    const Index bad = detail::first_owned_failure(ctx, [&](Index i) {
        return !(condition[static_cast<std::size_t>(i)] > min_condition_ratio);
    });
    if (bad >= 0) {
        std::ostringstream why;
        why << "the quadratic moment matrix is singular or ill-conditioned (eigenvalue ratio "
            << condition[static_cast<std::size_t>(bad)] << ", " << (nl.end(bad) - nl.begin(bad))
            << " neighbours) in the reference configuration: too few or coplanar neighbours for "
               "formulation.hessian = \"quadratic\" (raise discretization.h_over_dx, or use \"paper\")";
        throw make_failure(s, bad, why.str());
    }
}

template <int D>
void QuadraticStabilizedIncrement<D>::run(StepContext<D>& ctx) {
    auto& s = ctx.state;
    const auto& nl = s.neighbours;
    const auto& cps = s.particles;
    const auto x = cps.vec(Field::Position);
    const auto G2 = std::as_const(s.pairs).vec(Field::QuadGrad);
    const auto f0 = s.particles.mat(Field::IncDefGrad0);
    const auto f2 = s.particles.mat(Field::IncDefGrad2);
    // Pass 1: the plain f0 (shared loop) and f2_i = sum_j (x_j - x_i) (x) G2_j(x_i), own particles.
    incremental_gradient<D>(ctx, Field::RefPosition, false, f0, pack_);
    ctx.for_owned([&](Index b, Index e) {
        for (Index i = b; i < e; ++i) {
            const Vec<D> xi = x.get(i);
            Mat<D> acc = Mat<D>::Zero();
            for (Index p = nl.begin(i); p < nl.end(i); ++p) {
                const Index j = nl.indices[static_cast<std::size_t>(p)];
                acc.noalias() += (x.get(j) - xi) * G2.get(p).transpose();
            }
            f2.set(i, acc);
        }
    });
}

template <int D>
void QuadraticStabilizedDeformationGradient<D>::run(StepContext<D>& ctx) {
    auto& s = ctx.state;
    const auto& nl = s.neighbours;
    const auto& cps = s.particles;
    const auto x = cps.vec(Field::Position);
    const auto X = cps.vec(Field::RefPosition);
    const auto ell = cps.vec(Field::CorrectedH);
    const auto Fr = cps.mat(Field::RefDefGrad);
    const double* w = std::as_const(s.pairs).scalar(Field::PairWeight);
    const auto H2h = std::as_const(s.pairs).vec(Field::QuadHessH);
    const auto F = s.particles.mat(Field::DefGrad);
    const double eta = ctx.settings.eta;
    // Pass 2: f_i = f0_i + eta [sum_j (x_j - x_i) (x) H2h_j(x_i) - sum_j (f2_j - f2_i) (g_j(x_i) . h)].
    const auto f0c = std::as_const(s.particles).mat(Field::IncDefGrad0);
    const auto f2c = std::as_const(s.particles).mat(Field::IncDefGrad2);
    ctx.for_owned([&](Index b, Index e) {
        for (Index i = b; i < e; ++i) {
            const Vec<D> xi = x.get(i), Xi = X.get(i), li = ell.get(i);
            const Mat<D> f2i = f2c.get(i);
            Mat<D> acc = Mat<D>::Zero();
            for (Index p = nl.begin(i); p < nl.end(i); ++p) {
                const Index j = nl.indices[static_cast<std::size_t>(p)];
                const double gh = w[p] * (Xi - X.get(j)).dot(li);
                acc.noalias() += (x.get(j) - xi) * H2h.get(p).transpose();
                acc -= gh * (f2c.get(j) - f2i);
            }
            F.set(i, (f0c.get(i) + eta * acc) * Fr.get(i));
        }
    });
}

template <int D>
void QuadraticStabilizedStressFactor<D>::run(StepContext<D>& ctx) {
    auto& s = ctx.state;
    const auto& nl = s.neighbours;
    const auto& cps = s.particles;
    const auto X = cps.vec(Field::RefPosition);
    const double* V = cps.scalar(Field::RefVolume);
    const auto P = cps.mat(Field::Piola);
    const auto ell = cps.vec(Field::CorrectedH);
    const auto beta = cps.vec(Field::GradSum);
    const double* w = std::as_const(s.pairs).scalar(Field::PairWeight);
    if (s.force_record.size() != static_cast<Index>(D * D) * s.n) s.force_record.resize(D * D * s.n);
    double* qd = s.force_record.data();
    // Q pass: Q_k = sum_{i != k} V_i w_ik (dX_ik . l_i) P_i + V_k (g_k(x_k) . h) P_k, with
    // V_i w_ik = V_k w_ki, dX_ik = -dX_ki and g_k(x_k) = -L_k beta_k:
    // Q_k = -V_k [sum_i w_ki (dX_ki . l_i) P_i + (beta_k . l_k) P_k].
    ctx.for_owned([&](Index b, Index e) {
        for (Index k = b; k < e; ++k) {
            const Vec<D> Xk = X.get(k);
            Mat<D> acc = beta.get(k).dot(ell.get(k)) * P.get(k);
            for (Index p = nl.begin(k); p < nl.end(k); ++p) {
                const Index i = nl.indices[static_cast<std::size_t>(p)];
                acc += (w[p] * (Xk - X.get(i)).dot(ell.get(i))) * P.get(i);
            }
            Eigen::Map<Eigen::Matrix<double, D, D, Eigen::RowMajor>>(qd + D * D * k) = -V[k] * acc;
        }
    });
}

template <int D>
void QuadraticStabilizedForce<D>::run(StepContext<D>& ctx) {
    auto& s = ctx.state;
    const auto& nl = s.neighbours;
    const auto& cps = s.particles;
    const auto X = cps.vec(Field::RefPosition);
    const double* V = cps.scalar(Field::RefVolume);
    const auto P = cps.mat(Field::Piola);
    const auto L = cps.mat(Field::Correction);
    const auto beta = cps.vec(Field::GradSum);
    const double* w = std::as_const(s.pairs).scalar(Field::PairWeight);
    const auto G2 = std::as_const(s.pairs).vec(Field::QuadGrad);
    const auto H2h = std::as_const(s.pairs).vec(Field::QuadHessH);
    const auto f = s.particles.vec(Field::Force);
    const double eta = ctx.settings.eta;
    const std::vector<Index>& rev = nl.reverse;
    const double* qd = s.force_record.data();
    auto Q = [&](Index i) { return Eigen::Map<const Eigen::Matrix<double, D, D, Eigen::RowMajor>>(qd + D * D * i); };
    // Pass 2, gathered at j.
    ctx.for_owned([&](Index b, Index e) {
        for (Index j = b; j < e; ++j) {
            const Vec<D> Xj = X.get(j);
            const Mat<D> Pj = P.get(j), Qj = Q(j);
            Vec<D> plain = Vec<D>::Zero(), stab = Vec<D>::Zero();
            for (Index p = nl.begin(j); p < nl.end(j); ++p) {
                const Index l = nl.indices[static_cast<std::size_t>(p)];
                const Index r = rev[static_cast<std::size_t>(p)];  // the pair (l, j)
                const Mat<D> Pl = P.get(l);
                plain += w[p] * (Pl * L.get(l)) * (Xj - X.get(l));
                stab += V[l] * Pl * H2h.get(r) - Q(l) * G2.get(r);
                stab -= V[j] * Pj * H2h.get(p) - Qj * G2.get(p);
            }
            plain += Pj * L.get(j) * beta.get(j);
            f.set(j, V[j] * plain - eta * stab);
        }
    });
}

template class QuadraticCorrection<2>;
template class QuadraticCorrection<3>;
template class QuadraticStabilizedIncrement<2>;
template class QuadraticStabilizedIncrement<3>;
template class QuadraticStabilizedDeformationGradient<2>;
template class QuadraticStabilizedDeformationGradient<3>;
template class QuadraticStabilizedStressFactor<2>;
template class QuadraticStabilizedStressFactor<3>;
template class QuadraticStabilizedForce<2>;
template class QuadraticStabilizedForce<3>;

}  // namespace ulsph
