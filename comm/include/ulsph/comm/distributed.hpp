/// A solver over several MPI processes: the body cut into contiguous runs of the engine's
/// particle order (partition.hpp), each process's Solver holding its own particles and ghosts,
/// halo exchanges as stages of the pipeline, and every reduction combined in the one-process
/// order, so that a run's bits do not depend on the process count (or the thread count).
///
/// The total Lagrangian formulation, the standard updated Lagrangian and the stabilized one (the
/// paper's Hessian difference), with fixed and symmetry constraints, rigid contact and external
/// forces; every process is handed the whole body (as the scene builder makes it) and keeps its
/// part. The updated family's ghosts reach (1 + ghost_skin) support radii: a reference update
/// keeps the parts while no particle has moved half the skin since they were made, and otherwise
/// makes each anew from the peers' particles near it (Solver::repart); a load imbalance past the
/// threshold cuts the order again and moves particles to their new ranks. The filtered reference
/// is refused with a message.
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
    /// What this process sends per step: bytes (what the exchanges send of the particles its
    /// peers hold as ghosts: TL and UL positions and Lambda, stabilized positions, f0, P and the
    /// force records) and messages.
    std::size_t halo_bytes_per_step() const;
    int halo_messages_per_step() const { return 2 * exchanges_per_step() * static_cast<int>(halo_.peers.size()); }
    /// Exchange stages per Evaluate: 2 (TL, UL), 4 (stabilized).
    int exchanges_per_step() const;
    /// Reference updates (updated Lagrangian) the ranks made, and how many of them moved the
    /// cuts (particles changed owner): the imbalance had passed the threshold (default 0.05) and
    /// a new cut lowered it by more than the gain (default 0.01; with 256-particle chunks, small
    /// parts cannot always do better).
    std::int64_t repartitions() const { return repartitions_; }
    /// Of those, the updates that kept the part (no particle had moved half the ghost skin).
    std::int64_t kept_parts() const { return kept_parts_; }
    /// The updated family's ghosts reach (1 + ghost_skin) support radii from the own particles.
    static constexpr double ghost_skin = 0.25;
    /// Seconds this process spent in reference updates: the F exchange and the Update phase, and
    /// when a part was made anew the exchange of particles, their neighbours and the new part.
    double repartition_seconds() const { return repartition_seconds_; }
    std::int64_t rebalances() const { return rebalances_; }
    /// The largest imbalance a re-partition met before rebalancing (0 before any).
    double worst_imbalance() const { return worst_imbalance_; }
    /// The re-partition's rule, and the particle cost of its loads (pair_loads; tests change it
    /// to move the cuts).
    void set_rebalancing(double threshold, double gain, double particle_cost = particle_cost_in_pairs) {
        rebalance_threshold_ = threshold, rebalance_gain_ = gain, rebalance_particle_cost_ = particle_cost;
    }
    /// Collective (rank 0 passes the copy, the others nullptr): brings a one-process copy of the
    /// body (gather_into's) to the last reference update's configuration, if it is not there yet.
    void reference_into(Solver<D>* whole);

private:
    struct Dynamic;  ///< x, v (and F, the force, the power vector at an update), by global index
    void make_part(const NeighbourList& reference, const Dynamic& now, Body<D>& part, BodyPart<D>& info);
    void reference_update(Solver<D>& s);
    bool rebalance(Solver<D>& s);
    void local_repart(Solver<D>& s);
    void global_repart(Solver<D>& s);
    void install(Solver<D>& s, const NeighbourList& wide, const Dynamic& now, bool forced, bool power);
    static void unpack(const double* record, bool forced, bool power, Dynamic& now, std::size_t slot);
    static Dynamic sized(std::size_t n, bool forced, bool power);
    double wide_radius() const { return (1.0 + ghost_skin) * settings_.support_radius(); }

    Settings settings_;
    Body<D> body_;               ///< the whole body as given
    std::vector<Index> order_;   ///< order_[global] = index in the body
    std::vector<Index> inverse_; ///< inverse_[body index] = global
    NeighbourList initial_;      ///< the initial configuration's neighbours, in the global order
    std::int64_t repartitions_ = 0, rebalances_ = 0, kept_parts_ = 0;
    std::array<std::vector<double>, D> x_part_;  ///< own particles' x when the part was made
    double worst_imbalance_ = 0.0, repartition_seconds_ = 0.0;
    double rebalance_threshold_ = 0.05, rebalance_gain_ = 0.01, rebalance_particle_cost_ = particle_cost_in_pairs;
    /// The last reference update's step, and the one the output copy took (reference_into).
    std::int64_t ref_step_ = -1, whole_ref_step_ = -1;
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

/// Why the settings cannot run on several ranks yet (the filtered reference), or "" if they can.
std::string why_not_distributed(const Settings& settings);
/// Why the scene cannot run on several ranks yet (its formulation), or "" if it can.
std::string why_not_distributed(const SceneConfig& config);

}  // namespace ulsph::comm
