/// Run settings shared by the engine and the scene loader: formulation, discretization, material.
#pragma once

#include "ulsph/kernels/smoothing.hpp"

#include <optional>
#include <string>

namespace ulsph {

enum class Formulation { Total, Updated, Stabilized };
Formulation formulation_from_name(const std::string& name);
const char* formulation_name(Formulation f);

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
