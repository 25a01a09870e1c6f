#include "ulsph/settings.hpp"

#include <algorithm>
#include <cmath>
#include <functional>
#include <set>
#include <sstream>
#include <stdexcept>
#include <type_traits>

namespace ulsph {

Formulation formulation_from_name(const std::string& name) {
    if (name == "total") return Formulation::Total;
    if (name == "updated") return Formulation::Updated;
    if (name == "stabilized") return Formulation::Stabilized;
    throw std::invalid_argument("unknown formulation '" + name + "'");
}
const char* formulation_name(Formulation f) {
    switch (f) {
    case Formulation::Total: return "total";
    case Formulation::Updated: return "updated";
    case Formulation::Stabilized: return "stabilized";
    }
    return "?";
}

HessianForm hessian_from_name(const std::string& name) {
    if (name == "paper") return HessianForm::Paper;
    if (name == "quadratic") return HessianForm::Quadratic;
    throw std::invalid_argument("unknown Hessian form '" + name + "'");
}
const char* hessian_name(HessianForm h) { return h == HessianForm::Paper ? "paper" : "quadratic"; }

ReferenceKind reference_from_name(const std::string& name) {
    if (name == "current") return ReferenceKind::Current;
    if (name == "filtered") return ReferenceKind::Filtered;
    throw std::invalid_argument("unknown reference kind '" + name + "'");
}
const char* reference_name(ReferenceKind r) { return r == ReferenceKind::Current ? "current" : "filtered"; }

TimeStepControl time_step_control_from_name(const std::string& name) {
    if (name == "cfl") return TimeStepControl::Cfl;
    if (name == "operator") return TimeStepControl::Operator;
    throw std::invalid_argument("unknown time step control '" + name + "'");
}
const char* time_step_control_name(TimeStepControl c) { return c == TimeStepControl::Cfl ? "cfl" : "operator"; }

PairLoops pair_loops_from_name(const std::string& name) {
    if (name == "auto") return PairLoops::Auto;
    if (name == "stencil") return PairLoops::Stencil;
    if (name == "csr") return PairLoops::Csr;
    throw std::invalid_argument("unknown pair loops '" + name + "'");
}
const char* pair_loops_name(PairLoops p) {
    switch (p) {
    case PairLoops::Auto: return "auto";
    case PairLoops::Stencil: return "stencil";
    case PairLoops::Csr: return "csr";
    }
    return "?";
}

std::string stencil_unavailable(const Settings& s) {
    std::ostringstream why;
    switch (s.formulation) {
    case Formulation::Total: return "";
    case Formulation::Updated:
        return "formulation.kind = \"updated\" moves its reference off the lattice at every reference update";
    case Formulation::Stabilized:
        if (s.hessian == HessianForm::Quadratic)
            return "formulation.hessian = \"quadratic\" has no stencil form (its weights are a least squares per particle)";
        if (s.reference == ReferenceKind::Filtered)
            return "formulation.reference = \"filtered\" has no stencil form";
        if (s.hourglass > 0.0)
            return "formulation.hourglass > 0 on the stabilized operator has no stencil form yet (its plain corrected "
                   "gradient needs the pair weights)";
        if (s.update_every > 0) {
            why << "formulation.update_every = " << s.update_every << " moves the reference off the lattice every "
                << s.update_every << " steps (the stencil runs the stabilized operator without updates, "
                   "formulation.update_every = 0)";
            return why.str();
        }
        if (s.update_strain > 0.0) {
            why << "formulation.update_strain = " << s.update_strain
                << " moves the reference off the lattice when the incremental strain passes it (0 turns it off)";
            return why.str();
        }
        return "";
    }
    return "unknown formulation";
}

MaterialModel material_from_name(const std::string& name) {
    if (name == "neo_hookean") return MaterialModel::NeoHookean;
    if (name == "compressible_neo_hookean") return MaterialModel::CompressibleNeoHookean;
    throw std::invalid_argument("unknown material model '" + name + "'");
}
const char* material_name(MaterialModel m) {
    return m == MaterialModel::NeoHookean ? "neo_hookean" : "compressible_neo_hookean";
}

double MaterialSettings::wave_speed() const {
    return std::sqrt((bulk_modulus + 4.0 * shear_modulus / 3.0) / density);
}

double Settings::time_step() const { return dt ? *dt : cfl * spacing / material.wave_speed(); }

std::string describe_value(const SettingValue& value) {
    std::ostringstream s;
    if (const auto* b = std::get_if<bool>(&value)) s << "the boolean " << (*b ? "true" : "false");
    else if (const auto* i = std::get_if<std::int64_t>(&value)) s << "the integer " << *i;
    else if (const auto* d = std::get_if<double>(&value)) s << "the number " << *d;
    else s << "the string \"" << std::get<std::string>(value) << "\"";
    return s.str();
}

SettingError::SettingError(const std::string& key, const std::string& problem)
    : std::invalid_argument("key '" + key + "': " + problem), key_(key), problem_(problem) {}

namespace {

/// One key: its checks and storage, and its current value (none for an unset optional key).
struct Entry {
    SettingInfo info;
    std::function<void(Settings&, const SettingValue&)> set;
    std::function<std::optional<SettingValue>(const Settings&)> get;
};

[[noreturn]] void wrong(const SettingInfo& info, const SettingValue& v) {
    throw SettingError(info.key, "expected " + info.expected + ", got " + describe_value(v));
}

/// A number (a TOML integer counts) that must satisfy `ok`, which `expected` describes.
template <class Field>
Entry number(const char* key, const char* expected, bool (*ok)(double), Field field, bool required = false) {
    SettingInfo info{key, expected, required};
    auto set = [info, ok, field](Settings& s, const SettingValue& v) {
        double x = 0.0;
        if (const auto* d = std::get_if<double>(&v)) x = *d;
        else if (const auto* i = std::get_if<std::int64_t>(&v)) x = static_cast<double>(*i);
        else wrong(info, v);
        if (!std::isfinite(x) || !ok(x)) wrong(info, v);
        field(s) = x;
    };
    auto get = [field](const Settings& s) -> std::optional<SettingValue> {
        const auto& x = field(const_cast<Settings&>(s));
        if constexpr (std::is_same_v<std::decay_t<decltype(x)>, std::optional<double>>) {
            if (!x) return std::nullopt;
            return SettingValue(*x);
        } else {
            return SettingValue(x);
        }
    };
    return {info, set, get};
}

template <class Field>
Entry integer(const char* key, std::int64_t lo, std::int64_t hi, Field field, const char* meaning_of_lo = nullptr) {
    SettingInfo info{key,
                     "an integer from " + std::to_string(lo) + (meaning_of_lo ? std::string(" (") + meaning_of_lo + ")" : "") +
                         " to " + std::to_string(hi),
                     false};
    auto set = [info, lo, hi, field](Settings& s, const SettingValue& v) {
        const auto* i = std::get_if<std::int64_t>(&v);
        if (!i || *i < lo || *i > hi) wrong(info, v);
        field(s) = static_cast<int>(*i);
    };
    auto get = [field](const Settings& s) -> std::optional<SettingValue> {
        return SettingValue(std::int64_t{field(const_cast<Settings&>(s))});
    };
    return {info, set, get};
}

/// A boolean (TOML true or false).
template <class Field>
Entry flag(const char* key, Field field) {
    SettingInfo info{key, "true or false", false};
    auto set = [info, field](Settings& s, const SettingValue& v) {
        const auto* b = std::get_if<bool>(&v);
        if (!b) wrong(info, v);
        field(s) = *b;
    };
    auto get = [field](const Settings& s) -> std::optional<SettingValue> { return SettingValue(field(const_cast<Settings&>(s))); };
    return {info, set, get};
}

/// One of the named values of an enum, through its from_name and name functions.
template <class Enum, class Field>
Entry choice(const char* key, std::vector<std::string> names, Enum (*from_name)(const std::string&),
             const char* (*name)(Enum), Field field) {
    std::string list;
    for (const auto& n : names) list += (list.empty() ? "\"" : ", \"") + n + "\"";
    SettingInfo info{key, "one of " + list, false};
    auto set = [info, names, from_name, field](Settings& s, const SettingValue& v) {
        const auto* str = std::get_if<std::string>(&v);
        if (!str || std::find(names.begin(), names.end(), *str) == names.end()) wrong(info, v);
        field(s) = from_name(*str);
    };
    auto get = [name, field](const Settings& s) -> std::optional<SettingValue> {
        return SettingValue(std::string(name(field(const_cast<Settings&>(s)))));
    };
    return {info, set, get};
}

bool positive(double x) { return x > 0.0; }
bool non_negative(double x) { return x >= 0.0; }
bool up_to_one(double x) { return x > 0.0 && x <= 1.0; }
bool below_one(double x) { return x >= 0.0 && x < 1.0; }
// Above 3 the hourglass force moves TL's long waves by more than 1% (METHOD_STUDY.md, section 8).
bool up_to_three(double x) { return x >= 0.0 && x <= 3.0; }

const char* kernel_name_of(kernels::KernelKind k) { return kernels::kernel_name(k); }
kernels::KernelKind kernel_of(const std::string& n) { return kernels::kernel_from_name(n); }

const std::vector<Entry>& entries() {
    // The scene files' [discretization], [material] and [formulation] keys (docs/scenes.md).
    static const std::vector<Entry> table{
        number("discretization.spacing", "a positive number", positive, [](Settings& s) -> double& { return s.spacing; }, true),
        choice("discretization.kernel", {"cubic_spline", "wendland_c2"}, kernel_of, kernel_name_of,
               [](Settings& s) -> kernels::KernelKind& { return s.kernel; }),
        number("discretization.h_over_dx", "a positive number", positive, [](Settings& s) -> double& { return s.h_over_dx; }),
        number("discretization.cfl", "a Courant number in (0, 1]", up_to_one, [](Settings& s) -> double& { return s.cfl; }),
        number("discretization.dt", "a positive number", positive,
               [](Settings& s) -> std::optional<double>& { return s.dt; }),
        choice("discretization.dt_control", {"operator", "cfl"}, time_step_control_from_name, time_step_control_name,
               [](Settings& s) -> TimeStepControl& { return s.dt_control; }),
        choice("discretization.pair_loops", {"auto", "stencil", "csr"}, pair_loops_from_name, pair_loops_name,
               [](Settings& s) -> PairLoops& { return s.pair_loops; }),
        number("discretization.dt_safety", "a fraction of the stability limit in (0, 1]", up_to_one,
               [](Settings& s) -> double& { return s.dt_safety; }),
        number("discretization.dt_min_factor", "a fraction of the CFL step in [0, 1)", below_one,
               [](Settings& s) -> double& { return s.dt_min_factor; }),
        integer("discretization.power_iterations", 1, 1000, [](Settings& s) -> int& { return s.power_iterations; }),
        number("discretization.power_tolerance", "a fraction in [0, 1)", below_one,
               [](Settings& s) -> double& { return s.power_tolerance; }),
        choice("material.model", {"neo_hookean", "compressible_neo_hookean"}, material_from_name, material_name,
               [](Settings& s) -> MaterialModel& { return s.material.model; }),
        number("material.density", "a positive number", positive, [](Settings& s) -> double& { return s.material.density; }),
        number("material.shear_modulus", "a positive number", positive,
               [](Settings& s) -> double& { return s.material.shear_modulus; }, true),
        number("material.bulk_modulus", "a positive number", positive,
               [](Settings& s) -> double& { return s.material.bulk_modulus; }, true),
        choice("formulation.kind", {"total", "updated", "stabilized"}, formulation_from_name, formulation_name,
               [](Settings& s) -> Formulation& { return s.formulation; }),
        integer("formulation.update_every", 0, 1000000, [](Settings& s) -> int& { return s.update_every; }, "never"),
        number("formulation.eta", "a non-negative number", non_negative, [](Settings& s) -> double& { return s.eta; }),
        number("formulation.hourglass", "a number in [0, 3] (the hourglass force's alpha, in units of the shear "
               "modulus; 0 = off)", up_to_three, [](Settings& s) -> double& { return s.hourglass; }),
        number("formulation.h_scale", "a positive number", positive, [](Settings& s) -> double& { return s.h_scale; }),
        number("formulation.update_strain", "a non-negative strain (0 = off)", non_negative,
               [](Settings& s) -> double& { return s.update_strain; }),
        choice("formulation.hessian", {"paper", "quadratic"}, hessian_from_name, hessian_name,
               [](Settings& s) -> HessianForm& { return s.hessian; }),
        choice("formulation.reference", {"current", "filtered"}, reference_from_name, reference_name,
               [](Settings& s) -> ReferenceKind& { return s.reference; }),
        flag("formulation.update_energy", [](Settings& s) -> bool& { return s.update_energy; }),
    };
    return table;
}

const Entry& entry(const std::string& key) {
    const auto dot = key.find('.');
    if (dot == std::string::npos) throw SettingError(key, "expected section.key, e.g. \"formulation.kind\"");
    const std::string section = key.substr(0, dot);
    std::set<std::string> sections, known;
    for (const auto& e : entries()) {
        if (e.info.key == key) return e;
        const std::string s = e.info.key.substr(0, e.info.key.find('.'));
        sections.insert(s);
        if (s == section) known.insert(e.info.key.substr(dot + 1));
    }
    std::string list;
    if (known.empty()) {
        for (const auto& s : sections) list += (list.empty() ? "[" : ", [") + s + "]";
        throw SettingError(section, "unknown section (expected one of " + list + ")");
    }
    for (const auto& k : known) list += (list.empty() ? "" : ", ") + k;
    throw SettingError(key, "unknown key (known keys in [" + section + "]: " + list + ")");
}

}  // namespace

const std::vector<SettingInfo>& setting_keys() {
    static const std::vector<SettingInfo> keys = [] {
        std::vector<SettingInfo> k;
        for (const auto& e : entries()) k.push_back(e.info);
        return k;
    }();
    return keys;
}

void Settings::set(const std::string& key, const SettingValue& value) { entry(key).set(*this, value); }

void Settings::validate() const {
    // The same checks as set(), on the values as they are now (a host may assign the fields).
    for (const auto& e : entries()) {
        Settings probe = *this;
        if (const auto v = e.get(*this)) e.set(probe, *v);
    }
    if (hourglass > 0.0 && !(formulation == Formulation::Total ||
                             (formulation == Formulation::Stabilized && update_every == 0 && update_strain == 0.0)))
        throw SettingError("formulation.hourglass", "the hourglass force needs a fixed reference: formulation.kind = "
                                                    "\"total\", or \"stabilized\" with formulation.update_every = 0 "
                                                    "(and no update_strain); got " + describe_value(hourglass) +
                                                    " with formulation.kind = \"" + formulation_name(formulation) + "\"");
    if (material.model == MaterialModel::CompressibleNeoHookean &&
        !(material.bulk_modulus - 2.0 * material.shear_modulus / 3.0 > 0.0))
        throw SettingError("material.bulk_modulus", "expected more than 2/3 of material.shear_modulus for the "
                                                    "compressible law, got " + describe_value(material.bulk_modulus));
}

}  // namespace ulsph
