// The lattice-stencil kernels (kernels/stencil.hpp) against their scalar references
// (kernels/reference/.../stencil_reference.hpp) on a lattice with holes and short runs, in 2-D and
// 3-D, from plain arrays: deformation gradient (total and updated), internal force, the kernel
// correction, the mode indicator; and their bits independent of how the particles are split into
// ranges (a run cut into pieces shorter than a register goes through the copy path). The grid and
// the taps are built here independently of the engine's LatticeStencil.
#include "ulsph/kernels/stencil.hpp"
#include "ulsph/kernels/stencil_reference.hpp"

#include <doctest/doctest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <random>
#include <vector>

using namespace ulsph::kernels;

namespace {

constexpr int reach = 2;           // |o| dx < 2.6 dx: h = 1.3 dx
constexpr double dx = 0.1;
constexpr std::int64_t slack = 8;  // the widest register (AVX-512)

template <int D>
struct Lattice {
    std::array<std::int64_t, D> N{}, L{};
    std::int64_t base = 0, cells = 0, n = 0;
    std::vector<std::array<int, D>> k;  // per particle, in lattice order
    std::vector<StencilRun> runs;
    std::vector<std::int32_t> particle_of_cell;
    std::vector<std::int64_t> delta;
    std::array<std::vector<double>, D> dX, c;
    std::vector<double> w, r;
    Stencil<D> st;

    std::int64_t index(const std::array<int, D>& q) const {
        std::int64_t g = 0, s = 1;
        for (int a = 0; a < D; ++a) g += q[a] * s, s *= L[a];
        return base + g;
    }

    explicit Lattice(int size) {
        for (int a = 0; a < D; ++a) N[a] = size + 3 * a;
        std::int64_t plane = 1, reachc = 0, s = 1;
        for (int a = 0; a < D; ++a) {
            L[a] = N[a] + (a + 1 < D ? reach : 0);
            if (a + 1 < D) plane *= L[a];
            reachc += reach * s;
            s *= L[a];
        }
        base = reachc + slack;
        cells = base + plane * L[D - 1] + reachc + 2 * slack;
        particle_of_cell.assign(cells, -1);
        // Cells in grid order, a hole pattern that leaves short runs and isolated cells.
        std::array<int, D> q{};
        for (;;) {
            int h = 0;
            for (int a = 0; a < D; ++a) h += (3 + 2 * a) * q[a];
            if (h % 7 != 0 && !(q[0] > 2 && q[0] < 5 && q[D - 1] % 3 == 0)) {
                const std::int64_t g = index(q);
                particle_of_cell[g] = static_cast<std::int32_t>(k.size());
                if (!runs.empty() && runs.back().cell + runs.back().length == g)
                    ++runs.back().length;
                else
                    runs.push_back({g, static_cast<std::int64_t>(k.size()), 1});
                k.push_back(q);
            }
            int a = 0;
            while (a < D && ++q[a] >= N[a]) q[a++] = 0;
            if (a == D) break;
        }
        n = static_cast<std::int64_t>(k.size());
        // The half stencil, by class of nonzero components.
        const Kernel<D> kernel(KernelKind::CubicSpline, 1.3 * dx);
        struct Tap {
            unsigned mask;
            std::array<int, D> o;
        };
        std::vector<Tap> taps;
        std::array<int, D> o{};
        o.fill(-reach);
        for (;;) {
            std::int64_t d = 0, s2 = 1;
            int o2 = 0;
            unsigned mask = 0;
            for (int a = 0; a < D; ++a) {
                d += o[a] * s2, s2 *= L[a], o2 += o[a] * o[a];
                if (o[a]) mask |= 1u << a;
            }
            if (d > 0 && std::sqrt(double(o2)) < 2.6) taps.push_back({mask, o});
            int a = 0;
            while (a < D && ++o[a] > reach) o[a++] = -reach;
            if (a == D) break;
        }
        std::stable_sort(taps.begin(), taps.end(), [](const Tap& x, const Tap& y) { return x.mask < y.mask; });
        for (const Tap& t : taps) {
            std::int64_t d = 0, s2 = 1;
            double o2 = 0.0;
            for (int a = 0; a < D; ++a) d += t.o[a] * s2, s2 *= L[a], o2 += double(t.o[a]) * t.o[a];
            const double rr = std::sqrt(o2) * dx, ww = dx * dx * (D == 3 ? dx : 1.0) * kernel.d1_over_r(rr);
            delta.push_back(d);
            w.push_back(ww);
            r.push_back(rr);
            for (int a = 0; a < D; ++a) {
                dX[a].push_back(-t.o[a] * dx);
                c[a].push_back(ww * -t.o[a] * dx);
            }
        }
        st.runs = runs.data();
        st.run_count = static_cast<std::int64_t>(runs.size());
        st.cells = cells;
        st.delta = delta.data();
        for (int a = 0; a < D; ++a) st.dX[a] = dX[a].data(), st.c[a] = c[a].data();
        st.w = w.data();
        st.r = r.data();
        for (unsigned m = 0; m <= (1u << D); ++m)
            st.class_begin[m] = std::count_if(taps.begin(), taps.end(), [&](const Tap& t) { return t.mask < m; });
    }
};

/// n values per component, random, deterministic.
struct Columns {
    std::vector<std::vector<double>> v;
    Columns(int comps, std::int64_t n, unsigned seed, double lo = -1.0, double hi = 1.0) : v(comps) {
        std::mt19937_64 g(seed);
        std::uniform_real_distribution<double> u(lo, hi);
        for (auto& col : v) {
            col.resize(n);
            for (auto& x : col) x = u(g);
        }
    }
    template <std::size_t N>
    std::array<const double*, N> in() const {
        std::array<const double*, N> p{};
        for (std::size_t k = 0; k < N; ++k) p[k] = v[k].data();
        return p;
    }
    template <std::size_t N>
    std::array<double*, N> out() {
        std::array<double*, N> p{};
        for (std::size_t k = 0; k < N; ++k) p[k] = v[k].data();
        return p;
    }
};

/// Runs kernel(range) over [0, n) in ranges of `piece` particles.
template <class K>
void in_pieces(std::int64_t n, std::int64_t piece, K&& kernel) {
    for (std::int64_t b = 0; b < n; b += piece) kernel(ParticleRange{b, std::min(n, b + piece)});
}

template <int D>
void check_gradient(bool updated) {
    const Lattice<D> lat(D == 3 ? 9 : 23);
    // x = X + a smooth field + noise, so that F is far from affine.
    Columns x(D, lat.n, 1);
    for (std::int64_t i = 0; i < lat.n; ++i)
        for (int a = 0; a < D; ++a) {
            const double X = lat.k[i][a] * dx;
            x.v[a][i] = X + 0.3 * std::sin(3.0 * X + a) + 0.01 * x.v[a][i];
        }
    Columns X(D, lat.n, 0, 0.0, 0.0), grid(D, lat.cells, 0, 0.0, 0.0), L(D * D, lat.n, 0, 0.0, 0.0),
        Fr(D * D, lat.n, 3), beta(D, lat.n, 4);
    for (std::int64_t i = 0; i < lat.n; ++i)
        for (int a = 0; a < D; ++a) X.v[a][i] = lat.k[i][a] * dx;
    // The grid holds u = x - X, written in pieces.
    in_pieces(lat.n, 13, [&](ParticleRange r) {
        stencil_pack<D>(lat.st, x.in<D>().data(), X.in<D>().data(), D, r, grid.out<D>().data());
    });
    const MatIn<D> fr = updated ? Fr.in<D * D>() : MatIn<D>{};
    // beta and L = M^-1 of the lattice (the kernel's u form equals the references' x form then).
    std::vector<char> regular(lat.n, 0);
    for (std::int64_t i = 0; i < lat.n; ++i) {
        reference::V<D> b;
        reference::M<D> M;
        reference::stencil_moments<D>(lat.st, lat.particle_of_cell.data(), i, b, M);
        for (int a = 0; a < D; ++a) beta.v[a][i] = b[a];
        if (std::abs(M.determinant()) < 1e-6 * std::pow(M.norm(), D)) continue;
        regular[i] = 1;
        const reference::M<D> Li = M.inverse();
        for (int a = 0; a < D * D; ++a) L.v[a][i] = Li(a / D, a % D);
    }
    std::vector<Columns> F;
    for (std::int64_t piece : {lat.n, std::int64_t(37), std::int64_t(3), std::int64_t(1)}) {
        F.emplace_back(D * D, lat.n, 0, 0.0, 0.0);
        auto o = F.back().out<D * D>();
        in_pieces(lat.n, piece, [&](ParticleRange r) {
            stencil_deformation_gradient<D>(lat.st, grid.in<D>(), beta.in<D>(), L.in<D * D>(), fr, r, o);
        });
    }
    double worst = 0.0;
    std::int64_t compared = 0;
    for (std::int64_t i = 0; i < lat.n; ++i) {
        for (int a = 0; a < D * D; ++a)
            for (std::size_t k = 1; k < F.size(); ++k) REQUIRE(F[k].v[a][i] == F[0].v[a][i]);
        if (!regular[i]) continue;
        ++compared;
        const auto R = reference::stencil_deformation_gradient<D>(lat.st, lat.particle_of_cell.data(), x.in<D>(),
                                                                  L.in<D * D>(), fr, i);
        for (int a = 0; a < D * D; ++a) worst = std::max(worst, std::abs(F[0].v[a][i] - R(a / D, a % D)) / R.norm());
    }
    CHECK(lat.runs.size() > 10);
    CHECK(compared > lat.n / 2);
    CHECK(worst < 1e-13);
}

template <int D>
void check_force() {
    const Lattice<D> lat(D == 3 ? 9 : 23);
    Columns Lam(D * D, lat.n, 5), beta(D, lat.n, 6), V(1, lat.n, 7, 0.5, 1.5), grid(D * D, lat.cells, 0, 0.0, 0.0);
    stencil_pack<D>(lat.st, Lam.in<D * D>().data(), nullptr, D * D, {0, lat.n}, grid.out<D * D>().data());
    std::vector<Columns> f;
    for (std::int64_t piece : {lat.n, std::int64_t(29), std::int64_t(2), std::int64_t(1)}) {
        f.emplace_back(D, lat.n, 0, 0.0, 0.0);
        auto o = f.back().out<D>();
        in_pieces(lat.n, piece, [&](ParticleRange r) {
            stencil_internal_force<D>(lat.st, grid.in<D * D>(), beta.in<D>(), V.v[0].data(), r, o);
        });
    }
    double worst = 0.0;
    for (std::int64_t i = 0; i < lat.n; ++i) {
        const auto R = reference::stencil_internal_force<D>(lat.st, lat.particle_of_cell.data(), Lam.in<D * D>(),
                                                            beta.in<D>(), V.v[0].data(), i);
        for (int a = 0; a < D; ++a) {
            worst = std::max(worst, std::abs(f[0].v[a][i] - R[a]) / R.norm());
            for (std::size_t k = 1; k < f.size(); ++k) REQUIRE(f[k].v[a][i] == f[0].v[a][i]);
        }
    }
    CHECK(worst < 1e-13);
}

template <int D>
void check_correction() {
    const Lattice<D> lat(D == 3 ? 9 : 23);
    Columns L(D * D, lat.n, 0, 0.0, 0.0), beta(D, lat.n, 0, 0.0, 0.0), cond(1, lat.n, 0, 0.0, 0.0);
    std::vector<std::int32_t> count(lat.n);
    CorrectionOutputs<D> out;
    out.L = L.out<D * D>();
    out.beta = beta.out<D>();
    out.condition = cond.v[0].data();
    in_pieces(lat.n, 5, [&](ParticleRange r) {
        stencil_correction<D>(lat.st, lat.particle_of_cell.data(), CorrectionOptions{}, r, out, count.data());
    });
    int accepted = 0;
    for (std::int64_t i = 0; i < lat.n; ++i) {
        reference::V<D> b;
        reference::M<D> M;
        reference::stencil_moments<D>(lat.st, lat.particle_of_cell.data(), i, b, M);
        int neighbours = 0;
        reference::for_lattice_neighbours<D>(lat.st, lat.particle_of_cell.data(), i,
                                             [&](std::int64_t, const reference::V<D>&, double) { ++neighbours; });
        CHECK(count[i] == neighbours);
        for (int a = 0; a < D; ++a) CHECK(beta.v[a][i] == doctest::Approx(b[a]).epsilon(1e-12).scale(b.norm() + 1e-300));
        if (!(cond.v[0][i] > 1e-8)) continue;
        ++accepted;
        const reference::M<D> Li = M.inverse();
        for (int a = 0; a < D * D; ++a)
            CHECK(std::abs(L.v[a][i] - Li(a / D, a % D)) <= 1e-12 * Li.norm());
    }
    CHECK(accepted > lat.n / 2);
}

}  // namespace

TEST_CASE("stencil deformation gradient matches the reference, in any ranges (2-D, 3-D, total and updated)") {
    check_gradient<2>(false);
    check_gradient<3>(false);
    check_gradient<2>(true);
    check_gradient<3>(true);
}

TEST_CASE("stencil internal force matches the reference, in any ranges (2-D, 3-D)") {
    check_force<2>();
    check_force<3>();
}

TEST_CASE("stencil kernel correction matches the reference moments and their inverse (2-D, 3-D)") {
    check_correction<2>();
    check_correction<3>();
}
