// The partition over ranks (comm/partition.hpp): contiguous runs of the particle order cut at
// chunk boundaries, balanced by load, deterministic, with clear errors.
#include "ulsph/comm/partition.hpp"

#include <doctest/doctest.h>

#include <numeric>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

using namespace ulsph;
using namespace ulsph::comm;

namespace {

void check_well_formed(const Partition& p, Index n, int ranks, Index grain) {
    REQUIRE(p.ranks() == ranks);
    CHECK(p.cuts.front() == 0);
    CHECK(p.cuts.back() == n);
    for (int r = 0; r < ranks; ++r) {
        CHECK(p.size(r) > 0);
        if (r > 0) CHECK(p.begin(r) % grain == 0);
        for (Index i : {p.begin(r), p.end(r) - 1}) CHECK(p.owner(i) == r);
    }
}

}  // namespace

TEST_CASE("equal loads give parts within one chunk of an equal share") {
    const Index grain = 256;
    for (Index n : {Index(256), Index(1000), Index(10000), Index(128001)})
        for (int ranks : {1, 2, 3, 7}) {
            if ((n + grain - 1) / grain < ranks) continue;
            const std::vector<double> load(static_cast<std::size_t>(n), 1.0);
            const Partition p = partition_by_load(load, ranks, grain);
            check_well_formed(p, n, ranks, grain);
            for (int r = 0; r < ranks; ++r) CHECK(std::abs(double(p.size(r)) - double(n) / ranks) <= grain);
        }
}

TEST_CASE("a heavier region gets fewer particles and the imbalance stays within a chunk's load") {
    // The first third of the particles have 4 times the neighbours of the rest.
    const Index n = 30000, grain = 256;
    std::vector<double> load(static_cast<std::size_t>(n));
    for (Index i = 0; i < n; ++i) load[static_cast<std::size_t>(i)] = i < n / 3 ? 4 * 60.0 + 8 : 60.0 + 8;
    const Partition p = partition_by_load(load, 2, grain);
    check_well_formed(p, n, 2, grain);
    CHECK(p.size(0) < p.size(1));
    const Balance b = balance(p, load);
    // One chunk of the heaviest particles over the mean share bounds the imbalance.
    CHECK(b.imbalance() <= grain * load[0] / b.mean_load);
    // Cutting by counts alone would be far worse.
    Partition by_count{{0, n / 2 / grain * grain, n}};
    CHECK(balance(by_count, load).imbalance() > 5 * b.imbalance());
    CHECK(needs_rebalance(by_count, load, 0.05));
    CHECK_FALSE(needs_rebalance(p, load, 0.05));
}

TEST_CASE("the cuts depend only on the loads, the rank count and the grain") {
    std::mt19937_64 rng(7);
    std::uniform_real_distribution<double> u(10.0, 200.0);
    std::vector<double> load(50000);
    for (double& l : load) l = u(rng);
    const Partition a = partition_by_load(load, 3, 256), b = partition_by_load(load, 3, 256);
    CHECK(a.cuts == b.cuts);
    check_well_formed(a, 50000, 3, 256);
}

TEST_CASE("pair_loads counts each particle's neighbours plus its own cost") {
    const std::vector<Index> offsets{0, 3, 3, 10};
    const std::vector<double> l = pair_loads(offsets, 8.0);
    CHECK(l == std::vector<double>{11.0, 8.0, 15.0});
}

TEST_CASE("too few chunks for the ranks, a bad load or a bad rank count are refused with the reason") {
    const std::vector<double> load(600, 1.0);
    try {
        (void)partition_by_load(load, 4, 256);
        FAIL("expected an error");
    } catch (const std::invalid_argument& e) {
        const std::string m = e.what();
        CHECK(m.find("600 particles make 3 chunks of 256") != std::string::npos);
        CHECK(m.find("use at most 3 ranks") != std::string::npos);
    }
    std::vector<double> bad(600, 1.0);
    bad[417] = -1.0;
    CHECK_THROWS_WITH_AS((void)partition_by_load(bad, 2, 256), doctest::Contains("particle 417"), std::invalid_argument);
    CHECK_THROWS_AS((void)partition_by_load(load, 0, 256), std::invalid_argument);
}
