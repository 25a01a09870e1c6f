/// The partition of a body over MPI ranks: contiguous runs of the engine's particle order.
///
/// The engine numbers particles cell by cell (`spatial_order`) and every deterministic reduction
/// of the thread pool sums fixed chunks of `ThreadPool::default_grain` particles of that order,
/// then the chunks in order. A rank that owns whole chunks of that order computes exactly the
/// chunk partials one process would, so the reductions stay bitwise those of one process once
/// the partials are gathered in chunk order (`ulsph::ordered_reduce`, engine/distribution.hpp). That is why a
/// partition here is a set of cuts at chunk boundaries, placed by a load (pairs plus a cost per
/// particle), rather than a recursive bisection whose parts would split chunks.
#pragma once

#include "ulsph/types.hpp"

#include <span>
#include <vector>

namespace ulsph::comm {

/// Rank r owns the particles [cuts[r], cuts[r + 1]) of the engine's order.
struct Partition {
    std::vector<Index> cuts;  ///< ranks + 1 entries: 0, then ascending chunk boundaries, then n

    int ranks() const { return static_cast<int>(cuts.size()) - 1; }
    Index begin(int rank) const { return cuts[static_cast<std::size_t>(rank)]; }
    Index end(int rank) const { return cuts[static_cast<std::size_t>(rank) + 1]; }
    Index size(int rank) const { return end(rank) - begin(rank); }
    /// The rank owning particle i (0 <= i < n).
    int owner(Index i) const;
};

/// A particle's cost in units of one neighbour pair: the particle-wise stages (stress, kick,
/// drift) of a TL step cost about as much as 8 pairs of the F and force loops (bench_throughput's
/// stage times on the cylinder: stress about 19 ns per particle, F and force about 2.4 ns per pair).
inline constexpr double particle_cost_in_pairs = 8.0;

/// Per-particle loads from CSR offsets (neighbour counts): offsets[i + 1] - offsets[i] + particle_cost.
std::vector<double> pair_loads(std::span<const Index> offsets, double particle_cost = particle_cost_in_pairs);

/// Cuts `load.size()` particles into `ranks` contiguous parts at multiples of `grain`, each part
/// as close to an equal share of the total load as the chunk boundaries allow; every part holds at
/// least one chunk. The result depends only on the loads, the rank count and the grain.
/// Throws std::invalid_argument when there are fewer chunks than ranks or a load is negative or
/// not finite.
Partition partition_by_load(std::span<const double> load, int ranks, Index grain);

/// The loads of consecutive chunks of `grain` particles, each summed in order (particle `first`
/// of the order is load[0], for messages); the last chunk may be short.
std::vector<double> chunk_loads(std::span<const double> load, Index grain, Index first = 0);
/// partition_by_load from the chunk loads of n particles: the same cuts, from data every rank can
/// hold (a rank's own chunks' loads, gathered) without the whole body's per-particle loads.
Partition partition_by_chunks(std::span<const double> chunk_load, Index n, int ranks, Index grain);

/// How evenly a partition shares the load.
struct Balance {
    double max_load = 0;   ///< the largest part's load
    double mean_load = 0;  ///< the total over the rank count
    int busiest = 0;       ///< the rank with the largest load
    /// max / mean - 1: 0 is perfect balance; the slowest rank is this much slower than the mean.
    double imbalance() const { return mean_load > 0 ? max_load / mean_load - 1.0 : 0.0; }
};
Balance balance(const Partition& p, std::span<const double> load);
/// The same from chunk loads (the cuts at chunk boundaries).
Balance balance_by_chunks(const Partition& p, std::span<const double> chunk_load, Index grain);

/// True when the partition's imbalance has passed `threshold` (for example 0.05 after a
/// reference update of an updated-Lagrangian run changed the neighbour counts).
bool needs_rebalance(const Partition& p, std::span<const double> load, double threshold);

}  // namespace ulsph::comm
