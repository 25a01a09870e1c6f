// Ganzenmüller's hourglass force over CSR pair lists (hourglass.hpp): one pass per particle, its
// pairs in list order; the neighbour's x_j, X_j and F_j come from one gather record (a cache line in 2-D).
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

namespace hourglass_record {
template <int D>
void pack(VecIn<D> x, VecIn<D> X, MatIn<D> F, ParticleRange r, double* rec) {
    constexpr int S = stride<D>;
    for (std::int64_t i = r.begin; i < r.end; ++i) {
        double* q = rec + S * i;
        for (int a = 0; a < D; ++a) q[a] = x[a][i], q[D + a] = X[a][i];
        for (int k = 0; k < D * D; ++k) q[2 * D + k] = F[k][i];
        for (int k = 2 * D + D * D; k < S; ++k) q[k] = 0.0;
    }
}
}  // namespace hourglass_record

template <int D>
void hourglass_force(PairLists pl, const double* c, const double* rec, ParticleRange r, VecOut<D> f, VecOut<D> hg) {
    constexpr int S = hourglass_record::stride<D>;
    for (std::int64_t i = r.begin; i < r.end; ++i) {
        const double* qi = rec + S * i;
        double acc[D] = {};
        for (std::int64_t p = pl.offsets[i]; p < pl.offsets[i + 1]; ++p) {
            const double* qj = rec + S * std::int64_t(pl.indices[p]);
            double dX[D], dx[D], r2 = 0.0;
            for (int a = 0; a < D; ++a) {
                dx[a] = qj[a] - qi[a];
                dX[a] = qj[D + a] - qi[D + a];
                r2 += dx[a] * dx[a];
            }
            // (gamma . x_ij) with gamma = 1/2 (F_i + F_j) X_ij - x_ij; the force is -c g / r^2 x_ij.
            double g = 0.0;
            for (int a = 0; a < D; ++a) {
                double FX = 0.0;
                for (int b = 0; b < D; ++b) FX += (qi[2 * D + D * a + b] + qj[2 * D + D * a + b]) * dX[b];
                g += (0.5 * FX - dx[a]) * dx[a];
            }
            const double s = r2 > 0.0 ? c[p] * g / r2 : 0.0;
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
    template void hourglass_record::pack<D>(VecIn<D>, VecIn<D>, MatIn<D>, ParticleRange, double*);               \
    template void hourglass_force<D>(PairLists, const double*, const double*, ParticleRange, VecOut<D>, VecOut<D>);
ULSPH_INSTANTIATE(2)
ULSPH_INSTANTIATE(3)
#undef ULSPH_INSTANTIATE

}  // namespace ulsph::kernels
