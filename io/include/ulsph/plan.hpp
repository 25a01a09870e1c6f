/// Before a run allocates anything: what it will cost (particles, pairs, memory, steps, wall
/// time, frame output), from the scene alone, checked against limits. A refusal is a SceneError
/// that gives the estimate and names the key or flag to change.
#pragma once

#include "ulsph/scene.hpp"

#include <string>
#include <vector>

namespace ulsph {

struct RunLimits {
    /// Refuse a larger estimate (several processes: of the largest process); 0: 80% of the
    /// available memory (several processes: its share per process on the host).
    double max_memory_bytes = 0.0;
    double max_wall_hours = 24.0;   ///< refuse a longer estimated run
    int threads = 0;                ///< threads the run will use (0: every hardware thread), per process
    /// A body distributed over several processes (comm::distributed_runs sets these): the
    /// estimate is then the largest process's, and the memory limit one process's.
    int processes = 1;
    int processes_per_host = 1;     ///< the most of them sharing one host's memory
    double available_memory = -1.0;  ///< bytes; negative: available_memory_bytes() of this host
};

/// Thresholds of the warnings a finished run gives (docs/running.md, "Warnings").
struct WarningThresholds {
    /// mode_indicator_max above this: somewhere the neighbours depart from the local affine map
    /// by more than their own distance (zero-energy modes or a distorted lattice).
    double mode_indicator = 1.0;
    /// |E(t) - E(0)| / E(0) above this, for scenes without rigid shapes (contact takes energy out by design).
    double energy_drift = 0.01;
    /// A fixed time step whose Courant number dt c / dx exceeds this is above the stability limit.
    double courant = 1.0;
    /// An estimated wall time above this many hours is announced before the run starts.
    double long_run_hours = 1.0;
};

struct RunEstimate {
    double particles = 0.0;
    double neighbours = 0.0;      ///< per particle in the lattice interior (the mean is lower at surfaces)
    double pairs = 0.0;
    bool stencil = false;         ///< the lattice stencil loops will run (no pair data stored)
    double bytes = 0.0;           ///< peak resident memory, from a measured model (plan.cpp)
    double memory_limit = 0.0;    ///< bytes
    std::string memory_limit_source;
    double dt = 0.0;
    double courant = 0.0;         ///< dt c / dx
    double steps = 0.0;
    double outputs = 0.0;         ///< history rows (and frames, if written)
    double frame_bytes = 0.0;     ///< all frames on disk, roughly
    double wall_seconds = 0.0;    ///< rough: pairs x steps x pair_step_ns / speedup
    double pair_step_ns = 0.0;    ///< the model's CPU time per neighbour pair per step, one core
    double speedup = 1.0;         ///< the model's speed-up at `threads`
    std::string cost_basis;       ///< what pair_step_ns is the cost of ("TL in 3-D", ...)
    int threads = 0;
    /// Several processes: bytes, pairs and wall time above are the largest process's (rank 0,
    /// which also holds a copy of the whole body for the history); its particles are these.
    int processes = 1;
    double rank_particles = 0.0;  ///< the largest process's own particles and ghosts
    double rank_ghosts = 0.0;     ///< of them, ghosts (a slab model of the partition, plan.cpp)
    double rank_pairs = 0.0;      ///< its share of the neighbour pairs (the partition balances them)
    double other_rank_bytes = 0.0;  ///< memory of a process other than rank 0
    std::vector<std::string> warnings;  ///< said before the run starts
    /// One line: particles, pairs, memory and limit, steps, wall time and what it assumes.
    std::string describe() const;
};

/// The CPU the run-time model was measured on (lscpu's model name).
inline constexpr const char* calibration_cpu = "AMD EPYC";
/// The run-time model's CPU time per neighbour pair per step on one core [ns]: step_ns every step,
/// update_ns at each reference update (docs/PERFORMANCE.md, "The run estimate").
struct PairCost {
    double step_ns = 0.0;
    double update_ns = 0.0;
};
PairCost pair_cost(int dimension, Formulation formulation, HessianForm hessian);
/// step_ns + update_ns / update_every (update_every 0: never updated).
double pair_step_ns(const PairCost& cost, int update_every);
/// The model's speed-up of `threads` threads over one.
double thread_speedup(int threads);

/// Interior neighbour count of a lattice particle for support 2 h: offsets k != 0 with
/// |k| < 2 h_over_dx, counted exactly up to a support of 40 spacings and from the ball's volume beyond.
double lattice_neighbours(int dimension, double h_over_dx);
/// The sane interior neighbour counts: at least the full first shell (3^D - 1), at most
/// 300 (2-D) or 1500 (3-D).
std::pair<double, double> neighbour_range(int dimension);
/// MemAvailable of /proc/meminfo, lowered to a cgroup's remaining limit; 0 if unknown.
double available_memory_bytes();
/// The thread count a run with `threads` (0: all hardware threads) uses, as ThreadPool does.
int resolved_threads(int threads);
/// "1.5 GB", "230 MB", "12 kB".
std::string format_bytes(double bytes);

/// Estimates the run (several processes: each process's, limits.processes) and checks it
/// against the limits and the neighbour range. Throws
/// SceneError, naming the key or flag to change, when it refuses.
RunEstimate plan_run(const SceneConfig& config, const RunLimits& limits = {},
                     const WarningThresholds& thresholds = {});

}  // namespace ulsph
