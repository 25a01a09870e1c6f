// The pair kernels of kernels/ (total_lagrangian.hpp) against their scalar references
// (kernels/reference/), on random inputs from plain arrays, in 2-D and 3-D: deformation gradient,
// stress with its failure check, internal force; and their results independent of the ranges.
#include "ulsph/kernels/total_lagrangian.hpp"
#include "ulsph/kernels/total_lagrangian_reference.hpp"
#include "pair_problem.hpp"

#include <doctest/doctest.h>

#include <Eigen/QR>
#include <cmath>
#include <cstdlib>
#include <limits>
#include <memory>
#include <random>
#include <string>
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

/// Deformation gradients of one kind: near the identity (moderate: entries +-0.3, small: +-1e-4),
/// or a rotation times principal stretches times a rotation (large: stretches log-uniform in
/// [0.2, 5], J from 1e-2 to 1e2; near-singular: one stretch of 5e-3 .. 5e-2, a condition number
/// of F up to 1000; singular: one of 1e-5 .. 1e-4, up to 5e5).
enum class Strain { Moderate, Small, Large, NearSingular, Singular };
constexpr const char* strain_names[] = {"moderate", "small", "large", "near-singular", "singular"};

template <int D>
reference::M<D> random_rotation(std::mt19937& rng) {
    std::normal_distribution<double> g;
    reference::M<D> A;
    for (int a = 0; a < D; ++a)
        for (int c = 0; c < D; ++c) A(a, c) = g(rng);
    reference::M<D> Q = A.householderQr().householderQ();
    if (Q.determinant() < 0) Q.col(0) = -Q.col(0);
    return Q;
}

template <int D>
reference::M<D> random_gradient(Strain kind, std::mt19937& rng) {
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    if (kind == Strain::Moderate || kind == Strain::Small) {
        const double size = kind == Strain::Moderate ? 0.3 : 1e-4;
        reference::M<D> F = reference::M<D>::Identity();
        for (int a = 0; a < D; ++a)
            for (int c = 0; c < D; ++c) F(a, c) += size * u(rng);
        return F;
    }
    reference::M<D> S = reference::M<D>::Zero();
    for (int a = 0; a < D; ++a) S(a, a) = std::exp(std::log(5.0) * u(rng));
    if (kind == Strain::NearSingular) S(0, 0) = 5.0 * std::pow(10.0, -2.5 + 0.5 * u(rng));
    if (kind == Strain::Singular) S(0, 0) = std::pow(10.0, -4.5 + 0.5 * u(rng));
    return random_rotation<D>(rng) * S * random_rotation<D>(rng);
}

/// The stress in long double from the laws' formulas (material.hpp): the error both forms make.
template <int D> using MatLD = Eigen::Matrix<long double, D, D>;
template <int D>
MatLD<D> piola_long(const NearlyIncompressibleNeoHookean& law, const MatLD<D>& F) {
    const long double J = F.determinant(), trC = F.squaredNorm() + (D == 2 ? 1 : 0);
    const MatLD<D> FinvT = F.inverse().transpose();
    return law.mu * std::pow(J, -2.0L / 3.0L) * (F - trC / 3 * FinvT) + law.kappa * J * (J - 1) * FinvT;
}
template <int D>
MatLD<D> piola_long(const CompressibleNeoHookean& law, const MatLD<D>& F) {
    const MatLD<D> FinvT = F.inverse().transpose();
    return law.mu * (F - FinvT) + law.lambda * std::log(F.determinant()) * FinvT;
}

struct StressDifferences {
    double twin = 0.0;       ///< SIMD against the twin, relative to |Lambda| and |P| of the twin
    double twin_terms = 0.0; ///< the same relative to mu |F| (|L|), the size of the stress's terms
    double simd_exact = 0.0; ///< SIMD against long double, relative to |Lambda| and |P|
    double twin_exact = 0.0; ///< the twin against long double
};

/// The SIMD stress against its scalar twin reference::stress (Lambda, P, the records) and both
/// against long double, over random F of one kind (and random F^r when `updated`); bitwise the
/// same for any split into ranges and for aligned or unaligned outputs.
template <int D, class Law>
StressDifferences stress_against_twin(const Law& law, Strain kind, bool updated, unsigned seed) {
    constexpr int K = D * D;
    const std::int64_t n = 203;
    std::mt19937 rng(seed);
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    std::vector<std::vector<double>> F(K), L(K), Fr(K);
    std::vector<double> V0, Vr;
    for (std::int64_t i = 0; i < n; ++i) {
        const auto Fi = random_gradient<D>(kind, rng);
        const auto Fri = random_gradient<D>(Strain::Moderate, rng);
        for (int k = 0; k < K; ++k) {
            F[k].push_back(Fi(k / D, k % D));
            L[k].push_back((k % (D + 1) == 0 ? 1.0 : 0.0) + 0.2 * u(rng));
            Fr[k].push_back(Fri(k / D, k % D));
        }
        V0.push_back(1.0 + 0.1 * u(rng));
        Vr.push_back(V0.back() * Fri.determinant());
    }
    ReferenceState<D> ref;
    if (updated) ref = {Problem<D>::template in<K>(Fr), V0.data(), Vr.data()};
    const auto FI = Problem<D>::template in<K>(F);
    const auto LI = Problem<D>::template in<K>(L);
    std::vector<std::vector<double>> Lam(K), P(K), Lam2(K), P2(K), LamR(K), PR(K);
    Aligned rec(force_record::stride * n), rec2(force_record::stride * n), recR(force_record::stride * n);
    const auto what = updated ? StressRecord::Piola : StressRecord::Lambda;
    REQUIRE(stress<D>(law, FI, LI, ref, {0, n}, out<D>(Lam, n), out<D>(P, n), rec.p, what) == -1);
    REQUIRE(reference::stress<D>(law, FI, LI, ref, {0, n}, out<D>(LamR, n), out<D>(PR, n), recR.p, what) == -1);
    // Into 64-byte aligned outputs (the kernel then writes whole blocks with non-temporal stores):
    // the same bits.
    std::vector<std::unique_ptr<Aligned>> LamA, PA;
    MatOut<D> LoA{}, PoA{};
    for (int k = 0; k < K; ++k) {
        LamA.push_back(std::make_unique<Aligned>(n)), PA.push_back(std::make_unique<Aligned>(n));
        LoA[k] = LamA.back()->p, PoA[k] = PA.back()->p;
    }
    REQUIRE(stress<D>(law, FI, LI, ref, {0, n}, LoA, PoA, nullptr, what) == -1);
    for (int k = 0; k < K; ++k)
        for (std::int64_t i = 0; i < n; ++i) REQUIRE((LoA[k][i] == Lam[k][i] && PoA[k][i] == P[k][i]));
    // Ranges of 1 to 19 particles from any offset: every lane position, every cut.
    const auto Lo2 = out<D>(Lam2, n), Po2 = out<D>(P2, n);
    for (std::int64_t b = 0; b < n;) {
        const std::int64_t e = std::min(n, b + 1 + std::int64_t(rng() % 19));
        REQUIRE(stress<D>(law, FI, LI, ref, {b, e}, Lo2, Po2, rec2.p, what) == -1);
        b = e;
    }
    StressDifferences d;
    auto worst = [](double& w, double v) { w = std::max(w, v); };
    for (std::int64_t i = 0; i < n; ++i) {
        const auto Fi = reference::get<D>(FI, i), Li = reference::get<D>(LI, i);
        // Exact P (P^r) and Lambda in long double.
        MatLD<D> Pe = piola_long<D>(law, Fi.template cast<long double>());
        if (updated)
            Pe = (Pe * reference::get<D>(ref.Fr, i).template cast<long double>().transpose() *
                  ((long double)V0[std::size_t(i)] / Vr[std::size_t(i)])).eval();
        const MatLD<D> Le = Pe * Li.template cast<long double>();
        const double nP = double(Pe.norm()), nL = double(Le.norm());
        const double terms = law.mu * Fi.norm() * (updated ? 2.0 : 1.0);
        for (int k = 0; k < K; ++k) {
            REQUIRE(Lam[k][i] == Lam2[k][i]);
            REQUIRE(P[k][i] == P2[k][i]);
            const double le = double(Le(k / D, k % D)), pe = double(Pe(k / D, k % D));
            worst(d.twin, std::abs(Lam[k][i] - LamR[k][i]) / nL);
            worst(d.twin, std::abs(P[k][i] - PR[k][i]) / nP);
            worst(d.twin_terms, std::abs(Lam[k][i] - LamR[k][i]) / (terms * Li.norm()));
            worst(d.twin_terms, std::abs(P[k][i] - PR[k][i]) / terms);
            worst(d.simd_exact, std::abs(Lam[k][i] - le) / nL);
            worst(d.simd_exact, std::abs(P[k][i] - pe) / nP);
            worst(d.twin_exact, std::abs(LamR[k][i] - le) / nL);
            worst(d.twin_exact, std::abs(PR[k][i] - pe) / nP);
        }
        for (int k = 0; k < force_record::stride; ++k) {
            const double got = rec.p[force_record::stride * i + k];
            REQUIRE(got == rec2.p[force_record::stride * i + k]);
            const int a = k / 4, c = k % 4;
            CHECK(got == (a < D && c < D ? (updated ? P : Lam)[D * a + c][i] : 0.0));
        }
    }
    return d;
}

template <int D, class Law>
void check_stress_against_twin(const Law& law, const std::string& name) {
    for (int kind = 0; kind < 5; ++kind)
        for (bool updated : {false, true}) {
            const auto d = stress_against_twin<D>(law, Strain(kind), updated, 100u * kind + 10u * updated + D);
            const std::string what = std::to_string(D) + "-D " + name + ", " + strain_names[kind] + " strains, " +
                                     (updated ? "updated" : "total");
            INFO(what);
            MESSAGE(what, ": against the twin ", d.twin, " (", d.twin_terms, " of the terms), against long double ",
                    d.simd_exact, " (the twin ", d.twin_exact, ")");
            if (Strain(kind) == Strain::Small) {
                // P is a small difference of terms of size mu |F|: both forms round those terms.
                CHECK(d.twin_terms < 1e-13);
            } else if (Strain(kind) == Strain::Singular) {
                // det F cancels to 1e-5 of its terms: both forms carry that rounding (eps times the
                // condition number); the SIMD form is no less accurate than the twin.
                CHECK(d.simd_exact < 3.0 * d.twin_exact + 1e-14);
            } else {
                CHECK(d.twin < 1e-13);
            }
        }
}
/// A J <= 0 particle inside a batch, not at its first lane, and a non-finite F later in the same
/// batch: the first is reported, both are zero, their neighbours in the batch are not.
template <int D, class Law>
void check_failure_inside_batch(const Law& law) {
    constexpr int K = D * D;
    const std::int64_t n = 40;
    std::mt19937 rng(3);
    std::vector<std::vector<double>> F(K), L(K);
    for (std::int64_t i = 0; i < n; ++i) {
        const auto Fi = random_gradient<D>(Strain::Moderate, rng);
        for (int k = 0; k < K; ++k) {
            F[k].push_back(Fi(k / D, k % D));
            L[k].push_back(k % (D + 1) == 0 ? 1.0 : 0.0);
        }
    }
    for (int c = 0; c < D; ++c) F[c][11] = -F[c][11];         // J < 0
    F[K - 1][13] = std::numeric_limits<double>::infinity();   // not finite
    for (int k = 0; k < K; ++k) F[k][29] = 0.0;              // J = 0
    const auto FI = Problem<D>::template in<K>(F);
    const auto LI = Problem<D>::template in<K>(L);
    std::vector<std::vector<double>> Lam(K), P(K);
    Aligned rec(force_record::stride * n);
    const auto Lo = out<D>(Lam, n), Po = out<D>(P, n);
    CHECK(stress<D>(law, FI, LI, {}, {0, n}, Lo, Po, rec.p) == 11);
    CHECK(stress<D>(law, FI, LI, {}, {12, n}, Lo, Po, rec.p) == 13);
    CHECK(stress<D>(law, FI, LI, {}, {14, n}, Lo, Po, rec.p) == 29);
    CHECK(stress<D>(law, FI, LI, {}, {9, 11}, Lo, Po, rec.p) == -1);
    CHECK(stress<D>(law, FI, LI, {}, {0, n}, Lo, Po, rec.p) == 11);
    for (std::int64_t i = 0; i < n; ++i) {
        const bool bad = i == 11 || i == 13 || i == 29;
        if (bad)
            for (int k = 0; k < K; ++k) CHECK((Lam[k][i] == 0.0 && P[k][i] == 0.0));
        else
            CHECK((Lam[0][i] != 0.0 && std::isfinite(Lam[0][i])));
        for (int a = 0; a < D; ++a)
            for (int c = 0; c < D; ++c) {
                const double v = rec.p[force_record::stride * i + 4 * a + c];
                CHECK(v == Lam[D * a + c][i]);
            }
    }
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

TEST_CASE("SIMD stress matches its scalar twin to 1e-13 over random F, both laws, 2-D and 3-D, total and updated") {
    const NearlyIncompressibleNeoHookean nh{1.0e6, 2.0e7};
    const CompressibleNeoHookean cnh{1.0e6, 3.0e6};
    check_stress_against_twin<2>(nh, "nearly incompressible");
    check_stress_against_twin<3>(nh, "nearly incompressible");
    check_stress_against_twin<2>(cnh, "compressible");
    check_stress_against_twin<3>(cnh, "compressible");
}

TEST_CASE("SIMD stress reports the first J <= 0 or non-finite particle inside a batch and zeroes it") {
    check_failure_inside_batch<2>(NearlyIncompressibleNeoHookean{1.0e6, 2.0e7});
    check_failure_inside_batch<3>(NearlyIncompressibleNeoHookean{1.0e6, 2.0e7});
    check_failure_inside_batch<3>(CompressibleNeoHookean{1.0e6, 3.0e6});
}
