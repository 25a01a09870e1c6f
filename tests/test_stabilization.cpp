// The corrected Hessian and the Hessian-difference stabilization (METHOD.md section 6).
#include "support.hpp"

#include "reference/reference.hpp"

#include <doctest/doctest.h>

#include <random>

using namespace ulsph;

namespace {

template <int D>
Settings stabilized_settings(double dx, double eta = 1.5, HessianForm form = HessianForm::Paper) {
    Settings s = test::settings(dx, Formulation::Stabilized);
    s.eta = eta;
    s.hessian = form;
    return s;
}

constexpr Field Xr = Field::RefPosition;
constexpr Field Vr = Field::RefVolume;

template <int D>
void hessian_identities(const Body<D>& body, double dx) {
    Solver<D> solver(body, stabilized_settings<D>(dx), 2);
    const auto& st = solver.state();
    const auto X = st.particles.vec(Xr);
    double worst0 = 0.0, worst1 = 0.0, scale = 0.0;
    for (Index i = 0; i < st.n; ++i) {
        const auto H = reference::corrected_hessian<D>(st, solver.settings(), i, Xr, Vr);
        Mat<D> sum = H.self;
        double sum1[D][D][D] = {};
        for (std::size_t k = 0; k < H.neighbours.size(); ++k) {
            const Index j = st.neighbours.indices[static_cast<std::size_t>(st.neighbours.begin(i)) + k];
            sum += H.neighbours[k];
            for (int p = 0; p < D; ++p)
                for (int q = 0; q < D; ++q)
                    for (int t = 0; t < D; ++t) sum1[p][q][t] += H.neighbours[k](p, q) * X.get(j)[t];
            scale = std::max(scale, H.neighbours[k].cwiseAbs().maxCoeff());
        }
        for (int p = 0; p < D; ++p)
            for (int q = 0; q < D; ++q)
                for (int t = 0; t < D; ++t) sum1[p][q][t] += H.self(p, q) * X.get(i)[t];
        worst0 = std::max(worst0, sum.cwiseAbs().maxCoeff());
        for (int p = 0; p < D; ++p)
            for (int q = 0; q < D; ++q)
                for (int t = 0; t < D; ++t) worst1 = std::max(worst1, std::abs(sum1[p][q][t]));
    }
    MESSAGE("max |sum Hhat| " << worst0 << ", max |sum Hhat x| " << worst1 << " (weights up to " << scale << ")");
    // The weights scale as 1/dx^2 and their first moments as 1/dx: make both dimensionless.
    CHECK(worst0 * dx * dx < 1e-12);
    CHECK(worst1 * dx < 1e-12);
}

}  // namespace

TEST_CASE("corrected Hessian weights: sum Hhat = 0 and sum Hhat (x) x = 0 in 3-D (jittered, free boundaries)") {
    hessian_identities<3>(test::block<3>({7, 6, 6}, 0.01, 0.2), 0.01);
}

TEST_CASE("corrected Hessian weights: sum Hhat = 0 and sum Hhat (x) x = 0 in 2-D (jittered, free boundaries)") {
    hessian_identities<2>(test::block<2>({14, 11}, 0.01, 0.2), 0.01);
}

TEST_CASE("the SIMD corrections equal the scalar reference stage, and the factored Hessian the full one") {
    const double dx = 0.01;
    const auto body = test::block<3>({9, 8, 7}, dx, 0.25);
    Solver<3> solver(body, stabilized_settings<3>(dx), 2);
    auto& st = solver.mutable_state();
    // Snapshot the SIMD stage's outputs, rerun the reference path, compare.
    const Field fields[] = {Field::Correction, Field::GradSum, Field::HessianA, Field::CorrectedH, Field::HessianSelf};
    std::vector<std::vector<double>> simd;
    for (Field f : fields) {
        const int nc = component_count<3>(field_info(f).shape);
        for (int a = 0; a < nc; ++a) simd.emplace_back(st.particles.component(f, a), st.particles.component(f, a) + st.n);
    }
    const std::vector<double> w_simd(st.pairs.scalar(Field::PairWeight), st.pairs.scalar(Field::PairWeight) + st.neighbours.pairs());
    const std::vector<double> wa_simd(st.pairs.scalar(Field::HessianPairWeight),
                                      st.pairs.scalar(Field::HessianPairWeight) + st.neighbours.pairs());
    KernelCorrection<3> scalar({Xr, Vr, true, false});
    StepContext<3> ctx{st, solver.pool(), solver.settings()};
    scalar.run(ctx);
    std::size_t col = 0;
    double worst = 0.0;
    for (Field f : fields) {
        const int nc = component_count<3>(field_info(f).shape);
        for (int a = 0; a < nc; ++a, ++col) {
            double scale = 0.0;
            for (Index i = 0; i < st.n; ++i) scale = std::max(scale, std::abs(simd[col][static_cast<std::size_t>(i)]));
            double field_worst = 0.0;
            for (Index i = 0; i < st.n; ++i)
                field_worst = std::max(field_worst, std::abs(st.particles.component(f, a)[i] - simd[col][static_cast<std::size_t>(i)]) /
                                            std::max(scale, 1e-300));
            worst = std::max(worst, field_worst);
        }
    }
    // Per-pair weights, relative to each array's largest magnitude (wa changes sign near r = h).
    for (const auto* pair : {&w_simd, &wa_simd}) {
        const double* now = st.pairs.scalar(pair == &w_simd ? Field::PairWeight : Field::HessianPairWeight);
        double scale = 0.0;
        for (double v : *pair) scale = std::max(scale, std::abs(v));
        for (Index p = 0; p < st.neighbours.pairs(); ++p)
            worst = std::max(worst, std::abs(now[p] - (*pair)[static_cast<std::size_t>(p)]) / scale);
    }
    MESSAGE("largest relative SIMD - scalar difference " << worst);
    CHECK(worst < 1e-13);
    // The factored form reproduces Hhat_j(x_i) h of the full reference tensors.
    const double hc = solver.settings().stabilization_component();
    const Vec<3> h = Vec<3>::Constant(hc);
    const auto X = st.particles.vec(Xr);
    const double* V = st.particles.scalar(Vr);
    double worst_h = 0.0;
    for (Index i = 0; i < st.n; ++i) {
        const auto H = reference::corrected_hessian<3>(st, solver.settings(), i, Xr, Vr);
        const Mat<3> Ah = st.particles.mat(Field::HessianA).get(i);
        double scale = (H.self * h).norm();
        worst_h = std::max(worst_h, (st.particles.vec(Field::HessianSelf).get(i) - H.self * h).norm() / scale);
        for (std::size_t k = 0; k < H.neighbours.size(); ++k) {
            const Index p = st.neighbours.begin(i) + static_cast<Index>(k);
            const Index j = st.neighbours.indices[static_cast<std::size_t>(p)];
            const Vec<3> dX = X.get(i) - X.get(j);
            const double w = st.pairs.scalar(Field::PairWeight)[p], wa = st.pairs.scalar(Field::HessianPairWeight)[p];
            const Vec<3> Hh = wa * dX.dot(h) * dX + w * h + V[j] * (Ah * dX);
            worst_h = std::max(worst_h, (Hh - H.neighbours[k] * h).norm() / scale);
        }
    }
    MESSAGE("factored vs full Hessian weights: " << worst_h);
    CHECK(worst_h < 1e-10);
}

namespace {

/// max |sum_j s_j| dx and max |sum_j x_j (x) s_j - I| over every `stride`-th particle.
template <int D>
std::pair<double, double> patch_residuals(const Body<D>& body, double dx, Index stride,
                                          HessianForm form = HessianForm::Paper) {
    Solver<D> solver(body, stabilized_settings<D>(dx, 1.5, form), 1);
    const auto& st = solver.state();
    const auto X = st.particles.vec(Xr);
    double w0 = 0.0, w1 = 0.0;
    for (Index i = 0; i < st.n; i += stride) {
        Vec<D> s0 = Vec<D>::Zero();
        Mat<D> s1 = Mat<D>::Zero();
        for (const auto& [j, sj] : reference::stabilized_weights<D>(st, solver.settings(), i, Xr, Vr)) {
            s0 += sj;
            s1 += X.get(j) * sj.transpose();
        }
        w0 = std::max(w0, s0.norm() * dx);
        w1 = std::max(w1, (s1 - Mat<D>::Identity()).cwiseAbs().maxCoeff());
    }
    return {w0, w1};
}

}  // namespace

TEST_CASE("stabilized weights keep the patch test: sum s_j = 0 and sum x_j (x) s_j = I (paper and quadratic)") {
    const double dx = 0.01;
    for (HessianForm form : {HessianForm::Paper, HessianForm::Quadratic}) {
        CAPTURE(hessian_name(form));
        const auto [a2, b2] = patch_residuals<2>(test::block<2>({12, 10}, dx, 0.2), dx, 1, form);
        CHECK(a2 < 1e-12);
        CHECK(b2 < 1e-12);
        const auto [a3, b3] = patch_residuals<3>(test::block<3>({6, 6, 6}, dx, 0.2), dx, 7, form);
        CHECK(a3 < 1e-12);
        CHECK(b3 < 1e-12);
    }
}

TEST_CASE("a zig-zag field has zero corrected gradient and a clearly non-zero stabilized one") {
    const double dx = 1.0;
    const int n = 12;
    Solver<2> solver(test::block<2>({n, n}, dx), stabilized_settings<2>(dx, 1.0), 1);
    const auto& st = solver.state();
    const auto X = st.particles.vec(Xr);
    double plain = 0.0, stab_min = 1e300;
    int interior = 0;
    std::vector<double> psi(static_cast<std::size_t>(st.n));
    for (Index i = 0; i < st.n; ++i) psi[static_cast<std::size_t>(i)] = (std::lround(X.get(i)[0] / dx) % 2) ? -1.0 : 1.0;
    for (Index i = 0; i < st.n; ++i) {
        const Vec<2> x = X.get(i);
        if (x[0] < 3 * dx || x[0] > (n - 4) * dx || x[1] < 3 * dx || x[1] > (n - 4) * dx) continue;
        ++interior;
        plain = std::max(plain, reference::stored_gradient<2>(st, i, psi.data()).norm());
        Vec<2> s = Vec<2>::Zero();
        for (const auto& [j, sj] : reference::stabilized_weights<2>(st, solver.settings(), i, Xr, Vr))
            s += psi[static_cast<std::size_t>(j)] * sj;
        stab_min = std::min(stab_min, s.cwiseAbs().minCoeff());
    }
    MESSAGE(interior << " interior particles: plain |grad| max " << plain << ", stabilized min |component| " << stab_min);
    CHECK(interior == 36);
    CHECK(plain < 1e-12);
    CHECK(stab_min > 0.1);  // the numpy reference gives 0.1169 (eta = 1, h = dx (1, 1))
}

namespace {

/// Explicit F and forces from the stored-nothing stages against sums over s_j.
template <int D>
void two_pass_equals_explicit(std::array<int, D> n, HessianForm form) {
    const double dx = 0.01;
    auto body = test::block<D>(n, dx, 0.2);
    Solver<D> solver(body, stabilized_settings<D>(dx, 1.5, form), 2);
    std::mt19937 rng(9);
    std::uniform_real_distribution<double> u(-0.02 * dx, 0.02 * dx);
    // A smooth deformation plus particle noise, then evaluate with the initial reference.
    test::deform<D>(solver.mutable_state(), [&](const Vec<D>& X) {
        Vec<D> y = X;
        y[0] += 0.05 * X[D - 1] + 2.0 * X[0] * X[0];
        for (int a = 0; a < D; ++a) y[a] += u(rng);
        return y;
    });
    solver.evaluate();
    const auto& st = solver.state();
    const auto x = st.particles.vec(Field::Position);
    const auto P = st.particles.mat(Field::Piola);
    const double* V = st.particles.scalar(Vr);
    std::vector<Vec<D>> T(static_cast<std::size_t>(st.n), Vec<D>::Zero());
    double worst_F = 0.0;
    for (Index i = 0; i < st.n; ++i) {
        Mat<D> f = Mat<D>::Zero();
        for (const auto& [j, sj] : reference::stabilized_weights<D>(st, solver.settings(), i, Xr, Vr)) {
            f += x.get(j) * sj.transpose();
            T[static_cast<std::size_t>(j)] += V[i] * P.get(i) * sj;
        }
        worst_F = std::max(worst_F, (f - solver.deformation_gradient(i)).cwiseAbs().maxCoeff());
    }
    double worst_T = 0.0, scale = 0.0;
    for (Index i = 0; i < st.n; ++i) scale = std::max(scale, T[static_cast<std::size_t>(i)].norm());
    for (Index i = 0; i < st.n; ++i)
        worst_T = std::max(worst_T, (st.particles.vec(Field::Force).get(i) + T[static_cast<std::size_t>(i)]).norm() / scale);
    MESSAGE(std::string(hessian_name(form)) << " two-pass vs explicit: F " << worst_F << ", force (relative to the largest) " << worst_T);
    CHECK(worst_F < 1e-12);
    CHECK(worst_T < 1e-12);
}

}  // namespace

TEST_CASE("the two-pass stabilized F and forces equal the explicit sums over s_j (2-D and 3-D, both forms)") {
    for (HessianForm form : {HessianForm::Paper, HessianForm::Quadratic}) {
        two_pass_equals_explicit<2>({9, 8}, form);
        two_pass_equals_explicit<3>({6, 5, 5}, form);
    }
}
