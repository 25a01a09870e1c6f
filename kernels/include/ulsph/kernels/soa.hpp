/// One entry of the SoA component spans of total_lagrangian.hpp as an Eigen value and back: a
/// particle's (or a pair's) vector, or matrix (row-major spans: c[D*a + b] holds entry (a, b)). R
/// is the Eigen type the caller computes in, aligned or not; D is given (a matrix span does not
/// name it): load<Vec, D>(v, i), store<D>(m, i, x).
#pragma once

#include "ulsph/kernels/total_lagrangian.hpp"

namespace ulsph::kernels {

template <class R, int D>
R load(VecIn<D> v, std::int64_t i) {
    R r;
    for (int a = 0; a < D; ++a) r[a] = v[a][i];
    return r;
}
template <class R, int D>
R load(MatIn<D> m, std::int64_t i) {
    R r;
    for (int a = 0; a < D; ++a)
        for (int c = 0; c < D; ++c) r(a, c) = m[D * a + c][i];
    return r;
}
template <int D, class R>
void store(VecOut<D> v, std::int64_t i, const R& x) {
    for (int a = 0; a < D; ++a) v[a][i] = x[a];
}
template <int D, class R>
void store(MatOut<D> m, std::int64_t i, const R& x) {
    for (int a = 0; a < D; ++a)
        for (int c = 0; c < D; ++c) m[D * a + c][i] = x(a, c);
}

}  // namespace ulsph::kernels
