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

}  // namespace ulsph::test
