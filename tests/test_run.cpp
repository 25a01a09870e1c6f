// A run refuses before work starts (estimate, limits, neighbour range, geometry), writes its
// folder truthfully (stale files removed, status running then replaced, interruption, warnings,
// failure hints) and reports the frames' size.
#include "support.hpp"

#include "ulsph/output.hpp"
#include "ulsph/plan.hpp"
#include "ulsph/runner.hpp"

#include <doctest/doctest.h>
#include <sys/resource.h>

#include <csignal>
#include <fstream>
#include <numbers>
#include <sstream>

using namespace ulsph;
namespace fs = std::filesystem;

namespace {

std::string slurp(const fs::path& p) {
    std::ifstream in(p);
    std::ostringstream s;
    s << in.rdbuf();
    return s.str();
}

bool has(const std::string& s, const std::string& part) { return s.find(part) != std::string::npos; }

SceneConfig scene(const std::string& name, std::vector<Override> o = {}) {
    return load_scene(std::string(ULSPH_SOURCE_DIR "/scenes/") + name + ".toml", o);
}

/// The SceneError message of plan_run, or "".
std::string refusal(const SceneConfig& c, RunLimits limits = {}) {
    try {
        plan_run(c, limits);
    } catch (const SceneError& e) {
        return e.what();
    }
    return "";
}

/// The SceneError message of building the scene's body, or "".
template <int D>
std::string geometry_error(const SceneConfig& c) {
    try {
        build_scene<D>(c);
    } catch (const SceneError& e) {
        return e.what();
    }
    return "";
}

fs::path fresh(const std::string& name) {
    const fs::path p = fs::temp_directory_path() / ("ulsph_test_run_" + name);
    fs::remove_all(p);
    return p;
}

}  // namespace

TEST_CASE("interior lattice neighbour counts and the sane range") {
    CHECK(lattice_neighbours(3, 1.3) == 80.0);  // |k| < 2.6: 6 + 12 + 8 + 6 + 24 + 24
    CHECK(lattice_neighbours(2, 1.3) == 20.0);  // |k| < 2.6: 4 + 4 + 4 + 8
    CHECK(lattice_neighbours(3, 0.7) == 6.0);
    CHECK(lattice_neighbours(2, 0.7) == 4.0);
    CHECK(lattice_neighbours(3, 0.9) == 26.0);
    CHECK(lattice_neighbours(2, 1e6) == doctest::Approx(std::numbers::pi * 4e12).epsilon(1e-12));
    CHECK(neighbour_range(2) == std::pair<double, double>{8.0, 300.0});
    CHECK(neighbour_range(3) == std::pair<double, double>{26.0, 1500.0});
}

TEST_CASE("the particle estimate equals the scene's body, for every scene") {
    const std::vector<std::pair<std::string, std::string>> cases{
        {"bending_cylinder", "0.05"}, {"rubber_rings", "0.0015"}, {"punch", "0.0005"}, {"oscillating_plate", "0.002"},
        {"twisting_column", "0.15"}};
    for (const auto& [name, dx] : cases) {
        CAPTURE(name);
        const SceneConfig c = scene(name, {{"discretization.spacing", dx}});
        const RunEstimate e = plan_run(c);
        const double n = c.dimension == 2 ? double(build_scene<2>(c).body.size()) : double(build_scene<3>(c).body.size());
        // The ring is estimated from its area; the lattices are counted as the builders lay them out.
        CHECK(std::abs(e.particles - n) <= (name == "rubber_rings" ? 0.02 * n : 0.0));
        CHECK(e.pairs == e.particles * e.neighbours);
        CHECK(e.steps == std::ceil(c.end_time / c.settings.time_step() - 1e-9));
        CHECK(e.bytes > 0.0);
    }
}

TEST_CASE("plan_run refuses with the estimate and the key or flag to change") {
    // Memory: the cylinder at 1 mm is about a billion particles.
    std::string e = refusal(scene("bending_cylinder", {{"discretization.spacing", "0.001"}}));
    CHECK(has(e, "bending_cylinder.toml: key 'discretization.spacing': the run needs about "));
    CHECK(has(e, "1.04e+09 particles"));
    CHECK(has(e, "80% of the available"));
    CHECK(has(e, "--max-memory"));
    RunLimits small;
    small.max_memory_bytes = 1e6;
    e = refusal(scene("bending_cylinder"), small);
    CHECK(has(e, "above the limit of 1 MB (set by --max-memory)"));
    // More particles than 32-bit neighbour indices address, whatever the memory limit.
    RunLimits huge;
    huge.max_memory_bytes = 1e30;
    e = refusal(scene("bending_cylinder", {{"discretization.spacing", "1e-4"}}), huge);
    CHECK(has(e, "more than the 2^31 - 1"));
    // Wall time: a tiny cfl, or a tiny fixed dt.
    e = refusal(scene("bending_cylinder", {{"discretization.cfl", "1e-6"}}));
    CHECK(has(e, "key 'discretization.cfl': the run needs 2.32e+09 steps"));
    CHECK(has(e, "--max-hours"));
    e = refusal(scene("bending_cylinder", {{"discretization.dt", "1e-300"}}), huge);
    CHECK(has(e, "key 'discretization.dt'"));
    RunLimits patient;
    patient.max_wall_hours = 1e4;
    CHECK(refusal(scene("bending_cylinder", {{"discretization.cfl", "1e-4"}}), patient).empty());
    // Neighbour counts outside the range, in both dimensions.
    e = refusal(scene("bending_cylinder", {{"discretization.h_over_dx", "0.7"}}));
    CHECK(has(e, "key 'discretization.h_over_dx': 0.7 gives 6 neighbours per interior particle in 3-D; expected 26 to"));
    e = refusal(scene("bending_cylinder", {{"discretization.h_over_dx", "1e6"}}));
    CHECK(has(e, "key 'discretization.h_over_dx': 1e+06 gives 3.35e+19 neighbours"));
    e = refusal(scene("punch", {{"discretization.h_over_dx", "0.7"}}));
    CHECK(has(e, "gives 4 neighbours per interior particle in 2-D; expected 8 to 300"));
    e = refusal(scene("punch", {{"discretization.h_over_dx", "6"}}));
    CHECK(has(e, "discretization.h_over_dx"));
    CHECK(refusal(scene("punch", {{"discretization.h_over_dx", "2"}})).empty());
}

TEST_CASE("plan_run warns about a fixed dt above the stability limit and a long run") {
    // dx / c = 0.08 / 46.33 = 1.73e-3 s
    RunEstimate e = plan_run(scene("bending_cylinder", {{"discretization.spacing", "0.08"}, {"discretization.dt", "0.004"}}));
    REQUIRE(e.warnings.size() == 1);
    CHECK(has(e.warnings[0], "discretization.dt = 0.004 s is 2.32 times dx / c"));
    CHECK(has(e.warnings[0], "above the stability limit"));
    CHECK(e.courant == doctest::Approx(0.004 * 46.3263756 / 0.08).epsilon(1e-6));
    e = plan_run(scene("bending_cylinder", {{"discretization.spacing", "0.08"}, {"discretization.dt", "0.0015"}}));
    CHECK(e.warnings.empty());
    RunLimits one_thread;  // the estimate divides by the threads: fix them
    one_thread.threads = 1;
    // cfl 0.001: 2.3e6 steps of 1.25e6 pairs, about 2.3 h at TL's 2.9 ns per pair-step (the
    // calibrated model; the old one made cfl 0.003 take over an hour, it now takes 0.8 h).
    e = plan_run(scene("bending_cylinder", {{"discretization.cfl", "0.001"}}), one_thread);
    REQUIRE(e.warnings.size() == 1);
    CHECK(has(e.warnings[0], "estimated wall time about"));
}

TEST_CASE("the wall-time estimate is pairs x steps x the model's cost per pair-step, and says what it assumes") {
    RunLimits one, two;
    one.threads = 1;
    two.threads = 2;
    const auto est = [&](const std::string& name, std::vector<Override> o, const RunLimits& l) {
        return plan_run(scene(name, std::move(o)), l);
    };
    const RunEstimate tl = est("bending_cylinder", {}, one);
    CHECK(tl.wall_seconds == doctest::Approx(tl.pairs * tl.steps * tl.pair_step_ns * 1e-9).epsilon(1e-12));
    CHECK(tl.pair_step_ns == pair_cost(3, Formulation::Total, HessianForm::Paper).step_ns);
    CHECK(has(tl.describe(), " on 1 thread (assumes "));
    CHECK(has(tl.describe(), " ns per neighbour pair per step on one core for TL in 3-D, measured on AMD EPYC)"));
    const RunEstimate tl2 = est("bending_cylinder", {}, two);
    CHECK(tl2.speedup == thread_speedup(2));
    CHECK(tl2.speedup > 1.0);
    CHECK(tl2.speedup <= 2.0);
    CHECK(tl2.wall_seconds == doctest::Approx(tl.wall_seconds / tl2.speedup).epsilon(1e-12));
    CHECK(has(tl2.describe(), "; 2 threads at "));
    // Updates cost: every 3 steps more than never, the updated form without updates as TL.
    const RunEstimate ul3 = est("bending_cylinder", {{"formulation.kind", "updated"}}, one);
    const RunEstimate ul0 = est("bending_cylinder", {{"formulation.kind", "updated"}, {"formulation.update_every", "0"}}, one);
    CHECK(ul0.pair_step_ns == tl.pair_step_ns);
    CHECK(ul3.pair_step_ns > ul0.pair_step_ns);
    CHECK(has(ul3.describe(), "for UL in 3-D, updates every 3 steps,"));
    CHECK(has(ul0.describe(), "for UL in 3-D, no updates,"));
    const RunEstimate st3 = est("bending_cylinder", {{"formulation.kind", "stabilized"}}, one);
    CHECK(st3.pair_step_ns > ul3.pair_step_ns);
    // The rings' quadratic Hessian difference costs more than the paper's form.
    const RunEstimate quad = est("rubber_rings", {}, one);
    const RunEstimate paper = est("rubber_rings", {{"formulation.hessian", "paper"}}, one);
    CHECK(quad.pair_step_ns > paper.pair_step_ns);
    CHECK(has(quad.describe(), "for stabilized UL (quadratic Hessian) in 2-D, updates every 3 steps,"));
    CHECK(pair_step_ns(PairCost{2.0, 30.0}, 3) == 12.0);
    CHECK(pair_step_ns(PairCost{2.0, 30.0}, 0) == 2.0);
}

TEST_CASE("a distributed run's estimate is per rank: its particles with ghosts, memory against a limit per rank, its work") {
    // The CSR loops: with the lattice stencil (no pair data) one process's run is smaller than a
    // rank's set-up, which still builds the whole body's neighbour list for the halo.
    const SceneConfig c = scene("bending_cylinder", {{"discretization.spacing", "0.03"},
                                                     {"discretization.pair_loops", "\"csr\""}});
    RunLimits one;
    one.threads = 1;
    one.available_memory = 8e9;
    const RunEstimate whole = plan_run(c, one);
    RunLimits four = one;
    four.processes = 4;
    four.processes_per_host = 2;
    const RunEstimate r = plan_run(c, four);
    CHECK(r.processes == 4);
    CHECK(r.particles == whole.particles);  // the body's
    CHECK(r.rank_ghosts > 0.0);
    CHECK(r.rank_particles == doctest::Approx(std::ceil(1.1 * whole.particles / 4) + r.rank_ghosts));
    CHECK(r.rank_particles < 0.5 * whole.particles);
    CHECK(r.rank_pairs == doctest::Approx(whole.pairs / 4));
    // Rank 0 holds a copy of the whole body for the history besides its part: more than one process.
    CHECK(r.bytes > whole.bytes);
    CHECK(r.other_rank_bytes < whole.bytes);
    // The default limit: 80% of the host's available memory shared by its ranks.
    CHECK(whole.memory_limit == doctest::Approx(0.8 * 8e9));
    CHECK(r.memory_limit == doctest::Approx(0.8 * 8e9 / 2));
    CHECK(has(r.memory_limit_source, "shared by 2 ranks on a host"));
    // The largest rank's work per step, and rank 0's copy evaluated at each output.
    CHECK(r.wall_seconds ==
          doctest::Approx((r.rank_pairs * r.steps + r.pairs * r.outputs) * r.pair_step_ns * 1e-9).epsilon(1e-12));
    CHECK(r.wall_seconds < 0.5 * whole.wall_seconds);
    const std::string d = r.describe();
    CHECK(has(d, "estimate per rank: 3.86e+04 particles on 4 ranks, the largest rank "));
    CHECK(has(d, " per rank on rank 0 (which also holds the whole body for the history), "));
    CHECK(has(d, " on 4 ranks of 1 thread each (assumes "));
    // The guard: refused when rank 0's estimate exceeds the limit per rank, though the whole body
    // on one process would fit in it.
    RunLimits tight = four;
    tight.max_memory_bytes = 0.5 * (whole.bytes + r.bytes);
    CHECK(refusal(c, RunLimits{.max_memory_bytes = tight.max_memory_bytes, .threads = 1}).empty());
    const std::string e = refusal(c, tight);
    CHECK(has(e, "key 'discretization.spacing': the run needs about " + format_bytes(r.bytes) + " per rank on rank 0 of 4"));
    CHECK(has(e, "above the limit of " + format_bytes(tight.max_memory_bytes) + " per rank (set by --max-memory)"));
    tight.max_memory_bytes = 1.01 * r.bytes;
    CHECK(refusal(c, tight).empty());
}

TEST_CASE("geometry that does not fit is an error naming the key") {
    CHECK(has(geometry_error<2>(scene("punch", {{"punch.half_width", "0.03"}})), "key 'punch.half_width'"));
    CHECK(has(geometry_error<2>(scene("punch", {{"punch.stroke", "0.02"}})), "key 'punch.stroke'"));
    CHECK(has(geometry_error<2>(scene("oscillating_plate", {{"plate.clamp_length", "0.25"}})), "key 'plate.clamp_length'"));
    CHECK(has(geometry_error<2>(scene("oscillating_plate", {{"plate.clamp_length", "0.0004"}})),
              "plate.clamp_length holds no particle"));
    const std::string all_fixed = geometry_error<3>(scene("bending_cylinder", {{"cylinder.fixed_layers", "81"}}));
    CHECK(has(all_fixed, "key 'cylinder.fixed_layers': 81 fixed layers, but the cylinder has only 81"));
    CHECK(geometry_error<3>(scene("bending_cylinder", {{"cylinder.fixed_layers", "80"}})).empty());
    CHECK(geometry_error<2>(scene("punch")).empty());
    CHECK(geometry_error<2>(scene("oscillating_plate")).empty());
}

TEST_CASE("duplicate particles are an invalid body, named by both indices") {
    auto body = test::block<2>({4, 4}, 0.01);
    body.position.push_back(body.position[5]);
    body.volume.push_back(1e-4);
    CHECK_THROWS_WITH_AS(body.validate(), "body: particles 5 and 16 are at the same position (duplicate particles)",
                         std::invalid_argument);
    CHECK_THROWS_AS(Solver<2>(body, test::settings(0.01), 1), std::invalid_argument);
    body.position.back()[0] += 1e-9;
    CHECK_NOTHROW(body.validate());
}

TEST_CASE("a rerun into the same folder removes the earlier frames and keeps other files") {
    const fs::path out = fresh("rerun");
    RunOptions opt;
    opt.threads = 2;
    opt.out_dir = out;
    const SceneConfig many = scene("bending_cylinder", {{"discretization.spacing", "0.08"},
                                                        {"scene.end_time", "0.01"},
                                                        {"output.every", "0.001"}});
    REQUIRE(run_scene(many, opt).frames == 11);
    fs::create_directories(out);
    std::ofstream(out / "notes.txt") << "mine";
    std::ofstream(out / "frames" / "picture.png") << "mine";
    const SceneConfig few = scene("bending_cylinder", {{"discretization.spacing", "0.08"},
                                                       {"scene.end_time", "0.01"},
                                                       {"output.every", "0.005"}});
    const RunSummary s = run_scene(few, opt);
    CHECK(s.frames == 3);
    int vtu = 0;
    for (const auto& e : fs::directory_iterator(out / "frames")) vtu += e.path().extension() == ".vtu";
    CHECK(vtu == 3);
    CHECK(fs::exists(out / "notes.txt"));
    CHECK(fs::exists(out / "frames" / "picture.png"));
    CHECK(has(slurp(out / "summary.json"), "\"status\": \"completed\""));
    // The frames' size is reported and is what is on disk.
    double bytes = 0.0;
    for (const auto& e : fs::directory_iterator(out / "frames"))
        if (e.path().extension() == ".vtu") bytes += double(fs::file_size(e.path()));
    CHECK(s.frame_bytes == bytes);
    CHECK(s.bytes_per_particle_frame == doctest::Approx(bytes / (double(s.particles) * 3)).epsilon(1e-12));
    CHECK(has(slurp(out / "summary.json"), "\"bytes_per_particle_frame\": "));
    fs::remove_all(out);
}

TEST_CASE("a distributed run's frames: a piece per process, a .pvtu naming them, and a rerun removes them all") {
    const fs::path out = fresh("pvtu");
    prepare_output_folder(out);
    FrameData f;  // two pieces of two and one particles
    f.points = 2;
    f.position = {0, 0, 0, 1, 0, 0};
    f.id = {1, 2};
    f.arrays = {{"J", 1, {1.0, 1.0}}, {"velocity", 3, {0, 0, 0, 0, 0, 0}}};
    FrameData g = f;
    g.points = 1;
    g.position = {2, 0, 0};
    g.id = {0};
    g.arrays = {{"J", 1, {1.0}}, {"velocity", 3, {0, 0, 0}}};
    {
        FrameWriter w(out, "cyl"), other(out, "cyl");  // process 0's writer and process 1's
        for (int frame = 0; frame < 2; ++frame) {
            const double b0 = w.write_piece(0.5 * frame, f, 0);
            const double b1 = other.write_piece(0.5 * frame, g, 1);
            w.write_parallel(0.5 * frame, f, 2, b0 + b1);
        }
        CHECK(w.frames() == 2);
        CHECK(other.frames() == 0);  // the other process lists nothing
        double bytes = 0.0;
        for (const auto& e : fs::directory_iterator(out / "frames")) bytes += double(fs::file_size(e.path()));
        CHECK(w.bytes() == bytes);
        CHECK_THROWS_AS(w.write_parallel(1.0, f, 2, 0.0), std::logic_error);  // no piece of a third frame yet
    }
    const std::string pvtu = slurp(out / "frames" / "cyl_00001.pvtu");
    CHECK(has(pvtu, "<VTKFile type=\"PUnstructuredGrid\""));
    CHECK(has(pvtu, "<PDataArray type=\"Int64\" Name=\"id\"/>"));
    CHECK(has(pvtu, "<PDataArray type=\"Float32\" Name=\"velocity\" NumberOfComponents=\"3\"/>"));
    CHECK(has(pvtu, "<PPoints>\n<PDataArray type=\"Float32\" NumberOfComponents=\"3\"/>\n</PPoints>"));
    CHECK(has(pvtu, "<Piece Source=\"cyl_00001_0.vtu\"/>\n<Piece Source=\"cyl_00001_1.vtu\"/>"));
    CHECK(has(slurp(out / "frames" / "cyl_00001_1.vtu"), "NumberOfPoints=\"1\""));
    const std::string pvd = slurp(out / "cyl.pvd");
    CHECK(has(pvd, "timestep=\"0.5\" part=\"0\" file=\"frames/cyl_00001.pvtu\""));
    // A run killed while writing leaves temporaries; the next run's clean-up takes them too.
    std::ofstream(out / "frames" / "cyl_00002.pvtu.tmp") << "half";
    std::ofstream(out / "frames" / "cyl_00002_0.vtu.tmp") << "half";
    std::ofstream(out / "frames" / "picture.png") << "mine";
    prepare_output_folder(out);
    std::vector<std::string> left;
    for (const auto& e : fs::directory_iterator(out / "frames")) left.push_back(e.path().filename().string());
    CHECK(left == std::vector<std::string>{"picture.png"});
    CHECK_FALSE(fs::exists(out / "cyl.pvd"));
    fs::remove_all(out);
}

namespace {

/// A full disk, as far as this process's writes go: files cannot grow past `bytes` (RLIMIT_FSIZE,
/// with SIGXFSZ ignored so that a write fails with EFBIG instead of killing the process), until
/// the guard goes out of scope.
class FileSizeLimit {
public:
    explicit FileSizeLimit(rlim_t bytes) {
        getrlimit(RLIMIT_FSIZE, &old_);
        old_handler_ = std::signal(SIGXFSZ, SIG_IGN);
        rlimit r = old_;
        r.rlim_cur = bytes;
        ok_ = setrlimit(RLIMIT_FSIZE, &r) == 0;
    }
    ~FileSizeLimit() {
        setrlimit(RLIMIT_FSIZE, &old_);
        std::signal(SIGXFSZ, old_handler_);
    }
    bool ok() const { return ok_; }

private:
    rlimit old_{};
    void (*old_handler_)(int) = SIG_DFL;
    bool ok_ = false;
};

/// Every file under dir whose name ends in .tmp.
std::vector<std::string> temporaries(const fs::path& dir) {
    std::vector<std::string> found;
    for (const auto& e : fs::recursive_directory_iterator(dir))
        if (e.path().string().ends_with(".tmp")) found.push_back(e.path().string());
    return found;
}

}  // namespace

TEST_CASE("a write that fails on a full disk keeps the previous file and leaves no temporary") {
    const fs::path out = fresh("full_disk_writer");
    fs::create_directories(out);
    write_file_atomically(out / "summary.json", "{\"status\": \"running\"}\n");
    std::string message;
    {
        FileSizeLimit full(0);
        REQUIRE(full.ok());
        try {
            write_file_atomically(out / "summary.json", "{\"status\": \"failed\"}\n");
        } catch (const OutputError& e) {
            message = e.what();
        }
    }
    CHECK(has(message, "error while writing " + (out / "summary.json.tmp").string() + " (File too large)"));
    CHECK(slurp(out / "summary.json") == "{\"status\": \"running\"}\n");
    CHECK(temporaries(out).empty());
    fs::remove_all(out);
}

TEST_CASE("a run whose disk fills up records the failure in summary.json and leaves no temporary") {
    const fs::path out = fresh("full_disk_run");
    RunOptions opt;
    opt.threads = 1;
    opt.out_dir = out;
    // The coarse cylinder's frames are 31 kB at rest and 62 kB after 20 steps, the summary and the
    // history under 3 kB: the first frame fails.
    const SceneConfig c = scene("bending_cylinder", {{"discretization.spacing", "0.08"}, {"scene.end_time", "0.01"}});
    std::string message;
    {
        FileSizeLimit full(16 * 1024);
        REQUIRE(full.ok());
        try {
            run_scene(c, opt);
        } catch (const OutputError& e) {
            message = e.what();
        }
    }
    CHECK(has(message, "error while writing " + (out / "frames" / "bending_cylinder_00000.vtu.tmp").string() +
                           " (File too large)"));
    const std::string summary = slurp(out / "summary.json");
    CHECK(has(summary, "\"status\": \"failed\""));
    CHECK(has(summary, "\"message\": \"output error: error while writing "));
    CHECK(temporaries(out).empty());
    fs::remove_all(out);
}

TEST_CASE("a stop request ends the run cleanly: status interrupted, a final row and frame, a readable index") {
    const fs::path out = fresh("stop");
    std::atomic<int> stop{15};  // as if SIGTERM had arrived before the first step
    RunOptions opt;
    opt.threads = 1;
    opt.out_dir = out;
    opt.stop = &stop;
    const RunSummary s = run_scene(scene("punch", {{"discretization.spacing", "0.001"}}), opt);
    CHECK(s.status == "interrupted");
    CHECK(s.signal == 15);
    CHECK(s.steps == 0);
    CHECK(has(s.message, "interrupted by signal 15"));
    const std::string summary = slurp(out / "summary.json");
    CHECK(has(summary, "\"status\": \"interrupted\""));
    CHECK(has(summary, "\"signal\": 15"));
    std::ifstream h(out / "history.csv");
    std::string line;
    int rows = -1;
    while (std::getline(h, line)) ++rows;
    CHECK(rows == 1);
    CHECK(s.frames == 1);
    const std::string pvd = slurp(out / "punch.pvd");
    CHECK(has(pvd, "file=\"frames/punch_00000.vtu\""));
    CHECK(has(pvd, "</VTKFile>"));
    CHECK(has(slurp(out / "frames" / "punch_00000.vtu"), "</VTKFile>"));
    fs::remove_all(out);
}

TEST_CASE("end-of-run warnings: the mode indicator and, without rigid shapes, the energy drift") {
    HistoryTable h;
    h.columns = {"time", "total_energy", "mode_indicator_max"};
    h.rows = {{0.0, 10.0, 0.0}, {0.1, 10.05, 0.4}, {0.2, 9.95, 0.9}};
    CHECK(run_warnings(h, false).empty());  // drift 0.5%, indicator 0.9
    h.rows.push_back({0.3, 9.8, 1.2});
    auto w = run_warnings(h, false);
    REQUIRE(w.size() == 2);
    CHECK(has(w[0], "mode_indicator_max reached 1.2 at t = 0.3 s (threshold 1)"));
    CHECK(has(w[1], "the total energy changed by 2% of its initial value (largest at t = 0.3 s; threshold 1%)"));
    w = run_warnings(h, true);  // contact takes energy out by design: no energy warning
    REQUIRE(w.size() == 1);
    CHECK(has(w[0], "mode_indicator_max"));
    WarningThresholds loose;
    loose.mode_indicator = 2.0;
    loose.energy_drift = 0.05;
    CHECK(run_warnings(h, false, loose).empty());
    h.rows = {{0.0, 0.0, 0.0}, {0.1, 5.0, 0.1}};  // a body at rest at t = 0: no relative drift
    CHECK(run_warnings(h, false).empty());
}

TEST_CASE("a completed run whose mode indicator crossed the threshold says so in summary.json") {
    const fs::path out = fresh("warn");
    RunOptions opt;
    opt.threads = 2;
    opt.out_dir = out;
    // Ten times the paper's speed: the fixed base layer shears the lattice at once.
    const RunSummary s = run_scene(scene("bending_cylinder", {{"discretization.spacing", "0.08"},
                                                              {"cylinder.velocity", "18.8"},
                                                              {"scene.end_time", "0.05"},
                                                              {"output.frames", "false"}}),
                                   opt);
    CHECK(s.status == "completed");
    REQUIRE(s.warnings.size() == 1);
    CHECK(has(s.warnings[0], "mode_indicator_max reached"));
    CHECK(has(slurp(out / "summary.json"), "\"warnings\": [\"mode_indicator_max reached"));
    const RunSummary calm = run_scene(scene("bending_cylinder", {{"discretization.spacing", "0.08"},
                                                                 {"scene.end_time", "0.05"},
                                                                 {"output.frames", "false"}}),
                                      opt);
    CHECK(calm.warnings.empty());
    CHECK(has(slurp(out / "summary.json"), "\"warnings\": []"));
    fs::remove_all(out);
}
