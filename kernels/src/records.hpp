// Packing helpers shared by the kernels' gather records (not installed).
#pragma once

#include "ulsph/kernels/total_lagrangian.hpp"

#include <cstdint>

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

/// How many pairs ahead of the one in work the pair loops prefetch the streamed weights and
/// indices (the CSR loops' latency, docs/BENCHMARKS.md); 0 turns it off.
#ifndef ULSPH_PAIR_PREFETCH
#define ULSPH_PAIR_PREFETCH 96
#endif
inline constexpr std::int64_t pair_prefetch = ULSPH_PAIR_PREFETCH;

/// Prefetches the cache lines of the per-pair streams (8-byte weights `w`, optionally `w2`, and
/// 4-byte indices) that hold pairs [b, e) + pair_prefetch: called once per particle with its pairs.
inline void prefetch_pairs(const double* w, const double* w2, const std::uint32_t* idx, std::int64_t b, std::int64_t e) {
    if constexpr (pair_prefetch > 0) {
        const std::int64_t pb = b + pair_prefetch, pe = e + pair_prefetch;
        for (std::int64_t q = pb & ~std::int64_t(7); q < pe; q += 8) {
            __builtin_prefetch(w + q);
            if (w2) __builtin_prefetch(w2 + q);
        }
        for (std::int64_t q = pb & ~std::int64_t(15); q < pe; q += 16) __builtin_prefetch(idx + q);
    }
}

}  // namespace ulsph::kernels::detail
