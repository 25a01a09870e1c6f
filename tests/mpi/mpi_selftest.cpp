// Run under mpirun by ctest (tests/CMakeLists.txt, with a timeout): the pieces that make a
// distributed run's bits independent of the rank count, checked on the ranks themselves.
//  * Every rank computes the same partition from the same loads.
//  * ulsph::ordered_reduce of each rank's chunk partials gives, bit for bit, the thread pool's
//    reduction on one process (floating-point sums that change with any other order).
//  * A failure on one rank reaches every rank (Communicator::any).
// Exits 0 when every check holds on every rank; rank 0 prints one line per check.
#include "ulsph/comm/communicator.hpp"
#include "ulsph/comm/partition.hpp"
#include "ulsph/thread_pool.hpp"

#include <cmath>
#include <cstdio>
#include <cstring>
#include <exception>
#include <random>
#include <vector>

using namespace ulsph;

namespace {

struct Sums {
    double a = 0, b = 0, c = 0;
};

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
        const Index grain = ThreadPool::default_grain;
        const Index n = 100003;
        std::mt19937_64 rng(42);
        std::uniform_real_distribution<double> u(-1.0, 1.0);
        std::vector<double> v(static_cast<std::size_t>(n)), load(static_cast<std::size_t>(n));
        for (Index i = 0; i < n; ++i) {
            // Values over 24 binary orders of magnitude: any other summation order changes the bits.
            v[static_cast<std::size_t>(i)] = u(rng) * std::ldexp(1.0, static_cast<int>(i % 25) - 12);
            load[static_cast<std::size_t>(i)] = 30.0 + 50.0 * std::abs(u(rng));
        }

        const comm::Partition p = comm::partition_by_load(load, world.size(), grain);
        const std::vector<char> cuts = world.allgather_bytes(p.cuts.data(), p.cuts.size() * sizeof(Index));
        bool same = true;
        for (int r = 0; r < world.size(); ++r)
            same = same && std::memcmp(cuts.data() + r * p.cuts.size() * sizeof(Index), p.cuts.data(),
                                       p.cuts.size() * sizeof(Index)) == 0;
        expect(world, same, "every rank computes the same partition");

        // One process: the pool's reduction over all n at 2 threads.
        ThreadPool pool(2);
        auto partial = [&](Index b, Index e) {
            Sums s;
            for (Index i = b; i < e; ++i) {
                const double x = v[static_cast<std::size_t>(i)];
                s.a += x;
                s.b += x * x;
                s.c += x * static_cast<double>(i);
            }
            return s;
        };
        auto combine = [](Sums acc, Sums s) { return Sums{acc.a + s.a, acc.b + s.b, acc.c + s.c}; };
        const Sums whole = pool.reduce<Sums>(n, Sums{}, partial, combine);

        // This rank: the partials of its own chunks, then the ordered reduction over the ranks.
        std::vector<Sums> mine;
        for (Index b = p.begin(world.rank()); b < p.end(world.rank()); b += grain)
            mine.push_back(partial(b, std::min(b + grain, p.end(world.rank()))));
        comm::MpiDistribution dist(world);
        const Sums spread = ordered_reduce(dist, mine, Sums{}, combine);
        expect(world, std::memcmp(&whole, &spread, sizeof(Sums)) == 0,
               "ordered_reduce over the ranks' chunks is bitwise the one-process reduction");

        // The plain sum of per-rank totals is another order: on more than one rank it differs, which is
        // why ordered_reduce exists (checked so that the test above cannot pass vacuously).
        if (world.size() > 1) {
            double rank_total = 0;
            for (const Sums& s : mine) rank_total += s.a;
            double naive = 0;
            MPI_Allreduce(&rank_total, &naive, 1, MPI_DOUBLE, MPI_SUM, world.get());
            expect(world, naive != whole.a || world.size() == 1,
                   "a sum of per-rank totals differs in its bits (the check above is not vacuous)");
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
