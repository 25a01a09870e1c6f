#include "ulsph/describe.hpp"

#include "ulsph/output.hpp"
#include "ulsph/scenes.hpp"
#include "ulsph/solver.hpp"

#include <sstream>

namespace ulsph {
namespace {

std::string label_of(const Settings& s) {
    std::string r = s.formulation == Formulation::Total     ? "total Lagrangian"
                    : s.formulation == Formulation::Updated ? "updated Lagrangian"
                                                            : "stabilized updated Lagrangian";
    if (s.formulation == Formulation::Stabilized) r += std::string(", hessian = ") + hessian_name(s.hessian);
    if (s.formulation != Formulation::Total) r += std::string(", reference = ") + reference_name(s.reference);
    return r;
}

std::string key_of(const Settings& s) {
    const bool quadratic = s.formulation == Formulation::Stabilized && s.hessian == HessianForm::Quadratic;
    if (s.formulation != Formulation::Total && s.reference == ReferenceKind::Filtered)
        return quadratic ? "quadratic_filtered" : s.formulation == Formulation::Updated ? "updated_filtered" : "filtered";
    return quadratic ? "quadratic" : formulation_name(s.formulation);
}

template <int D>
SceneDescription describe(const SceneConfig& config, bool every) {
    const SceneSetup<D> setup = build_scene<D>(config);
    const Body<D>& body = setup.body;
    SceneDescription d;
    d.scene = config.name;
    d.dimension = D;
    d.particles = body.size();
    d.fixed = static_cast<Index>(body.fixed.size());
    d.symmetry_planes = static_cast<Index>(body.symmetry.size());
    d.rigid_shapes = static_cast<Index>(body.shapes.size());
    // The scene's own settings, or the five formulations on them (and the scene's own after them
    // if it is none of the five, such as the quadratic form with the filtered reference).
    std::vector<Settings> variants;
    if (every) {
        Settings s = config.settings;
        s.reference = ReferenceKind::Current;
        s.hessian = HessianForm::Paper;
        for (Formulation f : {Formulation::Total, Formulation::Updated, Formulation::Stabilized}) {
            s.formulation = f;
            variants.push_back(s);
        }
        s.hessian = HessianForm::Quadratic;
        variants.push_back(s);
        s.hessian = HessianForm::Paper;
        s.reference = ReferenceKind::Filtered;
        variants.push_back(s);
    }
    bool own_listed = false;
    for (const Settings& v : variants) own_listed = own_listed || label_of(v) == label_of(config.settings);
    if (!own_listed) variants.push_back(config.settings);
    for (const Settings& v : variants) {
        try {
            const Pipeline<D> p = describe_pipeline<D>(body, v);
            d.formulations.push_back(
                {key_of(v), label_of(v), label_of(v) == label_of(config.settings), p.provided(), p.describe()});
        } catch (const std::exception& e) {
            throw SceneError(config.file.string() + ": the " + label_of(v) + " pipeline: " + e.what());
        }
    }
    return d;
}

std::string field_list(const std::vector<Field>& fields) {
    std::string r;
    for (Field f : fields) r += (r.empty() ? "" : ", ") + std::string(field_info(f).name);
    return r.empty() ? "nothing" : r;
}

std::string json_fields(const std::vector<Field>& fields) {
    std::string r = "[";
    for (std::size_t k = 0; k < fields.size(); ++k)
        r += (k ? ", \"" : "\"") + std::string(field_info(fields[k]).name) + "\"";
    return r + "]";
}

}  // namespace

std::string SceneDescription::text() const {
    std::ostringstream o;
    o << "scene '" << scene << "' (" << dimension << "-D, " << particles << " particles; " << fixed << " fixed, "
      << symmetry_planes << " symmetry plane" << (symmetry_planes == 1 ? "" : "s") << ", " << rigid_shapes
      << " rigid shape" << (rigid_shapes == 1 ? "" : "s") << ")\n";
    for (const auto& f : formulations) {
        o << "\n" << f.label << (f.scene_own ? " (the scene's)" : "") << "\n";
        o << "  the body provides " << field_list(f.provided) << "\n";
        int phase = -1;
        for (const auto& s : f.stages) {
            if (static_cast<int>(s.phase) != phase) {
                phase = static_cast<int>(s.phase);
                o << "  " << phase_name(s.phase) << ":\n";
            }
            o << "    " << s.name << ": reads " << field_list(s.access.reads) << "; writes "
              << field_list(s.access.writes) << "\n";
        }
    }
    return o.str();
}

std::string SceneDescription::json() const {
    std::string list = "[";
    for (std::size_t k = 0; k < formulations.size(); ++k) {
        const auto& f = formulations[k];
        std::string stages = "[";
        for (std::size_t q = 0; q < f.stages.size(); ++q) {
            const auto& s = f.stages[q];
            JsonObject st;
            st.add("phase", phase_name(s.phase)).add("name", s.name);
            st.add_raw("reads", json_fields(s.access.reads)).add_raw("writes", json_fields(s.access.writes));
            stages += (q ? ",\n    " : "\n    ") + st.str();
        }
        JsonObject fo;
        fo.add("key", f.key).add("label", f.label).add("scene_own", f.scene_own);
        fo.add_raw("provided", json_fields(f.provided)).add_raw("stages", stages + "]");
        list += (k ? ",\n  " : "\n  ") + fo.str();
    }
    JsonObject o;
    o.add("scene", scene).add("dimension", dimension).add("particles", static_cast<std::int64_t>(particles));
    o.add("fixed", static_cast<std::int64_t>(fixed)).add("symmetry_planes", static_cast<std::int64_t>(symmetry_planes));
    o.add("rigid_shapes", static_cast<std::int64_t>(rigid_shapes)).add_raw("formulations", list + "]");
    return o.str(1) + "\n";
}

SceneDescription describe_scene(const SceneConfig& config, bool every_formulation) {
    return config.dimension == 2 ? describe<2>(config, every_formulation) : describe<3>(config, every_formulation);
}

}  // namespace ulsph
