/// Scalar reference implementations of the corrections (METHOD.md sections 3 and 6), written
/// straight from the formulas, pair by pair, for tests and cross-checks against the stages and
/// against tools/sph_weights.py. Slow; never used by the solver.
#pragma once

#include "ulsph/state.hpp"

#include <map>
#include <vector>

namespace ulsph::reference {

/// Weights of one particle: one entry per CSR neighbour, plus the self weight.
template <class T>
struct Weights {
    std::vector<T> neighbours;
    T self;
};

/// g_k(x_i) = V_k L(x_i) gradW_k(x_i), self = -sum_k g_k, in the configuration `position`.
template <int D>
Weights<Vec<D>> corrected_gradient(const State<D>& s, const Settings& settings, Index i, Field position, Field volume);

/// Hhat_k(x_i) = V_k [HW_k(x_i) + delta_ik B(x_i) + A(x_i).(x_i - x_k)].
template <int D>
Weights<Mat<D>> corrected_hessian(const State<D>& s, const Settings& settings, Index i, Field position, Field volume);

/// The quadratic-exact weights of METHOD.md section 6.2 at x_i: gradient G2_k(x_i) and Hessian
/// H2_k(x_i), self = -sum_k, from a full least-squares solve on the unscaled basis.
template <int D>
struct QuadraticWeights {
    Weights<Vec<D>> gradient;
    Weights<Mat<D>> hessian;
};
template <int D>
QuadraticWeights<D> quadratic_weights(const State<D>& s, const Settings& settings, Index i, Field position, Field volume);

/// Stabilized weights s_j(x_i) = g_j(x_i) + eta [Hhat_j(x_i) h - sum_k g_j(x_k) (g_k(x_i).h)]
/// for every j of the two-ring of i (i itself included), h = h_scale dx (1, ..., 1); with
/// settings.hessian = Quadratic, H2 and G2 take the places of Hhat and the inner g (section 6.2).
template <int D>
std::map<Index, Vec<D>> stabilized_weights(const State<D>& s, const Settings& settings, Index i, Field position,
                                           Field volume);

/// The corrected weights g_j(X_i) = L_i w_ij dX_ij the state holds for particle i's neighbours
/// (CSR order, no self weight), from its correction L and pair weights w, in its reference
/// configuration (x^r if it has one, else X).
template <int D>
std::vector<Vec<D>> stored_weights(const State<D>& s, Index i);

/// The corrected gradient of a field psi given per particle (internal order) with the state's
/// weights: sum_k psi_k g_k(X_i), self weight included.
template <int D>
Vec<D> stored_gradient(const State<D>& s, Index i, const double* psi);

}  // namespace ulsph::reference
