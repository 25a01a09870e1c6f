/// The time-step bound (METHOD.md section 6.3): the highest frequency of the operator in use by
/// warm-started power iteration on finite differences of the force, and the step it allows.
#pragma once

#include "ulsph/stages.hpp"
#include "ulsph/state.hpp"

#include <array>
#include <functional>
#include <limits>
#include <vector>

namespace ulsph {

/// What the power iteration works on: the constraints (applied to every iterate), the Evaluate
/// phase (counted by the solver that owns it) and the fields that phase writes (saved and put back).
template <int D>
struct BoundProblem {
    const std::vector<Constraint<D>*>& constraints;
    std::function<void(StepContext<D>&)> evaluate;
    std::vector<Field> evaluate_writes;
};

/// The bound's state across calls: the power vector (the warm start), the last estimate and the
/// figures summary.json reports. Its buffers are kept between calls (no page faults at every update).
template <int D>
class TimeStepBound {
public:
    /// Forgets the warm start and the figures (the set-up bound starts afresh); cfl_step is
    /// cfl dx / c.
    void reset(double cfl_step);
    /// Up to `iterations` warm-started power iterations, fewer once one moves the estimate by at
    /// most `tolerance` (relative; 0: all of them); returns the estimate of omega_max^2. Leaves the
    /// state as evaluated (positions and the Evaluate phase's fields bitwise as before). With
    /// keep_vector = false the warm start is left as it was.
    double power_iteration(StepContext<D>& ctx, const BoundProblem<D>& problem, int iterations, double tolerance,
                           bool keep_vector);
    /// Bounds the highest frequency and sets the state's dt: min(CFL step, dt_safety 2/omega_max),
    /// or only reports the bound with a fixed discretization.dt (Settings::dt_control). Throws
    /// SimulationFailure when the bound falls below dt_min_factor of the CFL step.
    void control(StepContext<D>& ctx, const BoundProblem<D>& problem, int iterations, double tolerance);

    double cfl_step() const { return dt_cfl_; }
    double stable_step() const { return dt_stable_; }
    double stable_step_min() const { return dt_stable_min_; }
    double factor_min() const { return dt_factor_min_; }
    const std::vector<double>& estimates() const { return estimates_; }
    std::array<std::vector<double>, D>& vector() { return power_; }
    const std::array<std::vector<double>, D>& vector() const { return power_; }

private:
    double dt_cfl_ = 0.0;
    double dt_stable_ = std::numeric_limits<double>::infinity();
    double dt_stable_min_ = std::numeric_limits<double>::infinity();
    double dt_factor_min_ = 1.0;
    std::array<std::vector<double>, D> power_;  ///< power-iteration vector, per component
    /// The iteration's unperturbed positions and forces, and its copy of the Evaluate phase's fields.
    std::array<std::vector<double>, D> x0_, f0_;
    std::vector<std::vector<double>> saved_;
    std::vector<double> estimates_;
    double lambda_ = 0.0;  ///< the last bound's estimate of omega_max^2 (0 before any)
};

}  // namespace ulsph
