// The hourglass force (kernels/hourglass.hpp, HourglassForce): the kernel against its scalar twin
// (kernels/reference/) in 2-D and 3-D and over any split into ranges; zero on affine motion; pairwise
// balanced (no net force or torque); in a solver, momentum and angular momentum kept, the energy it
// takes out in the balance, and its setting's errors.
#include "pair_problem.hpp"
#include "support.hpp"
#include "ulsph/kernels/hourglass.hpp"
#include "ulsph/kernels/hourglass_reference.hpp"
#include "ulsph/scenes.hpp"

#include <doctest/doctest.h>

#include <cmath>
#include <random>
#include <string>
#include <vector>

using namespace ulsph;
using kernels::test::Problem;

namespace {

template <int D>
struct HourglassProblem {
    Problem<D> pb;
    kernels::Kernel<D> kernel{kernels::KernelKind::WendlandC2, 1.05};
    std::vector<double> c;
    double modulus = 2.5;
    explicit HourglassProblem(unsigned seed) : pb(D == 3 ? 7 : 16, seed), c(pb.indices.size()) {
        kernels::hourglass_coefficients<D>(pb.pairs(), kernel, X(), pb.V.data(), modulus, {0, pb.n}, c.data());
    }
    kernels::VecIn<D> X() const { return Problem<D>::template in<D>(pb.X); }
    kernels::VecIn<D> x() const { return Problem<D>::template in<D>(pb.x); }
    kernels::MatIn<D> F() const { return Problem<D>::template in<D * D>(pb.Fr); }  // a random F near I
    /// The force over ranges of `chunk` particles.
    std::vector<std::vector<double>> force(kernels::VecIn<D> x, kernels::MatIn<D> F, std::int64_t chunk) const {
        std::vector<std::vector<double>> f(D, std::vector<double>(pb.n, 0.0)), hg = f;
        kernels::VecOut<D> fo{}, ho{};
        for (int a = 0; a < D; ++a) fo[a] = f[a].data(), ho[a] = hg[a].data();
        kernels::test::Aligned rec(kernels::hourglass_record::stride<D> * pb.n);
        kernels::hourglass_record::pack<D>(x, X(), F, {0, pb.n}, rec.p);
        for (std::int64_t b = 0; b < pb.n; b += chunk)
            kernels::hourglass_force<D>(pb.pairs(), c.data(), rec.p, {b, std::min(pb.n, b + chunk)}, fo, ho);
        for (int a = 0; a < D; ++a) REQUIRE(f[a] == hg[a]);  // f started at zero
        return f;
    }
};

template <int D>
void check_against_twin() {
    const HourglassProblem<D> hp(21);
    const auto f = hp.force(hp.x(), hp.F(), hp.pb.n), f2 = hp.force(hp.x(), hp.F(), 23);
    double worst = 0.0, scale = 0.0;
    for (std::int64_t i = 0; i < hp.pb.n; ++i) {
        const auto R = kernels::reference::hourglass_force<D>(hp.pb.pairs(), hp.kernel, hp.X(), hp.x(), hp.F(),
                                                              hp.pb.V.data(), hp.modulus, i);
        scale = std::max(scale, R.norm());
        for (int a = 0; a < D; ++a) {
            worst = std::max(worst, std::abs(f[a][i] - R[a]));
            REQUIRE(f[a][i] == f2[a][i]);
        }
    }
    CHECK(scale > 0.0);
    CHECK(worst < 1e-13 * scale);
}

template <int D>
void check_affine_and_balance() {
    const HourglassProblem<D> hp(22);
    const std::int64_t n = hp.pb.n;
    // x = A X + b with F = A at every particle: every gamma vanishes.
    std::vector<std::vector<double>> xa(D, std::vector<double>(n)), Fa(D * D, std::vector<double>(n));
    double A[D][D];
    for (int a = 0; a < D; ++a)
        for (int b = 0; b < D; ++b) A[a][b] = (a == b ? 1.2 : 0.0) + 0.3 * (a + 1) - 0.2 * b;
    for (std::int64_t i = 0; i < n; ++i)
        for (int a = 0; a < D; ++a) {
            xa[a][i] = 0.7 * a;
            for (int b = 0; b < D; ++b) {
                xa[a][i] += A[a][b] * hp.pb.X[b][i];
                Fa[D * a + b][i] = A[a][b];
            }
        }
    const auto fa = hp.force(Problem<D>::template in<D>(xa), Problem<D>::template in<D * D>(Fa), n);
    const auto fr = hp.force(hp.x(), hp.F(), n);
    double affine = 0.0, random = 0.0;
    for (int a = 0; a < D; ++a)
        for (std::int64_t i = 0; i < n; ++i) affine = std::max(affine, std::abs(fa[a][i])), random = std::max(random, std::abs(fr[a][i]));
    MESSAGE(D << "-D: largest |f| on the affine motion " << affine << ", on the random one " << random);
    CHECK(random > 1e-2);
    CHECK(affine < 1e-13 * random);
    // Random motion: no net force and (in the plane x_0, x_1) no net torque, to round-off.
    double net[D] = {}, torque = 0.0, fscale = 0.0, tscale = 0.0;
    for (std::int64_t i = 0; i < n; ++i) {
        for (int a = 0; a < D; ++a) net[a] += fr[a][i], fscale += std::abs(fr[a][i]);
        torque += hp.pb.x[0][i] * fr[1][i] - hp.pb.x[1][i] * fr[0][i];
        tscale += std::abs(hp.pb.x[0][i] * fr[1][i]) + std::abs(hp.pb.x[1][i] * fr[0][i]);
    }
    for (int a = 0; a < D; ++a) CHECK(std::abs(net[a]) < 1e-13 * fscale);
    CHECK(std::abs(torque) < 1e-13 * tscale);
}

}  // namespace

TEST_CASE("hourglass kernel matches its scalar twin in 2-D and 3-D, the same bits over any ranges") {
    check_against_twin<2>();
    check_against_twin<3>();
}

TEST_CASE("hourglass kernel is zero on an affine motion and balanced pair by pair (no net force or torque)") {
    check_affine_and_balance<2>();
    check_affine_and_balance<3>();
}

TEST_CASE("hourglass force in a solver: momentum and angular momentum of a free spinning body kept over 100 steps") {
    const double dx = 0.01;
    const auto body = test::spinning_block({8, 7, 6}, dx, 3);
    for (double alpha : {0.0, 3.0}) {
        Settings s = test::settings(dx);
        s.hourglass = alpha;
        Solver<3> solver(body, s, 2);
        const auto m0 = test::momenta(solver);
        for (int k = 0; k < 100; ++k) solver.step();
        const auto [dP, dL] = test::momentum_change(m0, test::momenta(solver));
        MESSAGE("alpha " << alpha << ": relative momentum change linear " << dP << ", angular " << dL
                         << ", hourglass energy " << solver.hourglass_energy());
        CHECK(dP < 1e-14);
        CHECK(dL < 1e-14);
        if (alpha > 0.0) CHECK(solver.hourglass_energy() != 0.0);
    }
}

TEST_CASE("hourglass force in a solver: kinetic + strain + the energy it took out stays constant, and it damps a zig-zag") {
    // A free 2-D block whose particles start with a checkerboard velocity, the pattern the corrected
    // gradient barely sees: with the term, the energy it takes out closes the balance.
    const double dx = 0.01;
    auto body = test::block<2>({16, 16}, dx);
    for (const auto& x : body.position) {
        const int k = int(std::lround(x[0] / dx) + std::lround(x[1] / dx));
        body.velocity.push_back(Vec<2>(0.0, k % 2 ? 0.05 : -0.05));
    }
    Settings s = test::settings(dx);
    s.hourglass = 3.0;
    Solver<2> solver(body, s, 1);
    solver.evaluate();
    const double E0 = solver.energies().total();
    for (int k = 0; k < 400; ++k) solver.step();
    solver.evaluate();
    const double E1 = solver.energies().total(), H = solver.hourglass_energy();
    MESSAGE("E0 " << E0 << ", E1 " << E1 << ", hourglass energy " << H << ", balance " << (E1 + H - E0) / E0);
    CHECK(H > 1e-3 * E0);                             // the term took energy out
    CHECK(E1 < E0);
    CHECK(std::abs(E1 + H - E0) < 0.05 * std::abs(H));  // and its work closes the balance
}

TEST_CASE("formulation.hourglass: a value outside [0, 3] or an updated reference is refused, naming the key") {
    Settings s = test::settings(0.01);
    CHECK_THROWS_WITH_AS(s.set("formulation.hourglass", 3.5), doctest::Contains("formulation.hourglass"), SettingError);
    CHECK_THROWS_AS(s.set("formulation.hourglass", -1.0), SettingError);
    s.set("formulation.hourglass", 2.0);
    CHECK_NOTHROW(s.validate());
    s.formulation = Formulation::Stabilized;  // update_every = 3 by default
    CHECK_THROWS_WITH_AS(s.validate(), doctest::Contains("fixed reference"), SettingError);
    s.update_every = 0;
    CHECK_NOTHROW(s.validate());
    s.formulation = Formulation::Updated;
    CHECK_THROWS_AS(s.validate(), SettingError);
}

namespace {

/// The hourglass force alone (the force with the term minus the force without it), in the body's
/// order, after the same smooth non-affine motion, for a scene's body with the given settings.
template <int D>
std::vector<double> hourglass_alone(const SceneSetup<D>& setup, Settings s, PairLoops loops) {
    s.pair_loops = loops;
    std::vector<double> out;
    for (double alpha : {3.0, 0.0}) {
        s.hourglass = alpha;
        Solver<D> solver(setup.body, s, 2);
        REQUIRE(solver.pair_loops() == (loops == PairLoops::Auto ? PairLoops::Csr : loops));
        auto x = solver.mutable_state().particles.vec(Field::Position);
        const auto X = std::as_const(solver.state().particles).vec(Field::InitialPosition);
        for (Index i = 0; i < solver.size(); ++i) {
            Vec<D> p = X.get(i);
            for (int a = 0; a < D; ++a) p[a] *= 1.0 + 0.01 * a;
            p[0] += 1e-3 * setup.body.volume[0] / std::pow(s.spacing, D - 1) * std::cos(3.0 * X.get(i)[D - 1] / s.spacing);
            x.set(i, p);
        }
        solver.evaluate();
        const auto f = solver.state().particles.vec(Field::Force);
        for (Index k = 0; k < solver.size(); ++k)
            for (int a = 0; a < D; ++a) {
                const double v = f.c[a][solver.internal(k)];
                if (alpha > 0.0) out.push_back(v);
                else out[static_cast<std::size_t>(D * k + a)] -= v;
            }
    }
    return out;
}

template <int D>
void check_stencil_against_csr(const std::string& scene, double dx) {
    INFO(scene);
    const SceneConfig config = load_scene(std::string(ULSPH_SOURCE_DIR "/scenes/") + scene + ".toml",
                                          {{"formulation.kind", "total"}, {"discretization.spacing", std::to_string(dx)}});
    const SceneSetup<D> setup = build_scene<D>(config);
    const auto st = hourglass_alone<D>(setup, config.settings, PairLoops::Stencil);
    const auto cs = hourglass_alone<D>(setup, config.settings, PairLoops::Csr);
    double diff = 0.0, scale = 0.0;
    for (std::size_t k = 0; k < cs.size(); ++k) diff = std::max(diff, std::abs(st[k] - cs[k])), scale = std::max(scale, std::abs(cs[k]));
    MESSAGE(scene << ": largest hourglass force " << scale << ", stencil against CSR " << diff / scale);
    CHECK(scale > 0.0);
    CHECK(diff < 1e-11 * scale);
}

}  // namespace

TEST_CASE("hourglass force on the lattice stencil matches the CSR loop to 1e-11 (the punch in 2-D, the cylinder in 3-D)") {
    check_stencil_against_csr<2>("punch", 0.0005);
    check_stencil_against_csr<3>("bending_cylinder", 0.08);
}

TEST_CASE("hourglass force with the stabilized operator without updates: zero on an affine motion, momenta kept") {
    const double dx = 0.01;
    const auto body = test::spinning_block({8, 7, 6}, dx, 4);
    Settings s = test::settings(dx, Formulation::Stabilized);
    s.update_every = 0;
    s.hourglass = 3.0;
    {
        Solver<3> with(body, s, 1);
        Settings off = s;
        off.hourglass = 0.0;
        Solver<3> without(body, off, 1);
        const Mat<3> A = (Mat<3>() << 1.1, 0.2, 0.0, -0.1, 0.9, 0.3, 0.05, 0.0, 1.2).finished();
        for (Solver<3>* sv : {&with, &without}) {
            test::deform(sv->mutable_state(), [&](const Vec<3>& X) { return Vec<3>(A * X); });
            sv->evaluate();
        }
        double diff = 0.0, scale = 0.0;
        for (Index i = 0; i < with.size(); ++i) {
            diff = std::max(diff, (with.state().particles.vec(Field::Force).get(i) -
                                   without.state().particles.vec(Field::Force).get(i)).norm());
            scale = std::max(scale, without.state().particles.vec(Field::Force).get(i).norm());
        }
        MESSAGE("affine motion: the term's largest force " << diff << " against the internal force's " << scale);
        CHECK(scale > 0.0);
        CHECK(diff < 1e-10 * scale);
    }
    Solver<3> solver(body, s, 2);
    const auto m0 = test::momenta(solver);
    for (int k = 0; k < 50; ++k) solver.step();
    const auto [dP, dL] = test::momentum_change(m0, test::momenta(solver));
    CHECK(dP < 1e-14);
    CHECK(dL < 1e-14);
    CHECK(solver.hourglass_energy() != 0.0);
}

TEST_CASE("hourglass force on the lattice stencil: the same bits on 1, 2 and 3 threads over 30 steps (the punch's body)") {
    const SceneConfig config = load_scene(std::string(ULSPH_SOURCE_DIR "/scenes/punch.toml"),
                                          {{"formulation.kind", "total"}, {"discretization.spacing", "0.0005"},
                                           {"formulation.hourglass", "3"}, {"discretization.pair_loops", "stencil"}});
    const SceneSetup<2> setup = build_scene<2>(config);
    std::vector<std::vector<double>> x;
    std::vector<double> energy;
    for (int threads : {1, 2, 3}) {
        Solver<2> solver(setup.body, config.settings, threads);
        REQUIRE(solver.pair_loops() == PairLoops::Stencil);
        // A checkerboard velocity (the zero-energy pattern the term acts on) on top of rest.
        auto v = solver.mutable_state().particles.vec(Field::Velocity);
        const auto X = std::as_const(solver.state().particles).vec(Field::InitialPosition);
        const double dx = config.settings.spacing;
        for (Index i = 0; i < solver.size(); ++i) {
            const Vec<2> p = X.get(i);
            const double sign = (std::lround(p[0] / dx) + std::lround(p[1] / dx)) % 2 == 0 ? 1.0 : -1.0;
            v.set(i, Vec<2>(0.3 * sign, -0.2 * sign));
        }
        for (int k = 0; k < 30; ++k) solver.step();
        const auto xs = solver.state().particles.vec(Field::Position);
        std::vector<double> xi;
        for (Index k = 0; k < solver.size(); ++k)
            for (int a = 0; a < 2; ++a) xi.push_back(xs.c[a][solver.internal(k)]);
        x.push_back(xi);
        energy.push_back(solver.hourglass_energy());
    }
    CHECK(energy[0] > 0.0);
    for (std::size_t k = 1; k < x.size(); ++k) {
        CHECK(x[k] == x[0]);
        CHECK(energy[k] == energy[0]);
    }
}
