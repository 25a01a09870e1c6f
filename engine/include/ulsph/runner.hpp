/// Runs a scene end to end: builds the body, steps the solver, writes history, frames and the
/// summary, and reports progress.
#pragma once

#include "ulsph/output.hpp"
#include "ulsph/scene.hpp"
#include "ulsph/solver.hpp"

#include <filesystem>
#include <iosfwd>
#include <string>
#include <vector>

namespace ulsph {

enum class ProgressMode {
    Off,
    Lines,   ///< a new line every few seconds (logs, CI)
    Update,  ///< one line updated in place (a terminal)
};

struct RunOptions {
    int threads = 0;                   ///< 0: every hardware thread
    std::filesystem::path out_dir;     ///< empty: out/<scene name>
    ProgressMode progress = ProgressMode::Off;
    std::ostream* progress_stream = nullptr;  ///< default std::cerr
};

struct RunSummary {
    std::string status;   ///< "completed" or "failed"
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
    bool ok() const { return status == "completed"; }
};

/// Runs the scene. A numerical failure is not thrown: it ends the run with status "failed"
/// and a message naming the particle, the step and the time, and every output written so far
/// stays valid. Output errors (cannot write) throw std::runtime_error.
RunSummary run_scene(const SceneConfig& config, const RunOptions& options);

/// The point data of one output frame, from an evaluated solver: position, displacement,
/// synchronised velocity, J, von Mises stress, sigma_zz (plane strain: sigma_33), the given
/// zero-energy-mode indicator (internal order) and the body index `id`.
template <int D>
FrameData frame_of(const Solver<D>& solver, std::vector<double> mode_indicator);

}  // namespace ulsph
