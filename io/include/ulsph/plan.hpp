/// Before a run allocates anything: what it will cost (particles, pairs, memory, steps, wall
/// time, frame output), from the scene alone, checked against limits. A refusal is a SceneError
/// that gives the estimate and names the key or flag to change.
#pragma once

#include "ulsph/scene.hpp"

#include <string>
#include <vector>

namespace ulsph {

struct RunLimits {
    double max_memory_bytes = 0.0;  ///< refuse a larger estimate; 0: 80% of available_memory_bytes()
    double max_wall_hours = 24.0;   ///< refuse a longer estimated run
    int threads = 0;                ///< threads the run will use (0: every hardware thread)
};

/// Thresholds of the warnings a finished run gives (README, "Warnings").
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
    double bytes = 0.0;           ///< peak resident memory, from a measured model (plan.cpp)
    double memory_limit = 0.0;    ///< bytes
    std::string memory_limit_source;
    double dt = 0.0;
    double courant = 0.0;         ///< dt c / dx
    double steps = 0.0;
    double outputs = 0.0;         ///< history rows (and frames, if written)
    double frame_bytes = 0.0;     ///< all frames on disk, roughly
    double wall_seconds = 0.0;    ///< rough: particle-steps over a measured throughput
    int threads = 0;
    std::vector<std::string> warnings;  ///< said before the run starts
    /// One line: particles, pairs, memory and limit, steps, wall time.
    std::string describe() const;
};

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

/// Estimates the run and checks it against the limits and the neighbour range. Throws
/// SceneError, naming the key or flag to change, when it refuses.
RunEstimate plan_run(const SceneConfig& config, const RunLimits& limits = {},
                     const WarningThresholds& thresholds = {});

}  // namespace ulsph
