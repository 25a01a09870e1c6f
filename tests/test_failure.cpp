// A run that goes unstable stops with a message naming the particle, the step and the time,
// and the outputs written before stay readable.
#include "support.hpp"

#include "ulsph/runner.hpp"

#include <doctest/doctest.h>

#include <cmath>
#include <fstream>
#include <limits>
#include <sstream>

using namespace ulsph;

namespace {

std::string slurp(const std::filesystem::path& p) {
    std::ifstream in(p);
    std::ostringstream s;
    s << in.rdbuf();
    return s.str();
}

}  // namespace

TEST_CASE("an unstable time step stops the run with a named particle, step and time") {
    const auto out = std::filesystem::temp_directory_path() / "ulsph_test_failure";
    std::filesystem::remove_all(out);
    // dt far above the CFL limit (Courant number ~2.3) blows up within a few dozen steps.
    const SceneConfig c = load_scene(ULSPH_SOURCE_DIR "/scenes/bending_cylinder.toml",
                                     {{"discretization.spacing", "0.08"},
                                      {"discretization.dt", "0.004"},
                                      {"output.every", "0.004"}});
    RunOptions opt;
    opt.threads = 2;
    opt.out_dir = out;
    const RunSummary s = run_scene(c, opt);
    CHECK(s.status == "failed");
    CHECK(s.steps > 0);
    CHECK(s.steps < 500);
    CHECK(s.message.find("step " + std::to_string(s.steps)) != std::string::npos);
    CHECK(s.message.find("particle ") != std::string::npos);
    CHECK(s.message.find(" s: particle") != std::string::npos);
    // The hint names the cause: the fixed dt is above the stability limit, not the kernel support.
    CHECK(s.message.find("likely cause: the fixed time step discretization.dt = 0.004 s is 2.32 times dx / c, "
                         "above the stability limit") != std::string::npos);
    CHECK(s.message.find("h_over_dx") == std::string::npos);
    REQUIRE(s.warnings.size() == 1);
    CHECK(s.warnings[0].find("above the stability limit") != std::string::npos);

    // summary.json records the failure.
    const std::string summary = slurp(out / "summary.json");
    CHECK(summary.find("\"status\": \"failed\"") != std::string::npos);
    CHECK(summary.find("\"failure\"") != std::string::npos);
    // history.csv: a header and complete rows with finite numbers only.
    std::ifstream h(out / "history.csv");
    std::string line;
    std::getline(h, line);
    const auto columns = std::count(line.begin(), line.end(), ',') + 1;
    CHECK(columns == 10);  // time, 3 energies, tip_ux, max_ux, szz_base, min_J, 2 mode indicators
    int rows = 0;
    while (std::getline(h, line)) {
        ++rows;
        std::stringstream ss(line);
        std::string cell;
        int n = 0;
        while (std::getline(ss, cell, ',')) {
            ++n;
            const double v = std::stod(cell);
            CHECK(std::isfinite(v));
        }
        CHECK(n == columns);
    }
    CHECK(rows >= 2);
    // The frame index is complete and names only frames that exist.
    const std::string pvd = slurp(out / "bending_cylinder.pvd");
    CHECK(pvd.find("</VTKFile>") != std::string::npos);
    std::size_t pos = 0;
    int frames = 0;
    while ((pos = pvd.find("file=\"", pos)) != std::string::npos) {
        pos += 6;
        const std::string f = pvd.substr(pos, pvd.find('"', pos) - pos);
        CHECK(std::filesystem::exists(out / f));
        CHECK(slurp(out / f).find("</VTKFile>") != std::string::npos);
        ++frames;
    }
    CHECK(frames == rows);
    CHECK(frames == s.frames);
    std::filesystem::remove_all(out);
}

TEST_CASE("a NaN position is reported with the particle, never propagated (CSR and stencil loops)") {
    const double dx = 0.01;
    const auto body = test::block<3>({6, 6, 6}, dx);
    for (PairLoops loops : {PairLoops::Csr, PairLoops::Stencil}) {
    INFO(pair_loops_name(loops));
    Settings settings = test::settings(dx);
    settings.pair_loops = loops;
    Solver<3> solver(body, settings, 2);
    solver.step();
    const Index victim = solver.internal(100);
    solver.mutable_state().particles.vec(Field::Position).c[1][victim] = std::numeric_limits<double>::quiet_NaN();
    try {
        solver.evaluate();
        FAIL("expected a SimulationFailure");
    } catch (const SimulationFailure& f) {
        // The NaN reaches F of the victim and of its neighbours; the lowest internal index among
        // them is reported, by its body index.
        const NeighbourList nl = brute_force_neighbours<3>(solver.state().particles.vec(Field::InitialPosition),
                                                           solver.size(), settings.support_radius());
        Index first = victim;
        for (Index p = nl.begin(victim); p < nl.end(victim); ++p)
            first = std::min(first, static_cast<Index>(nl.indices[static_cast<std::size_t>(p)]));
        const Index expected = solver.state().original_id[static_cast<std::size_t>(first)];
        CHECK(f.particle() == expected);
        CHECK(std::string(f.what()).find("particle " + std::to_string(expected) + " at") != std::string::npos);
        CHECK(f.step() == 1);
        CHECK(std::string(f.what()).find("not finite") != std::string::npos);
        CHECK(std::string(f.what()).find("step 1, t = ") != std::string::npos);
    }
    }
}

TEST_CASE("an inverted particle is reported as J <= 0") {
    const double dx = 0.01;
    const auto body = test::block<3>({6, 6, 6}, dx);
    Solver<3> solver(body, test::settings(dx), 1);
    test::deform<3>(solver.mutable_state(), [](const Vec<3>& X) { return Vec<3>(-X[0], X[1], X[2]); });
    CHECK_THROWS_WITH_AS(solver.evaluate(), doctest::Contains("J = det F = -1"), SimulationFailure);
}
