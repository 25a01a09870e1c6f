/// The kernels' radial derivatives (smoothing.hpp's radial_values) on xsimd batches, for flat
/// loops over per-pair arrays. METHOD.md section 2. Needs xsimd (a private dependency of the
/// engine; the package's config finds it for hosts that include this header).
#pragma once

#include "ulsph/kernels/smoothing.hpp"

#include <xsimd/xsimd.hpp>


namespace ulsph::kernels {

/// From r >= 0: c = W'(r)/r (finite at r = 0) and W''(r). T is double or xsimd::batch<double>.
template <int D, class T>
inline void radial_c_d2(const Kernel<D>& k, const T& r, T& c, T& d2) {
    const Radial<T> v = radial_values(k.kind(), k.sigma(), k.h(), r);
    c = v.c;
    d2 = v.d2;
}

}  // namespace ulsph::kernels
