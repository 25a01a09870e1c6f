// End-to-end throughput of the bending cylinder: particle-steps per second of the solver's
// step loop (no output), at 1 and 2 threads.
// Usage: bench_throughput [--dx 0.02] [--steps 200] [--threads 1,2] [--formulation total]
// Prints one JSON object per line, one per thread count.
#include "ulsph/scenes.hpp"

#include <chrono>
#include <cstdio>
#include <cstring>
#include <sstream>
#include <string>
#include <vector>

using namespace ulsph;

int main(int argc, char** argv) {
    std::string dx = "0.02", formulation = "total", threads_arg = "1,2";
    int steps = 200;
    for (int k = 1; k + 1 < argc; k += 2) {
        if (!std::strcmp(argv[k], "--dx")) dx = argv[k + 1];
        else if (!std::strcmp(argv[k], "--steps")) steps = std::atoi(argv[k + 1]);
        else if (!std::strcmp(argv[k], "--threads")) threads_arg = argv[k + 1];
        else if (!std::strcmp(argv[k], "--formulation")) formulation = argv[k + 1];
        else {
            std::fprintf(stderr, "bench_throughput: unknown option %s\n", argv[k]);
            return 2;
        }
    }
    const SceneConfig c = load_scene(ULSPH_SOURCE_DIR "/scenes/bending_cylinder.toml",
                                     {{"discretization.spacing", dx}, {"formulation.kind", formulation}});
    const SceneSetup<3> setup = build_scene<3>(c);
    std::vector<int> thread_counts;
    std::stringstream ss(threads_arg);
    for (std::string t; std::getline(ss, t, ',');) thread_counts.push_back(std::stoi(t));
    for (int threads : thread_counts) {
        Solver<3> sv(setup.body, c.settings, threads);
        for (int k = 0; k < 10; ++k) sv.step();  // warm up caches and pages
        const auto t0 = std::chrono::steady_clock::now();
        for (int k = 0; k < steps; ++k) sv.step();
        const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        std::printf("{\"scene\": \"bending_cylinder\", \"formulation\": \"%s\", \"dx\": %s, \"particles\": %lld, "
                    "\"neighbors_mean\": %.2f, \"threads\": %d, \"steps\": %d, \"seconds\": %.4f, "
                    "\"particle_steps_per_second\": %.6g}\n",
                    formulation.c_str(), dx.c_str(), static_cast<long long>(sv.size()),
                    sv.state().neighbours.mean_neighbours(), threads, steps, s, double(sv.size()) * steps / s);
        std::fflush(stdout);
    }
    return 0;
}
