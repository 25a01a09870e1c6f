/// The field registry and structure-of-arrays storage: one aligned, padded array per component.
#pragma once

#include "ulsph/types.hpp"

#include <array>
#include <string>
#include <vector>

namespace ulsph {

enum class Shape { Scalar, Vector, Matrix };
enum class Location { Particle, Pair };

/// Every field a stage can read or write. A scene allocates only those its stages name.
enum class Field : int {
    Position,         ///< x, current position
    InitialPosition,  ///< X, position at t = 0 (the reference of the total Lagrangian form)
    RefPosition,      ///< x^r, position at the last reference update (updated Lagrangian)
    Velocity,         ///< v (holds v^{n-1/2} between steps)
    Force,            ///< -T, the internal force (E - T once the external_force stage has run)
    Mass,             ///< m = rho0 V^0
    Volume,           ///< V^0
    RefVolume,        ///< V^r = det(F^r) V^0
    Correction,       ///< L, inverse of the moment matrix (symmetric)
    GradSum,          ///< beta_i = sum_k w_ik (X_i - X_k) = sum_k V_k gradW_k(X_i)
    DefGrad,          ///< F, total deformation gradient
    RefDefGrad,       ///< F^r, deformation gradient at the last reference update
    StressCorrection, ///< Lambda = P L, the per-particle factor of the force sum
    PairWeight,       ///< per pair: w_ij = V_j W'(r_ij) / r_ij in the reference configuration
    Neighbours,       ///< the CSR neighbour lists (a structure, not an array of values)
    Lattice,          ///< a lattice body's stencil: runs, grid and taps (State::lattice; a structure)
    // Stabilized updated Lagrangian only (METHOD.md section 6):
    HessianPairWeight,  ///< per pair: V_j (W''(r) - W'(r)/r) / r^2, the radial part of V_j HW
    HessianA,           ///< Ah_ps = sum_q A_pqs h_q, the third-order correction contracted with h
    CorrectedH,         ///< l_i = L_i h
    HessianSelf,        ///< Hhat_i(x_i) h, the self weight of the corrected Hessian times h
    IncDefGrad0,        ///< f0_i = sum_j x_j (x) g_j(x_i), the unstabilized incremental gradient
    Piola,              ///< P^r, first Piola stress relative to the reference configuration
    StabilizedStress,   ///< Lambda' = (P + eta Qs) L, the stabilized force's factor (a distributed lattice body's exchange)
    HessianStress,      ///< Gamma = V P Ah, the stabilized force's Hessian factor (a distributed lattice body's exchange)
    // Quadratic-exact Hessian difference only (METHOD.md section 6.2):
    QuadGrad,           ///< per pair: G2_j(x_i), the quadratic-exact gradient weight
    QuadHessH,          ///< per pair: H2_j(x_i) h, the quadratic-exact Hessian weight times h
    IncDefGrad2,        ///< f2_i = sum_j x_j (x) G2_j(x_i)
    // Only when the host applies external forces:
    ExternalForce,      ///< E, the host's force on the particle (body force or coupling), added before the kick
    Count
};

inline constexpr int field_count = static_cast<int>(Field::Count);

struct FieldInfo {
    const char* name;
    Shape shape;
    Location location;
};

inline const FieldInfo& field_info(Field f) {
    static const std::array<FieldInfo, field_count> table{{
        {"position", Shape::Vector, Location::Particle},
        {"initial_position", Shape::Vector, Location::Particle},
        {"reference_position", Shape::Vector, Location::Particle},
        {"velocity", Shape::Vector, Location::Particle},
        {"force", Shape::Vector, Location::Particle},
        {"mass", Shape::Scalar, Location::Particle},
        {"volume", Shape::Scalar, Location::Particle},
        {"reference_volume", Shape::Scalar, Location::Particle},
        {"correction", Shape::Matrix, Location::Particle},
        {"gradient_sum", Shape::Vector, Location::Particle},
        {"deformation_gradient", Shape::Matrix, Location::Particle},
        {"reference_deformation_gradient", Shape::Matrix, Location::Particle},
        {"stress_correction", Shape::Matrix, Location::Particle},
        {"pair_weight", Shape::Scalar, Location::Pair},
        {"neighbour_lists", Shape::Scalar, Location::Pair},
        {"lattice_stencil", Shape::Scalar, Location::Particle},
        {"hessian_pair_weight", Shape::Scalar, Location::Pair},
        {"hessian_a_h", Shape::Matrix, Location::Particle},
        {"correction_h", Shape::Vector, Location::Particle},
        {"hessian_self_h", Shape::Vector, Location::Particle},
        {"incremental_deformation_gradient", Shape::Matrix, Location::Particle},
        {"piola_reference", Shape::Matrix, Location::Particle},
        {"stabilized_stress_correction", Shape::Matrix, Location::Particle},
        {"hessian_stress", Shape::Matrix, Location::Particle},
        {"quadratic_gradient_weight", Shape::Vector, Location::Pair},
        {"quadratic_hessian_weight_h", Shape::Vector, Location::Pair},
        {"quadratic_incremental_deformation_gradient", Shape::Matrix, Location::Particle},
        {"external_force", Shape::Vector, Location::Particle},
    }};
    return table[static_cast<std::size_t>(f)];
}

template <int D>
constexpr int component_count(Shape s) {
    return s == Shape::Scalar ? 1 : s == Shape::Vector ? D : D * D;
}

/// Fields that name a structure of the state (the neighbour lists, the lattice stencil), not arrays
/// of the field stores: stages declare them, nothing allocates them.
inline bool is_structure(Field f) { return f == Field::Neighbours || f == Field::Lattice; }

/// View of a D-vector field: component arrays c[0..D).
template <int D, class T = double>
struct VecView {
    std::array<T*, D> c{};
    Vec<D> get(Index i) const {
        Vec<D> v;
        for (int a = 0; a < D; ++a) v[a] = c[a][i];
        return v;
    }
    void set(Index i, const Vec<D>& v) const {
        for (int a = 0; a < D; ++a) c[a][i] = v[a];
    }
};

/// View of a DxD matrix field, row-major component arrays c[D*p + q].
template <int D, class T = double>
struct MatView {
    std::array<T*, D * D> c{};
    Mat<D> get(Index i) const {
        Mat<D> m;
        for (int p = 0; p < D; ++p)
            for (int q = 0; q < D; ++q) m(p, q) = c[D * p + q][i];
        return m;
    }
    void set(Index i, const Mat<D>& m) const {
        for (int p = 0; p < D; ++p)
            for (int q = 0; q < D; ++q) c[D * p + q][i] = m(p, q);
    }
};

/// Owns the component arrays of the allocated fields; one store for particles, one for pairs.
template <int D>
class FieldStore {
public:
    bool has(Field f) const { return !columns_[idx(f)].empty(); }

    void allocate(Field f, Index n) {
        auto& col = columns_[idx(f)];
        const int nc = component_count<D>(field_info(f).shape);
        if (static_cast<int>(col.size()) != nc) col.resize(static_cast<std::size_t>(nc));
        for (auto& b : col) b.resize(n);
    }
    /// Like allocate, but keeps existing memory when large enough and leaves values unset.
    void allocate_for_overwrite(Field f, Index n) {
        auto& col = columns_[idx(f)];
        const int nc = component_count<D>(field_info(f).shape);
        if (static_cast<int>(col.size()) != nc) col.resize(static_cast<std::size_t>(nc));
        for (auto& b : col) b.resize_for_overwrite(n);
    }
    void release(Field f) { columns_[idx(f)].clear(); }

    double* scalar(Field f) { return component(f, 0); }
    const double* scalar(Field f) const { return component(f, 0); }
    VecView<D> vec(Field f) {
        VecView<D> v;
        for (int a = 0; a < D; ++a) v.c[a] = component(f, a);
        return v;
    }
    VecView<D, const double> vec(Field f) const {
        VecView<D, const double> v;
        for (int a = 0; a < D; ++a) v.c[a] = component(f, a);
        return v;
    }
    MatView<D> mat(Field f) {
        MatView<D> m;
        for (int a = 0; a < D * D; ++a) m.c[a] = component(f, a);
        return m;
    }
    MatView<D, const double> mat(Field f) const {
        MatView<D, const double> m;
        for (int a = 0; a < D * D; ++a) m.c[a] = component(f, a);
        return m;
    }
    double* component(Field f, int a);
    const double* component(Field f, int a) const;

    /// Applies a permutation to every allocated field: new[i] = old[perm[i]].
    void permute(const std::vector<Index>& perm);

    std::size_t bytes() const {
        std::size_t b = 0;
        for (const auto& col : columns_)
            for (const auto& buf : col) b += buf.bytes();
        return b;
    }
    std::vector<Field> allocated() const {
        std::vector<Field> out;
        for (int f = 0; f < field_count; ++f)
            if (!columns_[static_cast<std::size_t>(f)].empty()) out.push_back(static_cast<Field>(f));
        return out;
    }

private:
    static std::size_t idx(Field f) { return static_cast<std::size_t>(f); }
    std::array<std::vector<AlignedBuffer>, field_count> columns_;
};

/// Thrown when a stage touches a field that was never allocated.
std::string missing_field_message(Field f);

}  // namespace ulsph
