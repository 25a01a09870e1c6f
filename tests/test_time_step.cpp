// The time step that follows the operator in use, and distortion-triggered reference updates
// (METHOD.md section 6.3).
#include "support.hpp"

#include <doctest/doctest.h>

#include <cmath>
#include <random>

using namespace ulsph;

namespace {

/// A 2-D block with a rough initial velocity field, run without reference updates.
struct Outcome {
    bool failed = false;
    double energy_change = 0.0;  ///< relative change of total energy
    double dt_factor = 1.0;
};

Outcome rough_block(double eta, TimeStepControl control, int steps) {
    const double dx = 0.01;
    auto body = test::block<2>({12, 10}, dx);
    std::mt19937 rng(5);
    std::uniform_real_distribution<double> u(-0.2, 0.2);
    for (std::size_t i = 0; i < body.position.size(); ++i) body.velocity.push_back(Vec<2>(u(rng), u(rng)));
    Settings s = test::settings(dx, Formulation::Stabilized);
    s.eta = eta;
    s.update_every = 1000000;
    s.dt_control = control;
    Outcome o;
    Solver<2> solver(body, s, 1);
    o.dt_factor = solver.dt() / solver.cfl_time_step();
    solver.evaluate();
    const double e0 = solver.energies().total();
    try {
        for (int k = 0; k < steps; ++k) solver.step();
        solver.evaluate();
        o.energy_change = std::abs(solver.energies().total() - e0) / e0;
    } catch (const SimulationFailure&) {
        o.failed = true;
    }
    if (!std::isfinite(o.energy_change)) o.failed = true;
    return o;
}

}  // namespace

TEST_CASE("a strong stabilization blows up at the CFL step and runs stably at the operator's bound") {
    const Outcome cfl = rough_block(5.0, TimeStepControl::Cfl, 400);
    const Outcome op = rough_block(5.0, TimeStepControl::Operator, 400);
    MESSAGE("eta = 5: CFL step " << std::string(cfl.failed ? "failed" : "ran") << " (energy change " << cfl.energy_change
                                 << "); operator bound: dt = " << op.dt_factor << " x CFL, energy change " << op.energy_change);
    CHECK((cfl.failed || cfl.energy_change > 1.0));
    CHECK_FALSE(op.failed);
    CHECK(op.dt_factor < 1.0);
    // A rough field keeps its energy mostly in the highest modes, whose leap-frog energy error at
    // half the stability limit is of order (omega dt)^2 / 8: 1.2% here, bounded, not growing.
    CHECK(op.energy_change < 0.03);
    // The plain operator is well inside the bound: the CFL step is kept.
    CHECK(rough_block(0.3, TimeStepControl::Operator, 1).dt_factor == 1.0);
}

TEST_CASE("the power iteration finds the highest frequency of a lattice: 2 / omega_max against the CFL step") {
    const double dx = 0.01;
    Solver<2> solver(test::block<2>({16, 16}, dx), test::settings(dx), 1);
    // The plain corrected operator on a lattice, measured at 30 iterations at set-up; a further
    // 100 iterations must not raise it by more than 1% (it is converged), and the limit must lie
    // between 0.5 and 3 CFL numbers (the dilatational wave at the grid's highest wavenumber).
    const double c_max = solver.stable_time_step() / solver.cfl_time_step() * solver.settings().cfl;
    const double lambda = solver.max_eigenvalue(100);
    const double c_max_100 = 2.0 / std::sqrt(lambda) / solver.cfl_time_step() * solver.settings().cfl;
    MESSAGE("effective CFL limit " << c_max << " (30 iterations), " << c_max_100 << " (130)");
    CHECK(c_max_100 <= c_max * 1.0001);
    CHECK(c_max_100 > 0.99 * c_max);
    CHECK(c_max > 0.5);
    CHECK(c_max < 3.0);
}

TEST_CASE("distortion-triggered updates: the reference is refreshed when max |f - I| passes update_strain") {
    const double dx = 0.01;
    auto body = test::block<2>({10, 8}, dx);
    for (const auto& x : body.position) body.velocity.push_back(Vec<2>(2.0 * x[1], -1.0 * x[0]));
    for (double threshold : {0.0, 1e-3}) {
        Settings s = test::settings(dx, Formulation::Updated);
        s.update_every = 1000000;
        s.update_strain = threshold;
        Solver<2> solver(body, s, 1);
        double worst = 0.0;
        for (int k = 0; k < 300; ++k) {
            solver.step();
            solver.evaluate();
            worst = std::max(worst, solver.max_incremental_strain());
        }
        MESSAGE("update_strain " << threshold << ": " << solver.reference_updates() << " updates, largest |f - I| " << worst);
        if (threshold == 0.0) {
            CHECK(solver.reference_updates() == 0);
        } else {
            CHECK(solver.reference_updates() > 5);
            // An update follows the step that crossed the threshold: one step's increment above it at most.
            CHECK(worst < 1.5 * threshold);
        }
    }
}

TEST_CASE("a changing time step keeps the leap-frog second order: energy of a free vibration") {
    const double dx = 0.01;
    auto body = test::block<2>({12, 4}, dx);
    for (const auto& x : body.position) body.velocity.push_back(Vec<2>(0.0, 0.5 * std::sin(3.14159 * x[0] / 0.11)));
    Settings s = test::settings(dx, Formulation::Stabilized);
    s.eta = 4.0;  // shrinks dt below the CFL step at set-up and keeps adjusting it at updates
    Solver<2> solver(body, s, 1);
    solver.evaluate();
    const double e0 = solver.energies().total();
    double t_changes = 0.0, last_dt = solver.dt();
    for (int k = 0; k < 600; ++k) {
        solver.step();
        if (solver.dt() != last_dt) ++t_changes;
        last_dt = solver.dt();
    }
    solver.evaluate();
    const double drift = std::abs(solver.energies().total() - e0) / e0;
    MESSAGE(t_changes << " changes of dt in 600 steps, energy drift " << drift);
    CHECK(t_changes > 10);
    CHECK(drift < 0.01);
}
