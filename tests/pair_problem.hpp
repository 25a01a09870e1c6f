// The pair kernels' test problems (test_pair_kernels.cpp, test_stabilized_kernels.cpp,
// test_quadratic_kernels.cpp, test_correction_kernels.cpp, test_cluster_kernels.cpp): jittered
// lattices with brute-force neighbour lists and random particle fields, from plain arrays.
#pragma once

#include "ulsph/kernels/total_lagrangian.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <random>
#include <vector>

namespace ulsph::kernels::test {

/// A 64-byte aligned, zeroed array of doubles.
struct Aligned {
    explicit Aligned(std::size_t n)
        : p(static_cast<double*>(std::aligned_alloc(64, (n * sizeof(double) + 63) / 64 * 64))) {
        for (std::size_t k = 0; k < n; ++k) p[k] = 0.0;
    }
    ~Aligned() { std::free(p); }
    Aligned(const Aligned&) = delete;
    Aligned& operator=(const Aligned&) = delete;
    double* p;
};

/// Brute-force neighbour lists of the n points X (D component arrays): the j != i closer than
/// `radius`, ascending, appended to CSR offsets (holding {0}) and indices.
template <int D>
void brute_force_lists(const std::vector<std::vector<double>>& X, std::int64_t n, double radius,
                       std::vector<std::int64_t>& offsets, std::vector<std::uint32_t>& indices) {
    for (std::int64_t i = 0; i < n; ++i) {
        for (std::int64_t j = 0; j < n; ++j) {
            double r2 = 0.0;
            for (int a = 0; a < D; ++a) r2 += (X[a][i] - X[a][j]) * (X[a][i] - X[a][j]);
            if (j != i && r2 < radius * radius) indices.push_back(static_cast<std::uint32_t>(j));
        }
        offsets.push_back(static_cast<std::int64_t>(indices.size()));
    }
}

/// Fills X (D component arrays) with the side^D points origin + spacing (k + jitter u) of a
/// lattice, k in [0, side)^D (axis 0 fastest), u uniform in [-1, 1) per coordinate, calling
/// after_point() after each point (for more random values of it); returns the count.
template <int D, class After>
std::int64_t jittered_lattice(int side, double origin, double spacing, double jitter, std::mt19937& rng,
                              std::vector<std::vector<double>>& X, After&& after_point) {
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    std::int64_t n = 1;
    for (int a = 0; a < D; ++a) n *= side;
    for (std::int64_t i = 0; i < n; ++i) {
        std::int64_t k = i;
        for (int a = 0; a < D; ++a, k /= side)
            X[a].push_back(origin + spacing * (static_cast<double>(k % side) + jitter * u(rng)));
        after_point();
    }
    return n;
}

/// Random particles on a jittered lattice with brute-force neighbour lists (r < 2.1 spacing,
/// self excluded), random pair weights and random particle fields.
template <int D>
struct Problem {
    std::int64_t n = 0;
    std::vector<std::int64_t> offsets{0};
    std::vector<std::uint32_t> indices;
    std::vector<double> w;
    std::vector<std::vector<double>> x{D}, X{D}, beta{D}, L{D * D}, Fr{D * D}, Lambda{D * D};
    std::vector<double> V, V0, Vr;

    explicit Problem(int side, unsigned seed) {
        std::mt19937 rng(seed);
        std::uniform_real_distribution<double> u(-1.0, 1.0);
        n = jittered_lattice<D>(side, 0.37, 1.0, 0.2, rng, X, [] {});
        brute_force_lists<D>(X, n, 2.1, offsets, indices);
        for (std::size_t p = 0; p < indices.size(); ++p) w.push_back(-0.5 + 0.3 * u(rng));
        for (std::int64_t i = 0; i < n; ++i) {
            for (int a = 0; a < D; ++a) {
                x[a].push_back(X[a][i] * (1.0 + 0.1 * a) + 0.05 * u(rng));
                beta[a].push_back(u(rng));
            }
            for (int a = 0; a < D; ++a)
                for (int c = 0; c < D; ++c) {
                    const double I = a == c ? 1.0 : 0.0;
                    L[D * a + c].push_back(I + 0.2 * u(rng));
                    Fr[D * a + c].push_back(I + 0.1 * u(rng));
                    Lambda[D * a + c].push_back(u(rng));
                }
            V.push_back(1.0 + 0.1 * u(rng));
            V0.push_back(1.0 + 0.1 * u(rng));
            Vr.push_back(1.0 + 0.1 * u(rng));
        }
    }
    PairLists pairs() const { return {offsets.data(), indices.data()}; }
    template <int K>
    static std::array<const double*, K> in(const std::vector<std::vector<double>>& v) {
        std::array<const double*, K> r{};
        for (int a = 0; a < K; ++a) r[a] = v[a].data();
        return r;
    }
};

/// A jittered lattice (spacing dx, jitter 0.2 dx) with brute-force lists within 2h, h = 1.3 dx,
/// and random volumes near dx^D.
template <int D>
struct Lattice {
    static constexpr double dx = 0.01;
    double h = 1.3 * dx;
    std::int64_t n = 0;
    std::vector<std::int64_t> offsets{0};
    std::vector<std::uint32_t> indices;
    std::vector<std::vector<double>> X{D};
    std::vector<double> V;

    Lattice(int side, unsigned seed) {
        std::mt19937 rng(seed);
        std::uniform_real_distribution<double> u(-1.0, 1.0);
        n = jittered_lattice<D>(side, 0.3, dx, 0.2, rng, X, [&] { V.push_back(std::pow(dx, D) * (1.0 + 0.1 * u(rng))); });
        brute_force_lists<D>(X, n, 2.0 * h, offsets, indices);
    }
    PairLists pairs() const { return {offsets.data(), indices.data()}; }
    VecIn<D> positions() const {
        VecIn<D> r{};
        for (int a = 0; a < D; ++a) r[a] = X[a].data();
        return r;
    }
};

using Fields = std::vector<std::vector<double>>;

/// Motions of a Lattice's points for the kernels that look at x against X: an affine map
/// x = A X + c (A = I + 0.2 u, u uniform in [-1, 1), c_a = 0.1 a) and a zig-zag of
/// +-amplitude along axis 0, its sign alternating from one lattice column to the next.
template <int D>
struct Motion {
    double A[D][D];
    Motion(unsigned seed) {
        std::mt19937 rng(seed);
        std::uniform_real_distribution<double> u(-1.0, 1.0);
        for (int a = 0; a < D; ++a)
            for (int c = 0; c < D; ++c) A[a][c] = (a == c ? 1.0 : 0.0) + 0.2 * u(rng);
    }
    /// A X + c.
    Fields affine(const Fields& X) const {
        Fields x(D, std::vector<double>(X[0].size()));
        for (std::size_t i = 0; i < X[0].size(); ++i)
            for (int a = 0; a < D; ++a) {
                x[a][i] = 0.1 * a;
                for (int c = 0; c < D; ++c) x[a][i] += A[a][c] * X[c][i];
            }
        return x;
    }
    /// The zig-zag's value at point i of a lattice of spacing dx (axis 0's column parity).
    static double zig(const Fields& X, std::size_t i, double dx, double amplitude) {
        return std::lround(X[0][i] / dx) % 2 ? amplitude : -amplitude;
    }
};

/// K component arrays of n zeros in v, and their pointers (a kernel's output spans).
template <int K>
std::array<double*, K> zeroed(Fields& v, std::size_t n) {
    std::array<double*, K> r{};
    v.assign(K, std::vector<double>(n, 0.0));
    for (int a = 0; a < K; ++a) r[a] = v[a].data();
    return r;
}

/// Calls kernel(range, 0) on the whole of [0, n), then kernel(range, 1) on uneven pieces of it:
/// a kernel whose results do not depend on the ranges writes the same bits both times.
template <class Kernel>
void whole_and_pieces(std::int64_t n, std::int64_t piece, Kernel&& kernel) {
    kernel(ParticleRange{0, n}, 0);
    for (std::int64_t b = 0; b < n; b += piece) kernel(ParticleRange{b, std::min(n, b + piece)}, 1);
}

template <int D>
MatOut<D> out(std::vector<std::vector<double>>& v, std::int64_t n) {
    MatOut<D> r{};
    for (int a = 0; a < D * D; ++a) {
        v[a].assign(static_cast<std::size_t>(n), 0.0);
        r[a] = v[a].data();
    }
    return r;
}

}  // namespace ulsph::kernels::test
