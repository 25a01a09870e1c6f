// The stabilized pair kernels of kernels/ (stabilized.hpp) against their scalar references
// (kernels/reference/), on random inputs from plain arrays, in 2-D and 3-D: the second pass of F,
// the Q pass (Lambda', Gamma) and the second pass of the force; and their results independent of
// the ranges.
#include "ulsph/kernels/stabilized.hpp"
#include "ulsph/kernels/stabilized_reference.hpp"

#include "pair_problem.hpp"

#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <random>
#include <vector>

using namespace ulsph::kernels;
using ulsph::kernels::test::Aligned;
using ulsph::kernels::test::Fields;
using ulsph::kernels::test::whole_and_pieces;

namespace {

/// Random particles on a jittered lattice with brute-force neighbour lists (r < 2.1 spacing, self
/// excluded), random pair weights w and wa and random particle fields of order one.
template <int D>
struct Problem {
    std::int64_t n = 1;
    std::vector<std::int64_t> offsets{0};
    std::vector<std::uint32_t> indices;
    std::vector<double> w, wa, Vr;
    Fields x{D}, Xr{D}, l{D}, beta{D}, self{D}, L{D * D}, Ah{D * D}, Fr{D * D}, f0{D * D}, P{D * D};
    double eta = 0.7, hc = 0.3;

    Problem(int side, unsigned seed) {
        std::mt19937 rng(seed);
        std::uniform_real_distribution<double> u(-1.0, 1.0);
        n = test::jittered_lattice<D>(side, 0.37, 1.0, 0.2, rng, Xr, [] {});
        test::brute_force_lists<D>(Xr, n, 2.1, offsets, indices);
        for (std::size_t p = 0; p < indices.size(); ++p) {
            w.push_back(-0.5 + 0.3 * u(rng));
            wa.push_back(0.4 * u(rng));
        }
        for (std::int64_t i = 0; i < n; ++i) {
            for (int a = 0; a < D; ++a) {
                x[a].push_back(Xr[a][i] * (1.0 + 0.1 * a) + 0.05 * u(rng));
                l[a].push_back(0.3 * u(rng));
                beta[a].push_back(u(rng));
                self[a].push_back(u(rng));
            }
            for (int k = 0; k < D * D; ++k) {
                const double I = k % (D + 1) == 0 ? 1.0 : 0.0;
                L[k].push_back(I + 0.2 * u(rng));
                Ah[k].push_back(0.3 * u(rng));
                Fr[k].push_back(I + 0.1 * u(rng));
                f0[k].push_back(I + 0.1 * u(rng));
                P[k].push_back(u(rng));
            }
            Vr.push_back(1.0 + 0.1 * u(rng));
        }
    }
    PairLists pairs() const { return {offsets.data(), indices.data()}; }
    template <int K>
    static std::array<const double*, K> in(const Fields& v) {
        std::array<const double*, K> r{};
        for (int a = 0; a < K; ++a) r[a] = v[a].data();
        return r;
    }
    reference::StabilizedInputs<D> inputs() const {
        return {in<D>(x), in<D>(Xr), in<D>(l), in<D>(beta), in<D>(self), Vr.data(),
                in<D * D>(L), in<D * D>(Ah), in<D * D>(Fr), eta, hc};
    }
};

template <int D>
void check_gradient() {
    const Problem<D> pb(D == 3 ? 7 : 16, 21);
    namespace sr = stabilized_gradient_record;
    Aligned rec(sr::stride * pb.n);
    sr::pack_reference<D>(pb.template in<D>(pb.Xr), pb.Vr.data(), {0, pb.n}, rec.p);
    sr::pack_positions<D>(pb.template in<D>(pb.x), {0, pb.n}, rec.p);
    sr::pack_increment<D>(pb.template in<D * D>(pb.f0), {0, pb.n}, rec.p);
    Fields F[2];
    MatOut<D> o[2] = {test::zeroed<D * D>(F[0], std::size_t(pb.n)), test::zeroed<D * D>(F[1], std::size_t(pb.n))};
    whole_and_pieces(pb.n, 37, [&](ParticleRange r, int k) {
        stabilized_gradient<D>(pb.pairs(), pb.w.data(), pb.wa.data(), rec.p, pb.template in<D>(pb.l),
                               pb.template in<D * D>(pb.Ah), pb.template in<D * D>(pb.Fr), pb.eta, pb.hc, r, o[k]);
    });
    double worst = 0.0, pass2 = 0.0;
    for (std::int64_t i = 0; i < pb.n; ++i) {
        const auto R = reference::stabilized_gradient<D>(pb.pairs(), pb.w.data(), pb.wa.data(), pb.inputs(),
                                                         pb.template in<D * D>(pb.f0), i);
        const reference::M<D> R0 = reference::get<D>(pb.template in<D * D>(pb.f0), i) * reference::get<D>(pb.template in<D * D>(pb.Fr), i);
        pass2 = std::max(pass2, (R - R0).norm() / R.norm());
        for (int a = 0; a < D * D; ++a) {
            worst = std::max(worst, std::abs(F[0][a][i] - R(a / D, a % D)) / R.norm());
            REQUIRE(F[0][a][i] == F[1][a][i]);
        }
    }
    CHECK(pb.offsets.back() > 10 * pb.n);
    MESSAGE("stabilized F, " << D << "-D: pass 2 changes F by " << pass2 << " (relative), SIMD vs reference " << worst);
    CHECK(pass2 > 0.1);  // the second pass is not a small correction of this data
    CHECK(worst < 1e-13);
}

template <int D>
void check_stress_factor_and_force() {
    const Problem<D> pb(D == 3 ? 7 : 16, 22);
    namespace qr = stabilized_stress_record;
    namespace fr = stabilized_force_record;
    Aligned qrec(qr::stride * pb.n), frec(fr::stride * pb.n), frec2(fr::stride * pb.n);
    qr::pack_reference<D>(pb.template in<D>(pb.Xr), pb.template in<D>(pb.l), {0, pb.n}, qrec.p);
    qr::pack_stress<D>(pb.template in<D * D>(pb.P), {0, pb.n}, qrec.p);
    fr::pack_reference<D>(pb.template in<D>(pb.Xr), {0, pb.n}, frec.p);
    fr::pack_reference<D>(pb.template in<D>(pb.Xr), {0, pb.n}, frec2.p);
    double* recs[2] = {frec.p, frec2.p};
    whole_and_pieces(pb.n, 29, [&](ParticleRange r, int k) {
        stabilized_stress_factor<D>(pb.pairs(), pb.w.data(), qrec.p, pb.template in<D>(pb.beta),
                                    pb.template in<D * D>(pb.L), pb.template in<D * D>(pb.Ah), pb.Vr.data(), pb.eta, r,
                                    recs[k]);
    });
    // Lambda' and Gamma as the records hold them, against the reference.
    Fields Lam2(D * D, std::vector<double>(std::size_t(pb.n)));
    double worst_q = 0.0, worst_g = 0.0;
    for (std::int64_t i = 0; i < pb.n; ++i) {
        for (int k = 0; k < fr::stride; ++k) REQUIRE(frec.p[fr::stride * i + k] == frec2.p[fr::stride * i + k]);
        const auto R = reference::stabilized_stress_factor<D>(pb.pairs(), pb.w.data(), pb.inputs(), pb.template in<D * D>(pb.P), i);
        const auto Pi = reference::get<D>(pb.template in<D * D>(pb.P), i);
        const reference::M<D> G = pb.Vr[i] * Pi * reference::get<D>(pb.template in<D * D>(pb.Ah), i);
        const double* o = frec.p + fr::stride * i;
        for (int a = 0; a < D; ++a)
            for (int c = 0; c < D; ++c) {
                Lam2[D * a + c][i] = R(a, c);
                worst_q = std::max(worst_q, std::abs(o[fr::a_row + 4 * a + c] - R(a, c)) / R.norm());
                worst_g = std::max(worst_g, std::abs(o[fr::gamma_row + 4 * a + c] - G(a, c)) / G.norm());
                CHECK(o[fr::piola_row + 4 * a + c] == Pi(a, c));
            }
    }
    CHECK(worst_q < 1e-13);
    CHECK(worst_g < 1e-13);
    // The second pass, from the records the Q pass wrote.
    Fields f[2];
    VecOut<D> o[2] = {test::zeroed<D>(f[0], std::size_t(pb.n)), test::zeroed<D>(f[1], std::size_t(pb.n))};
    whole_and_pieces(pb.n, 31, [&](ParticleRange r, int k) {
        stabilized_force<D>(pb.pairs(), pb.w.data(), pb.wa.data(), frec.p, pb.template in<D>(pb.beta),
                            pb.template in<D>(pb.self), pb.Vr.data(), pb.eta, pb.hc, r, o[k]);
    });
    double worst = 0.0;
    for (std::int64_t i = 0; i < pb.n; ++i) {
        const auto R = reference::stabilized_force<D>(pb.pairs(), pb.w.data(), pb.wa.data(), pb.inputs(),
                                                      pb.template in<D * D>(pb.P), pb.template in<D * D>(Lam2), i);
        for (int a = 0; a < D; ++a) {
            worst = std::max(worst, std::abs(f[0][a][i] - R[a]) / R.norm());
            REQUIRE(f[0][a][i] == f[1][a][i]);
        }
    }
    CHECK(worst < 1e-13);
}

}  // namespace

TEST_CASE("stabilized F kernel (second pass) matches the scalar reference, 2-D and 3-D") {
    check_gradient<2>();
    check_gradient<3>();
}

TEST_CASE("stabilized Q pass and force kernels match the scalar reference, 2-D and 3-D") {
    check_stress_factor_and_force<2>();
    check_stress_factor_and_force<3>();
}

TEST_CASE("the stress kernel writes P into the Q-pass records when asked") {
    const NearlyIncompressibleNeoHookean law{1.0e6, 2.0e7};
    const Problem<3> pb(4, 23);
    namespace qr = stabilized_stress_record;
    Aligned rec(qr::stride * pb.n), rec2(qr::stride * pb.n);
    qr::pack_reference<3>(pb.in<3>(pb.Xr), pb.in<3>(pb.l), {0, pb.n}, rec.p);
    qr::pack_reference<3>(pb.in<3>(pb.Xr), pb.in<3>(pb.l), {0, pb.n}, rec2.p);
    Fields Lam, P;
    const ReferenceState<3> ref{pb.in<9>(pb.Fr), pb.Vr.data(), pb.Vr.data()};
    const std::size_t n = std::size_t(pb.n);
    CHECK(stress<3>(law, pb.in<9>(pb.f0), pb.in<9>(pb.L), ref, {0, pb.n}, test::zeroed<9>(Lam, n), test::zeroed<9>(P, n),
                    rec.p, StressRecord::Piola) == -1);
    qr::pack_stress<3>(pb.in<9>(P), {0, pb.n}, rec2.p);
    for (std::int64_t k = 0; k < qr::stride * pb.n; ++k) REQUIRE(rec.p[k] == rec2.p[k]);
    CHECK(P[0][0] != 0.0);
}
