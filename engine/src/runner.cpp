#include "ulsph/runner.hpp"

#include "ulsph/config.hpp"
#include "ulsph/output.hpp"
#include "ulsph/scenes.hpp"

#include <chrono>
#include <cmath>
#include <iostream>
#include <sstream>

namespace ulsph {
namespace {

using Clock = std::chrono::steady_clock;
double seconds_since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

std::string format_duration(double s) {
    std::ostringstream o;
    if (!std::isfinite(s) || s < 0) return "?";
    if (s < 60) o << static_cast<int>(std::ceil(s)) << " s";
    else if (s < 3600) o << static_cast<int>(s / 60) << " min " << static_cast<int>(std::fmod(s, 60)) << " s";
    else o << static_cast<int>(s / 3600) << " h " << static_cast<int>(std::fmod(s, 3600) / 60) << " min";
    return o.str();
}

class Progress {
public:
    Progress(ProgressMode mode, std::ostream& out, double end_time, Index particles)
        : mode_(mode), out_(out), end_(end_time), n_(particles), t0_(Clock::now()), last_(t0_) {}

    void update(std::int64_t step, double t, bool force = false) {
        if (mode_ == ProgressMode::Off) return;
        const double since = std::chrono::duration<double>(Clock::now() - last_).count();
        if (!force && since < (mode_ == ProgressMode::Update ? 0.25 : 10.0)) return;
        last_ = Clock::now();
        const double wall = seconds_since(t0_);
        const double frac = end_ > 0 ? std::min(1.0, t / end_) : 1.0;
        const double eta = frac > 0 ? wall * (1.0 - frac) / frac : NAN;
        const double rate = wall > 0 ? double(n_) * double(step) / wall : 0.0;
        std::ostringstream line;
        line.setf(std::ios::fixed);
        line.precision(4);
        line << "step " << step << "  t = " << t << " s  ";
        line.precision(1);
        line << 100.0 * frac << "%  ETA " << format_duration(eta) << "  ";
        line.precision(2);
        line << rate / 1e6 << " M particle-steps/s";
        if (mode_ == ProgressMode::Update)
            out_ << "\r" << line.str() << "\033[K" << std::flush;
        else
            out_ << line.str() << "\n" << std::flush;
    }
    void finish() {
        if (mode_ == ProgressMode::Update) out_ << "\n" << std::flush;
    }

private:
    ProgressMode mode_;
    std::ostream& out_;
    double end_;
    Index n_;
    Clock::time_point t0_, last_;
};

template <int D>
RunSummary run(const SceneConfig& c, const RunOptions& opt) {
    const auto t_start = Clock::now();
    RunSummary sum;
    sum.out_dir = opt.out_dir.empty() ? std::filesystem::path("out") / c.name : opt.out_dir;
    std::filesystem::create_directories(sum.out_dir);

    SceneSetup<D> setup = build_scene<D>(c);
    sum.particles = setup.body.size();

    JsonObject info;
    info.add("scene", c.name).add("kind", c.kind).add("scene_file", c.file.string()).add("dimension", c.dimension);
    info.add("formulation", formulation_name(c.settings.formulation))
        .add("update_every", c.settings.update_every)
        .add("eta", c.settings.eta)
        .add("h_scale", c.settings.h_scale)
        .add("kernel", kernels::kernel_name(c.settings.kernel))
        .add("spacing", c.settings.spacing)
        .add("h_over_dx", c.settings.h_over_dx)
        .add("cfl", c.settings.cfl)
        .add("material", material_name(c.settings.material.model))
        .add("density", c.settings.material.density)
        .add("shear_modulus", c.settings.material.shear_modulus)
        .add("bulk_modulus", c.settings.material.bulk_modulus)
        .add("end_time", c.end_time)
        .add("version", std::string(version));

    std::unique_ptr<Solver<D>> solver;
    std::unique_ptr<HistoryWriter> history;
    std::unique_ptr<FrameWriter> frames;
    std::string failure_json;
    std::ostream& pout = opt.progress_stream ? *opt.progress_stream : std::cerr;
    Progress progress(opt.progress, pout, c.end_time, sum.particles);
    std::int64_t total_steps = 0;
    HistoryTable table;
    try {
        solver = std::make_unique<Solver<D>>(setup.body, c.settings, opt.threads);
        auto& sv = *solver;
        sum.threads = sv.threads();
        sum.dt = sv.dt();
        sum.neighbors_mean = sv.state().neighbours.mean_neighbours();
        sum.bytes_per_particle = double(sv.bytes()) / double(sv.size());

        std::vector<std::string> cols{"time", "kinetic_energy", "strain_energy", "total_energy"};
        for (const auto& p : setup.probes) cols.push_back(p.name);
        cols.push_back("mode_indicator_max");
        cols.push_back("mode_indicator_mean");
        history = std::make_unique<HistoryWriter>(sum.out_dir / "history.csv", cols);
        table.columns = cols;
        if (c.write_frames) frames = std::make_unique<FrameWriter>(sum.out_dir, c.name);

        total_steps = static_cast<std::int64_t>(std::ceil(c.end_time / sv.dt() - 1e-9));
        double next_output = 0.0;
        double step_seconds = 0.0;
        for (std::int64_t n = 0;; ++n) {
            const auto t0 = Clock::now();
            sv.evaluate();
            step_seconds += seconds_since(t0);
            const bool last = n == total_steps;
            if (last || sv.time() >= next_output - 1e-6 * sv.dt()) {
                const Energies e = sv.energies();
                std::vector<double> row{sv.time(), e.kinetic, e.strain, e.total()};
                for (const auto& p : setup.probes) row.push_back(p.eval(sv));
                const std::vector<double> mode = sv.mode_indicator();
                double mmax = 0.0, msum = 0.0;
                for (double m : mode) {
                    mmax = std::max(mmax, m);
                    msum += m;
                }
                row.push_back(mmax);
                row.push_back(msum / double(mode.size()));
                history->row(row);
                table.rows.push_back(row);
                if (frames) frames->write(sv.time(), frame_of<D>(sv, mode));
                while (next_output <= sv.time() + 1e-6 * sv.dt()) next_output += c.output_every;
            }
            if (last) break;
            const auto t1 = Clock::now();
            sv.step();
            step_seconds += seconds_since(t1);
            progress.update(sv.steps(), sv.time());
        }
        progress.update(sv.steps(), sv.time(), true);
        sum.step_seconds = step_seconds;
        sum.status = "completed";
        sum.message = "completed " + std::to_string(sv.steps()) + " steps to t = " + json_number(sv.time()) + " s";
    } catch (const SimulationFailure& f) {
        sum.status = "failed";
        sum.message = f.what();
        JsonObject fj;
        fj.add("particle", static_cast<std::int64_t>(f.particle())).add("step", f.step()).add("time", f.time());
        failure_json = fj.str(2);
    }
    progress.finish();
    if (solver) {
        sum.steps = solver->steps();
        sum.final_time = solver->time();
        if (sum.step_seconds == 0.0) {
            for (const auto& t : solver->pipeline().timings()) sum.step_seconds += t.seconds;
        }
    }
    sum.frames = frames ? frames->frames() : 0;
    sum.wall_seconds = seconds_since(t_start);
    sum.particle_steps_per_second =
        sum.step_seconds > 0 ? double(sum.particles) * double(sum.steps) / sum.step_seconds : 0.0;

    JsonObject j = info;
    j.add("particles", sum.particles)
        .add("neighbors_mean", sum.neighbors_mean)
        .add("steps", sum.steps)
        .add("planned_steps", total_steps)
        .add("dt", sum.dt)
        .add("final_time", sum.final_time)
        .add("threads", sum.threads)
        .add("wall_seconds", sum.wall_seconds)
        .add("step_seconds", sum.step_seconds)
        .add("particle_steps_per_second", sum.particle_steps_per_second)
        .add("bytes_per_particle", sum.bytes_per_particle)
        .add("frames", sum.frames);
    std::string stages = "[";
    std::string fields = "[";
    if (solver) {
        bool first = true;
        for (const auto& t : solver->pipeline().timings()) {
            JsonObject s;
            s.add("name", t.name).add("seconds", t.seconds).add("calls", t.calls);
            stages += (first ? "\n    " : ",\n    ") + s.str(4);
            first = false;
        }
        first = true;
        for (Field f : solver->pipeline().fields()) {
            fields += (first ? "" : ", ") + json_escape(field_info(f).name);
            first = false;
        }
    }
    j.add_raw("stages", stages + (stages.size() > 1 ? "\n  ]" : "]"));
    j.add_raw("fields", fields + "]");
    if (setup.summarize) setup.summarize(table, j);
    j.add("status", sum.status).add("message", sum.message);
    if (!failure_json.empty()) j.add_raw("failure", failure_json);
    write_file_atomically(sum.out_dir / "summary.json", j.str() + "\n");
    return sum;
}

}  // namespace

template <int D>
FrameData frame_of(const Solver<D>& sv, std::vector<double> mode_indicator) {
    FrameData f;
    const Index n = sv.size();
    f.points = n;
    f.position.resize(static_cast<std::size_t>(3 * n), 0.0);
    f.id.resize(static_cast<std::size_t>(n));
    FrameData::Array disp{"displacement", 3, std::vector<double>(static_cast<std::size_t>(3 * n), 0.0)};
    FrameData::Array vel{"velocity", 3, std::vector<double>(static_cast<std::size_t>(3 * n), 0.0)};
    FrameData::Array J{"J", 1, std::vector<double>(static_cast<std::size_t>(n))};
    FrameData::Array vm{"von_mises", 1, std::vector<double>(static_cast<std::size_t>(n))};
    FrameData::Array szz{"sigma_zz", 1, std::vector<double>(static_cast<std::size_t>(n))};
    FrameData::Array mode{"mode_indicator", 1, std::move(mode_indicator)};
    const auto v = sv.synchronized_velocity();
    for (Index i = 0; i < n; ++i) {
        const std::size_t k = static_cast<std::size_t>(i);
        const Vec<D> x = sv.position(i), X = sv.initial_position(i);
        for (int a = 0; a < D; ++a) {
            f.position[3 * k + a] = x[a];
            disp.values[3 * k + a] = x[a] - X[a];
            vel.values[3 * k + a] = v[k][a];
        }
        f.id[k] = sv.state().original_id[k];
        J.values[k] = sv.deformation_gradient(i).determinant();
        const Eigen::Matrix3d s = sv.cauchy_stress(i);
        vm.values[k] = kernels::von_mises(s(0, 0), s(1, 1), s(2, 2), s(0, 1), s(1, 2), s(2, 0));
        szz.values[k] = s(2, 2);
    }
    f.arrays = {std::move(disp), std::move(vel), std::move(J), std::move(vm), std::move(szz), std::move(mode)};
    return f;
}

template FrameData frame_of<2>(const Solver<2>&, std::vector<double>);
template FrameData frame_of<3>(const Solver<3>&, std::vector<double>);

RunSummary run_scene(const SceneConfig& config, const RunOptions& options) {
    if (config.dimension == 2) return run<2>(config, options);
    return run<3>(config, options);
}

}  // namespace ulsph
