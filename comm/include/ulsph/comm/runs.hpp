/// `ulsph run` under an MPI launcher: the runner's SolverGroup (io/runner.hpp) over
/// DistributedSolver, each rank building its own share of the scene's body.
#pragma once

#include "ulsph/comm/communicator.hpp"
#include "ulsph/runner.hpp"

#include <string>

namespace ulsph::comm {

/// Sets `options` so that run_scene runs the scene on the communicator's ranks: every rank builds
/// its share of the body and steps its part; the history, summary and frames are taken from the
/// ranks' parts and written by rank 0 (the frames' pieces by every rank).
void distributed_runs(RunOptions& options, Communicator comm);

/// Why the settings cannot run on several ranks yet (the filtered reference), or "" if they can.
std::string why_not_distributed(const Settings& settings);
/// Why the scene cannot run on several ranks yet (its formulation), or "" if it can.
std::string why_not_distributed(const SceneConfig& config);

}  // namespace ulsph::comm
