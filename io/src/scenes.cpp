#include "ulsph/scenes.hpp"

#include "ulsph/output.hpp"

#include <cmath>
#include <limits>
#include <memory>
#include <numbers>
#include <random>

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

std::vector<double> HistoryTable::column(const std::string& name) const {
    for (std::size_t k = 0; k < columns.size(); ++k)
        if (columns[k] == name) {
            std::vector<double> out;
            for (const auto& r : rows) out.push_back(r[k]);
            return out;
        }
    return {};
}

template <int D>
double Probe<D>::eval(const Solver<D>& sv) const {
    switch (kind) {
    case Kind::Whole: return whole(sv);
    case Kind::Particle: {
        const double v = at(sv, sv.internal(particle));
        return finish ? finish(v) : v;
    }
    case Kind::Max:
    case Kind::Min: {
        double m = kind == Kind::Max ? -std::numeric_limits<double>::infinity() : std::numeric_limits<double>::infinity();
        for (Index i = 0; i < sv.size(); ++i) m = kind == Kind::Max ? std::max(m, at(sv, i)) : std::min(m, at(sv, i));
        return finish ? finish(m) : m;
    }
    }
    return 0.0;
}

namespace {

/// The particles of a scene as its builder makes them, one after another in the whole body's
/// order: each gets its index, the jitter (SceneConfig::jitter, the generator's draws in that
/// order), and is kept or skipped by the filter. Probe points find their nearest particle on the
/// lattice (before the jitter) among all of them, kept or not.
template <int D>
class Collector {
public:
    Collector(const SceneConfig& c, const ParticleFilter<D>* keep, bool velocities)
        : keep_(keep), velocities_(velocities), jitter_(c.jitter * c.settings.spacing),
          rng_(static_cast<std::uint64_t>(c.seed)), u_(-jitter_, jitter_) {}

    /// A point whose nearest particle a probe follows (resolved(): its body index).
    std::size_t track(const Vec<D>& p) {
        points_.push_back({p, std::numeric_limits<double>::infinity(), -1});
        return points_.size() - 1;
    }
    Index resolved(std::size_t k) const { return points_[k].best; }
    /// A new symmetry set of the body (bit `k` of add()'s `sets`).
    std::uint32_t symmetry(const Vec<D>& normal) {
        setup.body.symmetry.push_back({{}, normal});
        return static_cast<std::uint32_t>(1u << (setup.body.symmetry.size() - 1));
    }
    /// The next particle of the body, at lattice position x (velocity ignored without velocities).
    void add(const Vec<D>& x, const Vec<D>& v, double volume, bool fixed = false, std::uint32_t sets = 0) {
        const Index k = setup.total++;
        for (auto& p : points_)
            if (const double d2 = (x - p.at).squaredNorm(); d2 < p.d2) p.d2 = d2, p.best = k;
        Vec<D> y = x;
        if (jitter_ > 0.0)
            for (int a = 0; a < D; ++a) y[a] += u_(rng_);
        if (fixed) ++setup.fixed_total;
        if (keep_ && !(*keep_)(k, y)) return;
        Body<D>& b = setup.body;
        const Index local = b.size();
        b.position.push_back(y);
        if (velocities_) b.velocity.push_back(v);
        b.volume.push_back(volume);
        if (fixed) b.fixed.push_back(local);
        for (std::size_t s = 0; s < b.symmetry.size(); ++s)
            if ((sets >> s) & 1u) b.symmetry[s].particles.push_back(local);
        if (keep_) setup.index.push_back(k);
    }
    SceneSetup<D> setup;

private:
    struct Point {
        Vec<D> at;
        double d2;
        Index best;
    };
    const ParticleFilter<D>* keep_;
    bool velocities_;
    double jitter_;
    std::mt19937_64 rng_;
    std::uniform_real_distribution<double> u_;
    std::vector<Point> points_;
};

/// A probe of the value at one particle (a body index).
template <int D>
Probe<D> at_particle(std::string name, Index particle, std::function<double(const Solver<D>&, Index)> at) {
    Probe<D> p;
    p.name = std::move(name);
    p.kind = Probe<D>::Kind::Particle;
    p.particle = particle;
    p.at = std::move(at);
    return p;
}

/// A probe of the extreme of a value over the particles.
template <int D>
Probe<D> extreme(std::string name, bool largest, std::function<double(const Solver<D>&, Index)> at) {
    Probe<D> p;
    p.name = std::move(name);
    p.kind = largest ? Probe<D>::Kind::Max : Probe<D>::Kind::Min;
    p.at = std::move(at);
    return p;
}

template <int D>
Probe<D> whole(std::string name, std::function<double(const Solver<D>&)> f) {
    Probe<D> p;
    p.name = std::move(name);
    p.whole = std::move(f);
    return p;
}

[[noreturn]] void too_coarse(const SceneConfig& c, const std::string& what) {
    throw SceneError(c.file.string() + ": key 'discretization.spacing': " + std::to_string(c.settings.spacing) +
                     " m is too coarse for " + what);
}

/// Probes of the reaction on a shape, averaged over the time since the previous output, and of
/// its position.
template <int D>
void add_shape_probes(SceneSetup<D>& s, std::size_t k, const std::string& name) {
    struct Last {
        double t = 0.0;
        Vec<D> impulse = Vec<D>::Zero();
        Vec<D> force = Vec<D>::Zero();
    };
    auto last = std::make_shared<Last>();
    auto force = [last, k](const Solver<D>& sv, int a) {
        const Contact<D>* c = sv.contact();
        if (sv.time() > last->t) {
            // Reaction on the shape = minus the momentum it gives the body, per unit time.
            last->force = -(c->impulse(k) - last->impulse) / (sv.time() - last->t);
            last->impulse = c->impulse(k);
            last->t = sv.time();
        }
        return last->force[a];
    };
    s.probes.push_back(whole<D>(name + "_fx", [force](const Solver<D>& sv) { return force(sv, 0); }));
    s.probes.push_back(whole<D>(name + "_fy", [force](const Solver<D>& sv) { return force(sv, 1); }));
    s.probes.push_back(whole<D>(name + "_x", [k](const Solver<D>& sv) { return sv.contact()->shapes()[k].position(sv.time())[0]; }));
    s.probes.push_back(whole<D>(name + "_y", [k](const Solver<D>& sv) { return sv.contact()->shapes()[k].position(sv.time())[1]; }));
}

/// A column fixed at its base must keep some free layers.
void check_fixed_layers(const SceneConfig& c, const std::string& section, int fixed_layers, int layers) {
    if (fixed_layers >= layers)
        throw SceneError(c.file.string() + ": key '" + section + ".fixed_layers': " + std::to_string(fixed_layers) +
                         " fixed layers, but the " + section + " has only " +
                         std::to_string(layers) + " (" + section +
                         ".length / discretization.spacing): every particle would be fixed");
}

template <int D>
Probe<D> min_J() {
    return extreme<D>("min_J", false, [](const Solver<D>& sv, Index i) { return sv.deformation_gradient(i).determinant(); });
}

/// One ring of the two-ring collision (paper section 5.2): the symmetry plane of the collision
/// is a fixed frictionless wall `gap` away, and the ring moves towards it at `velocity`.
SceneSetup<2> rubber_ring(const SceneConfig& c, const ParticleFilter<2>* keep) {
    const double dx = c.settings.spacing;
    const double Ro = c.param("outer_radius"), Ri = c.param("inner_radius");
    if (!(Ri < Ro)) throw SceneError(c.file.string() + ": key 'ring.inner_radius': must be below ring.outer_radius");
    if (Ro - Ri < 3 * dx) too_coarse(c, "a ring wall of " + std::to_string(Ro - Ri) + " m (need 3 particles)");
    Collector<2> col(c, keep, true);
    const std::size_t top_point = col.track(Vec<2>(0.0, Ro));
    const int n = static_cast<int>(std::ceil(Ro / dx)) + 1;
    // A square lattice offset by dx/2 so that no particle sits on the axes' ends twice.
    for (int j = -n; j <= n; ++j)
        for (int i = -n; i <= n; ++i) {
            const double x = (i + 0.5) * dx, y = (j + 0.5) * dx, r = std::hypot(x, y);
            if (r >= Ro || r < Ri) continue;
            col.add(Vec<2>(x, y), Vec<2>(-c.param("velocity"), 0.0), dx * dx);
        }
    SceneSetup<2> s = std::move(col.setup);
    auto& b = s.body;
    RigidShape<2> wall;
    wall.name = "wall";
    wall.kind = RigidShape<2>::Kind::Plane;
    wall.origin = Vec<2>(-Ro - c.param("gap"), 0.0);
    wall.normal = Vec<2>(1.0, 0.0);
    b.shapes.push_back(wall);
    auto max_uy = extreme<2>("max_uy", true, [](const Solver<2>& sv, Index i) { return sv.position(i)[1] - sv.initial_position(i)[1]; });
    max_uy.finish = [](double m) { return std::max(m, 0.0); };
    s.probes.push_back(max_uy);
    // sigma_xx at the top point: the hoop stress, in tension on the outer fibre first.
    s.probes.push_back(at_particle<2>("s_top", col.resolved(top_point), [](const Solver<2>& sv, Index i) { return sv.cauchy_stress(i)(0, 0); }));
    s.probes.push_back(min_J<2>());
    add_shape_probes<2>(s, 0, "wall");
    return s;
}

/// The punch test (paper section 5.3), quarter domain with symmetry planes x = 0 and y = 0, a
/// rigid frictionless punch with rounded corners pressed down on the top edge.
SceneSetup<2> punch(const SceneConfig& c, const ParticleFilter<2>* keep) {
    const double dx = c.settings.spacing;
    const double W = c.param("width"), H = c.param("height");
    const int nx = static_cast<int>(std::lround(W / dx)), ny = static_cast<int>(std::lround(H / dx));
    if (nx < 4 || ny < 4) too_coarse(c, "the punch block");
    if (c.param("corner_radius") > c.param("half_width"))
        throw SceneError(c.file.string() + ": key 'punch.corner_radius': must not exceed punch.half_width");
    const double planes = c.param("symmetry_planes");
    if (planes != 0.0 && planes != 1.0 && planes != 2.0)
        throw SceneError(c.file.string() + ": key 'punch.symmetry_planes': expected 0, 1 or 2, got " + std::to_string(planes));
    const bool mirror_x = planes < 2.0, mirror_y = planes < 1.0;
    if (c.param("half_width") >= W)
        throw SceneError(c.file.string() + ": key 'punch.half_width': " + std::to_string(c.param("half_width")) +
                         " m is not below punch.width = " + std::to_string(W) +
                         " m: the punch would be as wide as the block (both are half-widths of the symmetric problem)");
    if (c.param("stroke") >= H)
        throw SceneError(c.file.string() + ": key 'punch.stroke': " + std::to_string(c.param("stroke")) +
                         " m is not below punch.height = " + std::to_string(H) + " m: the punch would go through the block");
    Collector<2> col(c, keep, false);
    const std::uint32_t sx = mirror_x ? 0u : col.symmetry(Vec<2>(1.0, 0.0));
    const std::uint32_t sy = mirror_y ? 0u : col.symmetry(Vec<2>(0.0, 1.0));
    // Lattice points i dx: in the quarter, the first column and row lie on the symmetry planes;
    // a mirrored model reflects the lattice across them instead.
    for (int j = mirror_y ? -ny : 0; j <= ny; ++j)
        for (int i = mirror_x ? -nx : 0; i <= nx; ++i)
            col.add(Vec<2>(i * dx, j * dx), Vec<2>::Zero(), dx * dx, false, (i == 0 ? sx : 0u) | (j == 0 ? sy : 0u));
    SceneSetup<2> s = std::move(col.setup);
    auto& b = s.body;
    RigidShape<2> tool;
    tool.name = "punch";
    tool.kind = RigidShape<2>::Kind::Punch;
    tool.origin = Vec<2>(0.0, ny * dx);
    tool.velocity = Vec<2>(0.0, -c.param("speed"));
    tool.stroke = c.param("stroke");
    tool.half_width = c.param("half_width");
    tool.corner_radius = c.param("corner_radius");
    b.shapes.push_back(tool);
    if (mirror_y) {  // the mirror image of the punch presses from below
        RigidShape<2> below = tool;
        below.name = "punch_below";
        below.origin = Vec<2>(0.0, -ny * dx);
        below.velocity = -tool.velocity;
        below.up = -1.0;
        b.shapes.push_back(below);
    }
    // By symmetry no material crosses the planes x = 0 and y = 0: besides the normal-velocity
    // constraint on the particles lying on them, the planes are fixed frictionless walls for all.
    for (int a = 0; a < 2; ++a) {
        if (a == 0 ? mirror_x : mirror_y) continue;
        RigidShape<2> plane;
        plane.name = a == 0 ? "symmetry_x" : "symmetry_y";
        plane.normal = a == 0 ? Vec<2>(1.0, 0.0) : Vec<2>(0.0, 1.0);
        b.shapes.push_back(plane);
    }
    add_shape_probes<2>(s, 0, "punch");
    const double top = ny * dx;
    s.probes.push_back(whole<2>("punch_depth", [top](const Solver<2>& sv) { return top - sv.contact()->shapes()[0].position(sv.time())[1]; }));
    s.probes.push_back(min_J<2>());
    return s;
}

/// The oscillating plate (Gray, Monaghan & Swift 2001; METHOD.md section 9): a cantilever
/// clamped over clamp_length inside a fixed support, started with the first-mode velocity.
SceneSetup<2> oscillating_plate(const SceneConfig& c, const ParticleFilter<2>* keep) {
    const double dx = c.settings.spacing;
    const double L = c.param("length"), H = c.param("thickness"), Lc = c.param("clamp_length");
    const int ny = static_cast<int>(std::lround(H / dx));
    if (ny < 3) too_coarse(c, "a plate " + std::to_string(H) + " m thick (need 3 particles)");
    const auto& m = c.settings.material;
    const double c0 = std::sqrt(m.bulk_modulus / m.density);
    const double kL = 1.875, k = kL / L;
    auto mode = [&](double x) {
        const double a = (std::cos(kL) + std::cosh(kL)) / (std::sin(kL) + std::sinh(kL));
        return (std::cos(k * x) - std::cosh(k * x)) - a * (std::sin(k * x) - std::sinh(k * x));
    };
    const double vtip = c.param("vf") * c0;
    const int nc = static_cast<int>(std::lround(Lc / dx)), nl = static_cast<int>(std::lround(L / dx));
    if (Lc > L)
        throw SceneError(c.file.string() + ": key 'plate.clamp_length': " + std::to_string(Lc) +
                         " m is longer than the plate's free length plate.length = " + std::to_string(L) + " m");
    if (nc < 1) too_coarse(c, "a clamp of " + std::to_string(Lc) + " m (plate.clamp_length holds no particle)");
    if (nl < 1) too_coarse(c, "a plate of free length " + std::to_string(L) + " m");
    Collector<2> col(c, keep, true);
    const std::size_t tip_point = col.track(Vec<2>(L, 0.0));
    for (int j = 0; j < ny; ++j)
        for (int i = -nc; i < nl; ++i) {
            const double x = (i + 0.5) * dx, y = (j + 0.5) * dx - 0.5 * H;
            col.add(Vec<2>(x, y), Vec<2>(0.0, x > 0.0 ? vtip * mode(x) / mode(L) : 0.0), dx * dx, x < 0.0);
        }
    SceneSetup<2> s = std::move(col.setup);
    s.probes.push_back(at_particle<2>("tip_uy", col.resolved(tip_point),
                                      [](const Solver<2>& sv, Index i) { return sv.position(i)[1] - sv.initial_position(i)[1]; }));
    s.probes.push_back(min_J<2>());
    // Thin-plate first mode: omega^2 = E H^2 k^4 / (12 rho (1 - nu^2)).
    const double K = m.bulk_modulus, mu = m.shear_modulus;
    const double E = 9.0 * K * mu / (3.0 * K + mu), nu = (3.0 * K - 2.0 * mu) / (2.0 * (3.0 * K + mu));
    const double omega = std::sqrt(E * H * H * std::pow(k, 4) / (12.0 * m.density * (1.0 - nu * nu)));
    const double analytic = 2.0 * std::numbers::pi / omega;
    s.summarize = [analytic](const HistoryTable& h, JsonObject& j) {
        const auto t = h.column("time"), u = h.column("tip_uy");
        // Upward zero crossings of tip_uy after the start, linearly interpolated.
        std::vector<double> down;
        for (std::size_t k = 1; k < u.size(); ++k)
            if (u[k - 1] > 0.0 && u[k] <= 0.0) down.push_back(t[k - 1] + (t[k] - t[k - 1]) * u[k - 1] / (u[k - 1] - u[k]));
        double measured = NAN;
        if (down.size() >= 2) measured = (down.back() - down.front()) / double(down.size() - 1);
        j.add("period_analytic", analytic).add("period_measured", measured);
        j.add("period_error", std::isfinite(measured) ? (measured - analytic) / analytic : NAN);
        j.add("period_crossings", static_cast<std::int64_t>(down.size()));
    };
    return s;
}

/// The paper's bending cylinder (METHOD.md section 9): axis z, base at z = 0, the whole body
/// moving at `velocity` in +x with the base layers held fixed from t = 0.
SceneSetup<3> bending_cylinder(const SceneConfig& c, const ParticleFilter<3>* keep) {
    const double dx = c.settings.spacing;
    const double R = c.param("radius"), L = c.param("length"), v0 = c.param("velocity");
    const int fixed_layers = static_cast<int>(std::lround(c.param("fixed_layers")));
    const int nr = static_cast<int>(std::ceil(R / dx));
    const int nz = static_cast<int>(std::lround(L / dx));
    if (nz < 2 || R < dx)
        throw SceneError(c.file.string() + ": key 'discretization.spacing': " + std::to_string(dx) +
                         " m is too coarse for a cylinder of radius " + std::to_string(R) + " m and length " +
                         std::to_string(L) + " m");
    check_fixed_layers(c, "cylinder", fixed_layers, nz);
    Collector<3> col(c, keep, true);
    const std::size_t tip_point = col.track(Vec<3>(0.0, 0.0, L)), base_point = col.track(Vec<3>(-R, 0.0, 0.0));
    // A cubic lattice: points i*dx in the cross-section (the axis is a lattice line) inside
    // radius R, layers at (k + 1/2) dx so that the base is at z = 0.
    for (int k = 0; k < nz; ++k)
        for (int j = -nr; j <= nr; ++j)
            for (int i = -nr; i <= nr; ++i) {
                const double x = i * dx, y = j * dx;
                if (x * x + y * y >= R * R * (1.0 - 1e-12)) continue;
                col.add(Vec<3>(x, y, (k + 0.5) * dx), Vec<3>(k < fixed_layers ? 0.0 : v0, 0.0, 0.0), dx * dx * dx,
                        k < fixed_layers);
            }
    SceneSetup<3> s = std::move(col.setup);
    const auto ux = [](const Solver<3>& sv, Index i) { return sv.position(i)[0] - sv.initial_position(i)[0]; };
    s.probes.push_back(at_particle<3>("tip_ux", col.resolved(tip_point), ux));
    s.probes.push_back(extreme<3>("max_ux", true, ux));
    s.probes.push_back(at_particle<3>("szz_base", col.resolved(base_point),
                                      [](const Solver<3>& sv, Index i) { return sv.cauchy_stress(i)(2, 2); }));
    s.probes.push_back(min_J<3>());
    return s;
}

/// The twisting column (Lee, Gil, Greto, Kulasegaram & Bonet 2016, and the SPH and peridynamics
/// papers after it): a square column along z, base at z = 0 held fixed from t = 0, started
/// rotating about its axis with omega(z) = omega0 sin(pi z / 2L), the first torsion mode's shape.
SceneSetup<3> twisting_column(const SceneConfig& c, const ParticleFilter<3>* keep) {
    const double dx = c.settings.spacing;
    const double L = c.param("length"), a = c.param("side"), omega0 = c.param("omega0");
    const int fixed_layers = static_cast<int>(std::lround(c.param("fixed_layers")));
    const int ns = static_cast<int>(std::lround(a / dx)), nz = static_cast<int>(std::lround(L / dx));
    if (ns < 3 || nz < 3)
        too_coarse(c, "a column of side " + std::to_string(a) + " m and length " + std::to_string(L) +
                          " m (need 3 particles across and along)");
    check_fixed_layers(c, "column", fixed_layers, nz);
    const double half = 0.5 * ns * dx;
    Collector<3> col(c, keep, true);
    const std::size_t corner_point = col.track(Vec<3>(half, half, L));
    // A cubic lattice centred on the z axis, layers at (k + 1/2) dx so that the base is at z = 0.
    for (int k = 0; k < nz; ++k)
        for (int j = 0; j < ns; ++j)
            for (int i = 0; i < ns; ++i) {
                const double x = (i + 0.5 - 0.5 * ns) * dx, y = (j + 0.5 - 0.5 * ns) * dx, z = (k + 0.5) * dx;
                const double w = k < fixed_layers ? 0.0 : omega0 * std::sin(std::numbers::pi * z / (2.0 * L));
                col.add(Vec<3>(x, y, z), Vec<3>(-w * y, w * x, 0.0), dx * dx * dx, k < fixed_layers);  // omega e_z x (x, y, z)
            }
    SceneSetup<3> s = std::move(col.setup);
    // The top corner's rotation about the axis, unwrapped across output times (the column may
    // turn by more than half a turn; between two outputs it turns by far less).
    const Index corner = col.resolved(corner_point);
    struct Turn {
        double angle = 0.0;
        double last = 0.0;
    };
    auto turn = std::make_shared<Turn>();
    auto rotation = at_particle<3>("top_rotation", corner, [](const Solver<3>& sv, Index i) {
        const Vec<3> x = sv.position(i), X = sv.initial_position(i);
        return std::atan2(X[0] * x[1] - X[1] * x[0], X[0] * x[0] + X[1] * x[1]);
    });
    rotation.finish = [turn](double now) {
        turn->angle += std::remainder(now - turn->last, 2.0 * std::numbers::pi);
        turn->last = now;
        return turn->angle;
    };
    s.probes.push_back(rotation);
    s.probes.push_back(at_particle<3>("top_uz", corner, [](const Solver<3>& sv, Index i) {
        return sv.position(i)[2] - sv.initial_position(i)[2];
    }));
    s.probes.push_back(min_J<3>());
    return s;
}

template <int D>
SceneSetup<D> build_kind(const SceneConfig& config, const ParticleFilter<D>* keep) {
    if constexpr (D == 3) {
        if (config.kind == "bending_cylinder") return bending_cylinder(config, keep);
        if (config.kind == "twisting_column") return twisting_column(config, keep);
    } else {
        if (config.kind == "rubber_ring") return rubber_ring(config, keep);
        if (config.kind == "punch") return punch(config, keep);
        if (config.kind == "oscillating_plate") return oscillating_plate(config, keep);
    }
    throw SceneError(config.file.string() + ": key 'scene.kind': no " + std::to_string(D) + "-D builder for \"" +
                     config.kind + "\"");
}

template <int D>
SceneSetup<D> build(const SceneConfig& config, const ParticleFilter<D>* keep) {
    if (config.dimension != D)
        throw SceneError(config.file.string() + ": scene '" + config.kind + "' is " + std::to_string(config.dimension) + "-D");
    // Round-off-level perturbations for ensembles (METHOD_STUDY.md), discretization.jitter: probes
    // and constraints are chosen on the lattice and keep their particles (Collector).
    SceneSetup<D> s = build_kind<D>(config, keep);
    if (s.fixed_total > 0 && s.fixed_total >= s.total)
        throw SceneError(config.file.string() + ": scene '" + config.kind + "': all " + std::to_string(s.total) +
                         " particles are fixed; nothing can move");
    return s;
}

}  // namespace

template <int D>
SceneSetup<D> build_scene(const SceneConfig& config) {
    return build<D>(config, nullptr);
}

template <int D>
SceneSetup<D> build_scene(const SceneConfig& config, const ParticleFilter<D>& keep) {
    return build<D>(config, &keep);
}

template SceneSetup<2> build_scene<2>(const SceneConfig&);
template SceneSetup<3> build_scene<3>(const SceneConfig&);
template SceneSetup<2> build_scene<2>(const SceneConfig&, const ParticleFilter<2>&);
template SceneSetup<3> build_scene<3>(const SceneConfig&, const ParticleFilter<3>&);
template struct Probe<2>;
template struct Probe<3>;
template Index nearest_particle<2>(const Body<2>&, const Vec<2>&);
template Index nearest_particle<3>(const Body<3>&, const Vec<3>&);

}  // namespace ulsph
