/// The physics stages of the corrected SPH solid solver. Each cites its equation in
/// METHOD.md; the formulas themselves live in kernels/ (smoothing kernels, materials).
///
/// Notation of the factored pair form used throughout: for the pair (i, j) of the reference
/// configuration (positions X, volumes V), w_ij = V_j W'(r_ij) / r_ij and dX_ij = X_i - X_j, so
/// that V_j gradW_j(X_i) = w_ij dX_ij and the corrected weight is g_j(X_i) = L_i w_ij dX_ij.
#pragma once

#include <algorithm>

#include "ulsph/kernels/material.hpp"
#include "ulsph/kernels/smoothing.hpp"
#include "ulsph/stage.hpp"

#include <memory>
#include <variant>
#include <vector>

namespace ulsph {

using Material = std::variant<kernels::NearlyIncompressibleNeoHookean, kernels::CompressibleNeoHookean>;
Material make_material(const MaterialSettings& m);

/// Builds the CSR neighbour lists in the reference configuration (support radius 2h).
template <int D>
class NeighbourSearch final : public Stage<D> {
public:
    explicit NeighbourSearch(Field reference) : reference_(reference) {}
    std::string name() const override { return "neighbour_search"; }
    Access access() const override { return {{reference_}, {Field::Neighbours}, {reference_}}; }
    void run(StepContext<D>& ctx) override;
    bool computes_ghosts() const override { return true; }

private:
    Field reference_;
    NeighbourBuilder<D> builder_;  ///< keeps Verlet candidates across reference updates
};

/// Corrected gradient (METHOD.md section 3): L_i = [sum_k V_k gradW_k(X_i) (x) (X_k - X_i)]^-1,
/// stored with w_ij and beta_i = sum_k w_ik dX_ik. With `hessian`, also the corrected Hessian
/// of section 6 (A and B corrections) in the factored form the stabilized stages use. Fails
/// on a singular or ill-conditioned moment matrix, naming the particle.
///
/// The stage hands particle ranges to the pure kernel kernels::kernel_correction
/// (kernels/correction.hpp: SIMD over pairs, xsimd). `simd = false` selects its scalar reference
/// (kernels/reference/, Eigen, pair by pair) that the tests compare against.
template <int D>
class KernelCorrection final : public Stage<D> {
public:
    struct Options {
        Field reference = Field::InitialPosition;
        Field volume = Field::Volume;
        bool hessian = false;
        bool simd = true;
    };
    explicit KernelCorrection(Options o) : o_(o) {}
    KernelCorrection(Field reference, Field volume) : o_{reference, volume, false, true} {}
    std::string name() const override { return o_.hessian ? "kernel_and_hessian_correction" : "kernel_correction"; }
    Access access() const override {
        Access a{{o_.reference, o_.volume, Field::Neighbours},
                 {Field::PairWeight, Field::Correction, Field::GradSum},
                 {o_.reference, o_.volume}};
        if (o_.hessian)
            a.writes.insert(a.writes.end(),
                            {Field::HessianPairWeight, Field::HessianA, Field::CorrectedH, Field::HessianSelf});
        return a;
    }
    void run(StepContext<D>& ctx) override;
    /// Smallest accepted ratio of the moment matrix's extreme eigenvalues.
    static constexpr double min_condition_ratio = 1e-8;

private:
    Options o_;
};

/// Deformation gradient (METHOD.md sections 4 and 5, paper eq. 9): the incremental gradient
/// f_i = sum_j x_j (x) g_j(x^r_i) = [sum_j w_ij (x_j - x_i) (x) dX_ij] L_i in the reference
/// configuration; total Lagrangian F = f (reference X), updated Lagrangian F = f F^r (and
/// F = F^r without the pass when x = x^r bit for bit, the first evaluation after an update).
template <int D>
class DeformationGradient final : public Stage<D> {
public:
    /// reference: InitialPosition (total Lagrangian) or RefPosition (updated, F = f F^r).
    explicit DeformationGradient(Field reference = Field::InitialPosition) : ref_(reference) {}
    std::string name() const override { return "deformation_gradient"; }
    Access access() const override {
        Access a{{Field::Position, ref_, Field::PairWeight, Field::Correction, Field::Neighbours},
                 {Field::DefGrad},
                 {Field::Position, ref_}};
        if (updated()) a.reads.push_back(Field::RefDefGrad);
        return a;
    }
    void run(StepContext<D>& ctx) override;

private:
    bool updated() const { return ref_ != Field::InitialPosition; }
    Field ref_;
    AlignedBuffer pack_;  ///< [x_j, X_j] per particle, so a neighbour costs one cache line
};

/// The loop of DeformationGradient: out_i = f_i (times F^r_i with times_ref_F), with
/// f_i = [sum_j w_ij (x_j - x_i) (x) dX_ij] L_i in the configuration `reference`; `pack` is the
/// caller's gather cache.
template <int D>
void incremental_gradient(StepContext<D>& ctx, Field reference, bool times_ref_F, MatView<D> out, AlignedBuffer& pack);

/// First Piola stress and its corrected factor Lambda_i = P(F_i) L_i (METHOD.md section 7).
/// Updated Lagrangian: the stress relative to the reference, P^r = (V^0 / V^r) P(F) F^rT
/// (= det(f) sigma f^-T = P F^rT / det F^r when V^r = det(F^r) V^0, section 5), so that
/// V^r P^r = V^0 P F^rT and the force is the exact gradient of sum V^0 Psi(F) for any V^r. Stops the run at J <= 0 or a non-finite F, naming the
/// particle. The kernel is kernels::stress (SIMD over particles, xsimd); `simd = false` selects its
/// scalar twin (kernels/reference/, Eigen) that the tests compare against.
template <int D>
class StressUpdate final : public Stage<D> {
public:
    /// updated: read F^r; store_piola: also write P^r (the stabilized force needs it).
    explicit StressUpdate(Material material, bool updated = false, bool store_piola = false, bool simd = true)
        : material_(material), updated_(updated), store_piola_(store_piola), simd_(simd) {}
    std::string name() const override { return "stress"; }
    Access access() const override {
        Access a{{Field::DefGrad, Field::Correction}, {Field::StressCorrection}};
        if (updated_) a.reads.insert(a.reads.end(), {Field::RefDefGrad, Field::Volume, Field::RefVolume});
        if (store_piola_) a.writes.push_back(Field::Piola);
        return a;
    }
    void run(StepContext<D>& ctx) override;

private:
    Material material_;
    bool updated_, store_piola_, simd_;
};

/// Internal force in gather form (METHOD.md sections 4-5, paper eq. 10-11):
/// -T_i = -sum_j V_j P_j g_i(X_j) = V_i [sum_j w_ij Lambda_j dX_ij + Lambda_i beta_i], in the
/// reference configuration (X, V^0 for total Lagrangian; x^r, V^r for updated). Writes only
/// particle i: no atomics.
template <int D>
class InternalForce final : public Stage<D> {
public:
    InternalForce(Field reference = Field::InitialPosition, Field volume = Field::Volume)
        : ref_(reference), vol_(volume) {}
    std::string name() const override { return "internal_force"; }
    Access access() const override {
        return {{Field::StressCorrection, ref_, vol_, Field::PairWeight, Field::GradSum, Field::Neighbours},
                {Field::Force},
                {Field::StressCorrection, ref_}};
    }
    void run(StepContext<D>& ctx) override;
    /// Lambda of the ghosts into their force records.
    void ghosts_refreshed(StepContext<D>& ctx, const std::vector<Field>& fields) override;
    static constexpr int pack_stride = 16;  ///< kernels::force_record::stride

private:
    Field ref_, vol_;
    /// State::reference_generation of the X lanes of State::stress_record (the force gather records
    /// [Lambda_j by rows, X_j] of kernels/total_lagrangian.hpp).
    std::uint64_t packed_generation_ = ~std::uint64_t(0);
};

/// Hourglass control on a fixed reference (docs/METHOD_STUDY.md, section 10; Ganzenmüller 2015):
/// adds f_i = -sum_j c_ij (gamma_ij . e_ij) e_ij with gamma_ij = 1/2 (F_i + F_j) X_ij - x_ij to the
/// internal force, c_ij = alpha mu V_i V_j W(|X_ij|) / |X_ij|^2 (kernels/hourglass.hpp), alpha =
/// formulation.hourglass. Runs after the force stage of the total Lagrangian form (both its loops)
/// and of the stabilized operator without updates. Keeps the work the term has done in
/// State::hourglass_work (its work per particle, trapezoidal in time). `stencil`: a lattice body's
/// (its offsets, kernels::stencil_hourglass_force) instead of the CSR lists'. `plain_gradient`:
/// gamma's F is the plain corrected gradient of x (TL's, kernels::deformation_gradient), not the
/// formulation's F: with the stabilized F the term makes the stabilized operator grow
/// (METHOD_STUDY.md, section 8), with the plain one it does not.
template <int D>
class HourglassForce final : public Stage<D> {
public:
    explicit HourglassForce(bool stencil = false, bool plain_gradient = false)
        : stencil_(stencil), plain_(plain_gradient) {}
    std::string name() const override { return stencil_ ? "stencil_hourglass_force" : "hourglass_force"; }
    Access access() const override {
        Access a{{Field::InitialPosition, Field::Position, Field::Volume, Field::DefGrad,
                  stencil_ ? Field::Lattice : Field::Neighbours, Field::Force},
                 {Field::Force},
                 {Field::Position, Field::InitialPosition, Field::DefGrad}};
        if (plain_) a.reads.insert(a.reads.end(), {Field::PairWeight, Field::Correction});
        return a;
    }
    void run(StepContext<D>& ctx) override;
    std::size_t bytes() const override;

private:
    bool stencil_, plain_;
    std::array<AlignedBuffer, D * D> plain_F_;     ///< the plain corrected gradient (plain_gradient)
    AlignedBuffer gradient_record_;               ///< kernels::gradient_record for it
    std::vector<double> c_;                       ///< c_ij per pair (per tap on a lattice)
    std::uint64_t generation_ = ~std::uint64_t(0);  ///< State::reference_generation c_ was built for
    std::vector<double> hg_, hg_prev_, x_prev_;   ///< this step's and the last step's term, x^{n-1}
    AlignedBuffer record_;                        ///< kernels::hourglass_record, packed every step
    std::array<AlignedBuffer, D + D * D> grid_;   ///< x, then F by component on a lattice body's grid
    AlignedBuffer occupied_;                      ///< 1 in the grid's cells that hold a particle
    std::int64_t step_ = -1;                      ///< the step x_prev_ and hg_prev_ are of
};

/// The total Lagrangian set-up on a lattice body (ARCHITECTURE.md, "Lattice stencils"), in place of
/// NeighbourSearch and KernelCorrection: the lattice's stencil (State::lattice, lattice.hpp) and
/// the kernel correction L_i, beta_i over its offsets (METHOD.md section 3), by
/// kernels::stencil_correction. No neighbour lists or pair weights are stored. Fails, naming the
/// particle, on an ill-conditioned moment matrix as KernelCorrection does.
template <int D>
class LatticeSetup final : public Stage<D> {
public:
    /// hessian: also the corrected Hessian of section 6 over the offsets (the stabilized stencil
    /// stages': Ah, l and Hself, as KernelCorrection with the Hessian writes them).
    explicit LatticeSetup(bool hessian = false) : hessian_(hessian) {}
    std::string name() const override { return hessian_ ? "lattice_and_hessian_correction" : "lattice_correction"; }
    Access access() const override {
        Access a{{Field::InitialPosition, Field::Volume}, {Field::Lattice, Field::Correction, Field::GradSum}};
        if (hessian_) a.writes.insert(a.writes.end(), {Field::HessianA, Field::CorrectedH, Field::HessianSelf});
        return a;
    }
    void run(StepContext<D>& ctx) override;

private:
    bool hessian_;
};

/// DeformationGradient on a lattice body (total Lagrangian, paper eq. 9):
/// F_i = I + [sum_o u_(i+o) (x) c_o - u_i (x) beta_i] L_i (u = x - X) by
/// kernels::stencil_deformation_gradient, the displacements copied into the stencil's grid first.
template <int D>
class StencilDeformationGradient final : public Stage<D> {
public:
    std::string name() const override { return "stencil_deformation_gradient"; }
    Access access() const override {
        return {{Field::Position, Field::InitialPosition, Field::Lattice, Field::Correction, Field::GradSum},
                {Field::DefGrad},
                {Field::Position, Field::InitialPosition}};
    }
    void run(StepContext<D>& ctx) override;
    std::size_t bytes() const override;

private:
    std::array<AlignedBuffer, D> grid_;  ///< u = x - X by component on the stencil's grid
};

/// InternalForce on a lattice body (total Lagrangian, eqs. 10-11):
/// -T_i = V [sum_o Lambda_(i+o) c_o + Lambda_i beta_i] by kernels::stencil_internal_force, Lambda
/// copied into the stencil's grid first.
template <int D>
class StencilInternalForce final : public Stage<D> {
public:
    std::string name() const override { return "stencil_internal_force"; }
    Access access() const override {
        return {{Field::StressCorrection, Field::Lattice, Field::GradSum, Field::Volume},
                {Field::Force},
                {Field::StressCorrection}};
    }
    void run(StepContext<D>& ctx) override;
    std::size_t bytes() const override;

private:
    std::array<AlignedBuffer, D * D> grid_;  ///< Lambda by component on the stencil's grid
};

/// The grids the stabilized stencil stages share (kernels/stabilized_stencil.hpp), by component on
/// the lattice's grid, zero where no particle is: f0 (F pass 1 writes its own particles' cells, pass
/// 2 a part's ghosts'), P and l (the Q pass packs them), Lambda' and Gamma (the Q pass writes its
/// own particles' cells, the force a part's ghosts').
template <int D>
struct StabilizedStencilGrids {
    std::array<AlignedBuffer, D * D> f0, P, lam, gam;
    std::array<AlignedBuffer, D> l;
    bool l_packed = false;
    std::size_t bytes() const;
};

/// The stabilized operator without reference updates on a lattice body (formulation.update_every =
/// 0, METHOD.md section 6.1; ARCHITECTURE.md, "Lattice stencils"): the reference is X forever and
/// every pair weight a function of the lattice offset, so the passes of StabilizedIncrement,
/// StabilizedDeformationGradient, StabilizedStressFactor and StabilizedForce run as stencils over
/// the offsets (kernels/stabilized_stencil.hpp), with no neighbour lists, pair weights or gather
/// records, as stages named as those with "stencil_" before (a distributed body's exchanges go
/// before them by name).
/// F pass 1: u = x - X into its grid, then f0 and F1 = f0 + eta [the displacement's Hessian terms]
/// (F, completed by pass 2).
template <int D>
class StencilStabilizedIncrement final : public Stage<D> {
public:
    explicit StencilStabilizedIncrement(std::shared_ptr<StabilizedStencilGrids<D>> grids) : grids_(std::move(grids)) {}
    std::string name() const override { return "stencil_stabilized_increment"; }
    Access access() const override {
        return {{Field::Position, Field::InitialPosition, Field::Lattice, Field::Correction, Field::GradSum,
                 Field::HessianA, Field::HessianSelf, Field::Volume},
                {Field::IncDefGrad0, Field::DefGrad},
                {Field::Position, Field::InitialPosition}};
    }
    void run(StepContext<D>& ctx) override;
    /// The u grid and the shared grids (counted here once).
    std::size_t bytes() const override;

private:
    std::shared_ptr<StabilizedStencilGrids<D>> grids_;
    std::array<AlignedBuffer, D> u_;
};

/// F pass 2 on the lattice: F = F1 - eta [sum_o f0_(i+o) (c_o . l_i) - f0_i (beta_i . l_i)], from
/// f0's grid (a part's ghosts' f0, exchanged, copied in first).
template <int D>
class StencilStabilizedDeformationGradient final : public Stage<D> {
public:
    explicit StencilStabilizedDeformationGradient(std::shared_ptr<StabilizedStencilGrids<D>> grids)
        : grids_(std::move(grids)) {}
    std::string name() const override { return "stencil_stabilized_deformation_gradient"; }
    Access access() const override {
        return {{Field::IncDefGrad0, Field::Lattice, Field::GradSum, Field::CorrectedH, Field::DefGrad},
                {Field::DefGrad},
                {Field::IncDefGrad0}};
    }
    void run(StepContext<D>& ctx) override;

private:
    std::shared_ptr<StabilizedStencilGrids<D>> grids_;
};

/// The Q pass on the lattice: P (every particle's) and, once, l into their grids, then Lambda' =
/// (P + eta Qs) L and Gamma = V P Ah into theirs. `exchanged` (a distributed body): also into the
/// fields StabilizedStress and HessianStress, which the exchange before the force carries.
template <int D>
class StencilStabilizedStressFactor final : public Stage<D> {
public:
    StencilStabilizedStressFactor(std::shared_ptr<StabilizedStencilGrids<D>> grids, bool exchanged)
        : grids_(std::move(grids)), exchanged_(exchanged) {}
    std::string name() const override { return "stencil_stabilized_stress_factor"; }
    Access access() const override {
        Access a{{Field::Piola, Field::Lattice, Field::Correction, Field::CorrectedH, Field::HessianA, Field::GradSum,
                  Field::Volume},
                 {},
                 {Field::Piola, Field::CorrectedH}};
        if (exchanged_) a.writes = {Field::StabilizedStress, Field::HessianStress};
        return a;
    }
    void run(StepContext<D>& ctx) override;

private:
    std::shared_ptr<StabilizedStencilGrids<D>> grids_;
    bool exchanged_;
};

/// The stabilized force's second pass on the lattice, from the grids of Lambda', Gamma and P (a
/// part's ghosts' Lambda' and Gamma, exchanged, copied in first).
template <int D>
class StencilStabilizedForce final : public Stage<D> {
public:
    StencilStabilizedForce(std::shared_ptr<StabilizedStencilGrids<D>> grids, bool exchanged)
        : grids_(std::move(grids)), exchanged_(exchanged) {}
    std::string name() const override { return "stencil_stabilized_internal_force"; }
    Access access() const override {
        Access a{{Field::Lattice, Field::GradSum, Field::HessianSelf, Field::Volume}, {Field::Force}};
        if (exchanged_) {
            a.reads.insert(a.reads.end(), {Field::StabilizedStress, Field::HessianStress});
            a.gathers = {Field::StabilizedStress, Field::HessianStress};
        }
        return a;
    }
    void run(StepContext<D>& ctx) override;

private:
    std::shared_ptr<StabilizedStencilGrids<D>> grids_;
    bool exchanged_;
};

/// Sets the reference configuration to the initial one: x^r = X, V^r = V^0, F^r = I.
template <int D>
class ReferenceInit final : public Stage<D> {
public:
    std::string name() const override { return "reference_init"; }
    Access access() const override {
        return {{Field::InitialPosition, Field::Volume}, {Field::RefPosition, Field::RefVolume, Field::RefDefGrad}};
    }
    void run(StepContext<D>& ctx) override;
    bool computes_ghosts() const override { return true; }
};

/// The reference update of the updated Lagrangian form (METHOD.md section 5): x^r <- x,
/// F^r <- F (F just evaluated with the old reference), V^r <- det(F^r) V^0. Neighbours and
/// corrections are rebuilt after it by their own stages.
template <int D>
class ReferenceUpdate final : public Stage<D> {
public:
    std::string name() const override { return "reference_update"; }
    Access access() const override {
        return {{Field::Position, Field::DefGrad, Field::Volume},
                {Field::RefPosition, Field::RefDefGrad, Field::RefVolume},
                {Field::Position, Field::DefGrad}};
    }
    void run(StepContext<D>& ctx) override;
    bool computes_ghosts() const override { return true; }
};

/// The filtered reference update (METHOD_STUDY.md): the new reference positions are the linear-MLS
/// filter of the current ones on the old reference, x~_i = sum_j phi_j(x^r_i) x_j with
/// phi_j = V_j W_ij (a_i + b_i . d_j), sum_j phi_j = 1, sum_j phi_j d_j = 0 (self included,
/// d_j = x^r_j - x^r_i): affine motion is kept exactly, zig-zag and checkerboard content stays
/// displacement instead of becoming reference geometry. F^r <- F and V^r <- det(F) V^0 here;
/// ReferenceRebase then makes F^r consistent with the filtered positions.
template <int D>
class FilteredReferenceUpdate final : public Stage<D> {
public:
    std::string name() const override { return "filtered_reference_update"; }
    Access access() const override {
        return {{Field::Position, Field::DefGrad, Field::Volume, Field::RefPosition, Field::RefVolume, Field::Neighbours},
                {Field::RefPosition, Field::RefDefGrad, Field::RefVolume}};
    }
    void run(StepContext<D>& ctx) override;

private:
    std::array<std::vector<double>, D> filtered_;
};

/// After a filtered update and the corrections on it: f_u = the incremental gradient of the current
/// positions relative to the new reference (computed by `gradient`, the formulation's F stage, with
/// F^r = I), then F^r <- f_u^-1 F, so that F = f F^r is continuous across the update. Stops the
/// run if det f_u <= 0, naming the particle.
template <int D>
class ReferenceRebase final : public Stage<D> {
public:
    explicit ReferenceRebase(std::unique_ptr<Stage<D>> gradient) : gradient_(std::move(gradient)) {}
    std::string name() const override { return "reference_rebase"; }
    Access access() const override {
        Access a = gradient_->access();
        a.writes.push_back(Field::RefDefGrad);
        return a;
    }
    void run(StepContext<D>& ctx) override;

private:
    std::unique_ptr<Stage<D>> gradient_;
    std::vector<double> F_;  ///< F before the update, D*D per particle
};

/// Stabilized deformation gradient (METHOD.md section 6, paper eq. 17-20), two one-ring passes:
///   f0_k = sum_j x_j (x) g_j(x_k);
///   f_i  = f0_i + eta [ sum_j x_j (x) (Hhat_j(x_i) h) - sum_k f0_k (g_k(x_i) . h) ];
/// F = f F^r. The stabilized weights s_j reach neighbours of neighbours and are never stored.
/// Two stages, so that a distributed body can exchange its ghosts' f0 between them: this one,
/// pass 1, writes f0 of its own particles into the field and into State::gradient_record (the
/// pass-2 gather records, x^r and V^r packed once per reference, x every step). Right after a
/// reference update, with x = x^r bit for bit, it takes f0 = I without the pass (equal to it up
/// to round-off).
template <int D>
class StabilizedIncrement final : public Stage<D> {
public:
    std::string name() const override { return "stabilized_increment"; }
    Access access() const override {
        return {{Field::Position, Field::RefPosition, Field::RefVolume, Field::PairWeight, Field::Correction,
                 Field::Neighbours},
                {Field::IncDefGrad0},
                {Field::Position, Field::RefPosition, Field::RefVolume}};
    }
    void run(StepContext<D>& ctx) override;

private:
    AlignedBuffer pack1_;  ///< pass-1 gather records [x, x^r] (kernels::gradient_record)
    std::uint64_t packed_generation_ = ~std::uint64_t(0);  ///< State::reference_generation of the x^r lanes
};

/// Pass 2 of the stabilized F (kernels::stabilized_gradient), from State::gradient_record: F = f F^r.
/// Right after a reference update, with x = x^r bit for bit, F = F^r.
template <int D>
class StabilizedDeformationGradient final : public Stage<D> {
public:
    std::string name() const override { return "stabilized_deformation_gradient"; }
    Access access() const override {
        return {{Field::Position, Field::RefPosition, Field::PairWeight, Field::HessianPairWeight, Field::CorrectedH,
                 Field::HessianA, Field::RefDefGrad, Field::IncDefGrad0, Field::Neighbours},
                {Field::DefGrad},
                {Field::Position, Field::RefPosition, Field::RefVolume, Field::IncDefGrad0}};
    }
    void run(StepContext<D>& ctx) override;
    /// f0 of the ghosts into the pass-2 records.
    void ghosts_refreshed(StepContext<D>& ctx, const std::vector<Field>& fields) override;
};

/// Stabilized internal force by virtual work, T_j = sum_i V_i P_i s_j(x_i) (METHOD.md section 6),
/// two one-ring passes:
///   Q pass: Qs_i = sum_j w_ij (dX_ij . l_j) P_j + (beta_i . l_i) P_i, l = L h, so that
///           Lambda'_i = (P_i + eta Qs_i) L_i carries the -eta sum_k Q_k g_j(x_k) term;
///   pass 2: -T_i = V_i [sum_j w_ij Lambda'_j dX_ij + Lambda'_i beta_i]
///                  - eta V_i [sum_j (P_j (wa_ij (dX_ij . h) dX_ij + w_ij h) - Gamma_j dX_ij)
///                             + P_i Hhat_i(x_i) h],   Gamma_j = V_j P_j Ah_j,
///           the last bracket being sum_i V_i P_i Hhat_j(x_i) h gathered at j. Writes only particle i.
/// Two stages (a distributed body exchanges its ghosts' records between them): this one, the Q
/// pass (kernels::stabilized_stress_factor), reads State::stress_record and writes the pass-2
/// records, State::force_record.
template <int D>
class StabilizedStressFactor final : public Stage<D> {
public:
    std::string name() const override { return "stabilized_stress_factor"; }
    Access access() const override {
        return {{Field::Piola, Field::RefPosition, Field::RefVolume, Field::PairWeight, Field::Correction,
                 Field::CorrectedH, Field::HessianA, Field::GradSum, Field::Neighbours},
                {},
                {Field::Piola, Field::CorrectedH, Field::RefPosition},
                {},
                {Record::Force}};
    }
    void run(StepContext<D>& ctx) override;
    /// P of the ghosts into the Q records.
    void ghosts_refreshed(StepContext<D>& ctx, const std::vector<Field>& fields) override;

private:
    std::uint64_t packed_generation_ = ~std::uint64_t(0);  ///< State::reference_generation of the x^r, l lanes
};

/// Pass 2 of the stabilized force (kernels::stabilized_force), from State::force_record.
template <int D>
class StabilizedForce final : public Stage<D> {
public:
    std::string name() const override { return "stabilized_internal_force"; }
    Access access() const override {
        return {{Field::RefVolume, Field::PairWeight, Field::HessianPairWeight, Field::HessianSelf, Field::GradSum,
                 Field::Neighbours},
                {Field::Force},
                {},
                {Record::Force}};
    }
    void run(StepContext<D>& ctx) override;
};

/// Quadratic-exact Hessian-difference weights (METHOD.md section 6.2), at every reference update:
/// kernel-weighted least squares on p(d) = [d, d (x) d / 2 (unique entries)], omega_j = V_j W(|d_j|),
/// a_j(x_i) = omega_j M_i^-1 p(d_j), split into the gradient weight G2_j (first D entries) and the
/// Hessian weight H2_j, stored contracted with h. Both are exact on quadratic fields, surfaces
/// included. Also writes l_i = L_i h and the reverse pair index the force's gather needs. Fails on
/// a singular or ill-conditioned M_i, naming the particle.
template <int D>
class QuadraticCorrection final : public Stage<D> {
public:
    std::string name() const override { return "quadratic_hessian_correction"; }
    Access access() const override {
        return {{Field::RefPosition, Field::RefVolume, Field::Correction, Field::Neighbours},
                {Field::QuadGrad, Field::QuadHessH, Field::CorrectedH},
                {Field::RefPosition, Field::RefVolume}};
    }
    void run(StepContext<D>& ctx) override;
    static constexpr int basis = D + D * (D + 1) / 2;
    /// Smallest accepted ratio of the extreme eigenvalues of the (h-scaled) moment matrix M_i.
    static constexpr double min_condition_ratio = 1e-10;
};

/// Stabilized deformation gradient with the quadratic-exact Hessian difference (METHOD.md 6.2):
///   pass 1: f0_k = sum_j x_j (x) g_j(x_k), f2_k = sum_j x_j (x) G2_j(x_k);
///   pass 2: f_i = f0_i + eta [ sum_j x_j (x) (H2_j(x_i) h) - sum_k f2_k (g_k(x_i) . h) ];
/// F = f F^r. Two stages (a distributed body exchanges f2 between them): this one, pass 1.
template <int D>
class QuadraticStabilizedIncrement final : public Stage<D> {
public:
    std::string name() const override { return "quadratic_stabilized_increment"; }
    Access access() const override {
        return {{Field::Position, Field::RefPosition, Field::PairWeight, Field::Correction, Field::QuadGrad,
                 Field::Neighbours},
                {Field::IncDefGrad0, Field::IncDefGrad2},
                {Field::Position, Field::RefPosition}};
    }
    void run(StepContext<D>& ctx) override;

private:
    AlignedBuffer pack_;  ///< pass-1 gather cache
};

/// Pass 2 of the quadratic form's F.
template <int D>
class QuadraticStabilizedDeformationGradient final : public Stage<D> {
public:
    std::string name() const override { return "quadratic_stabilized_deformation_gradient"; }
    Access access() const override {
        return {{Field::Position, Field::RefPosition, Field::PairWeight, Field::CorrectedH, Field::QuadHessH,
                 Field::RefDefGrad, Field::IncDefGrad0, Field::IncDefGrad2, Field::Neighbours},
                {Field::DefGrad},
                {Field::Position, Field::RefPosition, Field::IncDefGrad2}};
    }
    void run(StepContext<D>& ctx) override;
};

/// Stabilized internal force of the quadratic form by virtual work, T_j = sum_i V_i P_i s_j(x_i)
/// with s_j(x_i) = g_j(x_i) + eta [H2_j(x_i) h - sum_k G2_j(x_k) (g_k(x_i) . h)] (METHOD.md 6.2):
///   Q pass: Q_k = sum_i V_i (g_k(x_i) . h) P_i (self term included);
///   pass 2: -T_j = V_j [sum_l w_jl Lambda_l dX_jl + Lambda_j beta_j]
///                  - eta sum_l ([V_l P_l H2h_j(x_l) - Q_l G2_j(x_l)] - [V_j P_j H2h_l(x_j) - Q_j G2_l(x_j)]),
/// the bracket antisymmetric in (j, l) (momentum exact); the weights at x_l come through the
/// reverse pair index. Writes only particle j.
/// Two stages (a distributed body exchanges Q between them): this one, the Q pass, writes Q_k
/// (D x D, row-major) into State::force_record.
template <int D>
class QuadraticStabilizedStressFactor final : public Stage<D> {
public:
    std::string name() const override { return "quadratic_stabilized_stress_factor"; }
    Access access() const override {
        return {{Field::Piola, Field::RefPosition, Field::RefVolume, Field::PairWeight, Field::CorrectedH,
                 Field::GradSum, Field::Neighbours},
                {},
                {Field::Piola, Field::CorrectedH, Field::RefPosition},
                {},
                {Record::Force}};
    }
    void run(StepContext<D>& ctx) override;
};

/// Pass 2 of the quadratic form's force, from Q in State::force_record.
template <int D>
class QuadraticStabilizedForce final : public Stage<D> {
public:
    std::string name() const override { return "quadratic_stabilized_internal_force"; }
    Access access() const override {
        return {{Field::Piola, Field::RefPosition, Field::RefVolume, Field::PairWeight, Field::Correction,
                 Field::GradSum, Field::QuadGrad, Field::QuadHessH, Field::Neighbours},
                {Field::Force},
                {Field::Piola, Field::Correction, Field::RefPosition, Field::RefVolume},
                {Record::Force},
                {},
                {Field::QuadGrad, Field::QuadHessH}};
    }
    void run(StepContext<D>& ctx) override;
};

/// External forces (METHOD.md section 8, the E of M a = E - T): Force += E, the host's per-particle
/// force, just before the kick. Only a host that applies external forces has this stage and the
/// field; the Evaluate phase (and the time-step bound that differentiates it) sees the internal
/// force alone, so the host may change E between steps without a re-evaluation.
template <int D>
class ApplyExternalForce final : public Stage<D> {
public:
    std::string name() const override { return "external_force"; }
    Access access() const override { return {{Field::Force, Field::ExternalForce}, {Field::Force}}; }
    void run(StepContext<D>& ctx) override { ctx.for_owned([&](Index b, Index e) { run_range(ctx, b, e); }); }
    bool by_ranges() const override { return true; }
    void run_range(StepContext<D>& ctx, Index begin, Index end) override;
};

/// Leap-frog kick (METHOD.md section 8): v^{n+1/2} = v^{n-1/2} + dt F/m, a half kick at step 0.
template <int D>
class Kick final : public Stage<D> {
public:
    std::string name() const override { return "kick"; }
    Access access() const override { return {{Field::Force, Field::Mass, Field::Velocity}, {Field::Velocity}}; }
    void run(StepContext<D>& ctx) override { ctx.for_owned([&](Index b, Index e) { run_range(ctx, b, e); }); }
    bool by_ranges() const override { return true; }
    void run_range(StepContext<D>& ctx, Index begin, Index end) override;
};

/// Leap-frog drift: x^{n+1} = x^n + dt v^{n+1/2}.
template <int D>
class Drift final : public Stage<D> {
public:
    std::string name() const override { return "drift"; }
    Access access() const override { return {{Field::Velocity, Field::Position}, {Field::Position}}; }
    void run(StepContext<D>& ctx) override { ctx.for_owned([&](Index b, Index e) { run_range(ctx, b, e); }); after_ranges(ctx); }
    bool by_ranges() const override { return true; }
    void run_range(StepContext<D>& ctx, Index begin, Index end) override;
    void after_ranges(StepContext<D>& ctx) override { ctx.state.positions_at_reference = false; }
};

/// A velocity constraint applied between kick and drift; also applied to the synchronised
/// velocity the diagnostics report.
template <int D>
class Constraint : public Stage<D> {
public:
    virtual void constrain(VecView<D> v) const = 0;
    /// The constraint on the particles of [begin, end) alone.
    virtual void constrain(VecView<D> v, Index begin, Index end) const = 0;
    void run(StepContext<D>& ctx) override { constrain(ctx.state.particles.vec(Field::Velocity)); }
    bool by_ranges() const override { return true; }
    void run_range(StepContext<D>& ctx, Index begin, Index end) override {
        constrain(ctx.state.particles.vec(Field::Velocity), begin, end);
    }
    /// Maps the body's particle indices to internal ones after the spatial reordering.
    virtual void remap(const std::vector<Index>& internal_of_original) = 0;
};

/// Dirichlet: v = 0 (so x = X) on the listed particles.
template <int D>
class FixedConstraint final : public Constraint<D> {
public:
    explicit FixedConstraint(std::vector<Index> particles) : particles_(std::move(particles)) { sort(); }
    std::string name() const override { return "fixed_constraint"; }
    Access access() const override { return {{Field::Velocity}, {Field::Velocity}}; }
    void constrain(VecView<D> v) const override;
    void constrain(VecView<D> v, Index begin, Index end) const override;
    void remap(const std::vector<Index>& internal_of_original) override;
    /// The held particles, ascending (internal indices).
    const std::vector<Index>& particles() const { return particles_; }
    /// Holds these particles too (internal indices).
    void add(const std::vector<Index>& internal);

private:
    void sort() { std::sort(particles_.begin(), particles_.end()); }
    std::vector<Index> particles_;
};

/// Symmetry plane: the normal velocity component of the listed particles is zero.
template <int D>
class SymmetryConstraint final : public Constraint<D> {
public:
    SymmetryConstraint(std::vector<Index> particles, Vec<D> normal)
        : particles_(std::move(particles)), normal_(normal.normalized()) {
        std::sort(particles_.begin(), particles_.end());
    }
    std::string name() const override { return "symmetry_constraint"; }
    Access access() const override { return {{Field::Velocity}, {Field::Velocity}}; }
    void constrain(VecView<D> v) const override;
    void constrain(VecView<D> v, Index begin, Index end) const override;
    void remap(const std::vector<Index>& internal_of_original) override;

private:
    std::vector<Index> particles_;
    Vec<D> normal_;
};

}  // namespace ulsph
