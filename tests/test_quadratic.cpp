// The quadratic-exact Hessian difference (METHOD.md section 6.2) through the stages: its weights
// against the full least-squares reference, the bracket on quadratic fields, the modes it sees,
// momentum through updates. Its kernels alone: test_quadratic_kernels.cpp.
#include "support.hpp"

#include "reference/reference.hpp"

#include <doctest/doctest.h>


using namespace ulsph;

namespace {

constexpr Field Xr = Field::RefPosition;
constexpr Field Vr = Field::RefVolume;

Settings quadratic_settings(double dx, double eta = 1.5) {
    Settings s = test::settings(dx, Formulation::Stabilized);
    s.eta = eta;
    s.hessian = HessianForm::Quadratic;
    return s;
}

template <int D>
void stage_weights_match_reference(const Body<D>& body, double dx) {
    Solver<D> solver(body, quadratic_settings(dx), 2);
    const auto& st = solver.state();
    const auto G2 = st.pairs.vec(Field::QuadGrad);
    const auto H2h = st.pairs.vec(Field::QuadHessH);
    const Vec<D> h = Vec<D>::Constant(solver.settings().stabilization_component());
    double worst_g = 0.0, worst_h = 0.0, scale_g = 0.0, scale_h = 0.0;
    for (Index i = 0; i < st.n; ++i) {
        const auto q = reference::quadratic_weights<D>(st, solver.settings(), i, Xr, Vr);
        for (std::size_t k = 0; k < q.gradient.neighbours.size(); ++k) {
            const Index p = st.neighbours.begin(i) + static_cast<Index>(k);
            scale_g = std::max(scale_g, q.gradient.neighbours[k].norm());
            scale_h = std::max(scale_h, (q.hessian.neighbours[k] * h).norm());
            worst_g = std::max(worst_g, (G2.get(p) - q.gradient.neighbours[k]).norm());
            worst_h = std::max(worst_h, (H2h.get(p) - q.hessian.neighbours[k] * h).norm());
        }
    }
    MESSAGE(D << "-D: stage vs reference, G2 " << worst_g / scale_g << ", H2 h " << worst_h / scale_h);
    CHECK(worst_g / scale_g < 1e-12);
    CHECK(worst_h / scale_h < 1e-12);
}

/// Under a quadratic map the quadratic bracket vanishes: the stabilized F equals the plain f0,
/// and f2 is the exact gradient, at every particle, surfaces included.
template <int D>
void bracket_vanishes_on_quadratics(const Body<D>& body, double dx) {
    Solver<D> solver(body, quadratic_settings(dx), 2);
    Mat<D> A = Mat<D>::Identity();
    A(0, D - 1) += 0.1;
    auto phi = [&](const Vec<D>& X) {
        Vec<D> y = A * X;
        y[0] += 3.0 * X[0] * X[D - 1] - 2.0 * X[1] * X[1];
        y[1] += 4.0 * X[0] * X[0] + 1.5 * X[0] * X[1];
        y[D - 1] += 2.5 * X[D - 1] * X[D - 1];
        return y;
    };
    auto grad = [&](const Vec<D>& X) {
        Mat<D> G = A;
        G(0, 0) += 3.0 * X[D - 1];
        G(0, D - 1) += 3.0 * X[0];
        G(0, 1) += -4.0 * X[1];
        G(1, 0) += 8.0 * X[0] + 1.5 * X[1];
        G(1, 1) += 1.5 * X[0];
        G(D - 1, D - 1) += 5.0 * X[D - 1];
        return G;
    };
    test::deform<D>(solver.mutable_state(), phi);
    solver.evaluate();
    const auto& st = solver.state();
    const auto X = st.particles.vec(Field::InitialPosition);
    double bracket = 0.0, exact2 = 0.0, plain_error = 0.0;
    for (Index i = 0; i < st.n; ++i) {
        const Mat<D> F = st.particles.mat(Field::DefGrad).get(i), f0 = st.particles.mat(Field::IncDefGrad0).get(i);
        const Mat<D> f2 = st.particles.mat(Field::IncDefGrad2).get(i);
        bracket = std::max(bracket, (F - f0).cwiseAbs().maxCoeff());
        exact2 = std::max(exact2, (f2 - grad(X.get(i))).cwiseAbs().maxCoeff());
        plain_error = std::max(plain_error, (f0 - grad(X.get(i))).cwiseAbs().maxCoeff());
    }
    MESSAGE(D << "-D quadratic map: max |F - f0| " << bracket << ", max |f2 - exact| " << exact2
              << " (the plain f0 is off by up to " << plain_error << ")");
    CHECK(bracket < 1e-10);
    CHECK(exact2 < 1e-10);
    CHECK(plain_error > 1e-3);  // the map is really quadratic on this set: f0 alone is not exact
}

/// The smallest |component| of the stabilized gradient of a mode psi over interior particles,
/// read off F after the displacement x = X + eps psi e_0 (F^r = I, no update).
double interior_mode_response(HessianForm form, double eta, int mode) {
    const double dx = 1.0, eps = 1e-6;
    const int n = 14;
    Settings s = quadratic_settings(dx, eta);
    s.hessian = form;
    Solver<2> solver(test::block<2>({n, n}, dx), s, 1);
    test::deform<2>(solver.mutable_state(), [&](const Vec<2>& X) {
        const long ix = std::lround(X[0]), iy = std::lround(X[1]);
        const long k = mode == 0 ? ix : mode == 1 ? iy : ix + iy;
        Vec<2> y = X;
        y[0] += eps * ((k % 2) ? -1.0 : 1.0);
        return y;
    });
    solver.evaluate();
    const auto& st = solver.state();
    const auto X = st.particles.vec(Field::InitialPosition);
    double smallest = 1e300;
    for (Index i = 0; i < st.n; ++i) {
        const Vec<2> x = X.get(i);
        if (x[0] < 3 || x[0] > n - 4 || x[1] < 3 || x[1] > n - 4) continue;
        const Mat<2> F = st.particles.mat(Field::DefGrad).get(i);
        smallest = std::min(smallest, std::min(std::abs(F(0, 0) - 1.0), std::abs(F(0, 1))) / eps);
    }
    return smallest;
}

}  // namespace

TEST_CASE("quadratic weights: the stage's factored solve equals the full least-squares reference") {
    stage_weights_match_reference<2>(test::block<2>({11, 9}, 0.01, 0.2), 0.01);
    stage_weights_match_reference<3>(test::block<3>({6, 6, 5}, 0.01, 0.2), 0.01);
}

TEST_CASE("quadratic form: the Hessian difference is zero on quadratic fields, surfaces included") {
    bracket_vanishes_on_quadratics<2>(test::block<2>({12, 10}, 0.01, 0.2), 0.01);
    bracket_vanishes_on_quadratics<3>(test::block<3>({7, 6, 6}, 0.01, 0.2), 0.01);
}

TEST_CASE("quadratic form: zig-zags and the checkerboard are seen, where the paper form barely sees the checkerboard") {
    const char* names[] = {"x zig-zag", "y zig-zag", "checkerboard"};
    double quad[3], paper[3];
    for (int mode = 0; mode < 3; ++mode) {
        quad[mode] = interior_mode_response(HessianForm::Quadratic, 1.0, mode);
        paper[mode] = interior_mode_response(HessianForm::Paper, 1.0, mode);
        MESSAGE(std::string(names[mode]) << ": smallest stabilized |component| quadratic " << quad[mode] << ", paper " << paper[mode]);
    }
    for (double v : quad) CHECK(v > 0.3);
    CHECK(paper[0] > 0.1);
    CHECK(quad[2] > 10.0 * paper[2]);
}

TEST_CASE("quadratic form: linear and angular momentum are conserved through updates") {
    const double dx = 0.01;
    Solver<3> solver(test::spinning_block({7, 6, 6}, dx, 4), quadratic_settings(dx), 2);
    const auto before = test::momenta(solver);
    for (int k = 0; k < 60; ++k) solver.step();
    const auto [dP, dL] = test::momentum_change(before, test::momenta(solver));
    MESSAGE("quadratic, 60 steps, " << solver.reference_updates() << " updates: linear " << dP << ", angular " << dL);
    CHECK(solver.reference_updates() == 19);
    CHECK(dP < 1e-13);
    CHECK(dL < 1e-13);
}
