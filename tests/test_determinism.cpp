// The same scene gives bitwise-identical results with 1 and 2 threads.
#include "support.hpp"

#include "ulsph/scenes.hpp"

#include <doctest/doctest.h>

#include <cstring>

using namespace ulsph;

namespace {

template <int D>
std::vector<double> run_state(const Body<D>& body, const Settings& s, int threads, int steps) {
    Solver<D> solver(body, s, threads);
    for (int k = 0; k < steps; ++k) solver.step();
    solver.evaluate();
    std::vector<double> out;
    const auto& ps = solver.state().particles;
    for (Field f : {Field::Position, Field::Velocity, Field::Force, Field::DefGrad})
        for (int a = 0; a < (f == Field::DefGrad ? D * D : D); ++a) {
            const double* c = ps.component(f, a);
            out.insert(out.end(), c, c + solver.size());
        }
    const Energies e = solver.energies();
    out.push_back(e.kinetic);
    out.push_back(e.strain);
    return out;
}

}  // namespace

TEST_CASE("the bending cylinder is bitwise identical with 1 and 2 threads") {
    const SceneConfig c = load_scene(ULSPH_SOURCE_DIR "/scenes/bending_cylinder.toml",
                                     {{"discretization.spacing", "0.06"}});
    const SceneSetup<3> setup = build_scene<3>(c);
    const auto one = run_state<3>(setup.body, c.settings, 1, 60);
    const auto two = run_state<3>(setup.body, c.settings, 2, 60);
    REQUIRE(one.size() == two.size());
    CHECK(std::memcmp(one.data(), two.data(), one.size() * sizeof(double)) == 0);
}

TEST_CASE("a jittered 2-D body is bitwise identical with 1 and 2 threads") {
    const double dx = 0.01;
    auto body = test::block<2>({40, 30}, dx, 0.2);
    for (const auto& x : body.position) body.velocity.push_back(Vec<2>(-x[1], x[0]) * 20.0);
    const auto one = run_state<2>(body, test::settings(dx), 1, 40);
    const auto two = run_state<2>(body, test::settings(dx), 2, 40);
    REQUIRE(one.size() == two.size());
    CHECK(std::memcmp(one.data(), two.data(), one.size() * sizeof(double)) == 0);
}
