// What a rank holds of a distributed body between the parts it makes: particles with everything
// they carry from rank to rank, their migration to the ranks that own them, the ghosts a rank's
// own particles need, and the part a Solver runs (not installed).
#pragma once

#include "ulsph/comm/halo.hpp"
#include "ulsph/comm/partition.hpp"
#include "ulsph/solver.hpp"

#include <array>
#include <cstdint>
#include <optional>
#include <span>
#include <vector>

namespace ulsph::comm::detail {

/// Particles with what moves with them: the whole body's index, the owner rank, the constraints
/// (bit 0 fixed, bit 1 + s the symmetry set s), V^0, the mass, X, x, v and, at the updated
/// family's re-partitions, F (with the old reference), the host's external force and the
/// time-step bound's power vector.
template <int D>
struct Particles {
    bool with_F = false, with_force = false, with_power = false;
    std::vector<Index> index;
    std::vector<int> owner;
    std::vector<std::uint64_t> flags;
    std::vector<double> volume, mass;
    std::vector<Vec<D>> X, x, v;
    std::vector<Mat<D>> F;
    std::vector<Vec<D>> force;
    std::vector<Vec<D>> power;

    std::size_t size() const { return index.size(); }
    /// Doubles per particle in a message.
    std::size_t record() const;
    void pack(std::size_t k, std::vector<double>& out) const;
    /// Appends the particles of a message (records back to back).
    void unpack(std::span<const double> records);
    /// The particles k of `keep`, in that order.
    Particles subset(std::span<const std::size_t> keep) const;
    void append(const Particles& o);
};

/// The order, the radii and the rank a part is made with.
template <int D>
struct PartContext {
    const Communicator& comm;
    const ParticleOrder<D>& order;  ///< of the whole body, by X (the engine's order)
    double radius;                  ///< the support radius: neighbours in X (every formulation's initial ones)
    double reach;                   ///< the ghosts' reach in x from the own particles (>= radius: the updated family's skin)
    int* tag;                       ///< the next message tag (collective calls take the same ones)
    /// A particle's load counts its pairs (the neighbour-list loops), or not (the lattice
    /// stencil's, the same for every particle: the set-up then visits only the particles near
    /// another rank's).
    bool pair_loads = true;
};

/// Collective: every particle k of `own` sent to the rank owners[k] (this rank keeps its own);
/// returns the particles this rank owns now (owner set to it), in no order.
template <int D>
Particles<D> migrate(const PartContext<D>& c, const Particles<D>& own, std::span<const int> owners);

/// Collective: the particles of other ranks that may be neighbours of this rank's own: every rank
/// sends the own particles within `reach` (in x) or `radius` (in X) of another rank's own
/// particles' bounding boxes, to it. Their owner is the sender.
template <int D>
Particles<D> candidates(const PartContext<D>& c, const Particles<D>& own);

/// A part ready for a Solver: its body (own particles and the ghosts they need, in the engine's
/// order), the BodyPart, the halo plan, and each particle's carried values (for Solver::repart).
template <int D>
struct Part {
    Body<D> body;
    BodyPart<D> info;
    HaloPlan plan;
    Particles<D> held;  ///< in the part's order
    /// Loads (neighbour pairs in X within the radius, plus particle_cost) of the own particles.
    std::vector<std::int64_t> loads;
};

/// From this rank's own particles and candidates: every particle sorted by its key in the order;
/// the ghosts kept are those an own particle has as neighbour within `reach` in x or `radius`
/// in X (symmetric relations: each rank finds the same pairs), and the halo plan follows from the
/// same relations. Symmetry sets: `symmetry` normals; shapes as given.
template <int D>
Part<D> make_part(const PartContext<D>& c, Particles<D> own, Particles<D> candidates, ThreadPool& pool,
                  const std::vector<Vec<D>>& symmetry, const std::vector<RigidShape<D>>& shapes, double particle_cost);

}  // namespace ulsph::comm::detail
