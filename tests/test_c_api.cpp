// The C API (ulsph/ulsph.h, libulsph_c.so): status codes, messages shared with the command line,
// the thread-local last error, and results equal to the C++ API's.
#include "ulsph/ulsph.h"

#include "support.hpp"

#include "ulsph/scene.hpp"

#include <doctest/doctest.h>

#include <cmath>
#include <cstring>
#include <string>
#include <thread>
#include <type_traits>
#include <vector>

namespace {

const char* options = R"([discretization]
spacing = 0.01
[material]
shear_modulus = 0.3571e6
bulk_modulus = 1.67e6
)";

/// A jittered 2-D block as the host's arrays, with a spin.
struct Arrays {
    std::vector<double> x, v, volume;
    long n = 0;
};
Arrays block(int nx, int ny, double dx) {
    const ulsph::Body<2> b = ulsph::test::block<2>({nx, ny}, dx, 0.2);
    Arrays a;
    for (std::size_t k = 0; k < b.position.size(); ++k) {
        a.x.insert(a.x.end(), {b.position[k][0], b.position[k][1]});
        a.v.insert(a.v.end(), {-20.0 * b.position[k][1], 20.0 * b.position[k][0]});
        a.volume.push_back(b.volume[k]);
    }
    a.n = static_cast<long>(b.position.size());
    return a;
}

std::string error() { return ulsph_last_error(); }

// The functions, with the names and types the issue promised hosts (a change here breaks them).
static_assert(std::is_same_v<decltype(&ulsph_create_from_scene), ulsph_solver* (*)(const char*, const char* const*, int, int)>);
static_assert(std::is_same_v<decltype(&ulsph_create),
                             ulsph_solver* (*)(int, long, const double*, const double*, const double*, const char*, int)>);
static_assert(std::is_same_v<decltype(&ulsph_last_error), const char* (*)()>);
static_assert(std::is_same_v<decltype(&ulsph_fix), int (*)(ulsph_solver*, const long*, long)>);
static_assert(std::is_same_v<decltype(&ulsph_set_external_force), int (*)(ulsph_solver*, const double*)>);
static_assert(std::is_same_v<decltype(&ulsph_step), int (*)(ulsph_solver*, long)>);
static_assert(std::is_same_v<decltype(&ulsph_advance_to), int (*)(ulsph_solver*, double)>);
static_assert(std::is_same_v<decltype(&ulsph_time), double (*)(const ulsph_solver*)>);
static_assert(std::is_same_v<decltype(&ulsph_dt), double (*)(const ulsph_solver*)>);
static_assert(std::is_same_v<decltype(&ulsph_count), long (*)(const ulsph_solver*)>);
static_assert(std::is_same_v<decltype(&ulsph_dimension), int (*)(const ulsph_solver*)>);
static_assert(std::is_same_v<decltype(&ulsph_read), int (*)(const ulsph_solver*, const char*, double*, long)>);
static_assert(std::is_same_v<decltype(&ulsph_energies), int (*)(const ulsph_solver*, double*, double*)>);
static_assert(std::is_same_v<decltype(&ulsph_destroy), void (*)(ulsph_solver*)>);

}  // namespace

TEST_CASE("the C API runs a body from arrays as the C++ API does, bitwise") {
    const Arrays a = block(10, 8, 0.01);
    ulsph_solver* s = ulsph_create(2, a.n, a.x.data(), a.v.data(), a.volume.data(), options, 1);
    REQUIRE_MESSAGE(s, error());
    CHECK(ulsph_dimension(s) == 2);
    CHECK(ulsph_count(s) == a.n);
    const long fixed[] = {0, 1};
    CHECK(ulsph_fix(s, fixed, 2) == 0);
    CHECK(ulsph_step(s, 15) == 0);
    std::vector<double> x(2 * a.n), F(4 * a.n);
    CHECK(ulsph_read(s, "position", x.data(), static_cast<long>(x.size())) == 0);
    CHECK(ulsph_read(s, "deformation_gradient", F.data(), static_cast<long>(F.size())) == 0);
    double kinetic = 0.0, strain = 0.0;
    CHECK(ulsph_energies(s, &kinetic, &strain) == 0);

    ulsph::Body<2> body = ulsph::Body<2>::from_arrays(a.x, a.volume, a.v);
    body.fixed = {0, 1};
    ulsph::Solver<2> cpp(body, ulsph::parse_settings(options), 2);
    cpp.advance(15);
    std::vector<double> xc(x.size()), Fc(F.size());
    cpp.read(ulsph::Quantity::Position, xc);
    cpp.read(ulsph::Quantity::DeformationGradient, Fc);
    CHECK(std::memcmp(x.data(), xc.data(), x.size() * sizeof(double)) == 0);
    CHECK(std::memcmp(F.data(), Fc.data(), F.size() * sizeof(double)) == 0);
    CHECK(kinetic == cpp.energies().kinetic);
    CHECK(strain == cpp.energies().strain);
    CHECK(strain > 0.0);
    CHECK(ulsph_time(s) == cpp.time());
    CHECK(ulsph_dt(s) == cpp.dt());
    CHECK(x[0] == a.x[0]);  // held
    CHECK(x[1] == a.x[1]);

    std::string stages;
    for (const auto& n : cpp.stage_names()) stages += (stages.empty() ? "" : ",") + n;
    CHECK(std::string(ulsph_stage_list(s)) == stages);
    CHECK(ulsph_bytes_per_particle(s) == cpp.bytes_per_particle());

    // An external force and a fixed step, then advance_to.
    std::vector<double> f(2 * a.n, 0.0);
    for (long k = 0; k < a.n; ++k) f[2 * k + 1] = -9.81 * 1000.0 * a.volume[k];
    CHECK(ulsph_set_external_force(s, f.data()) == 0);
    CHECK(std::string(ulsph_stage_list(s)).find("external_force,kick") != std::string::npos);
    CHECK(ulsph_set_dt(s, 1e-5) == 0);
    CHECK(ulsph_advance_to(s, ulsph_time(s) + 1e-4) == 0);
    CHECK(ulsph_dt(s) == 1e-5);
    ulsph_destroy(s);
}

TEST_CASE("bad arguments and options are status 2 with the command line's message") {
    const Arrays a = block(4, 4, 0.01);
    CHECK(ulsph_create(4, a.n, a.x.data(), nullptr, a.volume.data(), options, 1) == nullptr);
    CHECK(ulsph_last_status() == 2);
    CHECK(error() == "ulsph_create: dim is 4 (expected 2 or 3)");
    CHECK(ulsph_create(2, a.n, nullptr, nullptr, a.volume.data(), options, 1) == nullptr);
    CHECK(error() == "ulsph_create: x is NULL");

    // An unknown key in the options: what the command line says for a scene file, after its name.
    const std::string bogus = std::string(options) + "[formulation]\nbogus = 1\n";
    CHECK(ulsph_create(2, a.n, a.x.data(), nullptr, a.volume.data(), bogus.c_str(), 1) == nullptr);
    CHECK(ulsph_last_status() == 2);
    std::string cli;
    try {
        ulsph::parse_scene("[scene]\nkind = \"oscillating_plate\"\nend_time = 1\n" + bogus, "options");
    } catch (const ulsph::SceneError& e) {
        cli = e.what();
    }
    REQUIRE(!cli.empty());
    CHECK(error() == "ulsph_create: " + cli);
    CHECK(error() == "ulsph_create: options: key 'formulation.bogus': unknown key (known keys in [formulation]: eta, "
                     "h_scale, hessian, hourglass, kind, reference, update_energy, update_every, update_strain)");
    const std::string bad_value = std::string(options) + "[formulation]\nkind = \"lagrange\"\n";
    CHECK(ulsph_create(2, a.n, a.x.data(), nullptr, a.volume.data(), bad_value.c_str(), 1) == nullptr);
    CHECK(error() == "ulsph_create: options: key 'formulation.kind': expected one of \"total\", \"updated\", "
                     "\"stabilized\", got the string \"lagrange\"");

    // A scene with --set overrides, as the command line takes them.
    const std::string scene = ULSPH_SOURCE_DIR "/scenes/oscillating_plate.toml";
    const char* heavy[] = {"material.density=heavy"};
    CHECK(ulsph_create_from_scene(scene.c_str(), heavy, 1, 1) == nullptr);
    CHECK(ulsph_last_status() == 2);
    CHECK(error() == "ulsph_create_from_scene: " + scene +
                         ": key 'material.density' (from --set): expected a positive number, got the string \"heavy\"");
    const char* malformed[] = {"spacing"};
    CHECK(ulsph_create_from_scene(scene.c_str(), malformed, 1, 1) == nullptr);
    CHECK(error().find("expected section.key=value") != std::string::npos);

    ulsph_solver* s = ulsph_create(2, a.n, a.x.data(), nullptr, a.volume.data(), options, 1);
    REQUIRE(s);
    std::vector<double> out(2 * a.n);
    CHECK(ulsph_read(s, "stress", out.data(), static_cast<long>(out.size())) == 2);
    CHECK(error().find("unknown quantity \"stress\"") != std::string::npos);
    CHECK(ulsph_read(s, "cauchy", out.data(), static_cast<long>(out.size())) == 2);
    CHECK(error() == "ulsph_read: \"cauchy\" needs 64 values (16 particles, 4 each), got count = 32");
    const long outside[] = {16};
    CHECK(ulsph_fix(s, outside, 1) == 2);
    CHECK(error() == "ulsph_fix: fix: particle 16 is outside 0..15");
    CHECK(ulsph_set_dt(s, -1.0) == 2);
    CHECK(error() == "ulsph_set_dt: key 'discretization.dt': expected a positive number, got the number -1");
    CHECK(ulsph_step(s, -2) == 2);
    ulsph_destroy(s);

    // A NULL handle is an argument error, never a crash.
    CHECK(ulsph_step(nullptr, 1) == 2);
    CHECK(error() == "ulsph_step: the solver is NULL");
    CHECK(ulsph_count(nullptr) == -1);
    CHECK(std::isnan(ulsph_time(nullptr)));
    CHECK(ulsph_dimension(nullptr) == 0);
    ulsph_destroy(nullptr);
}

TEST_CASE("an unstable run is status 3 naming the particle in the host's numbering") {
    Arrays a = block(8, 8, 0.01);
    a.x[2 * 9] = 3.0;  // host particle 9 alone: a singular moment matrix at set-up
    a.x[2 * 9 + 1] = 3.0;
    CHECK(ulsph_create(2, a.n, a.x.data(), nullptr, a.volume.data(), options, 2) == nullptr);
    CHECK(ulsph_last_status() == 3);
    CHECK(error().find("particle 9 at (3, 3)") != std::string::npos);

    const Arrays b = block(8, 8, 0.01);
    ulsph_solver* s = ulsph_create(2, b.n, b.x.data(), b.v.data(), b.volume.data(), options, 1);
    REQUIRE(s);
    CHECK(ulsph_set_dt(s, 50.0 * ulsph_dt(s)) == 0);  // far above the stability limit
    CHECK(ulsph_step(s, 200) == 3);
    CHECK(error().find("ulsph_step: step ") == 0);
    CHECK(error().find(": particle ") != std::string::npos);
    ulsph_destroy(s);
}

TEST_CASE("the last error belongs to the thread that failed") {
    CHECK(ulsph_step(nullptr, 1) == 2);
    std::string other = "unset";
    int other_status = -1;
    std::thread t([&] {
        other = ulsph_last_error();
        other_status = ulsph_last_status();
        ulsph_count(nullptr);
    });
    t.join();
    CHECK(other.empty());
    CHECK(other_status == 0);
    CHECK(error() == "ulsph_step: the solver is NULL");  // the other thread's failure did not replace it
}
