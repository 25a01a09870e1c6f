// The pair kernels of kernels/ (total_lagrangian.hpp) against their scalar references
// (kernels/reference/), on random inputs from plain arrays, in 2-D and 3-D: deformation gradient,
// stress with its failure check, internal force; and their results independent of the ranges.
#include "ulsph/kernels/total_lagrangian.hpp"
#include "ulsph/kernels/total_lagrangian_reference.hpp"

#include <doctest/doctest.h>

#include <cmath>
#include <cstdlib>
#include <limits>
#include <memory>
#include <random>
#include <vector>

using namespace ulsph::kernels;

namespace {

/// A 64-byte aligned, zeroed array of doubles.
struct Aligned {
    explicit Aligned(std::size_t n)
        : p(static_cast<double*>(std::aligned_alloc(64, (n * sizeof(double) + 63) / 64 * 64))) {
        for (std::size_t k = 0; k < n; ++k) p[k] = 0.0;
    }
    ~Aligned() { std::free(p); }
    Aligned(const Aligned&) = delete;
    Aligned& operator=(const Aligned&) = delete;
    double* p;
};

/// Random particles on a jittered lattice with brute-force neighbour lists (r < 2.1 spacing,
/// self excluded), random pair weights and random particle fields.
template <int D>
struct Problem {
    std::int64_t n = 0;
    std::vector<std::int64_t> offsets{0};
    std::vector<std::uint32_t> indices;
    std::vector<double> w;
    std::vector<std::vector<double>> x{D}, X{D}, beta{D}, L{D * D}, Fr{D * D}, Lambda{D * D};
    std::vector<double> V, V0, Vr;

    explicit Problem(int side, unsigned seed) {
        std::mt19937 rng(seed);
        std::uniform_real_distribution<double> u(-1.0, 1.0);
        n = 1;
        for (int a = 0; a < D; ++a) n *= side;
        for (std::int64_t i = 0; i < n; ++i) {
            std::int64_t k = i;
            for (int a = 0; a < D; ++a) {
                X[a].push_back(0.37 + static_cast<double>(k % side) + 0.2 * u(rng));
                k /= side;
            }
        }
        for (std::int64_t i = 0; i < n; ++i) {
            for (std::int64_t j = 0; j < n; ++j) {
                double r2 = 0.0;
                for (int a = 0; a < D; ++a) r2 += (X[a][i] - X[a][j]) * (X[a][i] - X[a][j]);
                if (j != i && r2 < 2.1 * 2.1) {
                    indices.push_back(static_cast<std::uint32_t>(j));
                    w.push_back(-0.5 + 0.3 * u(rng));
                }
            }
            offsets.push_back(static_cast<std::int64_t>(indices.size()));
        }
        for (std::int64_t i = 0; i < n; ++i) {
            for (int a = 0; a < D; ++a) {
                x[a].push_back(X[a][i] * (1.0 + 0.1 * a) + 0.05 * u(rng));
                beta[a].push_back(u(rng));
            }
            for (int a = 0; a < D; ++a)
                for (int c = 0; c < D; ++c) {
                    const double I = a == c ? 1.0 : 0.0;
                    L[D * a + c].push_back(I + 0.2 * u(rng));
                    Fr[D * a + c].push_back(I + 0.1 * u(rng));
                    Lambda[D * a + c].push_back(u(rng));
                }
            V.push_back(1.0 + 0.1 * u(rng));
            V0.push_back(1.0 + 0.1 * u(rng));
            Vr.push_back(1.0 + 0.1 * u(rng));
        }
    }
    PairLists pairs() const { return {offsets.data(), indices.data()}; }
    template <int K>
    static std::array<const double*, K> in(const std::vector<std::vector<double>>& v) {
        std::array<const double*, K> r{};
        for (int a = 0; a < K; ++a) r[a] = v[a].data();
        return r;
    }
};

template <int D>
MatOut<D> out(std::vector<std::vector<double>>& v, std::int64_t n) {
    MatOut<D> r{};
    for (int a = 0; a < D * D; ++a) {
        v[a].assign(static_cast<std::size_t>(n), 0.0);
        r[a] = v[a].data();
    }
    return r;
}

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
