/// The built-in scene kinds: each turns a SceneConfig into a Body and its probes.
#pragma once

#include "ulsph/output.hpp"
#include "ulsph/scene.hpp"
#include "ulsph/solver.hpp"

#include <functional>
#include <string>
#include <vector>

namespace ulsph {

/// A scalar recorded in history.csv at every output time.
template <int D>
struct Probe {
    std::string name;
    std::function<double(const Solver<D>&)> eval;
};

/// The history columns and rows recorded so far, for scene-specific summary entries.
struct HistoryTable {
    std::vector<std::string> columns;
    std::vector<std::vector<double>> rows;
    std::vector<double> column(const std::string& name) const;
};

template <int D>
struct SceneSetup {
    Body<D> body;
    std::vector<Probe<D>> probes;
    /// Extra summary.json entries computed from the history (e.g. the plate's period).
    std::function<void(const HistoryTable&, JsonObject&)> summarize;
};

/// Builds the body and probes of the scene's kind. Throws SceneError for a kind of another
/// dimension or parameters that give no particles.
template <int D>
SceneSetup<D> build_scene(const SceneConfig& config);

/// Body index of the particle whose initial position is nearest to p (lowest index on ties).
template <int D>
Index nearest_particle(const Body<D>& body, const Vec<D>& p);

}  // namespace ulsph
