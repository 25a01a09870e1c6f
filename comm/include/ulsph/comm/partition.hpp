/// The partition of a body over MPI ranks: recursive coordinate bisection of the cells of the
/// engine's particle order (ParticleOrder), weighted by each particle's load (its neighbour pairs
/// and a cost per particle). A part is a box of cells, so its particles are runs of the engine's
/// order (one per row of cells) and its halo a thin layer over the box's faces; with every sum
/// over particles exact (ExactSum), no part needs to follow the order's chunks.
#pragma once

#include "ulsph/neighbours.hpp"
#include "ulsph/types.hpp"

#include <array>
#include <cstdint>
#include <functional>
#include <span>
#include <vector>

namespace ulsph::comm {

/// A particle's cost in units of one neighbour pair: the particle-wise stages (stress, kick,
/// drift) of a TL step cost about as much as 8 pairs of the F and force loops (bench_throughput's
/// stage times on the cylinder: stress about 19 ns per particle, F and force about 2.4 ns per pair).
inline constexpr double particle_cost_in_pairs = 8.0;

/// Cells are given by their coordinates along the order's axes (up to 3; unused ones 0).
using Cell = std::array<Index, 3>;

/// The bisection tree: each inner node cuts a region of cells along one axis through the layer
/// `cut`: the cells below it, and the first `split` cells of the layer itself (in the order of
/// the region's bounding box `box`, the other axes lexicographic, the highest slowest), go to the
/// lower half of its ranks, the others to the rest. Cutting through a layer balances the parts
/// to a cell's load; the regions are then boxes with a step on the faces cut so.
struct Partition {
    struct Node {
        int axis = -1;    ///< -1: a leaf, the part of rank `rank`
        Index cut = 0;
        Index split = 0;
        std::array<Cell, 2> box{};
        int below = -1, above = -1;  ///< child nodes
        int rank = -1;
    };
    std::vector<Node> nodes;  ///< nodes[0] is the root
    /// Each rank's bounding box of cells, [lo, hi) per axis (neighbouring parts share the layer
    /// a cut goes through).
    std::vector<std::array<Cell, 2>> boxes;
    int ranks() const { return static_cast<int>(boxes.size()); }
    /// The rank owning a cell (inside the grid).
    int owner(const Cell& c) const;
};

/// A sum over the ranks, in place (MPI_Allreduce on the ranks; nothing on one process).
using RankSum = std::function<void(std::span<std::int64_t>)>;

/// Collective: the bisection of the grid of `dims` cells (per axis; D of them) into `ranks` parts
/// of near-equal load, every rank passing the cells and loads of the particles it holds (each
/// particle on one rank). Each region is cut across its bounding box's longest axis where its
/// lower part's load comes nearest its share (the lower half of its ranks' count), to a cell
/// (two sums over the ranks per level); the result depends on the loads alone, the same on every
/// rank. Throws std::invalid_argument when a part would get no particle.
Partition bisect(int D, const std::array<Index, 3>& dims, std::span<const Cell> cells, std::span<const std::int64_t> loads,
                 int ranks, const RankSum& sum);

/// How evenly a partition shares the load.
struct Balance {
    double max_load = 0;   ///< the largest part's load
    double mean_load = 0;  ///< the total over the rank count
    int busiest = 0;       ///< the rank with the largest load
    /// max / mean - 1: 0 is perfect balance; the slowest rank is this much slower than the mean.
    double imbalance() const { return mean_load > 0 ? max_load / mean_load - 1.0 : 0.0; }
};
/// From every rank's total load (in rank order).
Balance balance(std::span<const double> rank_loads);

}  // namespace ulsph::comm
