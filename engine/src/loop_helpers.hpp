// Helpers shared by the stage implementations (not installed).
#pragma once

#include "ulsph/thread_pool.hpp"

namespace ulsph::detail {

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
