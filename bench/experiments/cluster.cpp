// The cluster kernels of cluster.hpp on xsimd batches: the native batch's W lanes hold W
// consecutive i-particles (with AVX-512 the whole cluster: W = 8; narrower ISAs run the cluster as
// 8 / W lane groups one after the other), j's scalars are broadcast from its gather record (one
// or two lines; from the SoA arrays 6 to 12 lines per j), the i-cluster's come from the 8 records. j rows without a pair in
// the group are skipped (they would add zeros), so a lane's sum runs over its j ascending.
#include "experiments/cluster.hpp"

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
/// Lane l = rec[stride (i0 + l) + offset] (a component of the gather records), zeros from n on.
inline batch record_lanes(const double* rec, int stride, int offset, std::int64_t i0, std::int64_t n) {
    alignas(64) double t[W] = {};
    for (std::int64_t l = 0; l < std::min<std::int64_t>(W, n - i0); ++l) t[l] = rec[stride * (i0 + l) + offset];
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
/// The next popcount(bits) doubles of p into the lanes whose bit is set, zero elsewhere. With
/// AVX-512 one load of 8 (the array is padded) and a register expand: vexpandpd from memory is
/// slow on this AMD EPYC (measured), and the empty asm keeps GCC from folding the load into it.
inline batch expand(const double* p, unsigned bits) {
#if defined(__AVX512F__)
    if constexpr (W == 8) {
        __m512d v = _mm512_loadu_pd(p);
        asm("" : "+v"(v));
        return _mm512_maskz_expand_pd(static_cast<__mmask8>(bits), v);
    }
#endif
    alignas(64) double t[W];
    for (int l = 0, k = 0; l < W; ++l) t[l] = (bits >> l) & 1u ? p[k++] : 0.0;
    return batch::load_aligned(t);
}

/// The rows of i-cluster c with a pair in lane group g, j ascending: next() gives j, dX = X_i - X_j
/// and w = w_ij in the lanes (zero for the lanes without the pair).
template <int D, WeightSource S>
class Rows {
public:
    /// X_j is read from rec[stride j + offset + a] (the gather records).
    Rows(ClusterLists cl, const ClusterWeights<D>& cw, const double* rec, int stride, int offset, std::int64_t c, int g,
         const batch (&Xi)[D])
        : cl_(cl), cw_(cw), rec_(rec), stride_(stride), offset_(offset), Xi_(Xi), q_(cl.offsets[c]), end_(cl.offsets[c + 1]), g_(g),
          packed_(cl.csr_offsets[cluster_size * c]) {}

    bool next(std::int64_t& j, batch (&dX)[D], batch& w) {
        unsigned all = 0, bits = 0;
        for (; q_ < end_; ++q_) {
            all = cl_.lanes[q_];
            bits = (all >> (W * g_)) & lane_bits;
            if (groups == 1 || bits) break;
            packed_ += std::popcount(all);
        }
        if (q_ == end_) return false;
        j = cl_.j[q_];
        const double* Xj = rec_ + stride_ * j + offset_;
        for (int a = 0; a < D; ++a) dX[a] = Xi_[a] - batch(Xj[a]);
        if constexpr (S == WeightSource::Dense) {
            w = batch::load_unaligned(cw_.w + cluster_size * q_ + W * g_);
        } else if constexpr (S == WeightSource::Packed) {
            w = expand(cw_.w + packed_ + std::popcount(all & ((1u << (W * g_)) - 1u)), bits);
        } else {
            // As KernelCorrection: r^2 by FMAs over the components, c = W'(r)/r, w = V_j c.
            batch r2(0.0);
            for (int a = 0; a < D; ++a) r2 = xsimd::fma(dX[a], dX[a], r2);
            batch ck, d2;
            radial_c_d2<D>(*cw_.kernel, xsimd::sqrt(r2), ck, d2);
            w = keep(batch(cw_.V[j]) * ck, bits);
        }
        packed_ += std::popcount(all);
        ++q_;
        return true;
    }

private:
    ClusterLists cl_;
    const ClusterWeights<D>& cw_;
    const double* rec_;
    int stride_, offset_;
    const batch (&Xi_)[D];
    std::int64_t q_, end_;
    int g_;
    std::int64_t packed_;
};

template <int D, WeightSource S>
void gradient_clusters(ClusterLists cl, const ClusterWeights<D>& cw, std::int64_t n, const double* rec, MatIn<D> L,
                       MatIn<D> Fr, ClusterRange r, MatOut<D> F) {
    constexpr int S_ = gradient_record::stride;
    for (std::int64_t c = r.begin; c < r.end; ++c)
        for (int g = 0; g < groups; ++g) {
            const std::int64_t i0 = cluster_size * c + W * g;
            if (i0 >= n) break;
            batch xi[D], Xi[D], A[D][D];
            for (int a = 0; a < D; ++a) {
                xi[a] = record_lanes(rec, S_, a, i0, n);
                Xi[a] = record_lanes(rec, S_, 4 + a, i0, n);
                for (int b = 0; b < D; ++b) A[a][b] = batch(0.0);
            }
            std::int64_t j;
            batch dX[D], w;
            for (Rows<D, S> rows(cl, cw, rec, S_, 4, c, g, Xi); rows.next(j, dX, w);) {
                batch wdX[D];
                for (int b = 0; b < D; ++b) wdX[b] = w * dX[b];
                for (int a = 0; a < D; ++a) {
                    const batch dx = batch(rec[S_ * j + a]) - xi[a];
                    for (int b = 0; b < D; ++b) A[a][b] = xsimd::fma(dx, wdX[b], A[a][b]);
                }
            }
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
void force_clusters(ClusterLists cl, const ClusterWeights<D>& cw, std::int64_t n, const double* rec, VecIn<D> beta,
                    const double* V, ClusterRange r, VecOut<D> f) {
    constexpr int S_ = force_record::stride;
    for (std::int64_t c = r.begin; c < r.end; ++c)
        for (int g = 0; g < groups; ++g) {
            const std::int64_t i0 = cluster_size * c + W * g;
            if (i0 >= n) break;
            batch Xi[D], acc[D][D];
            for (int a = 0; a < D; ++a) {
                Xi[a] = record_lanes(rec, S_, 12 + a, i0, n);
                for (int b = 0; b < D; ++b) acc[a][b] = batch(0.0);
            }
            std::int64_t j;
            batch dX[D], w;
            for (Rows<D, S> rows(cl, cw, rec, S_, 12, c, g, Xi); rows.next(j, dX, w);)
                for (int b = 0; b < D; ++b) {
                    const batch wdX = w * dX[b];
                    for (int a = 0; a < D; ++a) acc[a][b] = xsimd::fma(batch(rec[S_ * j + 4 * a + b]), wdX, acc[a][b]);
                }
            const batch Vi = lanes(V, i0, n);
            for (int a = 0; a < D; ++a) {
                batch s = acc[a][0], self = record_lanes(rec, S_, 4 * a, i0, n) * lanes(beta[0], i0, n);
                for (int b = 1; b < D; ++b) {
                    s += acc[a][b];
                    self = xsimd::fma(record_lanes(rec, S_, 4 * a + b, i0, n), lanes(beta[b], i0, n), self);
                }
                store(f[a], i0, n, Vi * (s + self));
            }
        }
}

/// Calls visit(q, ii, p) for every pair p = (8c + ii, j[q]) of the CSR list, row by row, lane by
/// lane (the Packed order).
template <class Visit>
void for_cluster_pairs(PairLists pl, const Clusters& cl, Visit&& visit) {
    for (std::int64_t c = 0; c < cl.clusters; ++c) {
        std::int64_t cursor[cluster_size] = {};
        for (int ii = 0; ii < cluster_size && cluster_size * c + ii < cl.n; ++ii) cursor[ii] = pl.offsets[cluster_size * c + ii];
        for (std::int64_t q = cl.offsets[std::size_t(c)]; q < cl.offsets[std::size_t(c) + 1]; ++q)
            for (int ii = 0; ii < cluster_size; ++ii)
                if ((cl.lanes[std::size_t(q)] >> ii) & 1u) visit(q, ii, cursor[ii]++);
    }
}

/// Calls row(c, j, lanes) for the distinct neighbours j of each i-cluster c, ascending, with the
/// lane bits of the cluster's particles they neighbour, j in units of `unit` particles (j-clusters).
template <class Row>
void for_cluster_neighbours(PairLists pl, std::int64_t n, std::int64_t unit, Row&& row) {
    const std::int64_t clusters = (n + cluster_size - 1) / cluster_size;
    std::vector<std::uint8_t> bits(static_cast<std::size_t>((n + unit - 1) / unit), 0);
    std::vector<std::uint32_t> js;
    for (std::int64_t c = 0; c < clusters; ++c) {
        js.clear();
        for (std::int64_t i = cluster_size * c; i < std::min(n, cluster_size * (c + 1)); ++i)
            for (std::int64_t p = pl.offsets[i]; p < pl.offsets[i + 1]; ++p) {
                const std::uint32_t j = std::uint32_t(pl.indices[p] / unit);
                if (!bits[j]) js.push_back(j);
                bits[j] |= std::uint8_t(1u << (i - cluster_size * c));
            }
        std::sort(js.begin(), js.end());
        for (std::uint32_t j : js) row(c, j, bits[j]), bits[j] = 0;
    }
}

}  // namespace

Clusters build_clusters(PairLists pl, std::int64_t n) {
    Clusters cl;
    cl.n = n;
    cl.clusters = (n + cluster_size - 1) / cluster_size;
    cl.csr_offsets = pl.offsets;
    cl.j.reserve(static_cast<std::size_t>(pl.offsets[n] / 2));
    cl.lanes.reserve(cl.j.capacity());
    for_cluster_neighbours(pl, n, 1, [&](std::int64_t c, std::uint32_t j, std::uint8_t lanes) {
        while (std::int64_t(cl.offsets.size()) <= c) cl.offsets.push_back(std::int64_t(cl.j.size()));
        cl.j.push_back(j);
        cl.lanes.push_back(lanes);
    });
    while (std::int64_t(cl.offsets.size()) <= cl.clusters) cl.offsets.push_back(std::int64_t(cl.j.size()));
    return cl;
}

void cluster_weights(PairLists pl, const double* w, const Clusters& cl, WeightSource form, double* out) {
    if (form == WeightSource::Dense) {
        std::fill(out, out + cluster_size * cl.rows(), 0.0);
        for_cluster_pairs(pl, cl, [&](std::int64_t q, int ii, std::int64_t p) { out[cluster_size * q + ii] = w[p]; });
    } else {
        std::int64_t k = 0;
        for_cluster_pairs(pl, cl, [&](std::int64_t, int, std::int64_t p) { out[k++] = w[p]; });
    }
}

ClusterFill cluster_fill(PairLists pl, std::int64_t n) {
    const double pairs = double(pl.offsets[n]);
    double f[3];
    const std::int64_t units[3] = {8, 4, 1};
    for (int k = 0; k < 3; ++k) {
        double count = 0.0;
        for_cluster_neighbours(pl, n, units[k], [&](std::int64_t, std::uint32_t, std::uint8_t) { count += 1.0; });
        f[k] = pairs / (count * double(cluster_size * units[k]));
    }
    return {f[0], f[1], f[2]};
}

template <int D>
void cluster_deformation_gradient(ClusterLists cl, const ClusterWeights<D>& w, std::int64_t n, const double* rec,
                                  MatIn<D> L, MatIn<D> Fr, ClusterRange r, MatOut<D> F) {
    switch (w.source) {
    case WeightSource::Dense: return gradient_clusters<D, WeightSource::Dense>(cl, w, n, rec, L, Fr, r, F);
    case WeightSource::Packed: return gradient_clusters<D, WeightSource::Packed>(cl, w, n, rec, L, Fr, r, F);
    case WeightSource::OnTheFly: return gradient_clusters<D, WeightSource::OnTheFly>(cl, w, n, rec, L, Fr, r, F);
    }
}

template <int D>
void cluster_internal_force(ClusterLists cl, const ClusterWeights<D>& w, std::int64_t n, const double* rec,
                            VecIn<D> beta, const double* V, ClusterRange r, VecOut<D> f) {
    switch (w.source) {
    case WeightSource::Dense: return force_clusters<D, WeightSource::Dense>(cl, w, n, rec, beta, V, r, f);
    case WeightSource::Packed: return force_clusters<D, WeightSource::Packed>(cl, w, n, rec, beta, V, r, f);
    case WeightSource::OnTheFly: return force_clusters<D, WeightSource::OnTheFly>(cl, w, n, rec, beta, V, r, f);
    }
}

#define ULSPH_INSTANTIATE(D)                                                                                       \
    template void cluster_deformation_gradient<D>(ClusterLists, const ClusterWeights<D>&, std::int64_t,            \
                                                  const double*, MatIn<D>, MatIn<D>, ClusterRange, MatOut<D>);     \
    template void cluster_internal_force<D>(ClusterLists, const ClusterWeights<D>&, std::int64_t, const double*,   \
                                            VecIn<D>, const double*, ClusterRange, VecOut<D>);
ULSPH_INSTANTIATE(2)
ULSPH_INSTANTIATE(3)
#undef ULSPH_INSTANTIATE

}  // namespace ulsph::kernels
