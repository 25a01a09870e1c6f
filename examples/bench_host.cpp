// A microbenchmark host of ulsph with Google Benchmark (docs/embedding.md): one kernel, the
// internal force of the total Lagrangian form, timed through the public API on a body built from
// the host's arrays, and a whole step. The kernel is compiled in the installed engine, so a host
// built in Debug times the engine's Release code (docs/embedding.md records both).
//
//   bench_host [--side N] [google benchmark options]   N^3 particles (default 50: 125k)
// After the benchmarks it checks the momentum balance of the force it timed (sum_i T_i = 0) and
// exits 1 if that fails.
#include <ulsph/solver.hpp>
#include <ulsph/stages.hpp>

#include <benchmark/benchmark.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <map>
#include <memory>
#include <vector>

namespace {

int side = 50;

/// A cube of side^3 particles from the host's arrays, twisting, a few steps in (stresses non-zero).
ulsph::Solver<3>& solver(int threads) {
    static std::map<int, std::unique_ptr<ulsph::Solver<3>>> cache;
    auto& s = cache[threads];
    if (!s) {
        const double dx = 0.02;
        std::vector<double> x, v, volume;
        for (int k = 0; k < side; ++k)
            for (int j = 0; j < side; ++j)
                for (int i = 0; i < side; ++i) {
                    const double px = i * dx, py = j * dx, pz = k * dx, c = 0.5 * (side - 1) * dx;
                    x.insert(x.end(), {px, py, pz});
                    v.insert(v.end(), {-2.0 * (py - c) * pz, 2.0 * (px - c) * pz, 0.1 * px});
                    volume.push_back(dx * dx * dx);
                }
        ulsph::Settings settings;
        settings.set("discretization.spacing", dx);
        settings.set("material.shear_modulus", 0.3571e6);
        settings.set("material.bulk_modulus", 1.67e6);
        s = std::make_unique<ulsph::Solver<3>>(ulsph::Body<3>::from_arrays(x, volume, v), settings, threads);
        s->advance(5);
    }
    return *s;
}

/// The engine's internal-force stage (ulsph/stages.hpp), run on the solver's evaluated state: the
/// lattice stencil's on this cube (the solver's pair loops), the CSR lists' on any other body.
void BM_InternalForce(benchmark::State& bs) {
    ulsph::Solver<3>& sv = solver(static_cast<int>(bs.range(0)));
    std::unique_ptr<ulsph::Stage<3>> force;
    if (sv.pair_loops() == ulsph::PairLoops::Stencil)
        force = std::make_unique<ulsph::StencilInternalForce<3>>();
    else
        force = std::make_unique<ulsph::InternalForce<3>>();
    ulsph::StepContext<3> ctx{sv.mutable_state(), sv.pool(), sv.settings()};
    force->run(ctx);  // the stage's grid or gather cache is allocated here, not in the timed loop
    for (auto _ : bs) {
        force->run(ctx);
        benchmark::ClobberMemory();
    }
    bs.SetLabel(ulsph::pair_loops_name(sv.pair_loops()));
    bs.SetItemsProcessed(static_cast<std::int64_t>(bs.iterations()) * sv.size());
    bs.counters["particles"] = static_cast<double>(sv.size());
}

/// A whole leap-frog step (F, stress, force, kick, drift), as a host's time loop calls it.
void BM_Step(benchmark::State& bs) {
    ulsph::Solver<3>& sv = solver(static_cast<int>(bs.range(0)));
    for (auto _ : bs) sv.advance(1);
    bs.SetItemsProcessed(static_cast<std::int64_t>(bs.iterations()) * sv.size());
}

BENCHMARK(BM_InternalForce)->ArgName("threads")->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_Step)->ArgName("threads")->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();

/// sum_i T_i = 0 to round-off (METHOD.md section 4): the timed kernel computed what it should.
bool momentum_balanced(ulsph::Solver<3>& sv) {
    const auto f = sv.state().particles.vec(ulsph::Field::Force);
    double sum[3] = {}, scale = 0.0;
    for (ulsph::Index i = 0; i < sv.size(); ++i)
        for (int a = 0; a < 3; ++a) {
            sum[a] += f.c[a][i];
            scale += std::abs(f.c[a][i]);
        }
    const double residual = std::sqrt(sum[0] * sum[0] + sum[1] * sum[1] + sum[2] * sum[2]);
    std::printf("bench_host: %lld particles, |sum of forces| = %.2e of sum |f| = %.3e\n",
                static_cast<long long>(sv.size()), residual / scale, scale);
    return scale > 0.0 && residual < 1e-10 * scale;
}

}  // namespace

int main(int argc, char** argv) {
    std::vector<char*> args;
    for (int k = 0; k < argc; ++k) {
        if (std::strcmp(argv[k], "--side") == 0 && k + 1 < argc) side = std::atoi(argv[++k]);
        else args.push_back(argv[k]);
    }
    int n = static_cast<int>(args.size());
    benchmark::Initialize(&n, args.data());
    if (benchmark::ReportUnrecognizedArguments(n, args.data())) return 2;
    benchmark::RunSpecifiedBenchmarks();
    benchmark::Shutdown();
    bool ok = true;
    for (int threads : {1, 2}) ok = momentum_balanced(solver(threads)) && ok;
    return ok ? 0 : 1;
}
