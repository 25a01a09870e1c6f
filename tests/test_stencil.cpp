// The lattice-stencil paths (discretization.pair_loops, ARCHITECTURE.md "Lattice stencils") against
// the CSR path they replace: every shipped scene as a TL lattice body and as the stabilized operator
// without updates, the set-up's corrections, one evaluation of F, the force and the mode indicator
// after a non-affine motion, and short runs; what auto chooses and why, the errors of a "stencil"
// that cannot run, no pair data allocated, the same bits at 1 and 2 threads, affine motion exact.
#include "support.hpp"

#include "ulsph/scenes.hpp"

#include <doctest/doctest.h>

#include <cmath>
#include <functional>
#include <string>
#include <type_traits>
#include <vector>

using namespace ulsph;

namespace {

template <int D>
struct Pair {
    SceneConfig config;
    SceneSetup<D> setup;
    Settings stencil, csr;
    /// The scene as a TL body, or with `stabilized` as the stabilized operator without updates
    /// (the paper's Hessian form).
    Pair(const std::string& scene, double dx, bool stabilized = false) {
        std::vector<Override> over{{"discretization.spacing", std::to_string(dx)}};
        if (stabilized)
            over.insert(over.end(), {{"formulation.kind", "stabilized"}, {"formulation.update_every", "0"},
                                     {"formulation.hessian", "paper"}});
        else
            over.push_back({"formulation.kind", "total"});
        config = load_scene(std::string(ULSPH_SOURCE_DIR "/scenes/") + scene + ".toml", over);
        setup = build_scene<D>(config);
        stencil = csr = config.settings;
        stencil.pair_loops = PairLoops::Stencil;
        csr.pair_loops = PairLoops::Csr;
    }
};

/// A smooth non-affine motion of the body, the same for both solvers (by body index).
template <int D>
void move(Solver<D>& s) {
    auto& st = s.mutable_state();
    auto x = st.particles.vec(Field::Position);
    const auto X = std::as_const(st.particles).vec(Field::InitialPosition);
    for (Index i = 0; i < st.n; ++i) {
        Vec<D> p = X.get(i);
        for (int a = 0; a < D; ++a) p[a] += 0.02 * std::sin(7.0 * X.get(i)[(a + 1) % D] + a) + 0.01 * p[a];
        x.set(i, p);
    }
}

/// max_i |a_i - b_i| / max_i |b_i| over a field read in the body's order.
template <int D>
double field_difference(Solver<D>& a, Solver<D>& b, Field f) {
    const int nc = component_count<D>(field_info(f).shape);
    double diff = 0.0, scale = 0.0;
    for (Index k = 0; k < a.size(); ++k)
        for (int c = 0; c < nc; ++c) {
            const double va = a.state().particles.component(f, c)[a.internal(k)];
            const double vb = b.state().particles.component(f, c)[b.internal(k)];
            diff = std::max(diff, std::abs(va - vb));
            scale = std::max(scale, std::abs(vb));
        }
    return diff / scale;
}

template <int D>
void check_scene(const std::string& scene, double dx) {
    INFO(scene);
    Pair<D> p(scene, dx);
    Solver<D> st(p.setup.body, p.stencil, 2), cs(p.setup.body, p.csr, 2);
    REQUIRE(st.pair_loops() == PairLoops::Stencil);
    REQUIRE(cs.pair_loops() == PairLoops::Csr);
    CHECK(st.mean_neighbours() == doctest::Approx(cs.mean_neighbours()).epsilon(1e-12));
    // The set-up: L and beta.
    CHECK(field_difference(st, cs, Field::GradSum) < 1e-12);
    move(st);
    move(cs);
    st.evaluate();
    cs.evaluate();
    CHECK(field_difference(st, cs, Field::DefGrad) < 1e-12);
    CHECK(field_difference(st, cs, Field::Force) < 1e-12);
    const auto ms = st.mode_indicator(), mc = cs.mode_indicator();
    double mdiff = 0.0, mmax = 0.0;
    for (Index k = 0; k < st.size(); ++k) {
        mdiff = std::max(mdiff, std::abs(ms[static_cast<std::size_t>(st.internal(k))] - mc[static_cast<std::size_t>(cs.internal(k))]));
        mmax = std::max(mmax, mc[static_cast<std::size_t>(cs.internal(k))]);
    }
    // e_i is dimensionless with 1 as its scale (0.1 and up flag zero-energy modes); on a smooth
    // motion it is a small difference x_j - x_i - F dX, whose relative round-off is large, so the
    // two paths' (exact o dx against X_j - X_i) are compared on that scale.
    CHECK(mmax > 1e-5);
    CHECK(mdiff < 1e-12);
    // No pair data where the stencil runs.
    CHECK(st.state().neighbours.pairs() == 0);
    for (const auto& name : st.field_names()) CHECK(name != "pair_weight");
    CHECK(st.bytes_per_particle() < cs.bytes_per_particle());
}

/// The stabilized operator without updates: the stencil against CSR after the set-up (the
/// corrections with the Hessian's) and one evaluation after a non-affine motion.
template <int D>
void check_stabilized_scene(const std::string& scene, double dx) {
    INFO(scene);
    Pair<D> p(scene, dx, true);
    Solver<D> st(p.setup.body, p.stencil, 2), cs(p.setup.body, p.csr, 2);
    REQUIRE(st.pair_loops() == PairLoops::Stencil);
    REQUIRE(cs.pair_loops() == PairLoops::Csr);
    CHECK(st.mean_neighbours() == doctest::Approx(cs.mean_neighbours()).epsilon(1e-12));
    double worst_setup = 0.0;
    for (Field f : {Field::Correction, Field::GradSum, Field::HessianA, Field::CorrectedH, Field::HessianSelf}) {
        const double e = field_difference(st, cs, f);
        INFO(field_info(f).name);
        CHECK(e < 1e-12);
        worst_setup = std::max(worst_setup, e);
    }
    move(st);
    move(cs);
    st.evaluate();
    cs.evaluate();
    const double ef0 = field_difference(st, cs, Field::IncDefGrad0), eF = field_difference(st, cs, Field::DefGrad),
                 ef = field_difference(st, cs, Field::Force);
    MESSAGE(scene, " (stabilized, update_every = 0): stencil against CSR, set-up ", worst_setup, ", f0 ", ef0, ", F ",
            eF, ", force ", ef);
    CHECK(ef0 < 1e-12);
    CHECK(eF < 1e-12);
    CHECK(ef < 1e-12);
    // The stabilization acts: F is not f0.
    double stab = 0.0;
    for (Index i = 0; i < st.size(); ++i)
        for (int c = 0; c < D * D; ++c)
            stab = std::max(stab, std::abs(st.state().particles.component(Field::DefGrad, c)[i] -
                                           st.state().particles.component(Field::IncDefGrad0, c)[i]));
    CHECK(stab > 1e-4);
    const auto ms = st.mode_indicator(), mc = cs.mode_indicator();
    double mdiff = 0.0;
    for (Index k = 0; k < st.size(); ++k)
        mdiff = std::max(mdiff, std::abs(ms[static_cast<std::size_t>(st.internal(k))] - mc[static_cast<std::size_t>(cs.internal(k))]));
    CHECK(mdiff < 1e-12);
    CHECK(st.state().neighbours.pairs() == 0);
    for (const auto& name : st.field_names()) {
        CHECK(name != "pair_weight");
        CHECK(name != "hessian_pair_weight");
        CHECK(name != "reference_position");
    }
    CHECK(st.state().gradient_record.size() == 0);
    CHECK(st.state().force_record.size() == 0);
    MESSAGE(scene, ": ", st.bytes_per_particle(), " bytes per particle on the stencil, ", cs.bytes_per_particle(),
            " on CSR");
    CHECK(st.bytes_per_particle() < 0.7 * cs.bytes_per_particle());
}

}  // namespace

TEST_CASE("stabilized stencil without updates: corrections, f0, F and force match CSR to 1e-12 on every shipped scene") {
    check_stabilized_scene<3>("bending_cylinder", 0.08);
    check_stabilized_scene<3>("twisting_column", 0.2);
    check_stabilized_scene<2>("oscillating_plate", 0.002);
    check_stabilized_scene<2>("punch", 0.001);
    check_stabilized_scene<2>("rubber_rings", 0.002);
}

TEST_CASE("stabilized stencil and CSR runs of the cylinder and the punch stay within 1e-11, and the stencil's bits do not depend on threads") {
    auto run = [](auto dim, const std::string& scene, double dx, std::int64_t steps) {
        constexpr int D = decltype(dim)::value;
        INFO(scene);
        Pair<D> p(scene, dx, true);
        // The CFL step: the operator's bound (METHOD.md 6.3) starts its power iteration from a
        // vector in the engine's particle order, which differs between the two paths, and its 30
        // iterations at set-up leave estimates a few per cent apart.
        p.stencil.dt_control = p.csr.dt_control = TimeStepControl::Cfl;
        Solver<D> one(p.setup.body, p.stencil, 1), two(p.setup.body, p.stencil, 2), cs(p.setup.body, p.csr, 2);
        one.advance(steps);
        two.advance(steps);
        cs.advance(steps);
        double dmax = 0.0, umax = 0.0;
        for (Index k = 0; k < one.size(); ++k) {
            REQUIRE(one.position(one.internal(k)) == two.position(two.internal(k)));
            const Vec<D> u = cs.position(cs.internal(k)) - cs.initial_position(cs.internal(k));
            dmax = std::max(dmax, (one.position(one.internal(k)) - cs.position(cs.internal(k))).norm());
            umax = std::max(umax, u.norm());
        }
        MESSAGE(scene, " (stabilized, update_every = 0), ", steps, " steps: max |x_stencil - x_csr| / max |u| = ",
                dmax / umax);
        CHECK(umax > 0.0);
        CHECK(dmax < 1e-11 * umax);
        CHECK(one.energies().total() == doctest::Approx(cs.energies().total()).epsilon(1e-11));
        CHECK(one.dt() == cs.dt());
        CHECK(one.reference_updates() == 0);
    };
    run(std::integral_constant<int, 3>{}, "bending_cylinder", 0.08, 200);
    run(std::integral_constant<int, 2>{}, "punch", 0.001, 300);
}

TEST_CASE("stencil F, force, beta and mode indicator match CSR to 1e-12 on every shipped scene as a TL lattice body") {
    check_scene<3>("bending_cylinder", 0.08);
    check_scene<3>("twisting_column", 0.2);
    check_scene<2>("oscillating_plate", 0.002);
    check_scene<2>("punch", 0.001);
    check_scene<2>("rubber_rings", 0.002);
}

TEST_CASE("stencil and CSR runs of the cylinder stay within 1e-11 over 200 steps, and the stencil's bits do not depend on threads") {
    Pair<3> p("bending_cylinder", 0.08);
    Solver<3> one(p.setup.body, p.stencil, 1), two(p.setup.body, p.stencil, 2), cs(p.setup.body, p.csr, 2);
    one.advance(200);
    two.advance(200);
    cs.advance(200);
    double dmax = 0.0, umax = 0.0;
    for (Index k = 0; k < one.size(); ++k) {
        REQUIRE(one.position(one.internal(k)) == two.position(two.internal(k)));
        const Vec<3> u = cs.position(cs.internal(k)) - cs.initial_position(cs.internal(k));
        dmax = std::max(dmax, (one.position(one.internal(k)) - cs.position(cs.internal(k))).norm());
        umax = std::max(umax, u.norm());
    }
    CHECK(umax > 0.01);
    CHECK(dmax < 1e-11 * umax);
    CHECK(one.energies().total() == doctest::Approx(cs.energies().total()).epsilon(1e-11));
}

TEST_CASE("stencil: an affine motion gives F exactly on every particle") {
    auto body = test::block<3>({9, 7, 6}, 0.1);
    Settings s = test::settings(0.1);
    s.pair_loops = PairLoops::Stencil;
    Solver<3> sv(body, s, 2);
    Mat<3> A;
    A << 1.1, 0.2, -0.1, 0.05, 0.9, 0.3, -0.2, 0.1, 1.05;
    test::deform<3>(sv.mutable_state(), [&](const Vec<3>& X) { return Vec<3>(A * X + Vec<3>(0.3, -0.2, 0.1)); });
    sv.evaluate();
    double worst = 0.0;
    for (Index i = 0; i < sv.size(); ++i) worst = std::max(worst, (sv.deformation_gradient(i) - A).norm());
    CHECK(worst < 1e-13);
}

TEST_CASE("pair_loops auto takes the stencil only for a TL or no-update stabilized lattice body with equal volumes, and says why a forced one cannot run") {
    const double dx = 0.1;
    Settings s = test::settings(dx);
    {
        Solver<2> lattice(test::block<2>({12, 9}, dx), s, 1);
        CHECK(lattice.pair_loops() == PairLoops::Stencil);
    }
    // Off the lattice by 1e-9 dx (the method study's perturbation): CSR.
    const auto jittered = test::block<2>({12, 9}, dx, 1e-9);
    CHECK(Solver<2>(jittered, s, 1).pair_loops() == PairLoops::Csr);
    auto unequal = test::block<2>({12, 9}, dx);
    unequal.volume[5] *= 1.0 + 1e-15;
    CHECK(Solver<2>(unequal, s, 1).pair_loops() == PairLoops::Csr);
    Settings ul = test::settings(dx, Formulation::Updated);
    CHECK(Solver<2>(test::block<2>({12, 9}, dx), ul, 1).pair_loops() == PairLoops::Csr);

    Settings forced = s;
    forced.pair_loops = PairLoops::Stencil;
    try {
        Solver<2> sv(jittered, forced, 1);
        FAIL("a jittered body ran the stencil");
    } catch (const SettingError& e) {
        CHECK(e.key() == "discretization.pair_loops");
        CHECK(std::string(e.what()).find("off the lattice") != std::string::npos);
    }
    ul.pair_loops = PairLoops::Stencil;
    try {
        Solver<2> sv(test::block<2>({12, 9}, dx), ul, 1);
        FAIL("an updated Lagrangian body ran the stencil");
    } catch (const SettingError& e) {
        CHECK(e.key() == "discretization.pair_loops");
        CHECK(std::string(e.what()).find("total Lagrangian") != std::string::npos);
    }
    // The stabilized operator: without updates (the paper's Hessian form) the stencil, else CSR.
    Settings stab = test::settings(dx, Formulation::Stabilized);
    stab.update_every = 0;
    const auto block = test::block<2>({12, 9}, dx);
    CHECK(Solver<2>(block, stab, 1).pair_loops() == PairLoops::Stencil);
    for (auto change : std::vector<std::function<void(Settings&)>>{
             [](Settings& v) { v.update_every = 3; }, [](Settings& v) { v.update_strain = 0.05; },
             [](Settings& v) { v.hessian = HessianForm::Quadratic; },
             [](Settings& v) { v.reference = ReferenceKind::Filtered; }}) {
        Settings v = stab;
        change(v);
        CHECK(Solver<2>(block, v, 1).pair_loops() == PairLoops::Csr);
    }
    Settings stab_forced = stab;
    stab_forced.pair_loops = PairLoops::Stencil;
    {
        Solver<2> sv(block, stab_forced, 1);
        CHECK(sv.pair_loops() == PairLoops::Stencil);
        CHECK_THROWS_AS(sv.update_reference(), std::logic_error);
    }
    stab_forced.update_every = 3;
    try {
        Solver<2> sv(block, stab_forced, 1);
        FAIL("a stabilized body with updates ran the stencil");
    } catch (const SettingError& e) {
        CHECK(e.key() == "discretization.pair_loops");
        CHECK(std::string(e.what()).find("formulation.update_every = 3") != std::string::npos);
    }
    stab_forced.update_every = 0;
    stab_forced.update_strain = 0.1;
    try {
        Solver<2> sv(block, stab_forced, 1);
        FAIL("a stabilized body with distortion-triggered updates ran the stencil");
    } catch (const SettingError& e) {
        CHECK(std::string(e.what()).find("formulation.update_strain") != std::string::npos);
    }

    Settings by_name;
    by_name.set("discretization.pair_loops", "csr");
    CHECK(by_name.pair_loops == PairLoops::Csr);
    CHECK_THROWS_AS(by_name.set("discretization.pair_loops", "lattice"), SettingError);
}
