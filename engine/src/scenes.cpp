#include "ulsph/scenes.hpp"

#include <cmath>
#include <limits>

namespace ulsph {

template <int D>
Index nearest_particle(const Body<D>& body, const Vec<D>& p) {
    Index best = -1;
    double d2 = std::numeric_limits<double>::infinity();
    for (Index k = 0; k < body.size(); ++k) {
        const double e = (body.position[static_cast<std::size_t>(k)] - p).squaredNorm();
        if (e < d2) {
            d2 = e;
            best = k;
        }
    }
    return best;
}

namespace {

/// The paper's bending cylinder (METHOD.md section 9): axis z, base at z = 0, the whole body
/// moving at `velocity` in +x with the base layers held fixed from t = 0.
SceneSetup<3> bending_cylinder(const SceneConfig& c) {
    const double dx = c.settings.spacing;
    const double R = c.param("radius"), L = c.param("length"), v0 = c.param("velocity");
    const int fixed_layers = static_cast<int>(std::lround(c.param("fixed_layers")));
    const int nr = static_cast<int>(std::ceil(R / dx));
    const int nz = static_cast<int>(std::lround(L / dx));
    if (nz < 2 || R < dx)
        throw SceneError(c.file.string() + ": key 'discretization.spacing': " + std::to_string(dx) +
                         " m is too coarse for a cylinder of radius " + std::to_string(R) + " m and length " +
                         std::to_string(L) + " m");
    SceneSetup<3> s;
    auto& b = s.body;
    // A cubic lattice: points i*dx in the cross-section (the axis is a lattice line) inside
    // radius R, layers at (k + 1/2) dx so that the base is at z = 0.
    for (int k = 0; k < nz; ++k)
        for (int j = -nr; j <= nr; ++j)
            for (int i = -nr; i <= nr; ++i) {
                const double x = i * dx, y = j * dx;
                if (x * x + y * y >= R * R * (1.0 - 1e-12)) continue;
                b.position.emplace_back(x, y, (k + 0.5) * dx);
                b.velocity.emplace_back(k < fixed_layers ? 0.0 : v0, 0.0, 0.0);
                b.volume.push_back(dx * dx * dx);
                if (k < fixed_layers) b.fixed.push_back(static_cast<Index>(b.position.size()) - 1);
            }
    const Index tip = nearest_particle<3>(b, Vec<3>(0.0, 0.0, L));
    const Index base = nearest_particle<3>(b, Vec<3>(-R, 0.0, 0.0));
    s.probes.push_back({"tip_ux", [tip](const Solver<3>& sv) {
                            const Index i = sv.internal(tip);
                            return sv.position(i)[0] - sv.initial_position(i)[0];
                        }});
    s.probes.push_back({"max_ux", [](const Solver<3>& sv) {
                            double m = -std::numeric_limits<double>::infinity();
                            const auto x = sv.state().particles.vec(Field::Position);
                            const auto X = sv.state().particles.vec(Field::InitialPosition);
                            for (Index i = 0; i < sv.size(); ++i) m = std::max(m, x.c[0][i] - X.c[0][i]);
                            return m;
                        }});
    s.probes.push_back({"szz_base", [base](const Solver<3>& sv) { return sv.cauchy_stress(sv.internal(base))(2, 2); }});
    return s;
}

}  // namespace

template <int D>
SceneSetup<D> build_scene(const SceneConfig& config) {
    if (config.dimension != D)
        throw SceneError(config.file.string() + ": scene '" + config.kind + "' is " + std::to_string(config.dimension) + "-D");
    if constexpr (D == 3) {
        if (config.kind == "bending_cylinder") return bending_cylinder(config);
    }
    throw SceneError(config.file.string() + ": key 'scene.kind': no " + std::to_string(D) + "-D builder for \"" +
                     config.kind + "\"");
}

template SceneSetup<2> build_scene<2>(const SceneConfig&);
template SceneSetup<3> build_scene<3>(const SceneConfig&);
template Index nearest_particle<2>(const Body<2>&, const Vec<2>&);
template Index nearest_particle<3>(const Body<3>&, const Vec<3>&);

}  // namespace ulsph
