#include "ulsph/runner.hpp"

#include "ulsph/config.hpp"
#include "ulsph/output.hpp"
#include "ulsph/scenes.hpp"

#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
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

/// The scene's settings, written at the start (status "running") and again at the end.
JsonObject scene_info(const SceneConfig& c, const RunEstimate& est) {
    JsonObject info;
    info.add("scene", c.name).add("kind", c.kind).add("scene_file", c.file.string()).add("dimension", c.dimension);
    info.add("formulation", formulation_name(c.settings.formulation))
        .add("update_every", c.settings.update_every)
        .add("eta", c.settings.eta)
        .add("h_scale", c.settings.h_scale)
        .add("hourglass", c.settings.hourglass)
        .add("hessian", hessian_name(c.settings.hessian))
        .add("reference", reference_name(c.settings.reference))
        .add("update_strain", c.settings.update_strain)
        .add("measure_update_energy", c.settings.update_energy)
        .add("power_iterations", c.settings.power_iterations)
        .add("dt_control", time_step_control_name(c.settings.dt_control))
        .add("dt_safety", c.settings.dt_safety)
        .add("dt_min_factor", c.settings.dt_min_factor)
        .add("pair_loops", pair_loops_name(c.settings.pair_loops))
        .add("kernel", kernels::kernel_name(c.settings.kernel))
        .add("spacing", c.settings.spacing)
        .add("h_over_dx", c.settings.h_over_dx)
        .add("cfl", c.settings.cfl)
        .add("material", material_name(c.settings.material.model))
        .add("density", c.settings.material.density)
        .add("shear_modulus", c.settings.material.shear_modulus)
        .add("bulk_modulus", c.settings.material.bulk_modulus)
        .add("end_time", c.end_time)
        .add("version", std::string(version))
        .add("isa", std::string(isa));
    JsonObject e;
    e.add("particles", est.particles)
        .add("neighbour_pairs", est.pairs)
        .add("memory_bytes", est.bytes)
        .add("memory_limit_bytes", est.memory_limit)
        .add("steps", est.steps)
        .add("courant", est.courant)
        .add("wall_seconds", est.wall_seconds)
        .add("pair_step_ns", est.pair_step_ns)
        .add("speedup", est.speedup)
        .add("frame_bytes", est.frame_bytes);
    if (est.processes > 1)  // memory_bytes and wall_seconds are then the largest rank's
        e.add("processes", est.processes)
            .add("rank_particles", est.rank_particles)
            .add("rank_ghosts", est.rank_ghosts)
            .add("rank_pairs", est.rank_pairs)
            .add("other_rank_memory_bytes", est.other_rank_bytes);
    info.add_raw("estimate", e.str(2));
    return info;
}

std::string json_strings(const std::vector<std::string>& v) {
    std::string s = "[";
    for (std::size_t k = 0; k < v.size(); ++k) s += (k ? ", " : "") + json_escape(v[k]);
    return s + "]";
}

double peak_memory_bytes() {
    rusage u{};
    getrusage(RUSAGE_SELF, &u);
    return 1024.0 * static_cast<double>(u.ru_maxrss);  // kB on Linux
}

/// What the stages say about a failure is what happened; when the time step is the likely cause,
/// say so instead of their generic advice.
std::string failure_message(const SceneConfig& c, const RunEstimate& est, const WarningThresholds& th,
                            const std::string& what) {
    if (!(c.settings.dt && est.courant > th.courant)) return what;
    std::string m = what;
    const std::string generic = " (raise discretization.h_over_dx, or update the reference less often)";
    if (const auto p = m.find(generic); p != std::string::npos) m.erase(p, generic.size());
    std::ostringstream s;
    s.precision(3);
    s << m << "; likely cause: the fixed time step discretization.dt = " << *c.settings.dt << " s is " << est.courant
      << " times dx / c, above the stability limit (Courant number " << th.courant
      << "): lower discretization.dt, or remove it to use discretization.cfl";
    return s.str();
}

/// The scene's body (or a process's share of it), checked: a bad geometry is the scene's error.
template <int D>
void check_body(const SceneConfig& c, const Body<D>& body, bool share) {
    if (share && body.position.empty()) return;  // a share may be empty; the group refuses empty parts
    try {
        body.validate();
    } catch (const std::invalid_argument& e) {
        throw SceneError(c.file.string() + ": scene '" + c.kind + "' gives an invalid body: " + e.what());
    }
}

/// Collective: a distributed run's frame, each process's piece from its own particles, then
/// (once every piece is on disk) process 0's .pvtu and .pvd. A piece that cannot be written
/// fails the run on every process (OutputError) before anything lists the frame.
template <int D>
void write_pieces(SolverGroup<D>& group, FrameWriter& frames, double time, const std::vector<double>& mode) {
    const Solver<D>& sv = group.stepper();
    const State<D>& st = sv.state();
    const FrameData piece = frame_of<D>(sv, mode, st.owned);
    std::string error;
    double bytes = 0.0;
    try {
        bytes = frames.write_piece(time, piece, group.rank());
    } catch (const OutputError& e) {
        error = e.what();
    }
    if (const int failed = group.max_of(error.empty() ? 0 : group.rank() + 1); failed != 0)
        throw OutputError(!error.empty() ? error
                                         : "rank " + std::to_string(failed - 1) + " could not write its piece of frame " +
                                               std::to_string(frames.frames()) + " (its error says why)");
    bytes = group.sum_of(bytes);
    if (group.rank() == 0) frames.write_parallel(time, piece, group.processes(), bytes);
}

/// One history row's values after the clock: the energies, the probes and the mode indicator's
/// maximum and mean, from this process's solver and, for a group, over every process: the sums
/// exact, the extremes exact, each particle probe from the process that owns its particle, so that
/// the row is one process's on any number of them. Collective for a group; the row is valid on
/// the writer (process 0).
template <int D>
std::vector<double> output_row(const Solver<D>& sv, SolverGroup<D>* group, const std::vector<Probe<D>>& probes,
                               const std::vector<double>& mode, Index total) {
    const Energies e = sv.energies();  // collective: exact sums over the processes
    std::vector<double> row{sv.time(), e.kinetic, e.strain, e.total()};
    const State<D>& st = sv.state();
    const IndexRange all{0, sv.size()};
    const std::span<const IndexRange> own = st.is_part() ? std::span<const IndexRange>(st.owned)
                                                         : std::span<const IndexRange>(&all, 1);
    // This process's share: per probe (found, value), then the mode indicator's maximum.
    std::vector<double> mine;
    for (const Probe<D>& p : probes) {
        double found = 0.0, v = 0.0;
        if (p.kind == Probe<D>::Kind::Particle) {
            for (const IndexRange& r : own)
                for (Index i = r.begin; i < r.end && found == 0.0; ++i)
                    if (st.original_id[static_cast<std::size_t>(i)] == p.particle) found = 1.0, v = p.at(sv, i);
        } else if (p.kind != Probe<D>::Kind::Whole) {
            const bool largest = p.kind == Probe<D>::Kind::Max;
            v = largest ? -std::numeric_limits<double>::infinity() : std::numeric_limits<double>::infinity();
            for (const IndexRange& r : own)
                for (Index i = r.begin; i < r.end; ++i) v = largest ? std::max(v, p.at(sv, i)) : std::min(v, p.at(sv, i));
            found = 1.0;
        }
        mine.push_back(found);
        mine.push_back(v);
    }
    double mmax = 0.0;
    ExactSum msum;  // exact: the same bits on any number of processes
    for (const IndexRange& r : own)
        for (Index i = r.begin; i < r.end; ++i) {
            mmax = std::max(mmax, mode[static_cast<std::size_t>(i)]);
            msum.add(mode[static_cast<std::size_t>(i)]);
        }
    mine.push_back(mmax);
    std::vector<double> all_shares = mine;
    if (group) {
        all_shares = group->gather_of(mine);
        group->sum_of(std::span<ExactSum>(&msum, 1));
    }
    const std::size_t width = mine.size(), processes = all_shares.size() / width;
    for (std::size_t k = 0; k < probes.size(); ++k) {
        const Probe<D>& p = probes[k];
        double v = 0.0;
        if (p.kind == Probe<D>::Kind::Whole) {
            v = p.whole(sv);
        } else {
            const bool largest = p.kind == Probe<D>::Kind::Max;
            bool first = true;
            for (std::size_t q = 0; q < processes; ++q) {
                const double* at = all_shares.data() + q * width + 2 * k;
                if (at[0] == 0.0) continue;
                if (p.kind == Probe<D>::Kind::Particle) {
                    v = at[1];
                    break;
                }
                v = first ? at[1] : largest ? std::max(v, at[1]) : std::min(v, at[1]);
                first = false;
            }
            if (p.finish) v = p.finish(v);
        }
        row.push_back(v);
    }
    double mode_max = 0.0;
    for (std::size_t q = 0; q < processes; ++q) mode_max = std::max(mode_max, all_shares[q * width + width - 1]);
    row.push_back(mode_max);
    row.push_back(msum.value() / double(total));
    return row;
}

template <int D>
RunSummary run(const SceneConfig& c, const RunOptions& opt) {
    const auto t_start = Clock::now();
    RunSummary sum;
    sum.out_dir = opt.out_dir.empty() ? std::filesystem::path("out") / c.name : opt.out_dir;
    RunLimits limits = opt.limits;
    limits.threads = opt.threads;
    // Refusals come first: nothing is allocated or written for a run that cannot go ahead.
    // Several processes: they all step, process 0 alone writes (opt.write_outputs); each builds
    // only its own share of the body (the group's business), so here only the scene's probes,
    // shapes and counts (a filter that keeps no particle).
    const SolverGroupFactory<D>* factory = nullptr;
    if constexpr (D == 2) factory = opt.group_2d ? &opt.group_2d : nullptr;
    else factory = opt.group_3d ? &opt.group_3d : nullptr;
    SceneSetup<D> setup = factory ? prepare_scene_share<D>(c, limits, sum.estimate, opt.thresholds)
                                  : prepare_scene<D>(c, limits, sum.estimate, opt.thresholds);
    sum.warnings = sum.estimate.warnings;
    // Known before the solver exists, so that a set-up failure reports them truthfully.
    sum.particles = setup.total;
    sum.threads = resolved_threads(opt.threads);
    sum.dt = c.settings.time_step();

    const JsonObject info = scene_info(c, sum.estimate);
    const bool writer = opt.write_outputs;
    if (writer) prepare_output_folder(sum.out_dir);
    if (writer) {
        JsonObject j = info;
        j.add("particles", sum.particles).add("threads", sum.threads).add("pid", static_cast<std::int64_t>(getpid()));
        j.add("status", "running").add("message", "started; this file is replaced when the run ends");
        write_file_atomically(sum.out_dir / "summary.json", j.str() + "\n");
    }

    std::unique_ptr<Solver<D>> own;
    std::unique_ptr<SolverGroup<D>> group;
    Solver<D>* solver = nullptr;  // this process's: own, or the group's stepper
    std::unique_ptr<HistoryWriter> history;
    std::unique_ptr<FrameWriter> frames;
    std::string failure_json;
    std::ostream& pout = opt.progress_stream ? *opt.progress_stream : std::cerr;
    Progress progress(opt.progress, pout, c.end_time, sum.particles);
    std::int64_t total_steps = 0;
    int rank_particles = 0, rank_ghosts = 0;  // several processes: the largest part's, and ghosts
    HistoryTable table;
    std::exception_ptr fatal;  // out of memory or an output error: summary first, then rethrown
    try {
        if (factory) {
            const BodySource<D> source = [&c](const ParticleFilter<D>& keep) {
                SceneSetup<D> share = build_scene<D>(c, keep);
                check_body(c, share.body, true);
                return share;
            };
            group = (*factory)(source, c.settings, opt.threads);
            solver = &group->stepper();
        } else {
            own = std::make_unique<Solver<D>>(setup.body, c.settings, opt.threads);
            solver = own.get();
        }
        auto& sv = *solver;
        sum.threads = sv.threads();
        sum.dt = sv.dt();
        sum.neighbors_mean = group ? group->mean_neighbours() : sv.mean_neighbours();
        sum.bytes_per_particle = sv.bytes_per_particle();  // what the API reports

        std::vector<std::string> cols{"time", "kinetic_energy", "strain_energy", "total_energy"};
        for (const auto& p : setup.probes) cols.push_back(p.name);
        cols.push_back("mode_indicator_max");
        cols.push_back("mode_indicator_mean");
        // The energy the hourglass force has taken out so far (only with it: other histories keep their columns).
        const bool hourglass = c.settings.hourglass > 0.0;
        if (hourglass) cols.push_back("hourglass_energy");
        const bool updated = c.settings.formulation != Formulation::Total;
        if (updated) {
            cols.push_back("reference_updates");  // in the interval since the previous row
            // Sum over those updates of E(new ref) - E(old ref), only when it is measured.
            if (c.settings.update_energy) cols.push_back("update_energy");
            cols.push_back("dt");
        }
        if (writer) history = std::make_unique<HistoryWriter>(sum.out_dir / "history.csv", cols);
        table.columns = cols;
        // Several processes: each writes its piece of every frame, in the folder process 0 has
        // cleaned by the time it joins these collective calls; the largest part, for the summary.
        if (group) {
            const State<D>& st = sv.state();
            rank_particles = group->max_of(static_cast<int>(sv.size()));
            rank_ghosts = group->max_of(static_cast<int>(sv.size() - st.own_count()));
        }
        if (c.write_frames && (writer || group)) frames = std::make_unique<FrameWriter>(sum.out_dir, c.name);

        // The planned count at the solver's initial step (the operator bound may already have
        // shrunk it); the loop itself runs to end_time, since dt may change at reference updates.
        total_steps = static_cast<std::int64_t>(std::ceil(c.end_time / sv.dt() - 1e-9));
        double next_output = 0.0;
        double step_seconds = 0.0;
        std::int64_t updates_before = 0;
        double update_energy_before = 0.0;
        for (;;) {
            const auto t0 = Clock::now();
            if (group)
                group->evaluate();  // collective, reference updates included
            else
                sv.evaluate();
            step_seconds += seconds_since(t0);
            int signal = opt.stop ? opt.stop->load(std::memory_order_relaxed) : 0;
            // Every process ends at the same step: a signal seen by one stops them all.
            if (group) signal = group->max_of(signal);
            const bool last = sv.time() >= c.end_time - 1e-9 * sv.dt() || signal != 0;
            const bool due = last || sv.time() >= next_output - 1e-6 * sv.dt();
            if (due) {
                // Every process takes part (the row's reductions, the frame's pieces); the writer writes.
                const std::vector<double> mode = sv.mode_indicator();
                std::vector<double> row = output_row<D>(sv, group.get(), setup.probes, mode, setup.total);
                if (hourglass) row.push_back(sv.hourglass_energy());  // the same on every process (exact sums)
                if (updated) {
                    row.push_back(double(sv.reference_updates() - updates_before));
                    if (c.settings.update_energy) row.push_back(sv.update_energy() - update_energy_before);
                    row.push_back(sv.dt());
                    updates_before = sv.reference_updates();
                    update_energy_before = sv.update_energy();
                }
                if (writer) {
                    history->row(row);
                    table.rows.push_back(row);
                    if (frames && !group) frames->write(sv.time(), frame_of<D>(sv, mode));
                }
                if (group && frames) write_pieces(*group, *frames, sv.time(), mode);
            }
            if (due) {
                // The next output time after this one, computed rather than stepped so that a
                // tiny output.every cannot loop.
                next_output = (std::floor((sv.time() + 1e-6 * sv.dt()) / c.output_every) + 1.0) * c.output_every;
            }
            if (last) {
                if (signal != 0 && sv.time() < c.end_time - 1e-9 * sv.dt()) sum.signal = signal;
                break;
            }
            const auto t1 = Clock::now();
            if (group)
                group->step();
            else
                sv.step();
            step_seconds += seconds_since(t1);
            progress.update(sv.steps(), sv.time());
        }
        progress.update(sv.steps(), sv.time(), true);
        sum.step_seconds = step_seconds;
        if (sum.signal) {
            sum.status = "interrupted";
            sum.message = "interrupted by signal " + std::to_string(sum.signal) + " (" + strsignal(sum.signal) +
                          ") after " + std::to_string(sv.steps()) + " steps, at t = " + json_number(sv.time()) +
                          " s; the outputs so far are complete";
        } else {
            sum.status = "completed";
            sum.message = "completed " + std::to_string(sv.steps()) + " steps to t = " + json_number(sv.time()) + " s";
            for (auto& w : run_warnings(table, !setup.body.shapes.empty(), opt.thresholds)) sum.warnings.push_back(w);
        }
    } catch (const SimulationFailure& f) {
        sum.status = "failed";
        sum.message = failure_message(c, sum.estimate, opt.thresholds, f.what());
        JsonObject fj;
        fj.add("particle", static_cast<std::int64_t>(f.particle())).add("step", f.step()).add("time", f.time());
        failure_json = fj.str(2);
    } catch (const std::bad_alloc&) {
        sum.status = "failed";
        sum.message = "out of memory (estimated " + format_bytes(sum.estimate.bytes) + ")";
        fatal = std::current_exception();
    } catch (const OutputError& e) {
        sum.status = "failed";
        sum.message = std::string("output error: ") + e.what();
        fatal = std::current_exception();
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
    sum.frame_bytes = frames ? frames->bytes() : 0.0;
    sum.bytes_per_particle_frame = sum.frames ? sum.frame_bytes / (double(sum.particles) * sum.frames) : 0.0;
    sum.wall_seconds = seconds_since(t_start);
    sum.particle_steps_per_second =
        sum.step_seconds > 0 ? double(sum.particles) * double(sum.steps) / sum.step_seconds : 0.0;

    JsonObject j = info;
    if (solver) {
        const auto& sv = *solver;
        const auto finite_or_null = [](double v) { return std::isfinite(v) ? v : -1.0; };
        j.add("pair_loops_used", pair_loops_name(sv.pair_loops()))
            .add("dt_cfl", sv.cfl_time_step())
            .add("dt_final", sv.dt())
            .add("dt_factor_min", sv.dt_factor_min())
            .add("dt_stable_min", finite_or_null(sv.stable_time_step_min()))
            .add("reference_updates", static_cast<std::int64_t>(sv.reference_updates()))
            .add("evaluate_calls", sv.evaluations())
            .add("gradient_calls", sv.gradient_evaluations())
            .add("evaluate_calls_per_step", sv.steps() > 0 ? double(sv.evaluations()) / double(sv.steps()) : 0.0);
        if (c.settings.update_energy) j.add("update_energy", sv.update_energy());
    }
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
        .add("peak_memory_bytes", peak_memory_bytes())
        .add("frames", sum.frames)
        .add("frame_bytes", sum.frame_bytes)
        .add("bytes_per_particle_frame", sum.bytes_per_particle_frame);
    if (group) {  // what the estimate's rank_particles and rank_ghosts model
        JsonObject r;
        r.add("processes", group->processes()).add("particles_max", rank_particles).add("ghosts_max", rank_ghosts);
        for (const auto& [name, value] : group->figures()) r.add(name, value);
        j.add_raw("ranks", r.str(2));
    }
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
    if (setup.summarize && !fatal) setup.summarize(table, j);
    j.add("status", sum.status).add("message", sum.message);
    if (sum.signal) j.add("signal", sum.signal);
    j.add_raw("warnings", json_strings(sum.warnings));
    if (!failure_json.empty()) j.add_raw("failure", failure_json);
    // On a full disk the summary may not fit: then the scene's settings with the status and message
    // only (a smaller file may still fit). When neither does, summary.json stays the last one
    // written (status "running") and the error says so. The run's own error is the one reported.
    const std::filesystem::path summary_file = sum.out_dir / "summary.json";
    const auto try_write = [&summary_file, writer](const JsonObject& o) {
        if (!writer) return std::string();  // another process of a group writes
        try {
            write_file_atomically(summary_file, o.str() + "\n");
            return std::string();
        } catch (const OutputError& e) {
            return std::string(e.what());
        }
    };
    std::string unwritten = try_write(j);
    if (unwritten.empty() && !fatal) return sum;
    if (!fatal) {  // the run ended, its summary does not fit
        sum.status = "failed";
        sum.message = "output error: " + unwritten;
        fatal = std::make_exception_ptr(OutputError(unwritten));
    }
    if (!unwritten.empty()) {
        JsonObject small = info;
        small.add("particles", sum.particles).add("status", sum.status).add("message", sum.message);
        unwritten = try_write(small);
    }
    if (!unwritten.empty()) {
        try {
            std::rethrow_exception(fatal);
        } catch (const OutputError& e) {
            throw OutputError(std::string(e.what()) + "; summary.json could not be updated either (" + unwritten +
                              "): it is the one written at the start, status \"running\"");
        }
    }
    std::rethrow_exception(fatal);
}

}  // namespace

std::vector<std::string> run_warnings(const HistoryTable& h, bool has_shapes, const WarningThresholds& th) {
    std::vector<std::string> w;
    const auto t = h.column("time"), mode = h.column("mode_indicator_max"), E = h.column("total_energy");
    std::ostringstream s;
    s.precision(3);
    if (!mode.empty()) {
        const auto k = static_cast<std::size_t>(std::max_element(mode.begin(), mode.end()) - mode.begin());
        if (mode[k] > th.mode_indicator) {
            s << "mode_indicator_max reached " << mode[k] << " at t = " << t[k] << " s (threshold " << th.mode_indicator
              << "): the particle arrangement is distorted (zero-energy modes or large distortion); "
                 "see the mode_indicator field of the frames";
            w.push_back(s.str());
        }
    }
    if (!has_shapes && E.size() >= 2 && E[0] > 0.0) {
        std::size_t k = 0;
        for (std::size_t q = 1; q < E.size(); ++q)
            if (std::abs(E[q] - E[0]) > std::abs(E[k] - E[0])) k = q;
        const double drift = std::abs(E[k] - E[0]) / E[0];
        if (drift > th.energy_drift) {
            s.str("");
            s << "the total energy changed by " << 100.0 * drift << "% of its initial value (largest at t = " << t[k]
              << " s; threshold " << 100.0 * th.energy_drift << "%)";
            w.push_back(s.str());
        }
    }
    return w;
}

template <int D>
FrameData frame_of(const Solver<D>& sv, std::vector<double> mode_indicator) {
    const IndexRange all{0, sv.size()};
    return frame_of<D>(sv, mode_indicator, std::span<const IndexRange>(&all, 1));
}

template <int D>
FrameData frame_of(const Solver<D>& sv, const std::vector<double>& mode_indicator, std::span<const IndexRange> ranges) {
    FrameData f;
    Index n = 0;
    for (const IndexRange& r : ranges) n += r.end - r.begin;
    f.points = n;
    f.position.resize(static_cast<std::size_t>(3 * n), 0.0);
    f.id.resize(static_cast<std::size_t>(n));
    FrameData::Array disp{"displacement", 3, std::vector<double>(static_cast<std::size_t>(3 * n), 0.0)};
    FrameData::Array vel{"velocity", 3, std::vector<double>(static_cast<std::size_t>(3 * n), 0.0)};
    FrameData::Array J{"J", 1, std::vector<double>(static_cast<std::size_t>(n))};
    FrameData::Array vm{"von_mises", 1, std::vector<double>(static_cast<std::size_t>(n))};
    FrameData::Array szz{"sigma_zz", 1, std::vector<double>(static_cast<std::size_t>(n))};
    FrameData::Array mode{"mode_indicator", 1, std::vector<double>(static_cast<std::size_t>(n))};
    const auto v = sv.synchronized_velocity();
    std::size_t k = 0;
    for (const IndexRange& r : ranges)
        for (Index i = r.begin; i < r.end; ++i, ++k) {
            const Vec<D> x = sv.position(i), X = sv.initial_position(i);
            for (int a = 0; a < D; ++a) {
                f.position[3 * k + a] = x[a];
                disp.values[3 * k + a] = x[a] - X[a];
                vel.values[3 * k + a] = v[static_cast<std::size_t>(i)][a];
            }
            f.id[k] = sv.state().original_id[static_cast<std::size_t>(i)];
            J.values[k] = sv.deformation_gradient(i).determinant();
            const Eigen::Matrix3d s = sv.cauchy_stress(i);
            vm.values[k] = kernels::von_mises(s(0, 0), s(1, 1), s(2, 2), s(0, 1), s(1, 2), s(2, 0));
            szz.values[k] = s(2, 2);
            mode.values[k] = mode_indicator[static_cast<std::size_t>(i)];
        }
    f.arrays = {std::move(disp), std::move(vel), std::move(J), std::move(vm), std::move(szz), std::move(mode)};
    return f;
}

template FrameData frame_of<2>(const Solver<2>&, std::vector<double>);
template FrameData frame_of<3>(const Solver<3>&, std::vector<double>);
template FrameData frame_of<2>(const Solver<2>&, const std::vector<double>&, std::span<const IndexRange>);
template FrameData frame_of<3>(const Solver<3>&, const std::vector<double>&, std::span<const IndexRange>);

template <int D>
SceneSetup<D> prepare_scene(const SceneConfig& c, const RunLimits& limits, RunEstimate& estimate,
                            const WarningThresholds& thresholds) {
    estimate = plan_run(c, limits, thresholds);
    SceneSetup<D> setup = build_scene<D>(c);
    check_body(c, setup.body, false);
    return setup;
}

template <int D>
SceneSetup<D> prepare_scene_share(const SceneConfig& c, const RunLimits& limits, RunEstimate& estimate,
                                  const WarningThresholds& thresholds) {
    estimate = plan_run(c, limits, thresholds);
    return build_scene<D>(c, ParticleFilter<D>([](Index, const Vec<D>&) { return false; }));
}

template SceneSetup<2> prepare_scene<2>(const SceneConfig&, const RunLimits&, RunEstimate&, const WarningThresholds&);
template SceneSetup<3> prepare_scene<3>(const SceneConfig&, const RunLimits&, RunEstimate&, const WarningThresholds&);
template SceneSetup<2> prepare_scene_share<2>(const SceneConfig&, const RunLimits&, RunEstimate&, const WarningThresholds&);
template SceneSetup<3> prepare_scene_share<3>(const SceneConfig&, const RunLimits&, RunEstimate&, const WarningThresholds&);

RunSummary run_scene(const SceneConfig& config, const RunOptions& options) {
    if (config.dimension == 2) return run<2>(config, options);
    return run<3>(config, options);
}

}  // namespace ulsph
