// The machine's own ceilings, measured in the same run as the kernels they bound: memory
// bandwidth by a STREAM-like triad (a = b + s c, 24 bytes per element as STREAM counts them,
// arrays far larger than the caches) and the double-precision FMA peak (independent FMA chains
// on xsimd batches of the build's widest instruction set). Both at 1 and 2 threads; each thread
// owns a contiguous slice, first touched by itself. Counters: bytes_per_second (triad) and
// flops (FMA, a rate). This measures the machine, not a stage, so it starts its own threads.
#include <benchmark/benchmark.h>
#include <xsimd/xsimd.hpp>

#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <memory>
#include <thread>
#include <vector>

namespace {

std::size_t triad_elements() {
    const char* e = std::getenv("ULSPH_BENCH_TRIAD_MB");  // per array; default 64 MB
    const double mb = e ? std::atof(e) : 64.0;
    return static_cast<std::size_t>(mb * 1024 * 1024 / sizeof(double));
}

template <class Body>
void on_threads(int threads, Body&& body) {
    if (threads == 1) {
        body(0);
        return;
    }
    std::vector<std::thread> pool;
    for (int t = 0; t < threads; ++t) pool.emplace_back([&body, t] { body(t); });
    for (auto& th : pool) th.join();
}

void BM_Triad(benchmark::State& state) {
    const int threads = static_cast<int>(state.range(0));
    const std::size_t n = triad_elements();
    // Uninitialised storage, so that each thread's first touch places its own slice.
    std::unique_ptr<double[]> a(new double[n]), b(new double[n]), c(new double[n]);
    const auto slice = [&](int t, std::size_t& lo, std::size_t& hi) {
        lo = n * static_cast<std::size_t>(t) / static_cast<std::size_t>(threads);
        hi = n * static_cast<std::size_t>(t + 1) / static_cast<std::size_t>(threads);
    };
    on_threads(threads, [&](int t) {
        std::size_t lo, hi;
        slice(t, lo, hi);
        for (std::size_t i = lo; i < hi; ++i) {
            a[i] = 0.0;
            b[i] = 1.0;
            c[i] = 2.0;
        }
    });
    const double s = 3.0;
    for (auto _ : state) {
        on_threads(threads, [&](int t) {
            std::size_t lo, hi;
            slice(t, lo, hi);
            double* __restrict pa = a.get();
            const double* __restrict pb = b.get();
            const double* __restrict pc = c.get();
            for (std::size_t i = lo; i < hi; ++i) pa[i] = pb[i] + s * pc[i];
        });
        benchmark::DoNotOptimize(a.get());
        benchmark::ClobberMemory();
    }
    if (a[n / 2] != 1.0 + s * 2.0) state.SkipWithError("triad produced a wrong value");
    state.SetBytesProcessed(static_cast<std::int64_t>(state.iterations()) * static_cast<std::int64_t>(24 * n));
    state.counters["MB_per_array"] = static_cast<double>(n * sizeof(double)) / (1024.0 * 1024.0);
}

/// K independent FMA chains per thread: enough to cover the FMA latency on two pipes.
constexpr int chains = 12;
constexpr long fma_rounds = 1 << 23;  // about 15 ms per run: thread start-up is noise

double fma_chains(long rounds, double seed) {
    using B = xsimd::batch<double>;
    B acc[chains];
    for (int k = 0; k < chains; ++k) acc[k] = B(seed + 1e-3 * k);
    const B mul(1.0 - 1e-12), add(1e-12);
    for (long r = 0; r < rounds; ++r)
        for (int k = 0; k < chains; ++k) acc[k] = xsimd::fma(acc[k], mul, add);
    B sum = acc[0];
    for (int k = 1; k < chains; ++k) sum += acc[k];
    alignas(64) double lanes[B::size];
    sum.store_aligned(lanes);
    double total = 0.0;
    for (double v : lanes) total += v;
    return total;
}

void BM_FmaPeak(benchmark::State& state) {
    const int threads = static_cast<int>(state.range(0));
    std::vector<double> sink(static_cast<std::size_t>(threads));
    for (auto _ : state) {
        on_threads(threads, [&](int t) { sink[static_cast<std::size_t>(t)] = fma_chains(fma_rounds, 1.0 + t); });
        benchmark::DoNotOptimize(sink.data());
    }
    const double per_iteration = 2.0 * chains * static_cast<double>(xsimd::batch<double>::size) *
                                 static_cast<double>(fma_rounds) * threads;
    state.counters["flops"] =
        benchmark::Counter(per_iteration * static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
    state.counters["lanes"] = static_cast<double>(xsimd::batch<double>::size);
}

}  // namespace

BENCHMARK(BM_Triad)->Arg(1)->Arg(2)->ArgName("threads")->UseRealTime()->Unit(benchmark::kMillisecond);
BENCHMARK(BM_FmaPeak)->Arg(1)->Arg(2)->ArgName("threads")->UseRealTime()->Unit(benchmark::kMillisecond);

BENCHMARK_MAIN();
