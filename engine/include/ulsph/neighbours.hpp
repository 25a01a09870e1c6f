/// Cell-list neighbour search producing full, symmetric neighbour lists in one CSR array.
#pragma once

#include "ulsph/fields.hpp"
#include "ulsph/thread_pool.hpp"

#include <array>
#include <functional>
#include <memory>
#include <vector>

namespace ulsph {

/// Full neighbour lists in compressed-sparse-row form: the neighbours of particle i are
/// indices[offsets[i] .. offsets[i+1]), sorted ascending, excluding i itself. Pair p of that
/// range is the pair (i, indices[p]); per-pair fields are indexed by p.
struct NeighbourList {
    Index particles = 0;
    double radius = 0.0;
    std::vector<Index> offsets;
    std::vector<NeighbourIndex, HugePageAllocator<NeighbourIndex>> indices;
    /// Optional (build_reverse_pairs): reverse[p] is the pair (j, i) of the pair p = (i, j).
    std::vector<Index> reverse;

    Index pairs() const { return offsets.empty() ? 0 : offsets.back(); }
    Index begin(Index i) const { return offsets[static_cast<std::size_t>(i)]; }
    Index end(Index i) const { return offsets[static_cast<std::size_t>(i) + 1]; }
    double mean_neighbours() const { return particles ? double(pairs()) / double(particles) : 0.0; }
    std::size_t bytes() const {
        return (offsets.capacity() + reverse.capacity()) * sizeof(Index) +
               indices.capacity() * sizeof(NeighbourIndex);
    }
};

/// Memory that repeated neighbour builds reuse (the cells, the unsorted lists), so that a rebuild
/// does not fault in fresh pages. Its contents are the builder's business; a copy starts empty.
class NeighbourScratch {
public:
    NeighbourScratch();
    ~NeighbourScratch();
    NeighbourScratch(const NeighbourScratch&);
    NeighbourScratch& operator=(const NeighbourScratch&);
    NeighbourScratch(NeighbourScratch&&) noexcept;
    NeighbourScratch& operator=(NeighbourScratch&&) noexcept;
    struct Impl;
    Impl& impl() { return *impl_; }

private:
    std::unique_ptr<Impl> impl_;
};

/// All j != i with |x_j - x_i| < radius, for every i. Deterministic: the result does not depend
/// on the pool's thread count. The points are binned in cells (radius across, radius / 2 along
/// axis 0) stored contiguously in cell order; each point tests, with SIMD, the rows of cells its
/// ball can reach, each row trimmed to the ball's chord. With AVX-512 each list is then sorted in
/// registers (a bitonic network, up to 128 entries); without it, or with `simd = false` (the same
/// lists, for tests and benchmarks), the unsorted lists are transposed, which sorts them since the
/// relation is symmetric. `scratch` (optional) is reused memory for repeated builds.
template <int D>
void build_neighbours(VecView<D, const double> x, Index n, double radius, ThreadPool& pool, NeighbourList& out,
                      NeighbourScratch* scratch = nullptr, bool simd = true);

/// Memory that repeated filter_neighbours calls reuse.
struct FilterScratch {
    std::vector<NeighbourIndex, HugePageAllocator<NeighbourIndex>> slots;  ///< accepted indices in the candidates' slots
    AlignedBuffer records;                                                ///< per particle (x, y, z, 0)
};

/// The pairs of `candidates` (lists sorted) closer than radius at x, into out: exactly
/// build_neighbours(x, radius) when every such pair is a candidate. With AVX-512, 8 candidates per
/// step from packed (x, y, z, 0) records, no gathers, rounded as the brute force does (3-D; 2-D
/// and other instruction sets run the scalar loop); `simd = false` runs the scalar loop alone
/// (the same lists, for tests and benchmarks).
template <int D>
void filter_neighbours(VecView<D, const double> x, const NeighbourList& candidates, double radius, ThreadPool& pool,
                       NeighbourList& out, FilterScratch& scratch, bool simd = true);

/// Repeated neighbour builds of slowly moving points (the updated Lagrangian reference) through a
/// Verlet candidate list: candidates within radius (1 + skin) come from the cell list, and are
/// rebuilt only when the points have moved relative to one another: when some |u_i - c| exceeds
/// skin * radius / 2, u_i the displacement since the candidate build and c the centre of the
/// displacements' bounding box (a rigid translation rebuilds nothing). Each build then filters the
/// candidates. The lists are exactly those of build_neighbours.
template <int D>
class NeighbourBuilder {
public:
    explicit NeighbourBuilder(double skin = 0.25) : skin_(skin) {}
    void build(VecView<D, const double> x, Index n, double radius, ThreadPool& pool, NeighbourList& out);
    int candidate_builds() const { return candidate_builds_; }

private:
    double skin_;
    double radius_ = 0.0;
    int candidate_builds_ = 0;
    NeighbourList candidates_;
    std::array<std::vector<double>, D> x0_;  ///< positions at the last candidate build, per axis
    FilterScratch scratch_;
    NeighbourScratch grid_scratch_;
};

/// Empties the lists of the particles in `rows` (ascending ranges), keeping the others' (a part of
/// a distributed body drops its ghosts' rows), and returns their memory.
void drop_rows(NeighbourList& nl, const std::vector<IndexRange>& rows);

/// Fills nl.reverse: the lists are symmetric and sorted, so each reverse pair is found by a
/// binary search in the neighbour's list.
void build_reverse_pairs(NeighbourList& nl, ThreadPool& pool);

/// build_neighbours's relation without its lists: for every i in [0, n) with want(i), in
/// ascending i, visit(i, j) for each j != i with |x_j - x_i| < radius (the same arithmetic, so
/// the same pairs), j in no particular order. Serial; its memory is a cell per point (a
/// distributed body's set-up finds its ghosts and halo with it: the lists would be its peak).
/// With `marked` (a flag per point), a wanted point is visited only if a marked point lies in
/// its cell or an adjacent one: a point it skips has no marked neighbour.
template <int D>
void visit_neighbours(VecView<D, const double> x, Index n, double radius, const std::function<bool(Index)>& want,
                      const std::function<void(Index, Index)>& visit, const char* marked = nullptr);

/// Brute-force O(n^2) reference of build_neighbours, for tests.
template <int D>
NeighbourList brute_force_neighbours(VecView<D, const double> x, Index n, double radius);

/// A particle's place in the engine's order (ParticleOrder): compared as (cell, index).
struct OrderKey {
    Index cell = 0;   ///< the cell's number in the order
    Index index = 0;  ///< the particle's index in the body as given
    friend bool operator<(const OrderKey& a, const OrderKey& b) {
        return a.cell < b.cell || (a.cell == b.cell && a.index < b.index);
    }
    friend bool operator==(const OrderKey& a, const OrderKey& b) { return a.cell == b.cell && a.index == b.index; }
};

/// The engine's particle order of a body: particles numbered cell by cell (cells of the given size
/// in lexicographic order, the body's longest axis slowest; within a cell by index in the body),
/// so that neighbours are close in memory. The order is a pure function of the whole body's
/// bounding box and particle count and of each particle's own position and index: a process
/// holding a part of a body (comm/) numbers its particles by their keys as one process numbers
/// the whole body (particle_order), with no whole-body array.
template <int D>
class ParticleOrder {
public:
    /// For a body of n particles inside the box lo..hi (its bounding box).
    ParticleOrder(const std::array<double, D>& lo, const std::array<double, D>& hi, Index n, double cell_size);
    /// The order of the body's particle `index` at x (its initial position).
    OrderKey key(const Vec<D>& x, Index index) const;
    /// The cell of x: its coordinates along the order's axes (axis(a) of the body), each in [0, dims()[a]).
    std::array<Index, D> cell(const Vec<D>& x) const;
    /// The number of a cell from its coordinates (as in OrderKey::cell).
    Index cell_number(const std::array<Index, D>& c) const;
    /// The body's axis that is the order's axis a (the last one is the body's longest).
    int axis(int a) const { return axes_[static_cast<std::size_t>(a)]; }
    const std::array<Index, D>& dims() const { return dims_; }
    /// The edge of a cell (the cell size, doubled as often as keeps the grid within 8 n + 1024 cells).
    double cell_edge() const { return cell_; }
    /// The lowest corner of the grid along the order's axes.
    const std::array<double, D>& origin() const { return lo_; }
    /// Keys in the lattice order instead (a body the stencil loops run, lattice.hpp): the lattice
    /// cell round((x - lattice_lo) / spacing) numbered with `axis` fastest first, over `extent`
    /// cells per body axis. cell() stays the cell of the grid above (the partition's).
    void use_lattice(const std::array<double, D>& lattice_lo, double spacing, const std::array<int, D>& axis,
                     const std::array<std::int64_t, D>& extent);

private:
    std::array<int, D> axes_{};
    std::array<double, D> lo_{};
    std::array<Index, D> dims_{};
    double cell_ = 0.0;
    bool lattice_ = false;
    std::array<double, D> lattice_lo_{};
    double spacing_ = 0.0;
    std::array<int, D> lattice_axis_{};
    std::array<std::int64_t, D> extent_{};
};

/// The engine's order of the body's particles (ParticleOrder, from their bounding box): a
/// permutation, order[new] = old.
template <int D>
std::vector<Index> particle_order(VecView<D, const double> x, Index n, double cell_size);

}  // namespace ulsph
