// The pipeline holds only the stages and fields a scene needs, and names the stage that reads
// a field nobody writes.
#include "support.hpp"

#include <doctest/doctest.h>

#include <algorithm>

using namespace ulsph;

namespace {

struct ReadsHessian final : Stage<3> {
    std::string name() const override { return "needs_reference"; }
    Access access() const override { return {{Field::RefPosition}, {Field::Force}}; }
    void run(StepContext<3>&) override {}
};

bool contains(const std::vector<Field>& v, Field f) { return std::find(v.begin(), v.end(), f) != v.end(); }

}  // namespace

TEST_CASE("a stage reading a field that no earlier stage writes is named") {
    Pipeline<3> p({Field::Position});
    p.emplace<ReadsHessian>(Phase::Evaluate);
    State<3> s;
    s.n = 10;
    CHECK_THROWS_WITH_AS(p.assemble(s),
                         "pipeline: stage 'needs_reference' reads field 'reference_position', which no earlier "
                         "stage writes",
                         std::logic_error);
}

TEST_CASE("a total Lagrangian run allocates no updated-Lagrangian fields and nothing per step") {
    const double dx = 0.01;
    auto body = test::block<3>({6, 6, 6}, dx);
    for (const auto& x : body.position) body.velocity.push_back(Vec<3>(x[1], 0.0, 0.0) * 10.0);
    Solver<3> solver(body, test::settings(dx), 2);
    const auto fields = solver.state().particles.allocated();
    CHECK(!contains(fields, Field::RefPosition));
    CHECK(!contains(fields, Field::RefVolume));
    CHECK(!contains(fields, Field::RefDefGrad));
    CHECK(contains(fields, Field::DefGrad));
    CHECK(solver.pipeline().empty(Phase::Update));
    const auto setup = solver.pipeline().stage_names(Phase::Setup);
    CHECK(setup == std::vector<std::string>{"neighbour_search", "kernel_correction"});
    // No fixed or symmetry particles: no constraint stages.
    CHECK(solver.pipeline().stage_names(Phase::Advance) == std::vector<std::string>{"kick", "drift"});
    solver.step();
    const std::size_t bytes = solver.bytes();
    const double* F = solver.state().particles.component(Field::DefGrad, 0);
    const NeighbourIndex* idx = solver.state().neighbours.indices.data();
    for (int k = 0; k < 20; ++k) solver.step();
    CHECK(solver.bytes() == bytes);
    CHECK(solver.state().particles.component(Field::DefGrad, 0) == F);
    CHECK(solver.state().neighbours.indices.data() == idx);
    // The neighbour search and the corrections ran once.
    for (const auto& t : solver.pipeline().timings())
        if (t.name == "neighbour_search" || t.name == "kernel_correction") CHECK(t.calls == 1);
}

TEST_CASE("fixed particles get a constraint stage and stay at X") {
    const double dx = 0.01;
    auto body = test::block<3>({5, 5, 8}, dx);
    for (std::size_t k = 0; k < body.position.size(); ++k) {
        body.velocity.push_back(Vec<3>(1.0, 0.0, 0.0));
        if (body.position[k][2] < 0.5 * dx) body.fixed.push_back(static_cast<Index>(k));
    }
    Solver<3> solver(body, test::settings(dx), 2);
    const auto adv = solver.pipeline().stage_names(Phase::Advance);
    CHECK(std::find(adv.begin(), adv.end(), "fixed_constraint") != adv.end());
    for (int k = 0; k < 30; ++k) solver.step();
    for (Index k : body.fixed) {
        const Index i = solver.internal(k);
        CHECK((solver.position(i) - body.position[static_cast<std::size_t>(k)]).norm() == 0.0);
    }
    // The free top moved.
    const Index top = solver.internal(static_cast<Index>(body.position.size()) - 1);
    CHECK(solver.position(top)[0] - solver.initial_position(top)[0] > 0.5 * solver.time());
}
