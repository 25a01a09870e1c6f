#include "ulsph/neighbours.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

namespace ulsph {
namespace {

/// A uniform grid over the bounding box with every particle binned by counting sort.
template <int D>
struct CellGrid {
    std::array<double, D> lo{};
    std::array<Index, D> dims{};
    double cell = 0.0;
    std::vector<Index> start;    // per cell, into order; size cells + 1
    std::vector<Index> order;    // particle indices grouped by cell, ascending within a cell
    std::vector<Index> cell_of;  // per particle

    Index cells() const {
        Index c = 1;
        for (int a = 0; a < D; ++a) c *= dims[static_cast<std::size_t>(a)];
        return c;
    }

    Index coord(double v, int a) const {
        Index c = static_cast<Index>(std::floor((v - lo[static_cast<std::size_t>(a)]) / cell));
        return std::clamp<Index>(c, 0, dims[static_cast<std::size_t>(a)] - 1);
    }

    void build(VecView<D, const double> x, Index n, double min_cell) {
        if (!(min_cell > 0.0) || !std::isfinite(min_cell))
            throw std::invalid_argument("neighbour search: the support radius must be positive and finite");
        std::array<double, D> hi{};
        for (int a = 0; a < D; ++a) {
            lo[a] = std::numeric_limits<double>::infinity();
            hi[a] = -lo[a];
            for (Index i = 0; i < n; ++i) {
                const double v = x.c[a][i];
                if (!std::isfinite(v))
                    throw std::runtime_error("neighbour search: particle " + std::to_string(i) +
                                             " has a non-finite position");
                lo[a] = std::min(lo[a], v);
                hi[a] = std::max(hi[a], v);
            }
        }
        // Keep the grid no larger than a few cells per particle: a sparse body in a huge box
        // would otherwise allocate without bound. Larger cells stay correct, only slower.
        cell = min_cell;
        for (;;) {
            Index total = 1;
            bool overflow = false;
            for (int a = 0; a < D; ++a) {
                const double extent = (n > 0 ? hi[a] - lo[a] : 0.0);
                const double d = std::floor(extent / cell) + 1.0;
                if (d > 1e9) overflow = true;
                dims[a] = static_cast<Index>(std::min(d, 1e9));
                total = overflow ? total : total * dims[a];
                if (total > 1e12) overflow = true;
            }
            if (!overflow && total <= 8 * n + 1024) break;
            cell *= 2.0;
        }
        const Index nc = cells();
        cell_of.resize(static_cast<std::size_t>(n));
        start.assign(static_cast<std::size_t>(nc + 1), 0);
        for (Index i = 0; i < n; ++i) {
            Index id = 0;
            for (int a = D - 1; a >= 0; --a) id = id * dims[a] + coord(x.c[a][i], a);
            cell_of[static_cast<std::size_t>(i)] = id;
            ++start[static_cast<std::size_t>(id + 1)];
        }
        for (Index c = 0; c < nc; ++c) start[static_cast<std::size_t>(c + 1)] += start[static_cast<std::size_t>(c)];
        order.resize(static_cast<std::size_t>(n));
        std::vector<Index> fill(start.begin(), start.end() - 1);
        for (Index i = 0; i < n; ++i) order[static_cast<std::size_t>(fill[static_cast<std::size_t>(cell_of[static_cast<std::size_t>(i)])]++)] = i;
    }

    /// Number of particles in the 3^D cells around particle i's cell.
    Index candidate_count(VecView<D, const double> x, Index i) const {
        Index c = 0;
        visit_cells(x, i, [&](Index b, Index e) { c += e - b; });
        return c;
    }

    /// Calls f(j) for every particle in the 3^D cells around particle i's cell.
    template <class F>
    void for_candidates(VecView<D, const double> x, Index i, F&& f) const {
        visit_cells(x, i, [&](Index b, Index e) {
            for (Index s = b; s < e; ++s) f(order[static_cast<std::size_t>(s)]);
        });
    }

    /// Calls f(begin, end) with the range of `order` of each cell around particle i's cell.
    template <class F>
    void visit_cells(VecView<D, const double> x, Index i, F&& f) const {
        std::array<Index, D> c{};
        for (int a = 0; a < D; ++a) c[a] = coord(x.c[a][i], a);
        std::array<Index, D> lo_c{}, hi_c{};
        for (int a = 0; a < D; ++a) {
            lo_c[a] = std::max<Index>(c[a] - 1, 0);
            hi_c[a] = std::min<Index>(c[a] + 1, dims[a] - 1);
        }
        std::array<Index, D> k = lo_c;
        for (;;) {
            Index id = 0;
            for (int a = D - 1; a >= 0; --a) id = id * dims[a] + k[a];
            f(start[static_cast<std::size_t>(id)], start[static_cast<std::size_t>(id + 1)]);
            int a = 0;
            while (a < D) {
                if (++k[a] <= hi_c[a]) break;
                k[a] = lo_c[a];
                ++a;
            }
            if (a == D) break;
        }
    }
};

template <int D>
inline double dist2(VecView<D, const double> x, Index i, Index j) {
    double s = 0.0;
    for (int a = 0; a < D; ++a) {
        const double d = x.c[a][j] - x.c[a][i];
        s += d * d;
    }
    return s;
}

}  // namespace

template <int D>
void build_neighbours(VecView<D, const double> x, Index n, double radius, ThreadPool& pool, NeighbourList& out,
                      std::vector<NeighbourIndex, HugePageAllocator<NeighbourIndex>>* reuse) {
    if (n > static_cast<Index>(std::numeric_limits<NeighbourIndex>::max()))
        throw std::length_error("neighbour search: too many particles for 32-bit neighbour indices");
    CellGrid<D> grid;
    grid.build(x, n, radius);
    const double r2 = radius * radius;
    // Upper bounds first (candidate counts, from the cell starts alone), then one distance
    // pass writing branch-free into those slots, then a compaction: each pair is tested once.
    std::vector<Index> bound(static_cast<std::size_t>(n + 1), 0);
    pool.for_ranges(n, [&](Index b, Index e) {
        for (Index i = b; i < e; ++i) bound[static_cast<std::size_t>(i + 1)] = grid.candidate_count(x, i);
    });
    for (Index i = 0; i < n; ++i) bound[static_cast<std::size_t>(i + 1)] += bound[static_cast<std::size_t>(i)];
    std::vector<NeighbourIndex, HugePageAllocator<NeighbourIndex>> local;
    auto& scratch = reuse ? *reuse : local;
    scratch.resize(static_cast<std::size_t>(bound.back()) + 1);
    out.particles = n;
    out.radius = radius;
    out.offsets.assign(static_cast<std::size_t>(n + 1), 0);
    pool.for_ranges(n, [&](Index b, Index e) {
        for (Index i = b; i < e; ++i) {
            NeighbourIndex* dst = scratch.data() + bound[static_cast<std::size_t>(i)];
            Index k = 0;
            grid.for_candidates(x, i, [&](Index j) {
                dst[k] = static_cast<NeighbourIndex>(j);
                k += (j != i) & (dist2<D>(x, i, j) < r2);
            });
            out.offsets[static_cast<std::size_t>(i + 1)] = k;
        }
    });
    for (Index i = 0; i < n; ++i) out.offsets[static_cast<std::size_t>(i + 1)] += out.offsets[static_cast<std::size_t>(i)];
    const Index pairs = out.offsets.back();
    if (pairs > static_cast<Index>(std::numeric_limits<std::int32_t>::max()))
        throw std::length_error("neighbour search: more than 2^31 neighbour pairs");
    // Padded so that vector loops may read a whole register past the last pair.
    out.indices.resize(static_cast<std::size_t>(padded_size(pairs)));
    pool.for_ranges(n, [&](Index b, Index e) {
        for (Index i = b; i < e; ++i) {
            const NeighbourIndex* src = scratch.data() + bound[static_cast<std::size_t>(i)];
            NeighbourIndex* dst = out.indices.data() + out.offsets[static_cast<std::size_t>(i)];
            const Index k = out.offsets[static_cast<std::size_t>(i + 1)] - out.offsets[static_cast<std::size_t>(i)];
            std::copy(src, src + k, dst);
            std::sort(dst, dst + k);  // already ascending when the grid order is; kept for safety
        }
    });
    std::fill(out.indices.begin() + pairs, out.indices.end(), 0);
}

template <int D>
void NeighbourBuilder<D>::build(VecView<D, const double> x, Index n, double radius, ThreadPool& pool,
                                NeighbourList& out) {
    // Largest displacement since the candidates were built (exact, so deterministic).
    double moved2 = std::numeric_limits<double>::infinity();
    if (candidates_.particles == n && radius_ == radius && !x0_.empty()) {
        moved2 = pool.reduce<double>(
            n, 0.0,
            [&](Index b, Index e) {
                double m = 0.0;
                for (Index i = b; i < e; ++i) {
                    double d2 = 0.0;
                    for (int a = 0; a < D; ++a) {
                        const double d = x.c[a][i] - x0_[static_cast<std::size_t>(D * i + a)];
                        d2 += d * d;
                    }
                    m = std::max(m, d2);
                }
                return m;
            },
            [](double a, double b) { return std::max(a, b); });
    }
    const double half_skin = 0.5 * skin_ * radius;
    if (!(moved2 <= half_skin * half_skin)) {
        build_neighbours<D>(x, n, radius * (1.0 + skin_), pool, candidates_, &grid_scratch_);
        x0_.resize(static_cast<std::size_t>(D * n));
        for (Index i = 0; i < n; ++i)
            for (int a = 0; a < D; ++a) x0_[static_cast<std::size_t>(D * i + a)] = x.c[a][i];
        radius_ = radius;
        ++candidate_builds_;
    }
    const double r2 = radius * radius;
    out.particles = n;
    out.radius = radius;
    out.offsets.assign(static_cast<std::size_t>(n + 1), 0);
    const auto& c = candidates_;
    scratch_.resize(c.indices.size());
    // One branch-free distance pass into the candidates' slots, then a compaction.
    pool.for_ranges(n, [&](Index b, Index e) {
        for (Index i = b; i < e; ++i) {
            NeighbourIndex* dst = scratch_.data() + c.begin(i);
            Index k = 0;
            for (Index p = c.begin(i); p < c.end(i); ++p) {
                const NeighbourIndex j = c.indices[static_cast<std::size_t>(p)];
                dst[k] = j;
                k += dist2<D>(x, i, j) < r2;  // candidates are sorted, so is the result
            }
            out.offsets[static_cast<std::size_t>(i + 1)] = k;
        }
    });
    for (Index i = 0; i < n; ++i) out.offsets[static_cast<std::size_t>(i + 1)] += out.offsets[static_cast<std::size_t>(i)];
    out.indices.resize(static_cast<std::size_t>(padded_size(out.pairs())));
    pool.for_ranges(n, [&](Index b, Index e) {
        for (Index i = b; i < e; ++i) {
            const NeighbourIndex* src = scratch_.data() + c.begin(i);
            std::copy(src, src + (out.end(i) - out.begin(i)), out.indices.data() + out.begin(i));
        }
    });
    std::fill(out.indices.begin() + out.pairs(), out.indices.end(), 0);
}

template <int D>
NeighbourList brute_force_neighbours(VecView<D, const double> x, Index n, double radius) {
    NeighbourList out;
    out.particles = n;
    out.radius = radius;
    out.offsets.assign(static_cast<std::size_t>(n + 1), 0);
    for (Index i = 0; i < n; ++i) {
        for (Index j = 0; j < n; ++j)
            if (j != i && dist2<D>(x, i, j) < radius * radius) out.indices.push_back(static_cast<NeighbourIndex>(j));
        out.offsets[static_cast<std::size_t>(i + 1)] = static_cast<Index>(out.indices.size());
    }
    return out;
}

template <int D>
std::vector<Index> spatial_order(VecView<D, const double> x, Index n, double cell_size) {
    CellGrid<D> grid;
    grid.build(x, n, cell_size);
    return grid.order;
}

void build_reverse_pairs(NeighbourList& nl, ThreadPool& pool) {
    nl.reverse.resize(static_cast<std::size_t>(nl.pairs()));
    const auto* idx = nl.indices.data();
    pool.for_ranges(nl.particles, [&](Index b, Index e) {
        for (Index i = b; i < e; ++i)
            for (Index p = nl.begin(i); p < nl.end(i); ++p) {
                const Index j = idx[p];
                const auto* first = idx + nl.begin(j);
                const auto* it = std::lower_bound(first, idx + nl.end(j), static_cast<NeighbourIndex>(i));
                nl.reverse[static_cast<std::size_t>(p)] = nl.begin(j) + (it - first);
            }
    });
}

template void build_neighbours<2>(VecView<2, const double>, Index, double, ThreadPool&, NeighbourList&,
                                  std::vector<NeighbourIndex, HugePageAllocator<NeighbourIndex>>*);
template void build_neighbours<3>(VecView<3, const double>, Index, double, ThreadPool&, NeighbourList&,
                                  std::vector<NeighbourIndex, HugePageAllocator<NeighbourIndex>>*);
template class NeighbourBuilder<2>;
template class NeighbourBuilder<3>;
template NeighbourList brute_force_neighbours<2>(VecView<2, const double>, Index, double);
template NeighbourList brute_force_neighbours<3>(VecView<3, const double>, Index, double);
template std::vector<Index> spatial_order<2>(VecView<2, const double>, Index, double);
template std::vector<Index> spatial_order<3>(VecView<3, const double>, Index, double);

}  // namespace ulsph
