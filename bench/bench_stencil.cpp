// Microbenchmarks of the lattice-stencil kernels (kernels/stencil.hpp, and the stabilized operator
// without updates' of kernels/stabilized_stencil.hpp) from plain arrays: a 3-D
// cube of ULSPH_BENCH_SIDE^3 particles (default 50^3 = 125k) on a perfect lattice in lattice order,
// the cubic spline at h = 1.3 spacing (80 neighbours, 40 half-stencil taps), its stencil built by
// the engine's LatticeStencil, and a small smooth deformation. Ranges go to the engine's thread pool
// as the stages hand them ("threads" = pool size). Items are particles. Counters per particle: the
// streamed bytes (the grid's cells once each, the particle arrays read and written: each grid value
// is reused by the taps from cache), the flops, and their rates bytes_per_second and flops, to set
// against bench_roofline's triad and FMA peak; taps and nonzero components of c_o. The hourglass
// force (formulation.hourglass) twice: the SIMD kernel and its scalar twin of kernels/reference
// (pair by pair from the definition), per particle.
#include "ulsph/kernels/stabilized_stencil.hpp"
#include "ulsph/kernels/stencil.hpp"
#include "ulsph/kernels/stencil_reference.hpp"
#include "ulsph/lattice.hpp"
#include "ulsph/thread_pool.hpp"
#include "ulsph/types.hpp"

#include "bench_support.hpp"

#include <benchmark/benchmark.h>

#include <cmath>
#include <cstdlib>
#include <map>
#include <memory>
#include <vector>

using namespace ulsph;
namespace k = ulsph::kernels;

namespace {

constexpr int D = 3;

struct Cube {
    Index n = 0;
    LatticeStencil<D> stencil;
    std::vector<AlignedBuffer> x, X, beta, L, F, Lambda, f, ugrid, lgrid;
    // The stabilized operator without updates: the Hessian correction's Ah, l, Hself; f0 and its
    // grid; the grids of P, l, Lambda' and Gamma.
    std::vector<AlignedBuffer> Ah, l, self, f0, f0grid, Pgrid, elgrid, lamgrid, gamgrid;
    // The hourglass force: the grids of x and F, the occupancy, c_o per tap.
    std::vector<AlignedBuffer> xgrid, Fgrid;
    AlignedBuffer V, occupied;
    std::vector<double> hc;
    double cells_per_particle = 0.0;
};

using bench::in;
using bench::out;
using bench::pool;

constexpr double eta = 1.5;  // the stabilized cases' (h = 0.1 dx (1, 1, 1))
constexpr double hourglass_modulus = 3.0 * 1e6;  // alpha mu of the hourglass cases

Cube& cube() {
    static const std::unique_ptr<Cube> c = [] {
        auto p = std::make_unique<Cube>();
        Cube& t = *p;
        const char* e = std::getenv("ULSPH_BENCH_SIDE");
        const int side = e ? std::atoi(e) : 50;
        const double dx = 1.0;
        t.n = Index(side) * side * side;
        auto field = [&](int comps, Index n) { return std::vector<AlignedBuffer>(comps, AlignedBuffer(n)); };
        t.x = field(D, t.n), t.X = field(D, t.n), t.beta = field(D, t.n), t.L = field(D * D, t.n);
        t.F = field(D * D, t.n), t.Lambda = field(D * D, t.n), t.f = field(D, t.n);
        t.V.resize(t.n);
        for (Index i = 0; i < t.n; ++i) {
            const Index c3[3] = {i % side, (i / side) % side, i / (Index(side) * side)};
            for (int a = 0; a < D; ++a) {
                t.X[a][i] = dx * double(c3[a]);
                t.x[a][i] = t.X[a][i] * (1.0 + 0.01 * a) + 0.01 * dx * std::sin(0.3 * double(i) + a);
            }
            for (int a = 0; a < D * D; ++a) t.Lambda[a][i] = 1e5 * (1.0 + 0.1 * std::sin(0.7 * double(i) + a));
            t.V[i] = dx * dx * dx;
        }
        Settings s;
        s.spacing = dx;
        s.h_over_dx = 1.3;
        VecView<D, const double> Xv;
        for (int a = 0; a < D; ++a) Xv.c[a] = t.X[a].data();
        t.stencil.build(Xv, t.V.data(), t.n, s);
        const k::Stencil<D> st = t.stencil.view();
        t.ugrid = field(D, st.cells);
        t.lgrid = field(D * D, st.cells);
        t.cells_per_particle = double(st.cells) / double(t.n);
        t.Ah = field(D * D, t.n), t.l = field(D, t.n), t.self = field(D, t.n), t.f0 = field(D * D, t.n);
        t.f0grid = field(D * D, st.cells), t.Pgrid = field(D * D, st.cells), t.elgrid = field(D, st.cells);
        t.lamgrid = field(D * D, st.cells), t.gamgrid = field(D * D, st.cells);
        k::CorrectionOutputs<D> o;
        o.L = out<D * D>(t.L);
        o.beta = out<D>(t.beta);
        o.Ah = out<D * D>(t.Ah);
        o.Lh = out<D>(t.l);
        o.self = out<D>(t.self);
        std::vector<double> cond(std::size_t(t.n));
        o.condition = cond.data();
        // The Hessian correction too (the stabilized cases'; L and beta are the gradient-only ones).
        k::stencil_correction<D>(st, t.stencil.particle_of_cell(), k::CorrectionOptions{true, 0.1 * dx, 1e-8}, {0, t.n},
                                 o, nullptr);
        k::stencil_pack<D>(st, in<D>(t.x).data(), in<D>(t.X).data(), D, {0, t.n}, out<D>(t.ugrid).data());
        k::stencil_pack<D>(st, in<D * D>(t.Lambda).data(), nullptr, D * D, {0, t.n}, out<D * D>(t.lgrid).data());
        k::stencil_pack<D>(st, in<D * D>(t.Lambda).data(), nullptr, D * D, {0, t.n}, out<D * D>(t.Pgrid).data());
        k::stencil_pack<D>(st, in<D>(t.l).data(), nullptr, D, {0, t.n}, out<D>(t.elgrid).data());
        k::stabilized_stencil_increment<D>(st, in<D>(t.ugrid), in<D>(t.beta), in<D * D>(t.L), in<D * D>(t.Ah),
                                           in<D>(t.self), t.V.data(), eta, 0.1 * dx, {0, t.n}, out<D * D>(t.f0),
                                           out<D * D>(t.f0grid), out<D * D>(t.F));
        k::stabilized_stencil_stress_factor<D>(st, in<D * D>(t.Pgrid), in<D>(t.elgrid), in<D>(t.beta), in<D * D>(t.L),
                                               in<D * D>(t.Ah), t.V.data(), eta, {0, t.n}, out<D * D>(t.lamgrid),
                                               out<D * D>(t.gamgrid), {}, {});
        t.xgrid = field(D, st.cells);
        t.Fgrid = field(D * D, st.cells);
        t.occupied.resize(st.cells);
        k::stencil_pack<D>(st, in<D>(t.x).data(), nullptr, D, {0, t.n}, out<D>(t.xgrid).data());
        k::stencil_pack<D>(st, in<D * D>(t.F).data(), nullptr, D * D, {0, t.n}, out<D * D>(t.Fgrid).data());
        k::stencil_occupancy<D>(st, t.stencil.particle_of_cell(), t.occupied.data());
        const k::Kernel<D> kernel(s.kernel, s.smoothing_length());
        for (std::int64_t q = 0; q < st.taps(); ++q)
            t.hc.push_back(hourglass_modulus * st.volume * st.volume * kernel.value(st.r[q]) / (st.r[q] * st.r[q]));
        return p;
    }();
    return *c;
}

template <class Body>
void run(benchmark::State& bs, double bytes_per_particle, double flops_per_particle, Body&& body) {
    Cube& t = cube();
    ThreadPool& tp = pool(int(bs.range(0)));
    for (auto _ : bs) {
        tp.for_ranges(t.n, [&](Index b, Index e) { body(b, e); });
        benchmark::ClobberMemory();
    }
    const double n = double(t.n);
    bs.SetItemsProcessed(std::int64_t(bs.iterations()) * t.n);
    bs.counters["taps"] = double(t.stencil.taps());
    bs.counters["neighbours_per_particle"] = t.stencil.mean_neighbours() > 0 ? t.stencil.mean_neighbours() : 2.0 * double(t.stencil.taps());
    bs.counters["cells_per_particle"] = t.cells_per_particle;
    bs.counters["bytes_per_particle"] = bytes_per_particle;
    bs.counters["flops_per_particle"] = flops_per_particle;
    bs.counters["bytes_per_second"] = benchmark::Counter(double(bs.iterations()) * n * bytes_per_particle, benchmark::Counter::kIsRate);
    bs.counters["flops"] = benchmark::Counter(double(bs.iterations()) * n * flops_per_particle, benchmark::Counter::kIsRate);
}

double nonzero() { return double(cube().stencil.nonzero_components()); }
double taps() { return double(cube().stencil.taps()); }

void BM_StencilPackDisplacement(benchmark::State& bs) {
    Cube& t = cube();
    const k::Stencil<D> st = t.stencil.view();
    // x and X read, u written (a cell per particle in the grid).
    run(bs, 8.0 * 3 * D, D, [&](Index b, Index e) {
        k::stencil_pack<D>(st, in<D>(t.x).data(), in<D>(t.X).data(), D, {b, e}, out<D>(t.ugrid).data());
    });
}
void BM_StencilDeformationGradient(benchmark::State& bs) {
    Cube& t = cube();
    const k::Stencil<D> st = t.stencil.view();
    // The grid of u (its cells), beta and L read, F written; per half-tap D differences and 2 flops
    // per nonzero component and row, then A = acc - u beta^T and F = I + A L.
    const double bytes = 8.0 * (D * t.cells_per_particle + D + D * D + D * D);
    const double flops = D * taps() + 2.0 * D * nonzero() + 2.0 * D * D + 2.0 * D * D * D;
    run(bs, bytes, flops, [&](Index b, Index e) {
        k::stencil_deformation_gradient<D>(st, in<D>(t.ugrid), in<D>(t.beta), in<D * D>(t.L), {}, {b, e},
                                           out<D * D>(t.F));
    });
}
void BM_StencilPackStress(benchmark::State& bs) {
    Cube& t = cube();
    const k::Stencil<D> st = t.stencil.view();
    run(bs, 8.0 * 2 * D * D, 0.0, [&](Index b, Index e) {
        k::stencil_pack<D>(st, in<D * D>(t.Lambda).data(), nullptr, D * D, {b, e}, out<D * D>(t.lgrid).data());
    });
}
void BM_StencilInternalForce(benchmark::State& bs) {
    Cube& t = cube();
    const k::Stencil<D> st = t.stencil.view();
    // Lambda's grid, beta and V read, f written; per half-tap and nonzero component D differences
    // and FMAs, then the sums, the self term and V.
    const double bytes = 8.0 * (D * D * t.cells_per_particle + D + 1 + D);
    const double flops = 3.0 * D * nonzero() + 2.0 * D * D + 2.0 * D;
    run(bs, bytes, flops, [&](Index b, Index e) {
        k::stencil_internal_force<D>(st, in<D * D>(t.lgrid), in<D>(t.beta), t.V.data(), {b, e}, out<D>(t.f));
    });
}

// The stabilized operator without updates (kernels/stabilized_stencil.hpp): its four passes.
void BM_StabilizedStencilIncrement(benchmark::State& bs) {
    Cube& t = cube();
    const k::Stencil<D> st = t.stencil.view();
    // u's grid, beta, L, Ah, Hself and V read; f0 (particles and grid) and F written.
    const double bytes = 8.0 * (D * t.cells_per_particle + 2 * D + 2 * D * D + 1 + 3 * D * D);
    run(bs, bytes, k::StabilizedStencilCost<D>::increment_flops(taps(), nonzero()), [&](Index b, Index e) {
        k::stabilized_stencil_increment<D>(st, in<D>(t.ugrid), in<D>(t.beta), in<D * D>(t.L), in<D * D>(t.Ah),
                                           in<D>(t.self), t.V.data(), eta, 0.1, {b, e}, out<D * D>(t.f0),
                                           out<D * D>(t.f0grid), out<D * D>(t.F));
    });
}
void BM_StabilizedStencilGradient(benchmark::State& bs) {
    Cube& t = cube();
    const k::Stencil<D> st = t.stencil.view();
    // f0's grid, beta and l read, F read and written (in place: each run adds the same term again).
    const double bytes = 8.0 * (D * D * t.cells_per_particle + 2 * D + 2 * D * D);
    run(bs, bytes, k::StabilizedStencilCost<D>::gradient_flops(taps(), nonzero()), [&](Index b, Index e) {
        k::stabilized_stencil_gradient<D>(st, in<D * D>(t.f0grid), in<D>(t.beta), in<D>(t.l), eta, {b, e},
                                          out<D * D>(t.F));
    });
}
void BM_StabilizedStencilStressFactor(benchmark::State& bs) {
    Cube& t = cube();
    const k::Stencil<D> st = t.stencil.view();
    // The grids of P and l, beta, L, Ah and V read; the grids of Lambda' and Gamma written.
    const double bytes = 8.0 * ((D * D + D) * t.cells_per_particle + D + 2 * D * D + 1 + 2 * D * D);
    run(bs, bytes, k::StabilizedStencilCost<D>::stress_factor_flops(taps(), nonzero()), [&](Index b, Index e) {
        k::stabilized_stencil_stress_factor<D>(st, in<D * D>(t.Pgrid), in<D>(t.elgrid), in<D>(t.beta), in<D * D>(t.L),
                                               in<D * D>(t.Ah), t.V.data(), eta, {b, e}, out<D * D>(t.lamgrid),
                                               out<D * D>(t.gamgrid), {}, {});
    });
}
void BM_StabilizedStencilForce(benchmark::State& bs) {
    Cube& t = cube();
    const k::Stencil<D> st = t.stencil.view();
    // The grids of Lambda', Gamma and P, beta, Hself and V read; f written.
    const double bytes = 8.0 * (3 * D * D * t.cells_per_particle + 2 * D + 1 + D);
    run(bs, bytes, k::StabilizedStencilCost<D>::force_flops(taps(), nonzero()), [&](Index b, Index e) {
        k::stabilized_stencil_force<D>(st, in<D * D>(t.lamgrid), in<D * D>(t.gamgrid), in<D * D>(t.Pgrid), in<D>(t.beta),
                                       in<D>(t.self), t.V.data(), eta, 0.1, {b, e}, out<D>(t.f));
    });
}

// The hourglass force (kernels/stencil.hpp): per neighbour (both halves) x_j and F_j from their
// grids and the occupancy, D + D*D + 1 loads, and about 3 D + 2 D nonzero + 12 flops (the
// difference, |x_ij|^2, 1/2 F_j X_ij, gamma . x_ij, the inverse and its two Newton steps, the
// sum); f read and written.
double hourglass_flops() {
    const double pairs = 2.0 * taps(), nz = 2.0 * nonzero();
    return pairs * (3.0 * D + 12.0) + 2.0 * D * nz;
}
void BM_StencilHourglassForce(benchmark::State& bs) {
    Cube& t = cube();
    const k::Stencil<D> st = t.stencil.view();
    const double bytes = 8.0 * ((D + D * D + 1) * t.cells_per_particle + 2 * D);
    run(bs, bytes, hourglass_flops(), [&](Index b, Index e) {
        k::stencil_hourglass_force<D>(st, t.occupied.data(), t.hc.data(), in<D>(t.xgrid), in<D * D>(t.Fgrid), {b, e},
                                      out<D>(t.f), {});
    });
}
void BM_StencilHourglassForceScalar(benchmark::State& bs) {
    Cube& t = cube();
    const k::Stencil<D> st = t.stencil.view();
    const k::Kernel<D> kernel(k::KernelKind::CubicSpline, 1.3);  // the cube's (h = 1.3 dx, dx = 1)
    const double bytes = 8.0 * ((D + D * D) * t.cells_per_particle + 2 * D);
    run(bs, bytes, hourglass_flops(), [&](Index b, Index e) {
        const auto f = out<D>(t.f);
        for (Index i = b; i < e; ++i) {
            const auto v = k::reference::stencil_hourglass_force<D>(st, t.stencil.particle_of_cell(), kernel,
                                                                    hourglass_modulus, in<D>(t.x), in<D * D>(t.F), i);
            for (int a = 0; a < D; ++a) f[a][i] += v[a];
        }
    });
}

}  // namespace

#define ULSPH_BENCH(name) BENCHMARK(name)->ArgName("threads")->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime()
ULSPH_BENCH(BM_StencilPackDisplacement);
ULSPH_BENCH(BM_StencilDeformationGradient);
ULSPH_BENCH(BM_StencilPackStress);
ULSPH_BENCH(BM_StencilInternalForce);
ULSPH_BENCH(BM_StabilizedStencilIncrement);
ULSPH_BENCH(BM_StabilizedStencilGradient);
ULSPH_BENCH(BM_StabilizedStencilStressFactor);
ULSPH_BENCH(BM_StabilizedStencilForce);
ULSPH_BENCH(BM_StencilHourglassForce);
ULSPH_BENCH(BM_StencilHourglassForceScalar);
BENCHMARK_MAIN();
