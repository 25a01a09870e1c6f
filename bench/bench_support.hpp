// Helpers the kernel microbenchmarks share: component spans of buffer vectors, a thread pool per
// thread count.
#pragma once

#include "ulsph/thread_pool.hpp"
#include "ulsph/types.hpp"

#include <array>
#include <map>
#include <memory>
#include <vector>

namespace ulsph::bench {

template <int K>
std::array<const double*, K> in(const std::vector<AlignedBuffer>& v) {
    std::array<const double*, K> a{};
    for (int c = 0; c < K; ++c) a[c] = v[c].data();
    return a;
}
template <int K>
std::array<double*, K> out(std::vector<AlignedBuffer>& v) {
    std::array<double*, K> a{};
    for (int c = 0; c < K; ++c) a[c] = v[c].data();
    return a;
}

/// The engine's pool of `threads` threads, made once.
inline ThreadPool& pool(int threads) {
    static std::map<int, std::unique_ptr<ThreadPool>> pools;
    auto& p = pools[threads];
    if (!p) p = std::make_unique<ThreadPool>(threads);
    return *p;
}

}  // namespace ulsph::bench
