/// The total Lagrangian F and internal force of total_lagrangian.hpp in cluster-pair form (the
/// scheme of GROMACS's nbnxm, Pall and Hess, Comput. Phys. Commun. 184 (2013)): i-cluster c is the
/// particles [8c, 8c + 8) (consecutive internal indices: the cell order makes them neighbours in
/// space), its list holds the j-clusters with at least one neighbour of one of its particles, and
/// an i-cluster is computed against a j-cluster in registers: i in the lanes, j broadcast, no
/// per-pair index gathers. Each lane sums its j ascending in one chain, so results do not depend on
/// how the clusters are split into ranges (the CSR kernels' two chains round differently: the two
/// agree to round-off, not bitwise).
///
/// The particle arrays (x, X, V, L, Fr, Lambda, beta) are read from the SoA fields directly; a
/// call may read past n up to the end of the last cluster only if the arrays are padded (the
/// kernels copy a partial last cluster, so unpadded arrays are fine). Notation as in
/// total_lagrangian.hpp: w_ij = V_j W'(r_ij) / r_ij, dX_ij = X_i - X_j.
#pragma once

#include "ulsph/kernels/smoothing.hpp"
#include "ulsph/kernels/total_lagrangian.hpp"

#include <cstdint>
#include <vector>

namespace ulsph::kernels {

inline constexpr int cluster_size = 8;

/// Cluster-pair lists: i-cluster c's pairs are q in [offsets[c], offsets[c+1]), the j-cluster
/// j[q] (ascending), and bit 8 jj + ii of mask[q] set when (8c + ii, 8 j[q] + jj) is a pair of the
/// CSR list. csr_offsets is the CSR list's offsets (the packed weights of cluster c start at
/// csr_offsets[8c]).
struct ClusterLists {
    const std::int64_t* offsets;
    const std::uint32_t* j;
    const std::uint64_t* mask;
    const std::int64_t* csr_offsets;
};

/// The owning arrays of ClusterLists, built from a CSR list of n particles (full, sorted
/// ascending, no self) by build_cluster_pairs.
struct ClusterPairs {
    std::int64_t n = 0, clusters = 0;
    std::vector<std::int64_t> offsets{0};
    std::vector<std::uint32_t> j;
    std::vector<std::uint64_t> mask;
    const std::int64_t* csr_offsets = nullptr;
    ClusterLists lists() const { return {offsets.data(), j.data(), mask.data(), csr_offsets}; }
    std::int64_t pairs() const { return offsets.back(); }
};

/// Builds the cluster pairs of the CSR list `pl` of n particles (O(pairs), deterministic). The
/// result keeps a pointer to pl.offsets.
ClusterPairs build_cluster_pairs(PairLists pl, std::int64_t n);

/// How the kernels get w_ij: Dense, 64 weights per cluster pair (w[64 q + 8 jj + ii], zero for the
/// non-pairs); Packed, only the pairs' weights, cluster pair by cluster pair, in the masks' bit
/// order (the CSR list's weights permuted: as many as it has); OnTheFly, computed from X and V with
/// the kernel as KernelCorrection computes them (radial_simd.hpp), no pair data at all.
enum class WeightSource { Dense, Packed, OnTheFly };

template <int D>
struct ClusterWeights {
    WeightSource source = WeightSource::Packed;
    const double* w = nullptr;           ///< Dense or Packed weights
    const Kernel<D>* kernel = nullptr;   ///< OnTheFly
    const double* V = nullptr;           ///< OnTheFly: the reference volumes
};

/// Writes the Dense (64 per cluster pair, size 64 cl.pairs()) or Packed (size of the CSR list)
/// weights of the CSR weights w.
void cluster_weights(PairLists pl, const double* w, const ClusterPairs& cp, WeightSource form, double* out);

/// The i-clusters a call works on: [begin, end).
struct ClusterRange {
    std::int64_t begin, end;
};

/// Deformation gradient (METHOD.md sections 3-4): F_i = [sum_j w_ij (x_j - x_i) (x) dX_ij] L_i
/// (times F^r_i when Fr is given), for the particles of the i-clusters of r.
template <int D>
void cluster_deformation_gradient(ClusterLists cl, const ClusterWeights<D>& w, std::int64_t n, VecIn<D> x,
                                  VecIn<D> X, MatIn<D> L, MatIn<D> Fr, ClusterRange r, MatOut<D> F);

/// Internal force (METHOD.md sections 4-5): -T_i = V_i [sum_j w_ij Lambda_j dX_ij + Lambda_i beta_i].
template <int D>
void cluster_internal_force(ClusterLists cl, const ClusterWeights<D>& w, std::int64_t n, VecIn<D> X,
                            MatIn<D> Lambda, VecIn<D> beta, const double* V, ClusterRange r, VecOut<D> f);

/// Useful pairs / (cluster pairs x 64), and useful pairs / (j rows with at least one pair x 8):
/// the share of the lanes that the kernels' work (they skip j rows without pairs) is useful.
struct ClusterFill {
    double pairs, rows;
};
ClusterFill cluster_fill(const ClusterPairs& cp);

}  // namespace ulsph::kernels
