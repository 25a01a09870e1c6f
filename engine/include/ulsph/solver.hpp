/// The solver: a body, the settings, the pipeline assembled for them, and a thin step loop.
/// This is the embedding API (docs/embedding.md): a Body from the host's arrays, Settings set in
/// code, a Solver advanced by steps or to a time, bulk reads and external forces in the host's order.
#pragma once

#include "ulsph/body.hpp"
#include "ulsph/contact.hpp"
#include "ulsph/pipeline.hpp"
#include "ulsph/stages.hpp"
#include "ulsph/time_step.hpp"

#include <array>
#include <functional>
#include <memory>
#include <span>
#include <string>
#include <vector>

namespace ulsph {

/// One process's part of a body distributed over several (comm::DistributedSolver makes them):
/// the part's body holds this process's own particles and its ghosts, already in the engine's
/// particle order (ascending order_key), its own ones the ranges `owned`.
template <int D>
class Solver;

template <int D>
struct BodyPart {
    std::vector<IndexRange> owned;    ///< the own particles (ascending, disjoint ranges)
    std::vector<Index> body_index;    ///< each particle's index in the whole body (as the host gave it)
    std::vector<OrderKey> order_key;  ///< each particle's place in the engine's order of the whole body
    /// The processes (their reductions and the halo exchanges the pipeline places, pipeline.hpp).
    Distribution* distribution = nullptr;
};

template <int D>
class Solver {
public:
    static constexpr int dimension = D;
    /// Runs on a pool of `threads` threads (the caller's among them; 1: no other thread is ever
    /// started; 0: every hardware thread). Throws SettingError for a wrong setting,
    /// std::invalid_argument for an inconsistent body, SimulationFailure when the set-up fails.
    Solver(const Body<D>& body, const Settings& settings, int threads = 0);
    /// Runs every loop through the host's executor (which must outlive the solver); starts no threads.
    Solver(const Body<D>& body, const Settings& settings, Executor& executor);
    /// One process's part of a distributed body (BodyPart): every stage computes the process's
    /// own particles only and every reduction is combined over the processes in the one-process
    /// order, so a part's particles get the bits one process would give them. The part's body
    /// and indices are taken (their per-particle arrays freed once loaded, before the set-up
    /// allocates its lists: a rank's peak memory is its solver's).
    Solver(Body<D> part_body, const Settings& settings, int threads, BodyPart<D> part);
    ~Solver();

    // Driving the run. Each returns with the state evaluated at the new time; a failure (J <= 0,
    // a NaN, a singular moment matrix) throws SimulationFailure naming the particle in the
    // body's order, the step and the time.
    /// `steps` leap-frog steps.
    void advance(std::int64_t steps);
    /// Whole steps until time() >= t (to within 1e-9 dt, as a scene's end_time): the clock may pass
    /// t by less than a step. Fix the time step (set_time_step) to land on chosen times exactly.
    void advance_to(double t);
    /// Fixes the time step from the next step on (as discretization.dt; the operator's bound is then
    /// only reported). Throws SettingError if dt is not positive and finite.
    void set_time_step(double dt);

    // Reading and forcing, in the body's particle order.
    /// Writes q for every particle into out (n * quantity_components(q, D) values, particle by
    /// particle). Evaluates first if needed. Throws std::invalid_argument if out has another size.
    void read(Quantity q, std::span<double> out);
    /// The external force on each particle (n * D values, N), added to the internal force at every
    /// step from now on until changed; the first call adds the external_force stage and its field.
    void set_external_force(std::span<const double> forces);
    /// External force m_i g on every particle (gravity, or any uniform acceleration g).
    void set_body_acceleration(const Vec<D>& g);
    /// Holds these particles (body indices) where they are, with zero velocity, from now on. Before
    /// the first step this is the same as listing them in Body::fixed.
    void fix(std::span<const Index> particles);
    /// Adds the host's own stage at the end of a phase (Update, Evaluate or Advance: Setup has run).
    /// Its access() is checked against the fields available and the fields it writes are allocated,
    /// as for the engine's stages; it works on the internal order (State::original_id maps back).
    /// Throws std::logic_error naming the stage and the field it reads that nothing provides.
    Stage<D>& add_stage(Phase phase, std::unique_ptr<Stage<D>> stage);

    // What the run costs: the same numbers summary.json reports.
    /// Every stage, phase by phase (Setup, Update, Evaluate, Advance).
    std::vector<std::string> stage_names() const { return pipeline_.stage_names(); }
    /// The allocated fields' names.
    std::vector<std::string> field_names() const;
    /// bytes() / size().
    double bytes_per_particle() const { return static_cast<double>(bytes()) / static_cast<double>(state_.n); }

    /// One leap-frog step: evaluate() if not yet done, then time integration.
    void step();
    /// Positions to forces at the current time (reference update first when due). Idempotent
    /// within a step; diagnostics need it. A part of a distributed body with an update due throws
    /// std::logic_error: its distributed solver makes the update (begin_update ... end_update).
    void evaluate();

    double time() const { return state_.time; }
    double dt() const { return state_.dt; }
    std::int64_t steps() const { return state_.step; }
    Index size() const { return state_.n; }
    int threads() const { return pool_->threads(); }
    const Settings& settings() const { return settings_; }
    const State<D>& state() const { return state_; }
    /// Write access to the internal storage (spatially sorted order, padded SoA arrays) for tests
    /// and benchmarks; the next diagnostics call re-evaluates. Hosts use read(),
    /// set_external_force() and add_stage() instead.
    State<D>& mutable_state() {
        evaluated_ = false;
        return state_;
    }
    const Pipeline<D>& pipeline() const { return pipeline_; }

    /// Internal index of the body's particle k (one process: a part's particles are its own
    /// numbering, State::original_id names them in the whole body).
    Index internal(Index body_index) const { return internal_of_original_.at(static_cast<std::size_t>(body_index)); }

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
    /// replacing the reference causes at fixed positions and velocities: E(new) - E(old). Measured
    /// only with Settings::update_energy (0 otherwise).
    double update_energy() const { return update_energy_; }
    /// The energy the hourglass force (formulation.hourglass) has taken out of the body so far
    /// (minus its work; State::hourglass_work). 0 without it.
    /// Collective on a distributed body (an exact sum over every process's own particles).
    double hourglass_energy() const;
    /// Runs of the whole Evaluate phase so far (steps, reference updates and power iterations),
    /// and runs of its F stage alone (before each update, which reads F with the old reference).
    std::int64_t evaluations() const { return evaluations_; }
    std::int64_t gradient_evaluations() const { return gradient_evaluations_; }
    /// max_i |f_i - I| (Frobenius) after the last evaluation, when formulation.update_strain is set.
    double max_incremental_strain() const { return max_incremental_strain_; }
    /// The CFL step cfl dx / c, and the leap-frog limit 2 / omega_max of the operator in use at
    /// the last bound (infinity before any, or with dt_control = cfl).
    double cfl_time_step() const { return bound_.cfl_step(); }
    double stable_time_step() const { return bound_.stable_step(); }
    /// Smallest dt / (CFL step) taken so far, and the smallest leap-frog limit seen.
    double dt_factor_min() const { return bound_.factor_min(); }
    double stable_time_step_min() const { return bound_.stable_step_min(); }
    /// Largest eigenvalue omega^2 of M^-1 K, K the stiffness of the operator in use at the
    /// evaluated state, by `iterations` power iterations on finite differences of the force
    /// (warm started from the previous call; with keep_vector = false the solver's own warm start
    /// is left as it was). Leaves the state as evaluated.
    double max_eigenvalue(int iterations, bool keep_vector = true);
    /// The estimate of omega_max^2 after each iteration of the last max_eigenvalue() call.
    const std::vector<double>& power_estimates() const { return bound_.estimates(); }

    // A reference update in steps, as a distributed body's solver (comm::DistributedSolver) makes
    // it around its own work (the part kept or made anew): begin_update(), then
    // run_update_phase() or repart(), then end_update(). evaluate() is the same on one process.
    /// A reference update is due at this step (update_every, or the incremental strain).
    bool update_due() const;
    /// F with the old reference at the current positions (the whole Evaluate phase when the
    /// update's energy is measured).
    void begin_update();
    /// The update's bookkeeping, the Evaluate phase with the new reference and the time-step bound.
    void end_update();
    /// A distributed updated Lagrangian body's re-partition at a reference update (comm/ makes
    /// it, between begin_update() and end_update()): this process's particles become `part_body`
    /// with `part` (its own and its ghosts, in the engine order), the clock, counters, time-step
    /// state and contact impulses carry on. `fill` then sets what the body does not give for
    /// every particle of the part: InitialPosition (X), DefGrad (F with the old reference), the
    /// external force if the solver had one (set_external_force) and the power-iteration vector
    /// (left empty if there was none); the Update phase then runs on the new part. Host stages
    /// (add_stage) do not carry over: a solver that has them refuses (std::logic_error).
    void repart(const Body<D>& part_body, BodyPart<D> part,
                const std::function<void(State<D>&, std::array<std::vector<double>, D>& power)>& fill);
    /// The Update phase (a reference update after F with the old reference).
    void run_update_phase();
    /// The power-iteration vector of the time-step bound, per component, by internal index
    /// (empty before the first bound).
    const std::array<std::vector<double>, D>& power_vector() const { return bound_.vector(); }

    /// Memory the solver holds: fields, pair data and lists, the stages' buffers.
    std::size_t bytes() const;
    /// The pair loops that run (discretization.pair_loops resolved for the body): Stencil or Csr.
    PairLoops pair_loops() const { return pair_loops_; }
    /// Neighbours per particle of the reference configuration (the lists' or the lattice's).
    double mean_neighbours() const;
    /// The contact stage, or nullptr for a scene without rigid shapes.
    const Contact<D>* contact() const { return contact_; }
    Contact<D>* contact() { return contact_; }
    ThreadPool& pool() { return *pool_; }

private:
    /// `spent`: the body itself, whose per-particle arrays go once loaded (a part's).
    Solver(const Body<D>& body, const Settings& settings, std::unique_ptr<ThreadPool> pool, BodyPart<D>* part,
           Body<D>* spent = nullptr);
    /// Takes a body part's indices, own particles and distribution (`who` names the caller in
    /// the error for an inconsistent part).
    void take_part(BodyPart<D>& part, Index n, const char* who);
    static void check_part(const BodyPart<D>& part, Index n, const char* who);
    /// The external_force stage before the kick and its field (set_external_force, repart).
    void add_external_force_stage();
    /// The formulation's stages (formulation.hpp) for the body, its constraints and contact.
    void build_pipeline(const Body<D>& body);
    StepContext<D> context() { return {state_, *pool_, settings_, distribution_}; }

    // The loop (solver.cpp).
    /// The Evaluate phase, counted.
    void run_evaluate(StepContext<D>& ctx);
    void measure_incremental_strain();

    // The time-step bound (time_step.hpp), on this solver's pipeline and constraints.
    double cfl_step() const;
    BoundProblem<D> bound_problem();
    /// Bounds the highest frequency and sets dt (METHOD.md 6.3); see Settings::dt_control.
    void control_time_step(int iterations, double tolerance);
    /// The set-up time-step bound, as the constructor takes it (fresh power-iteration start).
    void initial_time_step();

    // Reference updates (updates.cpp).
    /// The Evaluate phase through its F stage (a distributed body's exchanges before it included).
    void run_gradient_alone(StepContext<D>& ctx);

    Settings settings_;
    Material material_;
    std::unique_ptr<ThreadPool> pool_;
    State<D> state_;
    Pipeline<D> pipeline_;
    std::vector<Constraint<D>*> constraints_;
    Contact<D>* contact_ = nullptr;
    bool host_stages_ = false;                     ///< add_stage or external forces were used
    std::vector<Index> internal_of_original_;
    Distribution* distribution_ = nullptr;  ///< a distributed body's processes (nullptr: one process)
    /// Where particle i goes in the host's arrays: its body index, or for a body part (given in
    /// the engine's order, its original_id naming the whole body's particles) i itself.
    Index host_slot(Index i) const { return state_.is_part() ? i : state_.original_id[static_cast<std::size_t>(i)]; }
    mutable std::unique_ptr<NeighbourList> initial_neighbours_;  ///< updated Lagrangian: for mode_indicator
    TimeStepBound<D> bound_;
    PairLoops pair_loops_ = PairLoops::Csr;

    std::int64_t last_update_step_ = 0;
    bool evaluated_ = false;
    std::int64_t updates_ = 0;
    double update_energy_ = 0.0;
    double energy_before_update_ = 0.0;  ///< begin_update()'s, with Settings::update_energy
    std::int64_t evaluations_ = 0;
    std::int64_t gradient_evaluations_ = 0;
    bool strain_due_ = false;
    double max_incremental_strain_ = 0.0;
};

/// The pipeline a Solver<D>(body, settings) assembles (its formulation's stages for the body's
/// constraints and rigid shapes), built and order-checked without running any stage: no
/// neighbours, no set-up. Its describe() lists each stage phase by phase with its declared reads
/// and writes: `ulsph describe` prints it, and ARCHITECTURE.md's stage tables are generated from
/// it (tools/architecture). Throws SettingError or std::invalid_argument as the solver would.
template <int D>
Pipeline<D> describe_pipeline(const Body<D>& body, const Settings& settings);

}  // namespace ulsph
