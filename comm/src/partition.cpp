#include "ulsph/comm/partition.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

namespace ulsph::comm {

int Partition::owner(Index i) const {
    // The last cut at or below i; cuts are ascending and a part is never empty.
    const auto it = std::upper_bound(cuts.begin(), cuts.end(), i);
    return static_cast<int>(it - cuts.begin()) - 1;
}

std::vector<double> pair_loads(std::span<const Index> offsets, double particle_cost) {
    std::vector<double> load(offsets.empty() ? 0 : offsets.size() - 1);
    for (std::size_t i = 0; i < load.size(); ++i)
        load[i] = static_cast<double>(offsets[i + 1] - offsets[i]) + particle_cost;
    return load;
}

std::vector<double> chunk_loads(std::span<const double> load, Index grain, Index first) {
    if (grain < 1) throw std::invalid_argument("partition: the chunk size is " + std::to_string(grain) + ", expected at least 1");
    const Index n = static_cast<Index>(load.size());
    std::vector<double> out(static_cast<std::size_t>((n + grain - 1) / grain), 0.0);
    for (Index c = 0; c < static_cast<Index>(out.size()); ++c) {
        double s = 0;
        for (Index i = c * grain; i < std::min(n, (c + 1) * grain); ++i) {
            const double l = load[static_cast<std::size_t>(i)];
            if (!(l >= 0) || !std::isfinite(l))
                throw std::invalid_argument("partition: the load of particle " + std::to_string(first + i) + " is " +
                                            std::to_string(l) + ", expected a finite value >= 0");
            s += l;
        }
        out[static_cast<std::size_t>(c)] = s;
    }
    return out;
}

Partition partition_by_load(std::span<const double> load, int ranks, Index grain) {
    return partition_by_chunks(chunk_loads(load, grain), static_cast<Index>(load.size()), ranks, grain);
}

Partition partition_by_chunks(std::span<const double> chunk_load, Index n, int ranks, Index grain) {
    if (ranks < 1) throw std::invalid_argument("partition: the rank count is " + std::to_string(ranks) + ", expected at least 1");
    if (grain < 1) throw std::invalid_argument("partition: the chunk size is " + std::to_string(grain) + ", expected at least 1");
    const Index chunks = (n + grain - 1) / grain;
    if (static_cast<Index>(chunk_load.size()) != chunks)
        throw std::invalid_argument("partition: " + std::to_string(chunk_load.size()) + " chunk loads for " +
                                    std::to_string(chunks) + " chunks");
    if (chunks < ranks)
        throw std::invalid_argument("partition: " + std::to_string(n) + " particles make " + std::to_string(chunks) +
                                    " chunks of " + std::to_string(grain) + ", fewer than the " + std::to_string(ranks) +
                                    " ranks (each rank needs at least one chunk): use at most " +
                                    std::to_string(std::max<Index>(chunks, 1)) + " ranks");
    // Load up to each chunk boundary, summed in order (the same bits on every rank).
    std::vector<double> prefix(static_cast<std::size_t>(chunks) + 1, 0.0);
    for (Index c = 0; c < chunks; ++c)
        prefix[static_cast<std::size_t>(c) + 1] = prefix[static_cast<std::size_t>(c)] + chunk_load[static_cast<std::size_t>(c)];
    const double total = prefix.back();
    Partition p;
    p.cuts.assign(static_cast<std::size_t>(ranks) + 1, 0);
    Index prev = 0;  // the previous cut, in chunks
    for (int r = 1; r < ranks; ++r) {
        const double target = total * r / ranks;
        // Leave at least one chunk to this rank and to each of the ranks after it.
        const Index lo = prev + 1, hi = chunks - (ranks - r);
        Index c = static_cast<Index>(std::lower_bound(prefix.begin() + lo, prefix.begin() + hi + 1, target) - prefix.begin());
        c = std::min(c, hi);
        if (c > lo && target - prefix[static_cast<std::size_t>(c) - 1] < prefix[static_cast<std::size_t>(c)] - target) --c;
        p.cuts[static_cast<std::size_t>(r)] = c * grain;
        prev = c;
    }
    p.cuts.back() = n;
    return p;
}

Balance balance(const Partition& p, std::span<const double> load) {
    Balance b;
    double total = 0;
    for (int r = 0; r < p.ranks(); ++r) {
        double s = 0;
        for (Index i = p.begin(r); i < p.end(r); ++i) s += load[static_cast<std::size_t>(i)];
        total += s;
        if (s > b.max_load) b = {s, 0, r};
    }
    b.mean_load = p.ranks() > 0 ? total / p.ranks() : 0;
    return b;
}

Balance balance_by_chunks(const Partition& p, std::span<const double> chunk_load, Index grain) {
    Balance b;
    double total = 0;
    for (int r = 0; r < p.ranks(); ++r) {
        double s = 0;
        for (Index c = p.begin(r) / grain; c < (p.end(r) + grain - 1) / grain; ++c) s += chunk_load[static_cast<std::size_t>(c)];
        total += s;
        if (s > b.max_load) b = {s, 0, r};
    }
    b.mean_load = p.ranks() > 0 ? total / p.ranks() : 0;
    return b;
}

bool needs_rebalance(const Partition& p, std::span<const double> load, double threshold) {
    return balance(p, load).imbalance() > threshold;
}

}  // namespace ulsph::comm
