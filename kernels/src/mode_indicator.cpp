// The mode indicator of mode_indicator.hpp: a plain loop over each particle's pairs with Eigen
// fixed-size arithmetic (the engine's diagnostics ran it so before it moved here).
#include "ulsph/kernels/mode_indicator.hpp"

#include "ulsph/kernels/soa.hpp"

#include <Eigen/Core>

namespace ulsph::kernels {

template <int D>
void mode_indicator(const Kernel<D>& kernel, PairLists pl, VecIn<D> x, VecIn<D> X, MatIn<D> F, ParticleRange r,
                    double* e) {
    using Vec = Eigen::Matrix<double, D, 1, Eigen::ColMajor | Eigen::DontAlign>;
    using Mat = Eigen::Matrix<double, D, D, Eigen::ColMajor | Eigen::DontAlign>;
    for (std::int64_t i = r.begin; i < r.end; ++i) {
        const Mat Fi = load<Mat>(F, i);
        double num = 0.0, den = 0.0;
        for (std::int64_t p = pl.offsets[i]; p < pl.offsets[i + 1]; ++p) {
            const std::int64_t j = pl.indices[p];
            const Vec dX = load<Vec>(X, j) - load<Vec>(X, i);
            const double W = kernel.value(dX.norm());
            num += W * (load<Vec>(x, j) - load<Vec>(x, i) - Fi * dX).norm();
            den += W * dX.norm();
        }
        e[i] = den > 0.0 ? num / den : 0.0;
    }
}

template void mode_indicator<2>(const Kernel<2>&, PairLists, VecIn<2>, VecIn<2>, MatIn<2>, ParticleRange, double*);
template void mode_indicator<3>(const Kernel<3>&, PairLists, VecIn<3>, VecIn<3>, MatIn<3>, ParticleRange, double*);

}  // namespace ulsph::kernels
