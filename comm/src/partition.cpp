#include "ulsph/comm/partition.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

namespace ulsph::comm {

int Partition::owner(const Cell& c) const {
    int k = 0;
    while (nodes[static_cast<std::size_t>(k)].axis >= 0) {
        const Node& n = nodes[static_cast<std::size_t>(k)];
        k = c[static_cast<std::size_t>(n.axis)] < n.cut ? n.below : n.above;
    }
    return nodes[static_cast<std::size_t>(k)].rank;
}

Partition bisect(int D, const std::array<Index, 3>& dims, std::span<const Cell> cells, std::span<const std::int64_t> loads,
                 int ranks, const RankSum& sum) {
    if (ranks < 1) throw std::invalid_argument("partition: the rank count is " + std::to_string(ranks) + ", expected at least 1");
    if (cells.size() != loads.size()) throw std::invalid_argument("partition: one load per cell, please");
    // The boxes still to cut, level by level (every rank takes part in every level's one sum).
    struct Group {
        std::array<Cell, 2> box;
        int first, last;  ///< ranks [first, last)
        int node;
    };
    const std::array<Cell, 2> grid{Cell{0, 0, 0}, Cell{dims[0], D > 1 ? dims[1] : 1, D > 2 ? dims[2] : 1}};
    Partition p;
    p.boxes.assign(static_cast<std::size_t>(ranks), grid);
    p.nodes.push_back({});
    if (ranks == 1) {
        p.nodes[0].rank = 0;
        return p;
    }
    std::vector<Group> open{{grid, 0, ranks, 0}};
    std::vector<Cell> held(cells.begin(), cells.end());
    std::vector<std::int64_t> load(loads.begin(), loads.end());
    std::vector<int> group_of(held.size(), 0);  // each particle's group of the current level
    while (!open.empty()) {
        // The cut axis of each group: its longest (the last of equals: the order's slowest axis).
        std::vector<int> axis(open.size());
        std::vector<std::size_t> offset(open.size() + 1, 0);
        for (std::size_t g = 0; g < open.size(); ++g) {
            const auto& box = open[g].box;
            int best = 0;
            for (int a = 1; a < D; ++a)
                if (box[1][a] - box[0][a] >= box[1][best] - box[0][best]) best = a;
            axis[g] = best;
            offset[g + 1] = offset[g] + static_cast<std::size_t>(box[1][best] - box[0][best]);
        }
        // Each group's load per layer of cells along its axis, summed over the ranks (integers: exact).
        std::vector<std::int64_t> layers(offset.back(), 0);
        for (std::size_t k = 0; k < held.size(); ++k) {
            const auto g = static_cast<std::size_t>(group_of[k]);
            const auto a = static_cast<std::size_t>(axis[g]);
            layers[offset[g] + static_cast<std::size_t>(held[k][a] - open[g].box[0][a])] += load[k];
        }
        if (sum) sum(layers);
        std::vector<Group> next;
        std::vector<int> renumber(2 * open.size(), -1);  // a side's group in the next level (-1: settled)
        for (std::size_t g = 0; g < open.size(); ++g) {
            const Group G = open[g];
            const auto a = static_cast<std::size_t>(axis[g]);
            const Index lo = G.box[0][a], hi = G.box[1][a];
            const int split = G.first + (G.last - G.first) / 2;
            const auto layer = [&](Index c) { return layers[offset[g] + static_cast<std::size_t>(c - lo)]; };
            if (hi - lo < 2)
                throw std::invalid_argument("partition: a part for " + std::to_string(G.last - G.first) +
                                            " ranks is one layer of cells thick along its longest axis: the body is "
                                            "too small for " + std::to_string(ranks) + " ranks (use fewer)");
            std::int64_t total = 0;
            for (Index c = lo; c < hi; ++c) total += layer(c);
            const double target = static_cast<double>(total) * (split - G.first) / (G.last - G.first);
            // The cut nearest the target, with at least one layer on each side (the lowest on ties).
            Index cut = lo + 1;
            double miss = std::numeric_limits<double>::infinity();
            std::int64_t below = 0, below_cut = 0;
            for (Index c = lo + 1; c < hi; ++c) {
                below += layer(c - 1);
                if (const double m = std::abs(static_cast<double>(below) - target); m < miss) miss = m, cut = c, below_cut = below;
            }
            if (below_cut == 0 || below_cut == total)
                throw std::invalid_argument("partition: a part for " + std::to_string(G.last - G.first) +
                                            " ranks cannot be cut with particles on both sides: the body is too small "
                                            "for " + std::to_string(ranks) + " ranks (use fewer)");
            p.nodes[static_cast<std::size_t>(G.node)].axis = axis[g];
            p.nodes[static_cast<std::size_t>(G.node)].cut = cut;
            for (int side = 0; side < 2; ++side) {
                std::array<Cell, 2> box = G.box;
                box[side == 0 ? 1 : 0][a] = cut;
                const int first = side == 0 ? G.first : split, last = side == 0 ? split : G.last;
                const int child = static_cast<int>(p.nodes.size());
                p.nodes.push_back({});
                if (side == 0)
                    p.nodes[static_cast<std::size_t>(G.node)].below = child;
                else
                    p.nodes[static_cast<std::size_t>(G.node)].above = child;
                if (last - first == 1) {
                    p.nodes[static_cast<std::size_t>(child)].rank = first;
                    p.boxes[static_cast<std::size_t>(first)] = box;
                } else {
                    renumber[2 * g + static_cast<std::size_t>(side)] = static_cast<int>(next.size());
                    next.push_back({box, first, last, child});
                }
            }
        }
        // The particles of the groups still open go on to the next level.
        std::size_t kept = 0;
        for (std::size_t k = 0; k < held.size(); ++k) {
            const auto g = static_cast<std::size_t>(group_of[k]);
            const Partition::Node& n = p.nodes[static_cast<std::size_t>(open[g].node)];
            const int side = held[k][static_cast<std::size_t>(n.axis)] < n.cut ? 0 : 1;
            const int to = renumber[2 * g + static_cast<std::size_t>(side)];
            if (to < 0) continue;
            held[kept] = held[k], load[kept] = load[k], group_of[kept] = to;
            ++kept;
        }
        held.resize(kept), load.resize(kept), group_of.resize(kept);
        open = std::move(next);
    }
    return p;
}

Balance balance(std::span<const double> rank_loads) {
    Balance b;
    double total = 0;
    for (std::size_t r = 0; r < rank_loads.size(); ++r) {
        total += rank_loads[r];
        if (rank_loads[r] > b.max_load) b = {rank_loads[r], 0, static_cast<int>(r)};
    }
    b.mean_load = rank_loads.empty() ? 0 : total / static_cast<double>(rank_loads.size());
    return b;
}

}  // namespace ulsph::comm
