// Momentum and energy of free bodies under leap-frog with total Lagrangian forces, and the forces
// of every formulation as minus the derivative of the discrete strain energy.
#include "support.hpp"

#include <doctest/doctest.h>

#include <random>

using namespace ulsph;

TEST_CASE("linear and angular momentum of a free body are conserved to round-off over 100 steps") {
    const double dx = 0.01;
    auto body = test::block<3>({9, 8, 7}, dx, 0.2);
    std::mt19937 rng(5);
    std::uniform_real_distribution<double> u(-0.5, 0.5);
    const Vec<3> omega(3.0, -2.0, 5.0), centre(0.04, 0.035, 0.03);
    for (auto& x : body.position) x -= centre;
    for (const auto& x : body.position) body.velocity.push_back(omega.cross(x) + Vec<3>(u(rng), u(rng), u(rng)));
    Solver<3> solver(body, test::settings(dx), 2);
    const test::Momenta m0 = test::momenta(solver);
    for (int s = 0; s < 100; ++s) solver.step();
    const auto [dP, dL] = test::momentum_change(m0, test::momenta(solver));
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

namespace {

/// Force = -dE/dx by central differences of the strain energy, E = sum_i V0_i Psi(F_i), at a
/// jittered, smoothly deformed state with particle noise (the reference is the initial one).
template <int D>
double force_vs_energy_derivative(Settings s, std::array<int, D> n) {
    const double dx = s.spacing;
    Solver<D> solver(test::block<D>(n, dx, 0.2), s, 1);
    std::mt19937 rng(3);
    std::uniform_real_distribution<double> u(-0.03 * dx, 0.03 * dx);
    test::deform<D>(solver.mutable_state(), [&](const Vec<D>& X) {
        Vec<D> y = X;
        y[0] += 0.08 * X[D - 1] + 3.0 * X[0] * X[1];
        y[1] -= 0.05 * X[0];
        for (int a = 0; a < D; ++a) y[a] += u(rng);
        return y;
    });
    solver.evaluate();
    std::vector<Vec<D>> force;  // a copy: every evaluate() below overwrites the field
    double worst = 0.0, scale = 0.0;
    for (Index i = 0; i < solver.size(); ++i) {
        force.push_back(solver.state().particles.vec(Field::Force).get(i));
        scale = std::max(scale, force.back().norm());
    }
    const double delta = 1e-5 * dx;
    for (Index i = 0; i < solver.size(); i += 5) {
        for (int a = 0; a < D; ++a) {
            const double f = force[static_cast<std::size_t>(i)][a];
            double e[2];
            for (int side = 0; side < 2; ++side) {
                solver.mutable_state().particles.vec(Field::Position).c[a][i] += side ? -2.0 * delta : delta;
                solver.evaluate();
                e[side] = solver.energies().strain;
            }
            solver.mutable_state().particles.vec(Field::Position).c[a][i] += delta;
            worst = std::max(worst, std::abs(f + (e[0] - e[1]) / (2.0 * delta)) / scale);
        }
    }
    return worst;
}

}  // namespace

TEST_CASE("forces are minus the derivative of the discrete strain energy (every formulation and form)") {
    const double dx = 0.01;
    Settings tl = test::settings(dx);
    Settings ul = test::settings(dx, Formulation::Updated);
    Settings paper = test::settings(dx, Formulation::Stabilized);
    Settings quad = test::settings(dx, Formulation::Stabilized);
    quad.eta = 1.5;
    quad.hessian = HessianForm::Quadratic;
    for (const Settings* s : {&tl, &ul, &paper, &quad}) {
        const double e2 = force_vs_energy_derivative<2>(*s, {9, 8});
        const double e3 = force_vs_energy_derivative<3>(*s, {5, 5, 4});
        const std::string name = std::string(formulation_name(s->formulation)) + " (" + hessian_name(s->hessian) + ")";
        MESSAGE(name << ": |force + dE/dx| / max |force| "
                                                 << e2 << " (2-D), " << e3 << " (3-D)");
        CHECK(e2 < 1e-8);  // observed 1e-10 to 3e-10: the O(delta^2) error of the differences
        CHECK(e3 < 1e-8);
    }
}
