// A C++ host of ulsph (docs/embedding.md): a plane-strain cantilever built from the host's own
// arrays, clamped over a length inside a fixed support, loaded by its own weight (a body force),
// brought to rest by the host's own damping stage, and its tip deflection checked against beam
// theory (Euler-Bernoulli bending plus Timoshenko shear, plane strain).
//
//   cantilever [LAYERS...]   particles through the thickness, coarse to fine (default 6 8)
//   cantilever --quick       a twentieth of a period at 6 layers, no beam-theory check: the tip
//                            has only to move down (the sanitizer build's test: tests/CMakeLists.txt)
//
// Corrected SPH is too soft at a few particles through the thickness (+35% at 6, +21% at 8) and
// converges to beam theory at order 1.7 (measured at 8, 12 and 16 layers: +20.6%, +10.2%, +6.3%,
// docs/embedding.md). The check: the error shrinks with each refinement, and the Richardson
// extrapolation of the two finest runs at that order is within 5% of beam theory. Exits 1 if not.
#include <ulsph/solver.hpp>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <numbers>
#include <string>
#include <vector>

namespace {

/// The host's stage: mass-proportional damping F -= c m v, added after the internal force. It
/// declares what it reads and writes; the solver checks that against what the run provides.
class Damping final : public ulsph::Stage<2> {
public:
    explicit Damping(double c) : c_(c) {}
    std::string name() const override { return "host_damping"; }
    ulsph::Access access() const override {
        return {{ulsph::Field::Velocity, ulsph::Field::Mass, ulsph::Field::Force}, {ulsph::Field::Force}};
    }
    void run(ulsph::StepContext<2>& ctx) override {
        auto& p = ctx.state.particles;
        const double* m = p.scalar(ulsph::Field::Mass);
        const auto v = std::as_const(p).vec(ulsph::Field::Velocity);
        const auto f = p.vec(ulsph::Field::Force);
        ctx.pool.for_ranges(ctx.state.n, [&](ulsph::Index b, ulsph::Index e) {
            for (int a = 0; a < 2; ++a)
                for (ulsph::Index i = b; i < e; ++i) f.c[a][i] -= c_ * m[i] * v.c[a][i];
        });
    }

private:
    double c_;
};

/// How long each run lasts, in periods of the first mode (at rest after 2.5).
double periods = 2.5;

/// Tip deflection at rest, and beam theory's at the same point.
struct Deflection {
    double measured, theory;
};

Deflection cantilever(int layers) {
    const double H = 0.02, L = 8 * H, clamp = 2 * H, dx = H / layers;
    const double E = 1e6, nu = 0.3, rho = 1000.0;
    const double mu = E / (2 * (1 + nu)), kappa = E / (3 * (1 - 2 * nu));

    // The host's arrays: positions interleaved (x0 y0 x1 y1 ...), volumes, and the clamped
    // particles (x < 0) as an index list in the host's own order.
    std::vector<double> x, volume;
    std::vector<ulsph::Index> clamped, tip;
    const int nc = static_cast<int>(std::lround(clamp / dx)), nl = static_cast<int>(std::lround(L / dx));
    for (int j = 0; j < layers; ++j)
        for (int i = -nc; i < nl; ++i) {
            const auto k = static_cast<ulsph::Index>(volume.size());
            x.push_back((i + 0.5) * dx);
            x.push_back((j + 0.5) * dx - 0.5 * H);
            volume.push_back(dx * dx);
            if (i < 0) clamped.push_back(k);
            if (i == nl - 1) tip.push_back(k);
        }
    ulsph::Body<2> body = ulsph::Body<2>::from_arrays(x, volume);
    body.fixed = clamped;

    ulsph::Settings settings;  // the scene files' keys, with their checks and messages
    settings.set("discretization.spacing", dx);
    settings.set("material.density", rho);
    settings.set("material.shear_modulus", mu);
    settings.set("material.bulk_modulus", kappa);
    settings.set("formulation.kind", "total");

    // Beam theory, plane strain (E' = E / (1 - nu^2)), uniform load q = rho g H per unit length.
    const double Ep = E / (1 - nu * nu), I = H * H * H / 12, A = H, shear = 5.0 / 6.0;
    const double omega = 1.875 * 1.875 * std::sqrt(Ep * I / (rho * A * L * L * L * L));
    const double g = 0.004 * L * 8 * Ep * I / (rho * A * L * L * L * L);  // a deflection of 0.4% of L
    const double q = rho * g * A, xt = L - 0.5 * dx;                    // the tip column's centre
    const double theory = q * xt * xt * (6 * L * L - 4 * L * xt + xt * xt) / (24 * Ep * I) +
                          q * (L * xt - 0.5 * xt * xt) / (shear * mu * A);

    ulsph::Solver<2> solver(body, settings, /*threads=*/1);
    solver.set_body_acceleration(ulsph::Vec<2>(0.0, -g));
    // Under-damped for every mode, so all of them decay as exp(-0.8 omega t).
    solver.add_stage(ulsph::Phase::Evaluate, std::make_unique<Damping>(1.6 * omega));

    // Run to rest, then read the displacements in the host's order.
    solver.advance_to(periods * 2 * std::numbers::pi / omega);
    std::vector<double> u(2 * volume.size());
    solver.read(ulsph::Quantity::Displacement, u);
    double sum = 0.0;
    for (ulsph::Index k : tip) sum += u[2 * k + 1];
    const Deflection d{-sum / static_cast<double>(tip.size()), theory};
    std::printf("cantilever: %d layers, %zu particles, %lld steps: tip deflection %.6e m, beam theory %.6e m, "
                "error %+.2f%%\n",
                layers, volume.size(), static_cast<long long>(solver.steps()), d.measured, d.theory,
                100 * (d.measured / d.theory - 1));
    return d;
}

}  // namespace

int main(int argc, char** argv) {
    if (argc == 2 && std::string(argv[1]) == "--quick") {
        periods = 0.05;
        const Deflection d = cantilever(6);
        return std::isfinite(d.measured) && d.measured > 0.0 ? 0 : 1;
    }
    std::vector<int> layers;
    for (int k = 1; k < argc; ++k) layers.push_back(std::atoi(argv[k]));
    if (layers.size() < 2) layers = {6, 8};
    std::vector<double> error;
    bool ok = true;
    for (int n : layers) {
        const Deflection d = cantilever(n);
        error.push_back(d.measured / d.theory - 1);
        if (error.size() > 1 && !(std::abs(error.back()) < std::abs(error[error.size() - 2]))) ok = false;
    }
    const double order = 1.7, ratio = double(layers.back()) / double(layers[layers.size() - 2]);
    const double e1 = error[error.size() - 2], e2 = error.back();
    const double extrapolated = e2 - (e1 - e2) / (std::pow(ratio, order) - 1);
    std::printf("cantilever: extrapolated (order %.1f) error %+.2f%% against beam theory (tolerance 5%%)%s\n", order,
                100 * extrapolated, ok ? "" : "; the error did not shrink with refinement");
    return ok && std::abs(extrapolated) < 0.05 ? 0 : 1;
}
