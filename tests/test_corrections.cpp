// The corrected gradient (METHOD.md section 3): constants have zero gradient and linear fields
// are reproduced to round-off at every particle, boundaries included, on jittered sets.
#include "support.hpp"

#include "reference/reference.hpp"

#include <doctest/doctest.h>

#include <random>

using namespace ulsph;

namespace {

template <int D>
void check_linear_reproduction(const Body<D>& body, double dx, kernels::KernelKind kind, double h_over_dx) {
    Settings s = test::settings(dx);
    s.kernel = kind;
    s.h_over_dx = h_over_dx;
    Solver<D> solver(body, s, 2);
    const auto& st = solver.state();
    const auto X = st.particles.vec(Field::InitialPosition);
    std::mt19937 rng(11);
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    Vec<D> grad;
    for (int a = 0; a < D; ++a) grad[a] = u(rng) / dx;
    const double c0 = 3.7;
    std::vector<double> psi(static_cast<std::size_t>(st.n)), one(static_cast<std::size_t>(st.n), c0);
    for (Index i = 0; i < st.n; ++i) psi[static_cast<std::size_t>(i)] = c0 + grad.dot(X.get(i));
    double worst_linear = 0.0, worst_const = 0.0, worst_identity = 0.0;
    for (Index i = 0; i < st.n; ++i) {
        worst_linear = std::max(worst_linear, (reference::stored_gradient<D>(st, i, psi.data()) - grad).norm() / grad.norm());
        worst_const = std::max(worst_const, reference::stored_gradient<D>(st, i, one.data()).norm() * dx / c0);
        // sum_k x_k (x) g_k = I
        const auto g = reference::stored_weights<D>(st, i);
        Mat<D> I = Mat<D>::Zero();
        for (std::size_t k = 0; k < g.size(); ++k) {
            const Index j = st.neighbours.indices[static_cast<std::size_t>(st.neighbours.begin(i)) + k];
            I += (X.get(j) - X.get(i)) * g[k].transpose();
        }
        worst_identity = std::max(worst_identity, (I - Mat<D>::Identity()).cwiseAbs().maxCoeff());
    }
    CHECK(worst_linear < 1e-12);
    CHECK(worst_const < 1e-12);
    CHECK(worst_identity < 1e-12);
}

}  // namespace

TEST_CASE("corrected gradient reproduces linear fields to 1e-12 on a jittered 3-D block") {
    const double dx = 0.01;
    const auto body = test::block<3>({9, 8, 7}, dx, 0.25);
    check_linear_reproduction<3>(body, dx, kernels::KernelKind::CubicSpline, 1.3);
    check_linear_reproduction<3>(body, dx, kernels::KernelKind::WendlandC2, 1.5);
}

TEST_CASE("corrected gradient reproduces linear fields to 1e-12 on a jittered 2-D block") {
    const double dx = 0.02;
    const auto body = test::block<2>({17, 11}, dx, 0.25);
    check_linear_reproduction<2>(body, dx, kernels::KernelKind::CubicSpline, 1.3);
    check_linear_reproduction<2>(body, dx, kernels::KernelKind::WendlandC2, 1.5);
}

TEST_CASE("a particle without enough neighbours is reported, not inverted silently") {
    const double dx = 0.01;
    auto body = test::block<3>({5, 5, 5}, dx);
    body.position.push_back(Vec<3>(1.0, 1.0, 1.0));  // far from everything
    body.volume.push_back(dx * dx * dx);
    try {
        Solver<3> solver(body, test::settings(dx), 1);
        FAIL("expected a SimulationFailure");
    } catch (const SimulationFailure& f) {
        CHECK(f.particle() == 125);
        CHECK(f.step() == 0);
        CHECK(std::string(f.what()).find("particle 125") != std::string::npos);
        CHECK(std::string(f.what()).find("moment matrix") != std::string::npos);
    }
}
