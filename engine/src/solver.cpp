#include "ulsph/solver.hpp"

#include "body_state.hpp"
#include "diagnostics.hpp"
#include "formulation.hpp"

#include <cmath>
#include <stdexcept>
#include <string>
#include <utility>

namespace ulsph {

template <int D>
Solver<D>::Solver(const Body<D>& body, const Settings& settings, int threads)
    : Solver(body, settings, std::make_unique<ThreadPool>(threads), nullptr) {}

template <int D>
Solver<D>::Solver(const Body<D>& body, const Settings& settings, Executor& executor)
    : Solver(body, settings, std::make_unique<ThreadPool>(executor), nullptr) {}

template <int D>
Solver<D>::Solver(Body<D> part_body, const Settings& settings, int threads, BodyPart<D> part)
    : Solver(part_body, settings, std::make_unique<ThreadPool>(threads), &part, &part_body) {}

template <int D>
Solver<D>::Solver(const Body<D>& body, const Settings& settings, std::unique_ptr<ThreadPool> pool,
                  BodyPart<D>* part, Body<D>* spent)
    : settings_(settings),
      material_(make_material(settings.material)),
      pool_(std::move(pool)),
      pipeline_({body_fields.begin(), body_fields.end()}) {
    settings_.validate();
    body.validate();
    const Index n = body.size();
    state_.n = n;
    FieldStore<D> tmp;
    tmp.allocate(Field::Position, n);
    for (Index i = 0; i < n; ++i) tmp.vec(Field::Position).set(i, body.position[static_cast<std::size_t>(i)]);
    LatticeCells<D> cells;
    pair_loops_ = resolve_pair_loops<D>(settings_, std::as_const(tmp).vec(Field::Position), body.volume.data(), n, cells);
    if (part) {
        take_part(*part, n, "Solver");  // a process's part of a distributed body: in the engine's order already
    } else {
        // Reorder so that neighbours are close in memory (random order costs ~3.5x): by cell, or
        // as the lattice for the stencil loops.
        state_.original_id = particle_order<D>(pair_loops_, cells, std::as_const(tmp).vec(Field::Position), n,
                                               settings_.support_radius());
        internal_of_original_.assign(static_cast<std::size_t>(n), 0);
        for (Index k = 0; k < n; ++k)
            internal_of_original_[static_cast<std::size_t>(state_.original_id[static_cast<std::size_t>(k)])] = k;
    }
    load_particles(state_, body, part != nullptr, settings_.material.density);
    // Known before the set-up runs, so that a failure there reports them.
    state_.dt = settings_.time_step();
    state_.dt_prev = state_.dt;
    bound_.reset(cfl_step());

    build_pipeline(body);
    if (spent) {  // loaded, and its sets are the constraints' now
        std::vector<Vec<D>>().swap(spent->position);
        std::vector<Vec<D>>().swap(spent->velocity);
        std::vector<double>().swap(spent->volume);
        std::vector<double>().swap(spent->mass);
    }
    if (part) {
        pipeline_.place_exchanges();
        state_.ghost_rows = pipeline_.gathers_pairs();
    }
    pipeline_.assemble(state_);
    // Constraints act from t = 0: the initial velocity already satisfies them.
    for (auto* c : constraints_) c->constrain(state_.particles.vec(Field::Velocity));
    StepContext<D> ctx = context();
    pipeline_.run(Phase::Setup, ctx);
    // The zero-energy-mode indicator is measured over the initial neighbours; an updated
    // Lagrangian run rebuilds its lists, so it keeps a copy of the first ones for that alone.
    if (settings_.formulation != Formulation::Total && pair_loops_ == PairLoops::Csr)
        initial_neighbours_ = std::make_unique<NeighbourList>(state_.neighbours);
    run_evaluate(ctx);
    evaluated_ = true;
    initial_time_step();
    measure_incremental_strain();
}

template <int D>
void Solver<D>::add_external_force_stage() {
    // Before the kick: the Evaluate phase, and the time-step bound, see the internal force alone.
    pipeline_.provide(Field::ExternalForce);
    pipeline_.insert_before(Phase::Advance, "kick", std::make_unique<ApplyExternalForce<D>>());
    state_.particles.allocate(Field::ExternalForce, state_.n);
}

template <int D>
void Solver<D>::check_part(const BodyPart<D>& part, Index n, const char* who) {
    bool ranges = !part.owned.empty();
    Index last = 0;
    for (const IndexRange& r : part.owned) {
        ranges = ranges && r.begin >= last && r.end > r.begin && r.end <= n;
        last = r.end;
    }
    if (static_cast<Index>(part.body_index.size()) != n || static_cast<Index>(part.order_key.size()) != n || !ranges ||
        !part.distribution)
        throw std::invalid_argument(std::string(who) + ": a body part needs one body index and order key per particle, "
                                    "ascending ranges of own particles inside the part and a distribution");
}

template <int D>
void Solver<D>::take_part(BodyPart<D>& part, Index n, const char* who) {
    check_part(part, n, who);
    state_.original_id = std::move(part.body_index);
    state_.set_owned(part.owned);
    state_.order_key = std::move(part.order_key);
    distribution_ = part.distribution;
    internal_of_original_.clear();  // a part's particles are in its own (the engine's) order already
}

template <int D>
void Solver<D>::build_pipeline(const Body<D>& body) {
    Recipe<D> recipe = add_formulation_stages(pipeline_, settings_, pair_loops_, material_, body, internal_of_original_,
                                              distribution_ != nullptr);
    constraints_ = std::move(recipe.constraints);
    contact_ = recipe.contact;
}

template <int D>
double Solver<D>::cfl_step() const {
    return settings_.cfl * settings_.spacing / settings_.material.wave_speed();
}

template <int D>
BoundProblem<D> Solver<D>::bound_problem() {
    return {constraints_, [this](StepContext<D>& ctx) { run_evaluate(ctx); }, pipeline_.writes(Phase::Evaluate)};
}

template <int D>
void Solver<D>::control_time_step(int iterations, double tolerance) {
    StepContext<D> ctx = context();
    bound_.control(ctx, bound_problem(), iterations, tolerance);
}

template <int D>
double Solver<D>::max_eigenvalue(int iterations, bool keep_vector) {
    evaluate();
    StepContext<D> ctx = context();
    return bound_.power_iteration(ctx, bound_problem(), iterations, 0.0, keep_vector);
}

template <int D>
void Solver<D>::initial_time_step() {
    state_.dt = settings_.time_step();
    state_.time_base = state_.time;
    state_.step_base = state_.step;
    bound_.reset(cfl_step());
    control_time_step(30, 0.0);
    state_.dt_prev = state_.dt;
}

template <int D>
void Solver<D>::advance(std::int64_t steps) {
    if (steps < 0) throw std::invalid_argument("advance: " + std::to_string(steps) + " steps (expected 0 or more)");
    for (std::int64_t k = 0; k < steps; ++k) step();
    evaluate();
}

template <int D>
void Solver<D>::advance_to(double t) {
    if (!std::isfinite(t)) throw std::invalid_argument("advance_to: the time must be finite");
    evaluate();
    while (state_.time < t - 1e-9 * state_.dt) {
        step();
        evaluate();
    }
}

template <int D>
void Solver<D>::set_time_step(double dt) {
    Settings s = settings_;
    s.set("discretization.dt", dt);
    settings_.dt = s.dt;
    if (dt != state_.dt) {
        state_.time_base = state_.time;
        state_.step_base = state_.step;
        state_.dt = dt;
        if (state_.step == 0) state_.dt_prev = dt;
    }
}

template <int D>
void Solver<D>::read(Quantity q, std::span<double> out) {
    const int nc = quantity_components(q, D);
    const Index n = state_.n;
    if (out.size() != static_cast<std::size_t>(n * nc))
        throw std::invalid_argument(std::string("read: \"") + quantity_name(q) + "\" needs " + std::to_string(n * nc) +
                                    " values (" + std::to_string(n) + " particles, " + std::to_string(nc) +
                                    " each), got a buffer of " + std::to_string(out.size()));
    evaluate();
    std::vector<Vec<D>> v;
    std::vector<double> mode;
    if (q == Quantity::Velocity) v = synchronized_velocity();
    if (q == Quantity::ModeIndicator) mode = mode_indicator();
    const auto& ps = state_.particles;
    pool_->for_ranges(n, [&](Index b, Index e) {
        for (Index i = b; i < e; ++i) {
            double* o = out.data() + nc * host_slot(i);
            switch (q) {
            case Quantity::Position:
            case Quantity::Displacement: {
                Vec<D> x = position(i);
                if (q == Quantity::Displacement) x -= initial_position(i);
                for (int a = 0; a < D; ++a) o[a] = x[a];
                break;
            }
            case Quantity::Velocity:
                for (int a = 0; a < D; ++a) o[a] = v[static_cast<std::size_t>(i)][a];
                break;
            case Quantity::DeformationGradient:
            case Quantity::CauchyStress: {
                const Mat<D> m = q == Quantity::CauchyStress ? Mat<D>(cauchy_stress(i).template topLeftCorner<D, D>())
                                                             : ps.mat(Field::DefGrad).get(i);
                for (int p = 0; p < D; ++p)
                    for (int c = 0; c < D; ++c) o[D * p + c] = m(p, c);
                break;
            }
            case Quantity::J: o[0] = ps.mat(Field::DefGrad).get(i).determinant(); break;
            case Quantity::ModeIndicator: o[0] = mode[static_cast<std::size_t>(i)]; break;
            }
        }
    });
}

template <int D>
void Solver<D>::set_external_force(std::span<const double> forces) {
    const Index n = state_.n;
    if (forces.size() != static_cast<std::size_t>(n * D))
        throw std::invalid_argument("set_external_force: " + std::to_string(forces.size()) + " values for " +
                                    std::to_string(n) + " particles (" + std::to_string(D) + " each)");
    for (std::size_t k = 0; k < forces.size(); ++k)
        if (!std::isfinite(forces[k]))
            throw std::invalid_argument("set_external_force: particle " + std::to_string(k / D) +
                                        " has a non-finite force");
    auto& ps = state_.particles;
    if (!ps.has(Field::ExternalForce)) {
        add_external_force_stage();
        pipeline_.assemble(state_);
    }
    const auto e = ps.vec(Field::ExternalForce);
    for (Index i = 0; i < n; ++i) {
        const auto o = static_cast<std::size_t>(host_slot(i));
        for (int a = 0; a < D; ++a) e.c[a][i] = forces[D * o + a];
    }
}

template <int D>
void Solver<D>::set_body_acceleration(const Vec<D>& g) {
    if (!g.allFinite()) throw std::invalid_argument("set_body_acceleration: the acceleration must be finite");
    std::vector<double> f(static_cast<std::size_t>(state_.n * D));
    const double* m = state_.particles.scalar(Field::Mass);
    for (Index i = 0; i < state_.n; ++i) {
        const auto o = static_cast<std::size_t>(host_slot(i));
        for (int a = 0; a < D; ++a) f[D * o + a] = m[i] * g[a];
    }
    set_external_force(f);
}

template <int D>
void Solver<D>::fix(std::span<const Index> particles) {
    std::vector<Index> internal;
    for (Index k : particles) {
        if (k < 0 || k >= state_.n)
            throw std::invalid_argument("fix: particle " + std::to_string(k) + " is outside 0.." +
                                        std::to_string(state_.n - 1));
        internal.push_back(state_.is_part() ? k : internal_of_original_[static_cast<std::size_t>(k)]);
    }
    FixedConstraint<D>* fixed = nullptr;
    for (auto* c : constraints_)
        if (auto* f = dynamic_cast<FixedConstraint<D>*>(c)) fixed = f;
    if (fixed) {
        fixed->add(internal);
    } else {
        // Where the body's fixed list puts it: after the kick (and the other constraints), before the drift.
        auto& stage = pipeline_.insert_before(Phase::Advance, "drift", std::make_unique<FixedConstraint<D>>(internal));
        fixed = &static_cast<FixedConstraint<D>&>(stage);
        constraints_.insert(constraints_.begin(), fixed);
    }
    fixed->constrain(state_.particles.vec(Field::Velocity));
    // Before the first step the set-up bound is taken again with the constraint, as the
    // constructor would have: the run is then the one with the particles in Body::fixed.
    if (state_.step == 0) initial_time_step();
}

template <int D>
Stage<D>& Solver<D>::add_stage(Phase phase, std::unique_ptr<Stage<D>> stage) {
    if (phase == Phase::Setup)
        throw std::invalid_argument("add_stage: stage '" + stage->name() + "' cannot join the Setup phase, which has run");
    Stage<D>& s = pipeline_.add(phase, std::move(stage));
    host_stages_ = true;
    pipeline_.assemble(state_);
    evaluated_ = false;
    return s;
}

template <int D>
std::vector<std::string> Solver<D>::field_names() const {
    std::vector<std::string> out;
    for (Field f : state_.particles.allocated()) out.push_back(field_info(f).name);
    for (Field f : state_.pairs.allocated()) out.push_back(field_info(f).name);
    return out;
}

template <int D>
Solver<D>::~Solver() = default;

template <int D>
void Solver<D>::measure_incremental_strain() {
    if (settings_.formulation == Formulation::Total || !(settings_.update_strain > 0.0)) return;
    StepContext<D> ctx = context();
    max_incremental_strain_ = diagnostics::max_incremental_strain(ctx);
    strain_due_ = max_incremental_strain_ > settings_.update_strain;
}

template <int D>
std::vector<double> Solver<D>::mode_indicator() const {
    if (settings_.formulation != Formulation::Total && pair_loops_ == PairLoops::Csr && !initial_neighbours_) {
        // A re-partitioned part (Solver::repart): its initial neighbours, on demand.
        initial_neighbours_ = std::make_unique<NeighbourList>();
        build_neighbours<D>(state_.particles.vec(Field::InitialPosition), state_.n, settings_.support_radius(), *pool_,
                            *initial_neighbours_);
    }
    if (pair_loops_ == PairLoops::Stencil) return diagnostics::mode_indicator(state_, state_.lattice, settings_, *pool_);
    const NeighbourList& nl = initial_neighbours_ ? *initial_neighbours_ : state_.neighbours;
    return diagnostics::mode_indicator(state_, nl, settings_, *pool_);
}

template <int D>
bool Solver<D>::update_due() const {
    return settings_.formulation != Formulation::Total && state_.step > last_update_step_ &&
           ((settings_.update_every > 0 && state_.step - last_update_step_ >= settings_.update_every) || strain_due_);
}

template <int D>
void Solver<D>::evaluate() {
    if (evaluated_) return;
    if (update_due()) {
        if (state_.is_part())
            throw std::logic_error("evaluate: a reference update is due on this part of a distributed body; the "
                                   "distributed solver makes it (comm::DistributedSolver::evaluate or advance)");
        begin_update();
        StepContext<D> ctx = context();
        pipeline_.run(Phase::Update, ctx);
        end_update();
    } else {
        StepContext<D> ctx = context();
        run_evaluate(ctx);
    }
    evaluated_ = true;
    measure_incremental_strain();
}

template <int D>
void Solver<D>::begin_update() {
    // The Update phase (section 5) reads F with the old reference at the current positions:
    // the F stage alone gives it, unless the update's energy is measured, which needs the
    // whole Evaluate with the old reference (the energy before the update, then after it).
    StepContext<D> ctx = context();
    if (settings_.update_energy) {
        run_evaluate(ctx);
        evaluated_ = true;
        energy_before_update_ = energies().total();
    } else {
        run_gradient_alone(ctx);
    }
}

template <int D>
void Solver<D>::end_update() {
    last_update_step_ = state_.step;
    ++updates_;
    strain_due_ = false;
    StepContext<D> ctx = context();
    run_evaluate(ctx);
    evaluated_ = true;  // the bound perturbs this state and puts it back
    if (settings_.update_energy) update_energy_ += energies().total() - energy_before_update_;
    control_time_step(settings_.power_iterations, settings_.power_tolerance);
    measure_incremental_strain();
}

template <int D>
void Solver<D>::run_evaluate(StepContext<D>& ctx) {
    pipeline_.run(Phase::Evaluate, ctx);
    ++evaluations_;
}

template <int D>
void Solver<D>::step() {
    evaluate();
    StepContext<D> ctx = context();
    pipeline_.run(Phase::Advance, ctx);
    ++state_.step;
    state_.time = state_.time_at(state_.step);
    state_.dt_prev = state_.dt;
    evaluated_ = false;
}

template <int D>
std::vector<Vec<D>> Solver<D>::synchronized_velocity() const {
    return diagnostics::synchronized_velocity(state_, evaluated_, constraints_);
}

template <int D>
Eigen::Matrix3d Solver<D>::cauchy_stress(Index i) const {
    return diagnostics::cauchy_stress<D>(material_, deformation_gradient(i));
}

template <int D>
Energies Solver<D>::energies() const {
    const auto v = synchronized_velocity();
    const bool strain = state_.particles.has(Field::DefGrad) && evaluated_;
    StepContext<D> ctx{const_cast<State<D>&>(state_), *pool_, settings_, distribution_};
    return diagnostics::energies(ctx, material_, v, strain);
}

template <int D>
double Solver<D>::hourglass_energy() const {
    StepContext<D> ctx{const_cast<State<D>&>(state_), *pool_, settings_, distribution_};
    const std::vector<double>& w = state_.hourglass_work;
    return -ctx.template sum_owned<1>([&](Index b, Index e, auto& sums) {
        if (w.empty()) return;
        for (Index i = b; i < e; ++i) sums[0].add(w[static_cast<std::size_t>(i)]);
    })[0];
}

template <int D>
double Solver<D>::mean_neighbours() const {
    return pair_loops_ == PairLoops::Stencil ? state_.lattice.mean_neighbours() : state_.neighbours.mean_neighbours();
}

template <int D>
std::size_t Solver<D>::bytes() const {
    // Fields, pair data, lists and the stages' own buffers (gather records, the stencil's grids).
    return state_.particles.bytes() + state_.pairs.bytes() + state_.neighbours.bytes() + state_.lattice.bytes() +
           (initial_neighbours_ ? initial_neighbours_->bytes() : 0) + state_.original_id.capacity() * sizeof(Index) * 2 +
           state_.stress_record.bytes() + state_.gradient_record.bytes() + state_.force_record.bytes() +
           state_.hourglass_work.capacity() * sizeof(double) + pipeline_.bytes();
}

template class Solver<2>;
template class Solver<3>;

}  // namespace ulsph
