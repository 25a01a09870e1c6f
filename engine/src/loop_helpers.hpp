// Helpers shared by the stage implementations (not installed).
#pragma once

#include "ulsph/fields.hpp"
#include "ulsph/kernels/total_lagrangian.hpp"
#include "ulsph/neighbours.hpp"
#include "ulsph/state.hpp"
#include "ulsph/thread_pool.hpp"

#include <utility>

namespace ulsph::detail {

/// The kernels' views of the engine's neighbour lists and fields.
inline kernels::PairLists pair_lists(const NeighbourList& nl) {
    static_assert(sizeof(NeighbourIndex) == sizeof(std::uint32_t) && sizeof(Index) == sizeof(std::int64_t));
    return {nl.offsets.data(), nl.indices.data()};
}
template <int D>
kernels::VecIn<D> in(VecView<D, const double> v) { return v.c; }
template <int D>
kernels::MatIn<D> in(MatView<D, const double> m) { return m.c; }

/// The smallest i in [begin, end) flagged by a chunked check, or -1; deterministic at any
/// thread count.
template <class Check>
Index first_failure(ThreadPool& pool, Index begin, Index end, Check&& check) {
    return pool.reduce<Index>(
        begin, end, Index(-1),
        [&](Index b, Index e) {
            for (Index i = b; i < e; ++i)
                if (check(i)) return i;
            return Index(-1);
        },
        [](Index acc, Index part) { return acc >= 0 ? acc : part; });
}
template <class Check>
Index first_failure(ThreadPool& pool, Index n, Check&& check) {
    return first_failure(pool, Index(0), n, std::forward<Check>(check));
}

/// The first own particle flagged by a chunked check, or -1 (StepContext::for_owned's chunks, in order).
template <int D, class Check>
Index first_owned_failure(StepContext<D>& ctx, Check&& check) {
    return ctx.reduce_own(
        Index(-1),
        [&](Index b, Index e) {
            for (Index i = b; i < e; ++i)
                if (check(i)) return i;
            return Index(-1);
        },
        [](Index acc, Index part) { return acc >= 0 ? acc : part; });
}

/// x_i == x^r_i bit for bit for every particle (after a reference update, before any drift).
template <int D>
bool positions_equal_reference(StepContext<D>& ctx) {
    const auto& ps = std::as_const(ctx.state.particles);
    const auto x = ps.vec(Field::Position);
    const auto xr = ps.vec(Field::RefPosition);
    const bool differ = first_failure(ctx.pool, ctx.state.n, [&](Index i) {
                            for (int a = 0; a < D; ++a)
                                if (x.c[a][i] != xr.c[a][i]) return true;
                            return false;
                        }) >= 0;
    // A distributed body decides as one process would: over every process's particles.
    if (ctx.distribution) return !(ctx.distribution->max(differ ? 1.0 : 0.0) > 0.0);
    return !differ;
}

}  // namespace ulsph::detail
