// Helpers shared by the tests: small bodies and settings.
#pragma once

#include "ulsph/solver.hpp"

#include <Eigen/Geometry>

#include <random>

namespace ulsph::test {

/// A box of nx * ny (* nz) lattice particles of spacing dx, each moved by a uniform random
/// jitter of +-jitter*dx per axis (fixed seed). Volumes dx^D.
template <int D>
Body<D> block(std::array<int, D> n, double dx, double jitter = 0.0, unsigned seed = 7) {
    Body<D> b;
    std::mt19937 rng(seed);
    std::uniform_real_distribution<double> u(-jitter * dx, jitter * dx);
    std::array<int, D> k{};
    for (;;) {
        Vec<D> x;
        for (int a = 0; a < D; ++a) x[a] = k[a] * dx + (jitter > 0 ? u(rng) : 0.0);
        b.position.push_back(x);
        b.volume.push_back(std::pow(dx, D));
        int a = 0;
        while (a < D && ++k[a] == n[a]) k[a++] = 0;
        if (a == D) break;
    }
    return b;
}

inline Settings settings(double dx, Formulation f = Formulation::Total) {
    Settings s;
    s.spacing = dx;
    s.formulation = f;
    s.material.density = 1000.0;
    s.material.shear_modulus = 0.3571e6;
    s.material.bulk_modulus = 1.67e6;
    return s;
}

/// Sets the current positions of a solver's state (internal order) to phi(X).
template <int D, class Map>
void deform(State<D>& s, Map&& phi) {
    auto x = s.particles.vec(Field::Position);
    const auto X = std::as_const(s.particles).vec(Field::InitialPosition);
    for (Index i = 0; i < s.n; ++i) x.set(i, phi(X.get(i)));
}

/// A jittered 3-D block centred on the origin, spinning at omega with a random velocity on top
/// (seeded): a body whose momenta are all non-zero.
inline Body<3> spinning_block(std::array<int, 3> n, double dx, unsigned seed) {
    auto body = block<3>(n, dx, 0.2);
    std::mt19937 rng(seed);
    std::uniform_real_distribution<double> u(-0.5, 0.5);
    const Vec<3> centre = 0.5 * dx * Vec<3>(n[0] - 1, n[1] - 1, n[2] - 1), omega(2.0, -3.0, 4.0);
    for (auto& x : body.position) x -= centre;
    for (const auto& x : body.position) body.velocity.push_back(omega.cross(x) + Vec<3>(u(rng), u(rng), u(rng)));
    return body;
}

/// Linear and angular momentum of a state's particles, with the scales sum m |v| and
/// sum m |x| |v| that make their changes relative. From the state's x and v: after a leap-frog
/// step these are x^{n+1} and v^{n+1/2}, for which sum m x (x) v is conserved exactly by a force
/// set with zero net force and zero net torque.
struct Momenta {
    Vec<3> linear = Vec<3>::Zero(), angular = Vec<3>::Zero();
    double linear_scale = 0.0, angular_scale = 0.0;
};
inline Momenta momenta(const State<3>& st) {
    const auto x = st.particles.vec(Field::Position);
    const auto v = st.particles.vec(Field::Velocity);
    const double* m = st.particles.scalar(Field::Mass);
    Momenta out;
    for (Index i = 0; i < st.n; ++i) {
        out.linear += m[i] * v.get(i);
        out.angular += m[i] * x.get(i).cross(v.get(i));
        out.linear_scale += m[i] * v.get(i).norm();
        out.angular_scale += m[i] * x.get(i).norm() * v.get(i).norm();
    }
    return out;
}
inline Momenta momenta(const Solver<3>& solver) { return momenta(solver.state()); }
/// Relative changes (linear, angular) from a to b.
inline std::pair<double, double> momentum_change(const Momenta& a, const Momenta& b) {
    return {(b.linear - a.linear).norm() / a.linear_scale, (b.angular - a.angular).norm() / a.angular_scale};
}

}  // namespace ulsph::test
