/// A solver over several MPI processes: the body cut into contiguous runs of the engine's
/// particle order (partition.hpp), each process's Solver holding its own particles and ghosts,
/// halo exchanges as stages of the pipeline, and every reduction combined in the one-process
/// order, so that a run's bits do not depend on the process count (or the thread count).
///
/// Today: the total Lagrangian formulation, with fixed and symmetry constraints, rigid contact and
/// external forces; every process is handed the whole body (as the scene builder makes it) and
/// keeps its part. The updated Lagrangian family is refused with a message.
#pragma once

#include "ulsph/comm/communicator.hpp"
#include "ulsph/comm/partition.hpp"
#include "ulsph/runner.hpp"
#include "ulsph/solver.hpp"

#include <memory>
#include <string>
#include <vector>

namespace ulsph::comm {

/// Which of a process's particles go to, and come from, each other process at an exchange:
/// local indices, ascending (the same order on both sides).
struct HaloPlan {
    struct Peer {
        int rank = 0;
        std::vector<Index> send;  ///< own particles that are the peer's ghosts
        std::vector<Index> recv;  ///< ghosts the peer owns
    };
    std::vector<Peer> peers;
    Index ghosts() const;
};

/// Every call that steps, evaluates or reads (advance, read_all, read_mine, energies, gather_into,
/// and the local solver's advance, evaluate and read) is collective: every process of the
/// communicator makes it, in the same order, or they wait for each other forever.
template <int D>
class DistributedSolver {
public:
    /// Every process passes the same whole body and settings. Throws std::invalid_argument for a
    /// body or formulation this cannot distribute yet, naming it.
    DistributedSolver(const Body<D>& body, const Settings& settings, Communicator comm, int threads = 1);
    /// A host's own particles on each process (a host code that has split its body already): the
    /// whole body is every process's `mine` in rank order (indices in `fixed` and `symmetry` are
    /// the process's own; every process passes the same shapes and the same number of symmetry
    /// sets), so the results are those of one process on that
    /// whole body. read_mine() gives back this process's particles in its own order.
    static std::unique_ptr<DistributedSolver> from_parts(const Body<D>& mine, const Settings& settings,
                                                          Communicator comm, int threads = 1);
    /// q for this process's own particles of from_parts(), in the order it gave them.
    std::vector<double> read_mine(Quantity q);
    ~DistributedSolver();
    DistributedSolver(const DistributedSolver&) = delete;
    DistributedSolver& operator=(const DistributedSolver&) = delete;

    void advance(std::int64_t steps);
    /// Collective: copies the whole body's positions, velocities and clock into `whole` (a
    /// one-process solver of the same body and settings, on the rank that passes it; nullptr on
    /// the others) and evaluates it there: its probes, energies and frames are one process's.
    void gather_into(Solver<D>* whole);
    /// q for every particle of the whole body, in the body's order, on every process.
    std::vector<double> read_all(Quantity q);
    Energies energies() const { return solver_->energies(); }

    /// This process's solver (its own particles and ghosts, State::owned_begin).
    Solver<D>& local() { return *solver_; }
    const Partition& partition() const { return partition_; }
    /// The partition's load balance (pairs plus a cost per particle, partition.hpp).
    const Balance& balance() const { return balance_; }
    const HaloPlan& halo() const { return halo_; }
    const Communicator& communicator() const { return dist_->communicator(); }
    /// Particles of the whole body.
    Index size() const { return n_; }
    /// What this process sends per step: bytes (positions and Lambda of the particles its peers
    /// hold as ghosts) and messages.
    std::size_t halo_bytes_per_step() const;
    int halo_messages_per_step() const { return 2 * static_cast<int>(halo_.peers.size()); }

private:
    Index n_ = 0;
    Index mine_begin_ = 0, mine_count_ = -1;  ///< from_parts: this process's particles in the whole body
    Partition partition_;
    Balance balance_;
    HaloPlan halo_;
    std::vector<Index> global_;  ///< each local particle's place in the one-process order
    std::unique_ptr<MpiDistribution> dist_;
    std::unique_ptr<Solver<D>> solver_;
};

extern template class DistributedSolver<2>;
extern template class DistributedSolver<3>;

/// Sets `options` so that run_scene runs the scene on the communicator's ranks (TL: the others
/// are refused with a message when the solver is built): every rank steps its part, rank 0
/// gathers the whole body at output times and alone writes the outputs.
void distributed_runs(RunOptions& options, Communicator comm);

/// Why the scene cannot run on several ranks yet (its formulation), or "" if it can.
std::string why_not_distributed(const SceneConfig& config);

}  // namespace ulsph::comm
