// The neighbour build in ns per particle, driven from plain arrays (no scene file): square and
// cubic lattices of about 130k points with the engine's usual radius (2 h, h = 1.3 dx: about 21
// neighbours in 2-D, 74 in 3-D), in the engine's own order (particle_order with cells of the
// radius, as the solver applies at set-up), at 1 and 2 threads. "Fresh" builds as the solver's
// set-up does (new lists and scratch memory each time, page faults included); "Reused" keeps the
// lists and the scratch (warmed by an untimed build), as the Verlet builder
// does. "Filter" is the Verlet builder's filter alone (filter_neighbours: candidates within 1.25
// radius, built once, filtered to the radius; SIMD or the scalar loop), "VerletUpdate" a whole
// NeighbourBuilder::build without a candidate rebuild (the rebuild check plus the filter), as at
// a reference update. Counter ns_per_particle is wall time per particle.
#include "ulsph/neighbours.hpp"

#include <benchmark/benchmark.h>

#include <array>
#include <vector>

namespace {

using ulsph::Index;

/// A lattice of about `target` points, spacing 1, reordered as the solver does.
template <int D>
struct Lattice {
    std::array<std::vector<double>, D> c;
    Index n = 0;
    double radius = 2.6;

    explicit Lattice(Index target) {
        const int side = static_cast<int>(std::lround(std::pow(double(target), 1.0 / D)));
        std::array<std::vector<double>, D> raw;
        std::array<int, D> k{};
        for (;;) {
            for (int a = 0; a < D; ++a) raw[a].push_back(double(k[a]));
            int a = 0;
            while (a < D && ++k[a] == side) k[a++] = 0;
            if (a == D) break;
        }
        n = static_cast<Index>(raw[0].size());
        ulsph::VecView<D, const double> v;
        for (int a = 0; a < D; ++a) v.c[a] = raw[a].data();
        const std::vector<Index> order = ulsph::particle_order<D>(v, n, radius);
        for (int a = 0; a < D; ++a)
            for (Index i : order) c[a].push_back(raw[a][static_cast<std::size_t>(i)]);
    }
    ulsph::VecView<D, const double> view() const {
        ulsph::VecView<D, const double> v;
        for (int a = 0; a < D; ++a) v.c[a] = c[a].data();
        return v;
    }
};

template <int D, bool reuse>
void BM_Build(benchmark::State& state) {
    static const Lattice<D> lattice(130000);
    ulsph::ThreadPool pool(static_cast<int>(state.range(0)));
    ulsph::NeighbourList out;
    ulsph::NeighbourScratch scratch;
    // Reused: one untimed build first, so that no timed build faults in the scratch (Google
    // Benchmark calls this function several times, each with new scratch). Fresh: new lists and
    // new scratch in every build, page faults included, as at the solver's set-up.
    if (reuse) ulsph::build_neighbours<D>(lattice.view(), lattice.n, lattice.radius, pool, out, &scratch);
    for (auto _ : state) {
        if (!reuse) out = ulsph::NeighbourList{};
        ulsph::build_neighbours<D>(lattice.view(), lattice.n, lattice.radius, pool, out, reuse ? &scratch : nullptr);
        benchmark::DoNotOptimize(out.indices.data());
    }
    state.counters["particles"] = static_cast<double>(lattice.n);
    state.counters["neighbours"] = out.mean_neighbours();
    state.counters["ns_per_particle"] = benchmark::Counter(
        static_cast<double>(lattice.n) * 1e-9, benchmark::Counter::kIsIterationInvariantRate | benchmark::Counter::kInvert);
}

template <int D, bool simd>
void BM_Filter(benchmark::State& state) {
    static const Lattice<D> lattice(130000);
    ulsph::ThreadPool pool(static_cast<int>(state.range(0)));
    ulsph::NeighbourList candidates, out;
    ulsph::build_neighbours<D>(lattice.view(), lattice.n, 1.25 * lattice.radius, pool, candidates);
    ulsph::FilterScratch scratch;
    ulsph::filter_neighbours<D>(lattice.view(), candidates, lattice.radius, pool, out, scratch, simd);  // untimed: scratch faulted in
    for (auto _ : state) {
        ulsph::filter_neighbours<D>(lattice.view(), candidates, lattice.radius, pool, out, scratch, simd);
        benchmark::DoNotOptimize(out.indices.data());
    }
    state.counters["candidates"] = candidates.mean_neighbours();
    state.counters["neighbours"] = out.mean_neighbours();
    state.counters["ns_per_particle"] = benchmark::Counter(
        static_cast<double>(lattice.n) * 1e-9, benchmark::Counter::kIsIterationInvariantRate | benchmark::Counter::kInvert);
}

template <int D>
void BM_VerletUpdate(benchmark::State& state) {
    static const Lattice<D> lattice(130000);
    ulsph::ThreadPool pool(static_cast<int>(state.range(0)));
    ulsph::NeighbourBuilder<D> builder;
    ulsph::NeighbourList out;
    builder.build(lattice.view(), lattice.n, lattice.radius, pool, out);
    for (auto _ : state) {
        builder.build(lattice.view(), lattice.n, lattice.radius, pool, out);
        benchmark::DoNotOptimize(out.indices.data());
    }
    if (builder.candidate_builds() != 1) state.SkipWithError("the candidates were rebuilt");
    state.counters["neighbours"] = out.mean_neighbours();
    state.counters["ns_per_particle"] = benchmark::Counter(
        static_cast<double>(lattice.n) * 1e-9, benchmark::Counter::kIsIterationInvariantRate | benchmark::Counter::kInvert);
}

}  // namespace

BENCHMARK(BM_Build<2, false>)->Name("BM_BuildFresh2D")->ArgName("threads")->Arg(1)->Arg(2)->UseRealTime()->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Build<2, true>)->Name("BM_BuildReused2D")->ArgName("threads")->Arg(1)->Arg(2)->UseRealTime()->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Build<3, false>)->Name("BM_BuildFresh3D")->ArgName("threads")->Arg(1)->Arg(2)->UseRealTime()->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Build<3, true>)->Name("BM_BuildReused3D")->ArgName("threads")->Arg(1)->Arg(2)->UseRealTime()->Unit(benchmark::kMillisecond);

BENCHMARK(BM_Filter<2, true>)->Name("BM_Filter2D")->ArgName("threads")->Arg(1)->Arg(2)->UseRealTime()->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Filter<2, false>)->Name("BM_FilterScalar2D")->ArgName("threads")->Arg(1)->Arg(2)->UseRealTime()->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Filter<3, true>)->Name("BM_Filter3D")->ArgName("threads")->Arg(1)->Arg(2)->UseRealTime()->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Filter<3, false>)->Name("BM_FilterScalar3D")->ArgName("threads")->Arg(1)->Arg(2)->UseRealTime()->Unit(benchmark::kMillisecond);
BENCHMARK(BM_VerletUpdate<2>)->Name("BM_VerletUpdate2D")->ArgName("threads")->Arg(1)->Arg(2)->UseRealTime()->Unit(benchmark::kMillisecond);
BENCHMARK(BM_VerletUpdate<3>)->Name("BM_VerletUpdate3D")->ArgName("threads")->Arg(1)->Arg(2)->UseRealTime()->Unit(benchmark::kMillisecond);

BENCHMARK_MAIN();
