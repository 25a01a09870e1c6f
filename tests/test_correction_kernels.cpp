// The kernel and Hessian correction kernel of kernels/correction.hpp against its scalar reference
// (kernels/reference/), from plain arrays on jittered lattices in 2-D and 3-D, with both smoothing
// kernels, with and without the Hessian; and its results independent of the ranges.
#include "ulsph/kernels/correction.hpp"
#include "ulsph/kernels/correction_reference.hpp"

#include "pair_problem.hpp"

#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

using namespace ulsph::kernels;
using namespace ulsph::kernels::test;

namespace {

/// Every output array of one correction call.
template <int D>
struct Result {
    std::vector<std::vector<double>> particle;  // L (D*D), beta (D), Ah (D*D), Lh (D), self (D), condition
    std::vector<double> w, wa;
    CorrectionOutputs<D> out;

    Result(std::int64_t n, std::int64_t pairs)
        : particle(2 * D * D + 3 * D + 1, std::vector<double>(static_cast<std::size_t>(n), -7.0)),
          w(static_cast<std::size_t>(pairs), -7.0), wa(static_cast<std::size_t>(pairs), -7.0) {
        std::size_t k = 0;
        for (int a = 0; a < D * D; ++a) out.L[a] = particle[k++].data();
        for (int a = 0; a < D; ++a) out.beta[a] = particle[k++].data();
        for (int a = 0; a < D * D; ++a) out.Ah[a] = particle[k++].data();
        for (int a = 0; a < D; ++a) out.Lh[a] = particle[k++].data();
        for (int a = 0; a < D; ++a) out.self[a] = particle[k++].data();
        out.condition = particle[k].data();
    }
};

/// Largest difference relative to the largest magnitude of the reference array.
double worst_relative(const std::vector<double>& got, const std::vector<double>& ref) {
    double scale = 0.0, worst = 0.0;
    for (double v : ref) scale = std::max(scale, std::abs(v));
    for (std::size_t k = 0; k < ref.size(); ++k) worst = std::max(worst, std::abs(got[k] - ref[k]));
    return scale > 0.0 ? worst / scale : worst;
}

template <int D>
void check_correction(KernelKind kind, bool hessian) {
    CAPTURE(D);
    CAPTURE(hessian);
    const Lattice<D> lat(D == 3 ? 9 : 24, 21);
    const std::int64_t pairs = lat.offsets.back();
    const Kernel<D> kernel(kind, lat.h);
    const CorrectionOptions o{hessian, 0.5 * lat.dx, 1e-8};

    Result<D> simd(lat.n, pairs), split(lat.n, pairs), ref(lat.n, pairs);
    kernel_correction<D>(kernel, lat.pairs(), lat.positions(), lat.V.data(), o, {0, lat.n}, simd.w.data(),
                         simd.wa.data(), simd.out);
    for (std::int64_t b = 0; b < lat.n; b += 37)
        kernel_correction<D>(kernel, lat.pairs(), lat.positions(), lat.V.data(), o, {b, std::min(lat.n, b + 37)},
                             split.w.data(), split.wa.data(), split.out);
    reference::kernel_correction<D>(kernel, lat.pairs(), lat.positions(), lat.V.data(), o, {0, lat.n}, ref.w.data(),
                                    ref.wa.data(), ref.out);
    // The same bits whatever the ranges.
    CHECK(simd.particle == split.particle);
    CHECK(simd.w == split.w);
    CHECK(simd.wa == split.wa);
    // Every particle accepted (a well-spread lattice), and the outputs equal the reference's.
    for (double c : simd.particle.back()) REQUIRE(c > 1e-3);
    double worst = std::max(worst_relative(simd.w, ref.w), hessian ? worst_relative(simd.wa, ref.wa) : 0.0);
    const std::size_t used = hessian ? simd.particle.size() : static_cast<std::size_t>(D * D + D);
    for (std::size_t k = 0; k < used; ++k) worst = std::max(worst, worst_relative(simd.particle[k], ref.particle[k]));
    worst = std::max(worst, worst_relative(simd.particle.back(), ref.particle.back()));
    MESSAGE("largest relative SIMD - reference difference " << worst);
    CHECK(worst < 1e-13);
    CHECK(pairs > 10 * lat.n);
    // L is the inverse of the moment matrix: L M = I, with M = -sum w dX dX rebuilt here.
    double worst_inverse = 0.0;
    for (std::int64_t i = 0; i < lat.n; ++i) {
        double M[D][D] = {};
        for (std::int64_t p = lat.offsets[i]; p < lat.offsets[i + 1]; ++p)
            for (int a = 0; a < D; ++a)
                for (int c = 0; c < D; ++c)
                    M[a][c] -= simd.w[p] * (lat.X[a][i] - lat.X[a][lat.indices[p]]) * (lat.X[c][i] - lat.X[c][lat.indices[p]]);
        for (int a = 0; a < D; ++a)
            for (int c = 0; c < D; ++c) {
                double LM = 0.0;
                for (int k = 0; k < D; ++k) LM += simd.out.L[D * a + k][i] * M[k][c];
                worst_inverse = std::max(worst_inverse, std::abs(LM - (a == c ? 1.0 : 0.0)));
            }
    }
    CHECK(worst_inverse < 1e-10);
}

}  // namespace

TEST_CASE("kernel correction kernel matches the scalar reference, 2-D and 3-D, both smoothing kernels") {
    check_correction<2>(KernelKind::CubicSpline, false);
    check_correction<3>(KernelKind::WendlandC2, false);
}

TEST_CASE("kernel and Hessian correction kernel matches the scalar reference, 2-D and 3-D, both smoothing kernels") {
    check_correction<2>(KernelKind::WendlandC2, true);
    check_correction<3>(KernelKind::CubicSpline, true);
    check_correction<3>(KernelKind::WendlandC2, true);
}
