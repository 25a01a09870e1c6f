// What a run reports, on cases with a known answer: the Cauchy stress, strain energy and frame
// arrays of a homogeneous deformation for both laws in 2-D and 3-D, the CFL time step, the
// symmetry constraint and the zero-energy-mode indicator.
#include "closed_forms.hpp"
#include "support.hpp"

#include "ulsph/runner.hpp"

#include <doctest/doctest.h>

#include <algorithm>
#include <random>

using namespace ulsph;

namespace {

/// Closed form of the scene material for F = diag(l, 1, 1) or F = I + g e1 (x) e2.
test::Expected expected_for(const Settings& s, bool shear, double amount) {
    const double mu = s.material.shear_modulus, kappa = s.material.bulk_modulus;
    if (s.material.model == MaterialModel::NeoHookean)
        return shear ? test::ni_shear(mu, kappa, amount) : test::ni_uniaxial(mu, kappa, amount);
    return shear ? test::cn_shear(mu, kappa, amount) : test::cn_uniaxial(mu, kappa, amount);
}

template <int D>
void homogeneous_outputs(std::array<int, D> n, MaterialModel model, bool shear, double amount) {
    const double dx = 0.01;
    const auto body = test::block<D>(n, dx, 0.2);
    Settings s = test::settings(dx);
    s.material.model = model;
    Solver<D> solver(body, s, 2);
    Mat<D> A = Mat<D>::Identity();
    if (shear) A(0, 1) = amount;
    else A(0, 0) = amount;
    test::deform<D>(solver.mutable_state(), [&](const Vec<D>& X) { return Vec<D>(A * X); });
    solver.evaluate();
    const test::Expected e = expected_for(s, shear, amount);
    const double mu = s.material.shear_modulus;
    double worst_sigma = 0.0;
    for (Index i = 0; i < solver.size(); ++i)
        worst_sigma = std::max(worst_sigma, (solver.cauchy_stress(i) - e.sigma).cwiseAbs().maxCoeff() / mu);
    CHECK(worst_sigma < 1e-13);

    double volume = 0.0;
    for (double v : body.volume) volume += v;
    const double strain = solver.energies().strain;
    CHECK(std::abs(strain - volume * e.psi) < 1e-14 * volume * mu);
    CHECK(solver.energies().kinetic == 0.0);

    // The frame arrays: J, von Mises, sigma_zz and the displacement, by body index.
    const FrameData f = frame_of<D>(solver, std::vector<double>(static_cast<std::size_t>(solver.size()), 0.0));
    auto array = [&](const std::string& name) -> const FrameData::Array& {
        for (const auto& a : f.arrays)
            if (a.name == name) return a;
        FAIL("no frame array " << name);
        throw 0;
    };
    const double vm = kernels::von_mises(e.sigma(0, 0), e.sigma(1, 1), e.sigma(2, 2), e.sigma(0, 1), e.sigma(1, 2),
                                         e.sigma(2, 0));
    CHECK(vm > 0.01 * mu);
    double worst_J = 0.0, worst_vm = 0.0, worst_szz = 0.0, worst_u = 0.0;
    for (Index k = 0; k < f.points; ++k) {
        const std::size_t q = static_cast<std::size_t>(k);
        worst_J = std::max(worst_J, std::abs(array("J").values[q] - A.determinant()));
        worst_vm = std::max(worst_vm, std::abs(array("von_mises").values[q] - vm) / mu);
        worst_szz = std::max(worst_szz, std::abs(array("sigma_zz").values[q] - e.sigma(2, 2)) / mu);
        const Vec<D> X = body.position[static_cast<std::size_t>(f.id[q])];
        const Vec<D> u = A * X - X;
        for (int a = 0; a < D; ++a) worst_u = std::max(worst_u, std::abs(array("displacement").values[3 * q + a] - u[a]));
    }
    MESSAGE("sigma " << worst_sigma << ", energy " << std::abs(strain - volume * e.psi) / (volume * mu) << ", J " << worst_J
                     << ", von Mises " << worst_vm << ", sigma_zz " << worst_szz << ", u " << worst_u);
    CHECK(worst_J < 1e-14);
    CHECK(worst_vm < 2e-14);
    CHECK(worst_szz < 1e-13);
    CHECK(worst_u < 1e-15);
    std::vector<std::int64_t> ids = f.id;
    std::sort(ids.begin(), ids.end());
    for (Index k = 0; k < f.points; ++k) CHECK(ids[static_cast<std::size_t>(k)] == k);
}

}  // namespace

TEST_CASE("Cauchy stress, strain energy and frame arrays of a homogeneous deformation, both laws, 3-D") {
    for (MaterialModel m : {MaterialModel::NeoHookean, MaterialModel::CompressibleNeoHookean}) {
        CAPTURE(material_name(m));
        homogeneous_outputs<3>({7, 6, 6}, m, false, 1.15);
        homogeneous_outputs<3>({7, 6, 6}, m, true, 0.3);
    }
}

TEST_CASE("Cauchy stress, strain energy and frame arrays of a homogeneous deformation, both laws, plane strain") {
    for (MaterialModel m : {MaterialModel::NeoHookean, MaterialModel::CompressibleNeoHookean}) {
        CAPTURE(material_name(m));
        homogeneous_outputs<2>({12, 10}, m, false, 0.9);
        homogeneous_outputs<2>({12, 10}, m, true, -0.35);
    }
}

TEST_CASE("the CFL step is cfl dx / sqrt((kappa + 4 mu / 3) / rho) for both laws, and a fixed dt replaces it") {
    Settings s;
    s.spacing = 0.04;
    s.cfl = 0.3;
    s.material.density = 1000.0;
    s.material.shear_modulus = 0.3571e6;
    s.material.bulk_modulus = 1.67e6;
    // 0.3 * 0.04 / sqrt((1.67e6 + 4 / 3 * 0.3571e6) / 1000) = 0.012 / 46.32637...
    const double expected = 2.59031688229e-4;
    CHECK(std::abs(s.time_step() - expected) < 1e-11 * expected);
    s.material.model = MaterialModel::CompressibleNeoHookean;
    CHECK(std::abs(s.time_step() - expected) < 1e-11 * expected);
    s.spacing = 0.02;
    s.material.density = 250.0;  // c doubles
    CHECK(std::abs(s.time_step() - expected / 4.0) < 1e-11 * expected);
    const auto body = test::block<2>({6, 6}, 0.02);
    CHECK(Solver<2>(body, s, 1).dt() == s.time_step());
    s.dt = 1e-5;
    CHECK(s.time_step() == 1e-5);
    CHECK(Solver<2>(body, s, 1).dt() == 1e-5);
}

TEST_CASE("a symmetry constraint removes exactly the normal velocity: a constrained body slides rigidly") {
    const double dx = 0.01;
    auto body = test::block<3>({5, 5, 5}, dx);
    const Vec<3> v0(1.0, 2.0, -0.5);
    body.velocity.assign(body.position.size(), v0);
    Body<3>::Symmetry plane{{}, Vec<3>(3.0, 3.0, 0.0)};  // not a unit normal: the solver normalises it
    for (Index k = 0; k < body.size(); ++k) plane.particles.push_back(k);
    body.symmetry = {plane};
    Solver<3> solver(body, test::settings(dx), 2);
    // v - (v . n) n with n = (1, 1, 0) / sqrt(2): (1, 2, -0.5) - 1.5 (1, 1, 0).
    const Vec<3> v(-0.5, 0.5, -0.5);
    for (int k = 0; k < 40; ++k) solver.step();
    solver.evaluate();
    double worst_x = 0.0, worst_v = 0.0;
    const auto vs = solver.synchronized_velocity();
    for (Index i = 0; i < solver.size(); ++i) {
        worst_x = std::max(worst_x, (solver.position(i) - solver.initial_position(i) - solver.time() * v).norm());
        worst_v = std::max(worst_v, (vs[static_cast<std::size_t>(i)] - v).norm());
    }
    CHECK(worst_x < 1e-15);
    CHECK(worst_v < 2e-13);
    CHECK(solver.energies().strain < 1e-12 * solver.energies().kinetic);
}

TEST_CASE("particles on a symmetry plane keep their normal coordinate while the body deforms") {
    const double dx = 0.01;
    auto body = test::block<2>({10, 8}, dx);
    Body<2>::Symmetry plane{{}, Vec<2>(1.0, 0.0)};
    std::mt19937 rng(9);
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    for (Index k = 0; k < body.size(); ++k) {
        body.velocity.push_back(Vec<2>(u(rng), u(rng)));
        if (body.position[static_cast<std::size_t>(k)][0] == 0.0) plane.particles.push_back(k);
    }
    REQUIRE(plane.particles.size() == 8);
    body.symmetry = {plane};
    Solver<2> solver(body, test::settings(dx), 2);
    for (int k = 0; k < 50; ++k) solver.step();
    double tangential = 0.0;
    for (Index k : plane.particles) {
        const Index i = solver.internal(k);
        CHECK(solver.position(i)[0] == 0.0);
        CHECK(solver.state().particles.vec(Field::Velocity).get(i)[0] == 0.0);
        tangential = std::max(tangential, std::abs(solver.position(i)[1] - solver.initial_position(i)[1]));
    }
    CHECK(tangential > 1e-4 * dx);  // free along the plane
}

TEST_CASE("the mode indicator is zero on an affine field and equals its closed form on a zig-zag field") {
    const double dx = 0.01;
    const std::array<int, 3> n{9, 9, 9};
    const auto body = test::block<3>(n, dx);
    Solver<3> solver(body, test::settings(dx), 2);
    Mat<3> A;
    A << 1.2, 0.1, 0.0, -0.2, 0.9, 0.05, 0.0, 0.3, 1.1;
    test::deform<3>(solver.mutable_state(), [&](const Vec<3>& X) { return Vec<3>(A * X + Vec<3>(0.1, 0.2, 0.3)); });
    solver.evaluate();
    const auto affine = solver.mode_indicator();
    CHECK(*std::max_element(affine.begin(), affine.end()) < 1e-13);

    // x = X + a (-1)^(i+j+k) e_x: F = I at interior particles (mirror neighbours cancel), so
    // e_i = 2 a sum_{j of the other parity} W_ij / sum_j W_ij |X_j - X_i|.
    const double a = 0.25 * dx;
    auto parity = [&](const Vec<3>& X) {
        const long s = std::lround(X[0] / dx) + std::lround(X[1] / dx) + std::lround(X[2] / dx);
        return s % 2 == 0 ? 1.0 : -1.0;
    };
    test::deform<3>(solver.mutable_state(), [&](const Vec<3>& X) { return Vec<3>(X + a * parity(X) * Vec<3>::UnitX()); });
    solver.evaluate();
    const auto zigzag = solver.mode_indicator();
    const kernels::Kernel<3> W(solver.settings().kernel, solver.settings().smoothing_length());
    int interior = 0;
    double worst = 0.0, smallest = 1e9;
    for (Index i = 0; i < solver.size(); ++i) {
        const Vec<3> Xi = solver.initial_position(i);
        if ((Xi.array() < 3 * dx).any() || (Xi.array() > 5 * dx).any()) continue;  // support 2.6 dx inside
        double num = 0.0, den = 0.0;
        for (const auto& Xj : body.position) {
            const double r = (Xj - Xi).norm();
            if (r == 0.0 || r >= W.support()) continue;
            if (parity(Xj) != parity(Xi)) num += 2.0 * a * W.value(r);
            den += W.value(r) * r;
        }
        ++interior;
        worst = std::max(worst, std::abs(zigzag[static_cast<std::size_t>(i)] - num / den));
        smallest = std::min(smallest, zigzag[static_cast<std::size_t>(i)]);
    }
    MESSAGE(interior << " interior particles, zig-zag indicator >= " << smallest);
    CHECK(interior == 27);
    CHECK(worst < 1e-12);
    CHECK(smallest > 0.1);
}

TEST_CASE("leap-frog from rest: a half kick at step 0, full kicks after, drift with the half-step velocity") {
    const double dx = 0.01;
    const auto body = test::block<3>({6, 5, 5}, dx);
    Solver<3> solver(body, test::settings(dx), 1);
    test::deform<3>(solver.mutable_state(), [](const Vec<3>& X) { return Vec<3>(1.02 * X[0], X[1], X[2]); });
    solver.evaluate();
    const auto& st = solver.state();
    const double dt = solver.dt();
    const double* m = st.particles.scalar(Field::Mass);
    auto vec = [&](Field f) {
        std::vector<Vec<3>> v;
        for (Index i = 0; i < st.n; ++i) v.push_back(st.particles.vec(f).get(i));
        return v;
    };
    const auto f0 = vec(Field::Force), x0 = vec(Field::Position);
    solver.step();
    const auto v_half = vec(Field::Velocity), x1 = vec(Field::Position);
    solver.evaluate();
    const auto f1 = vec(Field::Force);
    const auto v1 = solver.synchronized_velocity();  // v^1 = v^1/2 + dt/2 F^1 / m
    solver.step();
    const auto v_3half = vec(Field::Velocity);
    double scale = 0.0, e_half = 0.0, e_x = 0.0, e_sync = 0.0, e_full = 0.0;
    for (Index i = 0; i < st.n; ++i) {
        const std::size_t k = static_cast<std::size_t>(i);
        scale = std::max(scale, (0.5 * dt * f0[k] / m[i]).norm());
        e_half = std::max(e_half, (v_half[k] - 0.5 * dt * f0[k] / m[i]).norm());
        e_x = std::max(e_x, (x1[k] - x0[k] - dt * v_half[k]).norm());
        e_sync = std::max(e_sync, (v1[k] - v_half[k] - 0.5 * dt * f1[k] / m[i]).norm());
        e_full = std::max(e_full, (v_3half[k] - v_half[k] - dt * f1[k] / m[i]).norm());
    }
    REQUIRE(scale > 0.0);
    CHECK(e_half < 1e-15 * scale);
    CHECK(e_x < 2e-17);  // about two ulps of the positions (0.05 m)
    CHECK(e_sync < 1e-14 * scale);
    CHECK(e_full < 1e-14 * scale);
}
