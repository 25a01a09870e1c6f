/// The built-in scene kinds: each turns a SceneConfig into a Body and its probes, the whole body
/// or the share a filter keeps (a process of a distributed run builds its own particles only).
#pragma once

#include "ulsph/output.hpp"
#include "ulsph/scene.hpp"
#include "ulsph/solver.hpp"

#include <functional>
#include <string>
#include <vector>

namespace ulsph {

/// A scalar recorded in history.csv at every output time. How it is taken decides how several
/// processes, each holding a part of the body, take it together (io/runner.cpp):
/// * Whole: from what every process holds alike (the clock, the rigid shapes and their impulses);
/// * Particle: the value at one particle (its body index `particle`), on the process that owns
///   it, then `finish` (which may keep state across output times) where the row is written;
/// * Max, Min: the extreme of the value at every particle.
template <int D>
struct Probe {
    enum class Kind { Whole, Particle, Max, Min };
    std::string name;
    Kind kind = Kind::Whole;
    std::function<double(const Solver<D>&)> whole;          ///< Whole
    std::function<double(const Solver<D>&, Index)> at;       ///< Particle, Max, Min: at an internal index
    Index particle = -1;                                     ///< Particle: the body index
    std::function<double(double)> finish;                    ///< Particle (optional)
    /// The probe on a solver that holds the whole body (one process).
    double eval(const Solver<D>& solver) const;
};

/// The history columns and rows recorded so far, for scene-specific summary entries.
struct HistoryTable {
    std::vector<std::string> columns;
    std::vector<std::vector<double>> rows;
    std::vector<double> column(const std::string& name) const;
};

template <int D>
struct SceneSetup {
    /// The body, or with a filter the particles it kept (Body::fixed and symmetry then index them).
    Body<D> body;
    /// With a filter: each kept particle's index in the whole body (ascending); empty otherwise.
    std::vector<Index> index;
    Index total = 0;        ///< particles of the whole body
    Index fixed_total = 0;  ///< of them, fixed
    std::vector<Probe<D>> probes;
    /// Extra summary.json entries computed from the history (e.g. the plate's period).
    std::function<void(const HistoryTable&, JsonObject&)> summarize;
};

/// Which particles of a scene's body a process builds: keep(index, x) with the particle's index
/// in the whole body and its initial position (after the jitter).
template <int D>
using ParticleFilter = std::function<bool(Index index, const Vec<D>& x)>;

/// Builds the body and probes of the scene's kind. Throws SceneError for a kind of another
/// dimension or parameters that give no particles.
template <int D>
SceneSetup<D> build_scene(const SceneConfig& config);
/// The same with only the particles `keep` accepts in the body (SceneSetup::index). Every
/// particle is still enumerated (in the whole body's order, jitter included), so the kept ones,
/// the probes' particles and the counts are those of the whole body; nothing of the others is
/// stored.
template <int D>
SceneSetup<D> build_scene(const SceneConfig& config, const ParticleFilter<D>& keep);

/// Body index of the particle whose initial position is nearest to p (lowest index on ties).
template <int D>
Index nearest_particle(const Body<D>& body, const Vec<D>& p);

}  // namespace ulsph
