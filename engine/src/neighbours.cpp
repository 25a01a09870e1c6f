#include "ulsph/neighbours.hpp"

#include <algorithm>
#include <array>
#include <bit>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

#if defined(__AVX512F__) || defined(__AVX__) || defined(__SSE2__)
#include <immintrin.h>
#endif

// This file is compiled with -ffp-contract=off (CMakeLists.txt): the SIMD distance test, the
// scalar one and the brute-force reference must round |x_j - x_i|^2 identically, or a pair at the
// cutoff could be in one list and not in the other.

namespace ulsph {
namespace {

/// Bounding box of the points, and the first point with a non-finite coordinate (-1 if none).
template <int D>
struct Box {
    std::array<double, D> lo, hi;
    Index bad;
};

template <int D>
Box<D> box_of(VecView<D, const double> x, Index b, Index e) {
    Box<D> box;
    box.lo.fill(std::numeric_limits<double>::infinity());
    box.hi.fill(-std::numeric_limits<double>::infinity());
    box.bad = -1;
    for (int a = 0; a < D; ++a)
        for (Index i = b; i < e; ++i) {
            const double v = x.c[a][i];
            if (!std::isfinite(v) && (box.bad < 0 || i < box.bad)) box.bad = i;
            box.lo[a] = std::min(box.lo[a], v);
            box.hi[a] = std::max(box.hi[a], v);
        }
    return box;
}

template <int D>
Box<D> merge(Box<D> acc, const Box<D>& part) {
    for (int a = 0; a < D; ++a) {
        acc.lo[a] = std::min(acc.lo[a], part.lo[a]);
        acc.hi[a] = std::max(acc.hi[a], part.hi[a]);
    }
    if (acc.bad < 0) acc.bad = part.bad;  // chunks combine in order: the first bad point wins
    return acc;
}

/// A uniform grid over the bounding box with every particle binned by a stable counting sort.
/// With a pool, the box, the cell of each particle, the per-part counts and the placement run in
/// parallel, a part of the particles per thread; the prefix sums over cells and parts are serial
/// (one add per cell and part). The order is that of the serial sort whatever the parts: by cell,
/// then by index.
template <int D>
struct CellGrid {
    std::array<double, D> lo{};
    std::array<double, D> hi{};
    std::array<Index, D> dims{};
    double cell = 0.0;
    /// Cells along axis 0 are cell / split long (finer rows for the neighbour build).
    int split = 1;
    std::array<double, D> size{};
    /// Cells by multiplication with 1 / size (the neighbour build, where coord is hot) or by
    /// division.
    bool multiply = false;
    std::array<double, D> inverse{};
    std::vector<Index> start;    // per cell, into order; size cells + 1
    std::vector<Index> order;    // particle indices grouped by cell, ascending within a cell
    std::vector<Index> cell_of;  // per particle
    std::vector<Index> counts;   // per part and cell: the part's count, then where its next particle goes

    Index cells() const {
        Index c = 1;
        for (int a = 0; a < D; ++a) c *= dims[static_cast<std::size_t>(a)];
        return c;
    }

    Index coord(double v, int a) const {
        const double t = v - lo[static_cast<std::size_t>(a)];
        const auto k = static_cast<std::size_t>(a);
        const Index c = static_cast<Index>(std::floor(multiply ? t * inverse[k] : t / size[k]));
        return std::clamp<Index>(c, 0, dims[static_cast<std::size_t>(a)] - 1);
    }

    void build(VecView<D, const double> x, Index n, double min_cell, ThreadPool* pool = nullptr) {
        if (!(min_cell > 0.0) || !std::isfinite(min_cell))
            throw std::invalid_argument("neighbour search: the support radius must be positive and finite");
        const Box<D> box = pool ? pool->reduce<Box<D>>(
                                      n, box_of<D>(x, 0, 0), [&](Index b, Index e) { return box_of<D>(x, b, e); },
                                      merge<D>)
                                : box_of<D>(x, 0, n);
        if (box.bad >= 0)
            throw std::runtime_error("neighbour search: particle " + std::to_string(box.bad) +
                                     " has a non-finite position");
        lo = box.lo;
        hi = box.hi;
        // Keep the grid no larger than a few cells per particle: a sparse body in a huge box
        // would otherwise allocate without bound. Larger cells stay correct, only slower.
        cell = min_cell;
        for (;;) {
            Index total = 1;
            bool overflow = false;
            for (int a = 0; a < D; ++a) {
                size[a] = a == 0 ? cell / split : cell;
                const double extent = (n > 0 ? hi[a] - lo[a] : 0.0);
                const double d = std::floor(extent / size[a]) + 1.0;
                if (d > 1e9) overflow = true;
                dims[a] = static_cast<Index>(std::min(d, 1e9));
                total = overflow ? total : total * dims[a];
                if (total > 1e12) overflow = true;
            }
            if (!overflow && total <= 8 * n + 1024) break;
            cell *= 2.0;
        }
        for (int a = 0; a < D; ++a) inverse[a] = 1.0 / size[a];
        const Index nc = cells();
        cell_of.resize(static_cast<std::size_t>(n));
        order.resize(static_cast<std::size_t>(n));
        start.resize(static_cast<std::size_t>(nc + 1));
        // Parts only while their count tables stay within a few words per particle (a sparse
        // set can have up to 8 cells per particle).
        Index parts = pool && n >= 8192 ? std::min<Index>(pool->threads(), 64) : 1;
        while (parts > 1 && parts * nc > 4 * n) --parts;
        const Index part = parts > 1 ? (n + parts - 1) / parts : std::max<Index>(n, 1);
        counts.assign(static_cast<std::size_t>(parts * nc), 0);
        const auto count = [&](Index b, Index e) {
            Index* mine = counts.data() + (b / part) * nc;
            for (Index i = b; i < e; ++i) {
                Index id = 0;
                for (int a = D - 1; a >= 0; --a) id = id * dims[a] + coord(x.c[a][i], a);
                cell_of[static_cast<std::size_t>(i)] = id;
                ++mine[id];
            }
        };
        const auto place = [&](Index b, Index e) {
            Index* next = counts.data() + (b / part) * nc;
            for (Index i = b; i < e; ++i) order[static_cast<std::size_t>(next[cell_of[static_cast<std::size_t>(i)]]++)] = i;
        };
        if (parts > 1)
            pool->for_ranges(n, count, part);
        else
            count(0, n);
        // Where each part's first particle of each cell goes: cells in order, parts in order.
        Index at = 0;
        for (Index c = 0; c < nc; ++c) {
            start[static_cast<std::size_t>(c)] = at;
            for (Index q = 0; q < parts; ++q) {
                Index& k = counts[static_cast<std::size_t>(q * nc + c)];
                const Index here = k;
                k = at;
                at += here;
            }
        }
        start[static_cast<std::size_t>(nc)] = at;
        if (parts > 1)
            pool->for_ranges(n, place, part);
        else
            place(0, n);
    }
};

template <int D>
inline double dist2(VecView<D, const double> x, Index i, Index j) {
    double s = 0.0;
    for (int a = 0; a < D; ++a) {
        const double d = x.c[a][j] - x.c[a][i];
        s += d * d;
    }
    return s;
}

// The distance test on `lanes` consecutive slots of the sorted coordinates: bit l of the result
// is set when slot s + l is closer than sqrt(r2) to p. Same operations, in the same order, as
// dist2 (d = x_j - x_i; ((d0 d0) + d1 d1) + d2 d2). One body over the widest instruction set
// compiled for; Ops wraps its intrinsics. Intrinsics, not xsimd as elsewhere: the search needs
// the comparison as a bit mask, and Debian's xsimd 8 has no public batch_bool-to-bits conversion.
#if defined(__AVX512F__)
struct Ops {
    static constexpr Index lanes = 8;
    using V = __m512d;
    static V load(const double* p) { return _mm512_loadu_pd(p); }
    static V set1(double v) { return _mm512_set1_pd(v); }
    static V sub(V a, V b) { return _mm512_sub_pd(a, b); }
    static V mul(V a, V b) { return _mm512_mul_pd(a, b); }
    static V add(V a, V b) { return _mm512_add_pd(a, b); }
    static unsigned less(V a, V b) { return _mm512_cmp_pd_mask(a, b, _CMP_LT_OQ); }
};
#elif defined(__AVX__)
struct Ops {
    static constexpr Index lanes = 4;
    using V = __m256d;
    static V load(const double* p) { return _mm256_loadu_pd(p); }
    static V set1(double v) { return _mm256_set1_pd(v); }
    static V sub(V a, V b) { return _mm256_sub_pd(a, b); }
    static V mul(V a, V b) { return _mm256_mul_pd(a, b); }
    static V add(V a, V b) { return _mm256_add_pd(a, b); }
    static unsigned less(V a, V b) { return static_cast<unsigned>(_mm256_movemask_pd(_mm256_cmp_pd(a, b, _CMP_LT_OQ))); }
};
#elif defined(__SSE2__)
struct Ops {
    static constexpr Index lanes = 2;
    using V = __m128d;
    static V load(const double* p) { return _mm_loadu_pd(p); }
    static V set1(double v) { return _mm_set1_pd(v); }
    static V sub(V a, V b) { return _mm_sub_pd(a, b); }
    static V mul(V a, V b) { return _mm_mul_pd(a, b); }
    static V add(V a, V b) { return _mm_add_pd(a, b); }
    static unsigned less(V a, V b) { return static_cast<unsigned>(_mm_movemask_pd(_mm_cmplt_pd(a, b))); }
};
#else
struct Ops {
    static constexpr Index lanes = 1;
    using V = double;
    static V load(const double* p) { return *p; }
    static V set1(double v) { return v; }
    static V sub(V a, V b) { return a - b; }
    static V mul(V a, V b) { return a * b; }
    static V add(V a, V b) { return a + b; }
    static unsigned less(V a, V b) { return a < b ? 1u : 0u; }
};
#endif
constexpr Index lanes = Ops::lanes;

template <int D>
inline unsigned closer(const std::array<const double*, D>& c, Index s, const std::array<double, D>& p, double r2) {
    Ops::V d = Ops::sub(Ops::load(c[0] + s), Ops::set1(p[0]));
    Ops::V sum = Ops::mul(d, d);
    for (int a = 1; a < D; ++a) {
        d = Ops::sub(Ops::load(c[a] + s), Ops::set1(p[a]));
        sum = Ops::add(sum, Ops::mul(d, d));
    }
    return Ops::less(sum, Ops::set1(r2));
}

/// Appends to dst the particles of the slots set in mask (slots s, s + 1, ...); returns how many.
/// dst must have room for `lanes` entries.
inline Index append_slots(unsigned mask, const NeighbourIndex* particle, Index s, NeighbourIndex* dst) {
#if defined(__AVX512F__) && defined(__AVX512VL__)
    const __m256i idx = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(particle + s));
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(dst), _mm256_maskz_compress_epi32(static_cast<__mmask8>(mask), idx));
    return std::popcount(mask);
#else
    Index k = 0;
    for (; mask; mask &= mask - 1) dst[k++] = particle[s + std::countr_zero(mask)];
    return k;
#endif
}

#if defined(__AVX512F__)
// GCC 12 warns inside its own AVX-512 headers (their _mm512_undefined pass-through operands).
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wuninitialized"
/// One step (K, J) of a bitonic sorting network over R registers of 16 unsigned 32-bit values
/// (element g = 16 r + lane), then the steps (K, J / 2), ..., (K, 1): element g and g ^ J are
/// ordered ascending when g & K is 0, descending otherwise. Within a register (J < 16) by a
/// permutation, across registers (J >= 16) by whole-register min and max.
template <int R, int K, int J>
inline __attribute__((always_inline)) void bitonic_step(__m512i* v) {
    if constexpr (J >= 16) {
#pragma GCC unroll 8
        for (int r = 0; r < R; ++r) {
            const int l = r ^ (J / 16);
            if (l < r) continue;
            const __m512i lo = _mm512_min_epu32(v[r], v[l]), hi = _mm512_max_epu32(v[r], v[l]);
            const bool descending = ((16 * r) & K) != 0;
            v[r] = descending ? hi : lo;
            v[l] = descending ? lo : hi;
        }
    } else {
        const __m512i partner = _mm512_xor_si512(
            _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15), _mm512_set1_epi32(J));
#pragma GCC unroll 8
        for (int r = 0; r < R; ++r) {
            unsigned take_max = 0;  // a compile-time constant once unrolled
#pragma GCC unroll 16
            for (int lane = 0; lane < 16; ++lane) {
                const int g = 16 * r + lane;
                if (((g & J) != 0) != ((g & K) != 0)) take_max |= 1u << lane;
            }
            const __m512i other = _mm512_permutexvar_epi32(partner, v[r]);
            v[r] = _mm512_mask_blend_epi32(static_cast<__mmask16>(take_max), _mm512_min_epu32(v[r], other),
                                           _mm512_max_epu32(v[r], other));
        }
    }
    if constexpr (J > 1) bitonic_step<R, K, J / 2>(v);
}

/// Sorts a[0, n) ascending, n <= 16 R, in registers: padded with the largest value, a bitonic
/// network of 16 R elements (for R = 8, 28 steps), stored back under a mask.
template <int R, int K = 2>
inline __attribute__((always_inline)) void bitonic_sort(__m512i* v) {
    bitonic_step<R, K, K / 2>(v);
    if constexpr (K < 16 * R) bitonic_sort<R, 2 * K>(v);
}

template <int R>
void sort_in_registers(NeighbourIndex* a, std::size_t n) {
    __m512i v[R];
    const auto mask = [n](int r) {
        const std::size_t left = n > std::size_t(16 * r) ? n - std::size_t(16 * r) : 0;
        return static_cast<__mmask16>(left >= 16 ? 0xFFFFu : (1u << left) - 1u);
    };
    for (int r = 0; r < R; ++r) v[r] = _mm512_mask_loadu_epi32(_mm512_set1_epi32(-1), mask(r), a + 16 * r);
    bitonic_sort<R>(v);
    for (int r = 0; r < R; ++r) _mm512_mask_storeu_epi32(a + 16 * r, mask(r), v[r]);
}

/// Sorts one particle's list: in registers up to 128 entries, std::sort above.
inline void sort_list(NeighbourIndex* a, std::size_t n) {
    if (n <= 16)
        sort_in_registers<1>(a, n);
    else if (n <= 32)
        sort_in_registers<2>(a, n);
    else if (n <= 64)
        sort_in_registers<4>(a, n);
    else if (n <= 128)
        sort_in_registers<8>(a, n);
    else
        std::sort(a, a + n);
}
constexpr bool sort_lists_in_registers = true;
#pragma GCC diagnostic pop
#else
inline void sort_list(NeighbourIndex* a, std::size_t n) { std::sort(a, a + n); }
constexpr bool sort_lists_in_registers = false;
#endif

/// Points are binned in cells of radius / cells_per_radius across the rows, rows_split times
/// shorter along them (axis 0): a row costs as much as several distance tests, so few rows (9
/// in 3-D, 3 in 2-D) each trimmed to the ball's chord in steps of radius / 2 were measured
/// fastest on the lattices of bench_neighbours, against cells of radius / 2 or radius / 3 in
/// every direction (about 1.3 and 1.5 times slower) and steps of radius / 4 or / 8 along rows.
constexpr double cells_per_radius = 1.0;
constexpr int rows_split = 2;

}  // namespace

struct NeighbourScratch::Impl {
    using Indices = std::vector<NeighbourIndex, HugePageAllocator<NeighbourIndex>>;
    /// The unsorted lists: chunk c of particles writes its lists one after another from
    /// unsorted[c * per_chunk] (one allocation, in huge pages where the system has them: a fresh
    /// build faults in a few large pages, not one small page per chunk), or, if they do not fit
    /// there, into overflow[c].
    Indices unsorted;
    std::size_t per_chunk = 0;
    std::vector<Indices> overflow;
    std::vector<const NeighbourIndex*> list_of_chunk;  ///< per chunk, where its lists are
    std::vector<Index> grid_start, grid_order, grid_cell_of, grid_counts;  ///< the cell grid's arrays, reused
    std::vector<NeighbourIndex> list_at;    ///< per particle, where its list starts in its chunk's
    std::vector<NeighbourIndex> lowest;     ///< per particle, its smallest and largest neighbour
    std::vector<NeighbourIndex> highest;
    std::vector<NeighbourIndex> cursor;     ///< per particle, the next free slot of its sorted list
    std::vector<NeighbourIndex> particle;   ///< per slot (cell order), the particle; padded
    std::vector<double> coords;             ///< per axis, the coordinates in slot order; padded
};

NeighbourScratch::NeighbourScratch() : impl_(std::make_unique<Impl>()) {}
NeighbourScratch::~NeighbourScratch() = default;
NeighbourScratch::NeighbourScratch(const NeighbourScratch&) : impl_(std::make_unique<Impl>()) {}
NeighbourScratch& NeighbourScratch::operator=(const NeighbourScratch&) { return *this; }
NeighbourScratch::NeighbourScratch(NeighbourScratch&& o) noexcept : impl_(std::move(o.impl_)) {}
NeighbourScratch& NeighbourScratch::operator=(NeighbourScratch&& o) noexcept {
    impl_ = std::move(o.impl_);
    return *this;
}

template <int D>
void build_neighbours(VecView<D, const double> x, Index n, double radius, ThreadPool& pool, NeighbourList& out,
                      NeighbourScratch* reuse, bool simd) {
    if (n > static_cast<Index>(std::numeric_limits<NeighbourIndex>::max()))
        throw std::length_error("neighbour search: too many particles for 32-bit neighbour indices");
    NeighbourScratch local;
    NeighbourScratch::Impl& m = (reuse ? *reuse : local).impl();
    const auto N = static_cast<std::size_t>(n);
    CellGrid<D> grid;
    grid.multiply = true;
    grid.split = rows_split;
    // The grid works in the scratch's arrays and gives them back however this call ends.
    struct Lend {
        CellGrid<D>& g;
        NeighbourScratch::Impl& m;
        void swap() {
            g.start.swap(m.grid_start);
            g.order.swap(m.grid_order);
            g.cell_of.swap(m.grid_cell_of);
            g.counts.swap(m.grid_counts);
        }
        Lend(CellGrid<D>& g_, NeighbourScratch::Impl& m_) : g(g_), m(m_) { swap(); }
        ~Lend() { swap(); }
        Lend(const Lend&) = delete;
        Lend& operator=(const Lend&) = delete;
    } lend(grid, m);
    grid.build(x, n, radius / cells_per_radius, &pool);

    // Points in cell order: coordinates contiguous per cell, padded so that a vector load may run
    // past the last slot (the padding is infinitely far).
    const std::size_t stride = N + static_cast<std::size_t>(lanes);
    m.coords.resize(D * stride);
    m.particle.resize(stride);
    std::array<const double*, D> sorted{};
    for (int a = 0; a < D; ++a) sorted[a] = m.coords.data() + a * stride;
    pool.for_ranges(n, [&](Index b, Index e) {
        for (Index s = b; s < e; ++s) {
            const Index i = grid.order[static_cast<std::size_t>(s)];
            m.particle[static_cast<std::size_t>(s)] = static_cast<NeighbourIndex>(i);
            for (int a = 0; a < D; ++a) m.coords[a * stride + static_cast<std::size_t>(s)] = x.c[a][i];
        }
    }, 4096);
    for (std::size_t s = N; s < stride; ++s) {
        m.particle[s] = 0;
        for (int a = 0; a < D; ++a) m.coords[a * stride + s] = std::numeric_limits<double>::infinity();
    }

    // Rounding margin of the cell geometry: a candidate too many is filtered by the exact test,
    // a candidate too few would be a missing pair.
    double scale = radius;
    for (int a = 0; a < D; ++a) scale = std::max({scale, std::abs(grid.lo[a]), std::abs(grid.hi[a])});
    const double eps = 1e-9 * radius + 1e-13 * scale;
    const double r2 = radius * radius;

    // 1. The unsorted list of every particle, chunk by chunk, into that chunk's buffer.
    constexpr Index grain = ThreadPool::default_grain;
    const Index chunks = ThreadPool::chunk_count(n, grain);
    // Room per chunk: a little above a typical list at first, then the most any chunk needed
    // last time, so that repeated builds rarely overflow. Grown, never shrunk.
    std::size_t room = static_cast<std::size_t>((D == 2 ? 32 : 96) * grain);
    for (const auto& o : m.overflow) room = std::max(room, o.size());
    if (m.per_chunk < room || m.unsorted.size() < m.per_chunk * static_cast<std::size_t>(chunks)) {
        m.per_chunk = std::max(m.per_chunk, room);
        m.unsorted.clear();
        m.unsorted.shrink_to_fit();
        m.unsorted.resize(m.per_chunk * static_cast<std::size_t>(chunks));
    }
    m.overflow.resize(static_cast<std::size_t>(chunks));
    for (auto& o : m.overflow) NeighbourScratch::Impl::Indices().swap(o);
    m.list_of_chunk.resize(static_cast<std::size_t>(chunks));
    // Each list sorted in registers right after its search, or (without AVX-512, or simd = false)
    // all sorted at once by the transpose below.
    const bool sort_here = simd && sort_lists_in_registers;
    m.list_at.resize(N);
    if (!sort_here) {
        m.lowest.resize(N);
        m.highest.resize(N);
    }
    out.particles = n;
    out.radius = radius;
    out.offsets.resize(N + 1);
    out.offsets[0] = 0;
    pool.for_ranges(n, [&](Index b, Index e) {
        const std::array<const double*, D> slots = sorted;  // a local copy: not reloaded after each store
        const NeighbourIndex* particle = m.particle.data();
        const auto chunk = static_cast<std::size_t>(b / grain);
        NeighbourIndex* dst = m.unsorted.data() + chunk * m.per_chunk;
        std::size_t capacity = m.per_chunk;
        NeighbourScratch::Impl::Indices& spill = m.overflow[chunk];
        std::size_t used = 0;
        for (Index i = b; i < e; ++i) {
            std::array<double, D> p;
            for (int a = 0; a < D; ++a) p[a] = x.c[a][i];
            const std::size_t first = used;
            // One row of cells along axis 0 per cell (q1, q2) across it whose box the ball
            // reaches; the row is trimmed to the chord of the ball at that box's nearest point.
            const auto row = [&](Index row_cell, double gap2) {
                const double w = std::sqrt(std::max(r2 - gap2, 0.0)) + eps;
                const Index s0 = grid.start[static_cast<std::size_t>(row_cell + grid.coord(p[0] - w, 0))];
                const Index s1 = grid.start[static_cast<std::size_t>(row_cell + grid.coord(p[0] + w, 0) + 1)];
                const std::size_t need = used + static_cast<std::size_t>(s1 - s0 + lanes);
                if (capacity < need) {  // the chunk's room is full: continue in its overflow list
                    const bool first_spill = spill.empty();
                    spill.resize(2 * need);
                    if (first_spill) std::copy(dst, dst + used, spill.data());
                    dst = spill.data();
                    capacity = spill.size();
                }
                // The point itself passes too (distance 0): it is taken out after the rows.
                NeighbourIndex* d = dst + used;
                Index s = s0;
                for (; s + lanes <= s1; s += lanes) d += append_slots(closer<D>(slots, s, p, r2), particle, s, d);
                if (s < s1) d += append_slots(closer<D>(slots, s, p, r2) & ((1u << (s1 - s)) - 1u), particle, s, d);
                used = static_cast<std::size_t>(d - dst);
            };
            const auto gap = [&](double v, Index q, int a) {
                const double box_lo = grid.lo[a] + static_cast<double>(q) * grid.size[a];
                const double g = std::max({box_lo - v, v - (box_lo + grid.size[a]), 0.0}) - eps;
                return g > 0.0 ? g * g : 0.0;
            };
            const Index q1_lo = grid.coord(p[1] - radius - eps, 1), q1_hi = grid.coord(p[1] + radius + eps, 1);
            if constexpr (D == 2) {
                for (Index q1 = q1_lo; q1 <= q1_hi; ++q1) {
                    const double g1 = gap(p[1], q1, 1);
                    if (g1 < r2) row(q1 * grid.dims[0], g1);
                }
            } else {
                const Index q2_lo = grid.coord(p[2] - radius - eps, 2), q2_hi = grid.coord(p[2] + radius + eps, 2);
                for (Index q2 = q2_lo; q2 <= q2_hi; ++q2) {
                    const double g2 = gap(p[2], q2, 2);
                    if (!(g2 < r2)) continue;
                    for (Index q1 = q1_lo; q1 <= q1_hi; ++q1) {
                        const double g12 = g2 + gap(p[1], q1, 1);
                        if (g12 < r2) row((q2 * grid.dims[1] + q1) * grid.dims[0], g12);
                    }
                }
            }
            // Take the point out of its own list: it is there once (the row of its own cell
            // reaches it, at distance 0 < radius); the last entry takes its place.
            for (std::size_t q = first; q < used; ++q)
                if (dst[q] == static_cast<NeighbourIndex>(i)) {
                    dst[q] = dst[--used];
                    break;
                }
            if (sort_here) {
                sort_list(dst + first, used - first);  // while the list is in L1
            } else {
                NeighbourIndex lo = static_cast<NeighbourIndex>(i), hi = lo;
                for (std::size_t q = first; q < used; ++q) {
                    lo = std::min(lo, dst[q]);
                    hi = std::max(hi, dst[q]);
                }
                m.lowest[static_cast<std::size_t>(i)] = lo;
                m.highest[static_cast<std::size_t>(i)] = hi;
            }
            m.list_at[static_cast<std::size_t>(i)] = static_cast<NeighbourIndex>(first);
            out.offsets[static_cast<std::size_t>(i + 1)] = static_cast<Index>(used - first);
        }
        m.list_of_chunk[chunk] = dst;
    });
    for (std::size_t i = 0; i < N; ++i) out.offsets[i + 1] += out.offsets[i];
    const Index pairs = out.offsets.back();
    if (pairs > static_cast<Index>(std::numeric_limits<std::int32_t>::max()))
        throw std::length_error("neighbour search: more than 2^31 neighbour pairs");
    // Padded so that vector loops may read a whole register past the last pair.
    out.indices.resize(static_cast<std::size_t>(padded_size(pairs)));

    // 2. The sorted lists, copied into place. (The transpose below also checks that the lists are
    // symmetric; this path does not: the brute-force tests, which run it, check that instead.)
    if (sort_here) {
        // A chunk's lists lie one after another, in particle order: one copy per chunk.
        pool.for_ranges(n, [&](Index b, Index e) {
            const NeighbourIndex* lists = m.list_of_chunk[static_cast<std::size_t>(b / grain)];
            std::copy_n(lists + m.list_at[static_cast<std::size_t>(b)], out.begin(e) - out.begin(b),
                        out.indices.data() + out.begin(b));
        });
        std::fill(out.indices.begin() + pairs, out.indices.end(), 0);
        return;
    }
    // 2. The transpose: the neighbours of i are the j whose lists hold i, and visiting j in
    // ascending order fills each list sorted. Each block of particles i is filled by one task,
    // visiting only the j that are neighbours of that block; the result does not depend on the
    // blocks.
    m.cursor.resize(N);
    const int threads = pool.threads();
    const Index blocks = std::min<Index>(chunks, threads == 1 ? 1 : 2 * threads);
    const Index block = blocks > 0 ? (n + blocks - 1) / blocks : 1;
    pool.for_ranges(n, [&](Index b, Index e) {
        NeighbourIndex lo = static_cast<NeighbourIndex>(b), hi = static_cast<NeighbourIndex>(e - 1);
        for (Index i = b; i < e; ++i) {
            m.cursor[static_cast<std::size_t>(i)] = static_cast<NeighbourIndex>(out.offsets[static_cast<std::size_t>(i)]);
            lo = std::min(lo, m.lowest[static_cast<std::size_t>(i)]);
            hi = std::max(hi, m.highest[static_cast<std::size_t>(i)]);
        }
        NeighbourIndex* dst = out.indices.data();
        const auto width = static_cast<NeighbourIndex>(e - b);
        for (Index j = lo; j <= static_cast<Index>(hi); ++j) {
            const NeighbourIndex* list = m.list_of_chunk[static_cast<std::size_t>(j / grain)] + m.list_at[static_cast<std::size_t>(j)];
            const Index count = out.offsets[static_cast<std::size_t>(j + 1)] - out.offsets[static_cast<std::size_t>(j)];
            for (Index q = 0; q < count; ++q) {
                const NeighbourIndex i = list[q];
                if (i - static_cast<NeighbourIndex>(b) < width) dst[m.cursor[i]++] = static_cast<NeighbourIndex>(j);
            }
        }
        for (Index i = b; i < e; ++i)
            if (m.cursor[static_cast<std::size_t>(i)] != static_cast<NeighbourIndex>(out.offsets[static_cast<std::size_t>(i + 1)]))
                throw std::logic_error("neighbour search: the lists are not symmetric (particle " + std::to_string(i) + ")");
    }, block);
    std::fill(out.indices.begin() + pairs, out.indices.end(), 0);
}

namespace {

/// Per axis, the smallest and largest displacement x - x0, and the largest |coordinate| seen (the
/// scale of the rounding margin). min and max drop NaN: the second pass catches it.
template <int D>
struct Drift {
    std::array<double, D> lo, hi;
    double scale;
};

template <int D>
Drift<D> drift_of(VecView<D, const double> x, const std::array<std::vector<double>, D>& x0, Index b, Index e) {
    Drift<D> d;
    d.lo.fill(std::numeric_limits<double>::infinity());
    d.hi.fill(-std::numeric_limits<double>::infinity());
    d.scale = 0.0;
    for (int a = 0; a < D; ++a) {
        const double* xa = x.c[a];
        const double* x0a = x0[static_cast<std::size_t>(a)].data();
        double lo = d.lo[a], hi = d.hi[a], s = d.scale;
        for (Index i = b; i < e; ++i) {
            const double u = xa[i] - x0a[i];
            lo = std::min(lo, u);
            hi = std::max(hi, u);
            s = std::max({s, std::abs(xa[i]), std::abs(x0a[i])});
        }
        d.lo[a] = lo;
        d.hi[a] = hi;
        d.scale = s;
    }
    return d;
}

}  // namespace

#if defined(__AVX512F__) && defined(__AVX512VL__) && defined(__BMI2__)
// GCC 12 warns inside its own AVX-512 headers (their _mm512_undefined_pd pass-through operands).
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wuninitialized"
/// Bit k of the result is set when candidate j[k] is closer than sqrt(r2) to the point whose
/// record is broadcast in xi (x, y, z, 0, x, y, z, 0). Each candidate's record is one 256-bit load;
/// the squares are summed as ((d0 d0 + d1 d1) + d2 d2) + 0, which rounds as dist2 does.
inline unsigned closer_records(const double* rec, const NeighbourIndex* j, __m512d xi, __m512d r2) {
    __m512d s[4];
    for (int k = 0; k < 4; ++k) {
        const __m512d two = _mm512_insertf64x4(_mm512_castpd256_pd512(_mm256_load_pd(rec + 4 * std::size_t(j[2 * k]))),
                                               _mm256_load_pd(rec + 4 * std::size_t(j[2 * k + 1])), 1);
        const __m512d d = _mm512_sub_pd(two, xi);
        s[k] = _mm512_mul_pd(d, d);  // [x0 y0 z0 0 | x1 y1 z1 0] squared, candidates 2k and 2k + 1
    }
    // Per 128-bit lane: (x x', z z') and (y y', 0 0) of two records, summed: (x + y, z + 0).
    __m512d v[2];
    for (int h = 0; h < 2; ++h) {
        const __m512d t = _mm512_add_pd(_mm512_unpacklo_pd(s[2 * h], s[2 * h + 1]), _mm512_unpackhi_pd(s[2 * h], s[2 * h + 1]));
        v[h] = _mm512_add_pd(t, _mm512_permutex_pd(t, 0x4E));  // (x + y) + z, twice per 256-bit half
    }
    // v[0] = [c0 c2 c0 c2 c1 c3 c1 c3], v[1] the same for c4..c7: blend to [c0 c2 c4 c6 c1 c3 c5 c7].
    const __m512d all = _mm512_mask_blend_pd(0xCC, v[0], v[1]);
    const unsigned m = _mm512_cmp_pd_mask(all, r2, _CMP_LT_OQ);
    return static_cast<unsigned>(_pdep_u32(m & 0xFu, 0x55u) | _pdep_u32(m >> 4, 0xAAu));
}
#pragma GCC diagnostic pop
#endif

template <int D>
void filter_neighbours(VecView<D, const double> x, const NeighbourList& candidates, double radius, ThreadPool& pool,
                       NeighbourList& out, FilterScratch& scratch, bool simd) {
    const auto& c = candidates;
    const Index n = c.particles;
    const double r2 = radius * radius;
    out.particles = n;
    out.radius = radius;
    out.offsets.assign(static_cast<std::size_t>(n + 1), 0);
    scratch.slots.resize(c.indices.size());
#if defined(__AVX512F__) && defined(__AVX512VL__) && defined(__BMI2__)
    const bool records = simd && D == 3;
    if (records) {
        scratch.records.resize_for_overwrite(4 * n);
        double* rec = scratch.records.data();
        pool.for_ranges(n, [&](Index b, Index e) {
            for (Index i = b; i < e; ++i) {
                for (int a = 0; a < D; ++a) rec[4 * i + a] = x.c[a][i];
                rec[4 * i + 3] = 0.0;
            }
        }, 4096);
    }
#else
    static_cast<void>(simd);
#endif
    // One distance pass into the candidates' slots (kept in order: candidates are sorted, so is the
    // result), then a compaction.
    pool.for_ranges(n, [&](Index b, Index e) {
        const std::array<const double*, D> xc = x.c;
        for (Index i = b; i < e; ++i) {
            NeighbourIndex* dst = scratch.slots.data() + c.begin(i);
            const NeighbourIndex* cand = c.indices.data();
            const Index p1 = c.end(i);
            Index k = 0;
            Index p = c.begin(i);
#if defined(__AVX512F__) && defined(__AVX512VL__) && defined(__BMI2__)
            if (records) {
                const double* rec = scratch.records.data();
                const __m512d xi = _mm512_broadcast_f64x4(_mm256_load_pd(rec + 4 * i));
                const __m512d rr = _mm512_set1_pd(r2);
                for (; p + 8 <= p1; p += 8) {
                    const unsigned m = closer_records(rec, cand + p, xi, rr);
                    const __m256i j = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(cand + p));
                    // A full store stays inside this particle's slots (k <= p - begin and p + 8 <= p1).
                    _mm256_storeu_si256(reinterpret_cast<__m256i*>(dst + k), _mm256_maskz_compress_epi32(static_cast<__mmask8>(m), j));
                    k += std::popcount(m);
                }
            }
#endif
            for (; p < p1; ++p) {
                const NeighbourIndex j = cand[p];
                dst[k] = j;
                double s = 0.0;
                for (int a = 0; a < D; ++a) {
                    const double d = xc[a][j] - xc[a][i];
                    s += d * d;
                }
                k += s < r2;
            }
            out.offsets[static_cast<std::size_t>(i + 1)] = k;
        }
    });
    for (Index i = 0; i < n; ++i) out.offsets[static_cast<std::size_t>(i + 1)] += out.offsets[static_cast<std::size_t>(i)];
    out.indices.resize(static_cast<std::size_t>(padded_size(out.pairs())));
    pool.for_ranges(n, [&](Index b, Index e) {
        for (Index i = b; i < e; ++i) {
            const NeighbourIndex* src = scratch.slots.data() + c.begin(i);
            std::copy(src, src + (out.end(i) - out.begin(i)), out.indices.data() + out.begin(i));
        }
    });
    std::fill(out.indices.begin() + out.pairs(), out.indices.end(), 0);
}

template <int D>
void NeighbourBuilder<D>::build(VecView<D, const double> x, Index n, double radius, ThreadPool& pool,
                                NeighbourList& out) {
    // The candidates hold every pair closer than radius (1 + skin) at x0. Write u_i = x_i - x0_i and
    // take any vector c: |x_i - x_j| >= |x0_i - x0_j| - |u_i - c| - |u_j - c|, so while every
    // |u_i - c| <= skin radius / 2 no pair outside the candidates can be closer than radius. With c
    // the centre of the displacements' bounding box, a rigid translation (however far) moves no
    // |u_i - c|, and triggers no rebuild. Exact min/max reductions: the decision is deterministic.
    bool rebuild = !(candidates_.particles == n && radius_ == radius && !x0_[0].empty());
    if (!rebuild) {
        Drift<D> init;
        init.lo.fill(std::numeric_limits<double>::infinity());
        init.hi.fill(-std::numeric_limits<double>::infinity());
        init.scale = 0.0;
        const Drift<D> box = pool.reduce<Drift<D>>(
            n, init, [&](Index b, Index e) { return drift_of<D>(x, x0_, b, e); },
            [](Drift<D> acc, const Drift<D>& part) {
                for (int a = 0; a < D; ++a) {
                    acc.lo[a] = std::min(acc.lo[a], part.lo[a]);
                    acc.hi[a] = std::max(acc.hi[a], part.hi[a]);
                }
                acc.scale = std::max(acc.scale, part.scale);
                return acc;
            },
            4096);
        std::array<double, D> centre;
        for (int a = 0; a < D; ++a) centre[a] = 0.5 * (box.lo[a] + box.hi[a]);
        constexpr double infinity = std::numeric_limits<double>::infinity();
        const double moved2 = pool.reduce<double>(
            n, 0.0,
            [&](Index b, Index e) {
                double m = 0.0;
                for (Index i = b; i < e; ++i) {
                    double d2 = 0.0;
                    for (int a = 0; a < D; ++a) {
                        const double d = (x.c[a][i] - x0_[static_cast<std::size_t>(a)][static_cast<std::size_t>(i)]) - centre[a];
                        d2 += d * d;
                    }
                    m = std::max(m, d2);
                    if (!(d2 < infinity)) return infinity;  // a non-finite point: rebuild (and fail there)
                }
                return m;
            },
            [](double a, double b) { return std::max(a, b); }, 4096);
        // Rounding margin: the distances of both builds and the displacements are rounded at the
        // scale of the coordinates; a rebuild too many costs time, a pair too few would be wrong.
        const double limit = 0.5 * skin_ * radius * (1.0 - 1e-9) - 1e-12 * (radius + box.scale);
        rebuild = !(moved2 <= limit * limit) || !(limit > 0.0);
    }
    if (rebuild) {
        build_neighbours<D>(x, n, radius * (1.0 + skin_), pool, candidates_, &grid_scratch_);
        for (int a = 0; a < D; ++a) x0_[static_cast<std::size_t>(a)].assign(x.c[a], x.c[a] + n);
        radius_ = radius;
        ++candidate_builds_;
    }
    filter_neighbours<D>(x, candidates_, radius, pool, out, scratch_, true);
}

template <int D>
NeighbourList brute_force_neighbours(VecView<D, const double> x, Index n, double radius) {
    NeighbourList out;
    out.particles = n;
    out.radius = radius;
    out.offsets.assign(static_cast<std::size_t>(n + 1), 0);
    for (Index i = 0; i < n; ++i) {
        for (Index j = 0; j < n; ++j)
            if (j != i && dist2<D>(x, i, j) < radius * radius) out.indices.push_back(static_cast<NeighbourIndex>(j));
        out.offsets[static_cast<std::size_t>(i + 1)] = static_cast<Index>(out.indices.size());
    }
    return out;
}

template <int D>
void visit_neighbours(VecView<D, const double> x, Index n, double radius, const std::function<bool(Index)>& want,
                      const std::function<void(Index, Index)>& visit, const char* marked) {
    if (!(radius > 0.0) || !std::isfinite(radius))
        throw std::invalid_argument("neighbour search: the support radius must be positive and finite");
    if (n == 0) return;
    // Cells a little wider than the radius: a pair closer than it is in the same or adjacent
    // cells whatever the rounding of its coordinates' cells.
    const double cell = radius * (1.0 + 1e-9);
    std::array<double, D> lo;
    std::array<Index, D> dims;
    lo.fill(std::numeric_limits<double>::infinity());
    std::array<double, D> hi;
    hi.fill(-std::numeric_limits<double>::infinity());
    for (Index i = 0; i < n; ++i)
        for (int a = 0; a < D; ++a) lo[a] = std::min(lo[a], x.c[a][i]), hi[a] = std::max(hi[a], x.c[a][i]);
    for (int a = 0; a < D; ++a) {
        if (!std::isfinite(lo[a]) || !std::isfinite(hi[a]))
            throw std::invalid_argument("neighbour search: a coordinate is not finite");
        dims[a] = static_cast<Index>(std::floor((hi[a] - lo[a]) / cell)) + 1;
    }
    const auto coord = [&](Index i, int a) {
        return std::min(dims[a] - 1, static_cast<Index>(std::floor((x.c[a][i] - lo[a]) / cell)));
    };
    const auto cell_of = [&](Index i) {
        Index c = 0;
        for (int a = D - 1; a >= 0; --a) c = c * dims[a] + coord(i, a);
        return c;
    };
    Index cells = 1;
    for (int a = 0; a < D; ++a) cells *= dims[a];
    // Points in cell order (a counting sort): start[c] .. start[c + 1] in `order`.
    std::vector<Index> start(static_cast<std::size_t>(cells) + 1, 0), order(static_cast<std::size_t>(n));
    for (Index i = 0; i < n; ++i) ++start[static_cast<std::size_t>(cell_of(i)) + 1];
    for (Index c = 0; c < cells; ++c) start[static_cast<std::size_t>(c) + 1] += start[static_cast<std::size_t>(c)];
    {
        std::vector<Index> fill(start.begin(), start.end() - 1);
        for (Index i = 0; i < n; ++i) order[static_cast<std::size_t>(fill[static_cast<std::size_t>(cell_of(i))]++)] = i;
    }
    std::vector<char> cell_marked;
    if (marked) {
        cell_marked.assign(static_cast<std::size_t>(cells), 0);
        for (Index i = 0; i < n; ++i)
            if (marked[i]) cell_marked[static_cast<std::size_t>(cell_of(i))] = 1;
    }
    const double r2 = radius * radius;
    // The cells of i's and those adjacent to it, in order: body(c) for each, until it returns false.
    const auto around = [&](Index i, auto&& body) {
        std::array<Index, D> q0, q1;
        for (int a = 0; a < D; ++a) {
            const Index q = coord(i, a);
            q0[a] = std::max<Index>(0, q - 1);
            q1[a] = std::min<Index>(dims[a] - 1, q + 1);
        }
        std::array<Index, D> k = q0;
        for (;;) {
            Index c = 0;
            for (int a = D - 1; a >= 0; --a) c = c * dims[a] + k[a];
            if (!body(c)) return;
            int a = 0;
            for (; a < D; ++a) {
                if (k[a] < q1[a]) {
                    ++k[a];
                    break;
                }
                k[a] = q0[a];
            }
            if (a == D) return;
        }
    };
    for (Index i = 0; i < n; ++i) {
        if (!want(i)) continue;
        if (marked) {
            bool near = false;
            around(i, [&](Index c) { return !(near = cell_marked[static_cast<std::size_t>(c)] != 0); });
            if (!near) continue;
        }
        around(i, [&](Index c) {
            for (Index s = start[static_cast<std::size_t>(c)]; s < start[static_cast<std::size_t>(c) + 1]; ++s) {
                const Index j = order[static_cast<std::size_t>(s)];
                if (j != i && dist2<D>(x, i, j) < r2) visit(i, j);
            }
            return true;
        });
    }
}

template <int D>
ParticleOrder<D>::ParticleOrder(const std::array<double, D>& lo, const std::array<double, D>& hi, Index n,
                                double cell_size) {
    if (!(cell_size > 0.0) || !std::isfinite(cell_size))
        throw std::invalid_argument("particle order: the cell size must be positive and finite");
    // Cells are numbered with the grid's last axis slowest, and a thread pool's participants
    // take contiguous blocks of particles: with the body's longest axis last, the blocks are
    // slabs across it and the pairs that cross between two blocks (data moving between the
    // cores) are fewest. A plate 10 times longer than thick, numbered along its length, would
    // cut it into layers instead: about a fifth of its particles near the cut.
    int longest = D - 1;
    for (int a = 0; a < D; ++a)
        if (n > 0 && hi[a] - lo[a] > hi[longest] - lo[longest]) longest = a;
    for (int a = 0, k = 0; a < D; ++a)
        if (a != longest) axes_[static_cast<std::size_t>(k++)] = a;
    axes_[D - 1] = longest;
    std::array<double, D> top{};
    for (int a = 0; a < D; ++a) {
        lo_[static_cast<std::size_t>(a)] = lo[static_cast<std::size_t>(axes_[static_cast<std::size_t>(a)])];
        top[static_cast<std::size_t>(a)] = hi[static_cast<std::size_t>(axes_[static_cast<std::size_t>(a)])];
    }
    // Keep the grid no larger than a few cells per particle: a sparse body in a huge box
    // would otherwise number cells without bound.
    cell_ = cell_size;
    for (;;) {
        Index total = 1;
        bool overflow = false;
        for (int a = 0; a < D; ++a) {
            const double extent = n > 0 ? top[static_cast<std::size_t>(a)] - lo_[static_cast<std::size_t>(a)] : 0.0;
            const double d = std::floor(extent / cell_) + 1.0;
            if (d > 1e9) overflow = true;
            dims_[static_cast<std::size_t>(a)] = static_cast<Index>(std::min(d, 1e9));
            total = overflow ? total : total * dims_[static_cast<std::size_t>(a)];
            if (total > 1e12) overflow = true;
        }
        if (!overflow && total <= 8 * n + 1024) break;
        cell_ *= 2.0;
    }
}

template <int D>
std::array<Index, D> ParticleOrder<D>::cell(const Vec<D>& x) const {
    std::array<Index, D> c{};
    for (int a = 0; a < D; ++a) {
        const auto k = static_cast<std::size_t>(a);
        const double t = x[axes_[k]] - lo_[k];
        c[k] = std::clamp<Index>(static_cast<Index>(std::floor(t / cell_)), 0, dims_[k] - 1);
    }
    return c;
}

template <int D>
Index ParticleOrder<D>::cell_number(const std::array<Index, D>& c) const {
    Index id = 0;
    for (int a = D - 1; a >= 0; --a) id = id * dims_[static_cast<std::size_t>(a)] + c[static_cast<std::size_t>(a)];
    return id;
}

template <int D>
OrderKey ParticleOrder<D>::key(const Vec<D>& x, Index index) const {
    if (!lattice_) return {cell_number(cell(x)), index};
    Index id = 0;  // as lattice_order sorts: the slowest axis first
    for (int g = D - 1; g >= 0; --g) {
        const int a = lattice_axis_[static_cast<std::size_t>(g)];
        id = id * static_cast<Index>(extent_[static_cast<std::size_t>(a)]) +
             static_cast<Index>(std::round((x[a] - lattice_lo_[static_cast<std::size_t>(a)]) / spacing_));
    }
    return {id, index};
}

template <int D>
void ParticleOrder<D>::use_lattice(const std::array<double, D>& lattice_lo, double spacing, const std::array<int, D>& axis,
                                   const std::array<std::int64_t, D>& extent) {
    lattice_ = true;
    lattice_lo_ = lattice_lo;
    spacing_ = spacing;
    lattice_axis_ = axis;
    extent_ = extent;
}

template <int D>
std::vector<Index> particle_order(VecView<D, const double> x, Index n, double cell_size) {
    const Box<D> box = box_of<D>(x, 0, n);
    const ParticleOrder<D> order(box.lo, box.hi, n, cell_size);
    // By cell (a stable counting sort), then by index: the keys' order.
    std::vector<Index> cell(static_cast<std::size_t>(n));
    Index cells = 1;
    for (Index d : order.dims()) cells *= d;
    std::vector<Index> start(static_cast<std::size_t>(cells) + 1, 0);
    for (Index i = 0; i < n; ++i) {
        cell[static_cast<std::size_t>(i)] = order.key(x.get(i), i).cell;
        ++start[static_cast<std::size_t>(cell[static_cast<std::size_t>(i)]) + 1];
    }
    for (Index c = 0; c < cells; ++c) start[static_cast<std::size_t>(c) + 1] += start[static_cast<std::size_t>(c)];
    std::vector<Index> out(static_cast<std::size_t>(n));
    for (Index i = 0; i < n; ++i) out[static_cast<std::size_t>(start[static_cast<std::size_t>(cell[static_cast<std::size_t>(i)])]++)] = i;
    return out;
}

void drop_rows(NeighbourList& nl, const std::vector<IndexRange>& rows) {
    // In place: every kept row moves down over the dropped ones before it, in order.
    Index at = 0;
    std::size_t r = 0;
    for (Index i = 0; i < nl.particles; ++i) {
        while (r < rows.size() && rows[r].end <= i) ++r;
        const bool drop = r < rows.size() && rows[r].begin <= i;
        const Index b = nl.offsets[static_cast<std::size_t>(i)], e = nl.offsets[static_cast<std::size_t>(i) + 1];
        nl.offsets[static_cast<std::size_t>(i)] = at;
        if (!drop)
            for (Index p = b; p < e; ++p) nl.indices[static_cast<std::size_t>(at++)] = nl.indices[static_cast<std::size_t>(p)];
    }
    nl.offsets[static_cast<std::size_t>(nl.particles)] = at;
    nl.indices.resize(static_cast<std::size_t>(at));
    nl.indices.shrink_to_fit();
}

void build_reverse_pairs(NeighbourList& nl, ThreadPool& pool) {
    nl.reverse.resize(static_cast<std::size_t>(nl.pairs()));
    const auto* idx = nl.indices.data();
    pool.for_ranges(nl.particles, [&](Index b, Index e) {
        for (Index i = b; i < e; ++i)
            for (Index p = nl.begin(i); p < nl.end(i); ++p) {
                const Index j = idx[p];
                const auto* first = idx + nl.begin(j);
                const auto* it = std::lower_bound(first, idx + nl.end(j), static_cast<NeighbourIndex>(i));
                nl.reverse[static_cast<std::size_t>(p)] = nl.begin(j) + (it - first);
            }
    });
}

template void build_neighbours<2>(VecView<2, const double>, Index, double, ThreadPool&, NeighbourList&,
                                  NeighbourScratch*, bool);
template void build_neighbours<3>(VecView<3, const double>, Index, double, ThreadPool&, NeighbourList&,
                                  NeighbourScratch*, bool);
template void filter_neighbours<2>(VecView<2, const double>, const NeighbourList&, double, ThreadPool&, NeighbourList&,
                                   FilterScratch&, bool);
template void filter_neighbours<3>(VecView<3, const double>, const NeighbourList&, double, ThreadPool&, NeighbourList&,
                                   FilterScratch&, bool);
template class NeighbourBuilder<2>;
template class NeighbourBuilder<3>;
template void visit_neighbours<2>(VecView<2, const double>, Index, double, const std::function<bool(Index)>&,
                                  const std::function<void(Index, Index)>&, const char*);
template void visit_neighbours<3>(VecView<3, const double>, Index, double, const std::function<bool(Index)>&,
                                  const std::function<void(Index, Index)>&, const char*);
template NeighbourList brute_force_neighbours<2>(VecView<2, const double>, Index, double);
template NeighbourList brute_force_neighbours<3>(VecView<3, const double>, Index, double);
template class ParticleOrder<2>;
template class ParticleOrder<3>;
template std::vector<Index> particle_order<2>(VecView<2, const double>, Index, double);
template std::vector<Index> particle_order<3>(VecView<3, const double>, Index, double);

}  // namespace ulsph
