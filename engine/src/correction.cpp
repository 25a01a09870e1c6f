// Kernel and Hessian corrections (METHOD.md sections 3 and 6), SIMD path and scalar reference.
#include "ulsph/kernels/radial_simd.hpp"
#include "ulsph/stages.hpp"

#include "loop_helpers.hpp"

#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <sstream>
#include <utility>

namespace ulsph {
namespace {

/// Unique index pairs p <= q and triples p <= q <= s of symmetric tensors.
template <int D>
struct Sym {
    static constexpr int n2 = D * (D + 1) / 2;
    static constexpr int n3 = D * (D + 1) * (D + 2) / 6;
    std::array<std::array<int, 2>, n2> two{};
    std::array<std::array<int, 3>, n3> three{};
    constexpr Sym() {
        int k = 0;
        for (int p = 0; p < D; ++p)
            for (int q = p; q < D; ++q) two[k++] = {p, q};
        k = 0;
        for (int p = 0; p < D; ++p)
            for (int q = p; q < D; ++q)
                for (int s = q; s < D; ++s) three[k++] = {p, q, s};
    }
};

}  // namespace

/// Per-particle pair sums, over the neighbours k of particle i with dX = X_i - X_k,
/// w = V_k c, wa = V_k (W'' - c) / r^2:
///   M2 = sum w dX dX, beta = sum w dX, sw = sum w                      (gradient)
///   Mx = sum V dX dX, m0 = sum V dX, S2 = sum wa dX dX, S3 = sum wa dX dX dX  (Hessian)
template <int D>
struct KernelCorrection<D>::Moments {
    std::array<double, Sym<D>::n2> M2{}, Mx{}, S2{};
    std::array<double, Sym<D>::n3> S3{};
    std::array<double, D> beta{}, m0{};
    double sw = 0.0;
};

template <int D>
void KernelCorrection<D>::finish_particle(StepContext<D>& ctx, Index i, const Moments& m,
                                          std::vector<double>& condition) const {
    constexpr Sym<D> sym;
    auto& ps = ctx.state.particles;
    Mat<D> M, Mx, S2;
    for (int k = 0; k < Sym<D>::n2; ++k) {
        const auto [p, q] = sym.two[static_cast<std::size_t>(k)];
        M(p, q) = M(q, p) = -m.M2[static_cast<std::size_t>(k)];
        Mx(p, q) = Mx(q, p) = m.Mx[static_cast<std::size_t>(k)];
        S2(p, q) = S2(q, p) = m.S2[static_cast<std::size_t>(k)];
    }
    Vec<D> beta;
    for (int a = 0; a < D; ++a) beta[a] = m.beta[static_cast<std::size_t>(a)];
    // M = sum_k V_k gradW_k (x) (X_k - X_i) is symmetric positive definite when the neighbours
    // span the space; the ratio of its extreme eigenvalues says how well.
    // Closed-form eigenvalues (2x2, 3x3): an iterative solver here cost more than the sums.
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, D, D>> eig;
    eig.computeDirect(Eigen::Matrix<double, D, D>(M), Eigen::EigenvaluesOnly);
    const auto ev = eig.eigenvalues();
    double ratio = ev.maxCoeff() > 0.0 ? ev.minCoeff() / ev.maxCoeff() : -1.0;
    Mat<D> L = Mat<D>::Zero();
    if (ratio > min_condition_ratio) {
        L = M.inverse();
        L = 0.5 * (L + L.transpose()).eval();
    }
    ps.mat(Field::Correction).set(i, L);
    ps.vec(Field::GradSum).set(i, beta);
    if (o_.hessian) {
        Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, D, D>> eigx;
        eigx.computeDirect(Eigen::Matrix<double, D, D>(Mx), Eigen::EigenvaluesOnly);
        const auto evx = eigx.eigenvalues();
        const double rx = evx.maxCoeff() > 0.0 ? evx.minCoeff() / evx.maxCoeff() : -1.0;
        ratio = std::min(ratio, rx);
        const Vec<D> h = Vec<D>::Constant(ctx.settings.stabilization_component());
        Mat<D> Ah = Mat<D>::Zero();
        Vec<D> self = Vec<D>::Zero();
        if (ratio > min_condition_ratio) {
            const Mat<D> Mxi = Mx.inverse();
            // T_pqs = sum_k V_k HW_k,pq (X_k - X_i)_s = -S3_pqs - delta_pq beta_s
            double S3[D][D][D];
            for (int k = 0; k < Sym<D>::n3; ++k) {
                const auto [p, q, t] = sym.three[static_cast<std::size_t>(k)];
                const double v = m.S3[static_cast<std::size_t>(k)];
                S3[p][q][t] = S3[p][t][q] = S3[q][p][t] = S3[q][t][p] = S3[t][p][q] = S3[t][q][p] = v;
            }
            double A[D][D][D];
            for (int p = 0; p < D; ++p)
                for (int q = 0; q < D; ++q)
                    for (int t = 0; t < D; ++t) {
                        double v = 0.0;
                        for (int s = 0; s < D; ++s) v += (-S3[p][q][s] - (p == q ? beta[s] : 0.0)) * Mxi(s, t);
                        A[p][q][t] = v;
                    }
            const double w0 = w0_;
            const double Vi = ps.scalar(o_.volume)[i];
            // B = (1/V_i) [ -sum_k V_k HW_k + sum_k V_k A.(X_k - X_i) ], self term V_i W''(0) I included
            Mat<D> B = -(S2 + (m.sw + Vi * w0) * Mat<D>::Identity());
            for (int p = 0; p < D; ++p)
                for (int q = 0; q < D; ++q)
                    for (int s = 0; s < D; ++s) B(p, q) -= A[p][q][s] * m.m0[static_cast<std::size_t>(s)];
            B /= Vi;
            for (int p = 0; p < D; ++p)
                for (int s = 0; s < D; ++s)
                    for (int q = 0; q < D; ++q) Ah(p, s) += A[p][q][s] * h[q];
            self = Vi * (w0 * h + B * h);
        }
        ps.mat(Field::HessianA).set(i, Ah);
        ps.vec(Field::CorrectedH).set(i, L * h);
        ps.vec(Field::HessianSelf).set(i, self);
    }
    condition[static_cast<std::size_t>(i)] = ratio;
}

template <int D>
void KernelCorrection<D>::run_reference(StepContext<D>& ctx, std::vector<double>& condition) {
    auto& s = ctx.state;
    const auto& nl = s.neighbours;
    const kernels::Kernel<D> kernel(ctx.settings.kernel, ctx.settings.smoothing_length());
    const auto X = std::as_const(s.particles).vec(o_.reference);
    const double* V = std::as_const(s.particles).scalar(o_.volume);
    double* w = s.pairs.scalar(Field::PairWeight);
    double* wa = o_.hessian ? s.pairs.scalar(Field::HessianPairWeight) : nullptr;
    constexpr Sym<D> sym;
    ctx.pool.for_ranges(s.n, [&](Index b, Index e) {
        for (Index i = b; i < e; ++i) {
            Moments m;
            const Vec<D> Xi = X.get(i);
            for (Index p = nl.begin(i); p < nl.end(i); ++p) {
                const Index j = nl.indices[static_cast<std::size_t>(p)];
                const Vec<D> dX = Xi - X.get(j);
                const double r = dX.norm();
                const auto k = kernel.radial(r);
                const double c = k.d1 / r;
                w[p] = V[j] * c;
                const double a = V[j] * (k.d2 - c) / (r * r);
                if (wa) wa[p] = a;
                for (int t = 0; t < Sym<D>::n2; ++t) {
                    const auto [u, v] = sym.two[static_cast<std::size_t>(t)];
                    m.M2[static_cast<std::size_t>(t)] += w[p] * dX[u] * dX[v];
                    m.Mx[static_cast<std::size_t>(t)] += V[j] * dX[u] * dX[v];
                    m.S2[static_cast<std::size_t>(t)] += a * dX[u] * dX[v];
                }
                for (int t = 0; t < Sym<D>::n3; ++t) {
                    const auto [u, v, z] = sym.three[static_cast<std::size_t>(t)];
                    m.S3[static_cast<std::size_t>(t)] += a * dX[u] * dX[v] * dX[z];
                }
                for (int u = 0; u < D; ++u) {
                    m.beta[static_cast<std::size_t>(u)] += w[p] * dX[u];
                    m.m0[static_cast<std::size_t>(u)] += V[j] * dX[u];
                }
                m.sw += w[p];
            }
            finish_particle(ctx, i, m, condition);
        }
    });
}

template <int D>
void KernelCorrection<D>::run_simd(StepContext<D>& ctx, std::vector<double>& condition) {
    using batch = xsimd::batch<double>;
    constexpr Index W = static_cast<Index>(batch::size);
    auto& s = ctx.state;
    const auto& nl = s.neighbours;
    const Index pairs = nl.pairs();
    for (auto& b : dX_)
        b.resize_for_overwrite(pairs);
    vj_.resize_for_overwrite(pairs);
    const kernels::Kernel<D> kernel(ctx.settings.kernel, ctx.settings.smoothing_length());
    const auto X = std::as_const(s.particles).vec(o_.reference);
    const double* V = std::as_const(s.particles).scalar(o_.volume);
    double* w = s.pairs.scalar(Field::PairWeight);
    double* wa = o_.hessian ? s.pairs.scalar(Field::HessianPairWeight) : nullptr;
    std::array<double*, D> dX;
    for (int a = 0; a < D; ++a) dX[a] = dX_[a].data();
    double* vj = vj_.data();
    const bool hess = o_.hessian;
    constexpr Sym<D> sym;

    ctx.pool.for_ranges(s.n, [&](Index b, Index e) {
        // 1. Gather the neighbours' data once into per-pair SoA arrays.
        for (Index i = b; i < e; ++i)
            for (Index p = nl.begin(i); p < nl.end(i); ++p) {
                const Index j = nl.indices[static_cast<std::size_t>(p)];
                for (int a = 0; a < D; ++a) dX[a][p] = X.c[a][i] - X.c[a][j];
                vj[p] = V[j];
            }
        // 2. Kernel derivatives: a flat vector loop over this chunk's pairs.
        const Index p0 = nl.begin(b), p1 = nl.begin(e);
        auto radial = [&](auto r2, auto vol, auto& wo, auto& wao) {
            using T = std::decay_t<decltype(r2)>;
            const T r = sqrt(r2);
            T c, d2;
            kernels::radial_c_d2<D>(kernel, r, c, d2);
            wo = vol * c;
            wao = vol * (d2 - c) / r2;
        };
        Index p = p0;
        for (; p + W <= p1; p += W) {
            batch r2(0.0);
            for (int a = 0; a < D; ++a) {
                const batch d = batch::load_unaligned(dX[a] + p);
                r2 = xsimd::fma(d, d, r2);
            }
            batch wo, wao;
            radial(r2, batch::load_unaligned(vj + p), wo, wao);
            wo.store_unaligned(w + p);
            if (hess) wao.store_unaligned(wa + p);
        }
        for (; p < p1; ++p) {
            double r2 = 0.0;
            for (int a = 0; a < D; ++a) r2 += dX[a][p] * dX[a][p];
            double wo, wao;
            using std::sqrt;
            radial(r2, vj[p], wo, wao);
            w[p] = wo;
            if (hess) wa[p] = wao;
        }
        // 3. Moment sums: vector loops over each particle's contiguous pairs.
        for (Index i = b; i < e; ++i) {
            Moments m;
            std::array<batch, Sym<D>::n2> M2, Mx, S2;
            std::array<batch, Sym<D>::n3> S3;
            std::array<batch, D> be, m0;
            M2.fill(batch(0.0));
            Mx.fill(batch(0.0));
            S2.fill(batch(0.0));
            S3.fill(batch(0.0));
            be.fill(batch(0.0));
            m0.fill(batch(0.0));
            batch sw(0.0);
            const Index q0 = nl.begin(i), q1 = nl.end(i);
            Index q = q0;
            for (; q + W <= q1; q += W) {
                std::array<batch, D> d;
                for (int a = 0; a < D; ++a) d[a] = batch::load_unaligned(dX[a] + q);
                const batch wq = batch::load_unaligned(w + q);
                sw += wq;
                for (int a = 0; a < D; ++a) be[a] = xsimd::fma(wq, d[a], be[a]);
                for (int t = 0; t < Sym<D>::n2; ++t) {
                    const auto [u, v] = sym.two[static_cast<std::size_t>(t)];
                    M2[t] = xsimd::fma(wq * d[u], d[v], M2[t]);
                }
                if (hess) {
                    const batch vq = batch::load_unaligned(vj + q);
                    const batch aq = batch::load_unaligned(wa + q);
                    for (int a = 0; a < D; ++a) m0[a] = xsimd::fma(vq, d[a], m0[a]);
                    for (int t = 0; t < Sym<D>::n2; ++t) {
                        const auto [u, v] = sym.two[static_cast<std::size_t>(t)];
                        const batch dd = d[u] * d[v];
                        Mx[t] = xsimd::fma(vq, dd, Mx[t]);
                        S2[t] = xsimd::fma(aq, dd, S2[t]);
                    }
                    for (int t = 0; t < Sym<D>::n3; ++t) {
                        const auto [u, v, z] = sym.three[static_cast<std::size_t>(t)];
                        S3[t] = xsimd::fma(aq * d[u], d[v] * d[z], S3[t]);
                    }
                }
            }
            for (int t = 0; t < Sym<D>::n2; ++t) {
                m.M2[t] = xsimd::hadd(M2[t]);
                m.Mx[t] = xsimd::hadd(Mx[t]);
                m.S2[t] = xsimd::hadd(S2[t]);
            }
            for (int t = 0; t < Sym<D>::n3; ++t) m.S3[t] = xsimd::hadd(S3[t]);
            for (int a = 0; a < D; ++a) {
                m.beta[a] = xsimd::hadd(be[a]);
                m.m0[a] = xsimd::hadd(m0[a]);
            }
            m.sw = xsimd::hadd(sw);
            for (; q < q1; ++q) {
                double d[D];
                for (int a = 0; a < D; ++a) d[a] = dX[a][q];
                m.sw += w[q];
                for (int a = 0; a < D; ++a) m.beta[a] += w[q] * d[a];
                for (int t = 0; t < Sym<D>::n2; ++t) {
                    const auto [u, v] = sym.two[static_cast<std::size_t>(t)];
                    m.M2[t] += w[q] * d[u] * d[v];
                    if (hess) {
                        m.Mx[t] += vj[q] * d[u] * d[v];
                        m.S2[t] += wa[q] * d[u] * d[v];
                    }
                }
                if (hess) {
                    for (int a = 0; a < D; ++a) m.m0[a] += vj[q] * d[a];
                    for (int t = 0; t < Sym<D>::n3; ++t) {
                        const auto [u, v, z] = sym.three[static_cast<std::size_t>(t)];
                        m.S3[t] += wa[q] * d[u] * d[v] * d[z];
                    }
                }
            }
            finish_particle(ctx, i, m, condition);
        }
    });
}

template <int D>
void KernelCorrection<D>::run(StepContext<D>& ctx) {
    auto& s = ctx.state;
    const auto& nl = s.neighbours;
    s.pairs.allocate_for_overwrite(Field::PairWeight, nl.pairs());
    if (o_.hessian) s.pairs.allocate_for_overwrite(Field::HessianPairWeight, nl.pairs());
    // Coincident particles would divide by r = 0 below; they are a malformed body.
    std::vector<double> condition(static_cast<std::size_t>(s.n), 1.0);
    w0_ = kernels::Kernel<D>(ctx.settings.kernel, ctx.settings.smoothing_length()).radial(0.0).d2;
    if (o_.simd)
        run_simd(ctx, condition);
    else
        run_reference(ctx, condition);
    const Index bad = detail::first_failure(ctx.pool, s.n, [&](Index i) {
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
