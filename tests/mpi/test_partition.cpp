// The partition over ranks (comm/partition.hpp): recursive coordinate bisection of cells by load,
// boxes that tile the grid, balanced, compact, deterministic, with clear errors. On one process
// (the sum over ranks is the identity), as every rank computes it from the summed loads.
#include "ulsph/comm/partition.hpp"

#include <doctest/doctest.h>

#include <random>
#include <stdexcept>
#include <string>
#include <vector>

using namespace ulsph;
using namespace ulsph::comm;

namespace {

/// One particle per cell of a grid of dims, with load(cell).
struct Grid {
    std::array<Index, 3> dims;
    std::vector<Cell> cells;
    std::vector<std::int64_t> loads;
    template <class Load>
    Grid(std::array<Index, 3> d, Load&& load) : dims(d) {
        for (Index k = 0; k < d[2]; ++k)
            for (Index j = 0; j < d[1]; ++j)
                for (Index i = 0; i < d[0]; ++i) {
                    cells.push_back({i, j, k});
                    loads.push_back(load(Cell{i, j, k}));
                }
    }
    std::vector<double> rank_loads(const Partition& p) const {
        std::vector<double> out(static_cast<std::size_t>(p.ranks()), 0.0);
        for (std::size_t c = 0; c < cells.size(); ++c) out[static_cast<std::size_t>(p.owner(cells[c]))] += double(loads[c]);
        return out;
    }
};

/// Every cell's owner's bounding box holds it, and every rank owns some cells.
void check_tiles(const Partition& p, const Grid& g) {
    std::vector<int> cells(static_cast<std::size_t>(p.ranks()), 0);
    for (const Cell& c : g.cells) {
        const int r = p.owner(c);
        REQUIRE(r >= 0);
        REQUIRE(r < p.ranks());
        ++cells[static_cast<std::size_t>(r)];
        const auto& b = p.boxes[static_cast<std::size_t>(r)];
        bool in = true;
        for (int a = 0; a < 3; ++a) in = in && c[a] >= b[0][a] && c[a] < b[1][a];
        CHECK(in);
    }
    for (int n : cells) CHECK(n > 0);
}

}  // namespace

TEST_CASE("equal loads give parts within a few cells of an equal share (cuts go through layers), and every rank a part") {
    for (int ranks : {1, 2, 3, 4, 7, 8}) {
        const Grid g({24, 10, 40}, [](const Cell&) { return 1; });
        const Partition p = bisect(3, g.dims, g.cells, g.loads, ranks, {});
        REQUIRE(p.ranks() == ranks);
        check_tiles(p, g);
        const std::vector<double> l = g.rank_loads(p);
        const double share = double(g.cells.size()) / ranks;
        for (double x : l) CHECK(std::abs(x - share) <= 3.0);  // a cell per level of cuts
    }
}

TEST_CASE("the cuts go across the longest extent, so that the parts are compact") {
    // A cube of cells in 8 parts: 8 cubes of half the side, not slabs.
    const Grid g({16, 16, 16}, [](const Cell&) { return 1; });
    const Partition p = bisect(3, g.dims, g.cells, g.loads, 8, {});
    for (const auto& b : p.boxes)
        for (int a = 0; a < 3; ++a) CHECK(b[1][a] - b[0][a] == 8);
    // A long bar (the cylinder) in 4 parts: 4 slabs across it.
    const Grid bar({6, 6, 64}, [](const Cell&) { return 1; });
    const Partition q = bisect(3, bar.dims, bar.cells, bar.loads, 4, {});
    for (const auto& b : q.boxes) CHECK((b[1][0] - b[0][0] == 6 && b[1][1] - b[0][1] == 6 && b[1][2] - b[0][2] == 16));
}

TEST_CASE("a heavier region gets fewer cells, and the balance is far better than by counts") {
    const Grid g({8, 8, 60}, [](const Cell& c) { return c[2] < 20 ? 4 * 60 + 8 : 60 + 8; });
    const Partition p = bisect(3, g.dims, g.cells, g.loads, 2, {});
    const Balance b = balance(g.rank_loads(p));
    CHECK(b.imbalance() <= (4 * 60 + 8) / b.mean_load);  // a cell of the heavy region
    CHECK(p.boxes[0][1][2] < 30);  // the cut below the middle of the bar
    const Grid counts({8, 8, 60}, [](const Cell&) { return 1; });
    const Partition by_count = bisect(3, counts.dims, counts.cells, counts.loads, 2, {});
    CHECK(balance(g.rank_loads(by_count)).imbalance() > 5 * b.imbalance());
}

TEST_CASE("the cuts depend only on the loads and the rank count, not on how the particles are listed") {
    std::mt19937_64 rng(7);
    std::uniform_int_distribution<std::int64_t> u(10, 200);
    Grid g({20, 12, 30}, [&](const Cell&) { return u(rng); });
    const Partition a = bisect(3, g.dims, g.cells, g.loads, 5, {});
    // The same particles in reverse order, each load split over two particles of its cell.
    std::vector<Cell> cells;
    std::vector<std::int64_t> loads;
    for (std::size_t k = g.cells.size(); k-- > 0;) {
        cells.push_back(g.cells[k]), loads.push_back(g.loads[k] / 2);
        cells.push_back(g.cells[k]), loads.push_back(g.loads[k] - g.loads[k] / 2);
    }
    const Partition b = bisect(3, g.dims, cells, loads, 5, {});
    REQUIRE(a.nodes.size() == b.nodes.size());
    for (std::size_t k = 0; k < a.nodes.size(); ++k) {
        CHECK(a.nodes[k].axis == b.nodes[k].axis);
        CHECK(a.nodes[k].cut == b.nodes[k].cut);
        CHECK(a.nodes[k].rank == b.nodes[k].rank);
    }
    check_tiles(a, g);
}

TEST_CASE("a body too small for the ranks, or a bad rank count, is refused with the reason") {
    const Grid g({3, 1, 1}, [](const Cell&) { return 1; });
    try {
        (void)bisect(3, g.dims, g.cells, g.loads, 4, {});
        FAIL("expected an error");
    } catch (const std::invalid_argument& e) {
        CHECK(std::string(e.what()).find("too small for 4 ranks") != std::string::npos);
    }
    (void)bisect(3, g.dims, g.cells, g.loads, 3, {});  // one cell each
    CHECK_THROWS_AS((void)bisect(3, g.dims, g.cells, g.loads, 0, {}), std::invalid_argument);
    // Two layers, but every particle in one of them: no cut leaves particles on both sides.
    const Grid half({2, 1, 1}, [](const Cell& c) { return c[0] == 0 ? 1 : 0; });
    CHECK_THROWS_WITH_AS((void)bisect(3, half.dims, half.cells, half.loads, 2, {}), doctest::Contains("both sides"),
                         std::invalid_argument);
}

TEST_CASE("the balance names the busiest rank and its excess over the mean") {
    const Balance b = balance(std::vector<double>{10.0, 14.0, 12.0});
    CHECK(b.busiest == 1);
    CHECK(b.mean_load == doctest::Approx(12.0));
    CHECK(b.imbalance() == doctest::Approx(14.0 / 12.0 - 1.0));
}
