/// A body distributed over several processes, as the engine sees it: no MPI here (comm/ holds
/// it). Each process's solver holds its own particles and ghosts (copies of other processes'
/// particles within the support radius of its own), numbered in the engine's global particle
/// order, so that every pair sum runs over the same neighbours in the same order as on one process.
#pragma once

#include "ulsph/types.hpp"

#include <cstring>
#include <type_traits>
#include <vector>

namespace ulsph {

/// What a distributed solver needs from the processes together (comm::MpiDistribution).
class Distribution {
public:
    virtual ~Distribution() = default;
    /// Every process's bytes, concatenated in process order; processes own consecutive runs of the
    /// particle order in process order.
    virtual std::vector<char> gather(const void* data, std::size_t bytes) = 0;
    /// The largest value over the processes (exact: the same for any process count).
    virtual double max(double v) = 0;
};

/// combine(...combine(combine(init, p_0), p_1)..., p_last) over every process's chunk partials
/// (ThreadPool::partials of its own particles), in chunk order: the bits of ThreadPool::reduce on
/// one process, whatever the process count.
template <class T, class Combine>
T ordered_reduce(Distribution& d, const std::vector<T>& partials, T init, Combine&& combine) {
    static_assert(std::is_trivially_copyable_v<T>, "ordered_reduce sends the partials' bytes");
    const std::vector<char> all = d.gather(partials.data(), partials.size() * sizeof(T));
    T acc = init;
    for (std::size_t k = 0; k < all.size() / sizeof(T); ++k) {
        T part;
        std::memcpy(static_cast<void*>(&part), all.data() + k * sizeof(T), sizeof(T));
        acc = combine(acc, part);
    }
    return acc;
}

}  // namespace ulsph
