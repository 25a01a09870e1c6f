/// One entry of the SoA component spans of total_lagrangian.hpp as an Eigen value and back: a
/// particle's (or a pair's) vector, or matrix (row-major spans: c[D*a + b] holds entry (a, b)). R
/// is the Eigen type the caller computes in, aligned or not; whether it is a vector or a matrix
/// says how the span is read: load<Vec>(x, i), load<Mat>(F, i), store(F, i, value).
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>

namespace ulsph::kernels {

template <class R, class P, std::size_t N>
R load(const std::array<P, N>& span, std::int64_t i) {
    R r;
    if constexpr (R::ColsAtCompileTime == 1) {
        static_assert(R::RowsAtCompileTime == static_cast<int>(N));
        for (int a = 0; a < R::RowsAtCompileTime; ++a) r[a] = span[a][i];
    } else {
        static_assert(R::RowsAtCompileTime * R::ColsAtCompileTime == static_cast<int>(N));
        for (int a = 0; a < R::RowsAtCompileTime; ++a)
            for (int c = 0; c < R::ColsAtCompileTime; ++c) r(a, c) = span[R::ColsAtCompileTime * a + c][i];
    }
    return r;
}

template <class R, std::size_t N>
void store(const std::array<double*, N>& span, std::int64_t i, const R& x) {
    if constexpr (R::ColsAtCompileTime == 1) {
        static_assert(R::RowsAtCompileTime == static_cast<int>(N));
        for (int a = 0; a < R::RowsAtCompileTime; ++a) span[a][i] = x[a];
    } else {
        static_assert(R::RowsAtCompileTime * R::ColsAtCompileTime == static_cast<int>(N));
        for (int a = 0; a < R::RowsAtCompileTime; ++a)
            for (int c = 0; c < R::ColsAtCompileTime; ++c) span[R::ColsAtCompileTime * a + c][i] = x(a, c);
    }
}

}  // namespace ulsph::kernels
