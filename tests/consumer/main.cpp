// A host code embedding ulsph: builds a small free cube moving as a rigid body and checks that
// a few total Lagrangian steps move it by v * t without deforming it.
#include <ulsph/config.hpp>
#include <ulsph/solver.hpp>

#include <cmath>
#include <cstdio>

int main() {
    ulsph::Body<3> body;
    const double dx = 0.01;
    for (int k = 0; k < 6; ++k)
        for (int j = 0; j < 6; ++j)
            for (int i = 0; i < 6; ++i) {
                body.position.emplace_back(i * dx, j * dx, k * dx);
                body.velocity.emplace_back(1.0, 0.0, 0.0);
                body.volume.push_back(dx * dx * dx);
            }
    ulsph::Settings settings;
    settings.spacing = dx;
    ulsph::Solver<3> solver(body, settings, 2);
    for (int s = 0; s < 10; ++s) solver.step();
    solver.evaluate();
    double worst = 0.0;
    for (ulsph::Index i = 0; i < solver.size(); ++i) {
        const double ux = solver.position(i)[0] - solver.initial_position(i)[0];
        worst = std::max(worst, std::abs(ux - solver.time()));
        worst = std::max(worst, (solver.deformation_gradient(i) - Eigen::Matrix3d::Identity()).norm());
    }
    std::printf("ulsph %s: %lld particles, %lld steps, t = %.3e s, worst deviation %.2e\n", ulsph::version,
                static_cast<long long>(solver.size()), static_cast<long long>(solver.steps()), solver.time(), worst);
    return worst < 1e-9 ? 0 : 1;
}
