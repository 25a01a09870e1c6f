// The updated Lagrangian reference update (METHOD.md section 5), with and without the
// stabilization.
#include "support.hpp"

#include <doctest/doctest.h>

#include <cstring>
#include <memory>
#include <random>

using namespace ulsph;

namespace {

template <int D>
std::vector<double> snapshot(const Solver<D>& s) {
    std::vector<double> out;
    for (Index i = 0; i < s.size(); ++i) {
        const Eigen::Matrix3d sig = s.cauchy_stress(i);
        out.insert(out.end(), sig.data(), sig.data() + 9);
    }
    const auto f = s.state().particles.vec(Field::Force);
    for (Index i = 0; i < s.size(); ++i)
        for (int a = 0; a < D; ++a) out.push_back(f.c[a][i]);
    return out;
}

double max_rel_diff(const std::vector<double>& a, const std::vector<double>& b) {
    double scale = 0.0, d = 0.0;
    for (std::size_t k = 0; k < a.size(); ++k) scale = std::max(scale, std::abs(a[k]));
    for (std::size_t k = 0; k < a.size(); ++k) d = std::max(d, std::abs(a[k] - b[k]));
    return d / scale;
}

/// A spinning stabilized block after 11 steps with an update every 3.
std::unique_ptr<Solver<3>> spun_stabilized_block() {
    const double dx = 0.01;
    auto body = test::block<3>({8, 7, 6}, dx, 0.2);
    for (const auto& x : body.position) body.velocity.push_back(Vec<3>(10.0 * x[2], 0.0, -10.0 * x[0]));
    auto solver = std::make_unique<Solver<3>>(body, test::settings(dx, Formulation::Stabilized), 2);
    for (int k = 0; k < 11; ++k) solver->step();
    solver->evaluate();
    return solver;
}

}  // namespace

TEST_CASE("a reference update with no motion changes neither the stress nor the forces") {
    for (Formulation f : {Formulation::Updated, Formulation::Stabilized}) {
        CAPTURE(formulation_name(f));
        const double dx = 0.01;
        auto body = test::block<3>({7, 6, 6}, dx, 0.2);
        std::mt19937 rng(2);
        std::uniform_real_distribution<double> u(-0.3, 0.3);
        for (const auto& x : body.position) body.velocity.push_back(Vec<3>(u(rng), u(rng) + 5.0 * x[0], u(rng)));
        Solver<3> solver(body, test::settings(dx, f), 2);
        for (int k = 0; k < 7; ++k) solver.step();  // two updates on the way, at steps 3 and 6
        solver.update_reference();                  // the reference is now the current state
        solver.evaluate();
        const auto before = snapshot<3>(solver);
        solver.update_reference();  // no motion since the last update
        solver.evaluate();
        const auto after = snapshot<3>(solver);
        const double d = max_rel_diff(before, after);
        MESSAGE(std::string(formulation_name(f)) << ": relative change " << d);
        CHECK(d < 1e-12);
        CHECK(solver.energies().strain > 0.0);
    }
}

TEST_CASE("updating every step under an affine motion reproduces the total Lagrangian F exactly") {
    for (auto [f, ref] : {std::pair{Formulation::Updated, ReferenceKind::Current},
                          std::pair{Formulation::Stabilized, ReferenceKind::Current},
                          std::pair{Formulation::Updated, ReferenceKind::Filtered},
                          std::pair{Formulation::Stabilized, ReferenceKind::Filtered}}) {
        CAPTURE(formulation_name(f));
        CAPTURE(reference_name(ref));
        const double dx = 0.01;
        const auto body = test::block<3>({7, 6, 6}, dx, 0.2);
        Settings s = test::settings(dx, f);
        s.update_every = 1;
        s.reference = ref;
        Solver<3> solver(body, s, 2);
        Mat<3> B;
        B << 0.02, 0.01, -0.015, 0.005, -0.01, 0.02, 0.01, 0.0, 0.03;
        double worst = 0.0;
        for (int step = 1; step <= 30; ++step) {
            const Mat<3> A = Mat<3>::Identity() + step * B + 0.01 * step * step * B * B;
            test::deform<3>(solver.mutable_state(), [&](const Vec<3>& X) { return Vec<3>(A * X); });
            solver.evaluate();
            for (Index i = 0; i < solver.size(); ++i)
                worst = std::max(worst, (solver.deformation_gradient(i) - A).cwiseAbs().maxCoeff());
            solver.update_reference();
        }
        MESSAGE(std::string(formulation_name(f)) << " (" << std::string(reference_name(ref))
                                                 << " reference): worst |F - A| over 30 updates " << worst);
        CHECK(worst < 1e-12);
    }
}

TEST_CASE("linear and angular momentum are conserved with the stabilization on") {
    const double dx = 0.01;
    Solver<3> solver(test::spinning_block({8, 7, 6}, dx, 4), test::settings(dx, Formulation::Stabilized), 2);
    const auto before = test::momenta(solver);
    for (int k = 0; k < 100; ++k) solver.step();
    const auto [dP, dL] = test::momentum_change(before, test::momenta(solver));
    MESSAGE("stabilized, 100 steps, 33 updates: linear " << dP << ", angular " << dL);
    CHECK(dP < 1e-14);
    CHECK(dL < 1e-14);
}

TEST_CASE("updated and stabilized runs are bitwise identical with 1 and 2 threads") {
    for (Formulation f : {Formulation::Updated, Formulation::Stabilized}) {
        const double dx = 0.01;
        auto body = test::block<3>({8, 7, 6}, dx, 0.2);
        for (const auto& x : body.position) body.velocity.push_back(Vec<3>(10.0 * x[2], 0.0, -10.0 * x[0]));
        std::vector<std::vector<double>> runs;
        for (int threads : {1, 2}) {
            Solver<3> solver(body, test::settings(dx, f), threads);
            for (int k = 0; k < 20; ++k) solver.step();
            solver.evaluate();
            runs.push_back(snapshot<3>(solver));
        }
        CHECK(std::memcmp(runs[0].data(), runs[1].data(), runs[0].size() * sizeof(double)) == 0);
    }
}

TEST_CASE("stabilized: the stages' once-per-reference records equal records packed afresh, after updates") {
    // 11 steps with an update every 3: the pipeline's stages packed x^r, V^r and l at the last
    // update and reused them since; stages made now pack everything from the state. Same bits.
    const auto spun = spun_stabilized_block();
    const Solver<3>& solver = *spun;
    CHECK(solver.state().reference_generation == 4);  // set-up and the updates at steps 3, 6, 9
    State<3> fresh = solver.state();
    fresh.stress_record = AlignedBuffer();
    ThreadPool pool(1);
    StepContext<3> ctx{fresh, pool, solver.settings()};
    StabilizedDeformationGradient<3>().run(ctx);
    StressUpdate<3>(make_material(solver.settings().material), true, true).run(ctx);
    StabilizedForce<3>().run(ctx);
    for (Field f : {Field::DefGrad, Field::Piola, Field::Force}) {
        const int comps = f == Field::Force ? 3 : 9;
        for (int a = 0; a < comps; ++a)
            CHECK(std::memcmp(fresh.particles.component(f, a), solver.state().particles.component(f, a),
                              sizeof(double) * std::size_t(fresh.n)) == 0);
    }
}

TEST_CASE("stress stage: the SIMD kernel and its scalar twin (simd = false) agree to 1e-13 after updates") {
    const auto spun = spun_stabilized_block();
    const Solver<3>& solver = *spun;
    State<3> twin = solver.state();
    ThreadPool pool(2);
    StepContext<3> ctx{twin, pool, solver.settings()};
    StressUpdate<3>(make_material(solver.settings().material), true, true, false).run(ctx);
    // Relative to the size of each particle's terms, mu |F| (V^0/V^r) |F^r| (times |L| for Lambda):
    // the spinning block barely strains, so P is a small difference of them (kappa (J - 1) with
    // J - 1 cancelling), and both forms round the terms.
    const auto& ps = twin.particles;
    const double mu = solver.settings().material.shear_modulus;
    for (Field f : {Field::Piola, Field::StressCorrection}) {
        double worst = 0.0;
        bool differ = false;
        for (Index i = 0; i < twin.n; ++i) {
            double scale = mu * ps.mat(Field::DefGrad).get(i).norm() * ps.mat(Field::RefDefGrad).get(i).norm() *
                           ps.scalar(Field::Volume)[i] / ps.scalar(Field::RefVolume)[i];
            if (f == Field::StressCorrection) scale *= ps.mat(Field::Correction).get(i).norm();
            const Mat<3> d = solver.state().particles.mat(f).get(i) - ps.mat(f).get(i);
            worst = std::max(worst, d.cwiseAbs().maxCoeff() / scale);
            differ = differ || d != Mat<3>::Zero();
        }
        MESSAGE(std::string(field_info(f).name), ": SIMD against the twin ", worst, " of the terms");
        CHECK(differ);  // the twin ran: its round-off differs
        CHECK(worst < 1e-13);
    }
}

TEST_CASE("stabilized: the first evaluation after an update takes F = F^r exactly, and sees positions moved by hand") {
    const double dx = 0.01;
    auto body = test::block<3>({7, 6, 6}, dx, 0.2);
    for (const auto& x : body.position) body.velocity.push_back(Vec<3>(0.0, 5.0 * x[0], 0.0));
    Solver<3> solver(body, test::settings(dx, Formulation::Stabilized), 2);
    for (int k = 0; k < 4; ++k) solver.step();
    solver.update_reference();
    solver.evaluate();
    const auto& ps = solver.state().particles;
    auto same = [&](Field a, Field b) {
        for (int k = 0; k < 9; ++k)
            if (std::memcmp(ps.component(a, k), ps.component(b, k), sizeof(double) * std::size_t(solver.size())) != 0)
                return false;
        return true;
    };
    CHECK(solver.state().positions_at_reference);
    CHECK(same(Field::DefGrad, Field::RefDefGrad));
    CHECK(ps.mat(Field::IncDefGrad0).get(5) == Mat<3>::Identity());
    // Moving one particle without a drift (as the time-step bound does): the passes run again.
    solver.mutable_state().particles.vec(Field::Position).c[1][7] += 1e-6 * dx;
    ThreadPool pool(1);
    StepContext<3> ctx{solver.mutable_state(), pool, solver.settings()};
    StabilizedIncrement<3>().run(ctx);  // pass 1 (f0), then pass 2 (F), as the Evaluate phase runs them
    StabilizedDeformationGradient<3>().run(ctx);
    CHECK(!same(Field::DefGrad, Field::RefDefGrad));
    CHECK(ps.mat(Field::IncDefGrad0).get(5) != Mat<3>::Identity());
}

TEST_CASE("an updated Lagrangian reference that loses its neighbours is reported, not used") {
    const double dx = 0.01;
    auto body = test::block<3>({5, 5, 5}, dx);
    Solver<3> solver(body, test::settings(dx, Formulation::Updated), 1);
    // Tear a corner particle far away from the body, then update the reference.
    const Index victim = solver.internal(0);
    solver.mutable_state().particles.vec(Field::Position).c[0][victim] += 1.0;
    try {
        solver.update_reference();
        FAIL("expected a SimulationFailure");
    } catch (const SimulationFailure& f) {
        CHECK(f.particle() == 0);
        CHECK(std::string(f.what()).find("reference configuration") != std::string::npos);
    }
}

TEST_CASE("filtered reference: F and the stress are continuous across an update, momentum is conserved") {
    const double dx = 0.01;
    Settings s = test::settings(dx, Formulation::Stabilized);
    s.reference = ReferenceKind::Filtered;
    Solver<3> solver(test::spinning_block({7, 6, 6}, dx, 8), s, 2);
    const auto start = test::momenta(solver);
    for (int k = 0; k < 40; ++k) solver.step();
    solver.evaluate();
    // The reference now differs from the positions: an update must leave F (so the stress) as it is.
    std::vector<Mat<3>> before;
    double moved = 0.0;
    for (Index i = 0; i < solver.size(); ++i) {
        before.push_back(solver.deformation_gradient(i));
        moved = std::max(moved, (solver.position(i) - solver.state().particles.vec(Field::RefPosition).get(i)).norm());
    }
    solver.update_reference();
    solver.evaluate();
    double jump = 0.0;
    for (Index i = 0; i < solver.size(); ++i)
        jump = std::max(jump, (solver.deformation_gradient(i) - before[static_cast<std::size_t>(i)]).cwiseAbs().maxCoeff());
    const auto [dP, dL] = test::momentum_change(start, test::momenta(solver));
    MESSAGE("filtered: |x - x^r| up to " << moved / dx << " dx before the update; |F jump| " << jump
                                        << "; momentum change linear " << dP << ", angular " << dL);
    CHECK(moved > 1e-4 * dx);
    CHECK(jump < 1e-12);
    CHECK(dP < 1e-13);
    CHECK(dL < 1e-13);
}

TEST_CASE("update_every = 0 never updates the reference and equals a period longer than the run") {
    const double dx = 0.01;
    auto body = test::block<3>({6, 5, 4}, dx, 0.2);
    for (const auto& x : body.position) body.velocity.push_back(Vec<3>(10.0 * x[2], 0.0, -10.0 * x[0]));
    std::vector<std::vector<double>> runs;
    for (int every : {0, 1000000}) {
        auto settings = test::settings(dx, Formulation::Stabilized);
        settings.set("formulation.update_every", std::int64_t{every});
        Solver<3> solver(body, settings, 1);
        for (int k = 0; k < 12; ++k) solver.step();
        CHECK(solver.reference_updates() == 0);
        solver.evaluate();
        runs.push_back(snapshot<3>(solver));
    }
    CHECK(std::memcmp(runs[0].data(), runs[1].data(), runs[0].size() * sizeof(double)) == 0);
    ulsph::Settings s;
    CHECK_THROWS_WITH(s.set("formulation.update_every", std::int64_t{-1}),
                      doctest::Contains("an integer from 0 (never) to 1000000"));
}

TEST_CASE("an update costs one Evaluate plus its power iterations, update_energy adds one and changes nothing else") {
    const double dx = 0.01;
    auto body = test::block<2>({10, 8}, dx);
    for (const auto& x : body.position) body.velocity.push_back(Vec<2>(3.0 * x[1], -2.0 * x[0]));
    std::vector<std::vector<double>> runs;
    for (bool measured : {false, true}) {
        Settings s = test::settings(dx, Formulation::Stabilized);
        s.update_energy = measured;
        s.power_tolerance = 0.0;  // every update runs all power_iterations
        Solver<2> solver(body, s, 1);
        // Set-up: one Evaluate, then 30 power iterations from a fresh vector.
        CHECK(solver.evaluations() == 31);
        const std::int64_t e0 = solver.evaluations(), g0 = solver.gradient_evaluations();
        const int steps = 30;
        for (int k = 0; k < steps; ++k) solver.step();
        solver.evaluate();
        const std::int64_t updates = solver.reference_updates();
        CHECK(updates == 10);
        // The states of steps 1..30 are evaluated once each (the set-up's covers step 0), with
        // the new reference at an update, which adds its power iterations, and the old
        // reference's whole Evaluate only when its energy is measured (else its F stage alone).
        CHECK(solver.evaluations() - e0 == steps + updates * (s.power_iterations + (measured ? 1 : 0)));
        CHECK(solver.gradient_evaluations() - g0 == (measured ? 0 : updates));
        if (measured) CHECK(solver.update_energy() != 0.0);
        else CHECK(solver.update_energy() == 0.0);
        const auto x = solver.state().particles.vec(Field::Position);
        std::vector<double> xs;
        for (Index i = 0; i < solver.size(); ++i)
            for (int a = 0; a < 2; ++a) xs.push_back(x.c[a][i]);
        runs.push_back(xs);
    }
    // Measuring the update's energy changes nothing else, bit for bit.
    CHECK(std::memcmp(runs[0].data(), runs[1].data(), runs[0].size() * sizeof(double)) == 0);
}

TEST_CASE("the power tolerance: an update bound stops after one iteration while the operator is steady") {
    const double dx = 0.01;
    auto body = test::block<2>({10, 8}, dx);
    for (const auto& x : body.position) body.velocity.push_back(Vec<2>(0.01 * x[1], 0.0));
    Settings s = test::settings(dx, Formulation::Stabilized);
    Solver<2> solver(body, s, 1);
    const std::int64_t e0 = solver.evaluations();
    for (int k = 0; k < 30; ++k) solver.step();
    solver.evaluate();
    // A nearly rigid, slow motion leaves the highest frequency where it was: one iteration each.
    CHECK(solver.power_estimates().size() == 1);
    CHECK(solver.evaluations() - e0 == 30 + solver.reference_updates());
}
