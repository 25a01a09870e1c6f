#include "ulsph/solver.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <string>

namespace ulsph {

template <int D>
void Body<D>::validate() const {
    const std::size_t n = position.size();
    if (n == 0) throw std::invalid_argument("body: no particles");
    if (volume.size() != n)
        throw std::invalid_argument("body: " + std::to_string(volume.size()) + " volumes for " + std::to_string(n) +
                                    " particles");
    if (!velocity.empty() && velocity.size() != n)
        throw std::invalid_argument("body: " + std::to_string(velocity.size()) + " velocities for " +
                                    std::to_string(n) + " particles");
    if (!mass.empty() && mass.size() != n)
        throw std::invalid_argument("body: " + std::to_string(mass.size()) + " masses for " + std::to_string(n) +
                                    " particles");
    for (std::size_t i = 0; i < n; ++i) {
        if (!mass.empty() && !(mass[i] > 0.0 && std::isfinite(mass[i])))
            throw std::invalid_argument("body: particle " + std::to_string(i) + " has a non-positive mass");
        if (!position[i].allFinite()) throw std::invalid_argument("body: particle " + std::to_string(i) + " has a non-finite position");
        if (!(volume[i] > 0.0) || !std::isfinite(volume[i]))
            throw std::invalid_argument("body: particle " + std::to_string(i) + " has a non-positive volume");
        if (!velocity.empty() && !velocity[i].allFinite())
            throw std::invalid_argument("body: particle " + std::to_string(i) + " has a non-finite velocity");
    }
    auto check = [&](const std::vector<Index>& list, const char* what) {
        for (Index k : list)
            if (k < 0 || static_cast<std::size_t>(k) >= n)
                throw std::invalid_argument(std::string("body: ") + what + " lists particle " + std::to_string(k) +
                                            ", outside 0.." + std::to_string(n - 1));
    };
    // Two particles at one position have r = 0 between them: no kernel gradient, a singular sum.
    std::vector<std::size_t> order(n);
    for (std::size_t i = 0; i < n; ++i) order[i] = i;
    auto less = [&](std::size_t a, std::size_t b) {
        return std::lexicographical_compare(position[a].data(), position[a].data() + D, position[b].data(),
                                            position[b].data() + D);
    };
    std::sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) { return less(a, b) || (!less(b, a) && a < b); });
    for (std::size_t k = 1; k < n; ++k)
        if (position[order[k]] == position[order[k - 1]])
            throw std::invalid_argument("body: particles " + std::to_string(order[k - 1]) + " and " +
                                        std::to_string(order[k]) + " are at the same position (duplicate particles)");
    check(fixed, "the fixed constraint");
    for (const auto& shape : shapes) shape.validate();
    for (const auto& s : symmetry) {
        check(s.particles, "a symmetry constraint");
        if (!(s.normal.norm() > 0.0)) throw std::invalid_argument("body: a symmetry plane has a zero normal");
    }
}

template <int D>
Body<D> Body<D>::from_arrays(std::span<const double> positions, std::span<const double> volumes,
                             std::span<const double> velocities) {
    if (positions.size() % D != 0)
        throw std::invalid_argument("body: " + std::to_string(positions.size()) + " position values are not " +
                                    std::to_string(D) + " per particle");
    const std::size_t n = positions.size() / D;
    if (volumes.size() != n)
        throw std::invalid_argument("body: " + std::to_string(volumes.size()) + " volumes for " + std::to_string(n) +
                                    " particles");
    if (!velocities.empty() && velocities.size() != n * D)
        throw std::invalid_argument("body: " + std::to_string(velocities.size()) + " velocity values for " +
                                    std::to_string(n) + " particles (" + std::to_string(D) + " each)");
    Body b;
    b.position.resize(n);
    b.volume.assign(volumes.begin(), volumes.end());
    if (!velocities.empty()) b.velocity.resize(n);
    for (std::size_t i = 0; i < n; ++i)
        for (int a = 0; a < D; ++a) {
            b.position[i][a] = positions[D * i + a];
            if (!velocities.empty()) b.velocity[i][a] = velocities[D * i + a];
        }
    return b;
}

template <int D>
void Body<D>::set_densities(std::span<const double> densities) {
    if (densities.size() != volume.size())
        throw std::invalid_argument("body: " + std::to_string(densities.size()) + " densities for " +
                                    std::to_string(volume.size()) + " particles");
    mass.resize(volume.size());
    for (std::size_t i = 0; i < volume.size(); ++i) mass[i] = densities[i] * volume[i];
}

const char* quantity_name(Quantity q) {
    switch (q) {
    case Quantity::Position: return "position";
    case Quantity::Velocity: return "velocity";
    case Quantity::Displacement: return "displacement";
    case Quantity::DeformationGradient: return "deformation_gradient";
    case Quantity::CauchyStress: return "cauchy";
    case Quantity::J: return "J";
    case Quantity::ModeIndicator: return "mode_indicator";
    }
    return "?";
}

Quantity quantity_from_name(const std::string& name) {
    std::string list;
    for (Quantity q : {Quantity::Position, Quantity::Velocity, Quantity::Displacement, Quantity::DeformationGradient,
                       Quantity::CauchyStress, Quantity::J, Quantity::ModeIndicator}) {
        if (name == quantity_name(q)) return q;
        list += (list.empty() ? "\"" : ", \"") + std::string(quantity_name(q)) + "\"";
    }
    throw std::invalid_argument("unknown quantity \"" + name + "\" (expected one of " + list + ")");
}

int quantity_components(Quantity q, int dimension) {
    switch (q) {
    case Quantity::Position:
    case Quantity::Velocity:
    case Quantity::Displacement: return dimension;
    case Quantity::DeformationGradient:
    case Quantity::CauchyStress: return dimension * dimension;
    default: return 1;
    }
}

template <int D>
Solver<D>::Solver(const Body<D>& body, const Settings& settings, int threads)
    : Solver(body, settings, std::make_unique<ThreadPool>(threads), nullptr) {}

template <int D>
Solver<D>::Solver(const Body<D>& body, const Settings& settings, Executor& executor)
    : Solver(body, settings, std::make_unique<ThreadPool>(executor), nullptr) {}

template <int D>
Solver<D>::Solver(const Body<D>& part_body, const Settings& settings, int threads, BodyPart<D> part)
    : Solver(part_body, settings, std::make_unique<ThreadPool>(threads), &part) {}

template <int D>
Solver<D>::Solver(const Body<D>& body, const Settings& settings, std::unique_ptr<ThreadPool> pool,
                  BodyPart<D>* part)
    : settings_(settings),
      material_(make_material(settings.material)),
      pool_(std::move(pool)),
      pipeline_({Field::Position, Field::InitialPosition, Field::Velocity, Field::Mass, Field::Volume}) {
    settings_.validate();
    body.validate();
    const Index n = body.size();
    state_.n = n;

    if (part) {
        // A process's part of a distributed body comes in the engine's order already.
        if (static_cast<Index>(part->body_index.size()) != n || static_cast<Index>(part->global_index.size()) != n ||
            part->owned_begin < 0 || part->owned_count < 0 ||
            part->owned_begin + part->owned_count > n || !part->distribution)
            throw std::invalid_argument("Solver: a body part needs one body index per particle, an owned range inside "
                                        "the part and a distribution");
        state_.original_id = part->body_index;
        state_.owned_begin = part->owned_begin;
        state_.owned_count = part->owned_count;
        distribution_ = part->distribution;
        global_index_ = part->global_index;
        part_update_ = part->reference_update;
        internal_of_original_.resize(static_cast<std::size_t>(n));
        for (Index k = 0; k < n; ++k) internal_of_original_[static_cast<std::size_t>(k)] = k;
    } else {
        // Reorder by cell so that neighbours are close in memory (random order costs ~3.5x).
        FieldStore<D> tmp;
        tmp.allocate(Field::Position, n);
        for (Index i = 0; i < n; ++i) tmp.vec(Field::Position).set(i, body.position[static_cast<std::size_t>(i)]);
        state_.original_id = spatial_order<D>(std::as_const(tmp).vec(Field::Position), n, settings_.support_radius());
        internal_of_original_.assign(static_cast<std::size_t>(n), 0);
        for (Index k = 0; k < n; ++k)
            internal_of_original_[static_cast<std::size_t>(state_.original_id[static_cast<std::size_t>(k)])] = k;
    }

    auto& ps = state_.particles;
    for (Field f : {Field::Position, Field::InitialPosition, Field::Velocity, Field::Mass, Field::Volume}) ps.allocate(f, n);
    for (Index k = 0; k < n; ++k) {
        const std::size_t o = part ? static_cast<std::size_t>(k) : static_cast<std::size_t>(state_.original_id[static_cast<std::size_t>(k)]);
        ps.vec(Field::Position).set(k, body.position[o]);
        ps.vec(Field::InitialPosition).set(k, body.position[o]);
        ps.vec(Field::Velocity).set(k, body.velocity.empty() ? Vec<D>::Zero() : body.velocity[o]);
        ps.scalar(Field::Volume)[k] = body.volume[o];
        ps.scalar(Field::Mass)[k] = body.mass.empty() ? settings_.material.density * body.volume[o] : body.mass[o];
    }
    // Known before the set-up runs, so that a failure there reports them.
    state_.dt = settings_.time_step();
    state_.dt_prev = state_.dt;
    dt_cfl_ = settings_.cfl * settings_.spacing / settings_.material.wave_speed();
    dt_stable_ = dt_stable_min_ = std::numeric_limits<double>::infinity();

    build_pipeline(body);
    if (part && part->add_stages) part->add_stages(pipeline_);
    pipeline_.assemble(state_);
    // Constraints act from t = 0: the initial velocity already satisfies them.
    for (auto* c : constraints_) c->constrain(ps.vec(Field::Velocity));
    StepContext<D> ctx{state_, *pool_, settings_, distribution_};
    pipeline_.run(Phase::Setup, ctx);
    // The zero-energy-mode indicator is measured over the initial neighbours; an updated
    // Lagrangian run rebuilds its lists, so it keeps a copy of the first ones for that alone.
    if (settings_.formulation != Formulation::Total)
        initial_neighbours_ = std::make_unique<NeighbourList>(state_.neighbours);
    run_evaluate(ctx);
    evaluated_ = true;
    initial_time_step();
    measure_incremental_strain();
}

template <int D>
void Solver<D>::initial_time_step() {
    state_.dt = settings_.time_step();
    state_.time_base = state_.time;
    state_.step_base = state_.step;
    dt_stable_ = dt_stable_min_ = std::numeric_limits<double>::infinity();
    dt_factor_min_ = 1.0;
    for (auto& p : power_) p.clear();
    power_lambda_ = 0.0;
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
        // Before the kick: the Evaluate phase, and the time-step bound, see the internal force alone.
        pipeline_.provide(Field::ExternalForce);
        pipeline_.insert_before(Phase::Advance, "kick", std::make_unique<ApplyExternalForce<D>>());
        ps.allocate(Field::ExternalForce, n);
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
        internal.push_back(internal_of_original_[static_cast<std::size_t>(k)]);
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

namespace {

/// Stages run one after another as one (the stabilized F's two passes, for ReferenceRebase).
template <int D>
class StageSequence final : public Stage<D> {
public:
    explicit StageSequence(std::vector<std::unique_ptr<Stage<D>>> stages) : stages_(std::move(stages)) {}
    std::string name() const override { return stages_.back()->name(); }
    Access access() const override {
        Access a;
        for (const auto& s : stages_) {
            const Access b = s->access();
            a.reads.insert(a.reads.end(), b.reads.begin(), b.reads.end());
            a.writes.insert(a.writes.end(), b.writes.begin(), b.writes.end());
        }
        return a;
    }
    void run(StepContext<D>& ctx) override {
        for (auto& s : stages_) s->run(ctx);
    }

private:
    std::vector<std::unique_ptr<Stage<D>>> stages_;
};

}  // namespace

template <int D>
void Solver<D>::build_pipeline(const Body<D>& body) {
    auto& p = pipeline_;
    const Formulation f = settings_.formulation;
    if (f == Formulation::Total) {
        // Neighbours and corrections once, in the initial configuration (METHOD.md section 4).
        p.template emplace<NeighbourSearch<D>>(Phase::Setup, Field::InitialPosition);
        p.template emplace<KernelCorrection<D>>(Phase::Setup, Field::InitialPosition, Field::Volume);
        p.template emplace<DeformationGradient<D>>(Phase::Evaluate);
        p.template emplace<StressUpdate<D>>(Phase::Evaluate, material_);
        p.template emplace<InternalForce<D>>(Phase::Evaluate);
    } else {
        // Updated Lagrangian (section 5): the same neighbour and correction stages in the
        // reference configuration, rebuilt at every update; stabilized adds the Hessian (section 6).
        // The quadratic form (section 6.2) replaces the paper's Hessian stages by its own.
        const bool stab = f == Formulation::Stabilized;
        const bool quad = stab && settings_.hessian == HessianForm::Quadratic;
        const typename KernelCorrection<D>::Options corr{Field::RefPosition, Field::RefVolume, stab && !quad, true};
        p.template emplace<ReferenceInit<D>>(Phase::Setup);
        p.template emplace<NeighbourSearch<D>>(Phase::Setup, Field::RefPosition);
        p.template emplace<KernelCorrection<D>>(Phase::Setup, corr);
        if (quad) p.template emplace<QuadraticCorrection<D>>(Phase::Setup);
        // The formulation's F stage, the Evaluate phase's first. The Update phase needs F with
        // the old reference: the solver runs this stage alone just before every due update.
        auto gradient = [&]() -> std::unique_ptr<Stage<D>> {
            std::vector<std::unique_ptr<Stage<D>>> passes;
            if (quad) {
                passes.push_back(std::make_unique<QuadraticStabilizedIncrement<D>>());
                passes.push_back(std::make_unique<QuadraticStabilizedDeformationGradient<D>>());
                return std::make_unique<StageSequence<D>>(std::move(passes));
            }
            if (stab) {
                passes.push_back(std::make_unique<StabilizedIncrement<D>>());
                passes.push_back(std::make_unique<StabilizedDeformationGradient<D>>());
                return std::make_unique<StageSequence<D>>(std::move(passes));
            }
            return std::make_unique<DeformationGradient<D>>(Field::RefPosition);
        };
        const bool filtered = settings_.reference == ReferenceKind::Filtered;
        if (filtered)
            p.template emplace<FilteredReferenceUpdate<D>>(Phase::Update);
        else
            p.template emplace<ReferenceUpdate<D>>(Phase::Update);
        p.template emplace<NeighbourSearch<D>>(Phase::Update, Field::RefPosition);
        p.template emplace<KernelCorrection<D>>(Phase::Update, corr);
        if (quad) p.template emplace<QuadraticCorrection<D>>(Phase::Update);
        if (filtered) p.template emplace<ReferenceRebase<D>>(Phase::Update, gradient());
        if (quad) {  // two stages: a distributed body exchanges f2 between them
            p.template emplace<QuadraticStabilizedIncrement<D>>(Phase::Evaluate);
            p.template emplace<QuadraticStabilizedDeformationGradient<D>>(Phase::Evaluate);
        } else if (stab) {  // two stages: a distributed body exchanges f0 between them
            p.template emplace<StabilizedIncrement<D>>(Phase::Evaluate);
            p.template emplace<StabilizedDeformationGradient<D>>(Phase::Evaluate);
        } else {
            p.add(Phase::Evaluate, gradient());
        }
        p.set_update_inputs(p.stage_names(Phase::Evaluate).back());
        if (quad) {
            p.template emplace<StressUpdate<D>>(Phase::Evaluate, material_, true, true);
            p.template emplace<QuadraticStabilizedStressFactor<D>>(Phase::Evaluate);
            p.template emplace<QuadraticStabilizedForce<D>>(Phase::Evaluate);
        } else if (stab) {
            p.template emplace<StressUpdate<D>>(Phase::Evaluate, material_, true, true);
            p.template emplace<StabilizedStressFactor<D>>(Phase::Evaluate);
            p.template emplace<StabilizedForce<D>>(Phase::Evaluate);
        } else {
            p.template emplace<StressUpdate<D>>(Phase::Evaluate, material_, true);
            p.template emplace<InternalForce<D>>(Phase::Evaluate, Field::RefPosition, Field::RefVolume);
        }
    }
    p.template emplace<Kick<D>>(Phase::Advance);
    if (!body.fixed.empty()) {
        auto& c = p.template emplace<FixedConstraint<D>>(Phase::Advance, body.fixed);
        c.remap(internal_of_original_);
        constraints_.push_back(&c);
    }
    for (const auto& s : body.symmetry) {
        auto& c = p.template emplace<SymmetryConstraint<D>>(Phase::Advance, s.particles, s.normal);
        c.remap(internal_of_original_);
        constraints_.push_back(&c);
    }
    p.template emplace<Drift<D>>(Phase::Advance);
    // Only a scene with rigid shapes has a contact stage; it acts on x^{n+1} and v^{n+1/2}.
    if (!body.shapes.empty()) contact_ = &p.template emplace<Contact<D>>(Phase::Advance, body.shapes);
}

template <int D>
void Solver<D>::update_reference() {
    if (settings_.formulation == Formulation::Total)
        throw std::logic_error("update_reference: a total Lagrangian solver has no reference updates");
    StepContext<D> ctx{state_, *pool_, settings_, distribution_};
    // The Update phase reads F with the old reference at the current positions (which a host
    // may have changed through mutable_state() since the last evaluation).
    run_gradient_alone(ctx);
    run_update(ctx);
    last_update_step_ = state_.step;
    ++updates_;
    evaluated_ = false;
}

template <int D>
void Solver<D>::run_gradient_alone(StepContext<D>& ctx) {
    // The Evaluate stages through the F stage: a distributed body's exchanges before it included.
    pipeline_.run_through(Phase::Evaluate, pipeline_.update_inputs(), ctx);
    ++gradient_evaluations_;
}

template <int D>
void Solver<D>::run_update(StepContext<D>& ctx) {
    if (part_update_) {
        // May replace the part (and this hook with it): a copy runs. ctx refers to the same state object.
        const auto hook = part_update_;
        hook(*this);
    } else {
        pipeline_.run(Phase::Update, ctx);
    }
}

template <int D>
void Solver<D>::run_update_phase() {
    StepContext<D> ctx{state_, *pool_, settings_, distribution_};
    pipeline_.run(Phase::Update, ctx);
}

template <int D>
void Solver<D>::repart(const Body<D>& part_body, BodyPart<D> part,
                       const std::function<void(State<D>&, std::array<std::vector<double>, D>&)>& fill) {
    if (host_stages_)
        throw std::logic_error("repart: this solver has host stages (add_stage), which a re-partition does not "
                               "carry over");
    const bool forced = state_.particles.has(Field::ExternalForce);
    part_body.validate();
    const Index n = part_body.size();
    if (static_cast<Index>(part.body_index.size()) != n || static_cast<Index>(part.global_index.size()) != n ||
        part.owned_begin < 0 || part.owned_count < 0 || part.owned_begin + part.owned_count > n || !part.distribution)
        throw std::invalid_argument("repart: a body part needs one body index per particle, an owned range inside "
                                    "the part and a distribution");
    std::vector<Vec<D>> impulses;
    if (contact_)
        for (std::size_t k = 0; k < contact_->shapes().size(); ++k) impulses.push_back(contact_->impulse(k));
    // A fresh state with the old clock.
    State<D> fresh;
    fresh.n = n;
    fresh.take_clock(state_);
    fresh.reference_generation = state_.reference_generation + 1;
    fresh.original_id = part.body_index;
    fresh.owned_begin = part.owned_begin;
    fresh.owned_count = part.owned_count;
    state_ = std::move(fresh);
    distribution_ = part.distribution;
    global_index_ = part.global_index;
    part_update_ = part.reference_update;
    internal_of_original_.resize(static_cast<std::size_t>(n));
    for (Index k = 0; k < n; ++k) internal_of_original_[static_cast<std::size_t>(k)] = k;
    initial_neighbours_.reset();
    for (auto& p : power_) p.clear();  // fill() gives it, if there is one

    auto& ps = state_.particles;
    for (Field f : {Field::Position, Field::InitialPosition, Field::Velocity, Field::Mass, Field::Volume}) ps.allocate(f, n);
    for (Index k = 0; k < n; ++k) {
        const auto o = static_cast<std::size_t>(k);
        ps.vec(Field::Position).set(k, part_body.position[o]);
        ps.vec(Field::InitialPosition).set(k, part_body.position[o]);
        ps.vec(Field::Velocity).set(k, part_body.velocity.empty() ? Vec<D>::Zero() : part_body.velocity[o]);
        ps.scalar(Field::Volume)[k] = part_body.volume[o];
        ps.scalar(Field::Mass)[k] = part_body.mass.empty() ? settings_.material.density * part_body.volume[o] : part_body.mass[o];
    }
    Pipeline<D> old = std::move(pipeline_);  // its timings go on in the new one
    pipeline_ = Pipeline<D>({Field::Position, Field::InitialPosition, Field::Velocity, Field::Mass, Field::Volume});
    constraints_.clear();
    contact_ = nullptr;
    build_pipeline(part_body);
    if (part.add_stages) part.add_stages(pipeline_);
    if (forced) {  // as set_external_force made it; fill() gives the forces
        pipeline_.provide(Field::ExternalForce);
        pipeline_.insert_before(Phase::Advance, "kick", std::make_unique<ApplyExternalForce<D>>());
        ps.allocate(Field::ExternalForce, n);
    }
    pipeline_.assemble(state_);
    pipeline_.absorb_timings(old);
    for (std::size_t k = 0; k < impulses.size() && contact_; ++k) contact_->set_impulse(k, impulses[k]);
    fill(state_, power_);
    StepContext<D> ctx{state_, *pool_, settings_, distribution_};
    pipeline_.run(Phase::Update, ctx);
    evaluated_ = false;
}

template <int D>
void Solver<D>::adopt_reference(const std::vector<Vec<D>>& xr, const std::vector<Mat<D>>& F, std::int64_t step) {
    if (settings_.formulation == Formulation::Total)
        throw std::logic_error("adopt_reference: a total Lagrangian solver has no reference updates");
    const Index n = state_.n;
    if (static_cast<Index>(xr.size()) != n || static_cast<Index>(F.size()) != n)
        throw std::invalid_argument("adopt_reference: one position and one deformation gradient per particle");
    const auto x = state_.particles.vec(Field::Position);
    const auto Fv = state_.particles.mat(Field::DefGrad);
    for (Index i = 0; i < n; ++i) {
        x.set(i, xr[static_cast<std::size_t>(i)]);
        Fv.set(i, F[static_cast<std::size_t>(i)]);
    }
    StepContext<D> ctx{state_, *pool_, settings_, distribution_};
    pipeline_.run(Phase::Update, ctx);  // x^r = x, F^r = F, V^r = det F V^0, neighbours, corrections
    last_update_step_ = step;
    strain_due_ = false;
    evaluated_ = false;
}

namespace {

/// A copy of some fields of a state (particle or per-pair) into reused buffers (no page faults
/// after the first use), put back bitwise by restore(). Copies run on the pool.
template <int D>
class SavedFields {
public:
    SavedFields(const State<D>& s, const std::vector<Field>& fields, std::vector<std::vector<double>>& store,
                ThreadPool& pool)
        : store_(store), pool_(pool) {
        std::size_t k = 0;
        for (Field f : fields) {
            if (f == Field::Neighbours) continue;
            const bool pair = field_info(f).location == Location::Pair;
            const FieldStore<D>& fs = pair ? s.pairs : s.particles;
            if (!fs.has(f)) continue;
            const auto n = static_cast<Index>(pair ? s.neighbours.indices.size() : static_cast<std::size_t>(s.n));
            for (int a = 0; a < component_count<D>(field_info(f).shape); ++a, ++k) {
                if (store_.size() <= k) store_.emplace_back();
                store_[k].resize(static_cast<std::size_t>(n));
                copy(fs.component(f, a), store_[k].data(), n);
                entries_.push_back({f, a, n});
            }
        }
    }
    void restore(State<D>& s) const {
        for (std::size_t k = 0; k < entries_.size(); ++k) {
            const Entry& e = entries_[k];
            FieldStore<D>& fs = field_info(e.field).location == Location::Pair ? s.pairs : s.particles;
            copy(store_[k].data(), fs.component(e.field, e.component), e.n);
        }
    }

private:
    void copy(const double* from, double* to, Index n) const {
        pool_.for_ranges(n, [&](Index b, Index e) { std::copy(from + b, from + e, to + b); }, 4096);
    }
    struct Entry {
        Field field;
        int component;
        Index n;
    };
    std::vector<std::vector<double>>& store_;
    ThreadPool& pool_;
    std::vector<Entry> entries_;
};

/// The power iteration's sums over particles of one iteration.
struct PowerSums {
    double num = 0.0, den = 0.0, amax = 0.0;
};

}  // namespace

template <int D>
double Solver<D>::max_eigenvalue(int iterations, bool keep_vector) {
    return power_iteration(iterations, 0.0, keep_vector);
}

template <int D>
double Solver<D>::power_iteration(int iterations, double tolerance, bool keep_vector) {
    evaluate();
    // A probe that must not change the solver's own warm start works on a copy of the vector.
    std::array<std::vector<double>, D> kept;
    if (!keep_vector) kept = power_;
    const Index n = state_.n;
    auto& ps = state_.particles;
    ThreadPool& pool = *pool_;
    const double* m = ps.scalar(Field::Mass);
    const auto x = ps.vec(Field::Position);
    const auto f = std::as_const(ps).vec(Field::Force);
    for (int a = 0; a < D; ++a) {
        power_x0_[a].resize(static_cast<std::size_t>(n));
        power_f0_[a].resize(static_cast<std::size_t>(n));
        if (power_[a].size() != static_cast<std::size_t>(n)) {
            // A deterministic start with content at every wavelength.
            power_[a].resize(static_cast<std::size_t>(n));
            for (Index i = 0; i < n; ++i) {
                // By the particle's place in the one-process order, so that a distributed body starts alike.
                const Index g = global_index_.empty() ? i : global_index_[static_cast<std::size_t>(i)];
                power_[a][static_cast<std::size_t>(i)] = std::sin(0.7 * double(g) + 1.9 * double(a) + 0.3 * double(g % 7));
            }
        }
    }
    std::array<double*, D> x0, f0;
    for (int a = 0; a < D; ++a) x0[a] = power_x0_[a].data(), f0[a] = power_f0_[a].data();
    pool.for_ranges(n, [&](Index b, Index e) {
        for (int a = 0; a < D; ++a) {
            std::copy(x.c[a] + b, x.c[a] + e, x0[a] + b);
            std::copy(f.c[a] + b, f.c[a] + e, f0[a] + b);
        }
    });
    VecView<D> v;
    for (int a = 0; a < D; ++a) v.c[a] = power_[a].data();
    StepContext<D> ctx{state_, pool, settings_, distribution_};
    const SavedFields<D> saved(state_, pipeline_.writes(Phase::Evaluate), power_saved_, pool);
    auto largest = [](double p, double q) { return std::max(p, q); };
    double lambda = 0.0;
    power_estimates_.clear();
    for (int it = 0; it < iterations; ++it) {
        for (auto* c : constraints_) c->constrain(v);
        const double vmax = ctx.reduce_owned(
            0.0,
            [&](Index b, Index e) {
                double mx = 0.0;
                for (int a = 0; a < D; ++a)
                    for (Index i = b; i < e; ++i) mx = std::max(mx, std::abs(v.c[a][i]));
                return mx;
            },
            largest);
        if (!(vmax > 0.0)) break;
        // A perturbation of 1e-6 dx keeps the difference linear and far above round-off.
        const double eps = 1e-6 * settings_.spacing / vmax;
        ctx.for_owned([&](Index b, Index e) {  // a distributed body's ghosts follow by exchange
            for (int a = 0; a < D; ++a)
                for (Index i = b; i < e; ++i) x.c[a][i] = x0[a][i] + eps * v.c[a][i];
        });
        run_evaluate(ctx);
        // v <- A v = -(f(x0 + eps v) - f(x0)) / (eps m); lambda^2 = |A v|^2_m / |v|^2_m.
        const PowerSums sums = ctx.reduce_owned(
            PowerSums{},
            [&](Index b, Index e) {
                PowerSums p;
                for (Index i = b; i < e; ++i)
                    for (int a = 0; a < D; ++a) {
                        const double Av = -(f.c[a][i] - f0[a][i]) / (eps * m[i]);
                        p.den += m[i] * v.c[a][i] * v.c[a][i];
                        p.num += m[i] * Av * Av;
                        v.c[a][i] = Av;
                        p.amax = std::max(p.amax, std::abs(Av));
                    }
                return p;
            },
            [](PowerSums acc, const PowerSums& p) {
                acc.num += p.num;
                acc.den += p.den;
                acc.amax = std::max(acc.amax, p.amax);
                return acc;
            });
        lambda = sums.den > 0.0 ? std::sqrt(sums.num / sums.den) : 0.0;
        power_estimates_.push_back(lambda);
        if (!(sums.amax > 0.0) || !std::isfinite(sums.amax)) break;
        const double scale = 1.0 / sums.amax;  // keep the vector of order one
        ctx.for_owned([&](Index b, Index e) {
            for (int a = 0; a < D; ++a)
                for (Index i = b; i < e; ++i) v.c[a][i] *= scale;
        });
        // Converged enough: this iteration moved the estimate by less than the tolerance from the
        // one before it (the first, from the previous bound's: the warm start's drift).
        const double last = it == 0 ? power_lambda_ : power_estimates_[power_estimates_.size() - 2];
        if (tolerance > 0.0 && last > 0.0 && std::abs(lambda - last) <= tolerance * last) break;
    }
    if (keep_vector) power_lambda_ = lambda;
    pool.for_ranges(n, [&](Index b, Index e) {
        for (int a = 0; a < D; ++a) std::copy(x0[a] + b, x0[a] + e, x.c[a] + b);
    });
    saved.restore(state_);  // bitwise what an Evaluate at x0 would write again
    if (!keep_vector) power_ = std::move(kept);
    return lambda;
}

template <int D>
void Solver<D>::control_time_step(int iterations, double tolerance) {
    if (settings_.dt_control != TimeStepControl::Operator) return;
    const double lambda = power_iteration(iterations, tolerance, true);
    dt_stable_ = lambda > 0.0 ? 2.0 / std::sqrt(lambda) : std::numeric_limits<double>::infinity();
    dt_stable_min_ = std::min(dt_stable_min_, dt_stable_);
    if (settings_.dt) return;  // a fixed step is the user's choice; the bound is only reported
    const double dt = std::min(dt_cfl_, settings_.dt_safety * dt_stable_);
    if (dt < settings_.dt_min_factor * dt_cfl_) {
        // The highest mode lives where the power-iteration vector is largest.
        Index where = 0;
        double best = -1.0;
        for (Index i = 0; i < state_.n; ++i) {
            double a = 0.0;
            for (int k = 0; k < D; ++k) a += power_[k][static_cast<std::size_t>(i)] * power_[k][static_cast<std::size_t>(i)];
            if (a > best) best = a, where = i;
        }
        std::ostringstream why;
        why << "the operator's highest frequency (omega = " << std::sqrt(lambda) << " 1/s, largest here) asks for dt = "
            << dt << " s, " << dt / dt_cfl_ << " of the CFL step, below discretization.dt_min_factor = "
            << settings_.dt_min_factor << ": the reference configuration has degenerated";
        throw make_failure(state_, where, why.str());
    }
    if (dt != state_.dt) {
        state_.time_base = state_.time;
        state_.step_base = state_.step;
        state_.dt = dt;
    }
    dt_factor_min_ = std::min(dt_factor_min_, dt / dt_cfl_);
}

template <int D>
void Solver<D>::measure_incremental_strain() {
    if (settings_.formulation == Formulation::Total || !(settings_.update_strain > 0.0)) return;
    const auto F = state_.particles.mat(Field::DefGrad);
    const auto Fr = state_.particles.mat(Field::RefDefGrad);
    StepContext<D> ctx{state_, *pool_, settings_, distribution_};
    max_incremental_strain_ = ctx.reduce_owned(
        0.0,
        [&](Index b, Index e) {
            double mx = 0.0;
            for (Index i = b; i < e; ++i)
                mx = std::max(mx, (F.get(i) * Fr.get(i).inverse() - Mat<D>::Identity()).norm());
            return mx;
        },
        [](double a, double b) { return std::max(a, b); });
    strain_due_ = max_incremental_strain_ > settings_.update_strain;
}

template <int D>
std::vector<double> Solver<D>::mode_indicator() const {
    if (settings_.formulation != Formulation::Total && !initial_neighbours_) {
        // A re-partitioned part (Solver::repart): its initial neighbours, on demand.
        initial_neighbours_ = std::make_unique<NeighbourList>();
        build_neighbours<D>(state_.particles.vec(Field::InitialPosition), state_.n, settings_.support_radius(), *pool_,
                            *initial_neighbours_);
    }
    const NeighbourList& nl = initial_neighbours_ ? *initial_neighbours_ : state_.neighbours;
    const kernels::Kernel<D> kernel(settings_.kernel, settings_.smoothing_length());
    const auto x = state_.particles.vec(Field::Position);
    const auto X = state_.particles.vec(Field::InitialPosition);
    const auto F = state_.particles.mat(Field::DefGrad);
    std::vector<double> e(static_cast<std::size_t>(state_.n), 0.0);
    pool_->for_ranges(state_.n, [&](Index b, Index end) {
        for (Index i = b; i < end; ++i) {
            const Mat<D> Fi = F.get(i);
            double num = 0.0, den = 0.0;
            for (Index p = nl.begin(i); p < nl.end(i); ++p) {
                const Index j = nl.indices[static_cast<std::size_t>(p)];
                const Vec<D> dX = X.get(j) - X.get(i);
                const double W = kernel.value(dX.norm());
                num += W * (x.get(j) - x.get(i) - Fi * dX).norm();
                den += W * dX.norm();
            }
            e[static_cast<std::size_t>(i)] = den > 0.0 ? num / den : 0.0;
        }
    });
    return e;
}

template <int D>
void Solver<D>::evaluate() {
    if (evaluated_) return;
    StepContext<D> ctx{state_, *pool_, settings_, distribution_};
    const bool due = settings_.formulation != Formulation::Total && state_.step > last_update_step_ &&
                     ((settings_.update_every > 0 && state_.step - last_update_step_ >= settings_.update_every) ||
                      strain_due_);
    if (due) {
        // The Update phase (section 5) reads F with the old reference at the current positions:
        // the F stage alone gives it, unless the update's energy is measured, which needs the
        // whole Evaluate with the old reference (the energy before the update, then after it).
        double before = 0.0;
        if (settings_.update_energy) {
            run_evaluate(ctx);
            evaluated_ = true;
            before = energies().total();
        } else {
            run_gradient_alone(ctx);
        }
        run_update(ctx);
        last_update_step_ = state_.step;
        ++updates_;
        strain_due_ = false;
        run_evaluate(ctx);
        evaluated_ = true;  // the bound perturbs this state and puts it back
        if (settings_.update_energy) update_energy_ += energies().total() - before;
        control_time_step(settings_.power_iterations, settings_.power_tolerance);
    } else {
        run_evaluate(ctx);
    }
    evaluated_ = true;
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
    StepContext<D> ctx{state_, *pool_, settings_, distribution_};
    pipeline_.run(Phase::Advance, ctx);
    ++state_.step;
    state_.time = state_.time_at(state_.step);
    state_.dt_prev = state_.dt;
    evaluated_ = false;
}

template <int D>
std::vector<Vec<D>> Solver<D>::synchronized_velocity() const {
    const Index n = state_.n;
    FieldStore<D> tmp;
    tmp.allocate(Field::Velocity, n);
    const auto v = tmp.vec(Field::Velocity);
    const auto vh = state_.particles.vec(Field::Velocity);
    const double half = state_.step == 0 ? 0.0 : 0.5 * state_.dt_prev;
    const bool has_force = state_.particles.has(Field::Force) && evaluated_;
    const bool external = state_.particles.has(Field::ExternalForce);
    for (Index i = 0; i < n; ++i) {
        Vec<D> vi = vh.get(i);
        if (has_force && half > 0.0) {
            // Between Evaluate and Advance the force field holds the internal force alone.
            Vec<D> f = state_.particles.vec(Field::Force).get(i);
            if (external) f += state_.particles.vec(Field::ExternalForce).get(i);
            vi += half * f / state_.particles.scalar(Field::Mass)[i];
        }
        v.set(i, vi);
    }
    for (auto* c : constraints_) c->constrain(v);
    std::vector<Vec<D>> out(static_cast<std::size_t>(n));
    for (Index i = 0; i < n; ++i) out[static_cast<std::size_t>(i)] = v.get(i);
    return out;
}

template <int D>
Eigen::Matrix3d Solver<D>::cauchy_stress(Index i) const {
    const Mat<D> F = deformation_gradient(i);
    Eigen::Matrix3d s = Eigen::Matrix3d::Zero();
    std::visit(
        [&](const auto& law) {
            const Mat<D> sd = law.template cauchy<D>(F);
            s.template topLeftCorner<D, D>() = sd;
            if constexpr (D == 2) s(2, 2) = law.cauchy_33_plane_strain(F);
        },
        material_);
    return s;
}

template <int D>
Energies Solver<D>::energies() const {
    const auto v = synchronized_velocity();
    const double* m = state_.particles.scalar(Field::Mass);
    const double* V = state_.particles.scalar(Field::Volume);
    const bool strain = state_.particles.has(Field::DefGrad) && evaluated_;
    // Sums over chunks combined in chunk order: the same bits at any thread count.
    return std::visit(
        [&](const auto& law) {
            StepContext<D> ctx{const_cast<State<D>&>(state_), *pool_, settings_, distribution_};
            return ctx.reduce_owned(
                Energies{},
                [&](Index b, Index end) {
                    Energies e;
                    for (Index i = b; i < end; ++i) {
                        e.kinetic += 0.5 * m[i] * v[static_cast<std::size_t>(i)].squaredNorm();
                        if (strain) e.strain += V[i] * law.template energy<D>(deformation_gradient(i));
                    }
                    return e;
                },
                [](Energies acc, const Energies& e) {
                    acc.kinetic += e.kinetic;
                    acc.strain += e.strain;
                    return acc;
                });
        },
        material_);
}

template <int D>
std::size_t Solver<D>::bytes() const {
    return state_.particles.bytes() + state_.pairs.bytes() + state_.neighbours.bytes() +
           (initial_neighbours_ ? initial_neighbours_->bytes() : 0) + state_.original_id.capacity() * sizeof(Index) * 2;
}

template struct Body<2>;
template struct Body<3>;
template class Solver<2>;
template class Solver<3>;

}  // namespace ulsph
