/// A body distributed over several processes, as the engine sees it: no MPI here (comm/ holds
/// it). Each process's solver holds its own particles and ghosts (copies of other processes'
/// particles within the support radius of its own), numbered in the engine's particle order of
/// the whole body (ParticleOrder), so that every pair sum runs over the same neighbours in the
/// same order as on one process; every sum over particles is exact (ExactSum), so that its bits
/// do not depend on which process holds which particle.
#pragma once

#include "ulsph/exact_sum.hpp"
#include "ulsph/neighbours.hpp"
#include "ulsph/types.hpp"

#include <span>
#include <vector>

namespace ulsph {

/// What a distributed solver needs from the processes together (comm::MpiDistribution).
class Distribution {
public:
    virtual ~Distribution() = default;
    /// Every process's bytes, concatenated in process order.
    virtual std::vector<char> gather(const void* data, std::size_t bytes) = 0;
    /// The largest value over the processes (exact: the same for any process count).
    virtual double max(double v) = 0;
    /// Every process's accumulators added, in place on every process: exact, so the totals are
    /// those of one process whatever the processes' shares of the terms.
    virtual void sum(std::span<ExactSum> sums) = 0;

    /// `width` doubles per particle at data + width i (a field's component: width 1; a record
    /// buffer: its stride), or per pair at data + width p.
    struct Column {
        double* data = nullptr;
        std::size_t width = 1;
    };
    /// Collective: the ghosts' values of every column replaced by their owners' (one message per
    /// pair of processes that share ghosts).
    virtual void exchange(std::span<const Column> particle_columns) = 0;
    /// Collective: for each ghost j, the values of the pairs (j, i) of its row with this process's
    /// own particles i replaced by those its owner computed (pair columns indexed like
    /// `neighbours`, whose lists are this process's; each side's rows ascending).
    virtual void exchange_pairs(const NeighbourList& neighbours, std::span<const Column> pair_columns) = 0;
};

}  // namespace ulsph
