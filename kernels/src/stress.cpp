// The stress kernel of total_lagrangian.hpp on xsimd batches: W particles per register (8 with
// AVX-512, 4 with AVX2), their F, L and F^r components loaded straight from the SoA spans.
// P = a F + b cof F with the law's coefficients of J and tr C (material.hpp), then P^r and
// Lambda = P L as FMA chains. Every operation is lane by lane, so a particle's bits do not depend
// on its lane; a batch cut by the range's ends runs the same code, at the same call site, on a
// copy whose missing lanes hold F = I (and L = 0): its particles get the bits a whole batch gives
// them, whatever the ranges. The scalar twin (Eigen, per particle) is reference::stress in
// kernels/reference/.
#include "ulsph/kernels/material.hpp"
#include "ulsph/kernels/total_lagrangian.hpp"

#include <xsimd/xsimd.hpp>

#include <algorithm>
#include <cstdint>
#if defined(__SSE2__)
#include <immintrin.h>
#endif

namespace ulsph::kernels {

namespace {

using batch = xsimd::batch<double>;
inline constexpr std::int64_t W = std::int64_t(batch::size);
/// Batches per block, their stages interleaved: the law's log and exp are long dependency chains,
/// and two independent ones keep the core busy (about 1.4 times the rate of one on the AMD EPYC
/// here).
inline constexpr int B = 2;
/// Particles per block.
inline constexpr std::int64_t N = B * W;

/// Where a block's inputs are: component arrays, read at [o, o + N) (the spans at the block, or
/// the copy of a cut block at 0).
template <int D>
struct BlockIn {
    const double* F[D * D];
    const double* L[D * D];
    const double* Fr[D * D];  ///< with `updated` only
    const double* V0;
    const double* Vr;
    bool updated;
};
/// A block's results, N lanes per row.
template <int D>
struct BlockOut {
    alignas(64) double Lambda[D * D][N];
    alignas(64) double P[D * D][N];
    alignas(64) double bad[N];  ///< 1 where J <= 0 or F is not finite (the stress is zero there)
};

/// The stress of the block at o; returns whether a lane is bad. Not inlined: the one copy of the
/// arithmetic serves whole and cut blocks alike, so that no compiler choice (FMA contraction)
/// can differ between them.
template <int D, class Law>
[[gnu::noinline]] bool block_stress(const Law& law, const BlockIn<D>& in, std::int64_t o, BlockOut<D>& out) {
    constexpr int K = D * D;
    const batch zero(0.0);
    batch F[B][K], cof[B][K], J[B], trC[B], P[B][K];
    xsimd::batch_bool<double> bad[B];
    for (int u = 0; u < B; ++u) {
        for (int k = 0; k < K; ++k) F[u][k] = xsimd::load_unaligned(in.F[k] + o + u * W);
        auto f = [&](int a, int c) -> const batch& { return F[u][D * a + c]; };
        // cof F = J F^-T.
        if constexpr (D == 2) {
            cof[u][0] = f(1, 1), cof[u][1] = -f(1, 0), cof[u][2] = -f(0, 1), cof[u][3] = f(0, 0);
            J[u] = xsimd::fms(f(0, 0), f(1, 1), f(0, 1) * f(1, 0));
            trC[u] = batch(1.0);
        } else {
            for (int a = 0; a < 3; ++a)
                for (int c = 0; c < 3; ++c) {
                    const int a1 = (a + 1) % 3, a2 = (a + 2) % 3, c1 = (c + 1) % 3, c2 = (c + 2) % 3;
                    cof[u][3 * a + c] = xsimd::fms(f(a1, c1), f(a2, c2), f(a1, c2) * f(a2, c1));
                }
            J[u] = xsimd::fma(f(0, 2), cof[u][2], xsimd::fma(f(0, 1), cof[u][1], f(0, 0) * cof[u][0]));
            trC[u] = batch(0.0);
        }
        // Finite F and J: every x * 0 is 0 (inf * 0 and NaN * 0 are NaN).
        batch probe = J[u] * zero;
        for (int k = 0; k < K; ++k) {
            trC[u] = xsimd::fma(F[u][k], F[u][k], trC[u]);
            probe = xsimd::fma(F[u][k], zero, probe);
        }
        bad[u] = !((J[u] > zero) & (probe == zero));
    }
    PiolaCoefficients<batch> ab[B];
    for (int u = 0; u < B; ++u) ab[u] = law.piola_coefficients(J[u], trC[u]);
    for (int u = 0; u < B; ++u)
        for (int k = 0; k < K; ++k) P[u][k] = xsimd::fma(ab[u].a, F[u][k], ab[u].b * cof[u][k]);
    if (in.updated) {
        // P^r = (V^0 / V^r) P F^rT.
        for (int u = 0; u < B; ++u) {
            batch Fr[K], Pr[K];
            for (int k = 0; k < K; ++k) Fr[k] = xsimd::load_unaligned(in.Fr[k] + o + u * W);
            const batch s = xsimd::load_unaligned(in.V0 + o + u * W) / xsimd::load_unaligned(in.Vr + o + u * W);
            for (int a = 0; a < D; ++a)
                for (int c = 0; c < D; ++c) {
                    batch v = P[u][D * a] * Fr[D * c];
                    for (int k = 1; k < D; ++k) v = xsimd::fma(P[u][D * a + k], Fr[D * c + k], v);
                    Pr[D * a + c] = v * s;
                }
            for (int k = 0; k < K; ++k) P[u][k] = Pr[k];
        }
    }
    bool any = false;
    for (int u = 0; u < B; ++u) {
        batch L[K];
        for (int k = 0; k < K; ++k) L[k] = xsimd::load_unaligned(in.L[k] + o + u * W);
        for (int a = 0; a < D; ++a)
            for (int c = 0; c < D; ++c) {
                batch v = P[u][D * a] * L[c];
                for (int k = 1; k < D; ++k) v = xsimd::fma(P[u][D * a + k], L[D * k + c], v);
                xsimd::select(bad[u], zero, v).store_aligned(out.Lambda[D * a + c] + u * W);
            }
        for (int k = 0; k < K; ++k) xsimd::select(bad[u], zero, P[u][k]).store_aligned(out.P[k] + u * W);
        xsimd::select(bad[u], batch(1.0), zero).store_aligned(out.bad + u * W);
        any = any || xsimd::any(bad[u]);
    }
    return any;
}

/// A cut block's inputs: the range's particles in their lanes, F = I, L = 0 (F^r = I, V = 1) in
/// the others.
template <int D>
struct CutBlock {
    alignas(64) double F[D * D][N], L[D * D][N], Fr[D * D][N], V0[N], Vr[N];
};

inline bool aligned(const double* p) { return reinterpret_cast<std::uintptr_t>(p) % 64 == 0; }

/// N values from a block's row to dst: non-temporal stores with `stream` (dst 64-byte aligned).
inline void put_row(const double* row, double* dst, bool stream) {
    for (std::int64_t u = 0; u < N; u += W) {
        const batch v = xsimd::load_aligned(row + u);
#if defined(__AVX512F__)
        if (stream && W == 8) {
            _mm512_stream_pd(dst + u, v);
            continue;
        }
#elif defined(__AVX__)
        if (stream && W == 4) {
            _mm256_stream_pd(dst + u, v);
            continue;
        }
#endif
        v.store_unaligned(dst + u);
    }
}

/// Orders the non-temporal stores before what the caller does next (the pool's hand-over).
inline void stream_fence() {
#if defined(__SSE2__)
    _mm_sfence();
#endif
}

}  // namespace

template <int D, class Law>
std::int64_t stress(const Law& law, MatIn<D> F, MatIn<D> L, const ReferenceState<D>& ref, ParticleRange r,
                    MatOut<D> Lambda, MatOut<D> P, double* force_rec, StressRecord what) {
    constexpr int K = D * D;
    const bool updated = ref.Fr[0] != nullptr;
    BlockIn<D> spans{}, copy{};
    CutBlock<D> cut;
    for (int k = 0; k < K; ++k) {
        spans.F[k] = F[k], spans.L[k] = L[k], spans.Fr[k] = ref.Fr[k];
        copy.F[k] = cut.F[k], copy.L[k] = cut.L[k], copy.Fr[k] = cut.Fr[k];
    }
    spans.V0 = ref.V0, spans.Vr = ref.Vr, spans.updated = updated;
    copy.V0 = cut.V0, copy.Vr = cut.Vr, copy.updated = updated;
    BlockOut<D> out;
    const auto& rows = what == StressRecord::Piola ? out.P : out.Lambda;
    std::int64_t first = -1;
    // Lambda and P of whole blocks go straight to memory when every span is 64-byte aligned
    // (their lines are whole): no one reads them this step (the force reads the records).
    bool stream = true;
    for (int k = 0; k < K; ++k)
        stream = stream && aligned(Lambda[k]) && (!P[0] || aligned(P[k]));
    // Blocks start at multiples of N (aligned loads when the spans are); the first and the last
    // may be cut by the range.
    for (std::int64_t s = r.begin - r.begin % N; s < r.end; s += N) {
        const std::int64_t lo = std::max(s, r.begin), hi = std::min(s + N, r.end);
        bool bad;
        if (lo == s && hi == s + N) {
            // F and L two blocks ahead: 18 (or 27) read streams are more than the hardware
            // prefetcher keeps up with (about 5% on the AMD EPYC here at 125k particles).
            if (s + 3 * N <= r.end)
                for (int k = 0; k < K; ++k)
                    for (std::int64_t u = 2 * N; u < 3 * N; u += 8) {
                        __builtin_prefetch(F[k] + s + u, 0, 0);
                        __builtin_prefetch(L[k] + s + u, 0, 0);
                    }
            bad = block_stress<D, Law>(law, spans, s, out);
            for (int k = 0; k < K; ++k) put_row(out.Lambda[k], Lambda[k] + s, stream);
            if (P[0])
                for (int k = 0; k < K; ++k) put_row(out.P[k], P[k] + s, stream);
        } else {
            for (std::int64_t l = 0; l < N; ++l) {
                const std::int64_t i = s + l;
                const bool here = i >= lo && i < hi;
                for (int k = 0; k < K; ++k) {
                    const double I = k % (D + 1) == 0 ? 1.0 : 0.0;
                    cut.F[k][l] = here ? F[k][i] : I;
                    cut.L[k][l] = here ? L[k][i] : 0.0;
                    if (updated) cut.Fr[k][l] = here ? ref.Fr[k][i] : I;
                }
                if (updated) cut.V0[l] = here ? ref.V0[i] : 1.0, cut.Vr[l] = here ? ref.Vr[i] : 1.0;
            }
            bad = block_stress<D, Law>(law, copy, 0, out);
            for (int k = 0; k < K; ++k)
                for (std::int64_t i = lo; i < hi; ++i) {
                    Lambda[k][i] = out.Lambda[k][i - s];
                    if (P[0]) P[k][i] = out.P[k][i - s];
                }
        }
        if (force_rec)
            for (std::int64_t i = lo; i < hi; ++i) {
                double* q = force_rec + force_record::stride * i;
                for (int a = 0; a < D; ++a)
                    for (int c = 0; c < D; ++c) q[4 * a + c] = rows[D * a + c][i - s];
            }
        if (bad && first < 0)
            for (std::int64_t i = lo; i < hi && first < 0; ++i)
                if (out.bad[i - s] != 0.0) first = i;
    }
    if (stream) stream_fence();
    return first;
}

#define ULSPH_INSTANTIATE(D)                                                                                     \
    template std::int64_t stress<D, NearlyIncompressibleNeoHookean>(                                            \
        const NearlyIncompressibleNeoHookean&, MatIn<D>, MatIn<D>, const ReferenceState<D>&, ParticleRange,     \
        MatOut<D>, MatOut<D>, double*, StressRecord);                                                           \
    template std::int64_t stress<D, CompressibleNeoHookean>(const CompressibleNeoHookean&, MatIn<D>, MatIn<D>,  \
                                                            const ReferenceState<D>&, ParticleRange, MatOut<D>, \
                                                            MatOut<D>, double*, StressRecord);
ULSPH_INSTANTIATE(2)
ULSPH_INSTANTIATE(3)
#undef ULSPH_INSTANTIATE

}  // namespace ulsph::kernels
