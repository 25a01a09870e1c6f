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
    for (PairLoops loops : {PairLoops::Csr, PairLoops::Stencil}) {
    INFO(pair_loops_name(loops));
    Settings settings = test::settings(dx);
    settings.pair_loops = loops;
    Solver<3> solver(body, settings, 2);
    const auto fields = solver.state().particles.allocated();
    CHECK(!contains(fields, Field::RefPosition));
    CHECK(!contains(fields, Field::RefVolume));
    CHECK(!contains(fields, Field::RefDefGrad));
    CHECK(contains(fields, Field::DefGrad));
    CHECK(solver.pipeline().empty(Phase::Update));
    const auto setup = solver.pipeline().stage_names(Phase::Setup);
    // The lattice stencil: one set-up stage and no pair data.
    CHECK(setup == (loops == PairLoops::Csr ? std::vector<std::string>{"neighbour_search", "kernel_correction"}
                                            : std::vector<std::string>{"lattice_correction"}));
    if (loops == PairLoops::Stencil) CHECK(solver.state().pairs.allocated().empty());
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
        if (t.name == "neighbour_search" || t.name == "kernel_correction" || t.name == "lattice_correction")
            CHECK(t.calls == 1);
    }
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

namespace {

/// A particle-wise stage for the grouping test: y_i = a y_i + b, by ranges (or not).
struct Affine final : Stage<2> {
    Affine(std::string n, double a, double b, bool ranges) : name_(std::move(n)), a_(a), b_(b), ranges_(ranges) {}
    std::string name() const override { return name_; }
    Access access() const override { return {{Field::Mass}, {Field::Mass}}; }
    void run(StepContext<2>& ctx) override {
        ctx.pool.for_ranges(ctx.state.n, [&](Index b, Index e) { run_range(ctx, b, e); });
        ++whole_runs;
    }
    bool by_ranges() const override { return ranges_; }
    void run_range(StepContext<2>& ctx, Index begin, Index end) override {
        double* y = ctx.state.particles.scalar(Field::Mass);
        for (Index i = begin; i < end; ++i) y[i] = a_ * y[i] + b_;
    }
    void after_ranges(StepContext<2>&) override { ++afters; }
    std::string name_;
    double a_, b_;
    bool ranges_;
    int whole_runs = 0, afters = 0;
};

}  // namespace

TEST_CASE("consecutive by-ranges stages run as one loop, with the results of one after another") {
    for (int threads : {1, 2}) {
        std::vector<std::vector<double>> results;
        for (bool ranges : {true, false}) {
            Pipeline<2> p({Field::Mass});
            auto& s1 = p.emplace<Affine>(Phase::Advance, "first", 1.5, 0.25, ranges);
            auto& s2 = p.emplace<Affine>(Phase::Advance, "second", 0.5, -1.0, ranges);
            auto& s3 = p.emplace<Affine>(Phase::Advance, "apart", 3.0, 0.0, false);
            State<2> st;
            st.n = 1000;
            st.particles.allocate(Field::Mass, st.n);
            for (Index i = 0; i < st.n; ++i) st.particles.scalar(Field::Mass)[i] = 0.001 * double(i) - 0.3;
            p.assemble(st);
            ThreadPool pool(threads);
            Settings settings;
            StepContext<2> ctx{st, pool, settings};
            for (int k = 0; k < 3; ++k) p.run(Phase::Advance, ctx);
            results.emplace_back(st.particles.scalar(Field::Mass), st.particles.scalar(Field::Mass) + st.n);
            // Grouped: neither runs on its own, each is told after every loop; the group has the time.
            CHECK(s1.whole_runs == (ranges ? 0 : 3));
            CHECK(s2.whole_runs == (ranges ? 0 : 3));
            CHECK(s1.afters == (ranges ? 3 : 0));
            CHECK(s3.whole_runs == 3);
            const auto t = p.timings();
            const bool grouped = std::any_of(t.begin(), t.end(), [](const StageTiming& x) {
                return x.name == "first+second" && x.calls == 3;
            });
            CHECK(grouped == ranges);
            for (const auto& x : t)
                if (x.name == "first" || x.name == "second") CHECK(x.calls == 3);
        }
        CHECK(results[0] == results[1]);
    }
}

TEST_CASE("a constraint on a range of particles is the constraint on the whole set, chunk by chunk") {
    std::vector<Index> held{41, 3, 17, 3, 250, 99, 0};
    FixedConstraint<2> fixed(held);
    SymmetryConstraint<2> sym(held, Vec<2>(1.0, 2.0));
    for (const Constraint<2>* c : {static_cast<const Constraint<2>*>(&fixed), static_cast<const Constraint<2>*>(&sym)}) {
        FieldStore<2> whole, parts;
        whole.allocate(Field::Velocity, 300);
        parts.allocate(Field::Velocity, 300);
        for (Index i = 0; i < 300; ++i) {
            whole.vec(Field::Velocity).set(i, Vec<2>(0.3 + 0.01 * double(i), -0.7));
            parts.vec(Field::Velocity).set(i, Vec<2>(0.3 + 0.01 * double(i), -0.7));
        }
        c->constrain(whole.vec(Field::Velocity));
        for (Index b = 0; b < 300; b += 64) c->constrain(parts.vec(Field::Velocity), b, std::min<Index>(b + 64, 300));
        for (int a = 0; a < 2; ++a)
            for (Index i = 0; i < 300; ++i) CHECK(whole.vec(Field::Velocity).c[a][i] == parts.vec(Field::Velocity).c[a][i]);
        CHECK(whole.vec(Field::Velocity).get(3)[0] != 0.3 + 0.03);  // the held particles did change
    }
}
