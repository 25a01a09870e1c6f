/// The solver: a body, the settings, the pipeline assembled for them, and a thin step loop.
/// This is the embedding API: build a Body, construct a Solver, call step().
#pragma once

#include "ulsph/contact.hpp"
#include "ulsph/pipeline.hpp"
#include "ulsph/stages.hpp"

#include <array>
#include <functional>
#include <memory>
#include <vector>

namespace ulsph {

/// The initial state of a body, as a host gives it. Indices in fixed/symmetry refer to this
/// order; the solver reorders particles internally and maps them back for output.
template <int D>
struct Body {
    std::vector<Vec<D>> position;  ///< X, initial positions
    std::vector<Vec<D>> velocity;  ///< v at t = 0 (empty: at rest)
    std::vector<double> volume;    ///< V^0
    std::vector<Index> fixed;      ///< particles held at X with zero velocity
    struct Symmetry {
        std::vector<Index> particles;
        Vec<D> normal;
    };
    std::vector<Symmetry> symmetry;  ///< particles whose normal velocity component is zero
    std::vector<RigidShape<D>> shapes;  ///< rigid frictionless tools and walls (unilateral contact)

    Index size() const { return static_cast<Index>(position.size()); }
    /// Throws std::invalid_argument on inconsistent sizes, bad indices or non-finite values.
    void validate() const;
};

/// Energies of the current step, with velocities synchronised to the integer time level.
struct Energies {
    double kinetic = 0.0;
    double strain = 0.0;
    double total() const { return kinetic + strain; }
};

template <int D>
class Solver {
public:
    Solver(const Body<D>& body, const Settings& settings, int threads = 0);
    ~Solver();

    /// One leap-frog step: evaluate() if not yet done, then time integration.
    void step();
    /// Positions to forces at the current time (reference update first when due). Idempotent
    /// within a step; diagnostics need it.
    void evaluate();

    double time() const { return state_.time; }
    double dt() const { return state_.dt; }
    std::int64_t steps() const { return state_.step; }
    Index size() const { return state_.n; }
    int threads() const { return pool_->threads(); }
    const Settings& settings() const { return settings_; }
    const State<D>& state() const { return state_; }
    /// Write access for hosts that set positions or velocities between steps; the next
    /// diagnostics call re-evaluates.
    State<D>& mutable_state() {
        evaluated_ = false;
        return state_;
    }
    const Pipeline<D>& pipeline() const { return pipeline_; }

    /// Internal index of the body's particle k.
    Index internal(Index body_index) const { return internal_of_original_[static_cast<std::size_t>(body_index)]; }

    // Per-particle values, by internal index, valid after evaluate().
    Vec<D> position(Index i) const { return state_.particles.vec(Field::Position).get(i); }
    Vec<D> initial_position(Index i) const { return state_.particles.vec(Field::InitialPosition).get(i); }
    Mat<D> deformation_gradient(Index i) const { return state_.particles.mat(Field::DefGrad).get(i); }
    /// v at the current integer time level: v^{n-1/2} + dt/2 F/m, constraints applied.
    std::vector<Vec<D>> synchronized_velocity() const;
    /// Full 3x3 Cauchy stress (plane strain adds sigma_33).
    Eigen::Matrix3d cauchy_stress(Index i) const;
    Energies energies() const;
    /// Zero-energy-mode indicator per particle (internal order), over the initial neighbours:
    /// e_i = sum_j W_ij |x_j - x_i - F_i (X_j - X_i)| / sum_j W_ij |X_j - X_i|.
    std::vector<double> mode_indicator() const;
    /// Makes the current configuration the reference now (updated Lagrangian only).
    void update_reference();

    // Reference updates and the time step (METHOD.md sections 5 and 6.3).
    /// Reference updates done so far.
    std::int64_t reference_updates() const { return updates_; }
    /// Sum over the updates so far of the change of total energy (synchronised velocities) that
    /// replacing the reference causes at fixed positions and velocities: E(new) - E(old).
    double update_energy() const { return update_energy_; }
    /// max_i |f_i - I| (Frobenius) after the last evaluation, when formulation.update_strain is set.
    double max_incremental_strain() const { return max_incremental_strain_; }
    /// The CFL step cfl dx / c, and the leap-frog limit 2 / omega_max of the operator in use at
    /// the last bound (infinity before any, or with dt_control = cfl).
    double cfl_time_step() const { return dt_cfl_; }
    double stable_time_step() const { return dt_stable_; }
    /// Smallest dt / (CFL step) taken so far, and the smallest leap-frog limit seen.
    double dt_factor_min() const { return dt_factor_min_; }
    double stable_time_step_min() const { return dt_stable_min_; }
    /// Largest eigenvalue omega^2 of M^-1 K, K the stiffness of the operator in use at the
    /// evaluated state, by `iterations` power iterations on finite differences of the force
    /// (warm started from the previous call). Leaves the state as evaluated.
    double max_eigenvalue(int iterations);

    std::size_t bytes() const;
    /// The contact stage, or nullptr for a scene without rigid shapes.
    const Contact<D>* contact() const { return contact_; }
    ThreadPool& pool() { return *pool_; }

private:
    void build_pipeline(const Body<D>& body);

    Settings settings_;
    Material material_;
    std::unique_ptr<ThreadPool> pool_;
    State<D> state_;
    Pipeline<D> pipeline_;
    std::vector<Constraint<D>*> constraints_;
    Contact<D>* contact_ = nullptr;
    std::vector<Index> internal_of_original_;
    std::unique_ptr<NeighbourList> initial_neighbours_;  ///< updated Lagrangian: for mode_indicator
    /// Bounds the highest frequency and sets dt (METHOD.md 6.3); see Settings::dt_control.
    void control_time_step(int iterations);
    void measure_incremental_strain();

    std::int64_t last_update_step_ = 0;
    bool evaluated_ = false;
    std::int64_t updates_ = 0;
    double update_energy_ = 0.0;
    bool strain_due_ = false;
    double max_incremental_strain_ = 0.0;
    double dt_cfl_ = 0.0;
    double dt_stable_ = 0.0;
    double dt_stable_min_ = 0.0;
    double dt_factor_min_ = 1.0;
    std::array<std::vector<double>, D> power_;  ///< power-iteration vector, per component
};

}  // namespace ulsph
