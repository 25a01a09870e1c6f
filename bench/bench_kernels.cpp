// Microbenchmarks of the kernels of kernels/ from plain arrays built here, no scene file: a 3-D
// jittered lattice (ULSPH_BENCH_SIDE^3 particles, default 50^3 = 125k) with the cubic spline at
// h = 1.31 spacing (about 74 neighbours, as the cylinder at eta 1.3), its cell-list neighbour
// lists, pair weights w = V W'(r)/r, and a small random deformation (ULSPH_BENCH_ORDER = lattice
// | cells | morton: the particles numbered as the lattice, by the engine's spatial_order, or along
// a Morton curve). Ranges go to the engine's
// thread pool as the stages hand them ("threads" = pool size). Items are particles (pairs for
// the smoothing kernel). Counters: pairs per particle, and per pair the streamed bytes (weight and
// index), the gathered record bytes (mostly cache hits) and the flops, with the rates
// bytes_per_second (streamed) and flops, to set against bench_roofline's triad and FMA peak. The
// stabilized passes (BM_Stabilized*) run on the same lattice with random Hessian inputs.
#include "experiments/cluster.hpp"
#include "ulsph/kernels/correction.hpp"
#include "ulsph/kernels/material.hpp"
#include "ulsph/kernels/radial_simd.hpp"
#include "ulsph/kernels/smoothing.hpp"
#include "ulsph/kernels/stabilized.hpp"
#include "ulsph/kernels/total_lagrangian.hpp"
#include "ulsph/neighbours.hpp"
#include "ulsph/thread_pool.hpp"
#include "ulsph/types.hpp"

#include "bench_support.hpp"

#include <benchmark/benchmark.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <memory>
#include <random>
#include <string>
#include <vector>

#if defined(__AVX512F__)
#include <immintrin.h>
#endif

using namespace ulsph;
namespace k = ulsph::kernels;

namespace {

constexpr int D = 3;

struct Lattice {
    Index n = 0;
    std::vector<std::int64_t> offsets{0};
    std::vector<std::uint32_t> indices;
    AlignedBuffer w, r;  ///< per pair: the weight and the distance
    std::vector<AlignedBuffer> x, X, beta, L, F, Lambda, f;
    AlignedBuffer V;
    AlignedBuffer grad_rec, force_rec;
    k::PairLists pairs() const { return {offsets.data(), indices.data()}; }
};

using bench::in;
using bench::out;
using bench::pool;

const Lattice& lattice() {
    static const std::unique_ptr<Lattice> lat = [] {
        auto p = std::make_unique<Lattice>();
        Lattice& t = *p;
        const char* e = std::getenv("ULSPH_BENCH_SIDE");
        const int side = e ? std::atoi(e) : 50;
        const double dx = 1.0, h = 1.31 * dx, R = 2.0 * h;
        const k::Kernel<D> kernel(k::KernelKind::CubicSpline, h);
        t.n = Index(side) * side * side;
        auto field = [&](int comps) { return std::vector<AlignedBuffer>(comps, AlignedBuffer(t.n)); };
        t.x = field(D), t.X = field(D), t.beta = field(D), t.L = field(D * D), t.F = field(D * D);
        t.Lambda = field(D * D), t.f = field(D);
        t.V.resize(t.n);
        std::mt19937 rng(1);
        std::uniform_real_distribution<double> u(-1.0, 1.0);
        // Lattice order (x fastest, then y, then z); ULSPH_BENCH_ORDER=cells numbers the particles
        // as the engine does (cell by cell), morton along a Morton (Z-order) curve.
        std::vector<Index> site(static_cast<std::size_t>(t.n));
        for (Index i = 0; i < t.n; ++i) site[std::size_t(i)] = i;
        const char* order = std::getenv("ULSPH_BENCH_ORDER");
        if (order && std::string(order) == "morton") {
            auto morton = [&](Index l) {
                const std::uint64_t c[3] = {std::uint64_t(l % side), std::uint64_t((l / side) % side),
                                            std::uint64_t(l / (Index(side) * side))};
                std::uint64_t m = 0;
                for (int bit = 0; bit < 21; ++bit)
                    for (int a = 0; a < 3; ++a) m |= ((c[a] >> bit) & 1u) << (3 * bit + a);
                return m;
            };
            std::sort(site.begin(), site.end(), [&](Index a, Index b) { return morton(a) < morton(b); });
        } else if (order && std::string(order) == "cells") {
            // The engine's order (spatial_order with cells of the support radius 2h).
            std::vector<AlignedBuffer> at(D, AlignedBuffer(t.n));
            for (Index l = 0; l < t.n; ++l) {
                const Index c[3] = {l % side, (l / side) % side, l / (Index(side) * side)};
                for (int a = 0; a < D; ++a) at[a][l] = dx * double(c[a]);
            }
            VecView<D, const double> v;
            for (int a = 0; a < D; ++a) v.c[a] = at[a].data();
            site = spatial_order<D>(v, t.n, R);
        } else if (order && std::string(order) != "lattice") {
            std::fprintf(stderr, "bench_kernels: ULSPH_BENCH_ORDER is '%s': expected lattice, cells or morton\n", order);
            std::exit(2);
        }
        for (Index i = 0; i < t.n; ++i) {
            const Index l = site[std::size_t(i)];
            const Index c[3] = {l % side, (l / side) % side, l / (Index(side) * side)};
            for (int a = 0; a < D; ++a) {
                t.X[a][i] = dx * (double(c[a]) + 0.05 * u(rng));
                t.x[a][i] = t.X[a][i] * (1.0 + 0.01 * a) + 0.01 * dx * u(rng);
                t.beta[a][i] = 0.0;
            }
            for (int a = 0; a < D * D; ++a) t.L[a][i] = (a % (D + 1) == 0 ? 1.0 : 0.0) + 0.01 * u(rng);
            t.V[i] = dx * dx * dx;
        }
        // Cell list with cells of size R: 27 cells visited per particle.
        const int nc = int(std::ceil(side * dx / R)) + 1;
        auto cell = [&](Index i, int a) { return std::min(nc - 1, std::max(0, int(std::floor(t.X[a][i] / R)))); };
        std::vector<std::vector<Index>> cells(std::size_t(nc) * nc * nc);
        for (Index i = 0; i < t.n; ++i) cells[std::size_t((cell(i, 2) * nc + cell(i, 1)) * nc + cell(i, 0))].push_back(i);
        std::vector<double> wv, rv;
        for (Index i = 0; i < t.n; ++i) {
            const int ci[3] = {cell(i, 0), cell(i, 1), cell(i, 2)};
            std::vector<Index> nb;
            for (int cz = std::max(0, ci[2] - 1); cz <= std::min(nc - 1, ci[2] + 1); ++cz)
                for (int cy = std::max(0, ci[1] - 1); cy <= std::min(nc - 1, ci[1] + 1); ++cy)
                    for (int cx = std::max(0, ci[0] - 1); cx <= std::min(nc - 1, ci[0] + 1); ++cx)
                        for (Index j : cells[std::size_t((cz * nc + cy) * nc + cx)]) {
                            double r2 = 0.0;
                            for (int a = 0; a < D; ++a) r2 += (t.X[a][i] - t.X[a][j]) * (t.X[a][i] - t.X[a][j]);
                            if (j != i && r2 < R * R) nb.push_back(j);
                        }
            std::sort(nb.begin(), nb.end());
            for (Index j : nb) {
                double r2 = 0.0;
                for (int a = 0; a < D; ++a) r2 += (t.X[a][i] - t.X[a][j]) * (t.X[a][i] - t.X[a][j]);
                const double r = std::sqrt(r2);
                t.indices.push_back(std::uint32_t(j));
                wv.push_back(t.V[j] * kernel.d1_over_r(r));
                rv.push_back(r);
                for (int a = 0; a < D; ++a) t.beta[a][i] += wv.back() * (t.X[a][i] - t.X[a][j]);
            }
            t.offsets.push_back(std::int64_t(t.indices.size()));
        }
        t.w.resize(Index(wv.size()));
        t.r.resize(Index(rv.size()));
        for (std::size_t p = 0; p < wv.size(); ++p) t.w[Index(p)] = wv[p], t.r[Index(p)] = rv[p];
        t.grad_rec.resize(k::gradient_record::stride * t.n);
        t.force_rec.resize(k::force_record::stride * t.n);
        k::gradient_record::pack_reference<D>(in<D>(t.X), {0, t.n}, t.grad_rec.data());
        k::gradient_record::pack_positions<D>(in<D>(t.x), {0, t.n}, t.grad_rec.data());
        k::force_record::pack_reference<D>(in<D>(t.X), {0, t.n}, t.force_rec.data());
        k::deformation_gradient<D>(t.pairs(), t.w.data(), t.grad_rec.data(), in<D * D>(t.L), {}, {0, t.n},
                                   out<D * D>(t.F));
        const k::NearlyIncompressibleNeoHookean law{1e6, 2e7};
        if (k::stress<D>(law, in<D * D>(t.F), in<D * D>(t.L), {}, {0, t.n}, out<D * D>(t.Lambda), {},
                         t.force_rec.data()) >= 0)
            std::abort();
        return p;
    }();
    return *lat;
}

Lattice& mutable_lattice() { return const_cast<Lattice&>(lattice()); }

/// Runs body(b, e) over the particles (or `units` other items, the cluster kernels' clusters) on
/// the pool; items = particles, counters per pair.
template <class Body>
void run(benchmark::State& bs, double bytes_per_pair, double record_bytes, double flops_per_pair, Body&& body,
         Index units = -1) {
    const Lattice& t = lattice();
    ThreadPool& tp = pool(int(bs.range(0)));
    for (auto _ : bs) {
        tp.for_ranges(units < 0 ? t.n : units, [&](Index b, Index e) { body(b, e); });
        benchmark::ClobberMemory();
    }
    const double pairs = double(t.offsets.back());
    bs.SetItemsProcessed(std::int64_t(bs.iterations()) * t.n);
    bs.counters["pairs_per_particle"] = pairs / double(t.n);
    bs.counters["bytes_per_pair"] = bytes_per_pair;
    bs.counters["record_bytes_per_pair"] = record_bytes;
    bs.counters["flops_per_pair"] = flops_per_pair;
    bs.counters["bytes_per_second"] =
        benchmark::Counter(double(bs.iterations()) * pairs * bytes_per_pair, benchmark::Counter::kIsRate);
    bs.counters["flops"] = benchmark::Counter(double(bs.iterations()) * pairs * flops_per_pair, benchmark::Counter::kIsRate);
}

void BM_PackGradientPositions(benchmark::State& bs) {
    Lattice& t = mutable_lattice();
    run(bs, 0.0, 0.0, 0.0, [&](Index b, Index e) { k::gradient_record::pack_positions<D>(in<D>(t.x), {b, e}, t.grad_rec.data()); });
}
void BM_DeformationGradient(benchmark::State& bs) {
    Lattice& t = mutable_lattice();
    run(bs, k::PairCost<D>::stream_bytes, k::PairCost<D>::gradient_record_bytes, k::PairCost<D>::gradient_flops, [&](Index b, Index e) {
        k::deformation_gradient<D>(t.pairs(), t.w.data(), t.grad_rec.data(), in<D * D>(t.L), {}, {b, e}, out<D * D>(t.F));
    });
}
void BM_Stress(benchmark::State& bs) {
    Lattice& t = mutable_lattice();
    const k::NearlyIncompressibleNeoHookean law{1e6, 2e7};
    run(bs, 0.0, 0.0, 0.0, [&](Index b, Index e) {
        benchmark::DoNotOptimize(
            k::stress<D>(law, in<D * D>(t.F), in<D * D>(t.L), {}, {b, e}, out<D * D>(t.Lambda), {}, t.force_rec.data()));
    });
}
/// Item 3's fusion as a caller would do it: F, then the stress of the same range while F is in
/// cache, Lambda written straight into the force records (against BM_DeformationGradient +
/// BM_Stress + BM_PackForceStress run apart).
void BM_GradientAndStressFused(benchmark::State& bs) {
    Lattice& t = mutable_lattice();
    const k::NearlyIncompressibleNeoHookean law{1e6, 2e7};
    run(bs, k::PairCost<D>::stream_bytes, k::PairCost<D>::gradient_record_bytes, k::PairCost<D>::gradient_flops,
        [&](Index b, Index e) {
            k::deformation_gradient<D>(t.pairs(), t.w.data(), t.grad_rec.data(), in<D * D>(t.L), {}, {b, e},
                                       out<D * D>(t.F));
            benchmark::DoNotOptimize(k::stress<D>(law, in<D * D>(t.F), in<D * D>(t.L), {}, {b, e},
                                                  out<D * D>(t.Lambda), {}, t.force_rec.data()));
        });
}
void BM_PackForceStress(benchmark::State& bs) {
    Lattice& t = mutable_lattice();
    run(bs, 0.0, 0.0, 0.0, [&](Index b, Index e) { k::force_record::pack_stress<D>(in<D * D>(t.Lambda), {b, e}, t.force_rec.data()); });
}
void BM_InternalForce(benchmark::State& bs) {
    Lattice& t = mutable_lattice();
    run(bs, k::PairCost<D>::stream_bytes, k::PairCost<D>::force_record_bytes, k::PairCost<D>::force_flops, [&](Index b, Index e) {
        k::internal_force<D>(t.pairs(), t.w.data(), t.force_rec.data(), in<D>(t.beta), t.V.data(), {b, e}, out<D>(t.f));
    });
}
/// The cluster lists of the lattice (cluster.hpp), their Dense and Packed weights and fills;
/// build_ms is the lists' build time from the CSR list (one thread).
struct ClusterInputs {
    k::Clusters cl;
    k::ClusterFill fill{};
    AlignedBuffer dense, packed;
    double build_ms = 0.0;
    k::Kernel<D> kernel{k::KernelKind::CubicSpline, 1.31};
};

const ClusterInputs& clusters() {
    static const std::unique_ptr<ClusterInputs> c = [] {
        const Lattice& t = lattice();
        auto p = std::make_unique<ClusterInputs>();
        const auto t0 = std::chrono::steady_clock::now();
        p->cl = k::build_clusters(t.pairs(), t.n);
        p->build_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
        p->fill = k::cluster_fill(t.pairs(), t.n);
        p->dense.resize(k::cluster_size * p->cl.rows());
        p->packed.resize(k::packed_size(t.offsets.back()));
        k::cluster_weights(t.pairs(), t.w.data(), p->cl, k::WeightSource::Dense, p->dense.data());
        k::cluster_weights(t.pairs(), t.w.data(), p->cl, k::WeightSource::Packed, p->packed.data());
        return p;
    }();
    return *c;
}

/// The cluster kernels' weights and their streamed bytes per useful pair: per row its j (4 B)
/// and lane mask (1 B), plus 8 weights (Dense) or the pairs' weights (Packed).
k::ClusterWeights<D> cluster_weights(k::WeightSource s, double& bytes_per_pair) {
    const Lattice& t = lattice();
    const ClusterInputs& c = clusters();
    const double rows = double(c.cl.rows()) / double(t.offsets.back());
    bytes_per_pair = 5.0 * rows + (s == k::WeightSource::Dense ? 64.0 * rows : s == k::WeightSource::Packed ? 8.0 : 0.0);
    return {s, s == k::WeightSource::Dense ? c.dense.data() : c.packed.data(), &c.kernel, t.V.data()};
}

void cluster_counters(benchmark::State& bs, const std::vector<AlignedBuffer>& got, const std::vector<AlignedBuffer>& want) {
    const Lattice& t = lattice();
    const ClusterInputs& c = clusters();
    // Relative to the largest component (interior forces cancel to far below their terms).
    double worst = 0.0, scale = 1e-300;
    for (std::size_t a = 0; a < got.size(); ++a)
        for (Index i = 0; i < t.n; ++i) {
            worst = std::max(worst, std::abs(got[a][i] - want[a][i]));
            scale = std::max(scale, std::abs(want[a][i]));
        }
    worst /= scale;
    bs.counters["fill_j8"] = c.fill.j8;
    bs.counters["fill_j4"] = c.fill.j4;
    bs.counters["fill_rows"] = c.fill.j1;
    bs.counters["rows_per_cluster"] = double(c.cl.rows()) / double(c.cl.clusters);
    bs.counters["list_build_ms"] = c.build_ms;
    bs.counters["max_rel_diff"] = worst;
}

/// F by clusters (issue 18, item 2), against BM_DeformationGradient; max_rel_diff is the
/// difference from the CSR kernel's F.
template <k::WeightSource S>
void BM_DeformationGradientCluster(benchmark::State& bs) {
    Lattice& t = mutable_lattice();
    const ClusterInputs& c = clusters();
    double bytes = 0.0;
    const k::ClusterWeights<D> w = cluster_weights(S, bytes);
    std::vector<AlignedBuffer> F2(D * D, AlignedBuffer(t.n));
    run(bs, bytes, 0.0, k::PairCost<D>::gradient_flops, [&](Index b, Index e) {
        k::cluster_deformation_gradient<D>(c.cl.lists(), w, t.n, t.grad_rec.data(), in<D * D>(t.L), {}, {b, e},
                                           out<D * D>(F2));
    }, c.cl.clusters);
    k::deformation_gradient<D>(t.pairs(), t.w.data(), t.grad_rec.data(), in<D * D>(t.L), {}, {0, t.n}, out<D * D>(t.F));
    cluster_counters(bs, F2, t.F);
}

/// The internal force by clusters, against BM_InternalForce.
template <k::WeightSource S>
void BM_InternalForceCluster(benchmark::State& bs) {
    Lattice& t = mutable_lattice();
    const ClusterInputs& c = clusters();
    double bytes = 0.0;
    const k::ClusterWeights<D> w = cluster_weights(S, bytes);
    std::vector<AlignedBuffer> f2(D, AlignedBuffer(t.n));
    run(bs, bytes, 0.0, k::PairCost<D>::force_flops, [&](Index b, Index e) {
        k::cluster_internal_force<D>(c.cl.lists(), w, t.n, t.force_rec.data(), in<D>(t.beta), t.V.data(), {b, e},
                                     out<D>(f2));
    }, c.cl.clusters);
    k::internal_force<D>(t.pairs(), t.w.data(), t.force_rec.data(), in<D>(t.beta), t.V.data(), {0, t.n}, out<D>(t.f));
    cluster_counters(bs, f2, t.f);
}

/// The stabilized passes' extra inputs on the same lattice: wa per pair, l, Ah, the self term,
/// F^r, P (random, of the sizes the cylinder has) and the three gather records, packed once.
struct StabilizedInputs {
    AlignedBuffer wa;
    std::vector<AlignedBuffer> l, self, Ah, Fr, P;
    AlignedBuffer grad_rec, q_rec, force_rec;
    double eta = 1.0, hc = 1.31;
};

const StabilizedInputs& stabilized_inputs() {
    static const std::unique_ptr<StabilizedInputs> in_ = [] {
        const Lattice& t = lattice();
        auto p = std::make_unique<StabilizedInputs>();
        StabilizedInputs& s = *p;
        std::mt19937 rng(2);
        std::uniform_real_distribution<double> u(-1.0, 1.0);
        s.wa.resize(t.offsets.back());
        for (Index q = 0; q < t.offsets.back(); ++q) s.wa[q] = 0.1 * t.w[q] * (1.0 + 0.1 * u(rng));
        auto field = [&](int comps) { return std::vector<AlignedBuffer>(comps, AlignedBuffer(t.n)); };
        s.l = field(D), s.self = field(D), s.Ah = field(D * D), s.Fr = field(D * D), s.P = field(D * D);
        for (Index i = 0; i < t.n; ++i) {
            for (int a = 0; a < D; ++a) s.l[a][i] = 1.31 * (1.0 + 0.01 * u(rng)), s.self[a][i] = 0.01 * u(rng);
            for (int a = 0; a < D * D; ++a) {
                const double I = a % (D + 1) == 0 ? 1.0 : 0.0;
                s.Ah[a][i] = 0.01 * u(rng);
                s.Fr[a][i] = I + 0.01 * u(rng);
                s.P[a][i] = 1e4 * u(rng);
            }
        }
        s.grad_rec.resize(k::stabilized_gradient_record::stride * t.n);
        s.q_rec.resize(k::stabilized_stress_record::stride * t.n);
        s.force_rec.resize(k::stabilized_force_record::stride * t.n);
        k::stabilized_gradient_record::pack_reference<D>(in<D>(t.X), t.V.data(), {0, t.n}, s.grad_rec.data());
        k::stabilized_gradient_record::pack_positions<D>(in<D>(t.x), {0, t.n}, s.grad_rec.data());
        k::stabilized_gradient_record::pack_increment<D>(in<D * D>(t.F), {0, t.n}, s.grad_rec.data());
        k::stabilized_stress_record::pack_reference<D>(in<D>(t.X), in<D>(s.l), {0, t.n}, s.q_rec.data());
        k::stabilized_stress_record::pack_stress<D>(in<D * D>(s.P), {0, t.n}, s.q_rec.data());
        k::stabilized_force_record::pack_reference<D>(in<D>(t.X), {0, t.n}, s.force_rec.data());
        k::stabilized_stress_factor<D>(t.pairs(), t.w.data(), s.q_rec.data(), in<D>(t.beta), in<D * D>(t.L),
                                       in<D * D>(s.Ah), t.V.data(), s.eta, {0, t.n}, s.force_rec.data());
        return p;
    }();
    return *in_;
}

using SPC = k::StabilizedPairCost;
/// The stabilized F's second pass (its first is BM_DeformationGradient), F = f F^r.
void BM_StabilizedGradient(benchmark::State& bs) {
    Lattice& t = mutable_lattice();
    const StabilizedInputs& s = stabilized_inputs();
    run(bs, SPC::stream_bytes, SPC::gradient_record_bytes, SPC::gradient_flops, [&](Index b, Index e) {
        k::stabilized_gradient<D>(t.pairs(), t.w.data(), s.wa.data(), s.grad_rec.data(), in<D>(s.l), in<D * D>(s.Ah),
                                  in<D * D>(s.Fr), s.eta, s.hc, {b, e}, out<D * D>(t.F));
    });
}
/// The stabilized force's Q pass: Lambda', Gamma into the pass-2 records.
void BM_StabilizedStressFactor(benchmark::State& bs) {
    const Lattice& t = lattice();
    auto& s = const_cast<StabilizedInputs&>(stabilized_inputs());
    run(bs, SPC::q_stream_bytes, SPC::q_record_bytes, SPC::q_flops, [&](Index b, Index e) {
        k::stabilized_stress_factor<D>(t.pairs(), t.w.data(), s.q_rec.data(), in<D>(t.beta), in<D * D>(t.L),
                                       in<D * D>(s.Ah), t.V.data(), s.eta, {b, e}, s.force_rec.data());
    });
}
/// The stabilized force's second pass.
void BM_StabilizedForce(benchmark::State& bs) {
    Lattice& t = mutable_lattice();
    const StabilizedInputs& s = stabilized_inputs();
    run(bs, SPC::stream_bytes, SPC::force_record_bytes, SPC::force_flops, [&](Index b, Index e) {
        k::stabilized_force<D>(t.pairs(), t.w.data(), s.wa.data(), s.force_rec.data(), in<D>(t.beta), in<D>(s.self),
                               t.V.data(), s.eta, s.hc, {b, e}, out<D>(t.f));
    });
}

/// The smoothing kernel's c = W'/r and W'' over the pair distances, xsimd batches (as the
/// corrections use it); items are pairs.
void BM_RadialDerivatives(benchmark::State& bs) {
    const Lattice& t = lattice();
    const k::Kernel<D> kernel(k::KernelKind::CubicSpline, 1.31);
    using batch = xsimd::batch<double>;
    constexpr Index W = Index(batch::size);
    const Index m = t.offsets.back() / W * W;
    static AlignedBuffer c, d2;
    c.resize(m), d2.resize(m);
    ThreadPool& tp = pool(int(bs.range(0)));
    for (auto _ : bs) {
        tp.for_ranges(m / W, [&](Index b, Index e) {
            for (Index q = b * W; q < e * W; q += W) {
                batch cv, dv;
                k::radial_c_d2<D>(kernel, batch::load_aligned(t.r.data() + q), cv, dv);
                cv.store_aligned(c.data() + q);
                dv.store_aligned(d2.data() + q);
            }
        });
        benchmark::ClobberMemory();
    }
    bs.SetItemsProcessed(std::int64_t(bs.iterations()) * m);
    bs.counters["bytes_per_second"] = benchmark::Counter(double(bs.iterations()) * double(m) * 24.0, benchmark::Counter::kIsRate);
}

/// Outputs of the corrections (one set for both benchmarks).
struct CorrectionBuffers {
    std::vector<AlignedBuffer> L, beta, Ah, Lh, self;
    AlignedBuffer w, wa, condition;
};

CorrectionBuffers& correction_buffers() {
    static const std::unique_ptr<CorrectionBuffers> c = [] {
        const Lattice& t = lattice();
        const Index pairs = t.offsets.back();
        auto p = std::make_unique<CorrectionBuffers>();
        p->w.resize(pairs), p->wa.resize(pairs);
        p->L.assign(D * D, AlignedBuffer(t.n)), p->Ah.assign(D * D, AlignedBuffer(t.n));
        p->beta.assign(D, AlignedBuffer(t.n)), p->Lh.assign(D, AlignedBuffer(t.n)), p->self.assign(D, AlignedBuffer(t.n));
        p->condition.resize(t.n);
        return p;
    }();
    return *c;
}

/// The kernel correction of kernels/correction.hpp (with `hessian`, the Hessian correction too)
/// as KernelCorrection runs it at each reference update: w (and wa) per pair, L, beta (and the
/// Hessian terms) per particle. Counters: bytes and flops per pair without the radial formula.
template <bool hessian>
void BM_KernelCorrection(benchmark::State& bs) {
    const Lattice& t = lattice();
    CorrectionBuffers& c = correction_buffers();
    const k::Kernel<D> kernel(k::KernelKind::CubicSpline, 1.31);
    const k::CorrectionOptions o{hessian, 0.5, 1e-8};
    k::CorrectionOutputs<D> res{out<D * D>(c.L), out<D>(c.beta), out<D * D>(c.Ah), out<D>(c.Lh), out<D>(c.self),
                                c.condition.data()};
    using Cost = k::CorrectionPairCost<D>;
    run(bs, Cost::stream_bytes, 8.0 * (D + 1), Cost::gradient_flops + (hessian ? Cost::hessian_flops : 0.0),
        [&](Index b, Index e) {
            k::kernel_correction<D>(kernel, t.pairs(), in<D>(t.X), t.V.data(), o, {b, e}, c.w.data(),
                                    c.wa.data(), res);
        });
}

#if defined(__AVX512F__)
/// Route (b) of issue 9 item 2, measured here only (not in the engine): F by SIMD over 8
/// consecutive particles with SELL-8 padded pair lists (sigma = 1: the lattice's counts are
/// even), the 8 neighbours' gradient records loaded as 8 registers and transposed in registers
/// (20 shuffles per 8 pairs), then 9 FMAs over the lanes. Padding pairs are the particle itself
/// with weight 0. Returns A L per particle like deformation_gradient (total Lagrangian).
struct Sell8 {
    std::vector<std::int64_t> slice;   ///< first padded pair of each slice of 8 particles
    std::vector<std::uint32_t> cols;  ///< [slice][k][lane]
    AlignedBuffer w;
};

const Sell8& sell8() {
    static const std::unique_ptr<Sell8> s = [] {
        const Lattice& t = lattice();
        auto p = std::make_unique<Sell8>();
        std::vector<double> wv;
        p->slice.push_back(0);
        for (Index s0 = 0; s0 < t.n; s0 += 8) {
            std::int64_t len = 0;
            for (Index i = s0; i < std::min(t.n, s0 + 8); ++i) len = std::max(len, t.offsets[i + 1] - t.offsets[i]);
            for (std::int64_t k = 0; k < len; ++k)
                for (Index l = 0; l < 8; ++l) {
                    const Index i = std::min(t.n - 1, s0 + l);
                    const bool real = s0 + l < t.n && k < t.offsets[i + 1] - t.offsets[i];
                    p->cols.push_back(real ? t.indices[std::size_t(t.offsets[i] + k)] : std::uint32_t(i));
                    wv.push_back(real ? t.w[t.offsets[i] + k] : 0.0);
                }
            p->slice.push_back(std::int64_t(p->cols.size()));
        }
        p->w.resize(Index(wv.size()));
        for (std::size_t q = 0; q < wv.size(); ++q) p->w[Index(q)] = wv[q];
        return p;
    }();
    return *s;
}

void sell8_deformation_gradient(const Sell8& s, const double* rec, k::VecIn<D> x, k::VecIn<D> X, k::MatIn<D> L,
                                Index s_begin, Index s_end, Index n, k::MatOut<D> F) {
    const __m512i i_lo = _mm512_set_epi64(13, 12, 5, 4, 9, 8, 1, 0);
    const __m512i i_hi = _mm512_set_epi64(15, 14, 7, 6, 11, 10, 3, 2);
    const __m512i j_lo = _mm512_set_epi64(11, 10, 9, 8, 3, 2, 1, 0);
    const __m512i j_hi = _mm512_set_epi64(15, 14, 13, 12, 7, 6, 5, 4);
    for (Index sl = s_begin; sl < s_end; ++sl) {
        const Index i0 = 8 * sl;
        if (i0 + 8 > n) break;  // the lattice is a multiple of 8 at the default size
        __m512d xi[D], Xi[D], A[D][D];
        for (int a = 0; a < D; ++a) {
            xi[a] = _mm512_loadu_pd(x[a] + i0);
            Xi[a] = _mm512_loadu_pd(X[a] + i0);
            for (int c = 0; c < D; ++c) A[a][c] = _mm512_setzero_pd();
        }
        for (std::int64_t q = s.slice[sl]; q < s.slice[sl + 1]; q += 8) {
            const std::uint32_t* c = s.cols.data() + q;
            __m512d r[8];
            for (int l = 0; l < 8; ++l) r[l] = _mm512_load_pd(rec + 8 * std::int64_t(c[l]));
            // Stage 1: pairs of records interleaved (elements 0,2,4,6 and 1,3,5,7).
            __m512d t[8];
            for (int l = 0; l < 4; ++l) {
                t[2 * l] = _mm512_unpacklo_pd(r[2 * l], r[2 * l + 1]);
                t[2 * l + 1] = _mm512_unpackhi_pd(r[2 * l], r[2 * l + 1]);
            }
            // Stage 2: four records per 256-bit half (u0: el 0|4 of r0-3, u1: 2|6, u2: 1|5; u4.. of r4-7).
            const __m512d u0 = _mm512_permutex2var_pd(t[0], i_lo, t[2]), u1 = _mm512_permutex2var_pd(t[0], i_hi, t[2]);
            const __m512d u2 = _mm512_permutex2var_pd(t[1], i_lo, t[3]);
            const __m512d u4 = _mm512_permutex2var_pd(t[4], i_lo, t[6]), u5 = _mm512_permutex2var_pd(t[4], i_hi, t[6]);
            const __m512d u6 = _mm512_permutex2var_pd(t[5], i_lo, t[7]);
            // Stage 3: rows x0 x1 x2 and X0 X1 X2 of the 8 neighbours.
            const __m512d xr[3] = {_mm512_permutex2var_pd(u0, j_lo, u4), _mm512_permutex2var_pd(u2, j_lo, u6),
                                   _mm512_permutex2var_pd(u1, j_lo, u5)};
            const __m512d Xr[3] = {_mm512_permutex2var_pd(u0, j_hi, u4), _mm512_permutex2var_pd(u2, j_hi, u6),
                                   _mm512_permutex2var_pd(u1, j_hi, u5)};
            const __m512d wq = _mm512_load_pd(s.w.data() + q);
            __m512d dX[D];
            for (int cc = 0; cc < D; ++cc) dX[cc] = _mm512_sub_pd(Xi[cc], Xr[cc]);
            for (int a = 0; a < D; ++a) {
                const __m512d wdx = _mm512_mul_pd(wq, _mm512_sub_pd(xr[a], xi[a]));
                for (int cc = 0; cc < D; ++cc) A[a][cc] = _mm512_fmadd_pd(wdx, dX[cc], A[a][cc]);
            }
        }
        alignas(64) double At[D][D][8];
        for (int a = 0; a < D; ++a)
            for (int cc = 0; cc < D; ++cc) _mm512_store_pd(At[a][cc], A[a][cc]);
        for (int l = 0; l < 8; ++l)
            for (int a = 0; a < D; ++a)
                for (int cc = 0; cc < D; ++cc) {
                    double v = 0.0;
                    for (int m = 0; m < D; ++m) v += At[a][m][l] * L[D * m + cc][i0 + l];
                    F[D * a + cc][i0 + l] = v;
                }
    }
}

/// Route (b) against the engine's kernel; counter max_rel_diff checks that both compute F.
void BM_DeformationGradientSell8(benchmark::State& bs) {
    Lattice& t = mutable_lattice();
    const Sell8& s = sell8();
    std::vector<AlignedBuffer> F2(D * D, AlignedBuffer(t.n));
    const Index slices = Index(s.slice.size()) - 1;
    const double padded = double(s.cols.size());
    run(bs, k::PairCost<D>::stream_bytes * padded / double(t.offsets.back()), k::PairCost<D>::gradient_record_bytes,
        k::PairCost<D>::gradient_flops, [&](Index b, Index e) {
            // ranges of particles -> ranges of whole slices (the pool's grain is a multiple of 8)
            sell8_deformation_gradient(s, t.grad_rec.data(), in<D>(t.x), in<D>(t.X), in<D * D>(t.L), b / 8,
                                       std::min(slices, (e + 7) / 8), t.n, out<D * D>(F2));
        });
    k::deformation_gradient<D>(t.pairs(), t.w.data(), t.grad_rec.data(), in<D * D>(t.L), {}, {0, t.n}, out<D * D>(t.F));
    double worst = 0.0;
    for (Index i = 0; i < t.n / 8 * 8; ++i)
        for (int a = 0; a < D * D; ++a) worst = std::max(worst, std::abs(F2[a][i] - t.F[a][i]) / (1e-300 + std::abs(t.F[a][i]) + 1.0));
    bs.counters["max_rel_diff"] = worst;
    bs.counters["padded_pairs_fraction"] = padded / double(t.offsets.back());
}

/// Compact pair data (issue 9, item 4), measured with a bench-only form of the engine's AVX-512 F
/// kernel: float weights and 16-bit offsets j - i (6 streamed bytes per pair instead of 12), the
/// same records and arithmetic in double. If the kernel were bandwidth-bound this would be up to
/// 2x faster; counter max_rel_diff is the float weights' effect on F.
struct CompactPairs {
    std::vector<float> w;
    std::vector<std::int16_t> rel;
    bool fits = true;  ///< every j - i fits in 16 bits (a Morton order's far octant jumps do not)
};

const CompactPairs& compact_pairs() {
    static const std::unique_ptr<CompactPairs> c = [] {
        const Lattice& t = lattice();
        auto p = std::make_unique<CompactPairs>();
        for (Index i = 0; i < t.n; ++i)
            for (std::int64_t q = t.offsets[i]; q < t.offsets[i + 1]; ++q) {
                const std::int64_t d = std::int64_t(t.indices[std::size_t(q)]) - i;
                p->fits = p->fits && d >= -32768 && d <= 32767;
                p->rel.push_back(std::int16_t(d));
                p->w.push_back(float(t.w[q]));
            }
        return p;
    }();
    return *c;
}

void compact_deformation_gradient(const std::int64_t* offsets, const CompactPairs& c, const double* rec,
                                  k::MatIn<D> L, Index b, Index e, k::MatOut<D> F) {
    constexpr int S = k::gradient_record::stride;
    for (Index i = b; i < e; ++i) {
        const __m512d Ri = _mm512_load_pd(rec + S * i);
        const double* base = rec + S * i;
        __m512d acc[2][D];
        for (int u = 0; u < 2; ++u)
            for (int a = 0; a < D; ++a) acc[u][a] = _mm512_setzero_pd();
        auto pair = [&](std::int64_t q, __m512d* ac) {
            const __m512d d = _mm512_sub_pd(_mm512_load_pd(base + S * std::int64_t(c.rel[std::size_t(q)])), Ri);
            const __m512d wd = _mm512_mul_pd(_mm512_set1_pd(double(c.w[std::size_t(q)])), d);
            for (int a = 0; a < D; ++a)
                ac[a] = _mm512_fmadd_pd(wd, _mm512_permutexvar_pd(_mm512_set1_epi64(4 + a), d), ac[a]);
        };
        std::int64_t q = offsets[i];
        for (; q + 2 <= offsets[i + 1]; q += 2) pair(q, acc[0]), pair(q + 1, acc[1]);
        if (q < offsets[i + 1]) pair(q, acc[0]);
        double A[D][D];
        for (int cc = 0; cc < D; ++cc) {
            alignas(64) double t[8];
            _mm512_store_pd(t, _mm512_add_pd(acc[0][cc], acc[1][cc]));
            for (int a = 0; a < D; ++a) A[a][cc] = -t[a];
        }
        for (int a = 0; a < D; ++a)
            for (int cc = 0; cc < D; ++cc) {
                double v = 0.0;
                for (int m = 0; m < D; ++m) v += A[a][m] * L[D * m + cc][i];
                F[D * a + cc][i] = v;
            }
    }
}

void BM_DeformationGradientCompact(benchmark::State& bs) {
    Lattice& t = mutable_lattice();
    const CompactPairs& c = compact_pairs();
    if (!c.fits) {
        bs.SkipWithError("some neighbour offset j - i does not fit in 16 bits in this particle order");
        return;
    }
    std::vector<AlignedBuffer> F2(D * D, AlignedBuffer(t.n));
    run(bs, sizeof(float) + sizeof(std::int16_t), k::PairCost<D>::gradient_record_bytes, k::PairCost<D>::gradient_flops,
        [&](Index b, Index e) {
            compact_deformation_gradient(t.offsets.data(), c, t.grad_rec.data(), in<D * D>(t.L), b, e, out<D * D>(F2));
        });
    k::deformation_gradient<D>(t.pairs(), t.w.data(), t.grad_rec.data(), in<D * D>(t.L), {}, {0, t.n}, out<D * D>(t.F));
    double worst = 0.0;
    for (Index i = 0; i < t.n; ++i)
        for (int a = 0; a < D * D; ++a) worst = std::max(worst, std::abs(F2[a][i] - t.F[a][i]) / (1e-300 + std::abs(t.F[a][i]) + 1.0));
    bs.counters["max_rel_diff"] = worst;
}
#endif

}  // namespace

#define ULSPH_BENCH(name) BENCHMARK(name)->ArgName("threads")->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime()
ULSPH_BENCH(BM_PackGradientPositions);
ULSPH_BENCH(BM_DeformationGradient);
#if defined(__AVX512F__)
ULSPH_BENCH(BM_DeformationGradientSell8);
ULSPH_BENCH(BM_DeformationGradientCompact);
#endif
#define ULSPH_BENCH_CLUSTER(name)                                                                                 \
    ULSPH_BENCH(name<k::WeightSource::Dense>)->Name(#name "Dense");                                               \
    ULSPH_BENCH(name<k::WeightSource::Packed>)->Name(#name "Packed");                                             \
    ULSPH_BENCH(name<k::WeightSource::OnTheFly>)->Name(#name "OnTheFly")
ULSPH_BENCH_CLUSTER(BM_DeformationGradientCluster);
ULSPH_BENCH(BM_Stress);
ULSPH_BENCH(BM_PackForceStress);
ULSPH_BENCH(BM_GradientAndStressFused);
ULSPH_BENCH(BM_InternalForce);
ULSPH_BENCH_CLUSTER(BM_InternalForceCluster);
ULSPH_BENCH(BM_StabilizedGradient);
ULSPH_BENCH(BM_StabilizedStressFactor);
ULSPH_BENCH(BM_StabilizedForce);
ULSPH_BENCH(BM_RadialDerivatives);
ULSPH_BENCH(BM_KernelCorrection<false>)->Name("BM_KernelCorrection");
ULSPH_BENCH(BM_KernelCorrection<true>)->Name("BM_KernelAndHessianCorrection");
BENCHMARK_MAIN();
