/// Run settings shared by the engine and the scene loader: formulation, discretization, material.
#pragma once

#include "ulsph/kernels/smoothing.hpp"

#include <optional>
#include <string>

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

/// What a reference update takes as the new reference positions: the current ones (METHOD.md
/// section 5), or their linear-MLS filter on the old reference, with F^r rebased (METHOD_STUDY.md).
enum class ReferenceKind { Current, Filtered };
ReferenceKind reference_from_name(const std::string& name);
const char* reference_name(ReferenceKind r);

enum class MaterialModel { NeoHookean, CompressibleNeoHookean };
MaterialModel material_from_name(const std::string& name);
const char* material_name(MaterialModel m);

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
    int update_every = 3;       ///< updated Lagrangian: steps between reference updates
    /// Updated Lagrangian: also update when max_i |f_i - I| (Frobenius) exceeds this; 0 = off.
    double update_strain = 0.0;
    HessianForm hessian = HessianForm::Paper;  ///< stabilized: the Hessian-difference form
    ReferenceKind reference = ReferenceKind::Current;  ///< updated Lagrangian: the new reference
    /// Operator: dt <= dt_safety * 2 / omega_max of the operator in use (METHOD.md 6.3).
    TimeStepControl dt_control = TimeStepControl::Operator;
    double dt_safety = 0.5;     ///< fraction of the leap-frog limit 2 / omega_max
    /// The run stops when the operator's bound asks for dt below this fraction of the CFL step:
    /// the reference has degenerated somewhere (its highest mode is named), and the run would
    /// otherwise crawl on for hours.
    double dt_min_factor = 0.05;
    int power_iterations = 3;   ///< per reference update (warm started; 30 at set-up)
    double eta = 1.5;           ///< stabilization strength
    double h_scale = 1.0;       ///< stabilization vector h = h_scale * dx * (1, ..., 1)
    MaterialSettings material;

    double smoothing_length() const { return h_over_dx * spacing; }
    /// The stabilization vector h = h_scale dx (1, ..., 1) (METHOD.md section 6).
    double stabilization_component() const { return h_scale * spacing; }
    double support_radius() const { return 2.0 * smoothing_length(); }
    /// The time step the solver takes: the fixed dt, or the CFL step.
    double time_step() const;
    /// Throws std::invalid_argument naming the offending setting.
    void validate() const;
};

}  // namespace ulsph
