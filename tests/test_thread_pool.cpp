// The thread pool: every chunk runs once, exceptions propagate, reductions are deterministic; exact
// sums (ExactSum), whose bits do not depend on the order or grouping of their terms.
#include "ulsph/exact_sum.hpp"
#include "ulsph/thread_pool.hpp"

#include <doctest/doctest.h>

#include <algorithm>
#include <atomic>
#include <bit>
#include <cmath>
#include <limits>
#include <random>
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

namespace {

/// A reference exact sum (Shewchuk's non-overlapping partials, with the correctly rounded final
/// step as CPython's math.fsum takes it), for finite terms whose partial sums do not overflow.
double reference_sum(const std::vector<double>& terms) {
    std::vector<double> p;
    for (double x : terms) {
        std::size_t k = 0;
        for (double y : p) {
            if (std::abs(x) < std::abs(y)) std::swap(x, y);
            const double hi = x + y, lo = y - (hi - x);
            if (lo != 0.0) p[k++] = lo;
            x = hi;
        }
        p.resize(k);
        p.push_back(x);
    }
    if (p.empty()) return 0.0;
    std::size_t n = p.size();
    double hi = p[--n], lo = 0.0;
    while (n > 0) {
        const double x = hi, y = p[--n];
        hi = x + y;
        lo = y - (hi - x);
        if (lo != 0.0) break;
    }
    // Half-way cases: the partials below decide which way the rounding goes.
    if (n > 0 && ((lo < 0.0 && p[n - 1] < 0.0) || (lo > 0.0 && p[n - 1] > 0.0))) {
        const double y = lo * 2.0, x = hi + y;
        if (y == x - hi) hi = x;
    }
    return hi;
}

double exact(std::initializer_list<double> terms) {
    ExactSum s;
    for (double x : terms) s.add(x);
    return s.value();
}

}  // namespace

TEST_CASE("exact sums: the correctly rounded total, ties to even, subnormals, no overflow in between, non-finite terms") {
    const double tiny = std::numeric_limits<double>::denorm_min(), big = std::numeric_limits<double>::max();
    CHECK(exact({}) == 0.0);
    CHECK(exact({1e100, 1.0, -1e100}) == 1.0);
    CHECK(exact({0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1}) == 1.0);  // a plain sum gives 0.9999999999999999
    CHECK(exact({1.0, std::ldexp(1.0, -53)}) == 1.0);                            // a tie: to the even 1
    CHECK(exact({1.0, std::ldexp(1.0, -53), tiny}) == 1.0 + std::ldexp(1.0, -52));  // just above the tie
    CHECK(exact({1.0 + std::ldexp(1.0, -52), std::ldexp(1.0, -53)}) == 1.0 + std::ldexp(1.0, -51));  // tie, odd: up
    CHECK(exact({-1.0, std::ldexp(1.0, -53)}) == -(1.0 - std::ldexp(1.0, -53)));
    CHECK(exact({tiny, tiny, tiny}) == 3.0 * tiny);
    CHECK(exact({std::numeric_limits<double>::min(), -tiny}) == std::numeric_limits<double>::min() - tiny);
    CHECK(exact({big, big, -big}) == big);
    CHECK(exact({big, big}) == std::numeric_limits<double>::infinity());
    CHECK(exact({-big, -big}) == -std::numeric_limits<double>::infinity());
    CHECK(std::isnan(exact({1.0, std::nan("")})));
    CHECK(std::isnan(exact({std::numeric_limits<double>::infinity(), -std::numeric_limits<double>::infinity()})));
    CHECK(exact({2.0, std::numeric_limits<double>::infinity()}) == std::numeric_limits<double>::infinity());
}

TEST_CASE("exact sums: bitwise the reference's on random terms, in any order and grouping, at any thread count") {
    std::mt19937_64 rng(7);
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    std::uniform_int_distribution<int> exponent(-60, 60);
    for (int trial = 0; trial < 20; ++trial) {
        std::vector<double> v(5000 + 37 * static_cast<std::size_t>(trial));
        for (double& x : v) x = std::ldexp(u(rng), exponent(rng));
        const double want = reference_sum(v);
        ExactSum forward, backward;
        for (double x : v) forward.add(x);
        for (auto it = v.rbegin(); it != v.rend(); ++it) backward.add(*it);
        CHECK(forward.value() == want);
        CHECK(std::bit_cast<std::uint64_t>(backward.value()) == std::bit_cast<std::uint64_t>(want));
        for (int threads : {1, 3}) {
            ThreadPool pool(threads);
            const ExactSum grouped = pool.reduce<ExactSum>(
                static_cast<Index>(v.size()), ExactSum{},
                [&](Index b, Index e) {
                    ExactSum s;
                    for (Index i = b; i < e; ++i) s.add(v[static_cast<std::size_t>(i)]);
                    return s;
                },
                [](ExactSum a, const ExactSum& b) { return a += b; }, 61);
            CHECK(std::bit_cast<std::uint64_t>(grouped.value()) == std::bit_cast<std::uint64_t>(want));
        }
    }
    // Many terms of one sign push the digits past a normalization (a billion adds would; here
    // the words are summed as integers, as over processes).
    ExactSum a, b;
    for (int k = 0; k < 1000; ++k) a.add(1.0 + std::ldexp(1.0, -40) * k);
    const auto w = a.words();
    std::vector<std::int64_t> twice(w.begin(), w.end());
    for (auto& x : twice) x *= 2;
    std::copy(twice.begin(), twice.end(), b.words().begin());
    b.words_changed();
    CHECK(b.value() == 2.0 * a.value());
}
