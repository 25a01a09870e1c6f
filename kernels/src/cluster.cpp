// The cluster-pair kernels of cluster.hpp on xsimd batches: the native batch's W lanes hold W
// consecutive i-particles (with AVX-512 the whole cluster: W = 8; narrower ISAs run the cluster as
// 8 / W lane groups one after the other), j's scalars are broadcast. j rows without a pair in
// the group are skipped (they would add zeros), so a lane's sum runs over its j ascending.
#include "ulsph/kernels/cluster.hpp"

#include "ulsph/kernels/radial_simd.hpp"

#include <algorithm>
#include <array>
#include <bit>

#if defined(__AVX512F__)
#include <immintrin.h>
#endif

namespace ulsph::kernels {

namespace {

using batch = xsimd::batch<double>;
constexpr int W = static_cast<int>(batch::size);
constexpr int groups = cluster_size / W;
static_assert(cluster_size % W == 0);
constexpr unsigned lane_bits = (1u << W) - 1u;

/// Lanes [i0, i0 + W) of a, zeros from n on (a need not be padded).
inline batch lanes(const double* a, std::int64_t i0, std::int64_t n) {
    if (i0 + W <= n) return batch::load_unaligned(a + i0);
    alignas(64) double t[W] = {};
    for (std::int64_t l = 0; l < n - i0; ++l) t[l] = a[i0 + l];
    return batch::load_aligned(t);
}
inline void store(double* a, std::int64_t i0, std::int64_t n, const batch& v) {
    if (i0 + W <= n) return v.store_unaligned(a + i0);
    alignas(64) double t[W];
    v.store_aligned(t);
    for (std::int64_t l = 0; l < n - i0; ++l) a[i0 + l] = t[l];
}

/// v in the lanes whose bit is set, zero elsewhere.
inline batch keep(const batch& v, unsigned bits) {
#if defined(__AVX512F__)
    if constexpr (W == 8) return _mm512_maskz_mov_pd(static_cast<__mmask8>(bits), v);
#endif
    alignas(64) double t[W];
    for (int l = 0; l < W; ++l) t[l] = (bits >> l) & 1u ? 1.0 : 0.0;
    return v * batch::load_aligned(t);
}
/// The next popcount(bits) doubles of p into the lanes whose bit is set, zero elsewhere.
inline batch expand(const double* p, unsigned bits) {
#if defined(__AVX512F__)
    if constexpr (W == 8) return _mm512_maskz_expandloadu_pd(static_cast<__mmask8>(bits), p);
#endif
    alignas(64) double t[W];
    for (int l = 0, k = 0; l < W; ++l) t[l] = (bits >> l) & 1u ? p[k++] : 0.0;
    return batch::load_aligned(t);
}

/// Bit 8 jj of the result set when byte jj of m is not zero.
inline std::uint64_t nonzero_bytes(std::uint64_t m) {
    m |= m >> 4;
    m |= m >> 2;
    m |= m >> 1;
    return m & 0x0101010101010101ull;
}

/// Calls term(j, dX, w) for the j rows of i-cluster c with a pair in lane group g, j ascending:
/// dX = X_i - X_j and w = w_ij in the lanes (zero for the lanes without the pair).
template <int D, WeightSource S, class Term>
inline void for_rows(ClusterLists cl, const ClusterWeights<D>& cw, VecIn<D> X, std::int64_t c, int g,
                     const batch (&Xi)[D], Term&& term) {
    std::uint64_t group = 0;
    for (int b = 0; b < 8; ++b) group |= std::uint64_t(lane_bits << (W * g)) << (8 * b);
    std::int64_t packed = S == WeightSource::Packed ? cl.csr_offsets[cluster_size * c] : 0;
    for (std::int64_t q = cl.offsets[c]; q < cl.offsets[c + 1]; ++q) {
        const std::uint64_t m = cl.mask[q];
        const std::int64_t j0 = cluster_size * std::int64_t(cl.j[q]);
        for (std::uint64_t rows = nonzero_bytes((m & group) >> (W * g)); rows; rows &= rows - 1) {
            const int jj = std::countr_zero(rows) / 8;
            const int shift = 8 * jj + W * g;
            const unsigned bits = unsigned(m >> shift) & lane_bits;
            const std::int64_t j = j0 + jj;
            batch dX[D];
            for (int a = 0; a < D; ++a) dX[a] = Xi[a] - batch(X[a][j]);
            batch w;
            if constexpr (S == WeightSource::Dense) {
                w = batch::load_unaligned(cw.w + 64 * q + shift);
            } else if constexpr (S == WeightSource::Packed) {
                w = expand(cw.w + packed + std::popcount(m & ((std::uint64_t(1) << shift) - 1)), bits);
            } else {
                // As KernelCorrection: r^2 by FMAs over the components, c = W'(r)/r, w = V_j c.
                batch r2(0.0);
                for (int a = 0; a < D; ++a) r2 = xsimd::fma(dX[a], dX[a], r2);
                batch ck, d2;
                radial_c_d2<D>(*cw.kernel, xsimd::sqrt(r2), ck, d2);
                w = keep(batch(cw.V[j]) * ck, bits);
            }
            term(j, dX, w);
        }
        if constexpr (S == WeightSource::Packed) packed += std::popcount(m);
    }
}

template <int D, WeightSource S>
void gradient_clusters(ClusterLists cl, const ClusterWeights<D>& cw, std::int64_t n, VecIn<D> x, VecIn<D> X,
                       MatIn<D> L, MatIn<D> Fr, ClusterRange r, MatOut<D> F) {
    for (std::int64_t c = r.begin; c < r.end; ++c)
        for (int g = 0; g < groups; ++g) {
            const std::int64_t i0 = cluster_size * c + W * g;
            if (i0 >= n) break;
            batch xi[D], Xi[D], A[D][D];
            for (int a = 0; a < D; ++a) {
                xi[a] = lanes(x[a], i0, n);
                Xi[a] = lanes(X[a], i0, n);
                for (int b = 0; b < D; ++b) A[a][b] = batch(0.0);
            }
            for_rows<D, S>(cl, cw, X, c, g, Xi, [&](std::int64_t j, const batch (&dX)[D], const batch& w) {
                batch wdX[D];
                for (int b = 0; b < D; ++b) wdX[b] = w * dX[b];
                for (int a = 0; a < D; ++a) {
                    const batch dx = batch(x[a][j]) - xi[a];
                    for (int b = 0; b < D; ++b) A[a][b] = xsimd::fma(dx, wdX[b], A[a][b]);
                }
            });
            // F = A L (F^r), lane by lane.
            batch f[D][D];
            for (int a = 0; a < D; ++a)
                for (int b = 0; b < D; ++b) {
                    f[a][b] = A[a][0] * lanes(L[b], i0, n);
                    for (int k = 1; k < D; ++k) f[a][b] = xsimd::fma(A[a][k], lanes(L[D * k + b], i0, n), f[a][b]);
                }
            for (int a = 0; a < D; ++a)
                for (int b = 0; b < D; ++b) {
                    batch v = f[a][b];
                    if (Fr[0]) {
                        v = f[a][0] * lanes(Fr[b], i0, n);
                        for (int k = 1; k < D; ++k) v = xsimd::fma(f[a][k], lanes(Fr[D * k + b], i0, n), v);
                    }
                    store(F[D * a + b], i0, n, v);
                }
        }
}

template <int D, WeightSource S>
void force_clusters(ClusterLists cl, const ClusterWeights<D>& cw, std::int64_t n, VecIn<D> X, MatIn<D> Lambda,
                    VecIn<D> beta, const double* V, ClusterRange r, VecOut<D> f) {
    for (std::int64_t c = r.begin; c < r.end; ++c)
        for (int g = 0; g < groups; ++g) {
            const std::int64_t i0 = cluster_size * c + W * g;
            if (i0 >= n) break;
            batch Xi[D], acc[D][D];
            for (int a = 0; a < D; ++a) {
                Xi[a] = lanes(X[a], i0, n);
                for (int b = 0; b < D; ++b) acc[a][b] = batch(0.0);
            }
            for_rows<D, S>(cl, cw, X, c, g, Xi, [&](std::int64_t j, const batch (&dX)[D], const batch& w) {
                for (int b = 0; b < D; ++b) {
                    const batch wdX = w * dX[b];
                    for (int a = 0; a < D; ++a) acc[a][b] = xsimd::fma(batch(Lambda[D * a + b][j]), wdX, acc[a][b]);
                }
            });
            const batch Vi = lanes(V, i0, n);
            for (int a = 0; a < D; ++a) {
                batch s = acc[a][0], self = lanes(Lambda[D * a], i0, n) * lanes(beta[0], i0, n);
                for (int b = 1; b < D; ++b) {
                    s += acc[a][b];
                    self = xsimd::fma(lanes(Lambda[D * a + b], i0, n), lanes(beta[b], i0, n), self);
                }
                store(f[a], i0, n, Vi * (s + self));
            }
        }
}

/// Calls visit(q, jj, ii, p) for every pair p = (8c + ii, 8 j[q] + jj) of the CSR list, cluster
/// pair by cluster pair, j row by row, lane by lane (the Packed order).
template <class Visit>
void for_cluster_pairs(PairLists pl, const ClusterPairs& cp, Visit&& visit) {
    for (std::int64_t c = 0; c < cp.clusters; ++c) {
        std::int64_t cursor[cluster_size] = {};
        for (int ii = 0; ii < cluster_size && cluster_size * c + ii < cp.n; ++ii) cursor[ii] = pl.offsets[cluster_size * c + ii];
        for (std::int64_t q = cp.offsets[std::size_t(c)]; q < cp.offsets[std::size_t(c) + 1]; ++q)
            for (int b = 0; b < 64; ++b)
                if ((cp.mask[std::size_t(q)] >> b) & 1u) visit(q, b / 8, b % 8, cursor[b % 8]++);
    }
}

}  // namespace

ClusterPairs build_cluster_pairs(PairLists pl, std::int64_t n) {
    ClusterPairs cp;
    cp.n = n;
    cp.clusters = (n + cluster_size - 1) / cluster_size;
    cp.csr_offsets = pl.offsets;
    std::vector<std::int32_t> slot(static_cast<std::size_t>(cp.clusters), -1);  // j-cluster -> its place in c's list
    std::vector<std::uint32_t> js;
    for (std::int64_t c = 0; c < cp.clusters; ++c) {
        const std::int64_t i1 = std::min(n, cluster_size * (c + 1));
        js.clear();
        for (std::int64_t p = pl.offsets[cluster_size * c]; p < pl.offsets[i1]; ++p) {
            const std::uint32_t jc = pl.indices[p] / cluster_size;
            if (slot[jc] < 0) slot[jc] = 0, js.push_back(jc);
        }
        std::sort(js.begin(), js.end());
        const std::size_t base = cp.j.size();
        for (std::size_t k = 0; k < js.size(); ++k) slot[js[k]] = std::int32_t(k);
        cp.j.insert(cp.j.end(), js.begin(), js.end());
        cp.mask.resize(cp.j.size(), 0);
        for (std::int64_t i = cluster_size * c; i < i1; ++i)
            for (std::int64_t p = pl.offsets[i]; p < pl.offsets[i + 1]; ++p) {
                const std::uint32_t j = pl.indices[p];
                cp.mask[base + std::size_t(slot[j / cluster_size])] |= std::uint64_t(1) << (8 * (j % cluster_size) + (i - cluster_size * c));
            }
        for (std::uint32_t jc : js) slot[jc] = -1;
        cp.offsets.push_back(std::int64_t(cp.j.size()));
    }
    return cp;
}

void cluster_weights(PairLists pl, const double* w, const ClusterPairs& cp, WeightSource form, double* out) {
    if (form == WeightSource::Dense) {
        std::fill(out, out + 64 * cp.pairs(), 0.0);
        for_cluster_pairs(pl, cp, [&](std::int64_t q, int jj, int ii, std::int64_t p) { out[64 * q + 8 * jj + ii] = w[p]; });
    } else {
        std::int64_t k = 0;
        for_cluster_pairs(pl, cp, [&](std::int64_t, int, int, std::int64_t p) { out[k++] = w[p]; });
    }
}

ClusterFill cluster_fill(const ClusterPairs& cp) {
    double rows = 0.0;
    for (std::uint64_t m : cp.mask) rows += std::popcount(nonzero_bytes(m));
    const double pairs = double(cp.csr_offsets[cp.n]);
    return {pairs / (64.0 * double(cp.pairs())), pairs / (8.0 * rows)};
}

template <int D>
void cluster_deformation_gradient(ClusterLists cl, const ClusterWeights<D>& w, std::int64_t n, VecIn<D> x,
                                  VecIn<D> X, MatIn<D> L, MatIn<D> Fr, ClusterRange r, MatOut<D> F) {
    switch (w.source) {
    case WeightSource::Dense: return gradient_clusters<D, WeightSource::Dense>(cl, w, n, x, X, L, Fr, r, F);
    case WeightSource::Packed: return gradient_clusters<D, WeightSource::Packed>(cl, w, n, x, X, L, Fr, r, F);
    case WeightSource::OnTheFly: return gradient_clusters<D, WeightSource::OnTheFly>(cl, w, n, x, X, L, Fr, r, F);
    }
}

template <int D>
void cluster_internal_force(ClusterLists cl, const ClusterWeights<D>& w, std::int64_t n, VecIn<D> X,
                            MatIn<D> Lambda, VecIn<D> beta, const double* V, ClusterRange r, VecOut<D> f) {
    switch (w.source) {
    case WeightSource::Dense: return force_clusters<D, WeightSource::Dense>(cl, w, n, X, Lambda, beta, V, r, f);
    case WeightSource::Packed: return force_clusters<D, WeightSource::Packed>(cl, w, n, X, Lambda, beta, V, r, f);
    case WeightSource::OnTheFly: return force_clusters<D, WeightSource::OnTheFly>(cl, w, n, X, Lambda, beta, V, r, f);
    }
}

#define ULSPH_INSTANTIATE(D)                                                                                       \
    template void cluster_deformation_gradient<D>(ClusterLists, const ClusterWeights<D>&, std::int64_t, VecIn<D>,  \
                                                  VecIn<D>, MatIn<D>, MatIn<D>, ClusterRange, MatOut<D>);          \
    template void cluster_internal_force<D>(ClusterLists, const ClusterWeights<D>&, std::int64_t, VecIn<D>,        \
                                            MatIn<D>, VecIn<D>, const double*, ClusterRange, VecOut<D>);
ULSPH_INSTANTIATE(2)
ULSPH_INSTANTIATE(3)
#undef ULSPH_INSTANTIATE

}  // namespace ulsph::kernels
