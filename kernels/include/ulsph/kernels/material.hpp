/// Hyperelastic laws: the nearly incompressible neo-Hookean law of the paper and a compressible
/// neo-Hookean form, as pure functions of F. METHOD.md section 7. In 2-D (plane strain) F33 = 1.
#pragma once

#include <Eigen/Core>
#include <Eigen/LU>
#include <cmath>

namespace ulsph::kernels {

template <int D> using Mat = Eigen::Matrix<double, D, D, Eigen::ColMajor | Eigen::DontAlign>;

/// The first Piola stress of both laws written as P = a F + b cof F (cof F = J F^-T, the cofactor
/// matrix), with the coefficients a, b functions of J and tr C alone: the form the SIMD stress of
/// total_lagrangian.hpp evaluates on batches of particles. T is double or an xsimd batch (its log
/// and exp are found by argument-dependent lookup, so this header does not need xsimd).
template <class T>
struct PiolaCoefficients {
    T a, b;
};

/// tr(C) of the full 3-D deformation: plane strain adds F33^2 = 1.
template <int D>
inline double trace_C(const Mat<D>& F) {
    return F.squaredNorm() + (D == 2 ? 1.0 : 0.0);
}

/// Nearly incompressible neo-Hookean (Bonet & Wood):
///   psi = mu/2 (J^-2/3 tr C - 3) + kappa/2 (J - 1)^2
///   P   = mu J^-2/3 (F - 1/3 tr C F^-T) + kappa J (J - 1) F^-T
///   sigma = mu J^-5/3 (b - 1/3 tr b I) + kappa (J - 1) I
struct NearlyIncompressibleNeoHookean {
    double mu;
    double kappa;

    template <int D>
    Mat<D> piola(const Mat<D>& F, double J, const Mat<D>& Finv) const {
        const Mat<D> FinvT = Finv.transpose();
        const double j23 = std::pow(J, -2.0 / 3.0);
        return mu * j23 * (F - (trace_C<D>(F) / 3.0) * FinvT) + kappa * J * (J - 1.0) * FinvT;
    }
    /// piola() as a F + b cof F: a = mu J^-2/3, b = kappa (J - 1) - a tr C / (3 J), with
    /// J^-2/3 = exp(-2/3 ln J) (xsimd's pow is that with checks for negative and integer powers).
    template <class T>
    PiolaCoefficients<T> piola_coefficients(const T& J, const T& trC) const {
        using std::exp, std::log;
        const T a = mu * exp((-2.0 / 3.0) * log(J));
        return {a, kappa * (J - 1.0) - a * trC / (3.0 * J)};
    }
    template <int D>
    Mat<D> cauchy(const Mat<D>& F) const {
        const double J = F.determinant();
        const Mat<D> b = F * F.transpose();
        const double trb = b.trace() + (D == 2 ? 1.0 : 0.0);
        return mu * std::pow(J, -5.0 / 3.0) * (b - (trb / 3.0) * Mat<D>::Identity()) +
               kappa * (J - 1.0) * Mat<D>::Identity();
    }
    /// Out-of-plane Cauchy stress sigma_33 in plane strain.
    double cauchy_33_plane_strain(const Mat<2>& F) const {
        const double J = F.determinant();
        const double trb = F.squaredNorm() + 1.0;
        return mu * std::pow(J, -5.0 / 3.0) * (1.0 - trb / 3.0) + kappa * (J - 1.0);
    }
    template <int D>
    double energy(const Mat<D>& F) const {
        const double J = F.determinant();
        return 0.5 * mu * (std::pow(J, -2.0 / 3.0) * trace_C<D>(F) - 3.0) + 0.5 * kappa * (J - 1.0) * (J - 1.0);
    }
    double wave_speed(double rho) const { return std::sqrt((kappa + 4.0 * mu / 3.0) / rho); }
};

/// Compressible neo-Hookean: psi = mu/2 (tr C - 3) - mu ln J + lambda/2 (ln J)^2,
/// P = mu (F - F^-T) + lambda ln J F^-T, with lambda = kappa - 2 mu / 3.
struct CompressibleNeoHookean {
    double mu;
    double lambda;

    template <int D>
    Mat<D> piola(const Mat<D>& F, double J, const Mat<D>& Finv) const {
        const Mat<D> FinvT = Finv.transpose();
        return mu * (F - FinvT) + lambda * std::log(J) * FinvT;
    }
    /// piola() as a F + b cof F: a = mu, b = (lambda ln J - mu) / J.
    template <class T>
    PiolaCoefficients<T> piola_coefficients(const T& J, const T& trC) const {
        using std::log;
        static_cast<void>(trC);
        return {T(mu), (lambda * log(J) - mu) / J};
    }
    template <int D>
    Mat<D> cauchy(const Mat<D>& F) const {
        const double J = F.determinant();
        const Mat<D> b = F * F.transpose();
        return (mu * (b - Mat<D>::Identity()) + lambda * std::log(J) * Mat<D>::Identity()) / J;
    }
    double cauchy_33_plane_strain(const Mat<2>& F) const {
        const double J = F.determinant();
        return lambda * std::log(J) / J;
    }
    template <int D>
    double energy(const Mat<D>& F) const {
        const double J = F.determinant();
        const double lnJ = std::log(J);
        return 0.5 * mu * (trace_C<D>(F) - 3.0) - mu * lnJ + 0.5 * lambda * lnJ * lnJ;
    }
    double wave_speed(double rho) const { return std::sqrt((lambda + 2.0 * mu) / rho); }
};

/// Von Mises equivalent stress of a 3-D Cauchy stress given by its components.
inline double von_mises(double sxx, double syy, double szz, double sxy, double syz, double szx) {
    return std::sqrt(0.5 * ((sxx - syy) * (sxx - syy) + (syy - szz) * (syy - szz) + (szz - sxx) * (szz - sxx)) +
                     3.0 * (sxy * sxy + syz * syz + szx * szx));
}

}  // namespace ulsph::kernels
