/// The kernels' radial derivatives written once for a scalar double or an xsimd batch, for
/// flat loops over per-pair arrays. METHOD.md section 2. Needs xsimd (a private dependency of the
/// engine; the package's config finds it for hosts that include this header).
#pragma once

#include "ulsph/kernels/smoothing.hpp"

#include <xsimd/xsimd.hpp>

#include <algorithm>
#include <cmath>

namespace ulsph::kernels {

namespace detail {
inline double select(bool m, double a, double b) { return m ? a : b; }
template <class A>
xsimd::batch<double, A> select(const xsimd::batch_bool<double, A>& m, const xsimd::batch<double, A>& a,
                               const xsimd::batch<double, A>& b) {
    return xsimd::select(m, a, b);
}
inline double max(double a, double b) { return std::max(a, b); }
template <class A>
xsimd::batch<double, A> max(const xsimd::batch<double, A>& a, const xsimd::batch<double, A>& b) {
    return xsimd::max(a, b);
}
}  // namespace detail

/// From r >= 0: c = W'(r)/r (finite at r = 0) and W''(r). T is double or xsimd::batch<double>.
template <int D, class T>
inline void radial_c_d2(const Kernel<D>& k, const T& r, T& c, T& d2) {
    const double ih = 1.0 / k.h();
    const double s2 = k.sigma() * ih * ih;
    const T q = r * ih;
    const T zero(0.0);
    if (k.kind() == KernelKind::CubicSpline) {
        const T t = T(2.0) - q;
        const T c_in = s2 * (T(-3.0) + 2.25 * q);
        const T d2_in = s2 * (T(-3.0) + 4.5 * q);
        const T c_out = s2 * (-0.75) * t * t / detail::max(q, T(1.0));
        const T d2_out = s2 * 1.5 * t;
        c = detail::select(q < 1.0, c_in, detail::select(q < 2.0, c_out, zero));
        d2 = detail::select(q < 1.0, d2_in, detail::select(q < 2.0, d2_out, zero));
    } else {
        const T t = T(1.0) - 0.5 * q;
        const T t2 = t * t;
        c = detail::select(q < 2.0, s2 * (-5.0) * t2 * t, zero);
        d2 = detail::select(q < 2.0, s2 * t2 * (10.0 * q - 5.0), zero);
    }
}

}  // namespace ulsph::kernels
