// The filter of reference_filter.hpp: the moments over each particle's pairs, a full-pivot LU of
// M2, then the weighted sum, with Eigen fixed-size arithmetic (the engine's filtered reference
// update ran it so before it moved here).
#include "ulsph/kernels/reference_filter.hpp"

#include "ulsph/kernels/soa.hpp"

#include <Eigen/Core>
#include <Eigen/LU>

#include <cmath>

namespace ulsph::kernels {

template <int D>
void reference_filter(const Kernel<D>& kernel, PairLists pl, VecIn<D> x, VecIn<D> xr, const double* Vr,
                      ParticleRange r, VecOut<D> filtered) {
    using Vec = Eigen::Matrix<double, D, 1, Eigen::ColMajor | Eigen::DontAlign>;
    using Mat = Eigen::Matrix<double, D, D, Eigen::ColMajor | Eigen::DontAlign>;
    const double w0 = kernel.value(0.0);
    for (std::int64_t i = r.begin; i < r.end; ++i) {
        // Moments of omega_j = V_j W_ij over the old reference, self included (d_i = 0).
        const Vec xri = load<Vec>(xr, i), xi = load<Vec>(x, i);
        double m0 = Vr[i] * w0;
        Vec m1 = Vec::Zero();
        Mat M2 = Mat::Zero();
        for (std::int64_t p = pl.offsets[i]; p < pl.offsets[i + 1]; ++p) {
            const std::int64_t j = pl.indices[p];
            const Vec d = load<Vec>(xr, j) - xri;
            const double w = Vr[j] * kernel.value(d.norm());
            m0 += w;
            m1 += w * d;
            M2 += w * d * d.transpose();
        }
        // phi_j = omega_j a (1 + c . d_j), c = -M2^-1 m1, a = 1 / (m0 + c . m1).
        Vec out = xi;
        bool ok = false;
        const Eigen::FullPivLU<Mat> lu(M2);
        if (lu.isInvertible()) {
            const Vec c = -lu.solve(m1);
            const double a = 1.0 / (m0 + c.dot(m1));
            if (std::isfinite(a)) {
                ok = true;
                for (std::int64_t p = pl.offsets[i]; p < pl.offsets[i + 1]; ++p) {
                    const std::int64_t j = pl.indices[p];
                    const Vec d = load<Vec>(xr, j) - xri;
                    const double phi = Vr[j] * kernel.value(d.norm()) * a * (1.0 + c.dot(d));
                    out += phi * (load<Vec>(x, j) - xi);
                }
            }
        }
        // A particle whose old neighbours do not span the space keeps its position.
        if (!ok) out = xi;
        store(filtered, i, out);
    }
}

template void reference_filter<2>(const Kernel<2>&, PairLists, VecIn<2>, VecIn<2>, const double*, ParticleRange,
                                  VecOut<2>);
template void reference_filter<3>(const Kernel<3>&, PairLists, VecIn<3>, VecIn<3>, const double*, ParticleRange,
                                  VecOut<3>);

}  // namespace ulsph::kernels
