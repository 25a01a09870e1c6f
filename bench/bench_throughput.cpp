// End-to-end throughput of a scene's step loop: particle-steps per second (no output, reference
// updates included), Evaluate phases per step and bytes per particle, at the thread counts asked for.
// Usage: bench_throughput [--scene FILE] [--dx 0.02] [--steps 200] [--threads 1,2]
//                         [--formulation total] [--set key=value]...
// The scene defaults to scenes/bending_cylinder.toml; --dx and --formulation are shorthands for
// --set discretization.spacing=... and --set formulation.kind=... . Prints one JSON object per
// line, one per thread count.
#include "ulsph/scenes.hpp"

#include <chrono>
#include <cstdio>
#include <cstring>
#include <sstream>
#include <string>
#include <vector>

using namespace ulsph;

namespace {

template <int D>
void measure(const SceneConfig& c, const std::vector<int>& thread_counts, int steps) {
    const SceneSetup<D> setup = build_scene<D>(c);
    for (int threads : thread_counts) {
        Solver<D> sv(setup.body, c.settings, threads);
        for (int k = 0; k < 10; ++k) sv.step();  // warm up caches and pages
        const auto updates_before = sv.reference_updates();
        const auto evaluations_before = sv.evaluations(), gradients_before = sv.gradient_evaluations();
        const std::vector<StageTiming> stages_before = sv.pipeline().timings();
        const auto t0 = std::chrono::steady_clock::now();
        for (int k = 0; k < steps; ++k) sv.step();
        const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        // Seconds per stage over the measured steps (a stage run by the solver outside the step,
        // e.g. the power iteration's Evaluate, counts in its stage); "solver" is the rest.
        std::string stages;
        double staged = 0.0;
        const std::vector<StageTiming> stages_after = sv.pipeline().timings();
        for (std::size_t k = 0; k < stages_after.size(); ++k) {
            // The same entry before the timed steps: by position (two phases may have stages of the
            // same name), or by name for a group of stages run as one loop (pipeline.hpp), which
            // appears at its first run.
            StageTiming before;
            if (k < stages_before.size() && stages_before[k].name == stages_after[k].name)
                before = stages_before[k];
            else
                for (const auto& t : stages_before)
                    if (t.name == stages_after[k].name) before = t;
            const double ds = stages_after[k].seconds - before.seconds;
            const long long calls = static_cast<long long>(stages_after[k].calls - before.calls);
            if (calls == 0) continue;
            staged += ds;
            char buf[256];
            std::snprintf(buf, sizeof buf, "%s{\"name\": \"%s\", \"seconds\": %.4f, \"calls\": %lld}",
                          stages.empty() ? "" : ", ", stages_after[k].name.c_str(), ds, calls);
            stages += buf;
        }
        std::printf("{\"scene\": \"%s\", \"formulation\": \"%s\", \"update_every\": %d, \"dx\": %.6g, "
                    "\"particles\": %lld, \"neighbors_mean\": %.2f, \"threads\": %d, \"steps\": %d, "
                    "\"reference_updates\": %lld, \"seconds\": %.4f, \"particle_steps_per_second\": %.6g, "
                    "\"solver_seconds\": %.4f, \"evaluate_calls_per_step\": %.4f, \"gradient_calls_per_step\": %.4f, "
                    "\"bytes_per_particle\": %.1f, \"pair_loops\": \"%s\", \"stages\": [%s]}\n",
                    c.name.c_str(), formulation_name(c.settings.formulation), c.settings.update_every,
                    c.settings.spacing, static_cast<long long>(sv.size()), sv.mean_neighbours(),
                    threads, steps, static_cast<long long>(sv.reference_updates() - updates_before), s,
                    double(sv.size()) * steps / s, s - staged, double(sv.evaluations() - evaluations_before) / steps,
                    double(sv.gradient_evaluations() - gradients_before) / steps, sv.bytes_per_particle(),
                    pair_loops_name(sv.pair_loops()), stages.c_str());
        std::fflush(stdout);
    }
}

}  // namespace

int main(int argc, char** argv) {
    std::string scene = ULSPH_SOURCE_DIR "/scenes/bending_cylinder.toml", threads_arg = "1,2";
    std::vector<Override> overrides;
    int steps = 200;
    for (int k = 1; k < argc; k += 2) {
        if (k + 1 >= argc) {
            std::fprintf(stderr, "bench_throughput: option %s needs a value\n", argv[k]);
            return 2;
        }
        const std::string value = argv[k + 1];
        if (!std::strcmp(argv[k], "--scene")) scene = value;
        else if (!std::strcmp(argv[k], "--dx")) overrides.push_back({"discretization.spacing", value});
        else if (!std::strcmp(argv[k], "--formulation")) overrides.push_back({"formulation.kind", value});
        else if (!std::strcmp(argv[k], "--steps")) steps = std::stoi(value);
        else if (!std::strcmp(argv[k], "--threads")) threads_arg = value;
        else if (!std::strcmp(argv[k], "--set") && value.find('=') != std::string::npos)
            overrides.push_back({value.substr(0, value.find('=')), value.substr(value.find('=') + 1)});
        else {
            std::fprintf(stderr, "bench_throughput: unknown option %s %s (see the usage at the top of %s)\n",
                         argv[k], value.c_str(), __FILE__);
            return 2;
        }
    }
    std::vector<int> thread_counts;
    std::stringstream ss(threads_arg);
    for (std::string t; std::getline(ss, t, ',');) thread_counts.push_back(std::stoi(t));
    try {
        const SceneConfig c = load_scene(scene, overrides);
        if (c.dimension == 2) measure<2>(c, thread_counts, steps);
        else measure<3>(c, thread_counts, steps);
    } catch (const std::exception& e) {
        std::fprintf(stderr, "bench_throughput: %s\n", e.what());
        return 2;
    }
    return 0;
}
