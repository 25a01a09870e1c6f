// The cell-list neighbour lists (and visit_neighbours's pairs) equal brute force, on random and
// lattice sets, in 2-D and 3-D.
#include "support.hpp"

#include "ulsph/neighbours.hpp"

#include <doctest/doctest.h>

#include <algorithm>
#include <numbers>
#include <random>

using namespace ulsph;

namespace {

template <int D>
FieldStore<D> points(const std::vector<Vec<D>>& p) {
    FieldStore<D> s;
    s.allocate(Field::Position, static_cast<Index>(p.size()));
    for (std::size_t i = 0; i < p.size(); ++i) s.vec(Field::Position).set(static_cast<Index>(i), p[i]);
    return s;
}

/// Builds the lists with the cell list and with brute force, checks they are equal and
/// symmetric, and returns them.
template <int D>
NeighbourList compare(const std::vector<Vec<D>>& p, double radius, int threads) {
    const FieldStore<D> s = points<D>(p);
    const Index n = static_cast<Index>(p.size());
    ThreadPool pool(threads);
    NeighbourList fast;
    build_neighbours<D>(s.vec(Field::Position), n, radius, pool, fast);
    const NeighbourList ref = brute_force_neighbours<D>(s.vec(Field::Position), n, radius);
    REQUIRE(fast.offsets == ref.offsets);
    REQUIRE(std::equal(ref.indices.begin(), ref.indices.end(), fast.indices.begin()));
    // The lists sorted by the transpose (simd = false) instead of in registers: the same.
    NeighbourList transposed;
    build_neighbours<D>(s.vec(Field::Position), n, radius, pool, transposed, nullptr, false);
    REQUIRE(transposed.offsets == ref.offsets);
    REQUIRE(std::equal(ref.indices.begin(), ref.indices.end(), transposed.indices.begin()));
    // visit_neighbours: the same pairs, for the points it is asked for alone, in ascending i.
    std::vector<std::vector<NeighbourIndex>> seen(static_cast<std::size_t>(n));
    Index last = -1;
    bool ascending = true;
    visit_neighbours<D>(
        s.vec(Field::Position), n, radius, [](Index i) { return i % 3 != 1; },
        [&](Index i, Index j) {
            ascending = ascending && i >= last;
            last = i;
            seen[static_cast<std::size_t>(i)].push_back(static_cast<NeighbourIndex>(j));
        });
    CHECK(ascending);
    for (Index i = 0; i < n; ++i) {
        auto& v = seen[static_cast<std::size_t>(i)];
        std::sort(v.begin(), v.end());
        if (i % 3 == 1)
            REQUIRE(v.empty());
        else
            REQUIRE(std::equal(v.begin(), v.end(), ref.indices.begin() + ref.begin(i), ref.indices.begin() + ref.end(i)));
    }
    // With marked points (every 5th): a point it skips has no marked neighbour, the others have
    // their whole lists.
    std::vector<char> marked(static_cast<std::size_t>(n));
    for (Index i = 0; i < n; ++i) marked[static_cast<std::size_t>(i)] = i % 5 == 0;
    for (auto& v : seen) v.clear();
    visit_neighbours<D>(
        s.vec(Field::Position), n, radius, [](Index) { return true; },
        [&](Index i, Index j) { seen[static_cast<std::size_t>(i)].push_back(static_cast<NeighbourIndex>(j)); },
        marked.data());
    for (Index i = 0; i < n; ++i) {
        auto& v = seen[static_cast<std::size_t>(i)];
        std::sort(v.begin(), v.end());
        const auto b = ref.indices.begin() + ref.begin(i), e = ref.indices.begin() + ref.end(i);
        if (v.empty())
            REQUIRE(std::none_of(b, e, [&](NeighbourIndex j) { return marked[j] != 0; }));
        else
            REQUIRE(std::equal(v.begin(), v.end(), b, e));
    }
    // Symmetric: j in N(i) iff i in N(j).
    for (Index i = 0; i < n; ++i)
        for (Index q = fast.begin(i); q < fast.end(i); ++q) {
            const Index j = fast.indices[static_cast<std::size_t>(q)];
            const auto b = fast.indices.begin() + fast.begin(j), e = fast.indices.begin() + fast.end(j);
            CHECK(std::binary_search(b, e, static_cast<NeighbourIndex>(i)));
        }
    return fast;
}

Index max_neighbours(const NeighbourList& nl) {
    Index m = 0;
    for (Index i = 0; i < nl.particles; ++i) m = std::max(m, nl.end(i) - nl.begin(i));
    return m;
}

/// Mean neighbour count of n uniform random points in a unit box, away from its faces:
/// (n - 1) times the volume of the ball of the given radius.
double bulk_mean(int n, double radius, int D) {
    const double ball = D == 2 ? std::numbers::pi * radius * radius : 4.0 / 3.0 * std::numbers::pi * std::pow(radius, 3);
    return (n - 1) * ball;
}

template <int D>
std::vector<Vec<D>> random_points(int n, double size, unsigned seed) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<double> u(0.0, size);
    std::vector<Vec<D>> p(static_cast<std::size_t>(n));
    for (auto& x : p)
        for (int a = 0; a < D; ++a) x[a] = u(rng);
    return p;
}

}  // namespace

TEST_CASE("neighbour lists equal brute force on random sets") {
    for (int threads : {1, 2}) {
        // Faces lower the mean below the bulk value, by about 2 D radius / size.
        const double m2 = compare<2>(random_points<2>(1500, 1.0, 1), 0.06, threads).mean_neighbours();
        CHECK(m2 < bulk_mean(1500, 0.06, 2));
        CHECK(m2 > (1.0 - 4 * 0.06) * bulk_mean(1500, 0.06, 2));
        const double m3 = compare<3>(random_points<3>(2000, 1.0, 2), 0.13, threads).mean_neighbours();
        CHECK(m3 < bulk_mean(2000, 0.13, 3));
        CHECK(m3 > (1.0 - 6 * 0.13) * bulk_mean(2000, 0.13, 3));
        // A very anisotropic set (a thin rod) exercises the grid size limit.
        auto rod = random_points<3>(800, 1.0, 3);
        for (auto& x : rod) x[0] *= 100.0;
        compare<3>(rod, 0.2, threads);
    }
}

TEST_CASE("neighbour lists equal brute force on lattices, with points on cell boundaries") {
    // Interior counts: lattice offsets k != 0 with |k| < radius / spacing.
    const auto b2 = test::block<2>({30, 20}, 0.1);
    CHECK(max_neighbours(compare<2>(b2.position, 0.26, 2)) == 20);
    // Exactly two spacings: the offsets (2, 0) and (0, 2) sit on the radius, and rounding of
    // k * 0.1 puts some of them inside; both searches must agree on which.
    const Index at_radius = max_neighbours(compare<2>(b2.position, 0.2, 2));
    CHECK(at_radius >= 8);
    CHECK(at_radius <= 12);
    const auto b3 = test::block<3>({12, 10, 9}, 0.1);
    CHECK(max_neighbours(compare<3>(b3.position, 0.26, 2)) == 80);
    compare<3>(test::block<3>({10, 10, 10}, 0.1, 0.3).position, 0.26, 1);
}

TEST_CASE("the particle order is the order of its keys, which a part of the body computes for its own particles") {
    // A plate longer along y than x: the order's last (slowest) axis is y.
    std::vector<Vec<2>> p;
    std::mt19937_64 rng(3);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    for (int k = 0; k < 2000; ++k) p.emplace_back(0.4 * u(rng), 1.3 * u(rng));
    const FieldStore<2> s = points<2>(p);
    const auto order = particle_order<2>(s.vec(Field::Position), 2000, 0.05);
    std::array<double, 2> lo{1e9, 1e9}, hi{-1e9, -1e9};
    for (const auto& x : p)
        for (int a = 0; a < 2; ++a) lo[a] = std::min(lo[a], x[a]), hi[a] = std::max(hi[a], x[a]);
    const ParticleOrder<2> keys(lo, hi, 2000, 0.05);
    CHECK(keys.axis(1) == 1);
    // Three parts, each holding every third particle, sorted by their keys and merged.
    std::vector<std::pair<OrderKey, Index>> merged;
    for (int part = 0; part < 3; ++part)
        for (Index i = part; i < 2000; i += 3) merged.emplace_back(keys.key(p[static_cast<std::size_t>(i)], i), i);
    std::sort(merged.begin(), merged.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
    bool same = true;
    for (std::size_t k = 0; k < merged.size(); ++k) same = same && merged[k].second == order[k];
    CHECK(same);
    // Cells with y slowest, then x; within a cell by index.
    for (std::size_t k = 1; k < order.size(); ++k) {
        const auto a = keys.cell(p[static_cast<std::size_t>(order[k - 1])]), b = keys.cell(p[static_cast<std::size_t>(order[k])]);
        CHECK((a[1] < b[1] || (a[1] == b[1] && (a[0] < b[0] || (a[0] == b[0] && order[k - 1] < order[k])))));
    }
}

TEST_CASE("the particle order is a permutation that groups particles by cell") {
    const auto p = random_points<3>(3000, 1.0, 4);
    const FieldStore<3> s = points<3>(p);
    auto order = particle_order<3>(s.vec(Field::Position), 3000, 0.1);
    REQUIRE(order.size() == 3000);
    auto sorted = order;
    std::sort(sorted.begin(), sorted.end());
    for (Index i = 0; i < 3000; ++i) CHECK(sorted[static_cast<std::size_t>(i)] == i);
    // Consecutive particles in the new order are mostly close: the mean jump is far below the
    // mean distance of random pairs (~0.66).
    double jump = 0.0;
    for (std::size_t k = 1; k < order.size(); ++k)
        jump += (p[static_cast<std::size_t>(order[k])] - p[static_cast<std::size_t>(order[k - 1])]).norm();
    CHECK(jump / 2999.0 < 0.15);
}

TEST_CASE("the Verlet builder gives the exact lists as points move, rebuilding candidates only when needed") {
    auto p = random_points<3>(3000, 1.0, 8);
    FieldStore<3> s = points<3>(p);
    const Index n = 3000;
    const double radius = 0.12;
    ThreadPool pool(2);
    NeighbourBuilder<3> builder(0.25);
    std::mt19937 rng(6);
    std::normal_distribution<double> step(0.0, 1.0);
    for (int round = 0; round < 12; ++round) {
        NeighbourList fast;
        builder.build(std::as_const(s).vec(Field::Position), n, radius, pool, fast);
        const NeighbourList ref = brute_force_neighbours<3>(std::as_const(s).vec(Field::Position), n, radius);
        REQUIRE(fast.offsets == ref.offsets);
        REQUIRE(std::equal(ref.indices.begin(), ref.indices.end(), fast.indices.begin()));
        // Small moves for a while, then a large one that must trigger a candidate rebuild.
        const double amp = round == 6 ? 0.05 : 0.002;
        auto x = s.vec(Field::Position);
        for (Index i = 0; i < n; ++i)
            for (int a = 0; a < 3; ++a) x.c[a][i] += amp * step(rng);
    }
    MESSAGE("candidate builds: " << builder.candidate_builds());
    CHECK(builder.candidate_builds() >= 2);
    CHECK(builder.candidate_builds() <= 6);
}

namespace {

void require_equal(const NeighbourList& fast, const NeighbourList& ref) {
    REQUIRE(fast.offsets == ref.offsets);
    REQUIRE(std::equal(ref.indices.begin(), ref.indices.end(), fast.indices.begin()));
}

/// One Verlet build of the points of s, which must give the brute-force lists.
template <int D>
void build_and_check(NeighbourBuilder<D>& builder, const FieldStore<D>& s, Index n, double radius, ThreadPool& pool) {
    NeighbourList fast;
    builder.build(s.vec(Field::Position), n, radius, pool, fast);
    require_equal(fast, brute_force_neighbours<D>(s.vec(Field::Position), n, radius));
}

template <int D>
void check_filter(unsigned seed) {
    auto p = random_points<D>(2000, 1.0, seed);
    // Pairs at about the radius (one coordinate shifted by it) test the rounding at the cutoff.
    for (int k = 0; k < 40; ++k) {
        Vec<D> q = p[static_cast<std::size_t>(k)];
        q[k % D] += 0.125;
        p.push_back(q);
    }
    const FieldStore<D> s = points<D>(p);
    const Index n = static_cast<Index>(p.size());
    const double radius = 0.125;
    for (int threads : {1, 2}) {
        ThreadPool pool(threads);
        NeighbourList candidates, simd, scalar;
        build_neighbours<D>(s.vec(Field::Position), n, 1.3 * radius, pool, candidates);
        FilterScratch scratch;
        filter_neighbours<D>(s.vec(Field::Position), candidates, radius, pool, simd, scratch, true);
        filter_neighbours<D>(s.vec(Field::Position), candidates, radius, pool, scalar, scratch, false);
        const NeighbourList ref = brute_force_neighbours<D>(s.vec(Field::Position), n, radius);
        require_equal(simd, ref);
        require_equal(scalar, ref);
        CHECK(simd.indices.size() == static_cast<std::size_t>(padded_size(ref.pairs())));
    }
}

}  // namespace

TEST_CASE("the SIMD Verlet filter gives the brute-force lists, as the scalar loop does, 2-D and 3-D") {
    check_filter<2>(4);
    check_filter<3>(5);
}

TEST_CASE("a rigid translation by several skins rebuilds no candidates and keeps the exact lists") {
    auto p = random_points<3>(3000, 1.0, 9);
    FieldStore<3> s = points<3>(p);
    const Index n = 3000;
    const double radius = 0.12;  // skin 0.25: candidates rebuilt past a relative move of 0.015
    for (int threads : {1, 2}) {
        CAPTURE(threads);
        FieldStore<3> moving = s;
        ThreadPool pool(threads);
        NeighbourBuilder<3> builder(0.25);
        auto x = moving.vec(Field::Position);
        for (int round = 0; round < 6; ++round) {
            build_and_check<3>(builder, moving, n, radius, pool);
            // Each round moves every point by about 7 skins, 28 in all.
            const Vec<3> t(0.11, -0.09, 0.17);
            for (Index i = 0; i < n; ++i)
                for (int a = 0; a < 3; ++a) x.c[a][i] += t[a];
        }
        CHECK(builder.candidate_builds() == 1);
        // A uniform stretch of 5% moves the points far from the centre by about 0.04 relative to
        // it, more than half the skin (0.015): the candidates are rebuilt.
        for (Index i = 0; i < n; ++i)
            for (int a = 0; a < 3; ++a) x.c[a][i] *= 1.05;
        build_and_check<3>(builder, moving, n, radius, pool);
        CHECK(builder.candidate_builds() == 2);
    }
}

TEST_CASE("two bodies each moved rigidly towards the other rebuild candidates and miss no pair") {
    // Two slabs 2 radii apart (no candidate pair between them at first), moved rigidly towards
    // each other, 0.2 skins each per round: pairs across the gap appear and must all be found.
    std::vector<Vec<2>> p;
    std::mt19937 rng(3);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    for (int k = 0; k < 1500; ++k) p.push_back(Vec<2>(u(rng), 0.5 * u(rng)));
    for (int k = 0; k < 1500; ++k) p.push_back(Vec<2>(u(rng), 0.74 + 0.5 * u(rng)));
    FieldStore<2> s = points<2>(p);
    const Index n = 3000;
    const double radius = 0.12, skin = 0.25;
    ThreadPool pool(2);
    NeighbourBuilder<2> builder(skin);
    auto x = s.vec(Field::Position);
    for (int round = 0; round < 12; ++round) {
        build_and_check<2>(builder, s, n, radius, pool);
        for (Index i = 0; i < n; ++i) x.c[1][i] += (i < 1500 ? 0.2 : -0.2) * skin * radius;
    }
    MESSAGE("candidate builds: " << builder.candidate_builds());
    // |u_i - c| grows by 0.2 skin radius per round and passes half a skin at the third: rounds 0, 3, 6, 9.
    CHECK(builder.candidate_builds() == 4);
}

TEST_CASE("neighbour lists equal brute force on irregular sets: duplicates, clusters, far from the origin, shuffled lattices") {
    for (int threads : {1, 2}) {
        // Coincident points (distance 0 is a neighbour, the point itself is not) and points
        // repeated exactly one radius apart (not neighbours).
        std::vector<Vec<2>> dup;
        for (int k = 0; k < 300; ++k) dup.push_back(Vec<2>(0.01 * (k % 7), 0.05 * (k % 3)));
        for (int k = 0; k < 50; ++k) dup.push_back(Vec<2>(0.06 + 0.01 * (k % 7), 0.0));
        compare<2>(dup, 0.05, threads);
        // Dense clusters in a mostly empty box: large and empty cells side by side.
        auto clusters = random_points<3>(1500, 0.05, 11);
        for (std::size_t k = 0; k < clusters.size(); ++k) clusters[k] += Vec<3>::Constant(0.3 * double(k % 4));
        compare<3>(clusters, 0.02, threads);
        // Far from the origin, where the rounding of the cell geometry is largest.
        auto far = random_points<3>(1200, 1.0, 12);
        for (auto& x : far) x += Vec<3>(1e6, -3e5, 2e4);
        compare<3>(far, 0.15, threads);
        // A lattice in random order: the lists must come out sorted all the same.
        auto lattice = test::block<3>({11, 9, 8}, 0.1).position;
        std::shuffle(lattice.begin(), lattice.end(), std::mt19937(13));
        CHECK(max_neighbours(compare<3>(lattice, 0.26, threads)) == 80);
        auto plane = test::block<2>({40, 30}, 0.1).position;
        std::shuffle(plane.begin(), plane.end(), std::mt19937(14));
        compare<2>(plane, 0.2, threads);
        // Tiny sets.
        compare<2>({}, 0.1, threads);
        compare<2>({Vec<2>(0.0, 0.0)}, 0.1, threads);
        compare<3>({Vec<3>(0.0, 0.0, 0.0), Vec<3>(0.0, 0.0, 0.0)}, 0.1, threads);
    }
}

TEST_CASE("reused scratch gives the same lists as a fresh build, after the set grows and shrinks") {
    ThreadPool pool(2);
    NeighbourScratch scratch;
    for (int n : {3000, 500, 4000}) {
        const FieldStore<3> s = points<3>(random_points<3>(n, 1.0, static_cast<unsigned>(n)));
        NeighbourList reused, fresh;
        build_neighbours<3>(s.vec(Field::Position), n, 0.1, pool, reused, &scratch);
        build_neighbours<3>(s.vec(Field::Position), n, 0.1, pool, fresh);
        CHECK(reused.offsets == fresh.offsets);
        CHECK(std::equal(fresh.indices.begin(), fresh.indices.end(), reused.indices.begin()));
        CHECK(reused.pairs() > 0);
    }
}

TEST_CASE("dense sets overflow the lists' first room and still give the brute-force lists, fresh and reused") {
    // About 300 neighbours a point, three times the room first given per point: every chunk of
    // the first build overflows, and the reused builds start from the room it needed. Over 8192
    // points, so that the grid is binned in parallel parts; lists above 128, so that they are
    // not sorted in registers. Sorted in place, then by the transpose.
    const auto b3 = test::block<3>({22, 21, 20}, 0.1);
    const Index n = static_cast<Index>(b3.position.size());
    REQUIRE(n > 8192);
    const NeighbourList ref = compare<3>(b3.position, 0.42, 2);
    CHECK(max_neighbours(ref) > 250);
    const FieldStore<3> s = points<3>(b3.position);
    for (int threads : {1, 2}) {
        ThreadPool pool(threads);
        NeighbourScratch scratch;
        for (int build = 0; build < 4; ++build) {
            NeighbourList reused;
            build_neighbours<3>(s.vec(Field::Position), n, 0.42, pool, reused, &scratch, build < 2);
            CHECK(reused.offsets == ref.offsets);
            CHECK(std::equal(ref.indices.begin(), ref.indices.begin() + ref.pairs(), reused.indices.begin()));
        }
    }
}

TEST_CASE("lists of every size around the in-register sort's widths come out sorted, by both sorts") {
    // Clusters of k + 1 points, each well inside the radius and far from the others, so that each
    // of their points has exactly k neighbours; shuffled, so that every list starts unsorted.
    std::vector<Vec<3>> p;
    std::mt19937 rng(21);
    std::uniform_real_distribution<double> u(0.0, 0.1);
    const std::vector<int> sizes{1, 15, 16, 17, 31, 32, 33, 63, 64, 65, 127, 128, 129};
    for (std::size_t c = 0; c < sizes.size(); ++c)
        for (int k = 0; k <= sizes[c]; ++k) p.push_back(Vec<3>(10.0 * double(c) + u(rng), u(rng), u(rng)));
    std::shuffle(p.begin(), p.end(), rng);
    for (int threads : {1, 2}) {
        const NeighbourList nl = compare<3>(p, 0.5, threads);
        std::vector<Index> seen;
        for (Index i = 0; i < nl.particles; ++i) seen.push_back(nl.end(i) - nl.begin(i));
        for (int k : sizes) CHECK(std::count(seen.begin(), seen.end(), Index(k)) == k + 1);
    }
}

TEST_CASE("the spatial order cuts a long body across its length: contiguous halves are slabs") {
    // A plate 10 times longer (x) than thick: the first half of the order must be one end of it,
    // so that two threads' blocks of particles meet at one short cut, not along the length.
    for (int long_axis : {0, 1}) {
        const Index nx = long_axis == 0 ? 200 : 20, ny = long_axis == 0 ? 20 : 200;
        FieldStore<2> s;
        s.allocate(Field::Position, nx * ny);
        for (Index i = 0; i < nx; ++i)
            for (Index j = 0; j < ny; ++j) s.vec(Field::Position).set(i * ny + j, Vec<2>(0.001 * double(i), 0.001 * double(j)));
        const auto order = particle_order<2>(std::as_const(s).vec(Field::Position), nx * ny, 0.0026);
        double first_max = 0.0, second_min = 1e9;
        for (std::size_t k = 0; k < order.size(); ++k) {
            const double along = s.vec(Field::Position).get(order[k])[long_axis];
            if (k < order.size() / 2) first_max = std::max(first_max, along);
            else second_min = std::min(second_min, along);
        }
        MESSAGE("long axis " << long_axis << ": first half up to " << first_max << ", second from " << second_min);
        CHECK(first_max <= second_min + 0.0026);  // at most one cell row of overlap
    }
}
