// Helpers shared by the stage implementations (not installed).
#pragma once

#include "ulsph/fields.hpp"
#include "ulsph/kernels/total_lagrangian.hpp"
#include "ulsph/neighbours.hpp"
#include "ulsph/thread_pool.hpp"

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

/// Smallest index flagged by a chunked check, or -1; deterministic at any thread count.
template <class Check>
Index first_failure(ThreadPool& pool, Index n, Check&& check) {
    return pool.reduce<Index>(
        n, Index(-1),
        [&](Index b, Index e) {
            for (Index i = b; i < e; ++i)
                if (check(i)) return i;
            return Index(-1);
        },
        [](Index acc, Index part) { return acc >= 0 ? acc : part; });
}

}  // namespace ulsph::detail
