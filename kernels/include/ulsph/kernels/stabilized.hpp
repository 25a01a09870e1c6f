/// The per-step pair kernels of the stabilized updated Lagrangian form (METHOD.md section 6, paper
/// eq. 17-20) as pure functions over plain arrays, like total_lagrangian.hpp: CSR pair lists,
/// per-pair weights, particle SoA spans, 64-byte aligned gather records and a particle range. They
/// write particle i of their range only and sum each particle's pairs in a fixed order, so results
/// do not depend on the ranges. The scalar references the tests compare them with are in
/// kernels/reference/ (test-only, not installed).
///
/// Notation (engine/src/stabilized_stages.cpp): in the reference configuration x^r, V^r, for the pair
/// (i, j): dX_ij = x^r_i - x^r_j, w_ij = V_j W'/r, wa_ij = V_j (W'' - W'/r)/r^2; per particle
/// l_i = L_i h, Ah_i = A_i h, beta_i = sum_j w_ij dX_ij and the self term Hself_i = Hhat_i(x_i) h;
/// h = hc (1, ..., 1) (hc = Settings::stabilization_component()), so dX . h = hc sum_a dX_a.
/// Then g_j(x_i) = L_i w_ij dX_ij and Hhat_j(x_i) h = wa_ij (dX_ij . h) dX_ij + w_ij h + V_j Ah_i dX_ij.
///
/// Every record has the same layout in 2-D and 3-D (3-D sizes; 2-D leaves the third row and
/// column zero), so one SIMD form serves both.
#pragma once

#include "ulsph/kernels/total_lagrangian.hpp"

namespace ulsph::kernels {

/// Gather record of the stabilized F's second pass: lanes 0..D x_j, lane 3 V^r_j, lanes 4..4+D
/// x^r_j; f0_j entry k (row-major) at lane 8 + k for k < 8, entry 8 (3-D) at lane 7. Two lines.
namespace stabilized_gradient_record {
inline constexpr int stride = 16;
/// Zeroes [r.begin, r.end) and writes x^r and V^r: once per reference.
template <int D> void pack_reference(VecIn<D> Xr, const double* Vr, ParticleRange r, double* rec);
/// Writes x: every step.
template <int D> void pack_positions(VecIn<D> x, ParticleRange r, double* rec);
/// Writes f0 (the first pass's incremental gradient): every step.
template <int D> void pack_increment(MatIn<D> f0, ParticleRange r, double* rec);
}  // namespace stabilized_gradient_record

/// Gather record of the Q pass: P^r_j row a at lanes 4a..4a+D, l_j,a at lane 4a + 3, x^r_j at
/// lanes 12..12+D: the force_record layout with P in place of Lambda, so StressUpdate writes P
/// straight into it (stress() with StressRecord::Piola). Two lines.
namespace stabilized_stress_record {
inline constexpr int stride = 16;
static_assert(stride == force_record::stride);
/// Zeroes [r.begin, r.end) and writes l and x^r: once per reference (P after it).
template <int D> void pack_reference(VecIn<D> Xr, VecIn<D> l, ParticleRange r, double* rec);
/// Writes P (when the stress kernel did not).
template <int D> void pack_stress(MatIn<D> P, ParticleRange r, double* rec);
}  // namespace stabilized_stress_record

/// Gather record of the force's second pass, written by the Q pass: rows of the three matrices
/// gathered at j, each row a in 4 lanes (entries at lanes 0..D, zero-padded):
///   A_j = [Lambda'_j | P_j 1] (lane 3 the row sum of P_j) at 4a, x^r_j at 12..12+D,
///   Gamma_j = V_j P_j Ah_j at 16 + 4a, P_j at 28 + 4a. Five lines.
namespace stabilized_force_record {
inline constexpr int stride = 40;
inline constexpr int a_row = 0, position = 12, gamma_row = 16, piola_row = 28;
/// Zeroes [r.begin, r.end) and writes x^r: once per reference.
template <int D> void pack_reference(VecIn<D> Xr, ParticleRange r, double* rec);
}  // namespace stabilized_force_record

/// Stabilized F, second pass (paper eq. 17-18):
///   f_i = f0_i + eta [sum_j (x_j - x_i) (x) Hhat_j(x_i) h - sum_j (f0_j - f0_i) (g_j(x_i) . h)],
///   F_i = f_i F^r_i,
/// the self weights dropping out (sum_j Hhat_j = 0, sum_j g_j = 0). `rec` holds
/// stabilized_gradient_records (x, x^r, V^r, f0); l and Ah are those of particle i.
template <int D>
void stabilized_gradient(PairLists pl, const double* w, const double* wa, const double* rec, VecIn<D> l, MatIn<D> Ah,
                         MatIn<D> Fr, double eta, double hc, ParticleRange r, MatOut<D> F);

/// The Q pass of the stabilized force: Qs_i = sum_j w_ij (dX_ij . l_j) P_j + (beta_i . l_i) P_i,
/// Lambda'_i = (P_i + eta Qs_i) L_i (folds the -eta sum_k Q_k g_j(x_k) term), Gamma_i = V_i P_i Ah_i.
/// Reads stabilized_stress_records (P, l, x^r); writes A, Gamma and P of particle i into its
/// stabilized_force_record (`out`; x^r there is left as packed).
template <int D>
void stabilized_stress_factor(PairLists pl, const double* w, const double* rec, VecIn<D> beta, MatIn<D> L,
                              MatIn<D> Ah, const double* V, double eta, ParticleRange r, double* out);

/// Stabilized internal force, second pass (paper eq. 19-20):
///   -T_i = V_i [sum_j w_ij Lambda'_j dX_ij + Lambda'_i beta_i]
///          - eta V_i [sum_j (P_j (wa_ij (dX_ij . h) dX_ij + w_ij h) - Gamma_j dX_ij) + P_i Hself_i].
/// `rec` holds stabilized_force_records.
template <int D>
void stabilized_force(PairLists pl, const double* w, const double* wa, const double* rec, VecIn<D> beta,
                      VecIn<D> self, const double* V, double eta, double hc, ParticleRange r, VecOut<D> f);

/// Useful flops of one pair of the kernels above (3-D; the SIMD forms do more lane work) and the
/// bytes: streamed, w, wa and the 32-bit index; gathered, the neighbour's record.
struct StabilizedPairCost {
    // dx, dX, sum dX, dX.l, Ah dX, Hh, dx (x) Hh, f0 difference term
    static constexpr double gradient_flops = 3 + 3 + 2 + 5 + 15 + 9 + 9 + 2 + 27;
    // dX, dX.l_j, w c, Qs += c P_j
    static constexpr double q_flops = 3 + 5 + 1 + 18;
    // dX, sum dX, hv, Lambda' dX, P hv, Gamma dX
    static constexpr double force_flops = 3 + 2 + 8 + 18 + 18 + 18 + 6;
    static constexpr double stream_bytes = 8 + 8 + 4;
    static constexpr double q_stream_bytes = 8 + 4;
    static constexpr double gradient_record_bytes = 8 * stabilized_gradient_record::stride;
    static constexpr double q_record_bytes = 8 * stabilized_stress_record::stride;
    static constexpr double force_record_bytes = 8 * stabilized_force_record::stride;
};

}  // namespace ulsph::kernels
