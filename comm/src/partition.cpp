#include "ulsph/comm/partition.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

namespace ulsph::comm {

namespace {

/// The cell's place in its layer along `axis` of the box: its other coordinates, lexicographic
/// with the highest axis slowest (as the engine's order numbers cells).
Index in_layer(const Cell& c, int axis, const std::array<Cell, 2>& box) {
    Index k = 0;
    for (int a = 2; a >= 0; --a)
        if (a != axis) k = k * (box[1][a] - box[0][a]) + (c[static_cast<std::size_t>(a)] - box[0][a]);
    return k;
}

}  // namespace

int Partition::owner(const Cell& c) const {
    int k = 0;
    while (nodes[static_cast<std::size_t>(k)].axis >= 0) {
        const Node& n = nodes[static_cast<std::size_t>(k)];
        const Index v = c[static_cast<std::size_t>(n.axis)];
        const bool below = v < n.cut || (v == n.cut && in_layer(c, n.axis, n.box) < n.split);
        k = below ? n.below : n.above;
    }
    return nodes[static_cast<std::size_t>(k)].rank;
}

Partition bisect(int D, const std::array<Index, 3>& dims, std::span<const Cell> cells, std::span<const std::int64_t> loads,
                 int ranks, const RankSum& sum) {
    if (ranks < 1) throw std::invalid_argument("partition: the rank count is " + std::to_string(ranks) + ", expected at least 1");
    if (cells.size() != loads.size()) throw std::invalid_argument("partition: one load per cell, please");
    // The regions still to cut, level by level (every rank takes part in every level's sums).
    // A region is its bounding box (of cells) and the particles in it, whose group they know.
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
    const auto size = [](const std::array<Cell, 2>& b, int a) { return static_cast<std::size_t>(b[1][a] - b[0][a]); };
    while (!open.empty()) {
        const std::size_t G = open.size();
        // Each group's axis: its box's longest (the last of equals: the order's slowest axis).
        std::vector<int> axis(G);
        std::vector<std::size_t> offset(G + 1, 0);
        for (std::size_t g = 0; g < G; ++g) {
            int best = 0;
            for (int a = 1; a < D; ++a)
                if (size(open[g].box, a) >= size(open[g].box, best)) best = a;
            axis[g] = best;
            offset[g + 1] = offset[g] + size(open[g].box, best);
        }
        // The load per layer of cells along the axis, summed over the ranks (integers: exact).
        std::vector<std::int64_t> layers(offset.back(), 0);
        for (std::size_t k = 0; k < held.size(); ++k) {
            const auto g = static_cast<std::size_t>(group_of[k]);
            const auto a = static_cast<std::size_t>(axis[g]);
            layers[offset[g] + static_cast<std::size_t>(held[k][a] - open[g].box[0][a])] += load[k];
        }
        if (sum) sum(layers);
        // The layer the cut goes through: the lower part up to it is below the group's share (the
        // lower half of its ranks); then, cell by cell within that layer, the load closest to it.
        std::vector<Index> layer(G);
        std::vector<std::int64_t> total(G, 0), before(G, 0);
        std::vector<double> target(G);
        std::vector<std::size_t> cross(G + 1, 0);
        for (std::size_t g = 0; g < G; ++g) {
            const Group& q = open[g];
            const auto a = static_cast<std::size_t>(axis[g]);
            for (std::size_t c = 0; c < size(q.box, axis[g]); ++c) total[g] += layers[offset[g] + c];
            const int split = q.first + (q.last - q.first) / 2;
            target[g] = static_cast<double>(total[g]) * (split - q.first) / (q.last - q.first);
            Index c = q.box[0][a];
            std::int64_t below = 0;
            while (c + 1 < q.box[1][a] && static_cast<double>(below + layers[offset[g] + static_cast<std::size_t>(c - q.box[0][a])]) <= target[g])
                below += layers[offset[g] + static_cast<std::size_t>(c - q.box[0][a])], ++c;
            layer[g] = c;
            before[g] = below;
            std::size_t n = 1;
            for (int b = 0; b < 3; ++b)
                if (b != axis[g]) n *= size(q.box, b);
            cross[g + 1] = cross[g] + n;
        }
        std::vector<std::int64_t> cut_layer(cross.back(), 0);
        for (std::size_t k = 0; k < held.size(); ++k) {
            const auto g = static_cast<std::size_t>(group_of[k]);
            if (held[k][static_cast<std::size_t>(axis[g])] == layer[g])
                cut_layer[cross[g] + static_cast<std::size_t>(in_layer(held[k], axis[g], open[g].box))] += load[k];
        }
        if (sum) sum(cut_layer);
        std::vector<Group> next;
        std::vector<int> renumber(2 * G, -1);  // a side's group in the next level (-1: settled)
        for (std::size_t g = 0; g < G; ++g) {
            const Group q = open[g];
            const auto a = static_cast<std::size_t>(axis[g]);
            const int split = q.first + (q.last - q.first) / 2;
            Index k = 0;
            std::int64_t below = before[g], best_below = below;
            double miss = std::abs(static_cast<double>(below) - target[g]);
            for (std::size_t c = 0; c < cross[g + 1] - cross[g]; ++c) {
                below += cut_layer[cross[g] + c];
                if (const double m = std::abs(static_cast<double>(below) - target[g]); m < miss)
                    miss = m, k = static_cast<Index>(c) + 1, best_below = below;
            }
            if (best_below <= 0 || best_below >= total[g])
                throw std::invalid_argument("partition: a part for " + std::to_string(q.last - q.first) +
                                            " ranks cannot be cut with particles on both sides: the body is too small "
                                            "for " + std::to_string(ranks) + " ranks (use fewer)");
            Partition::Node& n = p.nodes[static_cast<std::size_t>(q.node)];
            n.axis = axis[g];
            n.cut = layer[g];
            n.split = k;
            n.box = q.box;
            for (int side = 0; side < 2; ++side) {
                // The side's bounding box: the cut layer belongs to both when it is split.
                std::array<Cell, 2> box = q.box;
                if (side == 0)
                    box[1][a] = layer[g] + (k > 0 ? 1 : 0);
                else
                    box[0][a] = layer[g] + (k == static_cast<Index>(cross[g + 1] - cross[g]) ? 1 : 0);
                const int first = side == 0 ? q.first : split, last = side == 0 ? split : q.last;
                const int child = static_cast<int>(p.nodes.size());
                p.nodes.push_back({});
                if (side == 0)
                    p.nodes[static_cast<std::size_t>(q.node)].below = child;
                else
                    p.nodes[static_cast<std::size_t>(q.node)].above = child;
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
            const Index v = held[k][static_cast<std::size_t>(n.axis)];
            const bool lower = v < n.cut || (v == n.cut && in_layer(held[k], n.axis, n.box) < n.split);
            const int to = renumber[2 * g + (lower ? 0 : 1)];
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
