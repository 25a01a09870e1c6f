/// The built-in scene kinds: each turns a SceneConfig into a Body and its probes.
#pragma once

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

template <int D>
struct SceneSetup {
    Body<D> body;
    std::vector<Probe<D>> probes;
};

/// Builds the body and probes of the scene's kind. Throws SceneError for a kind of another
/// dimension or parameters that give no particles.
template <int D>
SceneSetup<D> build_scene(const SceneConfig& config);

/// Body index of the particle whose initial position is nearest to p (lowest index on ties).
template <int D>
Index nearest_particle(const Body<D>& body, const Vec<D>& p);

}  // namespace ulsph
