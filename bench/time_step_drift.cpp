// How the operator's time-step bound moves between reference updates, and how far the solver's
// own warm-started power iteration is from a converged estimate (the measurement behind the
// amortized bound, METHOD.md section 6.3).
// Usage: time_step_drift [--scene FILE] [--set key=value]... [--steps N] [--every M]
//                        [--reference-iterations R] [--threads T]
// Runs the scene for N steps (default: to its end time). At every M-th reference update (default
// 10) it estimates omega_max^2 again with R more iterations (default 30) from the solver's vector,
// without changing the solver's own warm start, and prints one JSON line per checked update: the
// solver's estimate after each of its iterations and the converged one. The last line sums up:
// the largest shortfall of the solver's estimate against the converged one (the margin a bound
// needs), the change of the solver's estimate from one update to the next, and Evaluate phases
// per step (the checks' own iterations included). A run that goes unstable ends the loop there.
#include "ulsph/scenes.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

using namespace ulsph;

namespace {

struct Options {
    std::int64_t steps = -1;
    int every = 10;
    int reference_iterations = 30;
    int threads = 1;
};

template <int D>
void measure(const SceneConfig& c, const Options& o) {
    const SceneSetup<D> setup = build_scene<D>(c);
    Solver<D> sv(setup.body, c.settings, o.threads);
    const std::int64_t steps =
        o.steps >= 0 ? o.steps : static_cast<std::int64_t>(std::ceil(c.end_time / sv.dt() - 1e-9));
    double worst_shortfall = 0.0, worst_change = 0.0, previous = 0.0;
    std::int64_t checked = 0, updates_seen = 0, probe_evaluations = 0;
    std::vector<double> changes;
    std::string ended = "completed";
    for (std::int64_t k = 0; k < steps; ++k) {
        try {
            sv.step();
            sv.evaluate();
        } catch (const SimulationFailure& f) {
            ended = f.what();
            break;
        }
        if (sv.reference_updates() == updates_seen) continue;
        updates_seen = sv.reference_updates();
        const std::vector<double> own = sv.power_estimates();
        if (own.empty()) continue;
        if (previous > 0.0) {
            const double change = std::abs(own.back() - previous) / previous;
            changes.push_back(change);
            worst_change = std::max(worst_change, change);
        }
        previous = own.back();
        if (updates_seen % o.every != 0) continue;
        const std::int64_t before = sv.evaluations();
        const double converged = std::max(own.back(), sv.max_eigenvalue(o.reference_iterations, false));
        probe_evaluations += sv.evaluations() - before;
        const double shortfall = 1.0 - own.back() / converged;
        worst_shortfall = std::max(worst_shortfall, shortfall);
        ++checked;
        std::printf("{\"step\": %lld, \"time\": %.6g, \"update\": %lld, \"dt\": %.6g, \"dt_cfl\": %.6g, \"own\": [",
                    static_cast<long long>(sv.steps()), sv.time(), static_cast<long long>(updates_seen), sv.dt(),
                    sv.cfl_time_step());
        for (std::size_t i = 0; i < own.size(); ++i) std::printf("%s%.8g", i ? ", " : "", own[i]);
        std::printf("], \"converged\": %.8g, \"shortfall\": %.3e}\n", converged, shortfall);
        std::fflush(stdout);
    }
    std::sort(changes.begin(), changes.end());
    // The run's own Evaluate phases: all of them less the checks' iterations.
    const double own_evaluations_per_step = double(sv.evaluations() - probe_evaluations) /
                                            double(std::max<std::int64_t>(1, sv.steps()));
    const double median = changes.empty() ? 0.0 : changes[changes.size() / 2];
    const double p99 = changes.empty() ? 0.0 : changes[std::min(changes.size() - 1, changes.size() * 99 / 100)];
    std::printf("{\"summary\": true, \"scene\": \"%s\", \"formulation\": \"%s\", \"update_every\": %d, "
                "\"power_iterations\": %d, \"power_tolerance\": %.3g, \"dx\": %.6g, \"steps\": %lld, \"updates\": %lld, \"checked\": %lld, "
                "\"largest_shortfall\": %.3e, \"change_median\": %.3e, \"change_p99\": %.3e, \"change_max\": %.3e, "
                "\"dt_factor_min\": %.6g, \"evaluate_calls_per_step\": %.4f, \"ended\": \"%s\", \"own_evaluate_calls_per_step\": %.4f}\n",
                c.name.c_str(), formulation_name(c.settings.formulation), c.settings.update_every,
                c.settings.power_iterations, c.settings.power_tolerance, c.settings.spacing, static_cast<long long>(sv.steps()),
                static_cast<long long>(updates_seen), static_cast<long long>(checked), worst_shortfall, median, p99,
                worst_change, sv.dt_factor_min(), double(sv.evaluations()) / double(std::max<std::int64_t>(1, sv.steps())),
                ended.substr(0, ended.find(':')).c_str(), own_evaluations_per_step);
}

}  // namespace

int main(int argc, char** argv) {
    std::string scene = ULSPH_SOURCE_DIR "/scenes/bending_cylinder.toml";
    std::vector<Override> overrides;
    Options o;
    for (int k = 1; k < argc; k += 2) {
        if (k + 1 >= argc) {
            std::fprintf(stderr, "time_step_drift: option %s needs a value\n", argv[k]);
            return 2;
        }
        const std::string value = argv[k + 1];
        if (!std::strcmp(argv[k], "--scene")) scene = value;
        else if (!std::strcmp(argv[k], "--steps")) o.steps = std::stoll(value);
        else if (!std::strcmp(argv[k], "--every")) o.every = std::max(1, std::stoi(value));
        else if (!std::strcmp(argv[k], "--reference-iterations")) o.reference_iterations = std::stoi(value);
        else if (!std::strcmp(argv[k], "--threads")) o.threads = std::stoi(value);
        else if (!std::strcmp(argv[k], "--set") && value.find('=') != std::string::npos)
            overrides.push_back({value.substr(0, value.find('=')), value.substr(value.find('=') + 1)});
        else {
            std::fprintf(stderr, "time_step_drift: unknown option %s %s (see the usage at the top of %s)\n", argv[k],
                         value.c_str(), __FILE__);
            return 2;
        }
    }
    try {
        const SceneConfig c = load_scene(scene, overrides);
        if (c.dimension == 2) measure<2>(c, o);
        else measure<3>(c, o);
    } catch (const std::exception& e) {
        std::fprintf(stderr, "time_step_drift: %s\n", e.what());
        return 2;
    }
    return 0;
}
