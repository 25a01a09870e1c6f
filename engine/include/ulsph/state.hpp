/// The simulation state a stage works on: particle and pair fields, neighbour lists, clock.
#pragma once

#include "ulsph/distribution.hpp"
#include "ulsph/fields.hpp"
#include "ulsph/lattice.hpp"
#include "ulsph/neighbours.hpp"
#include "ulsph/settings.hpp"
#include "ulsph/thread_pool.hpp"

#include <cstdint>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

namespace ulsph {

template <int D>
struct State {
    Index n = 0;                      ///< number of particles
    FieldStore<D> particles;          ///< per-particle fields, internal (spatially sorted) order
    FieldStore<D> pairs;              ///< per-pair fields, indexed like neighbours.indices
    NeighbourList neighbours;
    LatticeStencil<D> lattice;        ///< a lattice body's stencil (the lattice stages; empty otherwise)
    std::vector<Index> original_id;   ///< original_id[internal] = index in the body as given
    double time = 0.0;
    double dt = 0.0;        ///< the step from t^n to t^{n+1}
    double dt_prev = 0.0;   ///< the previous step (the kick spans (dt_prev + dt) / 2)
    std::int64_t step = 0;
    /// The clock since the last change of dt: t^k = time_base + (k - step_base) dt, so that a
    /// constant step gives exactly k dt.
    double time_base = 0.0;
    std::int64_t step_base = 0;
    double time_at(std::int64_t k) const { return time_base + static_cast<double>(k - step_base) * dt; }
    /// Takes another state's clock (time, step, dt, dt_prev and the base of the time-step run).
    template <int E>
    void take_clock(const State<E>& o) {
        time = o.time, dt = o.dt, dt_prev = o.dt_prev, step = o.step, time_base = o.time_base, step_base = o.step_base;
    }
    /// Bumped by every stage that sets the reference configuration (ReferenceInit, ReferenceUpdate,
    /// FilteredReferenceUpdate): stages keep what depends on the reference alone (x^r, V^r and
    /// the corrections rebuilt after it) packed until it changes.
    std::uint64_t reference_generation = 0;
    /// Set when x^r was just made a copy of x (ReferenceInit, ReferenceUpdate), cleared by Drift. A
    /// hint only: positions can also be moved by the solver's time-step bound or by a host, so a
    /// stage that relies on x = x^r checks it exactly before it does.
    bool positions_at_reference = false;
    /// The force stage's gather records of the stress, owned here so that StressUpdate writes into
    /// them: Lambda for InternalForce (kernels::force_record), P^r for StabilizedForce's Q pass
    /// (kernels::stabilized_stress_record, the same layout). Empty until the force stage has run.
    AlignedBuffer stress_record;
    /// The stabilized F's pass-2 gather records [x, V^r, x^r, f0] (kernels::stabilized_gradient_record),
    /// written by StabilizedIncrement, read by StabilizedDeformationGradient.
    AlignedBuffer gradient_record;
    /// The stabilized force's pass-2 gather records (kernels::stabilized_force_record), written by
    /// StabilizedStressFactor (the Q pass), read by StabilizedForce.
    AlignedBuffer force_record;
    /// The energy the hourglass force (HourglassForce) has taken out of the body so far: minus its
    /// work, sum over the steps of 1/2 (f^{n-1} + f^n) . (x^n - x^{n-1}). Zero without the term.
    double hourglass_energy = 0.0;
    /// A process's part of a distributed body (distribution.hpp): its own particles are
    /// [owned_begin, owned_end()), the rest are ghosts, which the stages read as neighbours but
    /// never compute (exchange stages fill them). One process owns every particle.
    Index owned_begin = 0;
    Index owned_count = -1;  ///< -1: all n
    Index owned_end() const { return owned_count < 0 ? n : owned_begin + owned_count; }
};

/// What a stage needs from the solver besides the state.
template <int D>
struct StepContext {
    State<D>& state;
    ThreadPool& pool;
    const Settings& settings;
    /// The processes of a distributed body, or nullptr on one process.
    Distribution* distribution = nullptr;

    /// body(b, e) over chunks of this process's own particles.
    template <class Body>
    void for_owned(Body&& body) {
        pool.for_ranges(state.owned_begin, state.owned_end(), std::forward<Body>(body));
    }
    /// ThreadPool::reduce over this process's own particles, combined over every process in
    /// chunk order when distributed (the bits of one process).
    template <class T, class Partial, class Combine>
    T reduce_owned(T init, Partial&& partial, Combine&& combine) {
        if (!distribution) return pool.template reduce<T>(state.owned_begin, state.owned_end(), init, partial, combine);
        return ordered_reduce(*distribution, pool.template partials<T>(state.owned_begin, state.owned_end(), init, partial),
                              init, combine);
    }
};

/// A run that cannot continue: an inverted particle, a NaN, a singular moment matrix. Names
/// the particle (by its index in the body as given), the step and the time.
class SimulationFailure : public std::runtime_error {
public:
    SimulationFailure(const std::string& what, Index particle, std::int64_t step, double time)
        : std::runtime_error(what), particle_(particle), step_(step), time_(time) {}
    Index particle() const { return particle_; }
    std::int64_t step() const { return step_; }
    double time() const { return time_; }

private:
    Index particle_;
    std::int64_t step_;
    double time_;
};

/// Builds the failure message "step S, t = T s: particle P at (x, y, z): reason".
template <int D>
SimulationFailure make_failure(const State<D>& s, Index internal, const std::string& reason);

}  // namespace ulsph
