/// The zero-energy-mode indicator (METHOD.md section 8; the `mode_indicator` output) as a pure
/// function over plain arrays, like total_lagrangian.hpp: over a particle's pairs (the initial
/// neighbours), how far the neighbours depart from the local affine map F_i,
///   e_i = sum_j W_ij |x_j - x_i - F_i (X_j - X_i)| / sum_j W_ij |X_j - X_i|,  W_ij = W(|X_j - X_i|),
/// 0 for a particle without neighbours. Writes e of the particles of the range only, summing
/// each particle's pairs in list order. The scalar twin the test compares it with (brute force,
/// without the lists) is kernels/reference/ulsph/kernels/mode_indicator_reference.hpp.
#pragma once

#include "ulsph/kernels/smoothing.hpp"
#include "ulsph/kernels/total_lagrangian.hpp"

namespace ulsph::kernels {

template <int D>
void mode_indicator(const Kernel<D>& kernel, PairLists pl, VecIn<D> x, VecIn<D> X, MatIn<D> F, ParticleRange r,
                    double* e);

}  // namespace ulsph::kernels
