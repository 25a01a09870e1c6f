// Ganzenmüller's hourglass force over CSR pair lists (hourglass.hpp): one pass per particle, its
// pairs in list order; the neighbour's x_j, X_j and F_j are gathered from the SoA fields.
#include "ulsph/kernels/hourglass.hpp"

#include <cmath>

namespace ulsph::kernels {

template <int D>
void hourglass_coefficients(PairLists pl, const Kernel<D>& kernel, VecIn<D> X, const double* V, double modulus,
                            ParticleRange r, double* c) {
    for (std::int64_t i = r.begin; i < r.end; ++i)
        for (std::int64_t p = pl.offsets[i]; p < pl.offsets[i + 1]; ++p) {
            const std::int64_t j = pl.indices[p];
            double r2 = 0.0;
            for (int a = 0; a < D; ++a) r2 += (X[a][j] - X[a][i]) * (X[a][j] - X[a][i]);
            c[p] = r2 > 0.0 ? modulus * V[i] * V[j] * kernel.value(std::sqrt(r2)) / r2 : 0.0;
        }
}

template <int D>
void hourglass_force(PairLists pl, const double* c, VecIn<D> X, VecIn<D> x, MatIn<D> F, ParticleRange r,
                     VecOut<D> f, VecOut<D> hg) {
    for (std::int64_t i = r.begin; i < r.end; ++i) {
        double Fi[D * D], acc[D] = {};
        for (int k = 0; k < D * D; ++k) Fi[k] = F[k][i];
        for (std::int64_t p = pl.offsets[i]; p < pl.offsets[i + 1]; ++p) {
            const std::int64_t j = pl.indices[p];
            double dX[D], dx[D], r2 = 0.0;
            for (int a = 0; a < D; ++a) {
                dX[a] = X[a][j] - X[a][i];
                dx[a] = x[a][j] - x[a][i];
                r2 += dx[a] * dx[a];
            }
            if (!(r2 > 0.0)) continue;
            // (gamma . x_ij) with gamma = 1/2 (F_i + F_j) X_ij - x_ij; the force is c g / r^2 x_ij.
            double g = 0.0;
            for (int a = 0; a < D; ++a) {
                double FX = 0.0;
                for (int b = 0; b < D; ++b) FX += (Fi[D * a + b] + F[D * a + b][j]) * dX[b];
                g += (0.5 * FX - dx[a]) * dx[a];
            }
            const double s = c[p] * g / r2;
            for (int a = 0; a < D; ++a) acc[a] -= s * dx[a];
        }
        for (int a = 0; a < D; ++a) {
            f[a][i] += acc[a];
            if (hg[0]) hg[a][i] = acc[a];
        }
    }
}

#define ULSPH_INSTANTIATE(D)                                                                                       \
    template void hourglass_coefficients<D>(PairLists, const Kernel<D>&, VecIn<D>, const double*, double,         \
                                            ParticleRange, double*);                                              \
    template void hourglass_force<D>(PairLists, const double*, VecIn<D>, VecIn<D>, MatIn<D>, ParticleRange,       \
                                     VecOut<D>, VecOut<D>);
ULSPH_INSTANTIATE(2)
ULSPH_INSTANTIATE(3)
#undef ULSPH_INSTANTIATE

}  // namespace ulsph::kernels
