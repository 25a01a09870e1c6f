// The thread pool's own cost per loop: for_ranges and reduce over bodies that do (almost)
// nothing, at 1 and 2 threads, for loops of 2 chunks and of 19 chunks (the 4.8k particles of the
// 2-D plate at the default grain). What a small scene pays per stage, apart from its work.
// Also a loop with ~1 us of work per chunk, which shows whether the chunks really run in parallel.
#include "ulsph/thread_pool.hpp"

#include <benchmark/benchmark.h>

#include <cmath>
#include <vector>

namespace {

using ulsph::Index;
using ulsph::ThreadPool;

void BM_ForRangesEmpty(benchmark::State& state) {
    ThreadPool pool(static_cast<int>(state.range(0)));
    const Index n = state.range(1);
    std::vector<Index> touched(static_cast<std::size_t>(ThreadPool::chunk_count(n)), 0);
    for (auto _ : state) {
        pool.for_ranges(n, [&](Index b, Index) { touched[static_cast<std::size_t>(b / ThreadPool::default_grain)]++; });
        benchmark::ClobberMemory();
    }
    state.counters["chunks"] = static_cast<double>(touched.size());
}

void BM_ReduceEmpty(benchmark::State& state) {
    ThreadPool pool(static_cast<int>(state.range(0)));
    const Index n = state.range(1);
    for (auto _ : state) {
        const Index s = pool.reduce<Index>(n, 0, [](Index b, Index e) { return e - b; },
                                           [](Index a, Index b) { return a + b; });
        benchmark::DoNotOptimize(s);
    }
}

/// About 1 us of arithmetic per chunk: 19 chunks are ~19 us on one thread, ~10 us on two.
void BM_ForRangesSmallWork(benchmark::State& state) {
    ThreadPool pool(static_cast<int>(state.range(0)));
    const Index n = state.range(1);
    std::vector<double> out(static_cast<std::size_t>(n), 1.0);
    for (auto _ : state) {
        pool.for_ranges(n, [&](Index b, Index e) {
            for (Index i = b; i < e; ++i) {
                double v = out[static_cast<std::size_t>(i)];
                for (int k = 0; k < 4; ++k) v = std::sqrt(v + 1.0);
                out[static_cast<std::size_t>(i)] = v;
            }
        });
        benchmark::ClobberMemory();
    }
}

void pool_args(benchmark::internal::Benchmark* b) {
    b->ArgNames({"threads", "n"});
    for (int threads : {1, 2})
        for (Index n : {512, 4800}) b->Args({threads, n});
    b->UseRealTime();
}

}  // namespace

BENCHMARK(BM_ForRangesEmpty)->Apply(pool_args);
BENCHMARK(BM_ReduceEmpty)->Apply(pool_args);
BENCHMARK(BM_ForRangesSmallWork)->Apply(pool_args);

BENCHMARK_MAIN();
