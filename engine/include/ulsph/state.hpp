/// The simulation state a stage works on: particle and pair fields, neighbour lists, clock.
#pragma once

#include "ulsph/distribution.hpp"
#include "ulsph/exact_sum.hpp"
#include "ulsph/fields.hpp"
#include "ulsph/lattice.hpp"
#include "ulsph/neighbours.hpp"
#include "ulsph/settings.hpp"
#include "ulsph/thread_pool.hpp"

#include <algorithm>
#include <array>
#include <cstdint>
#include <limits>
#include <span>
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
    /// The hourglass force's (HourglassForce) work on each own particle so far, sum over the steps
    /// of 1/2 (f^{n-1} + f^n) . (x^n - x^{n-1}); minus its exact total is the energy the term took
    /// out (Solver::hourglass_energy). Empty without the term.
    std::vector<double> hourglass_work;
    /// A process's part of a distributed body (distribution.hpp): its own particles are the ranges
    /// `owned` (ascending, disjoint), the others are ghosts, which the stages read as neighbours but
    /// never compute (exchanges fill them). Empty on one process, which owns every particle.
    std::vector<IndexRange> owned;
    /// `owned` cut into ranges of at most ThreadPool::default_grain, the chunks for_owned runs.
    std::vector<IndexRange> owned_chunks;
    /// The ghosts: the ranges between those of `owned` (empty on one process).
    std::vector<IndexRange> ghosts;
    /// Whether the ghosts keep their neighbour lists: only a stage that reads pairs of a
    /// neighbour's row needs them (Access::gathers_pairs); the others compute own particles from
    /// their own rows, so NeighbourSearch leaves a part's ghost rows empty.
    bool ghost_rows = true;
    /// A part's particles' places in the engine's order of the whole body (a failure names the
    /// first of them that failed on any process, as one process does). Empty on one process.
    std::vector<OrderKey> order_key;
    bool is_part() const { return !owned.empty(); }
    /// The own particles: all n on one process.
    Index own_count() const {
        if (owned.empty()) return n;
        Index c = 0;
        for (const IndexRange& r : owned) c += r.end - r.begin;
        return c;
    }
    /// Sets `owned` (and its chunks).
    void set_owned(std::vector<IndexRange> ranges) {
        owned = std::move(ranges);
        owned_chunks.clear();
        ghosts.clear();
        Index at = 0;
        for (const IndexRange& r : owned) {
            if (r.begin > at) ghosts.push_back({at, r.begin});
            at = r.end;
            for (Index b = r.begin; b < r.end; b += ThreadPool::default_grain)
                owned_chunks.push_back({b, std::min(r.end, b + ThreadPool::default_grain)});
        }
        if (!owned.empty() && at < n) ghosts.push_back({at, n});
    }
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
        if (state.owned_chunks.empty())
            pool.for_ranges(state.n, std::forward<Body>(body));
        else
            pool.for_chunks(state.owned_chunks, std::forward<Body>(body));
    }
    /// ThreadPool::reduce over this process's own particles, on this process alone (its chunks in order).
    template <class T, class Partial, class Combine>
    T reduce_own(T init, Partial&& partial, Combine&& combine) {
        if (state.owned_chunks.empty()) return pool.template reduce<T>(state.n, init, partial, combine);
        return pool.template reduce_chunks<T>(state.owned_chunks, init, partial, combine);
    }
    /// K sums over the particles of every process: terms(b, e, sums) adds the terms of the own
    /// particles [b, e) to sums[0..K). Exact (ExactSum): the bits depend on the terms alone, not on
    /// the chunks, threads, processes or the parts of the body they fall in.
    template <std::size_t K, class Terms>
    std::array<double, K> sum_owned(Terms&& terms) {
        using Sums = std::array<ExactSum, K>;
        Sums s = reduce_own(
            Sums{},
            [&](Index b, Index e) {
                Sums part{};
                terms(b, e, part);
                return part;
            },
            [](Sums acc, const Sums& part) {
                for (std::size_t k = 0; k < K; ++k) acc[k] += part[k];
                return acc;
            });
        sum_over_processes(s);
        std::array<double, K> out;
        for (std::size_t k = 0; k < K; ++k) out[k] = s[k].value();
        return out;
    }
    /// The largest partial(b, e) over the own particles' chunks and every process (exact).
    template <class Partial>
    double max_owned(Partial&& partial) {
        return max_over_processes(
            reduce_own(-std::numeric_limits<double>::infinity(), partial, [](double a, double b) { return std::max(a, b); }));
    }
    /// Every process's accumulators added (exactly), on every process; nothing on one process.
    void sum_over_processes(std::span<ExactSum> sums) {
        if (distribution) distribution->sum(sums);
    }
    double max_over_processes(double v) { return distribution ? distribution->max(v) : v; }
};

/// A run that cannot continue: an inverted particle, a NaN, a singular moment matrix. Names
/// the particle (by its index in the body as given), the step and the time.
class SimulationFailure : public std::runtime_error {
public:
    SimulationFailure(const std::string& what, Index particle, std::int64_t step, double time, OrderKey order = {})
        : std::runtime_error(what), particle_(particle), step_(step), time_(time), order_(order) {}
    Index particle() const { return particle_; }
    std::int64_t step() const { return step_; }
    double time() const { return time_; }
    /// The particle's place in the engine's order (processes that fail in one stage agree on the
    /// first, where one process would have stopped).
    OrderKey order() const { return order_; }

private:
    Index particle_;
    std::int64_t step_;
    double time_;
    OrderKey order_;
};

/// Builds the failure message "step S, t = T s: particle P at (x, y, z): reason".
template <int D>
SimulationFailure make_failure(const State<D>& s, Index internal, const std::string& reason);

}  // namespace ulsph
