// The embedding API (docs/embedding.md): bodies from host arrays, settings in code with the scene
// files' messages, bulk reads and external forces in the host's order, host stages and executors,
// and the same stage list and bytes per particle as summary.json.
#include "support.hpp"

#include "ulsph/config.hpp"
#include "ulsph/runner.hpp"
#include "ulsph/scene.hpp"

#include <doctest/doctest.h>

#include <algorithm>
#include <cstring>
#include <fstream>
#include <iostream>
#include <map>
#include <numeric>
#include <random>
#include <regex>
#include <sstream>
#include <thread>

using namespace ulsph;

namespace {

/// A jittered 2-D block given in a shuffled host order, so that host and internal numbering differ.
struct HostBlock {
    std::vector<double> x, v, volume;
    Index n = 0;
};
HostBlock host_block(int nx, int ny, double dx, unsigned seed) {
    const Body<2> b = test::block<2>({nx, ny}, dx, 0.2);
    std::vector<std::size_t> order(b.position.size());
    std::iota(order.begin(), order.end(), std::size_t{0});
    std::shuffle(order.begin(), order.end(), std::mt19937(seed));
    HostBlock h;
    h.n = static_cast<Index>(order.size());
    for (std::size_t k : order) {
        const Vec<2> x = b.position[k];
        h.x.insert(h.x.end(), {x[0], x[1]});
        h.v.insert(h.v.end(), {-30.0 * x[1], 30.0 * x[0] + 0.5});  // a spin: F and stresses are not trivial
        h.volume.push_back(b.volume[k]);
    }
    return h;
}

/// The SettingError (or SceneError) message of f, or "".
template <class F>
std::string message_of(F&& f) {
    try {
        f();
    } catch (const std::exception& e) {
        return e.what();
    }
    return "";
}


/// A small oscillating plate scene with keys ("section.key", TOML value) added or replaced.
std::string plate_scene(const std::map<std::string, std::string>& keys) {
    std::map<std::string, std::map<std::string, std::string>> sections{
        {"scene", {{"kind", "\"oscillating_plate\""}, {"end_time", "0.01"}}},
        {"discretization", {{"spacing", "0.004"}}},
        {"material", {{"shear_modulus", "715563.4"}, {"bulk_modulus", "3252032.5"}}},
    };
    for (const auto& [key, value] : keys) sections[key.substr(0, key.find('.'))][key.substr(key.find('.') + 1)] = value;
    std::string text;
    for (const auto& [section, entries] : sections) {
        text += "[" + section + "]\n";
        for (const auto& [k, v] : entries) text += k + " = " + v + "\n";
    }
    return text;
}

/// The stage names of a summary.json, in order.
std::vector<std::string> summary_stages(const std::string& json) {
    const auto begin = json.find("\"stages\"");
    const auto end = json.find(']', begin);
    const std::string part = json.substr(begin, end - begin);
    std::vector<std::string> out;
    const std::regex name("\"name\": \"([a-z_]+)\"");
    for (auto it = std::sregex_iterator(part.begin(), part.end(), name); it != std::sregex_iterator(); ++it)
        out.push_back((*it)[1]);
    return out;
}

double summary_number(const std::string& json, const std::string& key) {
    const auto at = json.find("\"" + key + "\": ");
    REQUIRE(at != std::string::npos);
    return std::stod(json.substr(at + key.size() + 4));
}

}  // namespace

TEST_CASE("Body::from_arrays takes interleaved host arrays and says when the sizes do not fit") {
    const std::vector<double> x{0.0, 0.0, 0.1, 0.0, 0.0, 0.2}, v{1.0, 2.0, 3.0, 4.0, 5.0, 6.0}, V{1.0, 2.0, 3.0};
    const Body<2> b = Body<2>::from_arrays(x, V, v);
    REQUIRE(b.size() == 3);
    CHECK(b.position[1] == Vec<2>(0.1, 0.0));
    CHECK(b.position[2] == Vec<2>(0.0, 0.2));
    CHECK(b.velocity[2] == Vec<2>(5.0, 6.0));
    CHECK(b.volume == V);
    CHECK(Body<2>::from_arrays(x, V).velocity.empty());
    CHECK_THROWS_WITH_AS(Body<3>::from_arrays(std::span(x).first(5), V), "body: 5 position values are not 3 per particle",
                         std::invalid_argument);
    CHECK_THROWS_WITH_AS(Body<2>::from_arrays(x, std::span(V).first(2)), "body: 2 volumes for 3 particles",
                         std::invalid_argument);
    CHECK_THROWS_WITH_AS(Body<2>::from_arrays(x, V, std::span(v).first(4)),
                         "body: 4 velocity values for 3 particles (2 each)", std::invalid_argument);
    Body<2> dense = b;
    dense.set_densities(std::vector<double>{10.0, 20.0, 30.0});
    CHECK(dense.mass == std::vector<double>{10.0, 40.0, 90.0});
}

TEST_CASE("settings set in code get the scene files' checks and messages") {
    // Each wrong setting, given in code and in a scene file, is the same message after the file name.
    const std::vector<std::pair<std::string, std::string>> wrong{
        {"formulation.kind", "\"lagrange\""},  {"material.density", "\"heavy\""},
        {"discretization.cfl", "1.5"},         {"formulation.update_every", "2.5"},
        {"formulation.eta", "-1"},             {"discretization.dt_safety", "0"},
        {"formulation.bogus", "1"},            {"material.shear_modulus", "-3"},
    };
    for (const auto& [key, toml] : wrong) {
        CAPTURE(key);
        const std::string scene = message_of([&] { parse_scene(plate_scene({{key, toml}}), "plate.toml"); });
        SettingValue value;
        if (toml.front() == '"') value = toml.substr(1, toml.size() - 2);
        else if (toml.find('.') != std::string::npos) value = std::stod(toml);
        else value = std::int64_t{std::stoll(toml)};
        Settings s;
        const std::string code = message_of([&] { s.set(key, value); });
        REQUIRE(!code.empty());
        CHECK(scene == "plate.toml: " + code);
    }
    // An assigned field is checked by validate() with the same words.
    Settings s = test::settings(0.01);
    s.spacing = -1.0;
    CHECK_THROWS_WITH_AS(s.validate(), "key 'discretization.spacing': expected a positive number, got the number -1",
                         SettingError);
    CHECK_THROWS_WITH_AS(Solver<2>(test::block<2>({4, 4}, 0.01), s, 1), doctest::Contains("discretization.spacing"),
                         SettingError);
    // set() stores what it checked; the overloads take plain C++ values.
    Settings t;
    t.set("formulation.kind", "stabilized");
    t.set("formulation.update_every", 5);
    t.set("discretization.dt", 1e-5);
    t.set("discretization.kernel", std::string("wendland_c2"));
    CHECK(t.formulation == Formulation::Stabilized);
    CHECK(t.update_every == 5);
    CHECK(t.dt.value() == 1e-5);
    CHECK(t.kernel == kernels::KernelKind::WendlandC2);
    CHECK_THROWS_WITH_AS(t.set("formulation.kind", true),
                         "key 'formulation.kind': expected one of \"total\", \"updated\", \"stabilized\", got the boolean true",
                         SettingError);
}

TEST_CASE("an options text has the scene file's sections, keys and messages") {
    const std::string options = "[discretization]\nspacing = 0.01\n[material]\nshear_modulus = 1e6\nbulk_modulus = 3e6\n";
    const Settings s = parse_settings(options + "[formulation]\nkind = \"updated\"\n");
    CHECK(s.formulation == Formulation::Updated);
    CHECK(s.material.bulk_modulus == 3e6);
    const std::string bogus = "[formulation]\nbogus = 1\n";
    const std::string code = message_of([&] { parse_settings(options + bogus, "options"); });
    CHECK(code == "options: key 'formulation.bogus': unknown key (known keys in [formulation]: eta, h_scale, hessian, hourglass, "
                  "kind, reference, update_energy, update_every, update_strain)");
    CHECK(code == message_of([&] { parse_scene(plate_scene({{"formulation.bogus", "1"}}), "options"); }));
    CHECK(message_of([&] { parse_settings(options + "[scene]\nkind = 1\n", "options"); }) ==
          "options: key 'scene': unknown section (expected one of [discretization], [formulation], [material])");
    CHECK(message_of([&] { parse_settings("[discretization]\nspacing = 0.01\n", "options"); }) ==
          "options: key 'material.shear_modulus': is required (expected a positive number)");
}

TEST_CASE("bulk reads come in the host's order whatever the internal order") {
    const double dx = 0.01;
    const HostBlock h = host_block(12, 9, dx, 3);
    Solver<2> solver(Body<2>::from_arrays(h.x, h.volume, h.v), test::settings(dx), 2);
    solver.advance(20);
    const std::size_t n = static_cast<std::size_t>(h.n);
    std::vector<double> x(2 * n), u(2 * n), v(2 * n), F(4 * n), sigma(4 * n), J(n), mode(n);
    solver.read(Quantity::Position, x);
    solver.read(Quantity::Displacement, u);
    solver.read(Quantity::Velocity, v);
    solver.read(Quantity::DeformationGradient, F);
    solver.read(Quantity::CauchyStress, sigma);
    solver.read(Quantity::J, J);
    solver.read(Quantity::ModeIndicator, mode);
    const auto vs = solver.synchronized_velocity();
    const auto e = solver.mode_indicator();
    int moved = 0;
    for (std::size_t k = 0; k < n; ++k) {
        const Index i = solver.internal(static_cast<Index>(k));
        moved += i != static_cast<Index>(k);
        const Mat<2> Fi = solver.deformation_gradient(i);
        const Eigen::Matrix3d si = solver.cauchy_stress(i);
        for (int a = 0; a < 2; ++a) {
            CHECK(x[2 * k + a] == solver.position(i)[a]);
            CHECK(u[2 * k + a] == solver.position(i)[a] - solver.initial_position(i)[a]);
            CHECK(v[2 * k + a] == vs[static_cast<std::size_t>(i)][a]);
            for (int b = 0; b < 2; ++b) {
                CHECK(F[4 * k + 2 * a + b] == Fi(a, b));
                CHECK(sigma[4 * k + 2 * a + b] == si(a, b));
            }
        }
        CHECK(J[k] == doctest::Approx(Fi.determinant()).epsilon(1e-14));  // the library's arithmetic may fuse
        CHECK(mode[k] == e[static_cast<std::size_t>(i)]);
        // The host's own initial positions: displacement is x minus what it handed in.
        CHECK(u[2 * k] == doctest::Approx(x[2 * k] - h.x[2 * k]).epsilon(1e-15));
    }
    CHECK(moved > static_cast<int>(n) / 2);  // the test means something: the orders differ
    CHECK(*std::max_element(sigma.begin(), sigma.end()) > 1.0);  // and the stress is not zero
    std::vector<double> small(3);
    CHECK_THROWS_WITH_AS(solver.read(Quantity::J, small), doctest::Contains("\"J\" needs 108 values"), std::invalid_argument);
    CHECK(quantity_from_name("cauchy") == Quantity::CauchyStress);
    CHECK_THROWS_WITH_AS(quantity_from_name("stress"), doctest::Contains("\"deformation_gradient\""), std::invalid_argument);
}

TEST_CASE("a body acceleration moves a free body as a rigid one, and a coupling force changes between calls") {
    const double dx = 0.01;
    const HostBlock h = host_block(8, 6, dx, 5);
    Solver<2> solver(Body<2>::from_arrays(h.x, h.volume), test::settings(dx), 1);
    for (const auto& s : solver.stage_names()) CHECK(s != "external_force");
    const Vec<2> g(0.0, -9.81);
    solver.set_body_acceleration(g);
    const auto names = solver.stage_names();
    CHECK(std::count(names.begin(), names.end(), "external_force") == 1);
    solver.advance(50);
    const std::size_t n = static_cast<std::size_t>(h.n);
    std::vector<double> u(2 * n), v(2 * n);
    solver.read(Quantity::Displacement, u);
    solver.read(Quantity::Velocity, v);
    const double t = solver.time();
    for (std::size_t k = 0; k < n; ++k) {
        CHECK(u[2 * k + 1] == doctest::Approx(0.5 * g[1] * t * t).epsilon(1e-9));  // leap-frog is exact here
        CHECK(v[2 * k + 1] == doctest::Approx(g[1] * t).epsilon(1e-9));
        CHECK(std::abs(u[2 * k]) < 1e-15);
    }
    // The host's coupling force, updated between calls, with no re-evaluation needed.
    std::vector<double> f(2 * n, 0.0);
    solver.set_external_force(f);
    solver.advance(10);
    std::vector<double> v2(2 * n);
    solver.read(Quantity::Velocity, v2);
    // The force went at t: the last half step kept v^{n-1/2} = g (t - dt/2), the synchronised v(t) had g t.
    for (std::size_t k = 0; k < n; ++k)
        CHECK(v2[2 * k + 1] == doctest::Approx(v[2 * k + 1] - 0.5 * g[1] * solver.dt()).epsilon(1e-9));
    f[1] = std::nan("");
    CHECK_THROWS_WITH_AS(solver.set_external_force(f), "set_external_force: particle 0 has a non-finite force",
                         std::invalid_argument);
}

namespace {

/// A host stage: mass-proportional damping, F -= c m v.
struct Damping final : Stage<2> {
    double c;
    explicit Damping(double c_) : c(c_) {}
    std::string name() const override { return "host_damping"; }
    Access access() const override { return {{Field::Velocity, Field::Mass, Field::Force}, {Field::Force}}; }
    void run(StepContext<2>& ctx) override {
        auto& ps = ctx.state.particles;
        const double* m = ps.scalar(Field::Mass);
        for (int a = 0; a < 2; ++a) {
            double* f = ps.component(Field::Force, a);
            const double* v = ps.component(Field::Velocity, a);
            for (Index i = 0; i < ctx.state.n; ++i) f[i] -= c * m[i] * v[i];
        }
    }
};

struct ReadsPiola final : Stage<2> {
    std::string name() const override { return "host_reads_piola"; }
    Access access() const override { return {{Field::Piola}, {}}; }
    void run(StepContext<2>&) override {}
};

}  // namespace

TEST_CASE("a host stage declares what it reads and writes, is checked, and runs") {
    const double dx = 0.01;
    const HostBlock h = host_block(10, 8, dx, 7);
    auto kinetic_after = [&](bool damped) {
        Solver<2> solver(Body<2>::from_arrays(h.x, h.volume, h.v), test::settings(dx), 1);
        if (damped) {
            solver.add_stage(Phase::Evaluate, std::make_unique<Damping>(200.0));
            const auto names = solver.stage_names();
            CHECK(std::find(names.begin(), names.end(), "host_damping") < std::find(names.begin(), names.end(), "kick"));
        }
        solver.advance(100);
        return solver.energies().kinetic;
    };
    const double free = kinetic_after(false), damped = kinetic_after(true);
    CHECK(damped < 0.5 * free);
    Solver<2> solver(Body<2>::from_arrays(h.x, h.volume), test::settings(dx), 1);
    CHECK_THROWS_WITH_AS(solver.add_stage(Phase::Evaluate, std::make_unique<ReadsPiola>()),
                         "pipeline: stage 'host_reads_piola' reads field 'piola_reference', which no earlier stage writes",
                         std::logic_error);
    CHECK_THROWS_AS(solver.add_stage(Phase::Setup, std::make_unique<Damping>(1.0)), std::invalid_argument);
}

namespace {

/// The host's own threads: two std::threads taking the chunks from the end.
struct ReverseExecutor final : Executor {
    std::int64_t calls = 0;
    int concurrency() const override { return 2; }
    void run(Index chunks, const std::function<void(Index)>& task) override {
        ++calls;
        std::atomic<Index> next{chunks - 1};
        auto work = [&] {
            for (Index c; (c = next.fetch_sub(1)) >= 0;) task(c);
        };
        std::thread other(work);
        work();
        other.join();
    }
};

template <class MakeSolver>
std::vector<double> positions_after(MakeSolver&& make, int steps) {
    auto solver = make();
    solver->advance(steps);
    std::vector<double> x(static_cast<std::size_t>(2 * solver->size()));
    solver->read(Quantity::Position, x);
    return x;
}

}  // namespace

TEST_CASE("a host executor, one thread and two threads give bitwise the same run") {
    const double dx = 0.01;
    const HostBlock h = host_block(14, 10, dx, 11);
    const Body<2> body = Body<2>::from_arrays(h.x, h.volume, h.v);
    const Settings s = test::settings(dx, Formulation::Stabilized);
    ReverseExecutor host;
    const auto one = positions_after([&] { return std::make_unique<Solver<2>>(body, s, 1); }, 30);
    const auto two = positions_after([&] { return std::make_unique<Solver<2>>(body, s, 2); }, 30);
    const auto mine = positions_after([&] { return std::make_unique<Solver<2>>(body, s, host); }, 30);
    REQUIRE(one.size() == mine.size());
    CHECK(std::memcmp(one.data(), two.data(), one.size() * sizeof(double)) == 0);
    CHECK(std::memcmp(one.data(), mine.data(), one.size() * sizeof(double)) == 0);
    CHECK(host.calls > 100);  // every loop went through the host's executor
    CHECK(Solver<2>(body, s, host).threads() == 2);
}

TEST_CASE("advance, advance_to and set_time_step") {
    const double dx = 0.01;
    const HostBlock h = host_block(8, 8, dx, 13);
    Solver<2> solver(Body<2>::from_arrays(h.x, h.volume, h.v), test::settings(dx), 1);
    solver.advance(7);
    CHECK(solver.steps() == 7);
    solver.set_time_step(1e-6);
    CHECK(solver.dt() == 1e-6);
    const double t0 = solver.time();
    solver.advance_to(t0 + 25e-6);
    CHECK(solver.steps() == 32);
    CHECK(solver.time() == doctest::Approx(t0 + 25e-6).epsilon(1e-12));
    solver.advance_to(0.0);  // in the past: nothing to do
    CHECK(solver.steps() == 32);
    CHECK_THROWS_WITH_AS(solver.set_time_step(-1.0), "key 'discretization.dt': expected a positive number, got the number -1",
                         SettingError);
    CHECK_THROWS_AS(solver.advance(-1), std::invalid_argument);
}

TEST_CASE("a failure names the particle in the host's numbering") {
    const double dx = 0.01;
    HostBlock h = host_block(8, 8, dx, 17);
    // Host particle 5 far away from the others: no neighbours, a singular moment matrix.
    h.x[10] = 5.0;
    h.x[11] = 5.0;
    try {
        Solver<2> solver(Body<2>::from_arrays(h.x, h.volume), test::settings(dx), 2);
        FAIL("expected a SimulationFailure");
    } catch (const SimulationFailure& e) {
        CHECK(e.particle() == 5);
        CHECK(std::string(e.what()).find("particle 5 at (5, 5)") != std::string::npos);
    }
}

TEST_CASE("fixing particles after construction is the same run as listing them in the body") {
    const double dx = 0.01;
    const HostBlock h = host_block(12, 6, dx, 19);
    std::vector<Index> left;
    for (Index k = 0; k < h.n; ++k)
        if (h.x[static_cast<std::size_t>(2 * k)] < 1.5 * dx) left.push_back(k);
    Body<2> listed = Body<2>::from_arrays(h.x, h.volume, h.v);
    listed.fixed = left;
    const Settings s = test::settings(dx, Formulation::Updated);
    const auto a = positions_after([&] { return std::make_unique<Solver<2>>(listed, s, 1); }, 25);
    const auto b = positions_after(
        [&] {
            auto sv = std::make_unique<Solver<2>>(Body<2>::from_arrays(h.x, h.volume, h.v), s, 1);
            sv->fix(left);
            return sv;
        },
        25);
    CHECK(std::memcmp(a.data(), b.data(), a.size() * sizeof(double)) == 0);
    for (Index k : left) CHECK(a[static_cast<std::size_t>(2 * k)] == h.x[static_cast<std::size_t>(2 * k)]);
}

TEST_CASE("a plain host gets neither the stages nor the storage of constraints and stabilization") {
    const double dx = 0.01;
    const HostBlock h = host_block(12, 10, dx, 23);
    Solver<2> plain(Body<2>::from_arrays(h.x, h.volume, h.v), test::settings(dx), 1);
    Body<2> held = Body<2>::from_arrays(h.x, h.volume, h.v);
    held.fixed = {0, 1, 2};
    Solver<2> stabilized(held, test::settings(dx, Formulation::Stabilized), 1);
    const std::vector<std::string> plain_stages{"neighbour_search", "kernel_correction", "deformation_gradient",
                                                "stress", "internal_force", "kick", "drift"};
    CHECK(plain.stage_names() == plain_stages);
    const auto stab = stabilized.stage_names();
    CHECK(std::count(stab.begin(), stab.end(), "fixed_constraint") == 1);
    CHECK(std::count(stab.begin(), stab.end(), "stabilized_internal_force") == 1);
    const auto fields = plain.field_names();
    for (const char* f : {"reference_position", "hessian_pair_weight", "piola_reference", "external_force"})
        CHECK(std::find(fields.begin(), fields.end(), f) == fields.end());
    CHECK(plain.bytes_per_particle() < 0.6 * stabilized.bytes_per_particle());
    std::cout << "embedding: plain TL host " << plain.bytes_per_particle() << " bytes/particle, stages";
    for (const auto& s : plain.stage_names()) std::cout << " " << s;
    std::cout << "\nembedding: stabilized host with fixed particles " << stabilized.bytes_per_particle()
              << " bytes/particle, stages";
    for (const auto& s : stab) std::cout << " " << s;
    std::cout << "\n";
}

TEST_CASE("the API and summary.json report the same stage list and bytes per particle, and summary.json the instruction set") {
    for (const char* kind : {"total", "stabilized"}) {
        CAPTURE(kind);
        const SceneConfig c =
            parse_scene(plate_scene({{"formulation.kind", std::string("\"") + kind + "\""}, {"output.frames", "false"}}),
                        "plate.toml");
        RunEstimate estimate;
        const SceneSetup<2> setup = prepare_scene<2>(c, {}, estimate);
        const Solver<2> solver(setup.body, c.settings, 1);
        RunOptions opt;
        opt.threads = 1;
        opt.out_dir = std::filesystem::temp_directory_path() / (std::string("ulsph_test_embedding_") + kind);
        REQUIRE(run_scene(c, opt).ok());
        std::ifstream in(opt.out_dir / "summary.json");
        std::stringstream json;
        json << in.rdbuf();
        CHECK(summary_stages(json.str()) == solver.stage_names());
        CHECK(summary_number(json.str(), "bytes_per_particle") == doctest::Approx(solver.bytes_per_particle()).epsilon(1e-11));
        // Which instruction set the figures came from (ULSPH_ISA, config.hpp).
        CHECK(json.str().find(std::string("\"isa\": \"") + ulsph::isa + "\"") != std::string::npos);
        std::filesystem::remove_all(opt.out_dir);
    }
}
