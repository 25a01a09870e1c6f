/// Bodies on a lattice (ARCHITECTURE.md, "Lattice stencils"): the test that a reference
/// configuration is one, the particle order it takes, and the stencil data the lattice stages share.
#pragma once

#include "ulsph/fields.hpp"
#include "ulsph/kernels/stencil.hpp"
#include "ulsph/settings.hpp"

#include <array>
#include <cstdint>
#include <string>
#include <vector>

namespace ulsph {

/// Each particle's lattice cell k (integers, the lowest cell 0 on every axis), for a body whose
/// positions are X_i = X_0 + k_i dx and whose volumes are all equal.
template <int D>
struct LatticeCells {
    double spacing = 0.0;
    double volume = 0.0;
    std::array<std::int64_t, D> extent{};  ///< cells along each axis
    std::vector<std::array<std::int32_t, D>> cell;
    /// The grid's axes, fastest first: the rows run along axis[0], and the body's longest axis is
    /// axis[D - 1] (the slowest, as in the cell order: a thread's block of particles is a slab).
    std::array<int, D> axis{};
};

/// Whether a body is a lattice of spacing `spacing`: every volume the same (bit for bit) and every
/// coordinate X_0 + k dx to within 4 units in the last place of the axis's largest coordinate (the
/// rounding of a builder's (k + 1/2) dx), so a body perturbed by 1e-12 dx or more is not one.
/// Returns an empty string and fills `out`, or says why not (naming a particle in the given order).
template <int D>
std::string lattice_cells(VecView<D, const double> X, const double* V, Index n, double spacing, LatticeCells<D>& out);

/// The lattice order: particle indices sorted by grid cell, row after row.
template <int D>
std::vector<Index> lattice_order(const LatticeCells<D>& cells);

/// discretization.pair_loops resolved for a body (positions X, volumes V, n particles, in any
/// order): Stencil or Csr. Fills `cells` when it is Stencil. Throws SettingError when "stencil" is
/// asked for where it does not apply, saying why.
template <int D>
PairLoops resolve_pair_loops(const Settings& s, VecView<D, const double> X, const double* V, Index n,
                             LatticeCells<D>& cells);

/// resolve_pair_loops's decision from what it found: `why` the body is not a lattice (empty: it
/// is one, of `extent` cells per body axis, grid axes `axis`), for n particles. A body split over
/// processes finds these together (comm/) and decides as one process would.
template <int D>
PairLoops decide_pair_loops(const Settings& s, const std::string& why, const std::array<std::int64_t, D>& extent,
                            const std::array<int, D>& axis, Index n);

/// The engine's order of a body's particles: lattice order when the stencil runs, else cell
/// order (particle_order of neighbours.hpp); order[k] is the given index of the engine's particle k.
template <int D>
std::vector<Index> particle_order(PairLoops loops, const LatticeCells<D>& cells, VecView<D, const double> X, Index n,
                                  double support_radius);

/// The stencil data of a lattice body (State::lattice): the runs in the engine's order, the grid
/// of the stencil kernels (kernels/stencil.hpp), the particle of every grid cell and the taps.
template <int D>
class LatticeStencil {
public:
    /// From the particles' positions X in the engine's (lattice) order; the kernel gives w_o.
    /// Throws std::logic_error if they are not a lattice in lattice order.
    void build(VecView<D, const double> X, const double* V, Index n, const Settings& settings);
    bool empty() const { return runs_.empty(); }
    kernels::Stencil<D> view() const;
    const std::int32_t* particle_of_cell() const { return particle_of_cell_.data(); }
    std::int64_t cells() const { return cells_; }
    std::int64_t taps() const { return static_cast<std::int64_t>(delta_.size()); }
    /// Nonzero components of c_o over the taps (for the loops' flop counts).
    std::int64_t nonzero_components() const { return nonzero_; }
    /// Mean neighbours per particle (both halves of the stencil, cells that hold particles), and
    /// their sum over the (own) particles.
    double mean_neighbours() const { return particles_ > 0 ? double(pairs_) / double(particles_) : 0.0; }
    std::int64_t neighbour_pairs() const { return pairs_; }
    void set_neighbour_pairs(std::int64_t pairs, std::int64_t particles) { pairs_ = pairs, particles_ = particles; }
    std::size_t bytes() const;

private:
    std::vector<kernels::StencilRun> runs_;
    std::vector<std::int32_t> particle_of_cell_;
    std::int64_t cells_ = 0;
    std::vector<std::int64_t> delta_;
    std::array<std::vector<double>, D> dX_, c_;
    std::vector<double> w_, r_, wa_;
    double volume_ = 0.0, d2_zero_ = 0.0;
    std::array<std::int64_t, (1 << D) + 1> class_begin_{};
    std::int64_t nonzero_ = 0;
    std::int64_t pairs_ = 0, particles_ = 0;
};

}  // namespace ulsph
