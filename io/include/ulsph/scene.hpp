/// Scene files (TOML): loading, --set overrides, and validation with errors that name the file,
/// the key and what was expected.
#pragma once

#include "ulsph/settings.hpp"

#include <filesystem>
#include <map>
#include <stdexcept>
#include <string>
#include <vector>

namespace ulsph {

/// A scene file, key or value that is wrong. what() names the file and the key.
class SceneError : public std::runtime_error {
public:
    using std::runtime_error::runtime_error;
};

/// One `--set section.key=value` override; the value is parsed as a TOML value (a bare word
/// that is not one is taken as a string).
struct Override {
    std::string key;
    std::string value;
};
/// Parses "section.key=value"; throws SceneError on a malformed argument.
Override parse_override(const std::string& arg);

/// A scene kind: a geometry builder with its own parameter section.
struct SceneKindInfo {
    std::string name;
    int dimension;
    std::string section;  ///< the TOML table holding the kind's parameters
    struct Param {
        std::string key;
        double default_value;
        bool positive;  ///< must be > 0 (otherwise any finite number)
        std::string help;
        bool integer = false;  ///< a count: fractions are an error
    };
    std::vector<Param> params;
};
const std::vector<SceneKindInfo>& scene_kinds();

struct SceneConfig {
    std::filesystem::path file;
    std::string name;   ///< scene.name, default the file's stem
    std::string kind;   ///< scene.kind
    int dimension = 3;  ///< scene.dimension
    double end_time = 0.0;
    Settings settings;
    double output_every = 0.0;  ///< output.every: simulated seconds between frames
    bool write_frames = true;   ///< output.frames: write VTU frames and the .pvd index
    std::map<std::string, double> params;  ///< the kind's parameters, by key
    /// discretization.jitter: every initial position moved by a uniform random offset of up to
    /// +-jitter dx per axis (seed discretization.seed), for ensembles of perturbed runs.
    double jitter = 0.0;
    std::int64_t seed = 1;
    double param(const std::string& key) const;
};

/// Reads the [discretization], [material] and [formulation] sections of a TOML text (an embedding
/// host's options) with the scene files' checks and messages, `origin` standing for the file name
/// in them. Any other section or key is an error. Throws SceneError.
Settings parse_settings(const std::string& text, const std::filesystem::path& origin = "options");
/// Reads and validates a scene file. Throws SceneError.
SceneConfig load_scene(const std::filesystem::path& file, const std::vector<Override>& overrides = {});
/// Same, from TOML text (file is used in messages only).
SceneConfig parse_scene(const std::string& text, const std::filesystem::path& file,
                        const std::vector<Override>& overrides = {});

}  // namespace ulsph
