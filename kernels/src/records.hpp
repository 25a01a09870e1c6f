// Packing helpers shared by the kernels' gather records (not installed).
#pragma once

#include "ulsph/kernels/total_lagrangian.hpp"

namespace ulsph::kernels::detail {

/// Zeroes the records of [r.begin, r.end) and writes X at lanes offset..offset+D of each.
template <int D>
inline void pack_zeroed(VecIn<D> X, int stride, int offset, ParticleRange r, double* rec) {
    for (std::int64_t i = r.begin; i < r.end; ++i) {
        double* q = rec + stride * i;
        for (int a = 0; a < stride; ++a) q[a] = 0.0;
        for (int a = 0; a < D; ++a) q[offset + a] = X[a][i];
    }
}

}  // namespace ulsph::kernels::detail
