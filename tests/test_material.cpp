// The two hyperelastic laws (METHOD.md section 7) against closed forms written out by hand for
// uniaxial stretch, simple shear and pure dilation, in 3-D and 2-D plane strain; the energy's
// derivative against P; the von Mises formula on known stress states.
#include "closed_forms.hpp"
#include "ulsph/kernels/material.hpp"

#include <doctest/doctest.h>

#include <cmath>
#include <random>

using namespace ulsph::kernels;
using ulsph::test::Expected;
namespace cf = ulsph::test;

namespace {

constexpr double mu = 0.3571e6, kappa = 1.67e6;
constexpr double lam = kappa - 2.0 * mu / 3.0;  // the compressible law's Lame constant

template <int D>
Mat<D> diag(double a, double b) {
    Mat<D> F = Mat<D>::Identity();
    F(0, 0) = a;
    F(1, 1) = b;
    return F;
}

template <int D>
Mat<D> shear(double g) {
    Mat<D> F = Mat<D>::Identity();
    F(0, 1) = g;
    return F;
}

/// Compares a law with the expected values to 1e-12 relative to mu (stresses) and mu (energy).
template <int D, class Law>
void check(const Law& law, const Mat<D>& F, const Expected& e) {
    const double J = F.determinant();
    const Mat<D> P = law.template piola<D>(F, J, F.inverse());
    const Mat<D> s = law.template cauchy<D>(F);
    for (int a = 0; a < D; ++a)
        for (int b = 0; b < D; ++b) {
            CAPTURE(a);
            CAPTURE(b);
            CHECK(std::abs(P(a, b) - e.P(a, b)) < 1e-12 * mu);
            CHECK(std::abs(s(a, b) - e.sigma(a, b)) < 1e-12 * mu);
        }
    if constexpr (D == 2) CHECK(std::abs(law.cauchy_33_plane_strain(F) - e.sigma(2, 2)) < 1e-12 * mu);
    CHECK(std::abs(law.template energy<D>(F) - e.psi) < 1e-12 * mu);
}

using ClosedForm = Expected (*)(double mu, double kappa, double amount);

/// Uniaxial stretch F = diag(l, 1, 1), dilation F = l I (in plane strain F33 stays 1) and simple
/// shear of one law in D dimensions, each against its closed form.
template <int D, class Law>
void check_states(const Law& law, ClosedForm uniaxial, ClosedForm dilation, ClosedForm simple_shear) {
    for (double l : {0.7, 1.0, 1.3}) {
        CAPTURE(l);
        check<D>(law, diag<D>(l, 1.0), uniaxial(mu, kappa, l));
        check<D>(law, Mat<D>(Mat<D>::Identity() * l), dilation(mu, kappa, l));
    }
    for (double g : {-0.4, 0.25, 1.0}) {
        CAPTURE(g);
        check<D>(law, shear<D>(g), simple_shear(mu, kappa, g));
    }
}

/// Central differences of psi against P on a general F, relative to the largest |P_ab|.
template <int D, class Law>
double energy_derivative_error(const Law& law, const Mat<D>& F) {
    const Mat<D> P = law.template piola<D>(F, F.determinant(), F.inverse());
    const double h = 1e-6;
    double worst = 0.0;
    for (int a = 0; a < D; ++a)
        for (int b = 0; b < D; ++b) {
            Mat<D> Fp = F, Fm = F;
            Fp(a, b) += h;
            Fm(a, b) -= h;
            const double fd = (law.template energy<D>(Fp) - law.template energy<D>(Fm)) / (2.0 * h);
            worst = std::max(worst, std::abs(fd - P(a, b)));
        }
    return worst / P.cwiseAbs().maxCoeff();
}

}  // namespace

TEST_CASE("nearly incompressible neo-Hookean: P, sigma and psi equal the closed forms in 3-D") {
    check_states<3>(NearlyIncompressibleNeoHookean{mu, kappa}, cf::ni_uniaxial, cf::ni_dilation_3d, cf::ni_shear);
}

TEST_CASE("nearly incompressible neo-Hookean: P, sigma, sigma_33 and psi equal the closed forms in plane strain") {
    check_states<2>(NearlyIncompressibleNeoHookean{mu, kappa}, cf::ni_uniaxial, cf::ni_dilation_plane, cf::ni_shear);
}

TEST_CASE("compressible neo-Hookean: P, sigma and psi equal the closed forms in 3-D") {
    check_states<3>(CompressibleNeoHookean{mu, lam}, cf::cn_uniaxial, cf::cn_dilation_3d, cf::cn_shear);
}

TEST_CASE("compressible neo-Hookean: P, sigma, sigma_33 and psi equal the closed forms in plane strain") {
    check_states<2>(CompressibleNeoHookean{mu, lam}, cf::cn_uniaxial, cf::cn_dilation_plane, cf::cn_shear);
}

TEST_CASE("both laws: the energy's derivative is P, and sigma = P F^T / J, on random deformations") {
    const NearlyIncompressibleNeoHookean ni{mu, kappa};
    const CompressibleNeoHookean cn{mu, lam};
    std::mt19937 rng(12);
    std::uniform_real_distribution<double> u(-0.3, 0.3);
    double worst_fd = 0.0, worst_sigma = 0.0;
    auto one = [&](const auto& law, auto F) {
        constexpr int D = decltype(F)::RowsAtCompileTime;
        worst_fd = std::max(worst_fd, energy_derivative_error<D>(law, F));
        const double J = F.determinant();
        const auto P = law.template piola<D>(F, J, F.inverse());
        const auto s = law.template cauchy<D>(F);
        worst_sigma = std::max(worst_sigma, (s - P * F.transpose() / J).cwiseAbs().maxCoeff() / mu);
    };
    for (int trial = 0; trial < 20; ++trial) {
        Mat<3> F3 = Mat<3>::Identity();
        Mat<2> F2 = Mat<2>::Identity();
        for (int k = 0; k < 9; ++k) F3(k / 3, k % 3) += u(rng);
        for (int k = 0; k < 4; ++k) F2(k / 2, k % 2) += u(rng);
        REQUIRE(F3.determinant() > 0.1);
        REQUIRE(F2.determinant() > 0.1);
        one(ni, F3);
        one(cn, F3);
        one(ni, F2);
        one(cn, F2);
    }
    MESSAGE("finite-difference dpsi/dF vs P: " << worst_fd << "; sigma vs P F^T / J: " << worst_sigma);
    CHECK(worst_fd < 1e-8);
    CHECK(worst_sigma < 1e-12);
}

TEST_CASE("the dilatational wave speed is sqrt((kappa + 4 mu / 3) / rho) for both laws") {
    const double rho = 1100.0, c = std::sqrt((kappa + 4.0 * mu / 3.0) / rho);
    CHECK(std::abs(NearlyIncompressibleNeoHookean{mu, kappa}.wave_speed(rho) - c) < 1e-13 * c);
    CHECK(std::abs(CompressibleNeoHookean{mu, lam}.wave_speed(rho) - c) < 1e-13 * c);
}

TEST_CASE("von Mises stress of uniaxial, pure shear, hydrostatic and general states") {
    CHECK(von_mises(-5.0, 0.0, 0.0, 0.0, 0.0, 0.0) == doctest::Approx(5.0).epsilon(1e-15));
    CHECK(von_mises(0.0, 0.0, 0.0, 2.0, 0.0, 0.0) == doctest::Approx(2.0 * std::sqrt(3.0)).epsilon(1e-15));
    CHECK(von_mises(0.0, 0.0, 0.0, 0.0, 2.0, 0.0) == doctest::Approx(2.0 * std::sqrt(3.0)).epsilon(1e-15));
    CHECK(von_mises(0.0, 0.0, 0.0, 0.0, 0.0, 2.0) == doctest::Approx(2.0 * std::sqrt(3.0)).epsilon(1e-15));
    CHECK(std::abs(von_mises(7.0, 7.0, 7.0, 0.0, 0.0, 0.0)) < 1e-15);
    // Principal stresses 3, 1, -2: sqrt(((3-1)^2 + (1+2)^2 + (-2-3)^2) / 2) = sqrt(19).
    CHECK(von_mises(3.0, 1.0, -2.0, 0.0, 0.0, 0.0) == doctest::Approx(std::sqrt(19.0)).epsilon(1e-15));
}
