/// Run settings shared by the engine and the scene loader: formulation, discretization, material.
#pragma once

#include "ulsph/kernels/smoothing.hpp"

#include <cstdint>
#include <optional>
#include <stdexcept>
#include <string>
#include <variant>
#include <vector>

namespace ulsph {

enum class Formulation { Total, Updated, Stabilized };
Formulation formulation_from_name(const std::string& name);
const char* formulation_name(Formulation f);

/// The Hessian-difference form of the stabilized gradient (METHOD.md section 6 and 6.2).
enum class HessianForm { Paper, Quadratic };
HessianForm hessian_from_name(const std::string& name);
const char* hessian_name(HessianForm h);

/// How the time step is chosen: the CFL formula alone, or also bounded by the highest
/// frequency of the operator in use (power iteration at set-up and at every reference update).
enum class TimeStepControl { Cfl, Operator };
TimeStepControl time_step_control_from_name(const std::string& name);
const char* time_step_control_name(TimeStepControl c);

/// The per-step pair loops of the total Lagrangian form (METHOD.md section 4): stencils over the
/// offsets of a lattice (a body on a lattice with equal volumes; ARCHITECTURE.md, "Lattice
/// stencils"), or the CSR neighbour lists that serve every body. Auto takes the stencil where it
/// applies.
enum class PairLoops { Auto, Stencil, Csr };
PairLoops pair_loops_from_name(const std::string& name);
const char* pair_loops_name(PairLoops p);

/// What a reference update takes as the new reference positions: the current ones (METHOD.md
/// section 5), or their linear-MLS filter on the old reference, with F^r rebased (METHOD_STUDY.md).
enum class ReferenceKind { Current, Filtered };
ReferenceKind reference_from_name(const std::string& name);
const char* reference_name(ReferenceKind r);

enum class MaterialModel { NeoHookean, CompressibleNeoHookean };
MaterialModel material_from_name(const std::string& name);
const char* material_name(MaterialModel m);

/// A value for a setting, as a scene file's TOML value or a host's code gives it.
using SettingValue = std::variant<bool, std::int64_t, double, std::string>;
/// How messages name a value: "the number 0.5", "the integer 3", "the string \"x\"", "the boolean true".
std::string describe_value(const SettingValue& value);

/// A setting that is unknown, missing or wrong. what() is "key 'section.key': problem", which a
/// scene file's message follows with its file name in front.
class SettingError : public std::invalid_argument {
public:
    SettingError(const std::string& key, const std::string& problem);
    const std::string& key() const noexcept { return key_; }
    /// What is wrong and what was expected, without the key.
    const std::string& problem() const noexcept { return problem_; }

private:
    std::string key_, problem_;
};

/// A key of Settings as the scene files' [discretization], [material] and [formulation] sections name it.
struct SettingInfo {
    std::string key;       ///< "section.key"
    std::string expected;  ///< what a value must be, e.g. "a positive number"
    bool required;         ///< a scene file must give it (the spacing and the two moduli)
};
/// Every key Settings::set accepts, in the scene files' order.
const std::vector<SettingInfo>& setting_keys();

struct MaterialSettings {
    MaterialModel model = MaterialModel::NeoHookean;
    double density = 1000.0;         ///< rho0, kg/m^3
    double shear_modulus = 0.3571e6; ///< mu, Pa
    double bulk_modulus = 1.67e6;    ///< kappa, Pa
    /// Dilatational wave speed sqrt((kappa + 4 mu / 3) / rho0), used by the CFL step.
    double wave_speed() const;
};

struct Settings {
    Formulation formulation = Formulation::Total;
    kernels::KernelKind kernel = kernels::KernelKind::CubicSpline;
    double spacing = 0.0;       ///< initial particle spacing dx
    double h_over_dx = 1.3;     ///< smoothing length h = h_over_dx * dx; support 2h
    double cfl = 0.3;           ///< dt = cfl * dx / c unless dt is given
    std::optional<double> dt;   ///< fixed time step
    int update_every = 3;       ///< updated Lagrangian: steps between reference updates (0: never, e.g. the stabilized operator on the initial reference)
    /// Updated Lagrangian: also update when max_i |f_i - I| (Frobenius) exceeds this; 0 = off.
    double update_strain = 0.0;
    HessianForm hessian = HessianForm::Paper;  ///< stabilized: the Hessian-difference form
    ReferenceKind reference = ReferenceKind::Current;  ///< updated Lagrangian: the new reference
    /// Updated Lagrangian: measure the energy each reference update causes (Solver::update_energy),
    /// at the cost of one more Evaluate phase per update (with the old reference). A diagnostic
    /// for method studies; off by default.
    bool update_energy = false;
    /// Operator: dt <= dt_safety * 2 / omega_max of the operator in use (METHOD.md 6.3).
    TimeStepControl dt_control = TimeStepControl::Operator;
    PairLoops pair_loops = PairLoops::Auto;  ///< discretization.pair_loops
    double dt_safety = 0.5;     ///< fraction of the leap-frog limit 2 / omega_max
    /// The run stops when the operator's bound asks for dt below this fraction of the CFL step:
    /// the reference has degenerated somewhere (its highest mode is named), and the run would
    /// otherwise crawl on for hours.
    double dt_min_factor = 0.05;
    int power_iterations = 3;   ///< at most, per reference update (warm started; 30 at set-up)
    /// A reference update's power iteration stops after the first iteration that moves the estimate
    /// of omega_max^2 by at most this fraction (the first iteration against the previous update's
    /// estimate); 0: always power_iterations (METHOD.md 6.3).
    double power_tolerance = 0.01;
    double eta = 1.5;           ///< stabilization strength
    double hourglass = 0.0;     ///< Ganzenmüller's hourglass control, alpha in units of mu (0 = off; TL and the stabilized operator without updates)
    double h_scale = 1.0;       ///< stabilization vector h = h_scale * dx * (1, ..., 1)
    MaterialSettings material;

    double smoothing_length() const { return h_over_dx * spacing; }
    /// The stabilization vector h = h_scale dx (1, ..., 1) (METHOD.md section 6).
    double stabilization_component() const { return h_scale * spacing; }
    double support_radius() const { return 2.0 * smoothing_length(); }
    /// The time step the solver takes: the fixed dt, or the CFL step.
    double time_step() const;
    /// Sets "section.key" (the scene files' names, e.g. "formulation.kind") with the scene files'
    /// checks; throws SettingError with their message for an unknown key or a wrong value.
    void set(const std::string& key, const SettingValue& value);
    void set(const std::string& key, double value) { set(key, SettingValue(value)); }
    void set(const std::string& key, int value) { set(key, SettingValue(std::int64_t{value})); }
    void set(const std::string& key, std::int64_t value) { set(key, SettingValue(value)); }
    void set(const std::string& key, bool value) { set(key, SettingValue(value)); }
    void set(const std::string& key, const char* value) { set(key, SettingValue(std::string(value))); }
    void set(const std::string& key, const std::string& value) { set(key, SettingValue(value)); }
    /// Checks every setting as set() and a scene file do, and the laws' combined limits; throws
    /// SettingError naming the first wrong key.
    void validate() const;
};

/// Why the lattice stencil loops (discretization.pair_loops) do not apply to the formulation, or
/// an empty string where they do: total Lagrangian, and the stabilized operator with the paper's
/// Hessian difference without reference updates (formulation.update_every = 0, update_strain = 0),
/// whose reference never moves off the lattice.
std::string stencil_unavailable(const Settings& s);
inline bool stencil_formulation(const Settings& s) { return stencil_unavailable(s).empty(); }

}  // namespace ulsph
