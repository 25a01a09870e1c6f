// Total Lagrangian kinematics and forces: F = I undeformed, exact F under affine maps, zero
// stress and force under a rigid rotation.
#include "support.hpp"

#include <doctest/doctest.h>

using namespace ulsph;

namespace {

template <int D>
Mat<D> some_affine() {
    Mat<D> A;
    if constexpr (D == 3) A << 1.1, 0.2, -0.05, 0.03, 0.9, 0.1, -0.2, 0.05, 1.2;
    else A << 1.1, 0.25, -0.1, 0.85;
    return A;
}

template <int D>
Mat<D> rotation() {
    if constexpr (D == 3) return Eigen::AngleAxisd(0.7, Vec<3>(1, 2, 3).normalized()).toRotationMatrix();
    else return Eigen::Rotation2Dd(0.7).toRotationMatrix();
}

template <int D>
double max_F_error(Solver<D>& solver, const Mat<D>& A) {
    double worst = 0.0;
    for (Index i = 0; i < solver.size(); ++i)
        worst = std::max(worst, (solver.deformation_gradient(i) - A).cwiseAbs().maxCoeff());
    return worst;
}

template <int D>
void kinematics(std::array<int, D> n, double dx) {
    const auto body = test::block<D>(n, dx, 0.2);
    Solver<D> solver(body, test::settings(dx), 2);
    solver.evaluate();
    CHECK(max_F_error<D>(solver, Mat<D>::Identity()) < 1e-12);

    const Mat<D> A = some_affine<D>();
    Vec<D> c = Vec<D>::Constant(0.3);
    test::deform<D>(solver.mutable_state(), [&](const Vec<D>& X) { return Vec<D>(A * X + c); });
    solver.evaluate();
    CHECK(max_F_error<D>(solver, A) < 1e-12);

    const Mat<D> R = rotation<D>();
    test::deform<D>(solver.mutable_state(), [&](const Vec<D>& X) { return Vec<D>(R * X + c); });
    solver.evaluate();
    CHECK(max_F_error<D>(solver, R) < 1e-12);
    const auto& st = solver.state();
    const auto f = st.particles.vec(Field::Force);
    const double mu = solver.settings().material.shear_modulus;
    // Force scale of a unit strain on one particle: mu * dx^(D-1).
    const double scale = mu * std::pow(dx, D - 1);
    double worst_force = 0.0, worst_stress = 0.0;
    for (Index i = 0; i < st.n; ++i) {
        worst_force = std::max(worst_force, f.get(i).norm() / scale);
        worst_stress = std::max(worst_stress, solver.cauchy_stress(i).cwiseAbs().maxCoeff() / mu);
    }
    CHECK(worst_force < 1e-10);
    CHECK(worst_stress < 1e-12);
}

}  // namespace

TEST_CASE("3-D: F = I undeformed, exact F under an affine map, no stress or force under rotation") {
    kinematics<3>({8, 7, 6}, 0.01);
}

TEST_CASE("2-D: F = I undeformed, exact F under an affine map, no stress or force under rotation") {
    kinematics<2>({14, 9}, 0.01);
}

TEST_CASE("a stretched free block pulls itself back: forces oppose the stretch at the ends") {
    const double dx = 0.01;
    const auto body = test::block<3>({10, 6, 6}, dx);
    Solver<3> solver(body, test::settings(dx), 1);
    test::deform<3>(solver.mutable_state(), [](const Vec<3>& X) { return Vec<3>(1.01 * X[0], X[1], X[2]); });
    solver.evaluate();
    const auto& st = solver.state();
    double left = 0.0, right = 0.0;
    for (Index i = 0; i < st.n; ++i) {
        const double X = solver.initial_position(i)[0];
        const double fx = st.particles.vec(Field::Force).get(i)[0];
        if (X < 0.5 * dx) left += fx;
        if (X > 8.5 * dx) right += fx;
    }
    CHECK(left > 0.0);
    CHECK(right < 0.0);
}
