// The pair kernels of kernels/ (total_lagrangian.hpp) against their scalar references
// (kernels/reference/), on random inputs from plain arrays, in 2-D and 3-D: deformation gradient,
// stress with its failure check, internal force; and their results independent of the ranges.
#include "ulsph/kernels/total_lagrangian.hpp"
#include "ulsph/kernels/total_lagrangian_reference.hpp"
#include "pair_problem.hpp"

#include <doctest/doctest.h>

#include <cmath>
#include <cstdlib>
#include <limits>
#include <memory>
#include <random>
#include <vector>

using namespace ulsph::kernels;
using namespace ulsph::kernels::test;

namespace {

template <int D>
void check_deformation_gradient(bool updated) {
    const Problem<D> pb(D == 3 ? 7 : 16, 11);
    Aligned rec(gradient_record::stride * pb.n);
    gradient_record::pack_reference<D>(pb.template in<D>(pb.X), {0, pb.n}, rec.p);
    gradient_record::pack_positions<D>(pb.template in<D>(pb.x), {0, pb.n}, rec.p);
    const MatIn<D> Fr = updated ? pb.template in<D * D>(pb.Fr) : MatIn<D>{};
    std::vector<std::vector<double>> F(D * D), F2(D * D);
    deformation_gradient<D>(pb.pairs(), pb.w.data(), rec.p, pb.template in<D * D>(pb.L), Fr, {0, pb.n},
                            out<D>(F, pb.n));
    // Split into uneven ranges: the same bits.
    const auto o2 = out<D>(F2, pb.n);
    for (std::int64_t b = 0; b < pb.n; b += 37)
        deformation_gradient<D>(pb.pairs(), pb.w.data(), rec.p, pb.template in<D * D>(pb.L), Fr,
                                {b, std::min(pb.n, b + 37)}, o2);
    double worst = 0.0;
    for (std::int64_t i = 0; i < pb.n; ++i) {
        const auto R = reference::deformation_gradient<D>(pb.pairs(), pb.w.data(), pb.template in<D>(pb.x),
                                                          pb.template in<D>(pb.X), pb.template in<D * D>(pb.L), Fr, i);
        for (int a = 0; a < D * D; ++a) {
            worst = std::max(worst, std::abs(F[a][i] - R(a / D, a % D)) / R.norm());
            REQUIRE(F[a][i] == F2[a][i]);
        }
    }
    CHECK(pb.offsets.back() > 10 * pb.n);
    CHECK(worst < 1e-13);
}

template <int D>
void check_internal_force() {
    const Problem<D> pb(D == 3 ? 7 : 16, 12);
    Aligned rec(force_record::stride * pb.n);
    force_record::pack_reference<D>(pb.template in<D>(pb.X), {0, pb.n}, rec.p);
    force_record::pack_stress<D>(pb.template in<D * D>(pb.Lambda), {0, pb.n}, rec.p);
    std::vector<std::vector<double>> f(D), f2(D);
    VecOut<D> o{}, o2{};
    for (int a = 0; a < D; ++a) {
        f[a].assign(pb.n, 0.0);
        f2[a].assign(pb.n, 0.0);
        o[a] = f[a].data();
        o2[a] = f2[a].data();
    }
    internal_force<D>(pb.pairs(), pb.w.data(), rec.p, pb.template in<D>(pb.beta), pb.V.data(), {0, pb.n}, o);
    for (std::int64_t b = 0; b < pb.n; b += 29)
        internal_force<D>(pb.pairs(), pb.w.data(), rec.p, pb.template in<D>(pb.beta), pb.V.data(),
                          {b, std::min(pb.n, b + 29)}, o2);
    double worst = 0.0;
    for (std::int64_t i = 0; i < pb.n; ++i) {
        const auto R = reference::internal_force<D>(pb.pairs(), pb.w.data(), pb.template in<D>(pb.X),
                                                    pb.template in<D * D>(pb.Lambda), pb.template in<D>(pb.beta),
                                                    pb.V.data(), i);
        for (int a = 0; a < D; ++a) {
            worst = std::max(worst, std::abs(f[a][i] - R[a]) / R.norm());
            REQUIRE(f[a][i] == f2[a][i]);
        }
    }
    CHECK(worst < 1e-13);
}

template <int D, class Law>
void check_stress(const Law& law, bool updated) {
    const Problem<D> pb(D == 3 ? 5 : 10, 13);
    // F = I + noise, with particle 7 inverted and particle 3 not finite (3 is the first failure).
    std::vector<std::vector<double>> F(D * D);
    std::mt19937 rng(5);
    std::uniform_real_distribution<double> u(-0.2, 0.2);
    for (int a = 0; a < D * D; ++a)
        for (std::int64_t i = 0; i < pb.n; ++i) F[a].push_back((a % (D + 1) == 0 ? 1.0 : 0.0) + u(rng));
    for (int c = 0; c < D; ++c) F[c][7] = -F[c][7];
    F[D + 1][3] = std::numeric_limits<double>::quiet_NaN();
    ReferenceState<D> ref;
    if (updated) ref = {pb.template in<D * D>(pb.Fr), pb.V0.data(), pb.Vr.data()};
    std::vector<std::vector<double>> Lam(D * D), P(D * D);
    Aligned rec(force_record::stride * pb.n), rec2(force_record::stride * pb.n);
    const auto FI = pb.template in<D * D>(F);
    const auto L = pb.template in<D * D>(pb.L);
    CHECK(stress<D>(law, FI, L, ref, {0, pb.n}, out<D>(Lam, pb.n), out<D>(P, pb.n), rec.p) == 3);
    CHECK(stress<D>(law, FI, L, ref, {4, pb.n}, out<D>(Lam, pb.n), out<D>(P, pb.n), rec.p) == 7);
    CHECK(stress<D>(law, FI, L, ref, {8, pb.n}, out<D>(Lam, pb.n), MatOut<D>{}, nullptr) == -1);
    CHECK(stress<D>(law, FI, L, ref, {0, pb.n}, out<D>(Lam, pb.n), out<D>(P, pb.n), rec.p) == 3);
    force_record::pack_stress<D>(pb.template in<D * D>(Lam), {0, pb.n}, rec2.p);
    double worst = 0.0;
    for (std::int64_t i = 0; i < pb.n; ++i) {
        for (int k = 0; k < force_record::stride; ++k) REQUIRE(rec.p[force_record::stride * i + k] == rec2.p[force_record::stride * i + k]);
        if (i == 3 || i == 7) {
            for (int a = 0; a < D * D; ++a) CHECK((Lam[a][i] == 0.0 && P[a][i] == 0.0));
            continue;
        }
        const auto R = reference::stress_correction<D>(law, reference::get<D>(FI, i), reference::get<D>(L, i), ref, i);
        for (int a = 0; a < D * D; ++a) worst = std::max(worst, std::abs(Lam[a][i] - R(a / D, a % D)) / R.norm());
    }
    CHECK(worst < 1e-13);
}

}  // namespace

TEST_CASE("deformation gradient kernel matches the scalar reference, 2-D and 3-D, total and updated") {
    check_deformation_gradient<2>(false);
    check_deformation_gradient<2>(true);
    check_deformation_gradient<3>(false);
    check_deformation_gradient<3>(true);
}

TEST_CASE("internal force kernel matches the scalar reference, 2-D and 3-D") {
    check_internal_force<2>();
    check_internal_force<3>();
}

TEST_CASE("stress kernel matches the reference, writes the force records and reports the first failure") {
    const NearlyIncompressibleNeoHookean nh{1.0e6, 2.0e7};
    const CompressibleNeoHookean cnh{1.0e6, 3.0e6};
    check_stress<2>(nh, false);
    check_stress<3>(nh, true);
    check_stress<2>(cnh, true);
    check_stress<3>(cnh, false);
}
