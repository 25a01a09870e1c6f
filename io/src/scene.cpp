#include "ulsph/scene.hpp"

#include <toml++/toml.h>

#include <cmath>
#include <fstream>
#include <set>
#include <sstream>

namespace ulsph {
namespace {

/// A scalar TOML value as the engine's settings take it; none for arrays, tables and dates.
std::optional<SettingValue> scalar_value(const toml::node& n) {
    switch (n.type()) {
    case toml::node_type::string: return SettingValue(n.value<std::string>().value_or(""));
    case toml::node_type::integer: return SettingValue(n.value<std::int64_t>().value_or(0));
    case toml::node_type::floating_point: return SettingValue(n.value<double>().value_or(0.0));
    case toml::node_type::boolean: return SettingValue(n.value<bool>().value_or(false));
    default: return std::nullopt;
    }
}

std::string describe(const toml::node& n) {
    if (const auto v = scalar_value(n)) return describe_value(*v);
    switch (n.type()) {
    case toml::node_type::array: return "an array";
    case toml::node_type::table: return "a table";
    default: return "a date or time";
    }
}

/// Reads typed keys from the scene table, records which keys were read, and reports every
/// problem with the file, the key and what was expected.
class Reader {
public:
    Reader(toml::table& root, std::filesystem::path file, std::set<std::string> overridden)
        : root_(root), file_(std::move(file)), overridden_(std::move(overridden)) {}

    [[noreturn]] void fail(const std::string& key, const std::string& what) const {
        std::string where = file_.string() + ": key '" + key + "'";
        if (overridden_.count(key)) where += " (from --set)";
        throw SceneError(where + ": " + what);
    }

    const toml::node* find(const std::string& section, const std::string& key) {
        known_[section].insert(key);
        const toml::node* sec = root_.get(section);
        if (!sec) return nullptr;
        if (!sec->is_table()) fail(section, "expected a table [" + section + "], got " + describe(*sec));
        return sec->as_table()->get(key);
    }

    std::optional<double> number_opt(const std::string& section, const std::string& key, bool positive) {
        const toml::node* n = find(section, key);
        if (!n) return std::nullopt;
        const std::string full = section + "." + key;
        const char* expect = positive ? "expected a positive number" : "expected a finite number";
        if (!n->is_number()) fail(full, std::string(expect) + ", got " + describe(*n));
        const double v = n->is_integer() ? static_cast<double>(*n->value<std::int64_t>()) : *n->value<double>();
        if (!std::isfinite(v) || (positive && !(v > 0.0))) fail(full, std::string(expect) + ", got " + describe(*n));
        return v;
    }
    double number(const std::string& section, const std::string& key, std::optional<double> fallback,
                  bool positive = true) {
        if (auto v = number_opt(section, key, positive)) return *v;
        if (!fallback) fail(section + "." + key, "is required (expected a positive number)");
        return *fallback;
    }
    std::int64_t integer(const std::string& section, const std::string& key, std::int64_t fallback,
                         std::int64_t lo, std::int64_t hi) {
        const toml::node* n = find(section, key);
        if (!n) return fallback;
        const std::string full = section + "." + key;
        const std::string expect = "expected an integer from " + std::to_string(lo) + " to " + std::to_string(hi);
        if (!n->is_integer()) fail(full, expect + ", got " + describe(*n));
        const std::int64_t v = *n->value<std::int64_t>();
        if (v < lo || v > hi) fail(full, expect + ", got " + describe(*n));
        return v;
    }
    bool boolean(const std::string& section, const std::string& key, bool fallback) {
        const toml::node* n = find(section, key);
        if (!n) return fallback;
        if (!n->is_boolean()) fail(section + "." + key, "expected true or false, got " + describe(*n));
        return *n->value<bool>();
    }
    std::string text(const std::string& section, const std::string& key, std::optional<std::string> fallback) {
        const toml::node* n = find(section, key);
        if (!n) {
            if (!fallback) fail(section + "." + key, "is required (expected a string)");
            return *fallback;
        }
        if (!n->is_string()) fail(section + "." + key, "expected a string, got " + describe(*n));
        return *n->value<std::string>();
    }
    std::string choice(const std::string& section, const std::string& key, std::optional<std::string> fallback,
                       const std::vector<std::string>& options) {
        const std::string v = text(section, key, fallback);
        for (const auto& o : options)
            if (o == v) return v;
        std::string list;
        for (const auto& o : options) list += (list.empty() ? "\"" : ", \"") + o + "\"";
        fail(section + "." + key, "expected one of " + list + ", got \"" + v + "\"");
    }

    /// The engine's settings keys ([discretization], [material], [formulation]), through
    /// Settings::set: the same checks and messages as a host setting them in code.
    void settings(Settings& s) {
        for (const auto& info : setting_keys()) {
            const auto dot = info.key.find('.');
            const toml::node* n = find(info.key.substr(0, dot), info.key.substr(dot + 1));
            if (!n) {
                if (info.required) fail(info.key, "is required (expected " + info.expected + ")");
                continue;
            }
            const auto v = scalar_value(*n);
            if (!v) fail(info.key, "expected " + info.expected + ", got " + describe(*n));
            try {
                s.set(info.key, *v);
            } catch (const SettingError& e) {
                fail(info.key, e.problem());
            }
        }
    }

    /// Every key in the file must have been read by now.
    void reject_unknown() const {
        for (const auto& [section, node] : root_) {
            const std::string s(section.str());
            auto it = known_.find(s);
            if (it == known_.end()) {
                std::string list;
                for (const auto& [k, v] : known_) list += (list.empty() ? "[" : ", [") + k + "]";
                fail(s, "unknown section (expected one of " + list + ")");
            }
            if (!node.is_table()) fail(s, "expected a table [" + s + "], got " + describe(node));
            for (const auto& [key, value] : *node.as_table()) {
                const std::string k(key.str());
                if (!it->second.count(k)) {
                    std::string list;
                    for (const auto& kk : it->second) list += (list.empty() ? "" : ", ") + kk;
                    fail(s + "." + k, "unknown key (known keys in [" + s + "]: " + list + ")");
                }
            }
        }
    }

private:
    toml::table& root_;
    std::filesystem::path file_;
    std::set<std::string> overridden_;
    std::map<std::string, std::set<std::string>> known_;
};

void apply_override(toml::table& root, const Override& o, const std::filesystem::path& file) {
    const auto dot = o.key.find('.');
    const std::string section = o.key.substr(0, dot);
    const std::string key = o.key.substr(dot + 1);
    toml::table parsed;
    try {
        parsed = toml::parse("v = " + o.value);
    } catch (const toml::parse_error&) {
        parsed = toml::table{};
        parsed.insert("v", o.value);  // a bare word: take it as a string
    }
    const toml::node* v = parsed.get("v");
    if (!v || v->is_table() || v->is_array())
        throw SceneError(file.string() + ": --set " + o.key + ": overrides take scalar values only");
    toml::node* sec = root.get(section);
    if (!sec) {
        root.insert(section, toml::table{});
        sec = root.get(section);
    }
    if (!sec->is_table()) throw SceneError(file.string() + ": --set " + o.key + ": '" + section + "' is not a table");
    toml::node* old = sec->as_table()->get(key);
    if (old && (old->is_table() || old->is_array()))
        throw SceneError(file.string() + ": --set " + o.key + ": overrides apply to scalar keys only, and '" + o.key +
                         "' is " + describe(*old));
    sec->as_table()->insert_or_assign(key, *v);
}

}  // namespace

Override parse_override(const std::string& arg) {
    const auto eq = arg.find('=');
    if (eq == std::string::npos || eq == 0)
        throw SceneError("--set " + arg + ": expected section.key=value");
    Override o{arg.substr(0, eq), arg.substr(eq + 1)};
    const auto dot = o.key.find('.');
    if (dot == std::string::npos || dot == 0 || dot + 1 == o.key.size() || o.key.find('.', dot + 1) != std::string::npos)
        throw SceneError("--set " + arg + ": expected section.key=value with one dot in the key");
    return o;
}

const std::vector<SceneKindInfo>& scene_kinds() {
    static const std::vector<SceneKindInfo> kinds{
        {"bending_cylinder", 3, "cylinder",
         {{"radius", 0.32, true, "cylinder radius, m"},
          {"length", 3.24, true, "cylinder length along z, m"},
          {"velocity", 1.88, false, "initial velocity of the whole body in +x, m/s"},
          {"fixed_layers", 1, true, "particle layers at the base held fixed from t = 0", true}}},
        {"rubber_ring", 2, "ring",
         {{"outer_radius", 0.04, true, "m"},
          {"inner_radius", 0.03, true, "m"},
          {"velocity", 0.59, true, "speed towards the wall (-x), m/s"},
          {"gap", 0.001, true, "initial distance from the ring to the wall, m"}}},
        {"punch", 2, "punch",
         {{"width", 0.03, true, "block width (x) of the quarter domain, m"},
          {"height", 0.01, true, "block height (y) of the quarter domain, m"},
          {"half_width", 0.005, true, "half-width of the rigid punch, m"},
          {"corner_radius", 0.0005, true, "radius of the punch's rounded corners, m"},
          {"speed", 1.0, true, "punch speed (downwards), m/s"},
          {"stroke", 0.005, true, "punch travel, m"},
          {"symmetry_planes", 2, false, "2: the quarter with symmetry planes x = 0 and y = 0; 1: the half x >= -width "
                                        "(plane y = 0 only); 0: the whole block with a second punch from below"}}},
        {"oscillating_plate", 2, "plate",
         {{"length", 0.2, true, "free length L, m"},
          {"thickness", 0.02, true, "thickness H, m"},
          {"clamp_length", 0.04, true, "length held inside the fixed support, m"},
          {"vf", 0.01, true, "tip speed of the first mode as a fraction of c0 = sqrt(K / rho)"}}},
        {"twisting_column", 3, "column",
         {{"length", 6.0, true, "column length L along z, m"},
          {"side", 1.0, true, "side of the square cross-section (x and y), m"},
          {"omega0", 105.0, false, "angular velocity about the z axis at the top, rad/s: omega(z) = omega0 sin(pi z / 2L)"},
          {"fixed_layers", 1, true, "particle layers at the base held fixed from t = 0", true}}},
    };
    return kinds;
}

double SceneConfig::param(const std::string& key) const {
    auto it = params.find(key);
    if (it == params.end()) throw std::logic_error("scene parameter '" + key + "' was not read");
    return it->second;
}

namespace {

toml::table parse_toml(const std::string& text, const std::filesystem::path& file) {
    try {
        return toml::parse(text, file.string());
    } catch (const toml::parse_error& e) {
        const auto& b = e.source().begin;
        std::ostringstream msg;
        msg << file.string() << ":" << b.line << ":" << b.column << ": TOML syntax error: " << e.description();
        throw SceneError(msg.str());
    }
}

/// The laws' combined limits, with the file in front as every scene message has it.
void validate_settings(const Settings& s, const std::filesystem::path& file) {
    try {
        s.validate();
    } catch (const SettingError& e) {
        throw SceneError(file.string() + ": " + e.what());
    }
}

}  // namespace

SceneConfig parse_scene(const std::string& text, const std::filesystem::path& file,
                        const std::vector<Override>& overrides) {
    toml::table root = parse_toml(text, file);
    std::set<std::string> overridden;
    for (const auto& o : overrides) {
        apply_override(root, o, file);
        overridden.insert(o.key);
    }
    Reader r(root, file, overridden);
    SceneConfig c;
    c.file = file;

    std::vector<std::string> kind_names;
    for (const auto& k : scene_kinds()) kind_names.push_back(k.name);
    c.kind = r.choice("scene", "kind", std::nullopt, kind_names);
    const SceneKindInfo* kind = nullptr;
    for (const auto& k : scene_kinds())
        if (k.name == c.kind) kind = &k;
    c.name = r.text("scene", "name", file.stem().string());
    if (c.name.empty() || c.name.find('/') != std::string::npos)
        r.fail("scene.name", "expected a non-empty name without '/', got \"" + c.name + "\"");
    c.dimension = static_cast<int>(r.integer("scene", "dimension", kind->dimension, 2, 3));
    if (c.dimension != kind->dimension)
        r.fail("scene.dimension", "scene kind \"" + c.kind + "\" is " + std::to_string(kind->dimension) +
                                      "-D, got " + std::to_string(c.dimension));
    c.end_time = r.number("scene", "end_time", std::nullopt);

    r.settings(c.settings);
    c.jitter = r.number("discretization", "jitter", 0.0, false);
    if (!(c.jitter >= 0.0 && c.jitter < 0.5))
        r.fail("discretization.jitter", "expected a fraction of the spacing in [0, 0.5), got " + std::to_string(c.jitter));
    c.seed = r.integer("discretization", "seed", 1, 0, 2147483647);

    c.output_every = r.number("output", "every", c.end_time / 100.0);
    c.write_frames = r.boolean("output", "frames", true);

    for (const auto& p : kind->params)
        c.params[p.key] = p.integer ? static_cast<double>(r.integer(kind->section, p.key,
                                                                    static_cast<std::int64_t>(p.default_value),
                                                                    p.positive ? 1 : 0, 1000000))
                                    : r.number(kind->section, p.key, p.default_value, p.positive);

    r.reject_unknown();
    validate_settings(c.settings, file);
    return c;
}

Settings parse_settings(const std::string& text, const std::filesystem::path& origin) {
    toml::table root = parse_toml(text, origin);
    Reader r(root, origin, {});
    Settings s;
    r.settings(s);
    r.reject_unknown();
    validate_settings(s, origin);
    return s;
}

SceneConfig load_scene(const std::filesystem::path& file, const std::vector<Override>& overrides) {
    std::ifstream in(file, std::ios::binary);
    if (!in) {
        std::error_code ec;
        const bool exists = std::filesystem::exists(file, ec);
        throw SceneError(file.string() + ": cannot read the scene file (" +
                         (exists ? "permission denied or not a file" : "no such file") + ")");
    }
    std::ostringstream text;
    text << in.rdbuf();
    return parse_scene(text.str(), file, overrides);
}

}  // namespace ulsph
