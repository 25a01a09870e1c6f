// The two kernels that measure the current positions against the reference lattice's affine map,
// each against its scalar twin (kernels/reference/), on jittered lattices in 2-D and 3-D from
// plain arrays, with their results independent of the ranges: the mode indicator
// (mode_indicator.hpp; the twin brute force, without the lists), zero under an affine motion with
// its own F and clearly non-zero under a zig-zag; and the filtered reference's filter
// (reference_filter.hpp; the twin the weighted least-squares affine fit, brute force), which keeps
// affine motion exactly and damps a zig-zag.
#include "ulsph/kernels/mode_indicator.hpp"
#include "ulsph/kernels/mode_indicator_reference.hpp"
#include "ulsph/kernels/reference_filter.hpp"
#include "ulsph/kernels/reference_filter_reference.hpp"

#include "pair_problem.hpp"

#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <vector>

using namespace ulsph::kernels;
using namespace ulsph::kernels::test;

namespace {

/// A jittered lattice with its lists within 2h, and its smoothing kernel.
template <int D>
struct KernelLattice {
    KernelLattice(unsigned seed, KernelKind kind) : lat(D == 3 ? 8 : 20, seed), kernel(kind, lat.h) {}
    Lattice<D> lat;
    Kernel<D> kernel;
};

template <int D>
void check_mode_indicator(const KernelLattice<D>& setup) {
    CAPTURE(D);
    const auto& [lat, kernel] = setup;
    const std::size_t n = std::size_t(lat.n);
    // An affine map x = A X + c, each particle's F = A; then the same with a zig-zag along axis 0.
    const Motion<D> motion(62);
    const Fields x = motion.affine(lat.X);
    Fields zig = x, F(D * D, std::vector<double>(n));
    for (std::size_t i = 0; i < n; ++i) {
        zig[0][i] += Motion<D>::zig(lat.X, i, lat.dx, 0.1 * lat.dx);
        for (int k = 0; k < D * D; ++k) F[k][i] = motion.A[k / D][k % D];
    }
    auto in_v = [](const Fields& f) { return Problem<D>::template in<D>(f); };
    const auto Fs = Problem<D>::template in<D * D>(F);
    std::vector<double> affine(n), e[2] = {std::vector<double>(n), std::vector<double>(n)};
    mode_indicator<D>(kernel, lat.pairs(), in_v(x), lat.positions(), Fs, {0, lat.n}, affine.data());
    whole_and_pieces(lat.n, 37, [&](ParticleRange r, int k) {
        mode_indicator<D>(kernel, lat.pairs(), in_v(zig), lat.positions(), Fs, r, e[k].data());
    });
    CHECK(e[0] == e[1]);
    double worst = 0.0, smallest = 1e300, largest_affine = 0.0;
    for (std::int64_t i = 0; i < lat.n; ++i) {
        const double ref = reference::mode_indicator<D>(kernel, lat.n, in_v(zig), lat.positions(), Fs, i);
        worst = std::max(worst, std::abs(e[0][std::size_t(i)] - ref) / ref);
        smallest = std::min(smallest, e[0][std::size_t(i)]);
        largest_affine = std::max(largest_affine, affine[std::size_t(i)]);
    }
    MESSAGE(D << "-D mode indicator: kernel vs twin " << worst << ", affine motion at most " << largest_affine
              << ", the zig-zag at least " << smallest);
    CHECK(worst < 1e-13);
    CHECK(largest_affine < 1e-12);
    CHECK(smallest > 1e-3);
}


template <int D>
void check_filter(const KernelLattice<D>& setup) {
    CAPTURE(D);
    const auto& [lat, kernel] = setup;
    const std::size_t n = std::size_t(lat.n);
    // x = A x^r + c, then the same with a smooth bend and a zig-zag of 0.1 dx along axis 0.
    const Fields affine = Motion<D>(72).affine(lat.X);
    Fields moved = affine;
    for (std::size_t i = 0; i < n; ++i) {
        for (int a = 0; a < D; ++a) moved[a][i] += 0.5 * lat.X[0][i] * lat.X[D - 1][i];
        moved[0][i] += Motion<D>::zig(lat.X, i, lat.dx, 0.1 * lat.dx);
    }
    auto in_v = [](const Fields& f) { return Problem<D>::template in<D>(f); };
    Fields kept, out[2];
    reference_filter<D>(kernel, lat.pairs(), in_v(affine), lat.positions(), lat.V.data(), {0, lat.n},
                        zeroed<D>(kept, n));
    VecOut<D> o[2] = {zeroed<D>(out[0], n), zeroed<D>(out[1], n)};
    whole_and_pieces(lat.n, 41, [&](ParticleRange r, int k) {
        reference_filter<D>(kernel, lat.pairs(), in_v(moved), lat.positions(), lat.V.data(), r, o[k]);
    });
    CHECK(out[0] == out[1]);
    double worst = 0.0, affine_error = 0.0, zig_before = 0.0, zig_after = 0.0;
    for (std::int64_t i = 0; i < lat.n; ++i) {
        const auto ref = reference::reference_filter<D>(kernel, lat.n, in_v(moved), lat.positions(), lat.V.data(), i);
        for (int a = 0; a < D; ++a) {
            // Differences as a fraction of the spacing: the positions themselves are of order 1.
            worst = std::max(worst, std::abs(out[0][a][std::size_t(i)] - ref[a]) / lat.dx);
            affine_error = std::max(affine_error, std::abs(kept[a][std::size_t(i)] - affine[a][std::size_t(i)]) / lat.dx);
        }
        // The zig-zag at interior particles: its amplitude before and after the filter.
        bool interior = true;
        for (int a = 0; a < D; ++a) interior = interior && lat.X[a][i] > 0.3 + 3 * lat.dx && lat.X[a][i] < 0.3 + (D == 3 ? 5 : 17) * lat.dx;
        if (!interior) continue;
        const double smooth = affine[0][std::size_t(i)] + 0.5 * lat.X[0][i] * lat.X[D - 1][i];
        zig_before = std::max(zig_before, std::abs(moved[0][std::size_t(i)] - smooth) / lat.dx);
        zig_after = std::max(zig_after, std::abs(out[0][0][std::size_t(i)] - smooth) / lat.dx);
    }
    MESSAGE(D << "-D reference filter: kernel vs twin " << worst << " dx, affine motion kept to " << affine_error
              << " dx, zig-zag " << zig_before << " dx before, " << zig_after << " dx after (interior)");
    CHECK(worst < 1e-12);
    CHECK(affine_error < 1e-12);
    CHECK(zig_after < 0.5 * zig_before);
}

}  // namespace

TEST_CASE("mode indicator kernel matches its brute-force twin: zero on affine motion, non-zero on a zig-zag, 2-D and 3-D") {
    check_mode_indicator<2>({61, KernelKind::CubicSpline});
    check_mode_indicator<3>({61, KernelKind::WendlandC2});
}

TEST_CASE("reference filter kernel matches the weighted least-squares twin, keeps affine motion, damps a zig-zag, 2-D and 3-D") {
    check_filter<2>({71, KernelKind::CubicSpline});
    check_filter<3>({71, KernelKind::WendlandC2});
}
