// Rigid frictionless unilateral contact (METHOD.md section 8) and the 2-D scenes that use it.
#include "support.hpp"

#include "ulsph/runner.hpp"
#include "ulsph/scenes.hpp"

#include <doctest/doctest.h>

#include <fstream>

using namespace ulsph;

namespace {

RigidShape<2> wall_at(double x0) {
    RigidShape<2> w;
    w.name = "wall";
    w.origin = Vec<2>(x0, 0.0);
    w.normal = Vec<2>(1.0, 0.0);
    return w;
}

}  // namespace

TEST_CASE("the rounded punch's signed distance and normal") {
    RigidShape<2> p;
    p.kind = RigidShape<2>::Kind::Punch;
    p.origin = Vec<2>(0.0, 1.0);
    p.half_width = 0.5;
    p.corner_radius = 0.1;
    Vec<2> n;
    CHECK(p.distance(Vec<2>(0.0, 0.9), 0.0, n) == doctest::Approx(0.1));  // below the flat bottom
    CHECK(n[1] == doctest::Approx(-1.0));
    CHECK(p.distance(Vec<2>(0.2, 1.05), 0.0, n) == doctest::Approx(-0.05));  // inside, near the bottom
    CHECK(n[1] == doctest::Approx(-1.0));
    // Beside the corner arc centred at (0.4, 1.1): distance from it minus the radius.
    CHECK(p.distance(Vec<2>(0.6, 0.9), 0.0, n) == doctest::Approx(std::hypot(0.2, 0.2) - 0.1));
    CHECK(n[0] == doctest::Approx(std::sqrt(0.5)));
    CHECK(n[1] == doctest::Approx(-std::sqrt(0.5)));
    CHECK(p.distance(Vec<2>(0.7, 1.5), 0.0, n) == doctest::Approx(0.2));  // beside the punch
    // It moves with its velocity until the stroke is done, then stays.
    p.velocity = Vec<2>(0.0, -2.0);
    p.stroke = 0.5;
    CHECK(p.position(0.1)[1] == doctest::Approx(0.8));
    CHECK(p.position(1.0)[1] == doctest::Approx(0.5));
    CHECK(p.velocity_at(1.0).norm() == 0.0);
}

TEST_CASE("contact keeps particles out of a wall, keeps the tangential velocity and releases them") {
    const double dx = 0.001;
    auto body = test::block<2>({8, 8}, dx);
    for (auto& x : body.position) x[0] += 0.00001;  // 10 um from the wall: contact within two steps
    for (std::size_t k = 0; k < body.position.size(); ++k) body.velocity.push_back(Vec<2>(-2.0, 0.7));
    body.shapes.push_back(wall_at(0.0));
    Solver<2> solver(body, test::settings(dx), 2);
    REQUIRE(solver.contact() != nullptr);
    double deepest = 0.0;
    for (int k = 0; k < 600; ++k) {
        solver.step();
        for (Index i = 0; i < solver.size(); ++i) deepest = std::min(deepest, solver.position(i)[0]);
    }
    CHECK(deepest >= 0.0);  // nobody is left inside the wall after any step
    // The block bounced: it is moving away from the wall again (released, not glued).
    solver.evaluate();
    const auto v = solver.synchronized_velocity();
    double mean_vx = 0.0, mean_vy = 0.0;
    for (const auto& vi : v) {
        mean_vx += vi[0] / double(v.size());
        mean_vy += vi[1] / double(v.size());
    }
    CHECK(mean_vx > 0.5);
    // Frictionless: the wall pushes along x only and internal forces sum to zero, so the
    // tangential momentum is exactly the initial one.
    CHECK(std::abs(mean_vy - 0.7) < 1e-13);
}

TEST_CASE("one contact pass: back onto the surface, the shape's normal velocity, the tangential kept, free to leave") {
    const double dx = 0.001;
    auto body = test::block<2>({4, 4}, dx);
    for (auto& x : body.position) x[0] += 0.01;
    RigidShape<2> wall = wall_at(0.0);
    wall.velocity = Vec<2>(0.3, 0.0);  // a moving wall
    body.shapes.push_back(wall);
    Solver<2> solver(body, test::settings(dx), 1);
    auto& st = solver.mutable_state();
    auto x = st.particles.vec(Field::Position);
    auto v = st.particles.vec(Field::Velocity);
    // Particle a: inside and approaching; b: inside but already leaving faster than the wall;
    // c: outside.
    const Index a = 0, b = 1, c = 2;
    const double t1 = solver.dt();  // the contact acts at t^{n+1} = dt for step 0
    const double wall_x = 0.3 * t1;
    x.set(a, Vec<2>(wall_x - 1e-4, 0.002));
    v.set(a, Vec<2>(-1.0, 0.4));
    x.set(b, Vec<2>(wall_x - 2e-4, 0.004));
    v.set(b, Vec<2>(0.9, -0.2));
    x.set(c, Vec<2>(wall_x + 5e-4, 0.006));
    v.set(c, Vec<2>(-1.0, 0.1));
    Contact<2> contact({wall});
    StepContext<2> ctx{st, solver.pool(), solver.settings()};
    contact.run(ctx);
    CHECK(x.get(a)[0] == doctest::Approx(wall_x));
    CHECK(x.get(a)[1] == 0.002);
    CHECK(v.get(a)[0] == doctest::Approx(0.3));  // the wall's normal velocity
    CHECK(v.get(a)[1] == 0.4);                   // tangential kept exactly
    CHECK(x.get(b)[0] == doctest::Approx(wall_x));
    CHECK(v.get(b)[0] == 0.9);  // leaving: velocity untouched
    CHECK(v.get(b)[1] == -0.2);
    CHECK(x.get(c)[0] == doctest::Approx(wall_x + 5e-4));  // outside: untouched
    CHECK(v.get(c)[0] == -1.0);
    const double m = st.particles.scalar(Field::Mass)[a];
    CHECK(contact.impulse(0)[0] == doctest::Approx(m * 1.3));  // only particle a was pushed
    CHECK(contact.impulse(0)[1] == 0.0);
}

TEST_CASE("the punch reaction equals the momentum the contact put into the body") {
    const double dx = 0.001;
    auto body = test::block<2>({20, 10}, dx);  // a free block: only the punch acts on it
    RigidShape<2> punch;
    punch.name = "punch";
    punch.kind = RigidShape<2>::Kind::Punch;
    punch.origin = Vec<2>(0.01, 9 * dx + 0.0001);
    punch.velocity = Vec<2>(0.0, -3.0);
    punch.half_width = 0.004;
    punch.corner_radius = 0.001;
    body.shapes.push_back(punch);
    Solver<2> solver(body, test::settings(dx), 2);
    auto momentum = [&] {
        Vec<2> p = Vec<2>::Zero();
        const auto& st = solver.state();
        for (Index i = 0; i < st.n; ++i) p += st.particles.scalar(Field::Mass)[i] * st.particles.vec(Field::Velocity).get(i);
        return p;
    };
    const Vec<2> p0 = momentum();
    for (int k = 0; k < 300; ++k) solver.step();
    const Vec<2> gained = momentum() - p0;  // internal forces add none
    const Vec<2> given = solver.contact()->impulse(0);
    MESSAGE("momentum gained " << gained.transpose() << ", contact impulse " << given.transpose());
    CHECK(given[1] < 0.0);  // pushed down
    CHECK((gained - given).norm() <= 1e-12 * given.norm());
}

TEST_CASE("2-D patch test: an affine map gives the exact F and no force on interior particles") {
    const double dx = 0.01;
    const auto body = test::block<2>({16, 12}, dx);
    Solver<2> solver(body, test::settings(dx), 2);
    Mat<2> A;
    A << 1.05, 0.1, -0.04, 0.97;
    test::deform<2>(solver.mutable_state(), [&](const Vec<2>& X) { return Vec<2>(A * X); });
    solver.evaluate();
    double worst_F = 0.0, worst_f = 0.0, scale = 0.0;
    const auto f = solver.state().particles.vec(Field::Force);
    for (Index i = 0; i < solver.size(); ++i) {
        worst_F = std::max(worst_F, (solver.deformation_gradient(i) - A).cwiseAbs().maxCoeff());
        scale = std::max(scale, f.get(i).norm());
        const Vec<2> X = solver.initial_position(i);
        // Interior: the kernel support (2.6 dx) sees no boundary.
        if (X[0] > 3 * dx && X[0] < 12 * dx && X[1] > 3 * dx && X[1] < 8 * dx) worst_f = std::max(worst_f, f.get(i).norm());
    }
    CHECK(worst_F < 1e-12);
    CHECK(scale > 0.0);
    CHECK(worst_f < 1e-10 * scale);
}

TEST_CASE("the 2-D scenes run a few steps") {
    for (const char* scene : {"rubber_rings", "punch", "oscillating_plate"}) {
        CAPTURE(scene);
        for (const char* f : {"total", "stabilized"}) {
            const auto out = std::filesystem::temp_directory_path() / (std::string("ulsph_test_") + scene + "_" + f);
            const SceneConfig c = load_scene(std::string(ULSPH_SOURCE_DIR "/scenes/") + scene + ".toml",
                                             {{"scene.end_time", "2e-4"}, {"formulation.kind", f}, {"output.frames", "false"},
                                              {"discretization.spacing", std::string(scene) == "punch" ? "0.0005" : "0.002"}});
            RunOptions opt;
            opt.out_dir = out;
            const RunSummary s = run_scene(c, opt);
            CHECK(s.status == "completed");
            CHECK(s.steps > 5);
            std::filesystem::remove_all(out);
        }
    }
}
