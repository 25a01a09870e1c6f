/// The kernel correction and the Hessian correction (METHOD.md sections 3 and 6) as pure functions
/// over plain arrays (CSR pair lists, SoA spans, a particle range; the conventions of
/// total_lagrangian.hpp). Run at every reference update. A caller may run disjoint ranges on
/// different threads: a call writes the pairs and particles of its own range only. The scalar
/// reference the tests compare with is kernels/reference/ulsph/kernels/correction_reference.hpp
/// (test-only, not installed).
///
/// Per pair (i, j), dX = X_i - X_j, r = |dX|: w_ij = V_j W'(r)/r, wa_ij = V_j (W''(r) - W'(r)/r)/r^2.
/// Per particle: L_i = M_i^-1 with M_i = -sum_j w_ij dX dX; beta_i = sum_j w_ij dX; with the Hessian
/// also l_i = L_i h, Ah_i = A_i h and the self term Hhat_i(x_i) h (the factored pair form of
/// ARCHITECTURE.md).
#pragma once

#include "ulsph/kernels/smoothing.hpp"
#include "ulsph/kernels/total_lagrangian.hpp"

#include <array>
#include <cstdint>

namespace ulsph::kernels {

/// What the corrections write per particle. The Hessian spans are used only with `hessian`.
template <int D>
struct CorrectionOutputs {
    MatOut<D> L{};        ///< M^-1 (symmetrised), zero when the particle is rejected
    VecOut<D> beta{};     ///< sum_j w_ij dX_ij
    MatOut<D> Ah{};       ///< A_i h: the third-order correction contracted with h
    VecOut<D> Lh{};       ///< L_i h
    VecOut<D> self{};     ///< Hhat_i(x_i) h
    double* condition{};  ///< smallest ratio of the moment matrices' extreme eigenvalues (-1 if not positive)
};

struct CorrectionOptions {
    bool hessian = false;
    double h = 0.0;                     ///< each component of the stabilization vector h
    double min_condition_ratio = 1e-8;  ///< below it L (and the Hessian terms) are left zero
};

/// Unique index pairs p <= q and triples p <= q <= s of symmetric tensors.
template <int D>
struct Sym {
    static constexpr int n2 = D * (D + 1) / 2;
    static constexpr int n3 = D * (D + 1) * (D + 2) / 6;
    std::array<std::array<int, 2>, n2> two{};
    std::array<std::array<int, 3>, n3> three{};
    constexpr Sym() {
        int k = 0;
        for (int p = 0; p < D; ++p)
            for (int q = p; q < D; ++q) two[k++] = {p, q};
        k = 0;
        for (int p = 0; p < D; ++p)
            for (int q = p; q < D; ++q)
                for (int s = q; s < D; ++s) three[k++] = {p, q, s};
    }
};

/// Per-particle pair sums over the neighbours k of i, dX = X_i - X_k:
///   M2 = sum w dX dX, beta = sum w dX, sw = sum w                              (gradient)
///   Mx = sum V dX dX, m0 = sum V dX, S2 = sum wa dX dX, S3 = sum wa dX dX dX   (Hessian)
template <int D>
struct CorrectionMoments {
    std::array<double, Sym<D>::n2> M2{}, Mx{}, S2{};
    std::array<double, Sym<D>::n3> S3{};
    std::array<double, D> beta{}, m0{};
    double sw = 0.0;
};

/// The dense per-particle algebra from the moments: L, beta and the Hessian terms of particle i
/// (volume Vi, w0 = W''(0)). Shared by the SIMD kernel and the reference.
template <int D>
void finish_correction(const CorrectionMoments<D>& m, double Vi, double w0, const CorrectionOptions& o,
                       std::int64_t i, const CorrectionOutputs<D>& out);

/// The kernel (and with o.hessian the Hessian) correction of the particles of r: writes w (and wa)
/// for their pairs and `out` for the particles. Block by block of particles, the neighbours' data
/// are gathered once into per-pair scratch (thread-local, kept between calls), the kernel
/// derivatives are a flat SIMD loop over the block's pairs, the moment sums SIMD loops over each
/// particle's contiguous pairs.
template <int D>
void kernel_correction(const Kernel<D>& kernel, PairLists pl, VecIn<D> X, const double* V, const CorrectionOptions& o,
                       ParticleRange r, double* w, double* wa, const CorrectionOutputs<D>& out);

/// Useful flops of one pair of kernel_correction (the counters of bench_kernels), without the
/// kernel's radial formula: gradient (dX, r^2, w dX, the M2 and beta sums) and the Hessian's extra sums.
template <int D>
struct CorrectionPairCost {
    static constexpr double gradient_flops = 3.0 * D + 1 + 2.0 * (Sym<D>::n2 + D + 1);
    static constexpr double hessian_flops = 2.0 * (2 * Sym<D>::n2 + Sym<D>::n3 + D) + Sym<D>::n2 + Sym<D>::n3;
    static constexpr double stream_bytes = 4 + 8 * 2;  // the index, w and wa written (the scratch stays in cache)
};

}  // namespace ulsph::kernels
