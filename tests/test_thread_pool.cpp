// The thread pool: every chunk runs once, exceptions propagate, reductions are deterministic.
#include "ulsph/thread_pool.hpp"

#include <doctest/doctest.h>

#include <atomic>
#include <cstring>
#include <stdexcept>
#include <string>
#include <vector>

using namespace ulsph;

TEST_CASE("for_ranges covers every index exactly once") {
    for (int threads : {1, 2, 4}) {
        ThreadPool pool(threads);
        CHECK(pool.threads() == threads);
        for (Index n : {0, 1, 255, 256, 257, 10000}) {
            std::vector<std::atomic<int>> hits(static_cast<std::size_t>(n));
            for (int rep = 0; rep < 3; ++rep)
                pool.for_ranges(n, [&](Index b, Index e) {
                    for (Index i = b; i < e; ++i) hits[static_cast<std::size_t>(i)]++;
                });
            for (auto& h : hits) CHECK(h.load() == 3);
        }
    }
}

TEST_CASE("a reduction of floating-point values is bitwise identical at 1, 2 and 3 threads") {
    std::vector<double> v(100003);
    for (std::size_t i = 0; i < v.size(); ++i) v[i] = 1.0 / double(i + 1) * (i % 3 ? 1.0 : -1e3);
    auto sum = [&](int threads) {
        ThreadPool pool(threads);
        return pool.reduce<double>(
            static_cast<Index>(v.size()), 0.0,
            [&](Index b, Index e) {
                double s = 0.0;
                for (Index i = b; i < e; ++i) s += v[static_cast<std::size_t>(i)];
                return s;
            },
            [](double a, double b) { return a + b; });
    };
    const double s1 = sum(1), s2 = sum(2), s3 = sum(3);
    CHECK(std::memcmp(&s1, &s2, sizeof(double)) == 0);
    CHECK(std::memcmp(&s1, &s3, sizeof(double)) == 0);
}

TEST_CASE("an exception in a chunk reaches the caller and the pool stays usable") {
    ThreadPool pool(2);
    CHECK_THROWS_AS(pool.for_ranges(5000,
                                    [](Index b, Index) {
                                        if (b == 1024) throw std::runtime_error("boom");
                                    }),
                    std::runtime_error);
    std::atomic<Index> count{0};
    pool.for_ranges(5000, [&](Index b, Index e) { count += e - b; });
    CHECK(count.load() == 5000);
}

TEST_CASE("the exception rethrown is that of the lowest failing chunk, whichever thread ran it") {
    for (int threads : {1, 2, 3}) {
        ThreadPool pool(threads);
        for (int rep = 0; rep < 20; ++rep) {
            try {
                pool.for_ranges(256 * 40, [](Index b, Index) {
                    if (b / 256 == 7 || b / 256 == 31) throw std::runtime_error(std::to_string(b / 256));
                });
                FAIL("no exception");
            } catch (const std::runtime_error& e) {
                CHECK(std::string(e.what()) == "7");
            }
        }
    }
}

TEST_CASE("many short loops in a row: every chunk of every loop runs once, with the loop's own body") {
    // Back-to-back loops are where a late worker could run a chunk of the next loop with the
    // previous body: each loop writes its own number, and every slot must hold it afterwards.
    for (int threads : {2, 3}) {
        ThreadPool pool(threads);
        std::vector<Index> slot(256 * 5, -1);
        for (Index loop = 0; loop < 20000; ++loop) {
            const Index n = 256 * (1 + loop % 5);
            pool.for_ranges(n, [&, loop](Index b, Index e) {
                for (Index i = b; i < e; ++i) slot[static_cast<std::size_t>(i)] = loop;
            });
            const Index s = pool.reduce<Index>(n, 0, [&](Index b, Index e) {
                Index c = 0;
                for (Index i = b; i < e; ++i) c += slot[static_cast<std::size_t>(i)] == loop;
                return c;
            }, [](Index a, Index b) { return a + b; });
            REQUIRE(s == n);
        }
    }
}

TEST_CASE("a reduction over a type that is not trivially copyable combines in chunk order") {
    ThreadPool pool(2);
    const std::string joined = pool.reduce<std::string>(
        256 * 12, std::string(), [](Index b, Index) { return std::to_string(b / 256) + ","; },
        [](std::string acc, const std::string& part) { return acc + part; });
    CHECK(joined == "0,1,2,3,4,5,6,7,8,9,10,11,");
}
