// The register loops the lattice-stencil kernels share (stencil.cpp, stabilized_stencil.cpp; not
// installed): a range of particles cut at the runs, each run covered by registers of W consecutive
// particles, the last one ending at the run's end (it overlaps the one before and writes the same
// bits again), a run shorter than W through a register-sized copy; every particle goes through
// the same vector code, so its bits do not depend on its lane, the ranges or the thread count.
#pragma once

#include "ulsph/kernels/stencil.hpp"

#include <xsimd/xsimd.hpp>

#include <algorithm>
#include <array>
#include <cstdint>
#include <type_traits>
#include <utility>

// Internal linkage: a kernel file compiled for another instruction set (the tests' x86-64-v2 and
// -v3 builds) has batches of another width under the same names.
namespace ulsph::kernels {
namespace {
namespace stencil_loops {

using B = xsimd::batch<double>;
constexpr std::int64_t W = static_cast<std::int64_t>(B::size);

/// The runs' parts inside r, each as (run, first particle, past the last).
template <class Body>
inline void for_run_parts(const StencilRun* runs, std::int64_t count, ParticleRange r, Body&& body) {
    // The first run that ends after r.begin.
    const StencilRun* first =
        std::upper_bound(runs, runs + count, r.begin, [](std::int64_t p, const StencilRun& run) { return p < run.particle + run.length; });
    for (const StencilRun* run = first; run != runs + count && run->particle < r.end; ++run) {
        const std::int64_t b = std::max(r.begin, run->particle), e = std::min(r.end, run->particle + run->length);
        if (b < e) body(*run, b, e);
    }
}

/// Registers over particles [b, e) of `run`: body(first particle, its cell, whole) for every
/// register-sized block, with whole = false for one block of fewer than W particles (the caller
/// then works on copies of W values): all of [b, e) when it is shorter than W, else, with
/// `overlap`, none (the last block ends at e and overlaps the one before), without, the tail.
template <class Body>
inline void for_blocks(const StencilRun& run, std::int64_t b, std::int64_t e, bool overlap, Body&& body) {
    const std::int64_t to_cell = run.cell - run.particle;
    if (e - b < W) {
        body(b, b + to_cell, false);
        return;
    }
    if (!overlap) {
        // A kernel that updates its output in place: no register sees a value another has written,
        // the rest through the copy (the same bits: every lane runs the same operations).
        std::int64_t p = b;
        for (; p + W <= e; p += W) body(p, p + to_cell, true);
        if (p < e) body(p, p + to_cell, false);
        return;
    }
    for (std::int64_t p = b;; p += W) {
        const std::int64_t q = std::min(p, e - W);
        body(q, q + to_cell, true);
        if (q == e - W) break;
    }
}

/// Pointers to the W values of particle p (whole) or to copies of the e - p valid ones, zero-padded.
template <std::size_t N>
struct Lanes {
    alignas(64) double copy[N][W];
    std::array<const double*, N> in;
    void gather(const std::array<const double*, N>& src, std::int64_t p, std::int64_t count, bool whole) {
        for (std::size_t k = 0; k < N; ++k) {
            if (whole) {
                in[k] = src[k] + p;
                continue;
            }
            for (std::int64_t l = 0; l < W; ++l) copy[k][l] = l < count ? src[k][p + l] : 0.0;
            in[k] = copy[k];
        }
    }
};

template <std::size_t N>
inline void store(const std::array<double*, N>& dst, std::int64_t p, std::int64_t count, bool whole, const B (&v)[N]) {
    for (std::size_t k = 0; k < N; ++k) {
        if (whole) {
            v[k].store_unaligned(dst[k] + p);
            continue;
        }
        alignas(64) double t[W];
        v[k].store_aligned(t);
        for (std::int64_t l = 0; l < count; ++l) dst[k][p + l] = t[l];
    }
}

inline B at(const double* grid, std::int64_t cell) { return B::load_unaligned(grid + cell); }

/// Every register of the particles of r: body(p, g, in, count, whole) with p the register's first
/// particle and g its cell, `in` the W values of the N particle arrays `src` there (or copies of
/// the count = e - p valid ones, whole = false), acc zeroed for the taps' sums. `overlap = false`
/// for a kernel whose outputs are among its inputs (no register overlaps another).
template <int D, std::size_t N, class Body>
inline void for_registers(const Stencil<D>& st, ParticleRange r, const std::array<const double*, N>& src, Body&& body,
                          bool overlap = true) {
    for_run_parts(st.runs, st.run_count, r, [&](const StencilRun& run, std::int64_t b, std::int64_t e) {
        for_blocks(run, b, e, overlap, [&](std::int64_t p, std::int64_t g, bool whole) {
            Lanes<N> in;
            in.gather(src, p, e - p, whole);
            B acc[D][D];
            for (int a = 0; a < D; ++a)
                for (int c = 0; c < D; ++c) acc[a][c] = B(0.0);
            body(p, g, in, e - p, whole, acc);
        });
    });
}

template <int D, template <int, unsigned> class Class, class... Args>
inline void every_class(Args&&... args) {
    [&]<unsigned... M>(std::integer_sequence<unsigned, M...>) { (Class<D, M + 1>::run(args...), ...); }
    (std::make_integer_sequence<unsigned, (1u << D) - 1>{});
}

/// f(std::integral_constant<unsigned, Mask>) for every tap class Mask = 1 .. 2^D - 1, in order.
template <int D, class F>
inline void for_each_class(F&& f) {
    [&]<unsigned... M>(std::integer_sequence<unsigned, M...>) { (f(std::integral_constant<unsigned, M + 1>{}), ...); }
    (std::make_integer_sequence<unsigned, (1u << D) - 1>{});
}

}  // namespace stencil_loops
}  // namespace
}  // namespace ulsph::kernels
