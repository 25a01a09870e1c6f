#include "ulsph/solver.hpp"

#include "body_state.hpp"

#include <stdexcept>

// The solver's reference updates (METHOD.md section 5): on demand, the steps a distributed body's
// update is made of (its solver, comm::DistributedSolver, drives them), and a re-partition.
namespace ulsph {

template <int D>
void Solver<D>::update_reference() {
    if (settings_.formulation == Formulation::Total)
        throw std::logic_error("update_reference: a total Lagrangian solver has no reference updates");
    if (state_.is_part())
        throw std::logic_error("update_reference: this is a part of a distributed body; its reference updates are "
                               "the distributed solver's (comm::DistributedSolver)");
    if (pair_loops_ == PairLoops::Stencil)
        throw std::logic_error("update_reference: the stabilized operator on the lattice stencil has no reference "
                               "updates (discretization.pair_loops = \"csr\" runs them)");
    StepContext<D> ctx = context();
    // The Update phase reads F with the old reference at the current positions (which a host
    // may have changed through mutable_state() since the last evaluation).
    run_gradient_alone(ctx);
    pipeline_.run(Phase::Update, ctx);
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
void Solver<D>::run_update_phase() {
    StepContext<D> ctx = context();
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
    check_part(part, n, "repart");
    std::vector<Vec<D>> impulses;
    if (contact_)
        for (std::size_t k = 0; k < contact_->shapes().size(); ++k) impulses.push_back(contact_->impulse(k));
    // A fresh state with the old clock.
    State<D> fresh;
    fresh.n = n;
    fresh.take_clock(state_);
    fresh.reference_generation = state_.reference_generation + 1;
    state_ = std::move(fresh);
    take_part(part, n, "repart");
    initial_neighbours_.reset();
    for (auto& p : bound_.vector()) p.clear();  // fill() gives it, if there is one
    load_particles(state_, part_body, true, settings_.material.density);

    Pipeline<D> old = std::move(pipeline_);  // its timings go on in the new one
    pipeline_ = Pipeline<D>({body_fields.begin(), body_fields.end()});
    build_pipeline(part_body);
    if (forced) add_external_force_stage();  // fill() gives the forces
    pipeline_.place_exchanges();
    state_.ghost_rows = pipeline_.gathers_pairs();
    pipeline_.assemble(state_);
    pipeline_.absorb_timings(old);
    for (std::size_t k = 0; k < impulses.size() && contact_; ++k) contact_->set_impulse(k, impulses[k]);
    fill(state_, bound_.vector());
    StepContext<D> ctx = context();
    pipeline_.run(Phase::Update, ctx);
    evaluated_ = false;
}

#define ULSPH_SOLVER_UPDATES(D)                                                                             \
    template void Solver<D>::update_reference();                                                            \
    template void Solver<D>::run_gradient_alone(StepContext<D>&);                                           \
    template void Solver<D>::run_update_phase();                                                            \
    template void Solver<D>::repart(const Body<D>&, BodyPart<D>,                                            \
                                    const std::function<void(State<D>&, std::array<std::vector<double>, D>&)>&);
ULSPH_SOLVER_UPDATES(2)
ULSPH_SOLVER_UPDATES(3)
#undef ULSPH_SOLVER_UPDATES

}  // namespace ulsph
