/// The per-step pair kernels of the corrected SPH solid (METHOD.md sections 3-7) as pure functions
/// over plain arrays: CSR pair lists with 32-bit neighbour indices, per-pair weights, particle
/// structure-of-arrays component spans and a particle range [begin, end). They know nothing of the
/// engine's State, fields, pipeline or thread pool; a caller may run disjoint ranges on different
/// threads (each kernel writes particle i of its own range only). The SIMD forms (AVX2 and FMA when
/// compiled for them, a portable loop otherwise) sum each particle's pairs in a fixed order, so results
/// do not depend on how the particles are split into ranges. The scalar references the tests compare
/// them with are in kernels/reference/ (test-only, not installed).
///
/// Notation (the factored pair form of stages.hpp): for the pair (i, j), w_ij = V_j W'(r_ij) / r_ij
/// in the reference configuration, dX_ij = X_i - X_j.
#pragma once

#include <array>
#include <cstdint>

namespace ulsph::kernels {

/// CSR pair lists: particle i's pairs are p in [offsets[i], offsets[i+1]), its neighbours
/// indices[p]; every per-pair array is indexed by p.
struct PairLists {
    const std::int64_t* offsets;
    const std::uint32_t* indices;
};

/// The particles a call works on: [begin, end).
struct ParticleRange {
    std::int64_t begin, end;
};

/// Component spans of a particle field: D arrays for a vector, D*D row-major (c[D*a + b] holds
/// entry (a, b)) for a matrix. A matrix span whose c[0] is null means "not given".
template <int D> using VecIn = std::array<const double*, D>;
template <int D> using VecOut = std::array<double*, D>;
template <int D> using MatIn = std::array<const double*, D * D>;
template <int D> using MatOut = std::array<double*, D * D>;

/// The gather record of the deformation gradient: particle j's x_j (lanes 0..D) and X_j (lanes
/// 4..4+D), zero-padded: one 64-byte line per particle (the buffer 64-byte aligned).
namespace gradient_record {
inline constexpr int stride = 8;
/// Writes X and zeroes the padding of [r.begin, r.end): once per reference.
template <int D> void pack_reference(VecIn<D> X, ParticleRange r, double* rec);
/// Writes x (lanes 0..D): every step.
template <int D> void pack_positions(VecIn<D> x, ParticleRange r, double* rec);
}  // namespace gradient_record

/// The gather record of the internal force: particle j's Lambda_j by rows (row a at lanes
/// 4a..4a+D) and X_j (lanes 12..12+D), zero-padded: two 64-byte lines per particle.
namespace force_record {
inline constexpr int stride = 16;
/// Writes X and zeroes the padding of [r.begin, r.end): once per reference.
template <int D> void pack_reference(VecIn<D> X, ParticleRange r, double* rec);
/// Writes Lambda: every step (the stress kernel can write it instead, see stress()).
template <int D> void pack_stress(MatIn<D> Lambda, ParticleRange r, double* rec);
}  // namespace force_record

/// Deformation gradient (METHOD.md sections 3-4): F_i = [sum_j w_ij (x_j - x_i) (x) dX_ij] L_i,
/// times F^r_i when Fr is given (updated Lagrangian: F = f F^r). `rec` holds gradient records.
template <int D>
void deformation_gradient(PairLists pl, const double* w, const double* rec, MatIn<D> L, MatIn<D> Fr,
                          ParticleRange r, MatOut<D> F);

/// The updated-Lagrangian inputs of the stress: F^r, V^0 and V^r (all null for total Lagrangian).
template <int D>
struct ReferenceState {
    MatIn<D> Fr{};
    const double* V0 = nullptr;
    const double* Vr = nullptr;
};

/// What stress() writes into the records it is given: Lambda (force_record, the total and plain
/// updated Lagrangian force) or P (stabilized_stress_record of stabilized.hpp, the same layout).
enum class StressRecord { Lambda, Piola };

/// First Piola stress and Lambda_i = P_i L_i (METHOD.md section 7); updated Lagrangian:
/// P^r = (V^0 / V^r) P(F) F^rT. Writes Lambda (and P when P.c[0] is given, and Lambda, or P with
/// StressRecord::Piola, into the records when force_rec is given). A particle with J <= 0 or a non-finite F gets zero
/// stress; the return value is the first such particle of the range, or -1.
/// Law is NearlyIncompressibleNeoHookean or CompressibleNeoHookean (material.hpp). SIMD over
/// particles (xsimd, kernels/src/stress.cpp): P = a F + b cof F with the law's
/// piola_coefficients; a particle's bits do not depend on the range. Its scalar twin is
/// reference::stress (Eigen, law.piola).
template <int D, class Law>
std::int64_t stress(const Law& law, MatIn<D> F, MatIn<D> L, const ReferenceState<D>& ref, ParticleRange r,
                    MatOut<D> Lambda, MatOut<D> P, double* force_rec, StressRecord what = StressRecord::Lambda);

/// Internal force in gather form (METHOD.md sections 4-5):
/// -T_i = V_i [sum_j w_ij Lambda_j dX_ij + Lambda_i beta_i]. `rec` holds force records (Lambda_i
/// of the self term is read from them too).
template <int D>
void internal_force(PairLists pl, const double* w, const double* rec, VecIn<D> beta, const double* V,
                    ParticleRange r, VecOut<D> f);

/// Useful flops of one pair in the kernels above and its bytes (the counters of bench_kernels):
/// streamed, the pair's weight and 32-bit index; gathered, the neighbour's record (mostly from
/// cache: consecutive particles share most neighbours).
template <int D>
struct PairCost {
    static constexpr double gradient_flops = 2.0 * D + 2.0 * D * D;  // dx, dX, w dX, D*D FMAs
    static constexpr double force_flops = 2.0 * D + 2.0 * D * D;     // dX, w dX, D*D FMAs
    static constexpr double stream_bytes = 8 + 4;
    static constexpr double gradient_record_bytes = 8 * gradient_record::stride;
    static constexpr double force_record_bytes = 8 * force_record::stride;
};

}  // namespace ulsph::kernels
