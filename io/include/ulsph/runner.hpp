/// Runs a scene end to end: builds the body, steps the solver, writes history, frames and the
/// summary, and reports progress.
#pragma once

#include "ulsph/output.hpp"
#include "ulsph/plan.hpp"
#include "ulsph/scene.hpp"
#include "ulsph/scenes.hpp"
#include "ulsph/solver.hpp"

#include <atomic>
#include <filesystem>
#include <functional>
#include <iosfwd>
#include <memory>
#include <span>
#include <string>
#include <utility>
#include <vector>

namespace ulsph {

enum class ProgressMode {
    Off,
    Lines,   ///< a new line every few seconds (logs, CI)
    Update,  ///< one line updated in place (a terminal)
};

/// One scene run by several processes (comm::distributed_runs makes these for the command line,
/// so that this library needs no MPI). Each process holds its part of the body (its own
/// particles and their ghosts) in `stepper()`, and the runner drives them alike through the
/// group's collective calls: the history row, the summary and the frames are taken from the
/// processes' parts (output_row in runner.cpp: exact sums, exact extremes, each particle probe
/// where its particle lives), and no process ever holds the whole body. Process 0 writes
/// history.csv, summary.json and each frame's .pvtu, which names one VTU piece per process, each
/// written by its process from its own particles (State::owned).
template <int D>
class SolverGroup {
public:
    virtual ~SolverGroup() = default;
    /// This process's solver (its part); read it, drive it through evaluate() and step().
    virtual Solver<D>& stepper() = 0;
    /// Collective: the part evaluated at the current time (the updated family's reference
    /// updates, which may re-partition the body, included).
    virtual void evaluate() = 0;
    /// Collective: one step.
    virtual void step() = 0;
    /// Collective: the largest v over the processes (a signal seen by one stops them all).
    virtual int max_of(int v) = 0;
    /// Collective: the sum of v over the processes.
    virtual double sum_of(double v) = 0;
    /// Collective: the accumulators added over the processes, in place (exact).
    virtual void sum_of(std::span<ExactSum> sums) = 0;
    /// Collective: every process's values, concatenated in process order, on every process.
    virtual std::vector<double> gather_of(const std::vector<double>& mine) = 0;
    /// Collective: neighbour pairs over particles of the whole body (summary.json's neighbors_mean).
    virtual double mean_neighbours() = 0;
    virtual int rank() const = 0;
    virtual int processes() const = 0;
    /// Figures of the distribution for summary.json's "ranks" (process 0's): the partition's
    /// imbalance, what reference updates did to the parts.
    virtual std::vector<std::pair<std::string, double>> figures() const { return {}; }
};
/// A scene's body as a process builds its share: the particles the filter keeps (build_scene).
template <int D>
using BodySource = std::function<SceneSetup<D>(const ParticleFilter<D>&)>;
template <int D>
using SolverGroupFactory = std::function<std::unique_ptr<SolverGroup<D>>(const BodySource<D>&, const Settings&, int threads)>;

struct RunOptions {
    int threads = 0;                   ///< 0: every hardware thread
    std::filesystem::path out_dir;     ///< empty: out/<scene name>
    ProgressMode progress = ProgressMode::Off;
    std::ostream* progress_stream = nullptr;  ///< default std::cerr
    RunLimits limits;                 ///< memory and wall-time limits (threads is taken from above)
    WarningThresholds thresholds;
    /// Set (to a signal number) from elsewhere, e.g. a signal handler: the step loop ends
    /// cleanly after the current step with a final history row and frame, status "interrupted".
    const std::atomic<int>* stop = nullptr;
    /// Set: the scene runs on several processes (SolverGroup); only process 0 writes.
    SolverGroupFactory<2> group_2d;
    SolverGroupFactory<3> group_3d;
    /// False on the processes of a group other than 0: no output folder, files or summary.
    bool write_outputs = true;
};

struct RunSummary {
    std::string status;   ///< "completed", "failed" or "interrupted"
    std::string message;  ///< the failure, or a one-line description of the run
    std::filesystem::path out_dir;
    std::int64_t particles = 0;
    std::int64_t steps = 0;
    double dt = 0.0;
    double final_time = 0.0;
    double wall_seconds = 0.0;
    double step_seconds = 0.0;  ///< time inside the solver's steps (no set-up, no output)
    double particle_steps_per_second = 0.0;
    double neighbors_mean = 0.0;
    double bytes_per_particle = 0.0;
    int threads = 0;
    int frames = 0;
    double frame_bytes = 0.0;               ///< bytes of all frame files
    double bytes_per_particle_frame = 0.0;  ///< frame_bytes / (particles * frames)
    int signal = 0;                         ///< the signal that interrupted the run, or 0
    RunEstimate estimate;                   ///< what plan_run predicted
    std::vector<std::string> warnings;      ///< said before the start (estimate) and at the end
    bool ok() const { return status == "completed"; }
};

/// What run_scene does before it allocates or writes anything: plan_run's refusals (the estimate
/// is returned in `estimate`), then the scene's body, built and checked. Throws SceneError.
template <int D>
SceneSetup<D> prepare_scene(const SceneConfig& config, const RunLimits& limits, RunEstimate& estimate,
                            const WarningThresholds& thresholds = {});
/// The same for a process of a distributed run: the estimate, and the scene's probes, shapes and
/// counts without any particle (each process builds its own share, SolverGroupFactory).
template <int D>
SceneSetup<D> prepare_scene_share(const SceneConfig& config, const RunLimits& limits, RunEstimate& estimate,
                                  const WarningThresholds& thresholds = {});

/// Runs the scene. Before anything is allocated or written, plan_run checks the estimate and
/// the scene builds its body: a refusal or a bad geometry throws SceneError. The output folder
/// is then cleaned of an earlier run's files and summary.json says "running" until the end.
/// A numerical failure is not thrown: it ends the run with status "failed" and a message naming
/// the particle, the step and the time, and every output written so far stays valid. Running out
/// of memory (std::bad_alloc) and output errors (OutputError) write a "failed" summary if they
/// can, then propagate.
RunSummary run_scene(const SceneConfig& config, const RunOptions& options);

/// The end-of-run warnings for a completed history: mode_indicator_max above its threshold,
/// and for scenes without rigid shapes a total-energy drift above its threshold.
std::vector<std::string> run_warnings(const HistoryTable& history, bool has_shapes,
                                      const WarningThresholds& thresholds = {});

/// The point data of one output frame, from an evaluated solver: position, displacement,
/// synchronised velocity, J, von Mises stress, sigma_zz (plane strain: sigma_33), the given
/// zero-energy-mode indicator (internal order) and the body index `id`.
template <int D>
FrameData frame_of(const Solver<D>& solver, std::vector<double> mode_indicator);
/// The same for the solver's particles in `ranges` only (a process's own ones, State::owned),
/// mode_indicator still the solver's whole vector.
template <int D>
FrameData frame_of(const Solver<D>& solver, const std::vector<double>& mode_indicator, std::span<const IndexRange> ranges);

}  // namespace ulsph
