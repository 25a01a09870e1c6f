// Smoothing kernels: normalisation, and gradient and Hessian against finite differences.
#include "ulsph/kernels/smoothing.hpp"

#include <doctest/doctest.h>

#include <cmath>
#include <numbers>
#include <random>

using namespace ulsph::kernels;

namespace {

/// Integral of W over R^D by composite Simpson on the radius (W is C1; 20000 panels).
template <int D>
double integral(const Kernel<D>& k) {
    const int n = 20000;
    const double R = k.support(), h = R / n;
    double s = 0.0;
    for (int i = 0; i <= n; ++i) {
        const double r = i * h;
        const double shell = D == 2 ? 2.0 * std::numbers::pi * r : 4.0 * std::numbers::pi * r * r;
        const double c = (i == 0 || i == n) ? 1.0 : (i % 2 ? 4.0 : 2.0);
        s += c * shell * k.value(r);
    }
    return s * h / 3.0;
}

template <int D>
void check_derivatives(KernelKind kind) {
    const Kernel<D> k(kind, 0.013);
    std::mt19937 rng(3);
    std::uniform_real_distribution<double> u(-2.0 * k.h(), 2.0 * k.h());
    const double e = 1e-7 * k.h();
    for (int trial = 0; trial < 200; ++trial) {
        Eigen::Matrix<double, D, 1> v;
        for (int a = 0; a < D; ++a) v[a] = u(rng);
        const double r = v.norm();
        if (r < 0.05 * k.h() || std::abs(r - k.h()) < 1e-3 * k.h() || r > 1.98 * k.h()) continue;
        const auto g = k.gradient(v);
        const auto H = k.hessian(v);
        for (int a = 0; a < D; ++a) {
            auto vp = v, vm = v;
            vp[a] += e;
            vm[a] -= e;
            const double fd = (k.value(vp.norm()) - k.value(vm.norm())) / (2 * e);
            CHECK(std::abs(fd - g[a]) <= 1e-6 * k.gradient(v).norm() + 1e-9 * std::abs(k.value(0.0)) / k.h());
            const auto gfd = ((k.gradient(vp) - k.gradient(vm)) / (2 * e)).eval();
            for (int b = 0; b < D; ++b) CHECK(std::abs(gfd[b] - H(b, a)) <= 1e-5 * H.norm());
        }
    }
    // At r = 0 the Hessian is W''(0) I and the gradient is zero.
    const auto H0 = k.hessian(Eigen::Matrix<double, D, 1>::Zero());
    CHECK(std::abs(H0(0, 0) - k.radial(0.0).d2) < 1e-12 * std::abs(H0(0, 0)));
    CHECK(k.gradient(Eigen::Matrix<double, D, 1>::Zero()).norm() == 0.0);
    CHECK(std::abs(k.d1_over_r(1e-9 * k.h()) - k.radial(0.0).d2) < 1e-6 * std::abs(k.radial(0.0).d2));
}

}  // namespace

TEST_CASE("kernels integrate to one in 2-D and 3-D") {
    for (KernelKind kind : {KernelKind::CubicSpline, KernelKind::WendlandC2}) {
        CAPTURE(kernel_name(kind));
        CHECK(std::abs(integral(Kernel<2>(kind, 0.7)) - 1.0) < 1e-10);
        CHECK(std::abs(integral(Kernel<3>(kind, 0.3)) - 1.0) < 1e-10);
    }
}

TEST_CASE("kernels vanish at and beyond the support 2h") {
    for (KernelKind kind : {KernelKind::CubicSpline, KernelKind::WendlandC2}) {
        const Kernel<3> k(kind, 1.0);
        CHECK(k.value(2.0) == 0.0);
        CHECK(k.value(2.5) == 0.0);
        CHECK(std::abs(k.value(1.999999)) < 1e-15);
    }
}

TEST_CASE("kernel values at chosen radii equal the closed forms (h = 1)") {
    const double pi = std::numbers::pi;
    // Cubic spline, sigma_3 = 1 / pi, sigma_2 = 10 / (7 pi): 1 - 3/2 q^2 + 3/4 q^3, then (2 - q)^3 / 4.
    const Kernel<3> c3(KernelKind::CubicSpline, 1.0);
    CHECK(c3.value(0.0) == doctest::Approx(1.0 / pi).epsilon(1e-15));
    CHECK(c3.value(0.5) == doctest::Approx(0.71875 / pi).epsilon(1e-15));
    CHECK(c3.value(1.5) == doctest::Approx(0.03125 / pi).epsilon(1e-15));
    const Kernel<2> c2(KernelKind::CubicSpline, 2.0);  // q = r / 2, sigma / h^2
    CHECK(c2.value(1.0) == doctest::Approx(10.0 / (7.0 * pi) / 4.0 * 0.71875).epsilon(1e-15));
    // Wendland C2, sigma_3 = 21 / (16 pi), sigma_2 = 7 / (4 pi): (1 - q/2)^4 (2 q + 1).
    const Kernel<3> w3(KernelKind::WendlandC2, 1.0);
    CHECK(w3.value(0.0) == doctest::Approx(21.0 / (16.0 * pi)).epsilon(1e-15));
    CHECK(w3.value(1.0) == doctest::Approx(21.0 / (16.0 * pi) * 0.1875).epsilon(1e-15));
    const Kernel<2> w2(KernelKind::WendlandC2, 1.0);
    CHECK(w2.value(1.5) == doctest::Approx(7.0 / (4.0 * pi) * std::pow(0.25, 4) * 4.0).epsilon(1e-15));
    // W'(r): cubic spline -3 q + 9/4 q^2 inside q < 1.
    CHECK(c3.radial(0.5).d1 == doctest::Approx((-1.5 + 0.5625) / pi).epsilon(1e-15));
}

TEST_CASE("kernel gradient and Hessian match finite differences") {
    for (KernelKind kind : {KernelKind::CubicSpline, KernelKind::WendlandC2}) {
        CAPTURE(kernel_name(kind));
        check_derivatives<2>(kind);
        check_derivatives<3>(kind);
    }
}
