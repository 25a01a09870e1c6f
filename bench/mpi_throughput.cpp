// Throughput of a distributed run (TL or the updated family): ranks x threads on a scene's body
// (built with MPI only).
//
// Usage: tools/mpirun -np R build/release/bench/mpi_throughput SCENE STEPS THREADS [key=value ...]
// Rank 0 prints one JSON line: particles, ranks, threads, steps, the stepping wall time, the rate
// in particle-steps/s, the partition's imbalance, and per rank the ghosts, the halo's bytes and
// messages per step, the seconds per step in the halo exchange stages (in all and stage by stage)
// and in re-partitions (the updated family's reference updates). The set-up (partition,
// neighbours, the first time-step bound) is not timed.
#include "ulsph/comm/distributed.hpp"
#include "ulsph/scenes.hpp"

#include <chrono>
#include <cstdio>
#include <cstring>
#include <exception>
#include <string>
#include <vector>

using namespace ulsph;

namespace {

template <int D>
int run(const comm::Communicator& world, const SceneConfig& config, std::int64_t steps, int threads) {
    const SceneSetup<D> setup = build_scene<D>(config);
    comm::DistributedSolver<D> s(setup.body, config.settings, world, threads);
    s.advance(2);  // warm: the force stage's records, first-touch pages
    world.barrier();
    const auto t0 = std::chrono::steady_clock::now();
    s.advance(steps);
    world.barrier();
    const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    // The halo stages, each on its own (the same names, in the same order, on every rank).
    static const char* const names[] = {"halo_positions", "halo_increment", "halo_stress", "halo_force_records",
                                        "halo_gradient", "halo_correction"};
    constexpr int kinds = 6;
    double halo = 0.0, per_stage[kinds] = {};
    for (const auto& t : s.local().pipeline().timings())
        for (int k = 0; k < kinds; ++k)
            if (t.name == names[k]) halo += t.seconds, per_stage[k] += t.seconds;
    const double per_step = 1.0 / double(steps + 2);
    struct Row {
        double ghosts, bytes, messages, halo_seconds, owned, repartition_seconds, stage_seconds[kinds];
    } mine{double(s.halo().ghosts()), double(s.halo_bytes_per_step()), double(s.halo_messages_per_step()),
           halo * per_step, double(s.local().state().owned_count), s.repartition_seconds() * per_step, {}};
    for (int k = 0; k < kinds; ++k) mine.stage_seconds[k] = per_stage[k] * per_step;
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
                        "\"halo_seconds_per_step\": %.3g, \"repartition_seconds_per_step\": %.3g, \"halo_stage_seconds_per_step\": {",
                        r ? ", " : "", row.owned, row.ghosts, row.bytes, row.messages, row.halo_seconds,
                        row.repartition_seconds);
            for (int k = 0, first = 1; k < kinds; ++k)
                if (row.stage_seconds[k] > 0.0)
                    std::printf("%s\"%s\": %.3g", first ? "" : ", ", names[k], row.stage_seconds[k]), first = 0;
            std::printf("}}");
        }
        std::printf("]}\n");
    }
    return 0;
}

}  // namespace

int main(int argc, char** argv) {
    try {
        comm::Session session(&argc, &argv);
        const comm::Communicator world;
        if (argc < 4) {
            std::fprintf(stderr, "usage: mpi_throughput SCENE STEPS THREADS [section.key=value ...]\n");
            return 2;
        }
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
