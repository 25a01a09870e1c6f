/// Scalar reference of kernel_correction (correction.hpp), written pair by pair from the formulas
/// over the plain SoA arrays (Eigen arithmetic, no scratch), sharing only the dense per-particle
/// algebra (finish_correction). For the tests and the stage's `simd = false` path; not installed.
#pragma once

#include "ulsph/kernels/correction.hpp"

#include <Eigen/Core>

#include <cmath>

namespace ulsph::kernels::reference {

template <int D>
void kernel_correction(const Kernel<D>& kernel, PairLists pl, VecIn<D> X, const double* V, const CorrectionOptions& o,
                       ParticleRange r, double* w, double* wa, const CorrectionOutputs<D>& out) {
    using Vec = Eigen::Matrix<double, D, 1>;
    constexpr Sym<D> sym;
    const double w0 = kernel.radial(0.0).d2;
    for (std::int64_t i = r.begin; i < r.end; ++i) {
        CorrectionMoments<D> m;
        Vec Xi;
        for (int a = 0; a < D; ++a) Xi[a] = X[a][i];
        for (std::int64_t p = pl.offsets[i]; p < pl.offsets[i + 1]; ++p) {
            const std::int64_t j = pl.indices[p];
            Vec dX;
            for (int a = 0; a < D; ++a) dX[a] = Xi[a] - X[a][j];
            const double rr = dX.norm();
            const auto k = kernel.radial(rr);
            const double c = k.d1 / rr;
            w[p] = V[j] * c;
            const double ap = V[j] * (k.d2 - c) / (rr * rr);
            if (o.hessian) wa[p] = ap;
            for (int t = 0; t < Sym<D>::n2; ++t) {
                const auto [u, v] = sym.two[static_cast<std::size_t>(t)];
                m.M2[static_cast<std::size_t>(t)] += w[p] * dX[u] * dX[v];
                m.Mx[static_cast<std::size_t>(t)] += V[j] * dX[u] * dX[v];
                m.S2[static_cast<std::size_t>(t)] += ap * dX[u] * dX[v];
            }
            for (int t = 0; t < Sym<D>::n3; ++t) {
                const auto [u, v, z] = sym.three[static_cast<std::size_t>(t)];
                m.S3[static_cast<std::size_t>(t)] += ap * dX[u] * dX[v] * dX[z];
            }
            for (int u = 0; u < D; ++u) {
                m.beta[static_cast<std::size_t>(u)] += w[p] * dX[u];
                m.m0[static_cast<std::size_t>(u)] += V[j] * dX[u];
            }
            m.sw += w[p];
        }
        finish_correction<D>(m, V[i], w0, o, i, out);
    }
}

}  // namespace ulsph::kernels::reference
