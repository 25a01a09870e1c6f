// The pair kernels' test problem (test_pair_kernels.cpp, test_cluster_kernels.cpp): a jittered
// lattice with brute-force neighbour lists and random particle fields, from plain arrays.
#pragma once

#include "ulsph/kernels/total_lagrangian.hpp"

#include <array>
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
        n = 1;
        for (int a = 0; a < D; ++a) n *= side;
        for (std::int64_t i = 0; i < n; ++i) {
            std::int64_t k = i;
            for (int a = 0; a < D; ++a) {
                X[a].push_back(0.37 + static_cast<double>(k % side) + 0.2 * u(rng));
                k /= side;
            }
        }
        for (std::int64_t i = 0; i < n; ++i) {
            for (std::int64_t j = 0; j < n; ++j) {
                double r2 = 0.0;
                for (int a = 0; a < D; ++a) r2 += (X[a][i] - X[a][j]) * (X[a][i] - X[a][j]);
                if (j != i && r2 < 2.1 * 2.1) {
                    indices.push_back(static_cast<std::uint32_t>(j));
                    w.push_back(-0.5 + 0.3 * u(rng));
                }
            }
            offsets.push_back(static_cast<std::int64_t>(indices.size()));
        }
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
