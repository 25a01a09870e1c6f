/// SPH smoothing kernels (cubic B-spline M4, Wendland C2) with radial derivatives, gradient
/// and Hessian; support radius 2h. METHOD.md section 2.
#pragma once

#include <Eigen/Core>
#include <cmath>
#include <numbers>
#include <stdexcept>
#include <string>

namespace ulsph::kernels {

enum class KernelKind { CubicSpline, WendlandC2 };

inline KernelKind kernel_from_name(const std::string& name) {
    if (name == "cubic_spline") return KernelKind::CubicSpline;
    if (name == "wendland_c2") return KernelKind::WendlandC2;
    throw std::invalid_argument("unknown kernel '" + name + "'");
}
inline const char* kernel_name(KernelKind k) {
    return k == KernelKind::CubicSpline ? "cubic_spline" : "wendland_c2";
}

/// W(r), W'(r), W''(r) together.
struct RadialValues {
    double w, d1, d2;
};

namespace detail {
inline double select(bool m, double a, double b) { return m ? a : b; }
inline double max(double a, double b) { return a < b ? b : a; }
}  // namespace detail

/// W(r), W'(r), W''(r) and c = W'(r)/r (finite at r = 0) for r >= 0 of the kernel `kind` with
/// normalisation sigma and smoothing length h: the formulas written once, for T a double or an
/// xsimd batch (radial_simd.hpp; its select and max are found by argument-dependent lookup).
template <class T>
struct Radial {
    T w, d1, d2, c;
};
template <class T>
inline Radial<T> radial_values(KernelKind kind, double sigma, double h, const T& r) {
    using detail::max;
    using detail::select;
    const double ih = 1.0 / h;
    const double s1 = sigma * ih, s2 = sigma * ih * ih;
    const T q = r * ih;
    const T zero(0.0);
    if (kind == KernelKind::CubicSpline) {
        const T t = T(2.0) - q;
        const auto in = q < 1.0;
        const auto on = q < 2.0;
        const T w = select(in, sigma * (T(1.0) - 1.5 * q * q + 0.75 * q * q * q), sigma * 0.25 * t * t * t);
        const T d1 = select(in, s1 * (-3.0 * q + 2.25 * q * q), s1 * (-0.75 * t * t));
        const T d2 = select(in, s2 * (T(-3.0) + 4.5 * q), s2 * 1.5 * t);
        const T c = select(in, s2 * (T(-3.0) + 2.25 * q), s2 * (-0.75) * t * t / max(q, T(1.0)));
        return {select(on, w, zero), select(on, d1, zero), select(on, d2, zero), select(on, c, zero)};
    }
    // Wendland C2: (1 - q/2)^4 (2q + 1)
    const T t = T(1.0) - 0.5 * q;
    const T t2 = t * t;
    const auto on = q < 2.0;
    return {select(on, sigma * t2 * t2 * (2.0 * q + 1.0), zero), select(on, s1 * (-5.0 * q * t2 * t), zero),
            select(on, s2 * t2 * (10.0 * q - 5.0), zero), select(on, s2 * (-5.0) * t2 * t, zero)};
}

/// A radially symmetric kernel in D dimensions with smoothing length h and support 2h.
template <int D>
class Kernel {
public:
    Kernel(KernelKind kind, double h) : kind_(kind), h_(h) {
        const double pi = std::numbers::pi;
        if (kind == KernelKind::CubicSpline)
            sigma_ = (D == 2 ? 10.0 / (7.0 * pi) : D == 3 ? 1.0 / pi : 2.0 / 3.0) / std::pow(h, D);
        else
            sigma_ = (D == 2 ? 7.0 / (4.0 * pi) : D == 3 ? 21.0 / (16.0 * pi) : 3.0 / 4.0) / std::pow(h, D);
    }

    KernelKind kind() const { return kind_; }
    /// Normalisation sigma_d h^-d.
    double sigma() const { return sigma_; }
    double h() const { return h_; }
    double support() const { return 2.0 * h_; }

    RadialValues radial(double r) const {
        const auto k = radial_values(kind_, sigma_, h_, r);
        return {k.w, k.d1, k.d2};
    }

    double value(double r) const { return radial(r).w; }

    /// W'(r) / r, finite as r -> 0 (both kernels have W'(0) = 0 with W'' (0) finite).
    double d1_over_r(double r) const {
        if (r <= 1e-300) return radial(0.0).d2;
        return radial(r).d1 / r;
    }

    /// Gradient with respect to x of W(|x - x_j|), at separation v = x - x_j.
    Eigen::Matrix<double, D, 1> gradient(const Eigen::Matrix<double, D, 1>& v) const {
        const double r = v.norm();
        if (r <= 1e-300) return Eigen::Matrix<double, D, 1>::Zero();
        return (radial(r).d1 / r) * v;
    }

    /// Hessian with respect to x of W(|x - x_j|): W'' e(x)e + (W'/r)(I - e(x)e); W''(0) I at r = 0.
    Eigen::Matrix<double, D, D> hessian(const Eigen::Matrix<double, D, 1>& v) const {
        const double r = v.norm();
        using M = Eigen::Matrix<double, D, D>;
        const RadialValues k = radial(r);
        if (r <= 1e-300) return k.d2 * M::Identity();
        const Eigen::Matrix<double, D, 1> e = v / r;
        const M ee = e * e.transpose();
        return k.d2 * ee + (k.d1 / r) * (M::Identity() - ee);
    }

private:
    KernelKind kind_;
    double h_;
    double sigma_;
};

}  // namespace ulsph::kernels
