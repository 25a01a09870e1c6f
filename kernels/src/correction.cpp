// The kernel and Hessian corrections of correction.hpp: the neighbours' data gathered once into
// per-pair SoA scratch, the kernel derivatives as a flat xsimd loop over the range's pairs
// (radial_simd.hpp: the formula written once for double and batches), the moment sums as xsimd
// loops over each particle's contiguous pairs, then the dense per-particle algebra (Eigen).
#include "ulsph/kernels/correction.hpp"

#include "ulsph/kernels/radial_simd.hpp"

#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#include <Eigen/LU>

#include <algorithm>
#include <vector>


namespace ulsph::kernels {

template <int D>
void finish_correction(const CorrectionMoments<D>& m, double Vi, double w0, const CorrectionOptions& o,
                       std::int64_t i, const CorrectionOutputs<D>& out) {
    using Mat = Eigen::Matrix<double, D, D>;
    using Vec = Eigen::Matrix<double, D, 1>;
    constexpr Sym<D> sym;
    Mat M, Mx, S2;
    for (int k = 0; k < Sym<D>::n2; ++k) {
        const auto [p, q] = sym.two[static_cast<std::size_t>(k)];
        M(p, q) = M(q, p) = -m.M2[static_cast<std::size_t>(k)];
        Mx(p, q) = Mx(q, p) = m.Mx[static_cast<std::size_t>(k)];
        S2(p, q) = S2(q, p) = m.S2[static_cast<std::size_t>(k)];
    }
    Vec beta;
    for (int a = 0; a < D; ++a) beta[a] = m.beta[static_cast<std::size_t>(a)];
    // M = sum_k V_k gradW_k (x) (X_k - X_i) is symmetric positive definite when the neighbours
    // span the space; the ratio of its extreme eigenvalues says how well.
    // Closed-form eigenvalues (2x2, 3x3): an iterative solver here cost more than the sums.
    Eigen::SelfAdjointEigenSolver<Mat> eig;
    eig.computeDirect(M, Eigen::EigenvaluesOnly);
    const auto ev = eig.eigenvalues();
    double ratio = ev.maxCoeff() > 0.0 ? ev.minCoeff() / ev.maxCoeff() : -1.0;
    Mat L = Mat::Zero();
    if (ratio > o.min_condition_ratio) {
        L = M.inverse();
        L = 0.5 * (L + L.transpose()).eval();
    }
    for (int a = 0; a < D; ++a) {
        for (int c = 0; c < D; ++c) out.L[D * a + c][i] = L(a, c);
        out.beta[a][i] = beta[a];
    }
    if (o.hessian) {
        Eigen::SelfAdjointEigenSolver<Mat> eigx;
        eigx.computeDirect(Mx, Eigen::EigenvaluesOnly);
        const auto evx = eigx.eigenvalues();
        const double rx = evx.maxCoeff() > 0.0 ? evx.minCoeff() / evx.maxCoeff() : -1.0;
        ratio = std::min(ratio, rx);
        const Vec h = Vec::Constant(o.h);
        Mat Ah = Mat::Zero();
        Vec self = Vec::Zero();
        if (ratio > o.min_condition_ratio) {
            const Mat Mxi = Mx.inverse();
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
            // B = (1/V_i) [ -sum_k V_k HW_k + sum_k V_k A.(X_k - X_i) ], self term V_i W''(0) I included
            Mat B = -(S2 + (m.sw + Vi * w0) * Mat::Identity());
            for (int p = 0; p < D; ++p)
                for (int q = 0; q < D; ++q)
                    for (int s = 0; s < D; ++s) B(p, q) -= A[p][q][s] * m.m0[static_cast<std::size_t>(s)];
            B /= Vi;
            for (int p = 0; p < D; ++p)
                for (int s = 0; s < D; ++s)
                    for (int q = 0; q < D; ++q) Ah(p, s) += A[p][q][s] * h[q];
            self = Vi * (w0 * h + B * h);
        }
        const Vec Lh = L * h;
        for (int a = 0; a < D; ++a) {
            for (int c = 0; c < D; ++c) out.Ah[D * a + c][i] = Ah(a, c);
            out.Lh[a][i] = Lh[a];
            out.self[a][i] = self[a];
        }
    }
    out.condition[i] = ratio;
}

namespace {

/// The particles [b, e): their pairs' dX and V_j in `scratch` (indexed from the block's first pair
/// q0, (D + 1) arrays of `stride`), then the radial loop, then the moments.
template <int D>
void correction_block(const Kernel<D>& kernel, PairLists pl, VecIn<D> X, const double* V, const CorrectionOptions& o,
                      std::int64_t b, std::int64_t e, double* scratch, std::int64_t stride, double* w, double* wa,
                      const CorrectionOutputs<D>& out) {
    using batch = xsimd::batch<double>;
    constexpr std::int64_t W = static_cast<std::int64_t>(batch::size);
    constexpr Sym<D> sym;
    const std::int64_t q0 = pl.offsets[b];
    std::array<double*, D> dX;
    for (int a = 0; a < D; ++a) dX[a] = scratch + a * stride;
    double* vj = scratch + D * stride;
    const bool hess = o.hessian;
    const double w0 = kernel.radial(0.0).d2;

    // 1. Gather the neighbours' data once into per-pair SoA arrays (cache-resident: one block).
    for (std::int64_t i = b; i < e; ++i)
        for (std::int64_t p = pl.offsets[i]; p < pl.offsets[i + 1]; ++p) {
            const std::int64_t j = pl.indices[p];
            for (int a = 0; a < D; ++a) dX[a][p - q0] = X[a][i] - X[a][j];
            vj[p - q0] = V[j];
        }
    // 2. Kernel derivatives: a flat vector loop over the block's pairs. The last partial vector
    // goes through the same batch code (padded), so a pair's bits do not depend on the blocks.
    const std::int64_t p1 = pl.offsets[e];
    const auto block = [&](const std::array<const double*, D>& d, const double* vol, double* wo, double* wao) {
        batch r2(0.0);
        for (int a = 0; a < D; ++a) {
            const batch da = batch::load_unaligned(d[a]);
            r2 = xsimd::fma(da, da, r2);
        }
        const batch rr = xsimd::sqrt(r2);
        batch c, d2;
        radial_c_d2<D>(kernel, rr, c, d2);
        const batch v = batch::load_unaligned(vol);
        (v * c).store_unaligned(wo);
        if (hess) (v * (d2 - c) / r2).store_unaligned(wao);
    };
    std::int64_t p = q0;
    for (; p + W <= p1; p += W) {
        std::array<const double*, D> d;
        for (int a = 0; a < D; ++a) d[a] = dX[a] + (p - q0);
        block(d, vj + (p - q0), w + p, wa + p);
    }
    if (p < p1) {
        alignas(64) double dt[D][W], vt[W], wt[W], wat[W];
        const std::int64_t m = p1 - p;
        for (std::int64_t l = 0; l < W; ++l) {
            for (int a = 0; a < D; ++a) dt[a][l] = l < m ? dX[a][p - q0 + l] : 1.0;  // padding: r > 0, weight 0
            vt[l] = l < m ? vj[p - q0 + l] : 0.0;
        }
        std::array<const double*, D> d;
        for (int a = 0; a < D; ++a) d[a] = dt[a];
        block(d, vt, wt, wat);
        for (std::int64_t l = 0; l < m; ++l) {
            w[p + l] = wt[l];
            if (hess) wa[p + l] = wat[l];
        }
    }
    // 3. Moment sums: vector loops over each particle's contiguous pairs.
    for (std::int64_t i = b; i < e; ++i) {
        CorrectionMoments<D> m;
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
        const std::int64_t q1 = pl.offsets[i + 1];
        std::int64_t q = pl.offsets[i];
        for (; q + W <= q1; q += W) {
            std::array<batch, D> d;
            for (int a = 0; a < D; ++a) d[a] = batch::load_unaligned(dX[a] + (q - q0));
            const batch wq = batch::load_unaligned(w + q);
            sw += wq;
            for (int a = 0; a < D; ++a) be[a] = xsimd::fma(wq, d[a], be[a]);
            for (int t = 0; t < Sym<D>::n2; ++t) {
                const auto [u, v] = sym.two[static_cast<std::size_t>(t)];
                M2[t] = xsimd::fma(wq * d[u], d[v], M2[t]);
            }
            if (hess) {
                const batch vq = batch::load_unaligned(vj + (q - q0));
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
            for (int a = 0; a < D; ++a) d[a] = dX[a][q - q0];
            m.sw += w[q];
            for (int a = 0; a < D; ++a) m.beta[a] += w[q] * d[a];
            for (int t = 0; t < Sym<D>::n2; ++t) {
                const auto [u, v] = sym.two[static_cast<std::size_t>(t)];
                m.M2[t] += w[q] * d[u] * d[v];
                if (hess) {
                    m.Mx[t] += vj[q - q0] * d[u] * d[v];
                    m.S2[t] += wa[q] * d[u] * d[v];
                }
            }
            if (hess) {
                for (int a = 0; a < D; ++a) m.m0[a] += vj[q - q0] * d[a];
                for (int t = 0; t < Sym<D>::n3; ++t) {
                    const auto [u, v, z] = sym.three[static_cast<std::size_t>(t)];
                    m.S3[t] += wa[q] * d[u] * d[v] * d[z];
                }
            }
        }
        finish_correction<D>(m, V[i], w0, o, i, out);
    }
}

}  // namespace

template <int D>
void kernel_correction(const Kernel<D>& kernel, PairLists pl, VecIn<D> X, const double* V, const CorrectionOptions& o,
                       ParticleRange r, double* w, double* wa, const CorrectionOutputs<D>& out) {
    // Blocks of particles whose per-pair scratch stays in L2 (64 particles of ~75 pairs: 150 kB
    // in 3-D). Scratch for the whole range (one array per pair field, as before) was written out
    // to memory and read back: about 40% of the Hessian correction's time by perf.
    constexpr std::int64_t block = 64;
    thread_local std::vector<double> scratch;
    for (std::int64_t bb = r.begin; bb < r.end; bb += block) {
        const std::int64_t be = std::min(r.end, bb + block);
        const std::int64_t stride = (pl.offsets[be] - pl.offsets[bb] + 7) / 8 * 8;
        const auto need = static_cast<std::size_t>((D + 1) * stride);
        if (scratch.size() < need) scratch.resize(need);
        correction_block<D>(kernel, pl, X, V, o, bb, be, scratch.data(), stride, w, wa, out);
    }
}

template void finish_correction<2>(const CorrectionMoments<2>&, double, double, const CorrectionOptions&, std::int64_t,
                                   const CorrectionOutputs<2>&);
template void finish_correction<3>(const CorrectionMoments<3>&, double, double, const CorrectionOptions&, std::int64_t,
                                   const CorrectionOutputs<3>&);
template void kernel_correction<2>(const Kernel<2>&, PairLists, VecIn<2>, const double*, const CorrectionOptions&,
                                   ParticleRange, double*, double*, const CorrectionOutputs<2>&);
template void kernel_correction<3>(const Kernel<3>&, PairLists, VecIn<3>, const double*, const CorrectionOptions&,
                                   ParticleRange, double*, double*, const CorrectionOutputs<3>&);

}  // namespace ulsph::kernels
