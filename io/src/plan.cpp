#include "ulsph/plan.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <fstream>
#include <limits>
#include <numbers>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

namespace ulsph {
namespace {

/// Volume of the unit ball in D dimensions.
double unit_ball(int D) { return D == 2 ? std::numbers::pi : 4.0 / 3.0 * std::numbers::pi; }

std::string num(double v, int precision = 3) {
    std::ostringstream s;
    s.precision(precision);
    s << v;
    return s.str();
}

/// Particles along the longest axis and in total, as the scene's builder lays them out
/// (scenes.cpp), computed in floating point so that absurd spacings cannot overflow.
struct Count {
    double axis = 0.0;
    double particles = 0.0;
    /// The body's bounding box in lattice spacings along each axis (the third is 1 in 2-D).
    std::array<double, 3> extent{1.0, 1.0, 1.0};
};

/// Lattice points i dx, j dx (|i|, |j| <= n) strictly inside radius R, counted column by column.
double disc_points(double R, double dx) {
    const double n = std::ceil(R / dx);
    if (n > 1e6) return std::numbers::pi * R * R / (dx * dx);
    const double R2 = R * R * (1.0 - 1e-12);
    double count = 0.0;
    for (double i = -n; i <= n; i += 1.0) {
        const double rem = R2 - i * dx * i * dx;
        if (rem <= 0.0) continue;
        count += 2.0 * (std::ceil(std::sqrt(rem) / dx) - 1.0) + 1.0;
    }
    return count;
}

Count count_particles(const SceneConfig& c) {
    const double dx = c.settings.spacing;
    const auto n = [dx](double length) { return std::round(length / dx); };
    Count k;
    if (c.kind == "bending_cylinder") {
        const double R = c.param("radius"), L = c.param("length");
        k.axis = std::max(std::ceil(R / dx), n(L));
        k.particles = disc_points(R, dx) * n(L);
        k.extent = {2.0 * std::ceil(R / dx), 2.0 * std::ceil(R / dx), n(L)};
    } else if (c.kind == "rubber_ring") {
        const double Ro = c.param("outer_radius"), Ri = c.param("inner_radius");
        k.axis = std::ceil(Ro / dx);
        k.particles = Ri < Ro ? std::numbers::pi * (Ro * Ro - Ri * Ri) / (dx * dx) : 0.0;
        k.extent = {2.0 * std::ceil(Ro / dx), 2.0 * std::ceil(Ro / dx), 1.0};
    } else if (c.kind == "punch") {
        const double nx = n(c.param("width")), ny = n(c.param("height"));
        const double planes = c.param("symmetry_planes");
        const double ex = planes < 2.0 ? 2.0 * nx + 1.0 : nx + 1.0, ey = planes < 1.0 ? 2.0 * ny + 1.0 : ny + 1.0;
        k.axis = std::max(ex, ey);
        k.particles = ex * ey;
        k.extent = {ex, ey, 1.0};
    } else if (c.kind == "oscillating_plate") {
        const double nl = n(c.param("length")), nc = n(c.param("clamp_length")), ny = n(c.param("thickness"));
        k.axis = nl + nc;
        k.particles = ny * (nl + nc);
        k.extent = {nl + nc, ny, 1.0};
    } else if (c.kind == "twisting_column") {
        const double ns = n(c.param("side")), nz = n(c.param("length"));
        k.axis = std::max(ns, nz);
        k.particles = ns * ns * nz;
        k.extent = {ns, ns, nz};
    } else {
        throw std::logic_error("plan_run: no particle count for scene kind '" + c.kind + "'");
    }
    return k;
}

/// Peak resident memory per particle and per neighbour pair (bytes), measured with
/// /usr/bin/time -f %M on the cylinder (3-D, dx = 0.03 and 0.04 m, h_over_dx 1.0 to 1.6) and
/// the punch (2-D, dx = 0.1 mm, h_over_dx 1.0 and 2.0), frames on, and rounded up. The
/// updated and stabilized forms keep Verlet candidates, a copy of the initial lists and
/// per-pair scratch, hence their larger per-pair cost.
struct MemoryModel {
    double base = 16e6;
    double per_particle = 0.0;
    double per_pair = 0.0;
};

/// A total Lagrangian run on a lattice (the stencil loops) stores no pair data: its per-particle
/// figure holds the fields, the stencil's grids (the bounding box's cells with a margin: 1.6 per
/// particle for the cylinder) and the frame buffers, measured on the cylinder (dx = 0.02 and
/// 0.03 m: 1010 and 880 bytes above the base) and the punch (dx = 0.05 mm: 620). The stabilized
/// operator without updates on the stencil also keeps the Hessian correction's fields and the
/// grids of f0, P, l, Lambda' and Gamma: measured on the cylinder (dx = 0.04, 0.03 and 0.02 m:
/// 1390, 1650 and 1725 bytes above the base, the set-up's peak) and the punch (dx = 0.05 mm: 880).
MemoryModel memory_model(int D, Formulation f, bool stencil) {
    MemoryModel m;
    const bool total = f == Formulation::Total;
    if (stencil) {
        if (total) m.per_particle = D == 3 ? 1200.0 : 800.0;
        else m.per_particle = D == 3 ? 1900.0 : 1000.0;
        return m;
    }
    m.per_pair = total ? 48.0 : 180.0;
    if (D == 3) m.per_particle = total ? 1500.0 : f == Formulation::Updated ? 3400.0 : 4200.0;
    else m.per_particle = total ? 600.0 : 1300.0;
    return m;
}

/// Bytes of one frame per particle on disk (compressed appended VTU), rounded up from the
/// cylinder's measured value (summary.json "bytes_per_particle_frame").
constexpr double frame_bytes_per_particle = 60.0;

double read_number(const std::string& file) {
    std::ifstream in(file);
    std::string s;
    if (!(in >> s) || s == "max") return 0.0;
    try {
        return std::stod(s);
    } catch (const std::exception&) {
        return 0.0;
    }
}

std::string where(const SceneConfig& c, const std::string& key) { return c.file.string() + ": key '" + key + "'"; }

/// The fit of the run-time model (docs/PERFORMANCE.md, "The run estimate"), ns per neighbour pair
/// on one core: each step, and each reference update (divided by update_every in the estimate).
/// Without updates the updated form's step costs what TL's does (measured: 2.73 against 2.92 ns
/// in 3-D, 5.49 against 5.15-5.56 in 2-D), so it shares TL's figure.
struct ModelFit {
    double tl_step[2];        ///< 2-D, 3-D
    double ul_update[2];
    double stab_step[2];      ///< the paper's Hessian difference
    double stab_update[2];
    double quadratic_step;    ///< factors of the quadratic Hessian difference (2-D rings only)
    double quadratic_update;
    double speedup_per_thread;  ///< assumed, beyond the first
};
constexpr ModelFit fit{{3.9, 2.9}, {17.0, 12.0}, {10.5, 8.1}, {27.0, 23.0}, 2.0, 7.0, 0.8};

/// A distributed run (comm/): the parts are a recursive coordinate bisection of the body's cells
/// (comm/partition.hpp), modelled here on its bounding box with the particles spread evenly over
/// it: each box is cut across its longest extent in the ratio of its ranks. A part's ghosts are the
/// lattice layers within the ghosts' reach (the support radius, (1 + 1/4) of it for the updated
/// family) beyond each face of its box inside the body, floor(reach / dx) of them. The largest
/// part with its ghosts, its own particles up to 5% more than an equal share (the partition
/// balances pairs to a cell, and a part near the surface has fewer per particle; measured at most
/// 1.1% more on 4 and 8 ranks of every shipped scene), holds the largest rank's
/// memory: the one-process model on its particles, with MPI's own memory. A cut goes through a
/// layer of cells (the support radius thick), which it splits by rows: each face cut so has a
/// step across the box (on the widest of the other axes, an upper bound), whose ghosts are
/// added: the layers within reach of its side (as many lattice rows as a cell holds) and those
/// around its convex edge (lattice points within reach of the edge beyond both of its faces).
/// No rank holds anything of the whole body.
void distributed_share(RunEstimate& e, const Count& k, const SceneConfig& c, const MemoryModel& m) {
    const int P = e.processes, D = c.dimension;
    const double reach = (c.settings.formulation == Formulation::Total ? 1.0 : 1.25) * 2.0 * c.settings.h_over_dx;
    const double layers = std::floor(reach - 1e-9);
    const double cell = 2.0 * c.settings.h_over_dx;  // the cell edge (the support radius), in lattice spacings
    double edge = 0.0;  // lattice points per unit length around a convex edge, beyond both faces
    for (double i = 1.0; i < reach; i += 1.0)
        for (double j = 1.0; i * i + j * j < reach * reach; j += 1.0) edge += 1.0;
    const double step = layers * std::ceil(cell) + edge;  // a step's ghosts per unit of its width
    const double box_volume = k.extent[0] * k.extent[1] * k.extent[2];
    const double density = box_volume > 0.0 ? e.particles / box_volume : 0.0;  // particles per lattice cell
    double largest = 0.0, ghosts_of_largest = 0.0;
    struct Box {
        std::array<double, 3> lo, hi;
        int ranks;
    };
    std::vector<Box> open{{{0.0, 0.0, 0.0}, k.extent, P}};
    while (!open.empty()) {
        Box b = open.back();
        open.pop_back();
        if (b.ranks == 1) {
            double own = density, ghosts = 0.0;
            for (int a = 0; a < 3; ++a) own *= b.hi[a] - b.lo[a];
            for (int a = 0; a < D; ++a) {
                double face = density * layers, widest = 1.0;
                for (int q = 0; q < D; ++q)
                    if (q != a) face *= b.hi[q] - b.lo[q];
                // The step of a face cut through a layer: one cell thick, across the widest other axis.
                for (int q = 0; q < D; ++q)
                    if (q != a && D == 3) widest = std::max(widest, b.hi[q] - b.lo[q]);
                face += density * step * widest;
                ghosts += (b.lo[a] > 0.0 ? face : 0.0) + (b.hi[a] < k.extent[a] ? face : 0.0);
            }
            if (own + ghosts > largest + ghosts_of_largest) largest = own, ghosts_of_largest = ghosts;
            continue;
        }
        int axis = 0;
        for (int a = 1; a < D; ++a)
            if (b.hi[a] - b.lo[a] >= b.hi[axis] - b.lo[axis]) axis = a;
        const int below = b.ranks / 2;
        const double cut = b.lo[axis] + (b.hi[axis] - b.lo[axis]) * below / b.ranks;
        Box lower = b, upper = b;
        lower.hi[axis] = cut, lower.ranks = below;
        upper.lo[axis] = cut, upper.ranks = b.ranks - below;
        open.push_back(lower);
        open.push_back(upper);
    }
    const double own = std::min(e.particles, std::ceil(1.05 * largest));
    e.rank_ghosts = std::max(0.0, std::min(e.particles - own, std::ceil(ghosts_of_largest)));
    e.rank_particles = own + e.rank_ghosts;
    e.rank_pairs = e.pairs / P;
    const double part = e.rank_particles * (m.per_particle + e.neighbours * m.per_pair);
    constexpr double mpi_base = 10e6;  // Open MPI's libraries and buffers: measured 9 MB per rank
    e.other_rank_bytes = m.base + mpi_base + part;
    e.bytes = e.other_rank_bytes;
}

std::string on_ranks(const RunEstimate& e) {
    const std::string t = std::to_string(e.threads) + " thread" + (e.threads == 1 ? "" : "s");
    return e.processes > 1 ? std::to_string(e.processes) + " ranks of " + t + " each" : t;
}

}  // namespace

/// The run-time model: one core's CPU time per neighbour pair (the interior lattice count,
/// RunEstimate::pairs) per step, fitted to the scenes' runs at one thread on calibration_cpu
/// (tools/estimate_calibration). It takes in the per-particle work, the output rows, the frames
/// and, through the reference updates' share, the neighbour rebuilds and the stabilized form's
/// power iterations. 2-D pairs cost more than 3-D ones: a 2-D particle has 20 interior neighbours
/// against 80, so its per-particle work weighs more per pair.
PairCost pair_cost(int D, Formulation f, HessianForm h) {
    const int d = D == 3 ? 1 : 0;
    PairCost c;
    if (f == Formulation::Stabilized) {
        const bool quadratic = h == HessianForm::Quadratic;
        c.step_ns = fit.stab_step[d] * (quadratic ? fit.quadratic_step : 1.0);
        c.update_ns = fit.stab_update[d] * (quadratic ? fit.quadratic_update : 1.0);
    } else {
        c.step_ns = fit.tl_step[d];
        c.update_ns = f == Formulation::Updated ? fit.ul_update[d] : 0.0;
    }
    return c;
}

double pair_step_ns(const PairCost& c, int update_every) {
    return c.step_ns + (update_every > 0 ? c.update_ns / update_every : 0.0);
}

double thread_speedup(int threads) { return 1.0 + fit.speedup_per_thread * std::max(0, threads - 1); }

double lattice_neighbours(int D, double h_over_dx) {
    const double r = 2.0 * h_over_dx;  // support radius in spacings
    if (!(r > 0.0)) return 0.0;
    if (r > 40.0) return unit_ball(D) * std::pow(r, D) - 1.0;
    const int m = static_cast<int>(std::ceil(r));
    const double r2 = r * r;
    double count = 0.0;
    for (int i = -m; i <= m; ++i)
        for (int j = -m; j <= m; ++j) {
            if (D == 2) {
                count += (i * i + j * j < r2) ? 1.0 : 0.0;
                continue;
            }
            for (int k = -m; k <= m; ++k) count += (i * i + j * j + k * k < r2) ? 1.0 : 0.0;
        }
    return count - 1.0;
}

std::pair<double, double> neighbour_range(int D) {
    return D == 2 ? std::pair<double, double>{8.0, 300.0} : std::pair<double, double>{26.0, 1500.0};
}

double available_memory_bytes() {
    double avail = 0.0;
    std::ifstream in("/proc/meminfo");
    std::string key;
    double value;
    std::string unit;
    while (in >> key >> value) {
        std::getline(in, unit);
        if (key == "MemAvailable:") {
            avail = value * 1024.0;
            break;
        }
    }
    // A cgroup (v2, then v1) may allow less than the machine has.
    double limit = read_number("/sys/fs/cgroup/memory.max");
    double used = read_number("/sys/fs/cgroup/memory.current");
    if (!(limit > 0.0)) {
        limit = read_number("/sys/fs/cgroup/memory/memory.limit_in_bytes");
        used = read_number("/sys/fs/cgroup/memory/memory.usage_in_bytes");
    }
    if (limit > 0.0 && limit < 1e18) {
        const double room = std::max(0.0, limit - used);
        avail = avail > 0.0 ? std::min(avail, room) : room;
    }
    return avail;
}

int resolved_threads(int threads) {
    if (threads > 0) return threads;
    const int hw = static_cast<int>(std::thread::hardware_concurrency());
    return hw > 0 ? hw : 1;
}

std::string format_bytes(double b) {
    if (!std::isfinite(b)) return "unlimited";
    const char* units[] = {"bytes", "kB", "MB", "GB", "TB", "PB"};
    int u = 0;
    while (b >= 1000.0 && u < 5) {
        b /= 1000.0;
        ++u;
    }
    return num(b, u == 0 ? 6 : 3) + " " + units[u];
}

std::string RunEstimate::describe() const {
    std::ostringstream s;
    if (processes > 1)
        s << "estimate per rank: " << num(particles) << " particles on " << processes << " ranks, the largest rank "
          << num(rank_particles) << " with " << num(rank_ghosts) << " ghosts, " << num(rank_pairs) << " of the "
          << num(pairs) << " neighbour pairs, memory " << format_bytes(bytes) << " per rank (limit "
          << format_bytes(memory_limit) << " per rank, " << memory_limit_source << "), ";
    else
        s << "estimate: " << num(particles) << " particles, " << num(pairs) << " neighbour pairs, memory "
          << format_bytes(bytes) << " (limit " << format_bytes(memory_limit) << ", " << memory_limit_source << "), ";
    s << num(steps) << " steps of dt = " << num(dt, 4) << " s, about ";
    const double w = wall_seconds;
    if (w < 120.0) s << num(std::ceil(w), 3) << " s";
    else if (w < 7200.0) s << num(std::round(w / 60.0), 3) << " min";
    else s << num(w / 3600.0, 3) << " h";
    s << " on " << on_ranks(*this) << " (assumes " << num(pair_step_ns, 2)
      << " ns per neighbour pair per step on one core for " << cost_basis << ", measured on " << calibration_cpu;
    if (threads > 1) s << "; " << threads << " threads at " << num(speedup, 2) << "x";
    s << ")";
    return s.str();
}

RunEstimate plan_run(const SceneConfig& c, const RunLimits& limits, const WarningThresholds& thresholds) {
    const Settings& s = c.settings;
    const int D = c.dimension;
    RunEstimate e;
    e.threads = resolved_threads(limits.threads);

    // Neighbours: the corrected gradient needs the full first shell; beyond the upper bound a
    // step costs hundreds of pair operations per particle for no gain in accuracy.
    e.neighbours = lattice_neighbours(D, s.h_over_dx);
    const auto [lo, hi] = neighbour_range(D);
    if (e.neighbours < lo || e.neighbours > hi) {
        const double h_lo = std::sqrt(double(D)) / 2.0;
        const double h_hi = 0.5 * std::pow((hi + 1.0) / unit_ball(D), 1.0 / D);
        throw SceneError(where(c, "discretization.h_over_dx") + ": " + num(s.h_over_dx) + " gives " +
                         num(e.neighbours) + " neighbours per interior particle in " + std::to_string(D) +
                         "-D; expected " + num(lo) + " to " + num(hi) + " (h_over_dx above " + num(h_lo) +
                         " and up to about " + num(h_hi) + "; the default is 1.3)");
    }

    const Count k = count_particles(c);
    e.particles = k.particles;
    if (k.axis > 2147483647.0 || e.particles > 2147483647.0)
        throw SceneError(where(c, "discretization.spacing") + ": " + num(s.spacing) + " m gives " +
                         num(std::max(k.axis, e.particles)) +
                         " particles, more than the 2^31 - 1 that 32-bit neighbour indices address; raise it");
    e.pairs = e.particles * e.neighbours;
    // The scene builders lay out lattices, so the stencil runs unless the positions are jittered
    // (resolve_pair_loops decides on the body itself).
    if (s.pair_loops == PairLoops::Stencil && c.jitter > 0.0)
        throw SceneError(where(c, "discretization.pair_loops") +
                         ": \"stencil\" needs the particles on the lattice, and discretization.jitter = " +
                         num(c.jitter) + " moves them off it (use \"auto\" or \"csr\")");
    e.stencil = stencil_formulation(s) && s.pair_loops != PairLoops::Csr && c.jitter == 0.0;
    const MemoryModel m = memory_model(D, s.formulation, e.stencil);
    e.bytes = m.base + e.particles * m.per_particle + e.pairs * m.per_pair;
    e.processes = std::max(1, limits.processes);
    const bool distributed = e.processes > 1;
    if (distributed) distributed_share(e, k, c, m);
    const int share = distributed ? std::max(1, limits.processes_per_host) : 1;  // ranks sharing a host
    if (limits.max_memory_bytes > 0.0) {
        e.memory_limit = limits.max_memory_bytes;
        e.memory_limit_source = "set by --max-memory";
    } else {
        const double avail = limits.available_memory >= 0.0 ? limits.available_memory : available_memory_bytes();
        e.memory_limit = avail > 0.0 ? 0.8 * avail / share : std::numeric_limits<double>::infinity();
        e.memory_limit_source = avail <= 0.0 ? "available memory unknown, so no limit without --max-memory"
                                : share > 1  ? "80% of the available " + format_bytes(avail) + " shared by " +
                                                  std::to_string(share) + " ranks on a host"
                                             : "80% of the available " + format_bytes(avail);
    }
    if (e.bytes > e.memory_limit && distributed)
        throw SceneError(where(c, "discretization.spacing") + ": the run needs about " + format_bytes(e.bytes) +
                         " per rank on the largest of " + std::to_string(e.processes) + " ranks (it holds " +
                         num(e.rank_particles) + " of the " + num(e.particles) +
                         " particles with its ghosts), above the limit of " +
                         format_bytes(e.memory_limit) + " per rank (" + e.memory_limit_source +
                         "); raise discretization.spacing (now " + num(s.spacing) +
                         " m) or pass --max-memory with a larger size (a limit per rank)");
    if (e.bytes > e.memory_limit)
        throw SceneError(where(c, "discretization.spacing") + ": the run needs about " + format_bytes(e.bytes) +
                         " (" + num(e.particles) + " particles, " + num(e.pairs) + " neighbour pairs), above the limit of " +
                         format_bytes(e.memory_limit) + " (" + e.memory_limit_source + "); raise discretization.spacing (now " +
                         num(s.spacing) + " m) or pass --max-memory with a larger size");

    e.dt = s.time_step();
    e.courant = e.dt * s.material.wave_speed() / s.spacing;
    e.steps = std::ceil(c.end_time / e.dt - 1e-9);
    const std::string step_key = s.dt ? "discretization.dt" : "discretization.cfl";
    e.pair_step_ns = pair_step_ns(pair_cost(D, s.formulation, s.hessian), s.update_every);
    e.cost_basis = std::string(s.formulation == Formulation::Total     ? "TL"
                               : s.formulation == Formulation::Updated ? "UL"
                               : s.hessian == HessianForm::Quadratic   ? "stabilized UL (quadratic Hessian)"
                                                                       : "stabilized UL") +
                   " in " + std::to_string(D) + "-D" +
                   (s.formulation == Formulation::Total ? ""
                    : s.update_every > 0                ? ", updates every " + std::to_string(s.update_every) + " steps"
                                                        : ", no updates");
    e.speedup = thread_speedup(e.threads);
    e.outputs = std::min(e.steps, std::floor(c.end_time / c.output_every)) + 2.0;
    // Several processes: the largest one's share of the pairs each step.
    const double pair_steps = distributed ? e.rank_pairs * e.steps : e.pairs * e.steps;
    e.wall_seconds = pair_steps * e.pair_step_ns * 1e-9 / e.speedup;
    const double hours = e.wall_seconds / 3600.0;
    if (!(e.steps < 1e12) || hours > limits.max_wall_hours)
        throw SceneError(where(c, step_key) + ": the run needs " + num(e.steps) + " steps of dt = " + num(e.dt) +
                         " s to scene.end_time = " + num(c.end_time) + " s for " + num(e.particles) +
                         " particles: about " + num(hours) + " hours on " +
                         (distributed ? on_ranks(e) : std::to_string(e.threads) + " threads") +
                         ", above the limit of " + num(limits.max_wall_hours) + " h; raise " + step_key +
                         " or discretization.spacing, shorten scene.end_time, or pass --max-hours");
    if (hours > thresholds.long_run_hours)
        e.warnings.push_back("estimated wall time about " + num(hours) + " h (" + num(e.steps) + " steps x " +
                             num(e.particles) + " particles on " +
                             (distributed ? on_ranks(e) : std::to_string(e.threads) + " threads") + ")");
    if (s.dt && e.courant > thresholds.courant)
        e.warnings.push_back("discretization.dt = " + num(*s.dt) + " s is " + num(e.courant) +
                             " times dx / c = " + num(s.spacing / s.material.wave_speed()) +
                             " s, above the stability limit (Courant number " + num(thresholds.courant) +
                             "): the run will likely go unstable");
    e.frame_bytes = c.write_frames ? e.outputs * e.particles * frame_bytes_per_particle : 0.0;
    return e;
}

}  // namespace ulsph
