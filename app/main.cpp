// ulsph: the command-line program. `ulsph run SCENE [--set section.key=value]... [--threads N]
// [--out DIR] [--max-memory SIZE] [--max-hours H]`; `ulsph describe SCENE [--set ...] [--all]
// [--json]` prints the stages the scene's formulation (or every one) runs, phase by phase, with
// their declared reads and writes. Exit codes (docs/running.md, "Exit codes"):
// 0 completed; 1 internal error; 2 bad scene, key or argument, or a run refused before it
// starts; 3 the run went unstable (outputs so far are kept); 4 an output could not be written;
// 5 out of memory; 128 + N interrupted by signal N (130 SIGINT, 143 SIGTERM), outputs complete.
#include "ulsph/config.hpp"
#include "ulsph/describe.hpp"
#include "ulsph/runner.hpp"
#include "ulsph/scene.hpp"
#ifdef ULSPH_WITH_MPI
#include "ulsph/comm/distributed.hpp"
#endif

#include <CLI/CLI.hpp>

#include <algorithm>
#include <atomic>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <iostream>
#include <memory>
#include <new>
#include <utility>
#include <unistd.h>

namespace {

std::atomic<int> stop_signal{0};  // lock-free: safe to store from a signal handler

extern "C" void on_signal(int sig) { stop_signal.store(sig, std::memory_order_relaxed); }

/// SIGINT and SIGTERM end the step loop cleanly; a second one kills (SA_RESETHAND).
void install_signal_handlers() {
    struct sigaction sa {};
    sa.sa_handler = on_signal;
    sigemptyset(&sa.sa_mask);
    sa.sa_flags = SA_RESETHAND;
    sigaction(SIGINT, &sa, nullptr);
    sigaction(SIGTERM, &sa, nullptr);
}

std::string file_list(const std::filesystem::path& dir) {
    std::string s;
    for (const char* f : {"summary.json", "history.csv"})
        if (std::filesystem::exists(dir / f)) s += std::string(s.empty() ? "" : ", ") + f;
    if (std::filesystem::exists(dir / "frames")) s += std::string(s.empty() ? "" : ", ") + "frames and .pvd";
    return s;
}

/// The number of processes of the MPI job this one was started in by a launcher (mpirun,
/// mpiexec), 1 if none: read from the launchers' environment (Open MPI, MPICH and its
/// descendants), so the check needs no MPI library.
int launcher_ranks(int& rank) {
    const std::pair<const char*, const char*> vars[] = {{"OMPI_COMM_WORLD_SIZE", "OMPI_COMM_WORLD_RANK"},
                                                        {"PMI_SIZE", "PMI_RANK"}};
    for (const auto& [size_var, rank_var] : vars)
        if (const char* v = std::getenv(size_var)) {
            const char* r = std::getenv(rank_var);
            rank = r ? std::atoi(r) : 0;
            return std::max(1, std::atoi(v));
        }
    rank = 0;
    return 1;
}

}  // namespace

int main(int argc, char** argv) {
    CLI::App app{"ulsph: stabilized updated-Lagrangian corrected SPH for hyperelastic solids"};
    app.set_version_flag("--version", std::string(ulsph::version) + " (instruction set " + ulsph::isa + ")");
    app.require_subcommand(1);
    auto* run = app.add_subcommand("run", "run a scene file");
    std::string scene;
    std::vector<std::string> sets;
    int threads = 0;
    std::string out;
    std::string progress = "auto";
    std::uint64_t max_memory = 0;
    double max_hours = ulsph::RunLimits{}.max_wall_hours;
    run->add_option("scene", scene, "scene file (TOML)")->required();
    run->add_option("--set", sets, "override a scalar scene key: --set section.key=value (repeatable)");
    run->add_option("--threads", threads, "worker threads (default: all hardware threads)")
        ->check(CLI::Range(1, 1024));
    run->add_option("--out", out, "output folder (default out/<scene name>)");
    run->add_option("--progress", progress, "progress display: auto, line, update or off")
        ->check(CLI::IsMember({"auto", "line", "update", "off"}));
    run->add_option("--max-memory", max_memory,
                    "refuse a run whose estimated memory exceeds this size, e.g. 4GB or 500MB (default: 80% of the "
                    "available memory)")
        ->transform(CLI::AsSizeValue(false));
    run->add_option("--max-hours", max_hours, "refuse a run whose estimated wall time exceeds this (default 24)")
        ->check(CLI::PositiveNumber);
    auto* describe = app.add_subcommand("describe", "print the stages a scene runs, phase by phase, with the fields "
                                                    "each reads and writes (nothing is run)");
    bool every_formulation = false, json = false;
    describe->add_option("scene", scene, "scene file (TOML)")->required();
    describe->add_option("--set", sets, "override a scalar scene key: --set section.key=value (repeatable)");
    describe->add_flag("--all", every_formulation,
                       "every formulation on the scene's body (total, updated, stabilized with each Hessian form, "
                       "the filtered reference), not only the scene's own");
    describe->add_flag("--json", json, "JSON for tools (tools/architecture) instead of text");
    try {
        app.parse(argc, argv);
    } catch (const CLI::ParseError& e) {
        // --help and --version exit 0; every other parse error is a bad argument.
        const int code = app.exit(e);
        return code == 0 ? 0 : 2;
    }

    if (describe->parsed()) {
        try {
            std::vector<ulsph::Override> overrides;
            for (const auto& s : sets) overrides.push_back(ulsph::parse_override(s));
            const ulsph::SceneDescription d = ulsph::describe_scene(ulsph::load_scene(scene, overrides), every_formulation);
            std::cout << (json ? d.json() : d.text());
            return 0;
        } catch (const ulsph::SceneError& e) {
            std::fprintf(stderr, "ulsph: %s\n", e.what());
            return 2;
        } catch (const std::exception& e) {
            std::fprintf(stderr, "ulsph: internal error: %s\n", e.what());
            return 1;
        }
    }

    int rank = 0;
    const int ranks = launcher_ranks(rank);
#ifdef ULSPH_WITH_MPI
    // Several processes: the scene on every rank (comm::distributed_runs); rank 0 speaks and writes.
    std::unique_ptr<ulsph::comm::Session> mpi;
    if (ranks > 1) mpi = std::make_unique<ulsph::comm::Session>(&argc, &argv);
#else
    // N copies of a one-process run would each run the whole scene into the same folder.
    if (ranks > 1) {
        if (rank == 0)
            std::fprintf(stderr,
                         "ulsph: started as %d processes by an MPI launcher, but this ulsph was built without MPI "
                         "and runs a scene on one process (its threads: --threads); the %d copies would each run the "
                         "whole scene into the same output folder. Run it without mpirun, or build with MPI "
                         "(tools/setup installs Open MPI).\n",
                         ranks, ranks);
        return 2;
    }
#endif
    const bool speak = rank == 0;

    try {
        std::vector<ulsph::Override> overrides;
        for (const auto& s : sets) overrides.push_back(ulsph::parse_override(s));
        const ulsph::SceneConfig config = ulsph::load_scene(scene, overrides);
        ulsph::RunOptions opt;
        opt.threads = threads;
        opt.out_dir = out;
        opt.limits.max_memory_bytes = static_cast<double>(max_memory);
        opt.limits.max_wall_hours = max_hours;
        opt.stop = &stop_signal;
#ifdef ULSPH_WITH_MPI
        if (mpi) {
            if (const std::string why = ulsph::comm::why_not_distributed(config); !why.empty()) {
                if (speak) std::fprintf(stderr, "ulsph: the scene cannot run on %d ranks: %s\n", ranks, why.c_str());
                return 2;
            }
            ulsph::comm::distributed_runs(opt, ulsph::comm::Communicator(MPI_COMM_WORLD));
        }
#endif
        if (!speak)
            opt.progress = ulsph::ProgressMode::Off;
        else if (progress == "auto")
            opt.progress = isatty(fileno(stderr)) ? ulsph::ProgressMode::Update : ulsph::ProgressMode::Lines;
        else
            opt.progress = progress == "line" ? ulsph::ProgressMode::Lines
                           : progress == "update" ? ulsph::ProgressMode::Update
                                                  : ulsph::ProgressMode::Off;
        if (speak)
            std::cout << "ulsph " << ulsph::version << ": scene '" << config.name << "' (" << config.kind << ", "
                  << config.dimension << "-D, "
                  << (config.settings.formulation == ulsph::Formulation::Total     ? "total Lagrangian"
                      : config.settings.formulation == ulsph::Formulation::Updated ? "updated Lagrangian"
                                                                                    : "stabilized updated Lagrangian")
                  << "), dx = " << config.settings.spacing << " m, to t = " << config.end_time << " s" << std::endl;
        ulsph::RunLimits limits = opt.limits;
        limits.threads = threads;
        const ulsph::RunEstimate estimate = ulsph::plan_run(config, limits, opt.thresholds);
        if (speak) {
            std::cout << estimate.describe() << std::endl;
            for (const auto& w : estimate.warnings) std::fprintf(stderr, "ulsph: warning: %s\n", w.c_str());
        }

        install_signal_handlers();
        const ulsph::RunSummary s = ulsph::run_scene(config, opt);
        if (!speak) return s.status == "interrupted" ? 128 + s.signal : s.ok() ? 0 : 3;
        std::printf("%s: %lld particles (%.1f neighbours each), %lld steps of dt = %.4g s, %d thread%s\n",
                    s.status.c_str(), static_cast<long long>(s.particles), s.neighbors_mean,
                    static_cast<long long>(s.steps), s.dt, s.threads, s.threads == 1 ? "" : "s");
        if (s.steps > 0)
            std::printf("wall %.2f s (stepping %.2f s), %.3g particle-steps/s, %.0f bytes/particle, %d frames "
                        "(%.1f bytes per particle-frame)\n",
                        s.wall_seconds, s.step_seconds, s.particle_steps_per_second, s.bytes_per_particle, s.frames,
                        s.bytes_per_particle_frame);
        if (ranks > 1) std::printf("on %d MPI ranks of %d thread%s each\n", ranks, s.threads, s.threads == 1 ? "" : "s");
        std::printf("outputs in %s (%s)\n", s.out_dir.string().c_str(), file_list(s.out_dir).c_str());
        std::fflush(stdout);
        for (std::size_t k = estimate.warnings.size(); k < s.warnings.size(); ++k)
            std::fprintf(stderr, "ulsph: warning: %s\n", s.warnings[k].c_str());
        if (s.status == "interrupted") {
            std::fprintf(stderr, "ulsph: %s\n", s.message.c_str());
            return 128 + s.signal;
        }
        if (!s.ok()) {
            std::fprintf(stderr, "ulsph: run failed: %s\n", s.message.c_str());
            return 3;
        }
        return 0;
    } catch (const ulsph::SceneError& e) {
        if (speak) std::fprintf(stderr, "ulsph: %s\n", e.what());  // every rank has the same
        return 2;
    } catch (const ulsph::OutputError& e) {
        std::fprintf(stderr, "ulsph: output error: %s\n", e.what());
        return 4;
    } catch (const std::filesystem::filesystem_error& e) {
        std::fprintf(stderr, "ulsph: output error: %s\n", e.what());
        return 4;
    } catch (const std::bad_alloc&) {
        std::fprintf(stderr, "ulsph: out of memory (lower the resolution: raise discretization.spacing)\n");
        return 5;
    } catch (const std::exception& e) {
        std::fprintf(stderr, "ulsph: internal error: %s\n", e.what());
        return 1;
    }
}
