// ulsph: the command-line program. `ulsph run SCENE [--set section.key=value]... [--threads N]
// [--out DIR]`. Exit codes: 0 completed, 2 bad scene or arguments, 3 the run failed
// numerically (outputs so far are kept), 4 an output could not be written.
#include "ulsph/config.hpp"
#include "ulsph/runner.hpp"
#include "ulsph/scene.hpp"

#include <CLI/CLI.hpp>

#include <cstdio>
#include <iostream>
#include <unistd.h>

int main(int argc, char** argv) {
    CLI::App app{"ulsph: stabilized updated-Lagrangian corrected SPH for hyperelastic solids"};
    app.set_version_flag("--version", std::string(ulsph::version));
    app.require_subcommand(1);
    auto* run = app.add_subcommand("run", "run a scene file");
    std::string scene;
    std::vector<std::string> sets;
    int threads = 0;
    std::string out;
    std::string progress = "auto";
    run->add_option("scene", scene, "scene file (TOML)")->required();
    run->add_option("--set", sets, "override a scalar scene key: --set section.key=value (repeatable)");
    run->add_option("--threads", threads, "worker threads (default: all hardware threads)")
        ->check(CLI::Range(1, 1024));
    run->add_option("--out", out, "output folder (default out/<scene name>)");
    run->add_option("--progress", progress, "progress display: auto, line, update or off")
        ->check(CLI::IsMember({"auto", "line", "update", "off"}));
    CLI11_PARSE(app, argc, argv);

    try {
        std::vector<ulsph::Override> overrides;
        for (const auto& s : sets) overrides.push_back(ulsph::parse_override(s));
        const ulsph::SceneConfig config = ulsph::load_scene(scene, overrides);
        ulsph::RunOptions opt;
        opt.threads = threads;
        opt.out_dir = out;
        if (progress == "auto")
            opt.progress = isatty(fileno(stderr)) ? ulsph::ProgressMode::Update : ulsph::ProgressMode::Lines;
        else
            opt.progress = progress == "line" ? ulsph::ProgressMode::Lines
                           : progress == "update" ? ulsph::ProgressMode::Update
                                                  : ulsph::ProgressMode::Off;
        std::cout << "ulsph " << ulsph::version << ": scene '" << config.name << "' (" << config.kind << ", "
                  << config.dimension << "-D, "
                  << (config.settings.formulation == ulsph::Formulation::Total     ? "total Lagrangian"
                      : config.settings.formulation == ulsph::Formulation::Updated ? "updated Lagrangian"
                                                                                    : "stabilized updated Lagrangian")
                  << "), dx = " << config.settings.spacing << " m, to t = " << config.end_time << " s"
                  << std::endl;
        const ulsph::RunSummary s = ulsph::run_scene(config, opt);
        std::printf("%s: %lld particles (%.1f neighbours each), %lld steps of dt = %.4g s, %d thread%s\n",
                    s.status.c_str(), static_cast<long long>(s.particles), s.neighbors_mean,
                    static_cast<long long>(s.steps), s.dt, s.threads, s.threads == 1 ? "" : "s");
        std::printf("wall %.2f s (stepping %.2f s), %.3g particle-steps/s, %.0f bytes/particle, %d frames\n",
                    s.wall_seconds, s.step_seconds, s.particle_steps_per_second, s.bytes_per_particle, s.frames);
        std::printf("outputs in %s (summary.json, history.csv%s)\n", s.out_dir.string().c_str(),
                    s.frames ? ", frames and .pvd" : "");
        if (!s.ok()) {
            std::fprintf(stderr, "ulsph: run failed: %s\n", s.message.c_str());
            return 3;
        }
        return 0;
    } catch (const ulsph::SceneError& e) {
        std::fprintf(stderr, "ulsph: %s\n", e.what());
        return 2;
    } catch (const std::exception& e) {
        std::fprintf(stderr, "ulsph: error: %s\n", e.what());
        return 4;
    }
}
