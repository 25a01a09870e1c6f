/// Scalar references of the pair kernels of quadratic.hpp, written from the definitions of
/// METHOD.md section 6.2 rather than from the kernels' shortcuts: the moment matrix solved by a
/// full-pivot LU instead of LDLT, the self weights written out (G2_i(x_i) = -sum_j G2_j(x_i), the
/// same for H2 and g) instead of sums of differences, and the force scattered from
/// -T_j = -sum_i V_i P_i s_j(x_i) over the two-ring weights s_j instead of gathered through the
/// symmetry of the weights and the reverse pairs. For the tests that check the kernels;
/// test-only, not installed.
#pragma once

#include "ulsph/kernels/quadratic.hpp"
#include "ulsph/kernels/total_lagrangian_reference.hpp"

#include <Eigen/Eigenvalues>
#include <Eigen/LU>

#include <utility>
#include <vector>

namespace ulsph::kernels::reference {

/// The per-pair and per-particle inputs of the quadratic kernels, SoA (pair arrays indexed by p).
template <int D>
struct QuadraticInputs {
    PairLists pl;
    const double* w;
    VecIn<D> G2, H2h;  ///< per pair
    VecIn<D> x, Xr, l, beta;
    const double* Vr;
    MatIn<D> L, P;
    double eta;
};

/// G2_j(x_i) (or H2_j(x_i) h) for j a neighbour of i through the pair p, and the self weight
/// -sum_j of the pairs of i: the weights of psi_j in sum_j psi_j G2_j(x_i) with j in N(i) and i.
template <int D>
std::vector<std::pair<std::int64_t, V<D>>> with_self(PairLists pl, VecIn<D> pair_weight, std::int64_t i) {
    std::vector<std::pair<std::int64_t, V<D>>> r;
    V<D> self = V<D>::Zero();
    for (std::int64_t p = pl.offsets[i]; p < pl.offsets[i + 1]; ++p) {
        r.emplace_back(pl.indices[p], get<D>(pair_weight, p));
        self -= r.back().second;
    }
    r.emplace_back(i, self);
    return r;
}

/// g_k(x_i) . h for the neighbours k of i and i itself: w_ik (dX_ik . l_i), and minus their sum.
template <int D>
std::vector<std::pair<std::int64_t, double>> gradient_dot_h(const QuadraticInputs<D>& in, std::int64_t i) {
    std::vector<std::pair<std::int64_t, double>> r;
    double self = 0.0;
    for (std::int64_t p = in.pl.offsets[i]; p < in.pl.offsets[i + 1]; ++p) {
        const std::int64_t k = in.pl.indices[p];
        r.emplace_back(k, in.w[p] * (get<D>(in.Xr, i) - get<D>(in.Xr, k)).dot(get<D>(in.l, i)));
        self -= r.back().second;
    }
    r.emplace_back(i, self);
    return r;
}

/// The weights of particle i: M_i = sum_j omega_j p p^T (p at d_j / h), a_j = omega_j M_i^-1 p by
/// a full-pivot LU; writes G2, H2h of the pairs of i and l_i = L_i h, returns lambda_min /
/// lambda_max of M_i (-1 when lambda_max <= 0). The weights are written whatever the ratio.
template <int D>
double quadratic_weights(const Kernel<D>& kernel, PairLists pl, VecIn<D> Xr, const double* Vr, MatIn<D> L, double hc,
                         std::int64_t i, VecOut<D> G2, VecOut<D> H2h, VecOut<D> l) {
    constexpr int m = quadratic_basis<D>;
    using VM = Eigen::Matrix<double, m, 1>;
    const double h = kernel.h();
    const V<D> hv = V<D>::Constant(hc);
    auto basis = [&](const V<D>& d) {
        VM q;
        int k = D;
        for (int a = 0; a < D; ++a) q[a] = d[a] / h;
        for (int a = 0; a < D; ++a)
            for (int b = a; b < D; ++b) q[k++] = (a == b ? 0.5 : 1.0) * d[a] * d[b] / (h * h);
        return q;
    };
    Eigen::Matrix<double, m, m> Mq = Eigen::Matrix<double, m, m>::Zero();
    for (std::int64_t p = pl.offsets[i]; p < pl.offsets[i + 1]; ++p) {
        const V<D> d = get<D>(Xr, pl.indices[p]) - get<D>(Xr, i);
        Mq += Vr[pl.indices[p]] * kernel.value(d.norm()) * basis(d) * basis(d).transpose();
    }
    const V<D> li = get<D>(L, i) * hv;
    for (int a = 0; a < D; ++a) l[a][i] = li[a];
    const auto lu = Mq.fullPivLu();
    for (std::int64_t p = pl.offsets[i]; p < pl.offsets[i + 1]; ++p) {
        const std::int64_t j = pl.indices[p];
        const V<D> d = get<D>(Xr, j) - get<D>(Xr, i);
        const VM a = Vr[j] * kernel.value(d.norm()) * lu.solve(basis(d));
        M<D> H;
        int k = D;
        for (int u = 0; u < D; ++u)
            for (int v = u; v < D; ++v) H(u, v) = H(v, u) = a[k++] / (h * h);
        const V<D> Hh = H * hv;
        for (int u = 0; u < D; ++u) {
            G2[u][p] = a[u] / h;
            H2h[u][p] = Hh[u];
        }
    }
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, m, m>> eig(Mq, Eigen::EigenvaluesOnly);
    const auto& ev = eig.eigenvalues();
    return ev.maxCoeff() > 0.0 ? ev.minCoeff() / ev.maxCoeff() : -1.0;
}

/// f2_i = sum_{j in N(i), i} x_j (x) G2_j(x_i).
template <int D>
M<D> quadratic_increment(const QuadraticInputs<D>& in, std::int64_t i) {
    M<D> f2 = M<D>::Zero();
    for (const auto& [j, G] : with_self<D>(in.pl, in.G2, i)) f2 += get<D>(in.x, j) * G.transpose();
    return f2;
}

/// F_i = (f0_i + eta [sum_{j in N(i), i} x_j (x) H2_j(x_i) h - sum_{k in N(i), i} f2_k (g_k(x_i) . h)]) F^r_i.
template <int D>
M<D> quadratic_gradient(const QuadraticInputs<D>& in, MatIn<D> f0, MatIn<D> f2, MatIn<D> Fr, std::int64_t i) {
    M<D> bracket = M<D>::Zero();
    for (const auto& [j, Hh] : with_self<D>(in.pl, in.H2h, i)) bracket += get<D>(in.x, j) * Hh.transpose();
    for (const auto& [k, gh] : gradient_dot_h<D>(in, i)) bracket -= gh * get<D>(f2, k);
    return (get<D>(f0, i) + in.eta * bracket) * get<D>(Fr, i);
}

/// Q_k = sum_{i : k in N(i), and k} V_i P_i (g_k(x_i) . h), scattered from every particle i: the
/// n particles' Q, each D x D.
template <int D>
std::vector<M<D>> quadratic_stress_factor(const QuadraticInputs<D>& in, std::int64_t n) {
    std::vector<M<D>> Q(static_cast<std::size_t>(n), M<D>::Zero());
    for (std::int64_t i = 0; i < n; ++i)
        for (const auto& [k, gh] : gradient_dot_h<D>(in, i))
            Q[static_cast<std::size_t>(k)] += in.Vr[i] * gh * get<D>(in.P, i);
    return Q;
}

/// -T_j = -sum_i V_i P_i s_j(x_i), s_j(x_i) = g_j(x_i) + eta [H2_j(x_i) h - sum_k G2_j(x_k) (g_k(x_i) . h)],
/// with g_j(x_i) = L_i w_ij dX_ij and g_i(x_i) = -sum_j g_j(x_i): scattered from every particle i
/// to the two-ring of j it reaches. The n particles' forces.
template <int D>
std::vector<V<D>> quadratic_force(const QuadraticInputs<D>& in, std::int64_t n) {
    std::vector<V<D>> f(static_cast<std::size_t>(n), V<D>::Zero());
    for (std::int64_t i = 0; i < n; ++i) {
        const M<D> VP = in.Vr[i] * get<D>(in.P, i);
        V<D> g_self = V<D>::Zero();
        for (std::int64_t p = in.pl.offsets[i]; p < in.pl.offsets[i + 1]; ++p) {
            const std::int64_t j = in.pl.indices[p];
            const V<D> g = get<D>(in.L, i) * (in.w[p] * (get<D>(in.Xr, i) - get<D>(in.Xr, j)));
            f[static_cast<std::size_t>(j)] -= VP * g;
            g_self -= g;
        }
        f[static_cast<std::size_t>(i)] -= VP * g_self;
        for (const auto& [j, Hh] : with_self<D>(in.pl, in.H2h, i)) f[static_cast<std::size_t>(j)] -= in.eta * VP * Hh;
        for (const auto& [k, gh] : gradient_dot_h<D>(in, i))
            for (const auto& [j, G] : with_self<D>(in.pl, in.G2, k))
                f[static_cast<std::size_t>(j)] += in.eta * gh * (VP * G);
    }
    return f;
}

}  // namespace ulsph::kernels::reference
