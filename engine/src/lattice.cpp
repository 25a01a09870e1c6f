#include "ulsph/lattice.hpp"

#include "ulsph/neighbours.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <sstream>
#include <stdexcept>
#include <xsimd/xsimd.hpp>

namespace ulsph {

namespace {

/// A grid bigger than this many cells per particle (a body with large holes) runs CSR under "auto".
constexpr double auto_max_cells_per_particle = 8.0;

/// The stencil's reach in cells along an axis: the largest |o_a| with |o| dx < R.
int reach_of(double support_radius, double spacing) {
    return static_cast<int>(std::floor(support_radius / spacing * (1.0 - 1e-12)));
}

/// The grid of the stencil kernels (kernels/stencil.hpp): extents L_a = N_a + R of the grid axes,
/// base, and the number of cells.
template <int D>
struct GridShape {
    std::array<std::int64_t, D> L{};
    std::int64_t base = 0, cells = 0;
    GridShape(const LatticeCells<D>& c, int R) {
        std::int64_t plane = 1;
        for (int g = 0; g < D; ++g) {
            L[g] = c.extent[static_cast<std::size_t>(c.axis[g])] + (g + 1 < D ? R : 0);
            plane *= g + 1 < D ? L[g] : 1;
        }
        // R cells before cell 0 along every axis (R (1 + L_0 + L_0 L_1) in 3-D), and one register of slack.
        std::int64_t reach = 0, stride = 1;
        for (int g = 0; g < D; ++g) {
            reach += R * stride;
            stride *= L[g];
        }
        const auto slack = static_cast<std::int64_t>(xsimd::batch<double>::size);
        base = reach + slack;
        cells = base + plane * L[D - 1] + reach + 2 * slack;
    }
    std::int64_t index(const std::array<std::int32_t, D>& k, const std::array<int, D>& axis) const {
        std::int64_t g = 0, stride = 1;
        for (int a = 0; a < D; ++a) {
            g += k[static_cast<std::size_t>(axis[a])] * stride;
            stride *= L[a];
        }
        return base + g;
    }
};

}  // namespace

template <int D>
std::string lattice_cells(VecView<D, const double> X, const double* V, Index n, double spacing, LatticeCells<D>& out) {
    std::ostringstream why;
    if (n == 0) return "no particles";
    for (Index i = 1; i < n; ++i)
        if (V[i] != V[0]) {
            why << "particle " << i << " has the volume " << V[i] << ", particle 0 " << V[0] << " (the stencil needs equal volumes)";
            return why.str();
        }
    out.spacing = spacing;
    out.volume = V[0];
    out.cell.assign(static_cast<std::size_t>(n), {});
    std::array<double, D> lo{}, hi{};
    for (int a = 0; a < D; ++a) {
        lo[a] = *std::min_element(X.c[a], X.c[a] + n);
        hi[a] = *std::max_element(X.c[a], X.c[a] + n);
        const double tol = 4.0 * std::numeric_limits<double>::epsilon() * std::max(std::abs(lo[a]), std::abs(hi[a]));
        const double cells = std::round((hi[a] - lo[a]) / spacing) + 1.0;
        if (cells > 1e9) return "the lattice would have more than 1e9 cells along an axis";
        out.extent[static_cast<std::size_t>(a)] = static_cast<std::int64_t>(cells);
        for (Index i = 0; i < n; ++i) {
            const double k = std::round((X.c[a][i] - lo[a]) / spacing);
            const double off = X.c[a][i] - (lo[a] + k * spacing);
            if (!(std::abs(off) <= tol)) {
                why << "particle " << i << " is " << std::abs(off) / spacing << " dx off the lattice of spacing " << spacing
                    << " along axis " << a;
                return why.str();
            }
            out.cell[static_cast<std::size_t>(i)][static_cast<std::size_t>(a)] = static_cast<std::int32_t>(k);
        }
    }
    // The longest axis slowest (as the cell order, particle_order), the rows along the lowest other axis.
    int longest = D - 1;
    for (int a = 0; a < D; ++a)
        if (hi[a] - lo[a] > hi[longest] - lo[longest]) longest = a;
    int g = 0;
    for (int a = 0; a < D; ++a)
        if (a != longest) out.axis[static_cast<std::size_t>(g++)] = a;
    out.axis[D - 1] = longest;
    return {};
}

template <int D>
std::vector<Index> lattice_order(const LatticeCells<D>& cells) {
    const std::size_t n = cells.cell.size();
    std::vector<Index> order(n);
    std::iota(order.begin(), order.end(), Index(0));
    auto key = [&](Index i) {
        std::array<std::int32_t, D> k{};
        for (int g = 0; g < D; ++g) k[D - 1 - g] = cells.cell[static_cast<std::size_t>(i)][static_cast<std::size_t>(cells.axis[g])];
        return k;  // slowest axis first: lexicographic order is grid order
    };
    std::sort(order.begin(), order.end(), [&](Index a, Index b) { return key(a) < key(b); });
    return order;
}

template <int D>
PairLoops decide_pair_loops(const Settings& s, const std::string& why, const std::array<std::int64_t, D>& extent,
                            const std::array<int, D>& axis, Index n) {
    if (s.pair_loops == PairLoops::Csr) return PairLoops::Csr;
    const bool forced = s.pair_loops == PairLoops::Stencil;
    if (const std::string why = stencil_unavailable(s); !why.empty()) {
        if (forced)
            throw SettingError("discretization.pair_loops",
                               "\"stencil\" runs the total Lagrangian formulation and the stabilized operator without "
                               "reference updates only, and " + why + ": use \"auto\" or \"csr\"");
        return PairLoops::Csr;
    }
    if (!why.empty()) {
        if (forced)
            throw SettingError("discretization.pair_loops",
                               "\"stencil\" needs a body on a lattice of spacing discretization.spacing with equal "
                               "volumes, and this one is not: " + why + " (use \"auto\" or \"csr\")");
        return PairLoops::Csr;
    }
    LatticeCells<D> cells;
    cells.extent = extent;
    cells.axis = axis;
    const GridShape<D> shape(cells, reach_of(s.support_radius(), s.spacing));
    if (!forced && static_cast<double>(shape.cells) > auto_max_cells_per_particle * static_cast<double>(n))
        return PairLoops::Csr;
    return PairLoops::Stencil;
}

template <int D>
PairLoops resolve_pair_loops(const Settings& s, VecView<D, const double> X, const double* V, Index n,
                             LatticeCells<D>& cells) {
    if (s.pair_loops == PairLoops::Csr || !stencil_formulation(s)) return decide_pair_loops<D>(s, "", {}, {}, n);
    const std::string why = lattice_cells<D>(X, V, n, s.spacing, cells);
    return decide_pair_loops<D>(s, why, cells.extent, cells.axis, n);
}

template <int D>
std::vector<Index> particle_order(PairLoops loops, const LatticeCells<D>& cells, VecView<D, const double> X, Index n,
                                  double support_radius) {
    if (loops == PairLoops::Stencil) return lattice_order<D>(cells);
    return particle_order<D>(X, n, support_radius);
}

template <int D>
void LatticeStencil<D>::build(VecView<D, const double> X, const double* V, Index n, const Settings& settings) {
    LatticeCells<D> cells;
    const std::string why = lattice_cells<D>(X, V, n, settings.spacing, cells);
    if (!why.empty()) throw std::logic_error("lattice stencil: the reference configuration is not a lattice: " + why);
    const int R = reach_of(settings.support_radius(), settings.spacing);
    // The grid's axes: those under which the particles are in grid order. A body's own lattice
    // order has lattice_cells' axes; a distributed body's part is a run of the whole body's order,
    // whose axes its own extents may not give, so the others are tried too. The sums do not
    // depend on the axes (the taps' order is the body axes', below).
    auto ordered = [&](const LatticeCells<D>& c) {
        const GridShape<D> sh(c, R);
        std::int64_t prev = -1;
        for (Index i = 0; i < n; ++i) {
            const std::int64_t g = sh.index(c.cell[static_cast<std::size_t>(i)], c.axis);
            if (g <= prev) return false;
            prev = g;
        }
        return true;
    };
    if (!ordered(cells)) {
        std::array<int, D> axis{};
        std::iota(axis.begin(), axis.end(), 0);
        bool found = false;
        do {
            LatticeCells<D> c = cells;
            c.axis = axis;
            if (ordered(c)) {
                cells.axis = axis;
                found = true;
                break;
            }
        } while (std::next_permutation(axis.begin(), axis.end()));
        if (!found) throw std::logic_error("lattice stencil: the particles are not in lattice order");
    }
    const GridShape<D> shape(cells, R);
    cells_ = shape.cells;
    particle_of_cell_.assign(static_cast<std::size_t>(cells_), -1);
    if (n > std::numeric_limits<std::int32_t>::max()) throw std::logic_error("lattice stencil: too many particles");
    runs_.clear();
    std::int64_t last = -1;
    for (Index i = 0; i < n; ++i) {
        const std::int64_t g = shape.index(cells.cell[static_cast<std::size_t>(i)], cells.axis);
        if (g <= last) throw std::logic_error("lattice stencil: the particles are not in lattice order");
        particle_of_cell_[static_cast<std::size_t>(g)] = static_cast<std::int32_t>(i);
        if (!runs_.empty() && g == last + 1 && (cells.cell[static_cast<std::size_t>(i)][static_cast<std::size_t>(cells.axis[0])] != 0))
            ++runs_.back().length;
        else
            runs_.push_back({g, i, 1});
        last = g;
    }
    // The half stencil: offsets with |o| dx < R whose grid step is positive, by class of nonzero
    // components (body axes), in a fixed order.
    const kernels::Kernel<D> kernel(settings.kernel, settings.smoothing_length());
    const double dx = settings.spacing, Rs = settings.support_radius();
    struct Tap {
        unsigned mask;
        std::int64_t delta;
        std::array<int, D> o;  // body axes
    };
    std::vector<Tap> taps;
    const double Vj = cells.volume;
    std::array<int, D> o{};
    for (auto& v : o) v = -R;
    for (;;) {
        std::int64_t delta = 0, stride = 1, o2 = 0;
        unsigned mask = 0;
        std::array<int, D> body{};
        for (int g = 0; g < D; ++g) {
            delta += o[g] * stride;
            stride *= shape.L[g];
            o2 += o[g] * o[g];
            body[static_cast<std::size_t>(cells.axis[g])] = o[g];
        }
        for (int a = 0; a < D; ++a)
            if (body[static_cast<std::size_t>(a)] != 0) mask |= 1u << a;
        if (delta > 0 && std::sqrt(double(o2)) * dx < Rs) taps.push_back({mask, delta, body});
        int g = 0;
        while (g < D && ++o[g] > R) o[g++] = -R;
        if (g == D) break;
    }
    // By class, then by the offset in the body's axes: the order of every sum over taps is the
    // same whatever the grid's axes (and a tap and its opposite give the same products).
    for (Tap& t : taps) {
        bool negative = false;
        for (int a = D - 1; a >= 0; --a)
            if (t.o[static_cast<std::size_t>(a)] != 0) {
                negative = t.o[static_cast<std::size_t>(a)] < 0;
                break;
            }
        if (negative) {
            for (auto& v : t.o) v = -v;
            t.delta = -t.delta;
        }
    }
    std::sort(taps.begin(), taps.end(), [](const Tap& a, const Tap& b) { return a.mask != b.mask ? a.mask < b.mask : a.o < b.o; });
    delta_.clear();
    w_.clear();
    wa_.clear();
    r_.clear();
    volume_ = Vj;
    d2_zero_ = kernel.radial(0.0).d2;
    for (int a = 0; a < D; ++a) dX_[a].clear(), c_[a].clear();
    class_begin_.fill(0);
    nonzero_ = 0;
    for (const Tap& t : taps) {
        double o2 = 0.0;
        for (int a = 0; a < D; ++a) o2 += double(t.o[a]) * double(t.o[a]);
        const double r = std::sqrt(o2) * dx;
        const double w = Vj * kernel.d1_over_r(r);
        const auto k = kernels::radial_values(kernel.kind(), kernel.sigma(), kernel.h(), r);
        delta_.push_back(t.delta);
        w_.push_back(w);
        wa_.push_back(Vj * (k.d2 - k.c) / (r * r));
        r_.push_back(r);
        for (int a = 0; a < D; ++a) {
            const double d = -double(t.o[a]) * dx;
            dX_[a].push_back(d);
            c_[a].push_back(w * d);
            nonzero_ += t.o[a] != 0;
        }
    }
    for (unsigned m = 0; m <= (1u << D); ++m)
        class_begin_[m] = std::lower_bound(taps.begin(), taps.end(), m, [](const Tap& t, unsigned v) { return t.mask < v; }) -
                          taps.begin();
}

template <int D>
kernels::Stencil<D> LatticeStencil<D>::view() const {
    kernels::Stencil<D> s;
    s.runs = runs_.data();
    s.run_count = static_cast<std::int64_t>(runs_.size());
    s.cells = cells_;
    s.delta = delta_.data();
    for (int a = 0; a < D; ++a) s.dX[a] = dX_[a].data(), s.c[a] = c_[a].data();
    s.w = w_.data();
    s.r = r_.data();
    s.wa = wa_.data();
    s.volume = volume_;
    s.d2_zero = d2_zero_;
    s.class_begin = class_begin_;
    return s;
}

template <int D>
std::size_t LatticeStencil<D>::bytes() const {
    return runs_.capacity() * sizeof(kernels::StencilRun) + particle_of_cell_.capacity() * sizeof(std::int32_t) +
           delta_.capacity() * (sizeof(std::int64_t) + (2 * D + 3) * sizeof(double));
}

#define ULSPH_INSTANTIATE(D)                                                                                         \
    template std::string lattice_cells<D>(VecView<D, const double>, const double*, Index, double, LatticeCells<D>&); \
    template std::vector<Index> lattice_order<D>(const LatticeCells<D>&);                                            \
    template PairLoops resolve_pair_loops<D>(const Settings&, VecView<D, const double>, const double*, Index,         \
                                             LatticeCells<D>&);                                                      \
    template PairLoops decide_pair_loops<D>(const Settings&, const std::string&, const std::array<std::int64_t, D>&,  \
                                            const std::array<int, D>&, Index);                                       \
    template std::vector<Index> particle_order<D>(PairLoops, const LatticeCells<D>&, VecView<D, const double>, Index, \
                                                  double);                                                           \
    template class LatticeStencil<D>;
ULSPH_INSTANTIATE(2)
ULSPH_INSTANTIATE(3)
#undef ULSPH_INSTANTIATE

}  // namespace ulsph
