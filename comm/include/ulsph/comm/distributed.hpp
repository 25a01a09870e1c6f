/// A solver over several MPI processes. Each process holds its part of the body and no more: its
/// own particles, a box of cells of the engine's particle order cut by recursive coordinate
/// bisection weighted by load (partition.hpp), and the ghosts its own particles have as
/// neighbours; its Solver steps the part, the pipeline exchanges what the stages gather from
/// ghosts (halo.hpp), and every sum over particles is exact, so a run's bits are one process's
/// whatever the number of processes (or threads).
///
/// The body comes in shares: the whole body on every process (a test's), a host's own particles
/// (from_parts), or a scene's share each process builds (comm::distributed_runs). At the set-up
/// and at every new cut, particles move to the processes that own them (transport.hpp).
///
/// The total Lagrangian formulation, the standard updated Lagrangian and the stabilized one (both
/// Hessian forms), with fixed and symmetry constraints, rigid contact and external forces. The
/// updated family's ghosts reach (1 + ghost_skin) support radii: a reference update keeps the
/// parts while no particle has moved half the skin since they were made, otherwise makes each
/// anew from the peers' particles near it; a load imbalance past the threshold cuts the body
/// again where it is. The filtered reference, and the hourglass force on the stabilized operator, are
/// refused with a message (distributed_unavailable).
#pragma once

#include "ulsph/comm/communicator.hpp"
#include "ulsph/comm/halo.hpp"
#include "ulsph/comm/partition.hpp"
#include "ulsph/solver.hpp"

#include <functional>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <vector>

namespace ulsph::comm {

/// Why settings cannot run on a distributed body (empty: they can). DistributedSolver throws
/// std::invalid_argument with it, before anything is built.
std::string distributed_unavailable(const Settings& s);

/// A body's builder (a scene's): it enumerates the whole body's particles and gives those `keep`
/// accepts (by their index in the whole body and initial position), with their indices.
template <int D>
using ShareSource = std::function<void(const std::function<bool(Index, const Vec<D>&)>& keep, Body<D>& share,
                                       std::vector<Index>& index)>;

/// Every call that steps, evaluates or reads (advance, advance_to, evaluate, step, read_all,
/// read_mine, energies, set_external_force_mine) is collective: every process of the
/// communicator makes it, in the same order, or they wait for each other forever.
template <int D>
class DistributedSolver {
public:
    /// Every process passes the same whole body and settings; each keeps its share and builds its
    /// part from it (nothing of the rest stays). Throws std::invalid_argument for a body or
    /// formulation this cannot distribute yet, naming it.
    DistributedSolver(const Body<D>& body, const Settings& settings, Communicator comm, int threads = 1);
    /// Each process's share: `share` holds its particles and `index` their indices in the whole
    /// body (ascending or not; every index of the whole body on exactly one process). Fixed and
    /// symmetry sets index the share; every process passes the same shapes and number of
    /// symmetry sets. With a `source` (the share's builder), each process builds its part's box
    /// of cells and its surroundings once the share has given the first cut, in place of moving
    /// particles between the processes (a scene's generator by sub-box).
    DistributedSolver(const Body<D>& share, std::vector<Index> index, const Settings& settings, Communicator comm,
                      int threads = 1, const ShareSource<D>& source = {});
    /// The body from its builder alone (a scene's generator): each process builds every R-th
    /// particle of the body for the first cut, drops them, then builds its part's box of cells
    /// and its surroundings. No process holds more than its share and its part at any time.
    DistributedSolver(const ShareSource<D>& source, const Settings& settings, Communicator comm, int threads = 1);
    /// A host's own particles on each process (a host code that has split its body already): the
    /// whole body is every process's `mine` in rank order, so that the results are those of one
    /// process on that whole body. read_mine() and set_external_force_mine() work in this
    /// process's own order.
    static std::unique_ptr<DistributedSolver> from_parts(const Body<D>& mine, const Settings& settings,
                                                          Communicator comm, int threads = 1);
    /// q for this process's own particles of from_parts(), in the order it gave them (from the
    /// processes that hold them now).
    std::vector<double> read_mine(Quantity q);
    /// The external force on this process's own particles of from_parts() (mine.size() * D values,
    /// in its order), to the processes that hold them; as Solver::set_external_force.
    void set_external_force_mine(std::span<const double> forces);
    ~DistributedSolver();
    DistributedSolver(const DistributedSolver&) = delete;
    DistributedSolver& operator=(const DistributedSolver&) = delete;

    /// The part evaluated at the current time, the updated family's due reference update first
    /// (which may make the parts anew or cut the body again).
    void evaluate();
    void step();
    void advance(std::int64_t steps);
    /// As Solver::advance_to.
    void advance_to(double t);
    /// q for every particle of the whole body, in the body's order, on every process: a gather
    /// of the whole body (tests, small hosts).
    std::vector<double> read_all(Quantity q);
    Energies energies() const { return solver_->energies(); }

    /// This process's solver (its own particles and ghosts, State::owned). Read it; drive it
    /// through this class (a due reference update is this class's to make).
    Solver<D>& local() { return *solver_; }
    const Partition& partition() const { return partition_; }
    /// The parts' balance of load (neighbour pairs plus a cost per particle, partition.hpp).
    const Balance& balance() const { return balance_; }
    const HaloPlan& halo() const { return dist_->plan(); }
    const Communicator& communicator() const { return dist_->communicator(); }
    /// Particles of the whole body.
    Index size() const { return n_; }
    /// Collective: every process's own particles, in rank order.
    std::vector<Index> own_counts() const;
    /// Doubles this process sent in halo exchanges, and the exchanges (counted since the start).
    double halo_doubles_sent() const { return dist_->doubles_sent(); }
    std::int64_t halo_exchanges() const { return dist_->exchanges(); }
    /// Reference updates (updated Lagrangian) the ranks made, and how many of them kept the part
    /// (no particle had moved half the ghost skin) or cut the body again (the imbalance had
    /// passed the threshold, default 0.05, and a new cut lowered it by more than the gain,
    /// default 0.01).
    std::int64_t repartitions() const { return repartitions_; }
    std::int64_t kept_parts() const { return kept_parts_; }
    std::int64_t rebalances() const { return rebalances_; }
    /// The updated family's ghosts reach (1 + ghost_skin) support radii from the own particles.
    static constexpr double ghost_skin = 0.25;
    /// Seconds this process spent in reference updates (the F exchange, the Update phase, and
    /// when a part was made anew or the body cut again the particles' moves and the new part).
    double repartition_seconds() const { return repartition_seconds_; }
    /// Seconds (wall) and CPU seconds of this process's set-up: the share's partition, migration,
    /// ghosts, part and the Solver's set-up.
    double setup_seconds() const { return setup_seconds_; }
    double setup_cpu_seconds() const { return setup_cpu_seconds_; }
    /// The largest imbalance a reference update met before cutting again (0 before any).
    double worst_imbalance() const { return worst_imbalance_; }
    /// The re-cut's rule, and the particle cost of its loads (tests change it to move the cuts).
    void set_rebalancing(double threshold, double gain, double particle_cost = particle_cost_in_pairs) {
        rebalance_threshold_ = threshold, rebalance_gain_ = gain, rebalance_particle_cost_ = particle_cost;
    }

private:
    struct Impl;
    /// `spent`: the share itself, emptied once taken (the source's slice).
    void setup(const Body<D>& share, std::vector<Index> index, int threads, const ShareSource<D>& source = {},
               Body<D>* spent = nullptr);
    void reference_update();
    bool rebalance();
    void install(bool at_update);
    double wide_radius() const { return (1.0 + ghost_skin) * settings_.support_radius(); }

    Settings settings_;
    std::unique_ptr<MpiDistribution> dist_;
    std::unique_ptr<Impl> impl_;
    std::unique_ptr<Solver<D>> solver_;
    Partition partition_;
    Balance balance_;
    Index n_ = 0;
    std::vector<Index> host_counts_;  ///< from_parts: every process's own count, in rank order
    std::int64_t repartitions_ = 0, rebalances_ = 0, kept_parts_ = 0;
    double worst_imbalance_ = 0.0, repartition_seconds_ = 0.0, setup_seconds_ = 0.0, setup_cpu_seconds_ = 0.0;
    double rebalance_threshold_ = 0.05, rebalance_gain_ = 0.01, rebalance_particle_cost_ = particle_cost_in_pairs;
};

extern template class DistributedSolver<2>;
extern template class DistributedSolver<3>;

}  // namespace ulsph::comm
