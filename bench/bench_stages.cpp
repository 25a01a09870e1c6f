// Microbenchmarks of the total Lagrangian stages on the bending cylinder (default dx = 0.02 m,
// ~130k particles; ULSPH_BENCH_DX overrides). Each benchmark runs one stage on a prepared
// state; "threads" is the pool size. Items are particles (pairs for the neighbour build).
#include "ulsph/scenes.hpp"
#include "ulsph/stages.hpp"

#include <benchmark/benchmark.h>

#include <cstdlib>
#include <map>
#include <memory>

using namespace ulsph;

namespace {

double bench_dx() {
    const char* e = std::getenv("ULSPH_BENCH_DX");
    return e ? std::atof(e) : 0.02;
}

/// One solver per thread count, built once, deformed a little so that stresses are not zero.
Solver<3>& solver(int threads) {
    static std::map<int, std::unique_ptr<Solver<3>>> cache;
    auto& s = cache[threads];
    if (!s) {
        SceneConfig c = load_scene(ULSPH_SOURCE_DIR "/scenes/bending_cylinder.toml",
                                   {{"discretization.spacing", std::to_string(bench_dx())}});
        const SceneSetup<3> setup = build_scene<3>(c);
        s = std::make_unique<Solver<3>>(setup.body, c.settings, threads);
        for (int k = 0; k < 20; ++k) s->step();
        s->evaluate();
    }
    return *s;
}

template <class MakeStage>
void run_stage(benchmark::State& bs, MakeStage&& make, double items_per_run) {
    Solver<3>& sv = solver(static_cast<int>(bs.range(0)));
    auto stage = make(sv);
    StepContext<3> ctx{sv.mutable_state(), sv.pool(), sv.settings()};
    stage->run(ctx);  // first touch of the stage's scratch is not what is measured
    for (auto _ : bs) {
        stage->run(ctx);
        benchmark::ClobberMemory();
    }
    bs.SetItemsProcessed(static_cast<std::int64_t>(bs.iterations() * items_per_run));
    bs.counters["particles"] = static_cast<double>(sv.size());
    bs.counters["pairs"] = static_cast<double>(sv.state().neighbours.pairs());
}

void BM_NeighbourSearch(benchmark::State& bs) {
    Solver<3>& sv = solver(static_cast<int>(bs.range(0)));
    run_stage(bs, [](Solver<3>&) { return std::make_unique<NeighbourSearch<3>>(Field::InitialPosition); },
              static_cast<double>(sv.size()));
}
void BM_KernelCorrection(benchmark::State& bs) {
    Solver<3>& sv = solver(static_cast<int>(bs.range(0)));
    run_stage(bs, [](Solver<3>&) { return std::make_unique<KernelCorrection<3>>(Field::InitialPosition, Field::Volume); },
              static_cast<double>(sv.size()));
}
void BM_DeformationGradient(benchmark::State& bs) {
    Solver<3>& sv = solver(static_cast<int>(bs.range(0)));
    run_stage(bs, [](Solver<3>&) { return std::make_unique<DeformationGradient<3>>(); }, static_cast<double>(sv.size()));
}
void BM_Stress(benchmark::State& bs) {
    Solver<3>& sv = solver(static_cast<int>(bs.range(0)));
    run_stage(bs, [](Solver<3>& s) { return std::make_unique<StressUpdate<3>>(make_material(s.settings().material)); },
              static_cast<double>(sv.size()));
}
void BM_InternalForce(benchmark::State& bs) {
    Solver<3>& sv = solver(static_cast<int>(bs.range(0)));
    run_stage(bs, [](Solver<3>&) { return std::make_unique<InternalForce<3>>(); }, static_cast<double>(sv.size()));
}
void BM_FullStep(benchmark::State& bs) {
    Solver<3>& sv = solver(static_cast<int>(bs.range(0)));
    for (auto _ : bs) sv.step();
    bs.SetItemsProcessed(static_cast<std::int64_t>(bs.iterations()) * sv.size());
    bs.counters["particles"] = static_cast<double>(sv.size());
}

}  // namespace

BENCHMARK(BM_NeighbourSearch)->ArgName("threads")->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_KernelCorrection)->ArgName("threads")->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_DeformationGradient)->ArgName("threads")->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_Stress)->ArgName("threads")->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_InternalForce)->ArgName("threads")->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_FullStep)->ArgName("threads")->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_MAIN();
