/// The simulation state a stage works on: particle and pair fields, neighbour lists, clock.
#pragma once

#include "ulsph/fields.hpp"
#include "ulsph/neighbours.hpp"
#include "ulsph/settings.hpp"
#include "ulsph/thread_pool.hpp"

#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

namespace ulsph {

template <int D>
struct State {
    Index n = 0;                      ///< number of particles
    FieldStore<D> particles;          ///< per-particle fields, internal (spatially sorted) order
    FieldStore<D> pairs;              ///< per-pair fields, indexed like neighbours.indices
    NeighbourList neighbours;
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
};

/// What a stage needs from the solver besides the state.
template <int D>
struct StepContext {
    State<D>& state;
    ThreadPool& pool;
    const Settings& settings;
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
