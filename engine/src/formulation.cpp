#include "formulation.hpp"

#include "body_state.hpp"
#include "ulsph/solver.hpp"

#include <algorithm>
#include <memory>
#include <stdexcept>
#include <numeric>
#include <utility>

namespace ulsph {
namespace {

/// Stages run one after another as one (the stabilized F's two passes, for ReferenceRebase).
template <int D>
class StageSequence final : public Stage<D> {
public:
    explicit StageSequence(std::vector<std::unique_ptr<Stage<D>>> stages) : stages_(std::move(stages)) {}
    std::string name() const override { return stages_.back()->name(); }
    Access access() const override {
        Access a;
        auto add = [](std::vector<Field>& to, const std::vector<Field>& from) {
            for (Field f : from)
                if (std::find(to.begin(), to.end(), f) == to.end()) to.push_back(f);
        };
        for (const auto& s : stages_) {
            const Access b = s->access();
            add(a.reads, b.reads);
            add(a.writes, b.writes);
        }
        return a;
    }
    void run(StepContext<D>& ctx) override {
        for (auto& s : stages_) s->run(ctx);
    }

private:
    std::vector<std::unique_ptr<Stage<D>>> stages_;
};

template <int D, class... Passes>
std::unique_ptr<Stage<D>> sequence() {
    std::vector<std::unique_ptr<Stage<D>>> passes;
    (passes.push_back(std::make_unique<Passes>()), ...);
    return std::make_unique<StageSequence<D>>(std::move(passes));
}

/// Hourglass control (formulation.hourglass > 0; Settings::validate allows it on a fixed reference
/// only): its pair force after the formulation's force stage.
template <int D>
void hourglass(Pipeline<D>& p, const Settings& s, bool stencil = false) {
    // The stabilized forms' F is not the plain corrected gradient the term is stable with.
    if (s.hourglass > 0.0)
        p.template emplace<HourglassForce<D>>(Phase::Evaluate, stencil, s.formulation != Formulation::Total);
}

/// Total Lagrangian (section 4): neighbours and corrections once, in the initial configuration.
template <int D>
void total_lagrangian(Pipeline<D>& p, const Settings& s, const Material& material) {
    p.template emplace<NeighbourSearch<D>>(Phase::Setup, Field::InitialPosition);
    p.template emplace<KernelCorrection<D>>(Phase::Setup, Field::InitialPosition, Field::Volume);
    p.template emplace<DeformationGradient<D>>(Phase::Evaluate);
    p.template emplace<StressUpdate<D>>(Phase::Evaluate, material);
    p.template emplace<InternalForce<D>>(Phase::Evaluate);
    hourglass(p, s);
}

/// Total Lagrangian on a lattice body: the same sums as stencils over the lattice's offsets,
/// with no neighbour lists or pair weights (ARCHITECTURE.md, "Lattice stencils").
template <int D>
void total_lagrangian_stencil(Pipeline<D>& p, const Settings& s, const Material& material) {
    p.template emplace<LatticeSetup<D>>(Phase::Setup);
    p.template emplace<StencilDeformationGradient<D>>(Phase::Evaluate);
    p.template emplace<StressUpdate<D>>(Phase::Evaluate, material);
    p.template emplace<StencilInternalForce<D>>(Phase::Evaluate);
    hourglass(p, s, true);
}

/// The updated family's Setup and Update phases (section 5): the neighbour and correction
/// stages in the reference configuration, built at set-up and rebuilt at every update, the
/// paper's Hessian correction with `hessian`, the quadratic form's own with `quadratic`.
/// `gradient` makes the formulation's F stage (the filtered reference's rebase runs a copy).
template <int D, class Gradient>
void reference_phases(Pipeline<D>& p, const Settings& s, bool hessian, bool quadratic, Gradient&& gradient) {
    const typename KernelCorrection<D>::Options corr{Field::RefPosition, Field::RefVolume, hessian, true};
    p.template emplace<ReferenceInit<D>>(Phase::Setup);
    p.template emplace<NeighbourSearch<D>>(Phase::Setup, Field::RefPosition);
    p.template emplace<KernelCorrection<D>>(Phase::Setup, corr);
    if (quadratic) p.template emplace<QuadraticCorrection<D>>(Phase::Setup);
    const bool filtered = s.reference == ReferenceKind::Filtered;
    if (filtered)
        p.template emplace<FilteredReferenceUpdate<D>>(Phase::Update);
    else
        p.template emplace<ReferenceUpdate<D>>(Phase::Update);
    p.template emplace<NeighbourSearch<D>>(Phase::Update, Field::RefPosition);
    p.template emplace<KernelCorrection<D>>(Phase::Update, corr);
    if (quadratic) p.template emplace<QuadraticCorrection<D>>(Phase::Update);
    if (filtered) p.template emplace<ReferenceRebase<D>>(Phase::Update, gradient());
}

/// The Update phase reads F with the old reference: the solver runs the Evaluate phase through
/// its F stage, the last one placed so far, before every due update.
template <int D>
void mark_gradient(Pipeline<D>& p) {
    p.set_update_inputs(p.stage_names(Phase::Evaluate).back());
}

/// Standard updated Lagrangian (section 5): F = f F^r, the stress relative to the reference.
template <int D>
void updated_lagrangian(Pipeline<D>& p, const Settings& s, const Material& material) {
    auto gradient = [] { return std::make_unique<DeformationGradient<D>>(Field::RefPosition); };
    reference_phases(p, s, false, false, gradient);
    p.add(Phase::Evaluate, gradient());
    mark_gradient(p);
    p.template emplace<StressUpdate<D>>(Phase::Evaluate, material, true);
    p.template emplace<InternalForce<D>>(Phase::Evaluate, Field::RefPosition, Field::RefVolume);
}

/// Stabilized updated Lagrangian with the paper's Hessian difference (section 6). F and the force
/// are two stages each: a distributed body exchanges f0, and the force records, between them.
template <int D>
void stabilized(Pipeline<D>& p, const Settings& s, const Material& material) {
    reference_phases(p, s, true, false, sequence<D, StabilizedIncrement<D>, StabilizedDeformationGradient<D>>);
    p.template emplace<StabilizedIncrement<D>>(Phase::Evaluate);
    p.template emplace<StabilizedDeformationGradient<D>>(Phase::Evaluate);
    mark_gradient(p);
    p.template emplace<StressUpdate<D>>(Phase::Evaluate, material, true, true);
    p.template emplace<StabilizedStressFactor<D>>(Phase::Evaluate);
    p.template emplace<StabilizedForce<D>>(Phase::Evaluate);
    hourglass(p, s);
}

/// The stabilized operator without reference updates on a lattice body (section 6.1): the paper's
/// Hessian difference on the initial reference as stencils over the lattice's offsets, the
/// CSR stages' names and passes (ARCHITECTURE.md, "Lattice stencils"). No reference fields: the
/// reference is X, V^r = V and F^r = I, so P^r = P. `exchanged`: a distributed body's part, whose
/// exchange carries Lambda' and Gamma in fields.
template <int D>
void stabilized_stencil(Pipeline<D>& p, const Settings& s, const Material& material, bool exchanged) {
    auto grids = std::make_shared<StabilizedStencilGrids<D>>();
    p.template emplace<LatticeSetup<D>>(Phase::Setup, true);
    p.template emplace<StencilStabilizedIncrement<D>>(Phase::Evaluate, grids);
    p.template emplace<StencilStabilizedDeformationGradient<D>>(Phase::Evaluate, grids);
    p.template emplace<StressUpdate<D>>(Phase::Evaluate, material, false, true);
    p.template emplace<StencilStabilizedStressFactor<D>>(Phase::Evaluate, grids, exchanged);
    p.template emplace<StencilStabilizedForce<D>>(Phase::Evaluate, grids, exchanged);
    // formulation.hourglass > 0 resolves the stabilized operator to CSR (stencil_unavailable).
    if (s.hourglass > 0.0) throw std::logic_error("stabilized_stencil: formulation.hourglass has no stencil form");
}

/// Stabilized updated Lagrangian with the quadratic Hessian difference (section 6.2).
template <int D>
void quadratic_stabilized(Pipeline<D>& p, const Settings& s, const Material& material) {
    reference_phases(p, s, false, true,
                     sequence<D, QuadraticStabilizedIncrement<D>, QuadraticStabilizedDeformationGradient<D>>);
    p.template emplace<QuadraticStabilizedIncrement<D>>(Phase::Evaluate);
    p.template emplace<QuadraticStabilizedDeformationGradient<D>>(Phase::Evaluate);
    mark_gradient(p);
    p.template emplace<StressUpdate<D>>(Phase::Evaluate, material, true, true);
    p.template emplace<QuadraticStabilizedStressFactor<D>>(Phase::Evaluate);
    p.template emplace<QuadraticStabilizedForce<D>>(Phase::Evaluate);
    hourglass(p, s);
}

/// Leap-frog time integration (section 8) with the body's constraints, then contact with its
/// rigid shapes, which acts on x^{n+1} and v^{n+1/2}.
template <int D>
Recipe<D> advance(Pipeline<D>& p, const Body<D>& body, const std::vector<Index>& internal_of_original) {
    Recipe<D> r;
    p.template emplace<Kick<D>>(Phase::Advance);
    if (!body.fixed.empty()) {
        auto& c = p.template emplace<FixedConstraint<D>>(Phase::Advance, body.fixed);
        if (!internal_of_original.empty()) c.remap(internal_of_original);
        r.constraints.push_back(&c);
    }
    for (const auto& s : body.symmetry) {
        auto& c = p.template emplace<SymmetryConstraint<D>>(Phase::Advance, s.particles, s.normal);
        if (!internal_of_original.empty()) c.remap(internal_of_original);
        r.constraints.push_back(&c);
    }
    p.template emplace<Drift<D>>(Phase::Advance);
    if (!body.shapes.empty()) r.contact = &p.template emplace<Contact<D>>(Phase::Advance, body.shapes);
    return r;
}

}  // namespace

template <int D>
Recipe<D> add_formulation_stages(Pipeline<D>& pipeline, const Settings& settings, PairLoops loops,
                                 const Material& material, const Body<D>& body,
                                 const std::vector<Index>& internal_of_original, bool distributed) {
    switch (settings.formulation) {
    case Formulation::Total:
        if (loops == PairLoops::Stencil)
            total_lagrangian_stencil(pipeline, settings, material);
        else
            total_lagrangian(pipeline, settings, material);
        break;
    case Formulation::Updated: updated_lagrangian(pipeline, settings, material); break;
    case Formulation::Stabilized:
        if (loops == PairLoops::Stencil)
            stabilized_stencil(pipeline, settings, material, distributed);
        else if (settings.hessian == HessianForm::Quadratic)
            quadratic_stabilized(pipeline, settings, material);
        else
            stabilized(pipeline, settings, material);
        break;
    }
    return advance(pipeline, body, internal_of_original);
}

template <int D>
Pipeline<D> describe_pipeline(const Body<D>& body, const Settings& settings) {
    settings.validate();
    body.validate();
    Pipeline<D> p({body_fields.begin(), body_fields.end()});
    std::vector<Index> identity(static_cast<std::size_t>(body.size()));
    std::iota(identity.begin(), identity.end(), Index(0));
    FieldStore<D> X;  // the pair loops the body would run
    X.allocate(Field::Position, body.size());
    for (Index i = 0; i < body.size(); ++i) X.vec(Field::Position).set(i, body.position[static_cast<std::size_t>(i)]);
    LatticeCells<D> cells;
    const PairLoops loops =
        resolve_pair_loops<D>(settings, std::as_const(X).vec(Field::Position), body.volume.data(), body.size(), cells);
    add_formulation_stages(p, settings, loops, make_material(settings.material), body, identity, false);
    State<D> empty;  // no particles: assemble() checks the order and allocates nothing of size
    p.assemble(empty);
    return p;
}

template Pipeline<2> describe_pipeline<2>(const Body<2>&, const Settings&);
template Pipeline<3> describe_pipeline<3>(const Body<3>&, const Settings&);
template Recipe<2> add_formulation_stages<2>(Pipeline<2>&, const Settings&, PairLoops, const Material&,
                                             const Body<2>&, const std::vector<Index>&, bool);
template Recipe<3> add_formulation_stages<3>(Pipeline<3>&, const Settings&, PairLoops, const Material&,
                                             const Body<3>&, const std::vector<Index>&, bool);

}  // namespace ulsph
