// Momentum and energy of free bodies under leap-frog with total Lagrangian forces.
#include "support.hpp"

#include <doctest/doctest.h>

#include <random>

using namespace ulsph;

namespace {

struct Momenta {
    Vec<3> linear = Vec<3>::Zero(), angular = Vec<3>::Zero();
    double linear_scale = 0.0, angular_scale = 0.0;
};

/// Linear and angular momentum from the state's x and v: after a leap-frog step these are
/// x^{n+1} and v^{n+1/2}, for which sum m x (x) v is conserved exactly by a force set with
/// zero net force and zero net torque.
Momenta momenta(const State<3>& s) {
    Momenta m;
    const auto x = s.particles.vec(Field::Position);
    const auto v = s.particles.vec(Field::Velocity);
    const double* mass = s.particles.scalar(Field::Mass);
    for (Index i = 0; i < s.n; ++i) {
        m.linear += mass[i] * v.get(i);
        m.angular += mass[i] * x.get(i).cross(v.get(i));
        m.linear_scale += mass[i] * v.get(i).norm();
        m.angular_scale += mass[i] * x.get(i).norm() * v.get(i).norm();
    }
    return m;
}

}  // namespace

TEST_CASE("linear and angular momentum of a free body are conserved to round-off over 100 steps") {
    const double dx = 0.01;
    auto body = test::block<3>({9, 8, 7}, dx, 0.2);
    std::mt19937 rng(5);
    std::uniform_real_distribution<double> u(-0.5, 0.5);
    const Vec<3> omega(3.0, -2.0, 5.0), centre(0.04, 0.035, 0.03);
    for (auto& x : body.position) x -= centre;
    for (const auto& x : body.position) body.velocity.push_back(omega.cross(x) + Vec<3>(u(rng), u(rng), u(rng)));
    Solver<3> solver(body, test::settings(dx), 2);
    const Momenta m0 = momenta(solver.state());
    for (int s = 0; s < 100; ++s) solver.step();
    const Momenta m1 = momenta(solver.state());
    const double dP = (m1.linear - m0.linear).norm() / m0.linear_scale;
    const double dL = (m1.angular - m0.angular).norm() / m0.angular_scale;
    MESSAGE("relative momentum change after 100 steps: linear " << dP << ", angular " << dL);
    CHECK(dP < 1e-14);
    CHECK(dL < 1e-14);
    // The body did deform: the test is not trivially satisfied by a rigid motion.
    solver.evaluate();
    CHECK(solver.energies().strain > 1e-6 * solver.energies().kinetic);
}

TEST_CASE("total energy of a free elastic vibration drifts below 0.15% over one period") {
    const double dx = 0.01;
    const int nx = 16;
    auto body = test::block<3>({nx, 4, 4}, dx);
    const double L = nx * dx;
    const double v0 = 0.5;
    // First free-free axial mode of a bar: v_x = v0 cos(pi X / L).
    for (const auto& x : body.position)
        body.velocity.push_back(Vec<3>(v0 * std::cos(std::numbers::pi * (x[0] + 0.5 * dx) / L), 0.0, 0.0));
    Settings s = test::settings(dx);
    Solver<3> solver(body, s, 2);
    const double E = 9.0 * s.material.bulk_modulus * s.material.shear_modulus /
                     (3.0 * s.material.bulk_modulus + s.material.shear_modulus);
    const double period = 2.0 * L / std::sqrt(E / s.material.density);
    solver.evaluate();
    const double e0 = solver.energies().total();
    double worst = 0.0, max_strain = 0.0;
    while (solver.time() < period) {
        solver.step();
        solver.evaluate();
        const Energies e = solver.energies();
        worst = std::max(worst, std::abs(e.total() - e0) / e0);
        max_strain = std::max(max_strain, e.strain);
    }
    MESSAGE("steps " << solver.steps() << ", worst relative energy error " << worst);
    CHECK(worst < 1.5e-3);  // observed 8.5e-4: the leap-frog error at cfl 0.3
    CHECK(max_strain > 0.3 * e0);  // energy really went into strain and back
}
