#include "ulsph/settings.hpp"

#include <cmath>
#include <stdexcept>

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

void Settings::validate() const {
    auto positive = [](double v, const char* what) {
        if (!(v > 0.0) || !std::isfinite(v)) throw std::invalid_argument(std::string(what) + " must be positive and finite");
    };
    positive(spacing, "discretization.spacing");
    positive(h_over_dx, "discretization.h_over_dx");
    positive(cfl, "discretization.cfl");
    if (dt) positive(*dt, "discretization.dt");
    positive(material.density, "material.density");
    positive(material.shear_modulus, "material.shear_modulus");
    positive(material.bulk_modulus, "material.bulk_modulus");
    if (material.model == MaterialModel::CompressibleNeoHookean &&
        !(material.bulk_modulus - 2.0 * material.shear_modulus / 3.0 > 0.0))
        throw std::invalid_argument("material.bulk_modulus must exceed 2/3 material.shear_modulus for the compressible law");
    if (update_every < 1) throw std::invalid_argument("formulation.update_every must be at least 1");
    if (!(eta >= 0.0) || !std::isfinite(eta)) throw std::invalid_argument("formulation.eta must be non-negative");
    positive(h_scale, "formulation.h_scale");
    if (!(update_strain >= 0.0) || !std::isfinite(update_strain))
        throw std::invalid_argument("formulation.update_strain must be non-negative (0 = off)");
    if (!(dt_safety > 0.0 && dt_safety <= 1.0))
        throw std::invalid_argument("discretization.dt_safety must be in (0, 1]");
    if (!(dt_min_factor >= 0.0 && dt_min_factor < 1.0))
        throw std::invalid_argument("discretization.dt_min_factor must be in [0, 1)");
    if (power_iterations < 1) throw std::invalid_argument("discretization.power_iterations must be at least 1");
}

}  // namespace ulsph
