/// What `ulsph describe SCENE` prints: the pipeline each formulation builds for a scene's body,
/// phase by phase, every stage with the fields it declares it reads and writes (Stage::access,
/// through describe_pipeline of solver.hpp). Nothing runs: no neighbours, no set-up.
/// ARCHITECTURE.md's stage tables are generated from the JSON form (tools/architecture).
#pragma once

#include "ulsph/pipeline.hpp"
#include "ulsph/scene.hpp"

#include <string>
#include <vector>

namespace ulsph {

/// One formulation's pipeline for the scene's body.
struct FormulationPipeline {
    std::string key;    ///< "total", "updated", "stabilized", "quadratic", "filtered": what tables name it by
    std::string label;  ///< "stabilized updated Lagrangian, hessian = paper, reference = current"
    bool scene_own = false;  ///< the formulation the scene ships with
    std::vector<Field> provided;
    std::vector<StageDescription> stages;
};

struct SceneDescription {
    std::string scene;
    int dimension = 3;
    Index particles = 0, fixed = 0, symmetry_planes = 0, rigid_shapes = 0;
    std::vector<FormulationPipeline> formulations;
    /// Stage by stage, one line each, for a reader.
    std::string text() const;
    /// For tools: {"scene", "dimension", "particles", ..., "formulations": [{"key", "label",
    /// "scene_own", "provided", "stages": [{"phase", "name", "reads", "writes"}]}]}.
    std::string json() const;
};

/// The scene's own formulation, and with `every_formulation` also the others on the same body and
/// settings: total, updated, stabilized (paper Hessian), stabilized (quadratic Hessian) and
/// stabilized with the filtered reference. Throws SceneError as a run of the scene would.
SceneDescription describe_scene(const SceneConfig& config, bool every_formulation);

}  // namespace ulsph
