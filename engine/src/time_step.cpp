#include "ulsph/time_step.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <utility>

namespace ulsph {

namespace {

/// A copy of some fields of a state (particle or per-pair) into reused buffers (no page faults
/// after the first use), put back bitwise by restore(). Copies run on the pool.
template <int D>
class SavedFields {
public:
    SavedFields(const State<D>& s, const std::vector<Field>& fields, std::vector<std::vector<double>>& store,
                ThreadPool& pool)
        : store_(store), pool_(pool) {
        std::size_t k = 0;
        for (Field f : fields) {
            if (is_structure(f)) continue;
            const bool pair = field_info(f).location == Location::Pair;
            const FieldStore<D>& fs = pair ? s.pairs : s.particles;
            if (!fs.has(f)) continue;
            const auto n = static_cast<Index>(pair ? s.neighbours.indices.size() : static_cast<std::size_t>(s.n));
            for (int a = 0; a < component_count<D>(field_info(f).shape); ++a, ++k) {
                if (store_.size() <= k) store_.emplace_back();
                store_[k].resize(static_cast<std::size_t>(n));
                copy(fs.component(f, a), store_[k].data(), n);
                entries_.push_back({f, a, n});
            }
        }
    }
    void restore(State<D>& s) const {
        for (std::size_t k = 0; k < entries_.size(); ++k) {
            const Entry& e = entries_[k];
            FieldStore<D>& fs = field_info(e.field).location == Location::Pair ? s.pairs : s.particles;
            copy(store_[k].data(), fs.component(e.field, e.component), e.n);
        }
    }

private:
    void copy(const double* from, double* to, Index n) const {
        pool_.for_ranges(n, [&](Index b, Index e) { std::copy(from + b, from + e, to + b); }, 4096);
    }
    struct Entry {
        Field field;
        int component;
        Index n;
    };
    std::vector<std::vector<double>>& store_;
    ThreadPool& pool_;
    std::vector<Entry> entries_;
};

/// The power iteration's sums over particles of one iteration.
struct PowerSums {
    double num = 0.0, den = 0.0, amax = 0.0;
};

}  // namespace

template <int D>
void TimeStepBound<D>::reset(double cfl_step) {
    dt_cfl_ = cfl_step;
    dt_stable_ = dt_stable_min_ = std::numeric_limits<double>::infinity();
    dt_factor_min_ = 1.0;
    for (auto& p : power_) p.clear();
    lambda_ = 0.0;
}

template <int D>
double TimeStepBound<D>::power_iteration(StepContext<D>& ctx, const BoundProblem<D>& problem, int iterations,
                                         double tolerance, bool keep_vector) {
    // A probe that must not change the solver's own warm start works on a copy of the vector.
    std::array<std::vector<double>, D> kept;
    if (!keep_vector) kept = power_;
    State<D>& state = ctx.state;
    const Index n = state.n;
    auto& ps = state.particles;
    ThreadPool& pool = ctx.pool;
    const double* m = ps.scalar(Field::Mass);
    const auto x = ps.vec(Field::Position);
    const auto f = std::as_const(ps).vec(Field::Force);
    for (int a = 0; a < D; ++a) {
        x0_[a].resize(static_cast<std::size_t>(n));
        f0_[a].resize(static_cast<std::size_t>(n));
        if (power_[a].size() != static_cast<std::size_t>(n)) {
            // A deterministic start with content at every wavelength.
            power_[a].resize(static_cast<std::size_t>(n));
            for (Index i = 0; i < n; ++i) {
                // By the particle's place in the one-process order, so that a distributed body starts alike.
                const Index g = problem.global_index.empty() ? i : problem.global_index[static_cast<std::size_t>(i)];
                power_[a][static_cast<std::size_t>(i)] = std::sin(0.7 * double(g) + 1.9 * double(a) + 0.3 * double(g % 7));
            }
        }
    }
    std::array<double*, D> x0, f0;
    for (int a = 0; a < D; ++a) x0[a] = x0_[a].data(), f0[a] = f0_[a].data();
    pool.for_ranges(n, [&](Index b, Index e) {
        for (int a = 0; a < D; ++a) {
            std::copy(x.c[a] + b, x.c[a] + e, x0[a] + b);
            std::copy(f.c[a] + b, f.c[a] + e, f0[a] + b);
        }
    });
    VecView<D> v;
    for (int a = 0; a < D; ++a) v.c[a] = power_[a].data();
    const SavedFields<D> saved(state, problem.evaluate_writes, saved_, pool);
    auto largest = [](double p, double q) { return std::max(p, q); };
    double lambda = 0.0;
    estimates_.clear();
    for (int it = 0; it < iterations; ++it) {
        for (auto* c : problem.constraints) c->constrain(v);
        const double vmax = ctx.reduce_owned(
            0.0,
            [&](Index b, Index e) {
                double mx = 0.0;
                for (int a = 0; a < D; ++a)
                    for (Index i = b; i < e; ++i) mx = std::max(mx, std::abs(v.c[a][i]));
                return mx;
            },
            largest);
        if (!(vmax > 0.0)) break;
        // A perturbation of 1e-6 dx keeps the difference linear and far above round-off.
        const double eps = 1e-6 * ctx.settings.spacing / vmax;
        ctx.for_owned([&](Index b, Index e) {  // a distributed body's ghosts follow by exchange
            for (int a = 0; a < D; ++a)
                for (Index i = b; i < e; ++i) x.c[a][i] = x0[a][i] + eps * v.c[a][i];
        });
        problem.evaluate(ctx);
        // v <- A v = -(f(x0 + eps v) - f(x0)) / (eps m); lambda^2 = |A v|^2_m / |v|^2_m.
        const PowerSums sums = ctx.reduce_owned(
            PowerSums{},
            [&](Index b, Index e) {
                PowerSums p;
                for (Index i = b; i < e; ++i)
                    for (int a = 0; a < D; ++a) {
                        const double Av = -(f.c[a][i] - f0[a][i]) / (eps * m[i]);
                        p.den += m[i] * v.c[a][i] * v.c[a][i];
                        p.num += m[i] * Av * Av;
                        v.c[a][i] = Av;
                        p.amax = std::max(p.amax, std::abs(Av));
                    }
                return p;
            },
            [](PowerSums acc, const PowerSums& p) {
                acc.num += p.num;
                acc.den += p.den;
                acc.amax = std::max(acc.amax, p.amax);
                return acc;
            });
        lambda = sums.den > 0.0 ? std::sqrt(sums.num / sums.den) : 0.0;
        estimates_.push_back(lambda);
        if (!(sums.amax > 0.0) || !std::isfinite(sums.amax)) break;
        const double scale = 1.0 / sums.amax;  // keep the vector of order one
        ctx.for_owned([&](Index b, Index e) {
            for (int a = 0; a < D; ++a)
                for (Index i = b; i < e; ++i) v.c[a][i] *= scale;
        });
        // Converged enough: this iteration moved the estimate by less than the tolerance from the
        // one before it (the first, from the previous bound's: the warm start's drift).
        const double last = it == 0 ? lambda_ : estimates_[estimates_.size() - 2];
        if (tolerance > 0.0 && last > 0.0 && std::abs(lambda - last) <= tolerance * last) break;
    }
    if (keep_vector) lambda_ = lambda;
    pool.for_ranges(n, [&](Index b, Index e) {
        for (int a = 0; a < D; ++a) std::copy(x0[a] + b, x0[a] + e, x.c[a] + b);
    });
    saved.restore(state);  // bitwise what an Evaluate at x0 would write again
    if (!keep_vector) power_ = std::move(kept);
    return lambda;
}

template <int D>
void TimeStepBound<D>::control(StepContext<D>& ctx, const BoundProblem<D>& problem, int iterations,
                               double tolerance) {
    const Settings& settings = ctx.settings;
    State<D>& state = ctx.state;
    if (settings.dt_control != TimeStepControl::Operator) return;
    const double lambda = power_iteration(ctx, problem, iterations, tolerance, true);
    dt_stable_ = lambda > 0.0 ? 2.0 / std::sqrt(lambda) : std::numeric_limits<double>::infinity();
    dt_stable_min_ = std::min(dt_stable_min_, dt_stable_);
    if (settings.dt) return;  // a fixed step is the user's choice; the bound is only reported
    const double dt = std::min(dt_cfl_, settings.dt_safety * dt_stable_);
    if (dt < settings.dt_min_factor * dt_cfl_) {
        // The highest mode lives where the power-iteration vector is largest.
        Index where = 0;
        double best = -1.0;
        for (Index i = 0; i < state.n; ++i) {
            double a = 0.0;
            for (int k = 0; k < D; ++k) a += power_[k][static_cast<std::size_t>(i)] * power_[k][static_cast<std::size_t>(i)];
            if (a > best) best = a, where = i;
        }
        std::ostringstream why;
        why << "the operator's highest frequency (omega = " << std::sqrt(lambda) << " 1/s, largest here) asks for dt = "
            << dt << " s, " << dt / dt_cfl_ << " of the CFL step, below discretization.dt_min_factor = "
            << settings.dt_min_factor << ": the reference configuration has degenerated";
        throw make_failure(state, where, why.str());
    }
    if (dt != state.dt) {
        state.time_base = state.time;
        state.step_base = state.step;
        state.dt = dt;
    }
    dt_factor_min_ = std::min(dt_factor_min_, dt / dt_cfl_);
}

template class TimeStepBound<2>;
template class TimeStepBound<3>;

}  // namespace ulsph
