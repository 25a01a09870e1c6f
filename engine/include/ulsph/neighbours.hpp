/// Cell-list neighbour search producing full, symmetric neighbour lists in one CSR array.
#pragma once

#include "ulsph/fields.hpp"
#include "ulsph/thread_pool.hpp"

#include <array>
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

/// Fills nl.reverse: the lists are symmetric and sorted, so each reverse pair is found by a
/// binary search in the neighbour's list.
void build_reverse_pairs(NeighbourList& nl, ThreadPool& pool);

/// Brute-force O(n^2) reference of build_neighbours, for tests.
template <int D>
NeighbourList brute_force_neighbours(VecView<D, const double> x, Index n, double radius);

/// A permutation that orders particles cell by cell (cells of the given size, in lexicographic
/// order with the last axis slowest; within a cell by index), so that neighbours are close in
/// memory. order[new] = old.
template <int D>
std::vector<Index> spatial_order(VecView<D, const double> x, Index n, double cell_size);

}  // namespace ulsph
