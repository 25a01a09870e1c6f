// The lattice-stencil kernels (kernels/stencil.hpp, kernels/stabilized_stencil.hpp) against their
// scalar references (kernels/reference/.../stencil_reference.hpp) on a lattice with holes and short
// runs, in 2-D and 3-D, from plain arrays: deformation gradient (total and updated), internal force,
// the kernel correction (and the Hessian's, against the CSR reference on the lattice's lists), the
// stabilized passes, the hourglass force (added in place, its term alone); and their bits
// independent of how the particles are split into ranges (a run cut into pieces shorter than a
// register goes through the copy path). The grid and the taps are built here independently of the
// engine's LatticeStencil.
#include "ulsph/kernels/correction_reference.hpp"
#include "ulsph/kernels/stabilized_stencil.hpp"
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
    std::vector<double> w, r, wa;
    std::vector<std::int64_t> offsets;  // CSR lists of the lattice's neighbours (both halves)
    std::vector<std::uint32_t> indices;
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
            const double rr = std::sqrt(o2) * dx, ww = volume() * kernel.d1_over_r(rr);
            const auto rv = kernel.radial(rr);
            delta.push_back(d);
            w.push_back(ww);
            wa.push_back(volume() * (rv.d2 - rv.d1 / rr) / (rr * rr));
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
        st.wa = wa.data();
        st.volume = volume();
        st.d2_zero = kernel.radial(0.0).d2;
        for (unsigned m = 0; m <= (1u << D); ++m)
            st.class_begin[m] = std::count_if(taps.begin(), taps.end(), [&](const Tap& t) { return t.mask < m; });
        offsets.push_back(0);
        for (std::int64_t i = 0; i < n; ++i) {
            const std::int64_t g = index(k[i]);
            for (int side = 0; side < 2; ++side)
                for (std::int64_t t = 0; t < st.taps(); ++t) {
                    const std::int32_t j = particle_of_cell[g + (side == 0 ? delta[t] : -delta[t])];
                    if (j >= 0) indices.push_back(static_cast<std::uint32_t>(j));
                }
            offsets.push_back(static_cast<std::int64_t>(indices.size()));
        }
    }
    static double volume() { return D == 3 ? dx * dx * dx : dx * dx; }
    static Kernel<D> smoothing() { return Kernel<D>(KernelKind::CubicSpline, 1.3 * dx); }
    PairLists pairs() const { return {offsets.data(), indices.data()}; }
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

/// The corrections of particles of the lattice, with the Hessian's (the stabilized kernels' inputs).
struct Corrections {
    Columns L, beta, Ah, l, self, cond;
    Corrections(int D, std::int64_t n)
        : L(D * D, n, 0, 0.0, 0.0), beta(D, n, 0, 0.0, 0.0), Ah(D * D, n, 0, 0.0, 0.0), l(D, n, 0, 0.0, 0.0),
          self(D, n, 0, 0.0, 0.0), cond(1, n, 0, 0.0, 0.0) {}
    template <int D>
    CorrectionOutputs<D> outputs() {
        CorrectionOutputs<D> o;
        o.L = L.out<D * D>();
        o.beta = beta.out<D>();
        o.Ah = Ah.out<D * D>();
        o.Lh = l.out<D>();
        o.self = self.out<D>();
        o.condition = cond.v[0].data();
        return o;
    }
};

constexpr double hc = 0.1;  // h = h_scale dx (1, ..., 1)
constexpr double eta = 1.5;

/// max over particles of |a - b| over max |b|, of the accepted particles, component by component.
double field_error(const Columns& a, const Columns& b, const std::vector<double>& cond) {
    double diff = 0.0, scale = 0.0;
    for (std::size_t c = 0; c < a.v.size(); ++c)
        for (std::size_t i = 0; i < cond.size(); ++i) {
            if (!(cond[i] > 1e-8)) continue;
            diff = std::max(diff, std::abs(a.v[c][i] - b.v[c][i]));
            scale = std::max(scale, std::abs(b.v[c][i]));
        }
    return diff / scale;
}

template <int D>
void check_hessian_correction() {
    const Lattice<D> lat(D == 3 ? 9 : 23);
    Columns X(D, lat.n, 0, 0.0, 0.0), V(1, lat.n, 0, 0.0, 0.0), w(1, lat.indices.size(), 0, 0.0, 0.0),
        wa(1, lat.indices.size(), 0, 0.0, 0.0);
    for (std::int64_t i = 0; i < lat.n; ++i) {
        for (int a = 0; a < D; ++a) X.v[a][i] = lat.k[i][a] * dx;
        V.v[0][i] = lat.volume();
    }
    const CorrectionOptions o{true, hc, 1e-8};
    Corrections st(D, lat.n), ref(D, lat.n);
    std::vector<std::int32_t> count(lat.n);
    in_pieces(lat.n, 7, [&](ParticleRange r) {
        stencil_correction<D>(lat.st, lat.particle_of_cell.data(), o, r, st.outputs<D>(), count.data());
    });
    reference::kernel_correction<D>(Lattice<D>::smoothing(), lat.pairs(), X.in<D>(), V.v[0].data(), o, {0, lat.n}, w.v[0].data(),
                                    wa.v[0].data(), ref.outputs<D>());
    int accepted = 0;
    for (std::int64_t i = 0; i < lat.n; ++i) {
        CHECK(count[i] == lat.offsets[i + 1] - lat.offsets[i]);
        CHECK((st.cond.v[0][i] > 1e-8) == (ref.cond.v[0][i] > 1e-8));
        accepted += st.cond.v[0][i] > 1e-8;
    }
    CHECK(accepted > lat.n / 2);
    CHECK(field_error(st.L, ref.L, ref.cond.v[0]) < 1e-12);
    CHECK(field_error(st.beta, ref.beta, ref.cond.v[0]) < 1e-12);
    CHECK(field_error(st.Ah, ref.Ah, ref.cond.v[0]) < 1e-12);
    CHECK(field_error(st.l, ref.l, ref.cond.v[0]) < 1e-12);
    CHECK(field_error(st.self, ref.self, ref.cond.v[0]) < 1e-12);
    // The pair weights of the stencil's taps are the CSR ones (a tap and its opposite alike).
    double dw = 0.0, dwa = 0.0, sw = 0.0, swa = 0.0;
    for (std::int64_t i = 0; i < lat.n; ++i) {
        std::int64_t p = lat.offsets[i];
        reference::for_lattice_neighbours<D>(lat.st, lat.particle_of_cell.data(), i,
                                             [&](std::int64_t, const reference::V<D>&, double wt, double wat) {
                                                 dw = std::max(dw, std::abs(wt - w.v[0][p]));
                                                 dwa = std::max(dwa, std::abs(wat - wa.v[0][p]));
                                                 sw = std::max(sw, std::abs(w.v[0][p]));
                                                 swa = std::max(swa, std::abs(wa.v[0][p]));
                                                 ++p;
                                             });
    }
    CHECK(dw < 1e-13 * sw);
    CHECK(dwa < 1e-13 * swa);
}

/// The per-particle inputs of the stabilized references.
template <int D>
reference::StabilizedInputs<D> inputs(const Columns& x, const Corrections& c, const Columns& V) {
    reference::StabilizedInputs<D> in;
    in.x = x.in<D>();
    in.l = c.l.in<D>();
    in.beta = c.beta.in<D>();
    in.self = c.self.in<D>();
    in.Vr = V.v[0].data();
    in.L = c.L.in<D * D>();
    in.Ah = c.Ah.in<D * D>();
    in.eta = eta;
    in.hc = hc;
    return in;
}

template <int D>
void check_stabilized_gradient() {
    const Lattice<D> lat(D == 3 ? 9 : 23);
    Columns x(D, lat.n, 1), X(D, lat.n, 0, 0.0, 0.0), V(1, lat.n, 0, 0.0, 0.0), ug(D, lat.cells, 0, 0.0, 0.0);
    for (std::int64_t i = 0; i < lat.n; ++i) {
        for (int a = 0; a < D; ++a) {
            X.v[a][i] = lat.k[i][a] * dx;
            x.v[a][i] = X.v[a][i] + 0.3 * std::sin(3.0 * X.v[a][i] + a) + 0.01 * x.v[a][i];
        }
        V.v[0][i] = lat.volume();
    }
    Corrections c(D, lat.n);
    stencil_correction<D>(lat.st, lat.particle_of_cell.data(), CorrectionOptions{true, hc, 1e-8}, {0, lat.n},
                          c.outputs<D>(), nullptr);
    stencil_pack<D>(lat.st, x.in<D>().data(), X.in<D>().data(), D, {0, lat.n}, ug.out<D>().data());
    std::vector<Columns> f0, F;
    for (std::int64_t piece : {lat.n, std::int64_t(37), std::int64_t(3), std::int64_t(1)}) {
        f0.emplace_back(D * D, lat.n, 0, 0.0, 0.0);
        F.emplace_back(D * D, lat.n, 0, 0.0, 0.0);
        Columns f0g(D * D, lat.cells, 0, 0.0, 0.0);
        in_pieces(lat.n, piece, [&](ParticleRange r) {
            stabilized_stencil_increment<D>(lat.st, ug.in<D>(), c.beta.in<D>(), c.L.in<D * D>(), c.Ah.in<D * D>(),
                                            c.self.in<D>(), V.v[0].data(), eta, hc, r, f0.back().out<D * D>(),
                                            f0g.out<D * D>(), F.back().out<D * D>());
        });
        in_pieces(lat.n, piece, [&](ParticleRange r) {
            stabilized_stencil_gradient<D>(lat.st, f0g.in<D * D>(), c.beta.in<D>(), c.l.in<D>(), eta, r,
                                           F.back().out<D * D>());
        });
    }
    const auto in = inputs<D>(x, c, V);
    Columns f0r(D * D, lat.n, 0, 0.0, 0.0), Fr(D * D, lat.n, 0, 0.0, 0.0);
    for (std::int64_t i = 0; i < lat.n; ++i) {
        for (int a = 0; a < D * D; ++a)
            for (std::size_t k = 1; k < F.size(); ++k) {
                REQUIRE(F[k].v[a][i] == F[0].v[a][i]);
                REQUIRE(f0[k].v[a][i] == f0[0].v[a][i]);
            }
        const auto R0 = reference::stencil_deformation_gradient<D>(lat.st, lat.particle_of_cell.data(), x.in<D>(),
                                                                   c.L.in<D * D>(), MatIn<D>{}, i);
        // Pass 2 from the kernel's f0 (a particle without a spanning neighbourhood has L = 0, where
        // the kernel's displacement form gives f0 = I and the positions' form 0).
        const auto R = reference::stencil_stabilized_gradient<D>(lat.st, lat.particle_of_cell.data(), in,
                                                                 f0[0].in<D * D>(), i);
        for (int a = 0; a < D * D; ++a) f0r.v[a][i] = R0(a / D, a % D), Fr.v[a][i] = R(a / D, a % D);
    }
    const double e0 = field_error(f0[0], f0r, c.cond.v[0]), e = field_error(F[0], Fr, c.cond.v[0]);
    MESSAGE("stabilized stencil F against the reference (", D, "-D): f0 ", e0, ", F ", e);
    CHECK(e0 < 1e-13);
    CHECK(e < 1e-12);
    // The stabilization is there: F differs from f0 by more than round-off.
    CHECK(field_error(f0[0], F[0], c.cond.v[0]) > 1e-3);
}

template <int D>
void check_stabilized_force() {
    const Lattice<D> lat(D == 3 ? 9 : 23);
    // Random per-particle inputs: the Q pass and the force hold for any.
    Corrections c(D, lat.n);
    c.L = Columns(D * D, lat.n, 11);
    c.beta = Columns(D, lat.n, 12);
    c.Ah = Columns(D * D, lat.n, 13, -10.0, 10.0);
    c.l = Columns(D, lat.n, 14, -0.1, 0.1);
    c.self = Columns(D, lat.n, 15, -10.0, 10.0);
    Columns P(D * D, lat.n, 16, -1e5, 1e5), V(1, lat.n, 0, lat.volume(), lat.volume()), x(D, lat.n, 0, 0.0, 0.0);
    Columns Pg(D * D, lat.cells, 0, 0.0, 0.0), lg(D, lat.cells, 0, 0.0, 0.0);
    stencil_pack<D>(lat.st, P.in<D * D>().data(), nullptr, D * D, {0, lat.n}, Pg.out<D * D>().data());
    stencil_pack<D>(lat.st, c.l.in<D>().data(), nullptr, D, {0, lat.n}, lg.out<D>().data());
    std::vector<Columns> lam, gam, f;
    Columns lamg(D * D, lat.cells, 0, 0.0, 0.0), gamg(D * D, lat.cells, 0, 0.0, 0.0);
    for (std::int64_t piece : {lat.n, std::int64_t(29), std::int64_t(2), std::int64_t(1)}) {
        lam.emplace_back(D * D, lat.n, 0, 0.0, 0.0);
        gam.emplace_back(D * D, lat.n, 0, 0.0, 0.0);
        f.emplace_back(D, lat.n, 0, 0.0, 0.0);
        in_pieces(lat.n, piece, [&](ParticleRange r) {
            stabilized_stencil_stress_factor<D>(lat.st, Pg.in<D * D>(), lg.in<D>(), c.beta.in<D>(), c.L.in<D * D>(),
                                                c.Ah.in<D * D>(), V.v[0].data(), eta, r, lamg.out<D * D>(),
                                                gamg.out<D * D>(), lam.back().out<D * D>(), gam.back().out<D * D>());
        });
        in_pieces(lat.n, piece, [&](ParticleRange r) {
            stabilized_stencil_force<D>(lat.st, lamg.in<D * D>(), gamg.in<D * D>(), Pg.in<D * D>(), c.beta.in<D>(),
                                        c.self.in<D>(), V.v[0].data(), eta, hc, r, f.back().out<D>());
        });
    }
    const auto in = inputs<D>(x, c, V);
    double wl = 0.0, wg = 0.0, wf = 0.0;
    for (std::int64_t i = 0; i < lat.n; ++i) {
        const std::int64_t g = reference::cell_of<D>(lat.st, i);
        for (int a = 0; a < D * D; ++a) {
            REQUIRE(lamg.v[a][g] == lam[0].v[a][i]);
            REQUIRE(gamg.v[a][g] == gam[0].v[a][i]);
            for (std::size_t k = 1; k < lam.size(); ++k) {
                REQUIRE(lam[k].v[a][i] == lam[0].v[a][i]);
                REQUIRE(gam[k].v[a][i] == gam[0].v[a][i]);
            }
        }
        for (int a = 0; a < D; ++a)
            for (std::size_t k = 1; k < f.size(); ++k) REQUIRE(f[k].v[a][i] == f[0].v[a][i]);
        reference::M<D> G;
        const auto Rl = reference::stencil_stabilized_stress_factor<D>(lat.st, lat.particle_of_cell.data(), in,
                                                                      P.in<D * D>(), i, G);
        const auto Rf = reference::stencil_stabilized_force<D>(lat.st, lat.particle_of_cell.data(), in, P.in<D * D>(),
                                                               lam[0].in<D * D>(), gam[0].in<D * D>(), i);
        for (int a = 0; a < D * D; ++a) {
            wl = std::max(wl, std::abs(lam[0].v[a][i] - Rl(a / D, a % D)) / Rl.norm());
            wg = std::max(wg, std::abs(gam[0].v[a][i] - G(a / D, a % D)) / G.norm());
        }
        for (int a = 0; a < D; ++a) wf = std::max(wf, std::abs(f[0].v[a][i] - Rf[a]) / Rf.norm());
    }
    MESSAGE("stabilized stencil Q pass and force against the reference (", D, "-D): Lambda' ", wl, ", Gamma ", wg,
            ", force ", wf);
    CHECK(wl < 1e-13);
    CHECK(wg < 1e-13);
    CHECK(wf < 1e-13);
}

/// The hourglass force on a deformed lattice with holes and F far from the gradient of x: SIMD
/// against the pair formulas, added in place to f, its term alone in hg, the same bits over ranges.
template <int D>
void check_hourglass() {
    const Lattice<D> lat(D == 3 ? 9 : 23);
    const Kernel<D> kernel = Lattice<D>::smoothing();
    const double modulus = 2.5;
    Columns x(D, lat.n, 11), F(D * D, lat.n, 12, -0.2, 0.2), f0(D, lat.n, 13);
    for (std::int64_t i = 0; i < lat.n; ++i) {
        for (int a = 0; a < D; ++a) {
            const double X = lat.k[i][a] * dx;
            x.v[a][i] = X + 0.3 * std::sin(3.0 * X + a) + 0.01 * x.v[a][i];
        }
        for (int a = 0; a < D; ++a) F.v[D * a + a][i] += 1.0;
    }
    Columns grid(D + D * D, lat.cells, 0, 0.0, 0.0), occupied(1, lat.cells, 0, 0.0, 0.0);
    auto g = grid.out<D + D * D>();
    stencil_pack<D>(lat.st, x.in<D>().data(), nullptr, D, {0, lat.n}, g.data());
    stencil_pack<D>(lat.st, F.in<D * D>().data(), nullptr, D * D, {0, lat.n}, g.data() + D);
    stencil_occupancy<D>(lat.st, lat.particle_of_cell.data(), occupied.v[0].data());
    VecIn<D> xg;
    MatIn<D> Fg;
    for (int a = 0; a < D; ++a) xg[a] = g[a];
    for (int k = 0; k < D * D; ++k) Fg[k] = g[D + k];
    std::vector<double> c;
    for (std::int64_t t = 0; t < lat.st.taps(); ++t)
        c.push_back(modulus * lat.st.volume * lat.st.volume * kernel.value(lat.r[t]) / (lat.r[t] * lat.r[t]));
    std::vector<Columns> f, hg;
    for (std::int64_t piece : {lat.n, std::int64_t(29), std::int64_t(2), std::int64_t(1)}) {
        f.push_back(f0);
        hg.emplace_back(D, lat.n, 0, 0.0, 0.0);
        auto fo = f.back().out<D>();
        auto ho = hg.back().out<D>();
        in_pieces(lat.n, piece, [&](ParticleRange r) {
            stencil_hourglass_force<D>(lat.st, occupied.v[0].data(), c.data(), xg, Fg, r, fo, ho);
        });
    }
    // Without hg: the same f.
    Columns fa = f0;
    stencil_hourglass_force<D>(lat.st, occupied.v[0].data(), c.data(), xg, Fg, {0, lat.n}, fa.out<D>(), VecOut<D>{});
    double worst = 0.0, largest = 0.0;
    for (std::int64_t i = 0; i < lat.n; ++i) {
        const auto R = reference::stencil_hourglass_force<D>(lat.st, lat.particle_of_cell.data(), kernel, modulus,
                                                             x.in<D>(), F.in<D * D>(), i);
        largest = std::max(largest, R.norm());
        for (int a = 0; a < D; ++a) {
            worst = std::max(worst, std::abs(hg[0].v[a][i] - R[a]) / R.norm());
            REQUIRE(f[0].v[a][i] == f0.v[a][i] + hg[0].v[a][i]);
            REQUIRE(fa.v[a][i] == f[0].v[a][i]);
            for (std::size_t k = 1; k < f.size(); ++k) {
                REQUIRE(f[k].v[a][i] == f[0].v[a][i]);
                REQUIRE(hg[k].v[a][i] == hg[0].v[a][i]);
            }
        }
    }
    CHECK(largest > 0.0);
    CHECK(worst < 1e-12);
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

TEST_CASE("stencil Hessian correction matches the CSR reference's L, beta, A h, L h and the self term (2-D, 3-D)") {
    check_hessian_correction<2>();
    check_hessian_correction<3>();
}

TEST_CASE("stabilized stencil F (both passes) matches the pair formulas, in any ranges (2-D, 3-D)") {
    check_stabilized_gradient<2>();
    check_stabilized_gradient<3>();
}

TEST_CASE("stabilized stencil Q pass and force match the pair formulas, in any ranges (2-D, 3-D)") {
    check_stabilized_force<2>();
    check_stabilized_force<3>();
}

TEST_CASE("stencil hourglass force matches the pair formulas, added in place, in any ranges (2-D, 3-D)") {
    check_hourglass<2>();
    check_hourglass<3>();
}
