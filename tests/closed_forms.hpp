// Closed forms of the two hyperelastic laws (METHOD.md section 7) for uniaxial stretch, simple
// shear and pure dilation, written out by hand: P, sigma (3x3; sigma_33 is the plane-strain
// out-of-plane stress) and the energy psi. Shared by the material and the solver-output tests.
#pragma once

#include <Eigen/Core>

#include <cmath>

namespace ulsph::test {

struct Expected {
    Eigen::Matrix3d P;
    Eigen::Matrix3d sigma;
    double psi;
};

/// The laws are given by mu and kappa; the compressible one uses lambda = kappa - 2 mu / 3.

// --- nearly incompressible neo-Hookean, closed forms (psi = mu/2 (J^-2/3 I1 - 3) + kappa/2 (J-1)^2)

/// F = diag(l, 1, 1): J = l, I1 = l^2 + 2.
inline Expected ni_uniaxial(double mu, double kappa, double l) {
    Expected e{Eigen::Matrix3d::Zero(), Eigen::Matrix3d::Zero(), 0.0};
    const double j23 = std::pow(l, -2.0 / 3.0), j53 = std::pow(l, -5.0 / 3.0);
    e.P(0, 0) = mu * j23 * 2.0 * (l * l - 1.0) / (3.0 * l) + kappa * (l - 1.0);
    e.P(1, 1) = e.P(2, 2) = mu * j23 * (1.0 - l * l) / 3.0 + kappa * l * (l - 1.0);
    e.sigma(0, 0) = 2.0 * mu * j53 * (l * l - 1.0) / 3.0 + kappa * (l - 1.0);
    e.sigma(1, 1) = e.sigma(2, 2) = mu * j53 * (1.0 - l * l) / 3.0 + kappa * (l - 1.0);
    e.psi = 0.5 * mu * (j23 * (l * l + 2.0) - 3.0) + 0.5 * kappa * (l - 1.0) * (l - 1.0);
    return e;
}

/// F = I + g e1 (x) e2: J = 1, I1 = 3 + g^2, F^-T = I - g e2 (x) e1.
inline Expected ni_shear(double mu, double /*kappa*/, double g) {
    Expected e{Eigen::Matrix3d::Zero(), Eigen::Matrix3d::Zero(), 0.0};
    e.P(0, 0) = e.P(1, 1) = e.P(2, 2) = -mu * g * g / 3.0;
    e.P(0, 1) = mu * g;
    e.P(1, 0) = mu * g * (3.0 + g * g) / 3.0;
    e.sigma(0, 0) = 2.0 * mu * g * g / 3.0;
    e.sigma(1, 1) = e.sigma(2, 2) = -mu * g * g / 3.0;
    e.sigma(0, 1) = e.sigma(1, 0) = mu * g;
    e.psi = 0.5 * mu * g * g;
    return e;
}

/// 3-D F = a I: J = a^3, the deviatoric part vanishes.
inline Expected ni_dilation_3d(double /*mu*/, double kappa, double a) {
    Expected e{Eigen::Matrix3d::Zero(), Eigen::Matrix3d::Zero(), 0.0};
    const double J = a * a * a;
    e.P.diagonal().setConstant(kappa * a * a * (J - 1.0));
    e.sigma.diagonal().setConstant(kappa * (J - 1.0));
    e.psi = 0.5 * kappa * (J - 1.0) * (J - 1.0);
    return e;
}

/// Plane strain F = diag(a, a, 1): J = a^2, I1 = 2 a^2 + 1, so a deviatoric part remains.
inline Expected ni_dilation_plane(double mu, double kappa, double a) {
    Expected e{Eigen::Matrix3d::Zero(), Eigen::Matrix3d::Zero(), 0.0};
    const double J = a * a, j23 = std::pow(J, -2.0 / 3.0), j53 = std::pow(J, -5.0 / 3.0);
    e.P(0, 0) = e.P(1, 1) = mu * j23 * (a * a - 1.0) / (3.0 * a) + kappa * a * (J - 1.0);
    e.sigma(0, 0) = e.sigma(1, 1) = mu * j53 * (a * a - 1.0) / 3.0 + kappa * (J - 1.0);
    e.sigma(2, 2) = -2.0 * mu * j53 * (a * a - 1.0) / 3.0 + kappa * (J - 1.0);
    e.psi = 0.5 * mu * (j23 * (2.0 * a * a + 1.0) - 3.0) + 0.5 * kappa * (J - 1.0) * (J - 1.0);
    return e;
}

// --- compressible neo-Hookean (psi = mu/2 (I1 - 3) - mu ln J + lambda/2 (ln J)^2)

inline Expected cn_uniaxial(double mu, double kappa, double l) {
    const double lam = kappa - 2.0 * mu / 3.0;
    Expected e{Eigen::Matrix3d::Zero(), Eigen::Matrix3d::Zero(), 0.0};
    const double ln = std::log(l);
    e.P(0, 0) = mu * (l - 1.0 / l) + lam * ln / l;
    e.P(1, 1) = e.P(2, 2) = lam * ln;
    e.sigma(0, 0) = (mu * (l * l - 1.0) + lam * ln) / l;
    e.sigma(1, 1) = e.sigma(2, 2) = lam * ln / l;
    e.psi = 0.5 * mu * (l * l - 1.0) - mu * ln + 0.5 * lam * ln * ln;
    return e;
}

inline Expected cn_shear(double mu, double /*kappa*/, double g) {
    Expected e{Eigen::Matrix3d::Zero(), Eigen::Matrix3d::Zero(), 0.0};
    e.P(0, 1) = e.P(1, 0) = mu * g;
    e.sigma(0, 0) = mu * g * g;
    e.sigma(0, 1) = e.sigma(1, 0) = mu * g;
    e.psi = 0.5 * mu * g * g;
    return e;
}

inline Expected cn_dilation_3d(double mu, double kappa, double a) {
    const double lam = kappa - 2.0 * mu / 3.0;
    Expected e{Eigen::Matrix3d::Zero(), Eigen::Matrix3d::Zero(), 0.0};
    const double ln = std::log(a);
    e.P.diagonal().setConstant(mu * (a - 1.0 / a) + 3.0 * lam * ln / a);
    e.sigma.diagonal().setConstant((mu * (a * a - 1.0) + 3.0 * lam * ln) / (a * a * a));
    e.psi = 1.5 * mu * (a * a - 1.0) - 3.0 * mu * ln + 4.5 * lam * ln * ln;
    return e;
}

inline Expected cn_dilation_plane(double mu, double kappa, double a) {
    const double lam = kappa - 2.0 * mu / 3.0;
    Expected e{Eigen::Matrix3d::Zero(), Eigen::Matrix3d::Zero(), 0.0};
    const double ln = std::log(a);
    e.P(0, 0) = e.P(1, 1) = mu * (a - 1.0 / a) + 2.0 * lam * ln / a;
    e.sigma(0, 0) = e.sigma(1, 1) = (mu * (a * a - 1.0) + 2.0 * lam * ln) / (a * a);
    e.sigma(2, 2) = 2.0 * lam * ln / (a * a);
    e.psi = mu * (a * a - 1.0) - 2.0 * mu * ln + 2.0 * lam * ln * ln;
    return e;
}

}  // namespace ulsph::test
