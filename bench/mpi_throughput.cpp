// Throughput of a distributed TL run: ranks x threads on a scene's body (built with MPI only).
//
// Usage: tools/mpirun -np R build/release/bench/mpi_throughput SCENE STEPS THREADS [key=value ...]
// Rank 0 prints one JSON line: particles, ranks, threads, steps, the stepping wall time, the rate
// in particle-steps/s, the partition's imbalance, and per rank the ghosts, the halo's bytes and
// messages per step and the seconds per step in the halo exchange stages. The set-up (partition,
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
    double halo = 0.0;
    for (const auto& t : s.local().pipeline().timings())
        if (t.name.rfind("halo_", 0) == 0) halo += t.seconds;
    const double halo_per_step = halo / double(steps + 2);
    struct Row {
        double ghosts, bytes, messages, halo_seconds, owned;
    } mine{double(s.halo().ghosts()), double(s.halo_bytes_per_step()), double(s.halo_messages_per_step()),
           halo_per_step, double(s.local().state().owned_count)};
    const std::vector<char> all = world.allgather_bytes(&mine, sizeof(mine));
    if (world.rank() == 0) {
        std::printf("{\"scene\": \"%s\", \"particles\": %lld, \"ranks\": %d, \"threads\": %d, \"steps\": %lld, "
                    "\"wall_seconds\": %.6g, \"particle_steps_per_second\": %.6g, \"imbalance\": %.4f, \"per_rank\": [",
                    config.name.c_str(), static_cast<long long>(s.size()), world.size(), threads,
                    static_cast<long long>(steps), wall, double(s.size()) * double(steps) / wall,
                    s.balance().imbalance());
        for (int r = 0; r < world.size(); ++r) {
            Row row;
            std::memcpy(&row, all.data() + r * sizeof(Row), sizeof(Row));
            std::printf("%s{\"owned\": %.0f, \"ghosts\": %.0f, \"halo_bytes_per_step\": %.0f, \"messages_per_step\": %.0f, "
                        "\"halo_seconds_per_step\": %.3g}",
                        r ? ", " : "", row.owned, row.ghosts, row.bytes, row.messages, row.halo_seconds);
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
