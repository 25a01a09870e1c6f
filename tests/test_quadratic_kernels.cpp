// The quadratic form's pair kernels of kernels/ (quadratic.hpp) against their scalar references
// (kernels/reference/, written from the definitions with self weights and, for the force, in
// scatter form), from plain arrays in 2-D and 3-D: the weights, the F passes, the Q pass and the
// force; and their results independent of the ranges.
#include "ulsph/kernels/quadratic.hpp"
#include "ulsph/kernels/quadratic_reference.hpp"

#include "pair_problem.hpp"

#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

using namespace ulsph::kernels;
using namespace ulsph::kernels::test;

namespace {

/// The random problem of pair_problem.hpp with what the quadratic kernels' identities assume:
/// weights of a kernel's symmetry (V_i w_ij = V_j w_ji: w_ij = V_j c_ij with c symmetric),
/// beta_i = sum_j w_ij dX_ij, L symmetric and l = L h; random per-pair G2, H2h and particle f0,
/// f2 (P is the problem's Lambda); and the reverse pair of every pair.
template <int D>
struct QuadraticProblem {
    Problem<D> pb;
    Fields G2{D}, H2h{D}, l{D}, f0{D * D}, f2{D * D};
    std::vector<std::int64_t> reverse;
    double eta = 0.8, hc = 0.3;

    QuadraticProblem(int side, unsigned seed) : pb(side, seed) {
        std::mt19937 rng(seed + 100);
        std::uniform_real_distribution<double> u(-1.0, 1.0);
        const std::int64_t pairs = pb.offsets.back();
        reverse.assign(std::size_t(pairs), -1);
        for (std::int64_t i = 0; i < pb.n; ++i)
            for (std::int64_t p = pb.offsets[i]; p < pb.offsets[i + 1]; ++p) {
                const std::int64_t j = pb.indices[p];
                for (std::int64_t q = pb.offsets[j]; q < pb.offsets[j + 1]; ++q)
                    if (pb.indices[q] == i) reverse[std::size_t(p)] = q;
                REQUIRE(reverse[std::size_t(p)] >= 0);
                if (j > i) {
                    const double c = -0.5 + 0.3 * u(rng);
                    pb.w[p] = pb.V[j] * c;
                    pb.w[reverse[std::size_t(p)]] = pb.V[i] * c;
                }
                for (int a = 0; a < D; ++a) {
                    G2[a].push_back(u(rng));
                    H2h[a].push_back(0.5 * u(rng));
                }
            }
        for (std::int64_t i = 0; i < pb.n; ++i) {
            for (int a = 0; a < D; ++a) {
                double b = 0.0;
                for (std::int64_t p = pb.offsets[i]; p < pb.offsets[i + 1]; ++p)
                    b += pb.w[p] * (pb.X[a][i] - pb.X[a][pb.indices[p]]);
                pb.beta[a][i] = b;
            }
            for (int a = 0; a < D; ++a)
                for (int c = a + 1; c < D; ++c) pb.L[D * c + a][i] = pb.L[D * a + c][i];
            for (int a = 0; a < D; ++a) {
                double s = 0.0;
                for (int c = 0; c < D; ++c) s += pb.L[D * a + c][i] * hc;
                l[a].push_back(s);
            }
            for (int k = 0; k < D * D; ++k) {
                const double I = k % (D + 1) == 0 ? 1.0 : 0.0;
                f0[k].push_back(I + 0.1 * u(rng));
                f2[k].push_back(I + 0.1 * u(rng));
            }
        }
    }
    /// The kernels' input spans (P: the problem's Lambda).
    struct Spans {
        VecIn<D> G2, H2h, x, X, l, beta;
        MatIn<D> f0, f2, Fr, L, P;
    };
    Spans in() const {
        auto v = [](const Fields& f) { return Problem<D>::template in<D>(f); };
        auto m = [](const Fields& f) { return Problem<D>::template in<D * D>(f); };
        return {v(G2), v(H2h), v(pb.x), v(pb.X), v(l), v(pb.beta), m(f0), m(f2), m(pb.Fr), m(pb.L), m(pb.Lambda)};
    }
    reference::QuadraticInputs<D> inputs() const {
        const Spans s = in();
        return {pb.pairs(), pb.w.data(), s.G2, s.H2h, s.x, s.X, s.l, s.beta, pb.V.data(), s.L, s.P, eta};
    }
};

/// Largest |a - b| over the arrays, relative to the largest |b|.
double worst_relative(const Fields& got, const Fields& ref) {
    double worst = 0.0, scale = 0.0;
    for (std::size_t a = 0; a < ref.size(); ++a)
        for (std::size_t k = 0; k < ref[a].size(); ++k) {
            worst = std::max(worst, std::abs(got[a][k] - ref[a][k]));
            scale = std::max(scale, std::abs(ref[a][k]));
        }
    return worst / scale;
}

template <int D>
void check_weights(KernelKind kind) {
    CAPTURE(D);
    const Lattice<D> lat(D == 3 ? 7 : 14, 41);
    const Kernel<D> kernel(kind, lat.h);
    const std::int64_t n = lat.n, pairs = lat.offsets.back();
    std::mt19937 rng(42);
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    Fields L(D * D);
    for (std::int64_t i = 0; i < n; ++i)
        for (int a = 0; a < D; ++a)
            for (int c = 0; c < D; ++c) L[D * a + c].push_back((a == c ? 1.0 : 0.0) + 0.2 * u(rng));
    const double hc = 0.3 * lat.dx, min_ratio = 1e-10;
    Fields G2[3], H2h[3], l[3];
    std::vector<double> condition[3];
    VecOut<D> g[3], hh[3], lo[3];
    for (int k = 0; k < 3; ++k) {
        g[k] = zeroed<D>(G2[k], std::size_t(pairs));
        hh[k] = zeroed<D>(H2h[k], std::size_t(pairs));
        lo[k] = zeroed<D>(l[k], std::size_t(n));
        condition[k].assign(std::size_t(n), 0.0);
    }
    whole_and_pieces(n, 23, [&](ParticleRange r, int k) {
        quadratic_weights<D>(kernel, lat.pairs(), lat.positions(), lat.V.data(), Problem<D>::template in<D * D>(L), hc,
                             min_ratio, r, g[k], hh[k], lo[k], condition[k].data());
    });
    CHECK(G2[0] == G2[1]);
    CHECK(H2h[0] == H2h[1]);
    CHECK(l[0] == l[1]);
    CHECK(condition[0] == condition[1]);
    double worst_ratio = 0.0;
    for (std::int64_t i = 0; i < n; ++i) {
        const double ratio = reference::quadratic_weights<D>(kernel, lat.pairs(), lat.positions(), lat.V.data(),
                                                             Problem<D>::template in<D * D>(L), hc, i, g[2], hh[2], lo[2]);
        REQUIRE(condition[0][std::size_t(i)] > min_ratio);  // a well-spread lattice: every particle accepted
        worst_ratio = std::max(worst_ratio, std::abs(condition[0][std::size_t(i)] - ratio) / ratio);
    }
    const double wg = worst_relative(G2[0], G2[2]), wh = worst_relative(H2h[0], H2h[2]), wl = worst_relative(l[0], l[2]);
    MESSAGE(D << "-D quadratic weights, LDLT vs full-pivot LU: G2 " << wg << ", H2 h " << wh << ", l " << wl
              << ", eigenvalue ratio " << worst_ratio);
    CHECK(pairs > 10 * n);
    CHECK(wg < 1e-12);
    CHECK(wh < 1e-12);
    CHECK(wl < 1e-15);
    CHECK(worst_ratio < 1e-10);
    // The weights reproduce quadratics: sum_j (q(x_j) - q(x_i)) G2_j(x_i) = grad q(x_i), here for
    // q = x_0 x_{D-1} + x_1^2 (the sums written in differences, as the kernels use them).
    double worst_exact = 0.0;
    for (std::int64_t i = 0; i < n; ++i) {
        auto q = [&](std::int64_t k) { return lat.X[0][k] * lat.X[D - 1][k] + lat.X[1][k] * lat.X[1][k]; };
        double grad[D] = {};
        for (std::int64_t p = lat.offsets[i]; p < lat.offsets[i + 1]; ++p)
            for (int a = 0; a < D; ++a) grad[a] += (q(lat.indices[p]) - q(i)) * G2[0][a][p];
        double exact[D] = {};
        exact[0] += lat.X[D - 1][i];
        exact[D - 1] += lat.X[0][i];
        exact[1] += 2.0 * lat.X[1][i];
        for (int a = 0; a < D; ++a) worst_exact = std::max(worst_exact, std::abs(grad[a] - exact[a]));
    }
    MESSAGE(D << "-D: G2 on a quadratic field, largest gradient error " << worst_exact);
    CHECK(worst_exact < 1e-9);
}

template <int D>
void check_gradient() {
    CAPTURE(D);
    const QuadraticProblem<D> qp(D == 3 ? 6 : 14, 51);
    const auto& pb = qp.pb;
    const auto s = qp.in();
    const std::size_t n = std::size_t(pb.n);
    Fields f2[2], F[2];
    MatOut<D> o2[2] = {zeroed<D * D>(f2[0], n), zeroed<D * D>(f2[1], n)};
    MatOut<D> oF[2] = {zeroed<D * D>(F[0], n), zeroed<D * D>(F[1], n)};
    whole_and_pieces(pb.n, 29, [&](ParticleRange r, int k) {
        quadratic_increment<D>(pb.pairs(), s.G2, s.x, r, o2[k]);
        quadratic_gradient<D>(pb.pairs(), pb.w.data(), s.H2h, s.x, s.X, s.l, s.f0, s.f2, s.Fr, qp.eta, r, oF[k]);
    });
    CHECK(f2[0] == f2[1]);
    CHECK(F[0] == F[1]);
    Fields f2_ref(D * D, std::vector<double>(n)), F_ref = f2_ref;
    double pass2 = 0.0;
    const auto in = qp.inputs();
    for (std::int64_t i = 0; i < pb.n; ++i) {
        const auto a = reference::quadratic_increment<D>(in, i);
        const auto b = reference::quadratic_gradient<D>(in, s.f0, s.f2, s.Fr, i);
        const reference::M<D> plain = reference::get<D>(s.f0, i) * reference::get<D>(s.Fr, i);
        pass2 = std::max(pass2, (b - plain).norm() / b.norm());
        for (int k = 0; k < D * D; ++k) {
            f2_ref[k][std::size_t(i)] = a(k / D, k % D);
            F_ref[k][std::size_t(i)] = b(k / D, k % D);
        }
    }
    const double w2 = worst_relative(f2[0], f2_ref), wF = worst_relative(F[0], F_ref);
    MESSAGE(D << "-D quadratic F: pass 2 changes F by " << pass2 << " (relative); kernel vs reference f2 " << w2
              << ", F " << wF);
    CHECK(pass2 > 0.1);  // the bracket is not a small correction of this data
    CHECK(w2 < 1e-13);
    CHECK(wF < 1e-13);
}

template <int D>
void check_force() {
    CAPTURE(D);
    const QuadraticProblem<D> qp(D == 3 ? 6 : 14, 52);
    const auto& pb = qp.pb;
    const auto s = qp.in();
    const std::size_t n = std::size_t(pb.n);
    Fields Q(2, std::vector<double>(D * D * n)), f[2];
    VecOut<D> o[2] = {zeroed<D>(f[0], n), zeroed<D>(f[1], n)};
    whole_and_pieces(pb.n, 31, [&](ParticleRange r, int k) {
        quadratic_stress_factor<D>(pb.pairs(), pb.w.data(), s.X, pb.V.data(), s.P, s.l, s.beta, r, Q[k].data());
    });
    CHECK(Q[0] == Q[1]);
    whole_and_pieces(pb.n, 31, [&](ParticleRange r, int k) {
        quadratic_force<D>(pb.pairs(), qp.reverse.data(), pb.w.data(), s.G2, s.H2h, s.X, pb.V.data(), s.P, s.L, s.beta,
                           Q[0].data(), qp.eta, r, o[k]);
    });
    CHECK(f[0] == f[1]);
    const auto in = qp.inputs();
    const auto Qr = reference::quadratic_stress_factor<D>(in, pb.n);
    const auto fr = reference::quadratic_force<D>(in, pb.n);
    Fields Qref(1, std::vector<double>(D * D * n)), fref(D, std::vector<double>(n));
    for (std::size_t i = 0; i < n; ++i) {
        for (int a = 0; a < D; ++a)
            for (int c = 0; c < D; ++c) Qref[0][D * D * i + D * a + c] = Qr[i](a, c);
        for (int a = 0; a < D; ++a) fref[a][i] = fr[i][a];
    }
    const double wQ = worst_relative(Fields(1, Q[0]), Qref), wf = worst_relative(f[0], fref);
    MESSAGE(D << "-D quadratic force: kernel (gathered) vs reference (scattered) Q " << wQ << ", force " << wf);
    CHECK(wQ < 1e-13);
    CHECK(wf < 1e-13);
}

}  // namespace

TEST_CASE("quadratic weights kernel matches the full-pivot reference and reproduces quadratics, 2-D and 3-D") {
    check_weights<2>(KernelKind::CubicSpline);
    check_weights<3>(KernelKind::WendlandC2);
}

TEST_CASE("quadratic F kernels (f2, second pass) match the self-weight references, 2-D and 3-D") {
    check_gradient<2>();
    check_gradient<3>();
}

TEST_CASE("quadratic Q pass and force kernels (gathered) match the scattered references, 2-D and 3-D") {
    check_force<2>();
    check_force<3>();
}
