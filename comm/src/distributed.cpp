#include "ulsph/comm/distributed.hpp"
#include "ulsph/lattice.hpp"

#include "particles.hpp"
#include "ulsph/comm/transport.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <ctime>
#include <limits>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <utility>

#if defined(__GLIBC__)
#include <malloc.h>
#endif

namespace ulsph::comm {

std::string distributed_unavailable(const Settings& s) {
    if (s.formulation != Formulation::Total && s.reference == ReferenceKind::Filtered)
        return "the filtered reference (formulation.reference = \"filtered\") is not distributed yet: its update "
               "filters positions over the old neighbours, which no exchange carries";
    if (s.formulation == Formulation::Stabilized && s.hourglass > 0.0)
        return "formulation.hourglass on the stabilized operator is not distributed yet: its term's plain corrected "
               "gradient is a stage's own array, which no exchange carries (TL's hourglass force is distributed)";
    return "";
}

namespace {

/// Returns the heap's free pages to the system (glibc): the set-up's transient particles and
/// neighbour lists leave holes that would otherwise stay resident.
void release_free_memory() {
#if defined(__GLIBC__)
    malloc_trim(0);
#endif
}

/// Blocks of a megabyte and more are mapped on their own (glibc), so that freeing one returns it
/// to the system. glibc otherwise raises that threshold to the largest block freed so far: the
/// set-up's transient lists and particles (tens of MB) would then make every later large array
/// come from the heap, where the solver's own transients stay resident after they are freed and
/// add to the rank's peak (measured: 84 MB against 79 MB on the largest of 4 ranks of the 128k
/// cylinder). Steps allocate no arrays that large, so the speed is unchanged. Process-wide.
void map_large_blocks() {
#if defined(__GLIBC__)
    mallopt(M_MMAP_THRESHOLD, 1 << 20);
#endif
}

double cpu_seconds() {
    timespec t{};
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
    return static_cast<double>(t.tv_sec) + 1e-9 * static_cast<double>(t.tv_nsec);
}

/// Every rank's values of one array, concatenated in rank order, on every rank.
template <class T>
std::vector<T> gather_all(const Communicator& comm, const std::vector<T>& mine) {
    static_assert(std::is_trivially_copyable_v<T>);
    const std::vector<char> bytes = comm.allgather_bytes(mine.data(), mine.size() * sizeof(T));
    std::vector<T> out(bytes.size() / sizeof(T));
    std::memcpy(static_cast<void*>(out.data()), bytes.data(), bytes.size());
    return out;
}

/// The cell grid of the particles' bounding box over every rank (min and max reductions), cells
/// of `cell` (the engine's order: ParticleOrder).
template <int D>
ParticleOrder<D> global_grid(const Communicator& comm, const std::vector<Vec<D>>& points, Index n, double cell) {
    std::array<double, D> lo, hi;
    lo.fill(std::numeric_limits<double>::infinity());
    hi.fill(-std::numeric_limits<double>::infinity());
    for (const Vec<D>& p : points)
        for (int a = 0; a < D; ++a) lo[a] = std::min(lo[a], p[a]), hi[a] = std::max(hi[a], p[a]);
    for (int a = 0; a < D; ++a) lo[a] = comm.min(lo[a]), hi[a] = comm.max(hi[a]);
    return ParticleOrder<D>(lo, hi, n, cell);
}

template <int D>
Cell cell_of(const ParticleOrder<D>& grid, const Vec<D>& p) {
    const auto c = grid.cell(p);
    Cell out{0, 0, 0};
    for (int a = 0; a < D; ++a) out[static_cast<std::size_t>(a)] = c[static_cast<std::size_t>(a)];
    return out;
}

template <int D>
std::array<Index, 3> dims_of(const ParticleOrder<D>& grid) {
    std::array<Index, 3> d{1, 1, 1};
    for (int a = 0; a < D; ++a) d[static_cast<std::size_t>(a)] = grid.dims()[static_cast<std::size_t>(a)];
    return d;
}

}  // namespace

template <int D>
struct DistributedSolver<D>::Impl {
    std::optional<ParticleOrder<D>> order;  ///< the engine's order of the whole body (by X)
    int tag = 1000;                         ///< the next tag of a migration's messages
    int threads = 1;
    std::vector<Vec<D>> symmetry;  ///< the symmetry sets' normals
    std::vector<RigidShape<D>> shapes;
    std::vector<std::uint64_t> flags;  ///< the part's particles' constraints (Particles::flags)
    std::vector<Vec<D>> x_part;        ///< the own particles' positions when the part was made
    detail::Part<D> part;              ///< a part made, until installed
    std::unique_ptr<ThreadPool> pool;  ///< before the solver exists (then its own)

    detail::PartContext<D> context(const Communicator& comm, const Settings& s, bool updated) {
        const double r = s.support_radius();
        return {comm, *order, r, updated ? (1.0 + DistributedSolver<D>::ghost_skin) * r : r, &tag,
                s.pair_loops != PairLoops::Stencil};
    }
};

/// discretization.pair_loops for the whole body, found together (every rank the same answer, the
/// one resolve_pair_loops gives one process): the body is a lattice if every volume is the same
/// and every coordinate is on the lattice of the whole body's lowest corner to within 4 units in
/// the last place of the axis's largest coordinate (as lattice_cells); with the stencil, the
/// order's keys are the lattice order's.
template <int D>
PairLoops resolve_distributed(const Communicator& comm, const Settings& s, const std::vector<Vec<D>>& X,
                              const std::vector<double>& V, Index n, ParticleOrder<D>& order) {
    if (s.pair_loops == PairLoops::Csr || !stencil_formulation(s)) return decide_pair_loops<D>(s, "", {}, {}, n);
    std::array<double, D> lo, hi;
    lo.fill(std::numeric_limits<double>::infinity());
    hi.fill(-std::numeric_limits<double>::infinity());
    for (const Vec<D>& p : X)
        for (int a = 0; a < D; ++a) lo[a] = std::min(lo[a], p[a]), hi[a] = std::max(hi[a], p[a]);
    double vmin = std::numeric_limits<double>::infinity(), vmax = -vmin;
    for (double v : V) vmin = std::min(vmin, v), vmax = std::max(vmax, v);
    for (int a = 0; a < D; ++a) lo[a] = comm.min(lo[a]), hi[a] = comm.max(hi[a]);
    vmin = comm.min(vmin), vmax = comm.max(vmax);
    std::string why;
    std::array<std::int64_t, D> extent{};
    if (n == 0) why = "no particles";
    else if (vmin != vmax) why = "the volumes range from " + std::to_string(vmin) + " to " + std::to_string(vmax) +
                                 " (the stencil needs equal volumes)";
    double off = 0.0;  // the largest distance off the lattice, in units of its tolerance
    for (int a = 0; a < D && why.empty(); ++a) {
        const double tol = 4.0 * std::numeric_limits<double>::epsilon() * std::max(std::abs(lo[a]), std::abs(hi[a]));
        const double cells = std::round((hi[a] - lo[a]) / s.spacing) + 1.0;
        if (cells > 1e9) why = "the lattice would have more than 1e9 cells along an axis";
        extent[static_cast<std::size_t>(a)] = static_cast<std::int64_t>(cells);
        for (const Vec<D>& p : X) {
            const double k = std::round((p[a] - lo[a]) / s.spacing);
            const double d = std::abs(p[a] - (lo[a] + k * s.spacing));
            if (!(d <= tol)) off = std::max(off, std::isfinite(d) ? d / s.spacing : 1e300);
        }
    }
    if (why.empty() && (off = comm.max(off)) > 0.0)
        why = "a particle is " + std::to_string(off) + " dx off the lattice of spacing " + std::to_string(s.spacing);
    // The longest axis slowest, the rows along the lowest other axis (as lattice_cells).
    std::array<int, D> axis{};
    int longest = D - 1;
    for (int a = 0; a < D; ++a)
        if (hi[a] - lo[a] > hi[longest] - lo[longest]) longest = a;
    for (int a = 0, g = 0; a < D; ++a)
        if (a != longest) axis[static_cast<std::size_t>(g++)] = a;
    axis[D - 1] = longest;
    const PairLoops loops = decide_pair_loops<D>(s, why, extent, axis, n);
    if (loops == PairLoops::Stencil) order.use_lattice(lo, s.spacing, axis, extent);
    return loops;
}

template <int D>
DistributedSolver<D>::DistributedSolver(const Body<D>& body, const Settings& settings, Communicator comm, int threads)
    : settings_(settings), dist_(std::make_unique<MpiDistribution>(comm)), impl_(std::make_unique<Impl>()) {
    // This rank's share: a slice of the body's indices (the particles then go to their parts).
    body.validate();
    const Index n = body.size(), r = comm.rank(), R = comm.size();
    const Index b = n * r / R, e = n * (r + 1) / R;
    Body<D> share;
    std::vector<Index> index;
    std::vector<Index> local(static_cast<std::size_t>(n), -1);
    for (Index k = b; k < e; ++k) {
        local[static_cast<std::size_t>(k)] = k - b;
        index.push_back(k);
        share.position.push_back(body.position[static_cast<std::size_t>(k)]);
        if (!body.velocity.empty()) share.velocity.push_back(body.velocity[static_cast<std::size_t>(k)]);
        share.volume.push_back(body.volume[static_cast<std::size_t>(k)]);
        if (!body.mass.empty()) share.mass.push_back(body.mass[static_cast<std::size_t>(k)]);
    }
    auto mine = [&](const std::vector<Index>& list) {
        std::vector<Index> out;
        for (Index k : list)
            if (local[static_cast<std::size_t>(k)] >= 0) out.push_back(local[static_cast<std::size_t>(k)]);
        return out;
    };
    share.fixed = mine(body.fixed);
    for (const auto& s : body.symmetry) share.symmetry.push_back({mine(s.particles), s.normal});
    share.shapes = body.shapes;
    setup(share, std::move(index), threads);
}

template <int D>
DistributedSolver<D>::DistributedSolver(const Body<D>& share, std::vector<Index> index, const Settings& settings,
                                        Communicator comm, int threads, const ShareSource<D>& source)
    : settings_(settings), dist_(std::make_unique<MpiDistribution>(comm)), impl_(std::make_unique<Impl>()) {
    setup(share, std::move(index), threads, source);
}

template <int D>
DistributedSolver<D>::DistributedSolver(const ShareSource<D>& source, const Settings& settings, Communicator comm,
                                        int threads)
    : settings_(settings), dist_(std::make_unique<MpiDistribution>(comm)), impl_(std::make_unique<Impl>()) {
    // Every R-th particle from the rank's number on (one pass of the builder, no count first):
    // each particle on one rank, the shares within one particle of each other.
    Body<D> share;
    std::vector<Index> index;
    const Index r = comm.rank(), R = comm.size();
    source([r, R](Index k, const Vec<D>&) { return k % R == r; }, share, index);
    setup(share, std::move(index), threads, source, &share);
}

namespace {

/// A share's particles, each with what it carries (its owner `me` for now).
template <int D>
detail::Particles<D> particles_of(const Body<D>& share, std::vector<Index> index, double density, int me) {
    detail::Particles<D> p;
    const std::size_t m = share.position.size();
    p.index = std::move(index);
    p.owner.assign(m, me);
    p.flags.assign(m, 0);
    for (Index k : share.fixed) p.flags[static_cast<std::size_t>(k)] |= 1u;
    for (std::size_t s = 0; s < share.symmetry.size(); ++s)
        for (Index k : share.symmetry[s].particles) p.flags[static_cast<std::size_t>(k)] |= std::uint64_t(1) << (s + 1);
    p.volume = share.volume;
    for (std::size_t k = 0; k < m; ++k) p.mass.push_back(share.mass.empty() ? density * share.volume[k] : share.mass[k]);
    p.X = share.position;
    p.x = share.position;
    p.v = share.velocity.empty() ? std::vector<Vec<D>>(m, Vec<D>::Zero()) : share.velocity;
    return p;
}

}  // namespace

template <int D>
void DistributedSolver<D>::setup(const Body<D>& share, std::vector<Index> index, int threads, const ShareSource<D>& source,
                                 Body<D>* spent) {
    const auto t0 = std::chrono::steady_clock::now();
    const double cpu0 = cpu_seconds();
    map_large_blocks();
    const Communicator& comm = dist_->communicator();
    settings_.validate();
    if (const std::string why = distributed_unavailable(settings_); !why.empty()) throw std::invalid_argument("distributed runs: " + why);
    if (!share.position.empty()) share.validate();
    if (index.size() != share.position.size())
        throw std::invalid_argument("distributed runs: " + std::to_string(index.size()) + " body indices for a share of " +
                                    std::to_string(share.position.size()) + " particles");
    std::vector<std::int64_t> count{static_cast<std::int64_t>(share.position.size())};
    comm.sum(std::span<std::int64_t>(count));
    n_ = count[0];
    const std::vector<Index> sets = gather_all(comm, std::vector<Index>{static_cast<Index>(share.symmetry.size())});
    for (Index k : sets)
        if (k != static_cast<Index>(share.symmetry.size()))
            throw std::invalid_argument("distributed runs: every process must give the same number of symmetry sets "
                                        "(their particles may differ)");
    if (share.symmetry.size() > 52) throw std::invalid_argument("distributed runs: more than 52 symmetry sets");
    impl_->threads = threads;
    for (const auto& s : share.symmetry) impl_->symmetry.push_back(s.normal);
    impl_->shapes = share.shapes;
    impl_->pool = std::make_unique<ThreadPool>(threads);

    // The share as particles, by their place in the whole body.
    const int me = comm.rank();
    const std::size_t m = share.position.size();
    detail::Particles<D> mine = particles_of(share, std::move(index), settings_.material.density, me);
    if (spent) *spent = Body<D>{};  // `share` is empty from here on
    for (Index k : mine.index)
        if (k < 0 || k >= n_)
            throw std::invalid_argument("distributed runs: body index " + std::to_string(k) + " outside 0.." +
                                        std::to_string(n_ - 1));

    // The engine's order of the whole body, then a first cut by particle counts.
    impl_->order.emplace(global_grid<D>(comm, mine.X, n_, settings_.support_radius()));
    // The pair loops one process would run on the whole body, and its order: every part runs them.
    settings_.pair_loops = resolve_distributed<D>(comm, settings_, mine.X, mine.volume, n_, *impl_->order);
    // The stabilized stencil has no reference updates: its part, like TL's, is kept for the run.
    const bool updated = settings_.formulation != Formulation::Total && settings_.pair_loops != PairLoops::Stencil;
    const auto c = impl_->context(comm, settings_, updated);
    std::vector<Cell> cells(m);
    for (std::size_t k = 0; k < m; ++k) cells[k] = cell_of<D>(*impl_->order, mine.X[k]);
    const RankSum sum = [&comm](std::span<std::int64_t> v) { comm.sum(v); };
    partition_ = bisect(D, dims_of<D>(*impl_->order), cells, std::vector<std::int64_t>(m, 1), comm.size(), sum);
    if (source) {
        // The share's builder makes this rank's box of cells and two cells around it (the ghosts'
        // reach is at most 1.25 cells): the own particles and every candidate ghost, built here
        // in place of moving them; each one's owner is the partition's.
        mine = detail::Particles<D>{};
        const auto& box = partition_.boxes[static_cast<std::size_t>(me)];
        const ParticleOrder<D>& order = *impl_->order;
        Body<D> near_body;
        std::vector<Index> near_index;
        source(
            [&](Index, const Vec<D>& x) {
                const Cell q = cell_of<D>(order, x);
                for (int a = 0; a < D; ++a)
                    if (q[static_cast<std::size_t>(a)] < box[0][a] - 2 || q[static_cast<std::size_t>(a)] >= box[1][a] + 2) return false;
                return true;
            },
            near_body, near_index);
        detail::Particles<D> near = particles_of(near_body, std::move(near_index), settings_.material.density, me);
        near_body = Body<D>{};
        std::vector<std::size_t> own_k, ghost_k;
        for (std::size_t k = 0; k < near.size(); ++k) {
            near.owner[k] = partition_.owner(cell_of<D>(order, near.X[k]));
            (near.owner[k] == me ? own_k : ghost_k).push_back(k);
        }
        impl_->part = detail::make_part<D>(c, near.subset(own_k), near.subset(ghost_k), *impl_->pool, impl_->symmetry,
                                           impl_->shapes, rebalance_particle_cost_);
    } else {
        std::vector<int> owners(m);
        for (std::size_t k = 0; k < m; ++k) owners[k] = partition_.owner(cells[k]);
        detail::Particles<D> own = detail::migrate<D>(c, mine, owners);
        mine = detail::Particles<D>{};
        detail::Particles<D> near = detail::candidates<D>(c, own);
        impl_->part = detail::make_part<D>(c, std::move(own), std::move(near), *impl_->pool, impl_->symmetry,
                                           impl_->shapes, rebalance_particle_cost_);
    }
    // Then by the exact loads (neighbour pairs and a cost per particle), once, if it gains.
    {
        const auto& p = impl_->part;
        std::vector<double> total(static_cast<std::size_t>(comm.size()), 0.0);
        double mine_load = 0.0;
        for (std::int64_t l : p.loads) mine_load += static_cast<double>(l);
        const std::vector<double> loads = gather_all(comm, std::vector<double>{mine_load});
        balance_ = comm::balance(loads);
        if (balance_.imbalance() > rebalance_threshold_) {
            std::vector<Cell> own_cells;
            std::vector<std::size_t> own_k;
            for (const IndexRange& rng : p.info.owned)
                for (Index k = rng.begin; k < rng.end; ++k) {
                    own_k.push_back(static_cast<std::size_t>(k));
                    own_cells.push_back(cell_of<D>(*impl_->order, p.held.X[static_cast<std::size_t>(k)]));
                }
            Partition cut = bisect(D, dims_of<D>(*impl_->order), own_cells, p.loads, comm.size(), sum);
            std::vector<std::int64_t> per(static_cast<std::size_t>(comm.size()), 0);
            std::vector<int> to(own_cells.size());
            for (std::size_t k = 0; k < own_cells.size(); ++k)
                to[k] = cut.owner(own_cells[k]), per[static_cast<std::size_t>(to[k])] += p.loads[k];
            comm.sum(std::span<std::int64_t>(per));
            std::vector<double> cut_loads(per.begin(), per.end());
            const Balance b = comm::balance(cut_loads);
            if (b.imbalance() < balance_.imbalance() - rebalance_gain_) {
                detail::Particles<D> held = p.held.subset(own_k);
                detail::Particles<D> moved = detail::migrate<D>(c, held, to);
                held = detail::Particles<D>{};
                impl_->part = detail::Part<D>{};
                detail::Particles<D> near = detail::candidates<D>(c, moved);
                impl_->part = detail::make_part<D>(c, std::move(moved), std::move(near), *impl_->pool, impl_->symmetry,
                                                   impl_->shapes, rebalance_particle_cost_);
                partition_ = std::move(cut);
                balance_ = b;
            }
        }
    }
    release_free_memory();  // the set-up's particles and lists go back before the solver allocates
    install(false);
    impl_->pool.reset();
    setup_seconds_ = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    setup_cpu_seconds_ = cpu_seconds() - cpu0;
}

template <int D>
void DistributedSolver<D>::install(bool at_update) {
    detail::Part<D> part = std::move(impl_->part);
    impl_->part = detail::Part<D>{};
    part.info.distribution = dist_.get();
    dist_->set_plan(std::move(part.plan));
    // What a re-partition needs of the part that the solver does not keep (the updated family only).
    impl_->flags.clear();
    impl_->x_part.clear();
    if (settings_.formulation != Formulation::Total && settings_.pair_loops != PairLoops::Stencil) {
        impl_->flags = part.held.flags;
        for (const IndexRange& r : part.info.owned)
            for (Index k = r.begin; k < r.end; ++k) impl_->x_part.push_back(part.held.x[static_cast<std::size_t>(k)]);
    }
    if (!at_update) {
        part.held = detail::Particles<D>{};  // what the body does not give is for re-partitions only
        solver_ = std::make_unique<Solver<D>>(std::move(part.body), settings_, impl_->threads, std::move(part.info));
        return;
    }
    const detail::Particles<D>& h = part.held;
    solver_->repart(part.body, std::move(part.info), [&](State<D>& fresh, std::array<std::vector<double>, D>& pv) {
        const auto X = fresh.particles.vec(Field::InitialPosition);
        const auto F = fresh.particles.mat(Field::DefGrad);
        for (Index k = 0; k < fresh.n; ++k) {
            const auto q = static_cast<std::size_t>(k);
            X.set(k, h.X[q]);
            F.set(k, h.F[q]);
            if (h.with_force) fresh.particles.vec(Field::ExternalForce).set(k, h.force[q]);
        }
        if (h.with_power)
            for (int a = 0; a < D; ++a) {
                auto& p = pv[static_cast<std::size_t>(a)];
                p.resize(static_cast<std::size_t>(fresh.n));
                for (Index k = 0; k < fresh.n; ++k) p[static_cast<std::size_t>(k)] = h.power[static_cast<std::size_t>(k)][a];
            }
    });
}

namespace {

/// The own particles of a part with what they carry at a re-partition (F with the old reference,
/// the external force and the bound's power vector when the solver has them).
template <int D>
detail::Particles<D> own_particles(const Solver<D>& s, const std::vector<std::uint64_t>& flags, int me) {
    const State<D>& st = s.state();
    const auto& ps = st.particles;
    detail::Particles<D> p;
    p.with_F = true;
    p.with_force = ps.has(Field::ExternalForce);
    p.with_power = !s.power_vector()[0].empty();
    for (const IndexRange& r : st.owned)
        for (Index k = r.begin; k < r.end; ++k) {
            const auto q = static_cast<std::size_t>(k);
            p.index.push_back(st.original_id[q]);
            p.owner.push_back(me);
            p.flags.push_back(flags[q]);
            p.volume.push_back(ps.scalar(Field::Volume)[k]);
            p.mass.push_back(ps.scalar(Field::Mass)[k]);
            p.X.push_back(ps.vec(Field::InitialPosition).get(k));
            p.x.push_back(ps.vec(Field::Position).get(k));
            p.v.push_back(ps.vec(Field::Velocity).get(k));
            p.F.push_back(ps.mat(Field::DefGrad).get(k));
            if (p.with_force) p.force.push_back(ps.vec(Field::ExternalForce).get(k));
            if (p.with_power) {
                Vec<D> w;
                for (int a = 0; a < D; ++a) w[a] = s.power_vector()[static_cast<std::size_t>(a)][q];
                p.power.push_back(w);
            }
        }
    return p;
}

}  // namespace

template <int D>
void DistributedSolver<D>::reference_update() {
    // F with the old reference is evaluated for the own particles; the new reference is x. The
    // part's ghosts reach wide_radius() = (1 + ghost_skin) support radii from its own particles
    // as they were when it was made: while no particle has moved more than half the skin since,
    // every new neighbour of an own particle is in the part, and the Update phase runs on it as
    // on one process. Otherwise each rank makes its part anew around the moved particles.
    const auto t0 = std::chrono::steady_clock::now();
    Solver<D>& s = *solver_;
    s.begin_update();
    const State<D>& st = s.state();
    const auto x = st.particles.vec(Field::Position);
    double moved = 0.0;
    std::size_t k = 0;
    for (const IndexRange& r : st.owned)
        for (Index i = r.begin; i < r.end; ++i, ++k) moved = std::max(moved, (x.get(i) - impl_->x_part[k]).squaredNorm());
    moved = dist_->communicator().max(std::sqrt(moved));
    if (moved <= 0.5 * ghost_skin * settings_.support_radius()) {
        s.run_update_phase();
        ++kept_parts_;
    } else {
        const auto c = impl_->context(dist_->communicator(), settings_, true);
        detail::Particles<D> own = own_particles<D>(s, impl_->flags, dist_->communicator().rank());
        detail::Particles<D> near = detail::candidates<D>(c, own);
        impl_->part = detail::make_part<D>(c, std::move(own), std::move(near), s.pool(), impl_->symmetry,
                                           impl_->shapes, rebalance_particle_cost_);
        install(true);
    }
    ++repartitions_;
    if (rebalance()) ++rebalances_;
    s.end_update();
    repartition_seconds_ += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

template <int D>
bool DistributedSolver<D>::rebalance() {
    // The own particles' loads (neighbour pairs of the new reference and a cost per particle); a
    // new cut of the body where it is now when the imbalance has passed the threshold and the
    // cut gains enough.
    const Communicator& comm = dist_->communicator();
    Solver<D>& s = *solver_;
    const State<D>& st = s.state();
    std::vector<std::int64_t> loads;
    std::vector<Vec<D>> where;
    for (const IndexRange& r : st.owned)
        for (Index i = r.begin; i < r.end; ++i) {
            loads.push_back(st.neighbours.end(i) - st.neighbours.begin(i) + static_cast<std::int64_t>(rebalance_particle_cost_));
            where.push_back(st.particles.vec(Field::Position).get(i));
        }
    double mine = 0.0;
    for (std::int64_t l : loads) mine += static_cast<double>(l);
    balance_ = comm::balance(gather_all(comm, std::vector<double>{mine}));
    worst_imbalance_ = std::max(worst_imbalance_, balance_.imbalance());
    if (!(balance_.imbalance() > rebalance_threshold_)) return false;
    const ParticleOrder<D> grid = global_grid<D>(comm, where, n_, settings_.support_radius());
    std::vector<Cell> cells(where.size());
    for (std::size_t k = 0; k < where.size(); ++k) cells[k] = cell_of<D>(grid, where[k]);
    const RankSum sum = [&comm](std::span<std::int64_t> v) { comm.sum(v); };
    Partition cut = bisect(D, dims_of<D>(grid), cells, loads, comm.size(), sum);
    std::vector<int> to(cells.size());
    std::vector<std::int64_t> per(static_cast<std::size_t>(comm.size()), 0);
    for (std::size_t k = 0; k < cells.size(); ++k) to[k] = cut.owner(cells[k]), per[static_cast<std::size_t>(to[k])] += loads[k];
    comm.sum(std::span<std::int64_t>(per));
    const Balance b = comm::balance(std::vector<double>(per.begin(), per.end()));
    // Only a cut better by rebalance_gain: cells of the support radius may allow no better one.
    if (!(b.imbalance() < balance_.imbalance() - rebalance_gain_)) return false;
    const auto c = impl_->context(comm, settings_, true);
    detail::Particles<D> moved = detail::migrate<D>(c, own_particles<D>(s, impl_->flags, comm.rank()), to);
    detail::Particles<D> near = detail::candidates<D>(c, moved);
    impl_->part = detail::make_part<D>(c, std::move(moved), std::move(near), s.pool(), impl_->symmetry,
                                       impl_->shapes, rebalance_particle_cost_);
    install(true);
    partition_ = std::move(cut);
    balance_ = b;
    return true;
}

template <int D>
DistributedSolver<D>::~DistributedSolver() = default;

template <int D>
void DistributedSolver<D>::evaluate() {
    if (solver_->update_due()) reference_update();
    solver_->evaluate();
}

template <int D>
void DistributedSolver<D>::step() {
    evaluate();
    solver_->step();
}

template <int D>
void DistributedSolver<D>::advance(std::int64_t steps) {
    if (steps < 0) throw std::invalid_argument("advance: " + std::to_string(steps) + " steps (expected 0 or more)");
    for (std::int64_t k = 0; k < steps; ++k) step();
    evaluate();
}

template <int D>
void DistributedSolver<D>::advance_to(double t) {
    if (!std::isfinite(t)) throw std::invalid_argument("advance_to: the time must be finite");
    evaluate();
    while (solver_->time() < t - 1e-9 * solver_->dt()) {
        step();
        evaluate();
    }
}

template <int D>
std::vector<Index> DistributedSolver<D>::own_counts() const {
    return gather_all(dist_->communicator(), std::vector<Index>{solver_->state().own_count()});
}

template <int D>
std::unique_ptr<DistributedSolver<D>> DistributedSolver<D>::from_parts(const Body<D>& mine, const Settings& settings,
                                                                       Communicator comm, int threads) {
    mine.validate();
    const std::vector<Index> counts = gather_all(comm, std::vector<Index>{mine.size()});
    Index offset = 0;
    for (int r = 0; r < comm.rank(); ++r) offset += counts[static_cast<std::size_t>(r)];
    const int velocities = static_cast<int>(comm.max(mine.velocity.empty() ? 0.0 : 1.0));
    const int masses = static_cast<int>(comm.max(mine.mass.empty() ? 0.0 : 1.0));
    if ((velocities && mine.velocity.empty()) || (masses && mine.mass.empty()))
        throw std::invalid_argument("DistributedSolver::from_parts: some processes give velocities or masses and "
                                    "this one does not: give them on every process or on none");
    std::vector<Index> index(static_cast<std::size_t>(mine.size()));
    for (Index k = 0; k < mine.size(); ++k) index[static_cast<std::size_t>(k)] = offset + k;
    std::unique_ptr<DistributedSolver> s(new DistributedSolver(mine, std::move(index), settings, comm, threads));
    s->host_counts_ = counts;
    return s;
}

namespace {

/// The rank whose from_parts share held body index k (shares in rank order).
int host_of(const std::vector<Index>& offsets, Index k) {
    return static_cast<int>(std::upper_bound(offsets.begin(), offsets.end(), k) - offsets.begin()) - 1;
}

}  // namespace

template <int D>
std::vector<double> DistributedSolver<D>::read_mine(Quantity q) {
    if (host_counts_.empty()) throw std::logic_error("read_mine: this solver was not made by from_parts");
    const Communicator& comm = dist_->communicator();
    std::vector<Index> offsets(host_counts_.size(), 0);
    for (std::size_t r = 1; r < offsets.size(); ++r) offsets[r] = offsets[r - 1] + host_counts_[r - 1];
    Solver<D>& s = *solver_;
    const int nc = quantity_components(q, D);
    std::vector<double> values(static_cast<std::size_t>(s.size() * nc));
    s.read(q, values);
    // Each own particle's values to the rank that gave it (its body index names it).
    const State<D>& st = s.state();
    std::vector<std::vector<double>> out(static_cast<std::size_t>(comm.size()));
    const Index here = offsets[static_cast<std::size_t>(comm.rank())];
    std::vector<double> result(static_cast<std::size_t>(host_counts_[static_cast<std::size_t>(comm.rank())] * nc));
    for (const IndexRange& r : st.owned)
        for (Index k = r.begin; k < r.end; ++k) {
            const Index b = st.original_id[static_cast<std::size_t>(k)];
            const int h = host_of(offsets, b);
            const double* v = values.data() + k * nc;
            if (h == comm.rank()) {
                std::copy(v, v + nc, result.data() + (b - here) * nc);
                continue;
            }
            auto& m = out[static_cast<std::size_t>(h)];
            m.push_back(static_cast<double>(b));
            m.insert(m.end(), v, v + nc);
        }
    std::vector<Outgoing> msgs;
    for (int r = 0; r < comm.size(); ++r)
        if (!out[static_cast<std::size_t>(r)].empty()) msgs.push_back({r, out[static_cast<std::size_t>(r)]});
    std::vector<Incoming> in;
    exchange(comm, msgs, in, Receive::Any, impl_->tag++);
    for (const Incoming& m : in)
        for (std::size_t at = 0; at + 1 + static_cast<std::size_t>(nc) <= m.data.size(); at += 1 + static_cast<std::size_t>(nc)) {
            const auto b = static_cast<Index>(m.data[at]);
            std::copy(m.data.begin() + static_cast<std::ptrdiff_t>(at + 1),
                      m.data.begin() + static_cast<std::ptrdiff_t>(at + 1 + static_cast<std::size_t>(nc)),
                      result.begin() + static_cast<std::ptrdiff_t>((b - here) * nc));
        }
    return result;
}

template <int D>
void DistributedSolver<D>::set_external_force_mine(std::span<const double> forces) {
    if (host_counts_.empty()) throw std::logic_error("set_external_force_mine: this solver was not made by from_parts");
    const Communicator& comm = dist_->communicator();
    const Index mine = host_counts_[static_cast<std::size_t>(comm.rank())];
    if (forces.size() != static_cast<std::size_t>(mine * D))
        throw std::invalid_argument("set_external_force: " + std::to_string(forces.size()) + " values for " +
                                    std::to_string(mine) + " particles (" + std::to_string(D) + " each)");
    std::vector<Index> offsets(host_counts_.size(), 0);
    for (std::size_t r = 1; r < offsets.size(); ++r) offsets[r] = offsets[r - 1] + host_counts_[r - 1];
    const Index here = offsets[static_cast<std::size_t>(comm.rank())];
    Solver<D>& s = *solver_;
    const State<D>& st = s.state();
    // Each rank asks the ranks that gave its own particles for their forces, and answers in turn.
    std::vector<std::vector<double>> ask(static_cast<std::size_t>(comm.size()));
    std::vector<double> local(static_cast<std::size_t>(s.size() * D), 0.0);
    for (const IndexRange& r : st.owned)
        for (Index k = r.begin; k < r.end; ++k) {
            const Index b = st.original_id[static_cast<std::size_t>(k)];
            const int h = host_of(offsets, b);
            if (h == comm.rank())
                std::copy(forces.begin() + (b - here) * D, forces.begin() + (b - here + 1) * D, local.begin() + k * D);
            else
                ask[static_cast<std::size_t>(h)].push_back(static_cast<double>(b));
        }
    std::vector<Outgoing> msgs;
    std::vector<Incoming> replies;
    for (int r = 0; r < comm.size(); ++r)
        if (!ask[static_cast<std::size_t>(r)].empty()) {
            msgs.push_back({r, ask[static_cast<std::size_t>(r)]});
            replies.push_back({r, std::vector<double>(ask[static_cast<std::size_t>(r)].size() * D)});
        }
    std::vector<Incoming> asked;
    exchange(comm, msgs, asked, Receive::Any, impl_->tag++);
    std::vector<std::vector<double>> answers(asked.size());
    std::vector<Outgoing> back;
    for (std::size_t q = 0; q < asked.size(); ++q) {
        for (double b : asked[q].data) {
            const auto o = static_cast<std::size_t>((static_cast<Index>(b) - here) * D);
            answers[q].insert(answers[q].end(), forces.begin() + static_cast<std::ptrdiff_t>(o),
                              forces.begin() + static_cast<std::ptrdiff_t>(o + D));
        }
        back.push_back({asked[q].rank, answers[q]});
    }
    exchange(comm, back, replies, Receive::Sized, impl_->tag++);
    for (const Incoming& rep : replies) {
        const auto& keys = ask[static_cast<std::size_t>(rep.rank)];
        std::size_t j = 0;
        for (const IndexRange& r : st.owned)
            for (Index k = r.begin; k < r.end; ++k) {
                const Index b = st.original_id[static_cast<std::size_t>(k)];
                if (j < keys.size() && static_cast<Index>(keys[j]) == b) {
                    std::copy(rep.data.begin() + static_cast<std::ptrdiff_t>(j * D),
                              rep.data.begin() + static_cast<std::ptrdiff_t>((j + 1) * D), local.begin() + k * D);
                    ++j;
                }
            }
    }
    s.set_external_force(local);
}

template <int D>
std::vector<double> DistributedSolver<D>::read_all(Quantity q) {
    Solver<D>& s = *solver_;
    const int nc = quantity_components(q, D);
    std::vector<double> mine(static_cast<std::size_t>(s.size() * nc));
    s.read(q, mine);
    const State<D>& st = s.state();
    const std::size_t rec = 1 + static_cast<std::size_t>(nc);
    std::vector<double> records;
    records.reserve(static_cast<std::size_t>(st.own_count()) * rec);
    for (const IndexRange& r : st.owned)
        for (Index k = r.begin; k < r.end; ++k) {
            records.push_back(static_cast<double>(st.original_id[static_cast<std::size_t>(k)]));
            for (int c = 0; c < nc; ++c) records.push_back(mine[static_cast<std::size_t>(k * nc + c)]);
        }
    const std::vector<double> all = gather_all(dist_->communicator(), records);
    std::vector<double> out(static_cast<std::size_t>(n_ * nc));
    for (std::size_t r = 0; r + rec <= all.size(); r += rec) {
        const auto b = static_cast<std::size_t>(all[r]);
        for (int c = 0; c < nc; ++c) out[b * static_cast<std::size_t>(nc) + static_cast<std::size_t>(c)] = all[r + 1 + static_cast<std::size_t>(c)];
    }
    return out;
}

template class DistributedSolver<2>;
template class DistributedSolver<3>;

}  // namespace ulsph::comm
