// Run under mpirun by ctest (tests/CMakeLists.txt, with a timeout): the pieces that make a
// distributed run's bits independent of the rank count, checked on the ranks themselves.
//  * Every rank computes, from its share of the particles' loads, the bisection one process
//    computes from all of them.
//  * Exact sums (ExactSum) of each rank's share of the terms, added over the ranks, give bit for
//    bit the one-process sum (floating-point sums that a plain sum changes with any other order).
//  * A failure on one rank reaches every rank (Communicator::any).
// Exits 0 when every check holds on every rank; rank 0 prints one line per check.
#include "ulsph/comm/communicator.hpp"
#include "ulsph/comm/halo.hpp"
#include "ulsph/comm/partition.hpp"
#include "ulsph/thread_pool.hpp"

#include <array>
#include <bit>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <exception>
#include <random>
#include <vector>

using namespace ulsph;

namespace {

int failures = 0;

void expect(const comm::Communicator& w, bool ok, const char* what) {
    const bool all_ok = !w.any(!ok);
    if (w.rank() == 0) std::printf("%s: %s\n", all_ok ? "ok  " : "FAIL", what);
    if (!all_ok) ++failures;
}

}  // namespace

int main(int argc, char** argv) {
    try {
        comm::Session session(&argc, &argv);
        const comm::Communicator world;
        const Index n = 100003;
        std::mt19937_64 rng(42);
        std::uniform_real_distribution<double> u(-1.0, 1.0);
        std::uniform_int_distribution<Index> cell(0, 29);
        std::vector<double> v(static_cast<std::size_t>(n));
        std::vector<comm::Cell> cells(static_cast<std::size_t>(n));
        std::vector<std::int64_t> load(static_cast<std::size_t>(n));
        for (Index i = 0; i < n; ++i) {
            // Values over 24 binary orders of magnitude: any other summation order changes the bits.
            v[static_cast<std::size_t>(i)] = u(rng) * std::ldexp(1.0, static_cast<int>(i % 25) - 12);
            cells[static_cast<std::size_t>(i)] = {cell(rng), cell(rng) / 2, cell(rng)};
            load[static_cast<std::size_t>(i)] = 30 + static_cast<std::int64_t>(50.0 * std::abs(u(rng)));
        }

        // The bisection from every rank's share of the particles (every size-th one) is the one
        // of all the particles on one process, on every rank.
        std::vector<comm::Cell> my_cells;
        std::vector<std::int64_t> my_loads;
        for (Index i = world.rank(); i < n; i += world.size())
            my_cells.push_back(cells[static_cast<std::size_t>(i)]), my_loads.push_back(load[static_cast<std::size_t>(i)]);
        const comm::Partition p = comm::bisect(3, {30, 15, 30}, my_cells, my_loads, world.size(),
                                               [&](std::span<std::int64_t> x) { world.sum(x); });
        const comm::Partition one = comm::bisect(3, {30, 15, 30}, cells, load, world.size(), {});
        bool same = p.nodes.size() == one.nodes.size();
        for (std::size_t k = 0; same && k < p.nodes.size(); ++k)
            same = p.nodes[k].axis == one.nodes[k].axis && p.nodes[k].cut == one.nodes[k].cut && p.nodes[k].rank == one.nodes[k].rank;
        expect(world, same, "every rank computes the one-process bisection from its share of the loads");

        // One process: the exact sums over all n at 2 threads.
        ThreadPool pool(2);
        using Sums = std::array<ExactSum, 3>;
        auto partial = [&](Index b, Index e) {
            Sums s;
            for (Index i = b; i < e; ++i) {
                const double x = v[static_cast<std::size_t>(i)];
                s[0].add(x);
                s[1].add(x * x);
                s[2].add(x * static_cast<double>(i));
            }
            return s;
        };
        auto combine = [](Sums acc, const Sums& s) {
            for (std::size_t k = 0; k < 3; ++k) acc[k] += s[k];
            return acc;
        };
        Sums whole = pool.reduce<Sums>(n, Sums{}, partial, combine);

        // This rank: an interleaved share of the terms (every size-th particle), in another
        // grouping (chunks of 97), then the sum over the ranks.
        Sums mine{};
        for (Index b = world.rank() * 97; b < n; b += 97 * world.size()) mine = combine(mine, partial(b, std::min(b + 97, n)));
        comm::MpiDistribution dist(world);
        dist.sum(mine);
        bool equal = true;
        for (std::size_t k = 0; k < 3; ++k) equal = equal && std::bit_cast<std::uint64_t>(mine[k].value()) == std::bit_cast<std::uint64_t>(whole[k].value());
        expect(world, equal, "exact sums of the ranks' interleaved shares are bitwise the one-process sums");

        // A plain sum of per-rank totals is another order: on more than one rank it differs from
        // the one-process plain sum (so that the check above cannot pass vacuously).
        if (world.size() > 1) {
            double rank_total = 0, one = 0;
            for (Index b = world.rank() * 97; b < n; b += 97 * world.size())
                for (Index i = b; i < std::min(b + 97, n); ++i) rank_total += v[static_cast<std::size_t>(i)];
            for (Index i = 0; i < n; ++i) one += v[static_cast<std::size_t>(i)];
            double naive = 0;
            MPI_Allreduce(&rank_total, &naive, 1, MPI_DOUBLE, MPI_SUM, world.get());
            expect(world, naive != one, "a plain sum of per-rank totals differs in its bits (the check above is not vacuous)");
        }

        expect(world, world.any(world.rank() == world.size() - 1), "a flag raised on the last rank reaches every rank");
        expect(world, std::abs(world.max(double(world.rank())) - (world.size() - 1)) == 0 && world.min(double(world.rank())) == 0,
               "max and min over the ranks");
        if (world.rank() == 0) std::printf("mpi_selftest: %d ranks, %d failures\n", world.size(), failures);
        return failures == 0 ? 0 : 1;
    } catch (const std::exception& e) {
        std::fprintf(stderr, "mpi_selftest: %s\n", e.what());
        return 1;
    }
}
