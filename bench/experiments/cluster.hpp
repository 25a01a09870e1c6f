/// The total Lagrangian F and internal force of total_lagrangian.hpp in cluster form (after the
/// cluster-pair scheme of GROMACS's nbnxm, Pall and Hess, Comput. Phys. Commun. 184 (2013)):
/// i-cluster c is the particles [8c, 8c + 8) (consecutive internal indices: the cell order makes
/// them neighbours in space), its list holds every j that is a neighbour of one of them with a
/// lane mask of the ones it is a neighbour of, and a cluster is computed in registers: i in the
/// lanes, j broadcast, no per-pair index gathers. (j-clusters of 8 or 4 with 64- or 32-bit masks
/// were measured, see cluster_fill: their j rows without a pair cost the same as a row with one
/// unless skipped, and skipping them needs the row mask anyway.) Each lane sums its j ascending in
/// one chain, so results do not depend on how the clusters are split into ranges (the CSR kernels'
/// two chains round differently: the two agree to round-off, not bitwise).
///
/// x, X and Lambda come from the gather records of total_lagrangian.hpp, the other per-particle
/// arrays (V, L, Fr, beta) from the SoA fields; the last cluster's missing lanes are zeros (the
/// arrays need no padding). Notation as in
/// total_lagrangian.hpp: w_ij = V_j W'(r_ij) / r_ij, dX_ij = X_i - X_j.
#pragma once

#include "ulsph/kernels/smoothing.hpp"
#include "ulsph/kernels/total_lagrangian.hpp"

#include <cstdint>
#include <vector>

namespace ulsph::kernels {

inline constexpr int cluster_size = 8;

/// Cluster lists: i-cluster c's rows are q in [offsets[c], offsets[c+1]), the neighbour j[q]
/// (ascending) and bit ii of lanes[q] set when (8c + ii, j[q]) is a pair of the CSR list.
/// csr_offsets is the CSR list's offsets (the Packed weights of cluster c start at csr_offsets[8c]).
struct ClusterLists {
    const std::int64_t* offsets;
    const std::uint32_t* j;
    const std::uint8_t* lanes;
    const std::int64_t* csr_offsets;
};

/// The owning arrays of ClusterLists, built from a CSR list of n particles (full, sorted
/// ascending, no self) by build_clusters.
struct Clusters {
    std::int64_t n = 0, clusters = 0;
    std::vector<std::int64_t> offsets{0};
    std::vector<std::uint32_t> j;
    std::vector<std::uint8_t> lanes;
    const std::int64_t* csr_offsets = nullptr;
    ClusterLists lists() const { return {offsets.data(), j.data(), lanes.data(), csr_offsets}; }
    std::int64_t rows() const { return offsets.back(); }
};

/// Builds the cluster lists of the CSR list `pl` of n particles (deterministic). The result keeps
/// a pointer to pl.offsets.
Clusters build_clusters(PairLists pl, std::int64_t n);

/// How the kernels get w_ij: Dense, 8 weights per row (w[8 q + ii], zero for the non-pairs);
/// Packed, only the pairs' weights, row by row, lane by lane (the CSR list's weights permuted: as
/// many as it has); OnTheFly, computed from X and V with
/// the kernel as KernelCorrection computes them (radial_simd.hpp), no pair data at all.
enum class WeightSource { Dense, Packed, OnTheFly };

template <int D>
struct ClusterWeights {
    WeightSource source = WeightSource::Packed;
    const double* w = nullptr;           ///< Dense or Packed weights
    const Kernel<D>* kernel = nullptr;   ///< OnTheFly
    const double* V = nullptr;           ///< OnTheFly: the reference volumes
};

/// Writes the Dense (8 per row, size 8 cl.rows()) or Packed weights of the CSR weights w. Packed
/// arrays hold cluster_size - 1 doubles past the CSR list's pairs (read whole, never used):
/// size packed_size(pairs).
inline std::int64_t packed_size(std::int64_t pairs) { return pairs + cluster_size - 1; }
void cluster_weights(PairLists pl, const double* w, const Clusters& cl, WeightSource form, double* out);

/// The i-clusters a call works on: [begin, end).
struct ClusterRange {
    std::int64_t begin, end;
};

/// Deformation gradient (METHOD.md sections 3-4): F_i = [sum_j w_ij (x_j - x_i) (x) dX_ij] L_i
/// (times F^r_i when Fr is given), for the particles of the i-clusters of r; `rec` holds the
/// gradient records (x and X).
template <int D>
void cluster_deformation_gradient(ClusterLists cl, const ClusterWeights<D>& w, std::int64_t n, const double* rec,
                                  MatIn<D> L, MatIn<D> Fr, ClusterRange r, MatOut<D> F);

/// Internal force (METHOD.md sections 4-5): -T_i = V_i [sum_j w_ij Lambda_j dX_ij + Lambda_i beta_i];
/// `rec` holds the force records (Lambda and X).
template <int D>
void cluster_internal_force(ClusterLists cl, const ClusterWeights<D>& w, std::int64_t n, const double* rec,
                            VecIn<D> beta, const double* V, ClusterRange r, VecOut<D> f);

/// The fill of i-clusters of 8 against j-clusters of 8, of 4 and of 1 (the rows of Clusters):
/// useful pairs / (cluster pairs x 8 x j-cluster size), for the CSR list of n particles.
struct ClusterFill {
    double j8, j4, j1;
};
ClusterFill cluster_fill(PairLists pl, std::int64_t n);

}  // namespace ulsph::kernels
