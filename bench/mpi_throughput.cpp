// Throughput of a distributed run (TL or the updated family): ranks x threads on a scene's body
// (built with MPI only).
//
// Usage: tools/mpirun -np R build/release/bench/mpi_throughput SCENE STEPS THREADS [key=value ...]
//        build/release/bench/mpi_throughput --one SCENE STEPS THREADS [key=value ...]
// (--one: one process with no MPI in it, a plain Solver on the whole body: the reference.)
// Rank 0 prints one JSON line: particles, ranks, threads, steps, the stepping wall time, the rate
// in particle-steps/s, the partition's imbalance, and per rank the own particles and ghosts, the
// halo's bytes and messages per step (measured), the seconds per step in the halo exchange stages
// (in all and stage by stage) and in re-partitions (the updated family's reference updates), the
// set-up's wall and CPU seconds (each rank builds every R-th particle for the first cut, then its
// part's box) and the peak resident memory after the set-up and at the end. The stepping
// figures leave the set-up out.
#include "ulsph/comm/distributed.hpp"
#include "ulsph/scenes.hpp"

#include <sys/resource.h>

#include <algorithm>
#include <chrono>
#include <ctime>
#include <memory>
#include <cstdio>
#include <cstring>
#include <exception>
#include <string>
#include <vector>

using namespace ulsph;

namespace {

double cpu_seconds() {
    timespec t{};
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
    return static_cast<double>(t.tv_sec) + 1e-9 * static_cast<double>(t.tv_nsec);
}

double peak_rss_bytes() {
    rusage u{};
    getrusage(RUSAGE_SELF, &u);
    return 1024.0 * static_cast<double>(u.ru_maxrss);  // kB on Linux
}

/// One process, no MPI in the solver (the reference of the set-up and memory per rank): the
/// whole body built and a Solver on it.
template <int D>
int run_one(const SceneConfig& config, std::int64_t steps, int threads) {
    const auto t0 = std::chrono::steady_clock::now();
    const double cpu0 = cpu_seconds();
    auto solver = std::make_unique<Solver<D>>(build_scene<D>(config).body, config.settings, threads);
    const double setup = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    const double setup_cpu = cpu_seconds() - cpu0, setup_peak = peak_rss_bytes();
    solver->advance(2);
    const auto t1 = std::chrono::steady_clock::now();
    solver->advance(steps);
    const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t1).count();
    std::printf("{\"scene\": \"%s\", \"formulation\": \"%s\", \"update_every\": %d, \"particles\": %lld, "
                "\"ranks\": 0, \"threads\": %d, \"steps\": %lld, \"wall_seconds\": %.6g, "
                "\"particle_steps_per_second\": %.6g, \"setup_seconds\": %.4g, \"setup_cpu_seconds\": %.4g, "
                "\"setup_peak_bytes\": %.0f, \"peak_bytes\": %.0f}\n",
                config.name.c_str(), formulation_name(config.settings.formulation), config.settings.update_every,
                static_cast<long long>(solver->size()), threads, static_cast<long long>(steps), wall,
                double(solver->size()) * double(steps) / wall, setup, setup_cpu, setup_peak, peak_rss_bytes());
    return 0;
}

template <int D>
int run(const comm::Communicator& world, const SceneConfig& config, std::int64_t steps, int threads) {
    // Each rank builds its share of the body only (as `ulsph run` does), then the solver makes
    // its part; the set-up's times include the building, as run_one's do.
    world.barrier();
    const auto s0 = std::chrono::steady_clock::now();
    const double cpu0 = cpu_seconds();
    const comm::ShareSource<D> builder = [&config](const std::function<bool(Index, const Vec<D>&)>& keep, Body<D>& body,
                                                   std::vector<Index>& index) {
        SceneSetup<D> part = build_scene<D>(config, ParticleFilter<D>(keep));
        body = std::move(part.body);
        index = std::move(part.index);
    };
    comm::DistributedSolver<D> s(builder, config.settings, world, threads);
    const double setup_wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - s0).count();
    const double setup_cpu = cpu_seconds() - cpu0, setup_peak = peak_rss_bytes();
    s.advance(2);  // warm: the force stage's records, first-touch pages
    world.barrier();
    const double sent0 = s.halo_doubles_sent();
    const std::int64_t exchanges0 = s.halo_exchanges();
    const auto t0 = std::chrono::steady_clock::now();
    s.advance(steps);
    world.barrier();
    const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    // The halo stages, each on its own (the same names, in the same order, on every rank).
    std::vector<std::string> names;
    for (const auto& t : s.local().pipeline().timings())
        if (t.name.rfind("halo:", 0) == 0 && std::find(names.begin(), names.end(), t.name) == names.end()) names.push_back(t.name);
    constexpr int kinds = 12;
    if (names.size() > kinds) names.resize(kinds);
    double halo = 0.0, per_stage[kinds] = {};
    for (const auto& t : s.local().pipeline().timings())
        for (std::size_t k = 0; k < names.size(); ++k)
            if (t.name == names[k]) halo += t.seconds, per_stage[k] += t.seconds;
    const double per_step = 1.0 / double(steps + 2);
    struct Row {
        double ghosts, bytes, messages, halo_seconds, owned, repartition_seconds, setup_seconds, setup_cpu_seconds,
            setup_peak_bytes, peak_bytes, stage_seconds[kinds];
    } mine{double(s.halo().ghosts()),
           8.0 * (s.halo_doubles_sent() - sent0) / double(steps),
           double(s.halo_exchanges() - exchanges0) * double(s.halo().peers.size()) / double(steps),
           halo * per_step,
           double(s.local().state().own_count()),
           s.repartition_seconds() * per_step,
           setup_wall,
           setup_cpu,
           setup_peak,
           peak_rss_bytes(),
           {}};
    for (std::size_t k = 0; k < names.size(); ++k) mine.stage_seconds[k] = per_stage[k] * per_step;
    const std::vector<char> all = world.allgather_bytes(&mine, sizeof(mine));
    if (world.rank() == 0) {
        std::printf("{\"scene\": \"%s\", \"formulation\": \"%s\", \"update_every\": %d, \"particles\": %lld, "
                    "\"ranks\": %d, \"threads\": %d, \"steps\": %lld, \"wall_seconds\": %.6g, "
                    "\"particle_steps_per_second\": %.6g, \"imbalance\": %.4f, \"updates\": %lld, \"kept_parts\": %lld, "
                    "\"rebalances\": %lld, \"per_rank\": [",
                    config.name.c_str(), formulation_name(config.settings.formulation), config.settings.update_every,
                    static_cast<long long>(s.size()), world.size(), threads, static_cast<long long>(steps), wall,
                    double(s.size()) * double(steps) / wall, s.balance().imbalance(),
                    static_cast<long long>(s.repartitions()), static_cast<long long>(s.kept_parts()),
                    static_cast<long long>(s.rebalances()));
        for (int r = 0; r < world.size(); ++r) {
            Row row;
            std::memcpy(&row, all.data() + r * sizeof(Row), sizeof(Row));
            std::printf("%s{\"owned\": %.0f, \"ghosts\": %.0f, \"halo_bytes_per_step\": %.0f, \"messages_per_step\": %.0f, "
                        "\"halo_seconds_per_step\": %.3g, \"repartition_seconds_per_step\": %.3g, \"setup_seconds\": %.4g, "
                        "\"setup_cpu_seconds\": %.4g, \"setup_peak_bytes\": %.0f, \"peak_bytes\": %.0f, "
                        "\"halo_stage_seconds_per_step\": {",
                        r ? ", " : "", row.owned, row.ghosts, row.bytes, row.messages, row.halo_seconds,
                        row.repartition_seconds, row.setup_seconds, row.setup_cpu_seconds, row.setup_peak_bytes,
                        row.peak_bytes);
            for (std::size_t k = 0, first = 1; k < names.size(); ++k)
                if (row.stage_seconds[k] > 0.0)
                    std::printf("%s\"%s\": %.3g", first ? "" : ", ", names[k].c_str(), row.stage_seconds[k]), first = 0;
            std::printf("}}");
        }
        std::printf("]}\n");
    }
    return 0;
}

}  // namespace

int main(int argc, char** argv) {
    try {
        const bool one = argc > 1 && std::string(argv[1]) == "--one";
        if (one) --argc, ++argv;
        if (argc < 4) {
            std::fprintf(stderr, "usage: mpi_throughput [--one] SCENE STEPS THREADS [section.key=value ...]\n");
            return 2;
        }
        if (one) {
            std::vector<Override> overrides;
            for (int k = 4; k < argc; ++k) overrides.push_back(parse_override(argv[k]));
            const SceneConfig config = load_scene(argv[1], overrides);
            const std::int64_t steps = std::stoll(argv[2]);
            const int threads = std::stoi(argv[3]);
            return config.dimension == 2 ? run_one<2>(config, steps, threads) : run_one<3>(config, steps, threads);
        }
        comm::Session session(&argc, &argv);
        const comm::Communicator world;
        std::vector<Override> overrides;
        for (int k = 4; k < argc; ++k) overrides.push_back(parse_override(argv[k]));
        const SceneConfig config = load_scene(argv[1], overrides);
        const std::int64_t steps = std::stoll(argv[2]);
        const int threads = std::stoi(argv[3]);
        return config.dimension == 2 ? run<2>(world, config, steps, threads) : run<3>(world, config, steps, threads);
    } catch (const std::exception& e) {
        std::fprintf(stderr, "mpi_throughput: %s\n", e.what());
        return 1;
    }
}
