// Every scene's probes (the history.csv columns) on a case with a known answer: a homogeneous
// deformation set by hand, the rigid shapes' prescribed motion, the reaction as the contact's
// momentum per unit time, and the plate's period on a sampled sine.
#include "closed_forms.hpp"
#include "support.hpp"

#include "ulsph/scenes.hpp"

#include <doctest/doctest.h>

#include <numbers>

using namespace ulsph;

namespace {

/// Total Lagrangian, so that a deformation set by hand is measured from the initial state.
std::vector<Override> with_total(std::vector<Override> o) {
    o.push_back({"formulation.kind", "total"});
    return o;
}

template <int D>
struct SceneSolver {
    SceneConfig config;
    SceneSetup<D> setup;
    std::unique_ptr<Solver<D>> solver;

    SceneSolver(const std::string& scene, std::vector<Override> overrides)
        : config(load_scene(std::string(ULSPH_SOURCE_DIR "/scenes/") + scene + ".toml", with_total(overrides))),
          setup(build_scene<D>(config)),
          solver(std::make_unique<Solver<D>>(setup.body, config.settings, 2)) {}

    double probe(const std::string& name) {
        for (const auto& p : setup.probes)
            if (p.name == name) return p.eval(*solver);
        FAIL("no probe " << name);
        return 0.0;
    }
    std::vector<std::string> names() const {
        std::vector<std::string> n;
        for (const auto& p : setup.probes) n.push_back(p.name);
        return n;
    }
    template <class Map>
    void deform(Map&& phi) {
        test::deform<D>(solver->mutable_state(), phi);
        solver->evaluate();
    }
    double max_over_body(const std::function<double(const Vec<D>&)>& f) const {
        double m = -1e300;
        for (const auto& X : setup.body.position) m = std::max(m, f(X));
        return m;
    }
    double mu() const { return config.settings.material.shear_modulus; }
    double kappa() const { return config.settings.material.bulk_modulus; }
};

/// A shape's reaction probes equal minus the contact's momentum per unit time over the interval
/// since the previous evaluation.
template <int D>
void check_reaction(SceneSolver<D>& s, const std::string& shape, std::size_t k, int steps) {
    CHECK(s.probe(shape + "_fx") == 0.0);  // no time has passed
    for (int n = 0; n < steps; ++n) s.solver->step();
    s.solver->evaluate();
    const Vec<D> I1 = s.solver->contact()->impulse(k);
    const double t1 = s.solver->time();
    REQUIRE(I1.norm() > 0.0);
    CHECK(s.probe(shape + "_fx") == doctest::Approx(-I1[0] / t1).epsilon(1e-12));
    CHECK(s.probe(shape + "_fy") == doctest::Approx(-I1[1] / t1).epsilon(1e-12));
    for (int n = 0; n < steps / 2; ++n) s.solver->step();
    s.solver->evaluate();
    const Vec<D> I2 = s.solver->contact()->impulse(k);
    const double t2 = s.solver->time();
    REQUIRE((I2 - I1).norm() > 0.0);
    CHECK(s.probe(shape + "_fx") == doctest::Approx(-(I2[0] - I1[0]) / (t2 - t1)).epsilon(1e-12));
    CHECK(s.probe(shape + "_fy") == doctest::Approx(-(I2[1] - I1[1]) / (t2 - t1)).epsilon(1e-12));
}

}  // namespace

TEST_CASE("cylinder probes: tip_ux, max_ux, szz_base and min_J of a shear x += g z plus a translation") {
    SceneSolver<3> s("bending_cylinder", {{"discretization.spacing", "0.08"}});
    CHECK(s.names() == std::vector<std::string>{"tip_ux", "max_ux", "szz_base", "min_J"});
    const double g = 0.2, cx = 0.05;
    s.deform([&](const Vec<3>& X) { return Vec<3>(X[0] + g * X[2] + cx, X[1] - 0.01, X[2]); });
    const Vec<3> tip = s.setup.body.position[static_cast<std::size_t>(
        nearest_particle<3>(s.setup.body, Vec<3>(0.0, 0.0, s.config.param("length"))))];
    CHECK(tip[0] == 0.0);
    CHECK(tip[1] == 0.0);
    CHECK(s.probe("tip_ux") == doctest::Approx(g * tip[2] + cx).epsilon(1e-12));
    CHECK(s.probe("max_ux") == doctest::Approx(s.max_over_body([&](const Vec<3>& X) { return g * X[2] + cx; })).epsilon(1e-12));
    // F = I + g e_x (x) e_z: b_zz = 1, so sigma_zz is the closed form's unsheared-axis stress.
    CHECK(s.probe("szz_base") == doctest::Approx(test::ni_shear(s.mu(), s.kappa(), g).sigma(1, 1)).epsilon(1e-9));
    CHECK(s.probe("min_J") == doctest::Approx(1.0).epsilon(1e-12));
    s.deform([&](const Vec<3>& X) { return Vec<3>(0.9 * X[0], X[1], 1.05 * X[2]); });
    CHECK(s.probe("min_J") == doctest::Approx(0.9 * 1.05).epsilon(1e-12));
}

TEST_CASE("ring probes: max_uy, s_top and min_J of homogeneous deformations, the wall position") {
    SceneSolver<2> s("rubber_rings", {{"discretization.spacing", "0.002"}});
    CHECK(s.names() == std::vector<std::string>{"max_uy", "s_top", "min_J", "wall_fx", "wall_fy", "wall_x", "wall_y"});
    CHECK(s.probe("wall_x") == doctest::Approx(-s.config.param("outer_radius") - s.config.param("gap")).epsilon(1e-15));
    CHECK(s.probe("wall_y") == 0.0);
    // y += g x: sigma_xx is the unsheared-axis stress, J = 1.
    const double g = 0.15;
    s.deform([&](const Vec<2>& X) { return Vec<2>(X[0], X[1] + g * X[0] + 0.003); });
    CHECK(s.probe("max_uy") == doctest::Approx(s.max_over_body([&](const Vec<2>& X) { return g * X[0] + 0.003; })).epsilon(1e-12));
    CHECK(s.probe("s_top") == doctest::Approx(test::ni_shear(s.mu(), s.kappa(), g).sigma(1, 1)).epsilon(1e-9));
    CHECK(s.probe("min_J") == doctest::Approx(1.0).epsilon(1e-12));
    // x = a X: J = a^2 and the plane-strain dilation's sigma_xx.
    const double a = 0.97;
    s.deform([&](const Vec<2>& X) { return Vec<2>(a * X); });
    CHECK(s.probe("min_J") == doctest::Approx(a * a).epsilon(1e-12));
    CHECK(s.probe("s_top") == doctest::Approx(test::ni_dilation_plane(s.mu(), s.kappa(), a).sigma(0, 0)).epsilon(1e-9));
    CHECK(s.probe("max_uy") == doctest::Approx(s.max_over_body([&](const Vec<2>& X) { return (a - 1.0) * X[1]; })).epsilon(1e-12));
}

TEST_CASE("ring wall reaction is the contact's momentum per unit time") {
    SceneSolver<2> s("rubber_rings", {{"discretization.spacing", "0.002"}});
    // The ring's outermost particles, 2 mm from the wall at 0.59 m/s, touch it after 261 steps.
    check_reaction<2>(s, "wall", 0, 400);
}

TEST_CASE("punch probes: position and depth follow the prescribed motion, the reaction is the momentum rate") {
    SceneSolver<2> s("punch", {{"discretization.spacing", "0.0005"}});
    CHECK(s.names() == std::vector<std::string>{"punch_fx", "punch_fy", "punch_x", "punch_y", "punch_depth", "min_J"});
    const double top = s.config.param("height"), speed = s.config.param("speed");
    CHECK(s.probe("punch_y") == doctest::Approx(top).epsilon(1e-15));
    CHECK(s.probe("punch_depth") == 0.0);
    check_reaction<2>(s, "punch", 0, 60);
    const double t = s.solver->time();
    CHECK(s.probe("punch_x") == 0.0);
    CHECK(s.probe("punch_y") == doctest::Approx(top - speed * t).epsilon(1e-12));
    CHECK(s.probe("punch_depth") == doctest::Approx(speed * t).epsilon(1e-12));
    s.deform([&](const Vec<2>& X) { return Vec<2>(1.01 * X[0], 0.98 * X[1]); });
    CHECK(s.probe("min_J") == doctest::Approx(1.01 * 0.98).epsilon(1e-12));
}

TEST_CASE("plate probes: tip_uy of a rigid lift, min_J, the period of a sampled sine, the thin-plate period") {
    SceneSolver<2> s("oscillating_plate", {{"discretization.spacing", "0.002"}});
    CHECK(s.names() == std::vector<std::string>{"tip_uy", "min_J"});
    s.deform([&](const Vec<2>& X) { return Vec<2>(1.02 * X[0], 0.97 * X[1]); });
    CHECK(s.probe("min_J") == doctest::Approx(1.02 * 0.97).epsilon(1e-12));
    s.deform([&](const Vec<2>& X) { return Vec<2>(X[0], X[1] + 0.004 + 0.01 * X[0]); });
    const Vec<2> tip = s.setup.body.position[static_cast<std::size_t>(
        nearest_particle<2>(s.setup.body, Vec<2>(s.config.param("length"), 0.0)))];
    CHECK(std::abs(tip[0] - s.config.param("length")) <= 0.5 * s.config.settings.spacing + 1e-15);
    CHECK(s.probe("tip_uy") == doctest::Approx(0.004 + 0.01 * tip[0]).epsilon(1e-12));

    // summarize(): the period from the downward zero crossings of tip_uy.
    const double T = 0.2345;
    HistoryTable h;
    h.columns = {"time", "tip_uy"};
    for (int k = 0; k <= 200; ++k) {
        const double t = (k + 0.3) * T / 40.0;
        h.rows.push_back({t, 1e-3 * std::sin(2.0 * std::numbers::pi * t / T)});
    }
    JsonObject j;
    s.setup.summarize(h, j);
    const std::string json = j.str();
    auto value = [&](const std::string& key) {
        const auto p = json.find("\"" + key + "\": ");
        REQUIRE(p != std::string::npos);
        return std::stod(json.substr(p + key.size() + 4));
    };
    CHECK(value("period_measured") == doctest::Approx(T).epsilon(1e-10));
    CHECK(value("period_crossings") == 5);
    // Thin-plate first mode, omega^2 = E H^2 k^4 / (12 rho (1 - nu^2)), k L = 1.875.
    const auto& m = s.config.settings.material;
    const double K = m.bulk_modulus, mu = m.shear_modulus, H = s.config.param("thickness");
    const double E = 9.0 * K * mu / (3.0 * K + mu), nu = (3.0 * K - 2.0 * mu) / (2.0 * (3.0 * K + mu));
    const double k = 1.875 / s.config.param("length");
    const double period = 2.0 * std::numbers::pi / std::sqrt(E * H * H * std::pow(k, 4) / (12.0 * m.density * (1.0 - nu * nu)));
    CHECK(value("period_analytic") == doctest::Approx(period).epsilon(1e-10));
    CHECK(E == doctest::Approx(2.0e6).epsilon(1e-6));  // the scene's E = 2 MPa, nu = 0.3975
    CHECK(nu == doctest::Approx(0.3975).epsilon(1e-6));
}

TEST_CASE("twisting column: initial velocity omega0 sin(pi z / 2L) about the axis, the base fixed, the probes") {
    SceneSolver<3> s("twisting_column", {{"discretization.spacing", "0.2"}});
    const auto& b = s.setup.body;
    const double dx = 0.2, L = s.config.param("length"), w0 = s.config.param("omega0");
    REQUIRE(L == 6.0);
    REQUIRE(w0 == 105.0);
    CHECK(b.size() == 5 * 5 * 30);
    std::vector<Index> base;
    double vmax = 0.0;
    for (Index k = 0; k < b.size(); ++k) {
        const Vec<3> X = b.position[static_cast<std::size_t>(k)], v = b.velocity[static_cast<std::size_t>(k)];
        CAPTURE(X.transpose());
        CHECK(std::abs(X[0]) < 0.5);  // the 1 m x 1 m section, centred on the z axis
        CHECK(std::abs(X[1]) < 0.5);
        if (X[2] < dx) {
            base.push_back(k);
            CHECK(v.norm() == 0.0);
            continue;
        }
        const double w = w0 * std::sin(std::numbers::pi * X[2] / (2.0 * L));
        CHECK(v[0] == doctest::Approx(-w * X[1]).epsilon(1e-14));
        CHECK(v[1] == doctest::Approx(w * X[0]).epsilon(1e-14));
        CHECK(v[2] == 0.0);
        vmax = std::max(vmax, v.norm());
    }
    CHECK(b.fixed == base);  // the first layer, z = dx / 2, and nothing else
    CHECK(base.size() == 25);
    // The top corner starts at omega(L - dx/2) times its distance from the axis.
    CHECK(vmax == doctest::Approx(w0 * std::sin(std::numbers::pi * (L - 0.5 * dx) / (2.0 * L)) * 0.4 * std::sqrt(2.0))
                      .epsilon(1e-12));

    // The base stays where it is while the rest turns.
    CHECK(s.names() == std::vector<std::string>{"top_rotation", "top_uz", "min_J"});
    for (int n = 0; n < 20; ++n) s.solver->step();
    double base_moved = 0.0;
    for (Index k : base) {
        const Index i = s.solver->internal(k);
        base_moved = std::max(base_moved, (s.solver->position(i) - s.solver->initial_position(i)).norm());
    }
    CHECK(base_moved == 0.0);
    CHECK(s.probe("top_rotation") > 0.0);

    // A rigid turn by 200 degrees (more than half a turn, reached in two outputs) and a lift.
    const double a = 200.0 * std::numbers::pi / 180.0;
    s.deform([&](const Vec<3>& X) { return Vec<3>(X[0], X[1], X[2] + 0.01); });
    CHECK(s.probe("top_rotation") == doctest::Approx(0.0).epsilon(1e-12));
    CHECK(s.probe("top_uz") == doctest::Approx(0.01).epsilon(1e-12));
    CHECK(s.probe("min_J") == doctest::Approx(1.0).epsilon(1e-12));
    for (double q : {0.5 * a, a}) {
        s.deform([&](const Vec<3>& X) {
            return Vec<3>(std::cos(q) * X[0] - std::sin(q) * X[1], std::sin(q) * X[0] + std::cos(q) * X[1], X[2]);
        });
        CHECK(s.probe("top_rotation") == doctest::Approx(q).epsilon(1e-12));
        CHECK(s.probe("min_J") == doctest::Approx(1.0).epsilon(1e-12));
    }
}
