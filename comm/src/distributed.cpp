#include "ulsph/comm/distributed.hpp"

#include "ulsph/kernels/stabilized.hpp"
#include "ulsph/kernels/total_lagrangian.hpp"

#include <algorithm>
#include <chrono>
#include <limits>
#include <type_traits>
#include <cstring>
#include <stdexcept>
#include <string>
#include <utility>

namespace ulsph::comm {

Index HaloPlan::ghosts() const {
    Index g = 0;
    for (const Peer& p : peers) g += static_cast<Index>(p.recv.size());
    return g;
}

namespace {

void check(int code, const char* what) {
    if (code != MPI_SUCCESS) throw std::runtime_error(std::string("MPI: ") + what + " failed: " + error_string(code));
}

/// Sends each peer the values of its ghosts (per particle, `width` doubles that `pack` writes) and
/// hands the received ones to `unpack`, with nonblocking sends and receives.
class Exchanger {
public:
    Exchanger(const HaloPlan& plan, MPI_Comm comm, int tag) : plan_(plan), comm_(comm), tag_(tag) {}
    template <class Pack, class Unpack>
    void run(std::size_t width, Pack&& pack, Unpack&& unpack) {
        send_.resize(plan_.peers.size());
        recv_.resize(plan_.peers.size());
        std::vector<MPI_Request> requests;
        requests.reserve(2 * plan_.peers.size());
        for (std::size_t p = 0; p < plan_.peers.size(); ++p) {
            const auto& peer = plan_.peers[p];
            recv_[p].resize(peer.recv.size() * width);
            requests.emplace_back();
            check(MPI_Irecv(recv_[p].data(), static_cast<int>(recv_[p].size()), MPI_DOUBLE, peer.rank, tag_, comm_,
                            &requests.back()),
                  "MPI_Irecv");
        }
        for (std::size_t p = 0; p < plan_.peers.size(); ++p) {
            const auto& peer = plan_.peers[p];
            auto& buf = send_[p];
            buf.resize(peer.send.size() * width);
            for (std::size_t k = 0; k < peer.send.size(); ++k) pack(peer.send[k], buf.data() + k * width);
            requests.emplace_back();
            check(MPI_Isend(buf.data(), static_cast<int>(buf.size()), MPI_DOUBLE, peer.rank, tag_, comm_,
                            &requests.back()),
                  "MPI_Isend");
        }
        check(MPI_Waitall(static_cast<int>(requests.size()), requests.data(), MPI_STATUSES_IGNORE), "MPI_Waitall");
        for (std::size_t p = 0; p < plan_.peers.size(); ++p) {
            const auto& peer = plan_.peers[p];
            for (std::size_t k = 0; k < peer.recv.size(); ++k) unpack(peer.recv[k], recv_[p].data() + k * width);
        }
    }

private:
    const HaloPlan& plan_;
    MPI_Comm comm_;
    int tag_;
    std::vector<std::vector<double>> send_, recv_;
};

/// Copies the owners' values of some particle fields into the ghosts. A stage of its own, placed
/// by the pipeline before the stage that gathers them. `repack(state, i)`, if given, then refreshes
/// ghost i's entries of a gather-record buffer from the exchanged fields (when that buffer exists).
template <int D>
class HaloExchange final : public Stage<D> {
public:
    using Repack = std::function<void(State<D>&, Index)>;
    HaloExchange(std::string name, std::vector<Field> fields, const HaloPlan& plan, MPI_Comm comm, int tag,
                 Repack repack = {})
        : name_(std::move(name)), fields_(std::move(fields)), exchange_(plan, comm, tag), plan_(plan),
          repack_(std::move(repack)) {}
    std::string name() const override { return name_; }
    Access access() const override { return {fields_, fields_}; }

    void run(StepContext<D>& ctx) override {
        auto& s = ctx.state;
        std::vector<double*> cols;
        for (Field f : fields_)
            for (int a = 0; a < component_count<D>(field_info(f).shape); ++a) cols.push_back(s.particles.component(f, a));
        const std::size_t nc = cols.size();
        exchange_.run(
            nc, [&](Index i, double* out) { for (std::size_t c = 0; c < nc; ++c) out[c] = cols[c][i]; },
            [&](Index i, const double* in) { for (std::size_t c = 0; c < nc; ++c) cols[c][i] = in[c]; });
        if (repack_)
            for (const auto& peer : plan_.peers)
                for (Index i : peer.recv) repack_(s, i);
    }

private:
    std::string name_;
    std::vector<Field> fields_;
    Exchanger exchange_;
    const HaloPlan& plan_;
    Repack repack_;
};

/// Copies the owners' rows of a gather-record buffer of the state (`stride` doubles per
/// particle) into the ghosts' rows: records a stage computes for its own particles and the next
/// one gathers from neighbours (the stabilized force's pass-2 records).
template <int D>
class HaloRecords final : public Stage<D> {
public:
    HaloRecords(std::string name, AlignedBuffer State<D>::*buffer, std::size_t stride, const HaloPlan& plan,
                MPI_Comm comm, int tag)
        : name_(std::move(name)), buffer_(buffer), stride_(stride), exchange_(plan, comm, tag) {}
    std::string name() const override { return name_; }
    Access access() const override { return {}; }
    void run(StepContext<D>& ctx) override {
        double* rec = (ctx.state.*buffer_).data();
        const std::size_t w = stride_;
        exchange_.run(
            w, [&](Index i, double* out) { std::copy(rec + i * w, rec + (i + 1) * w, out); },
            [&](Index i, const double* in) { std::copy(in, in + w, rec + i * w); });
    }

private:
    std::string name_;
    AlignedBuffer State<D>::*buffer_;
    std::size_t stride_;
    Exchanger exchange_;
};

/// The quadratic form's per-pair weights G2 and H2 h of the pairs (ghost j, own i), which the force
/// gathers through reverse pairs: the owner of j has them in j's row. Per peer, in the order of
/// the halo lists (ascending) and of the rows (ascending): the same sequence on both sides, since a
/// ghost's row holds every own particle of this process within reach, as the owner's row does.
/// After every quadratic correction.
template <int D>
class HaloPairWeights final : public Stage<D> {
public:
    HaloPairWeights(const HaloPlan& plan, MPI_Comm comm, int tag) : plan_(plan), comm_(comm), tag_(tag) {}
    std::string name() const override { return "halo_pair_weights"; }
    Access access() const override {
        return {{Field::QuadGrad, Field::QuadHessH, Field::Neighbours}, {Field::QuadGrad, Field::QuadHessH}};
    }
    void run(StepContext<D>& ctx) override {
        auto& s = ctx.state;
        const auto& nl = s.neighbours;
        const auto G2 = s.pairs.vec(Field::QuadGrad);
        const auto H2h = s.pairs.vec(Field::QuadHessH);
        std::vector<int> owner(static_cast<std::size_t>(s.n), -1);  // ghosts' ranks (-1: own)
        for (const auto& peer : plan_.peers)
            for (Index i : peer.recv) owner[static_cast<std::size_t>(i)] = peer.rank;
        const auto own = [&](Index i) { return i >= s.owned_begin && i < s.owned_end(); };
        const std::size_t np = plan_.peers.size();
        send_.resize(np);
        recv_.resize(np);
        std::vector<MPI_Request> requests;
        for (std::size_t p = 0; p < np; ++p) {
            const auto& peer = plan_.peers[p];
            std::size_t count = 0;
            for (Index j : peer.recv)
                for (Index q = nl.begin(j); q < nl.end(j); ++q) count += own(nl.indices[static_cast<std::size_t>(q)]);
            recv_[p].resize(count * 2 * D);
            requests.emplace_back();
            check(MPI_Irecv(recv_[p].data(), static_cast<int>(recv_[p].size()), MPI_DOUBLE, peer.rank, tag_, comm_,
                            &requests.back()),
                  "MPI_Irecv");
        }
        for (std::size_t p = 0; p < np; ++p) {
            const auto& peer = plan_.peers[p];
            auto& buf = send_[p];
            buf.clear();
            for (Index j : peer.send)
                for (Index q = nl.begin(j); q < nl.end(j); ++q)
                    if (owner[static_cast<std::size_t>(nl.indices[static_cast<std::size_t>(q)])] == peer.rank) {
                        const Vec<D> g = G2.get(q), hh = H2h.get(q);
                        for (int a = 0; a < D; ++a) buf.push_back(g[a]);
                        for (int a = 0; a < D; ++a) buf.push_back(hh[a]);
                    }
            requests.emplace_back();
            check(MPI_Isend(buf.data(), static_cast<int>(buf.size()), MPI_DOUBLE, peer.rank, tag_, comm_,
                            &requests.back()),
                  "MPI_Isend");
        }
        check(MPI_Waitall(static_cast<int>(requests.size()), requests.data(), MPI_STATUSES_IGNORE), "MPI_Waitall");
        for (std::size_t p = 0; p < np; ++p) {
            const double* in = recv_[p].data();
            for (Index j : plan_.peers[p].recv)
                for (Index q = nl.begin(j); q < nl.end(j); ++q)
                    if (own(nl.indices[static_cast<std::size_t>(q)])) {
                        Vec<D> g, hh;
                        for (int a = 0; a < D; ++a) g[a] = in[a], hh[a] = in[D + a];
                        G2.set(q, g);
                        H2h.set(q, hh);
                        in += 2 * D;
                    }
        }
    }

private:
    const HaloPlan& plan_;
    MPI_Comm comm_;
    int tag_;
    std::vector<std::vector<double>> send_, recv_;
};

/// The exchange stages of a formulation, with their tags (the same on every process).
template <int D>
void add_exchanges(Pipeline<D>& p, const Settings& settings, const HaloPlan& halo, MPI_Comm c) {
    p.insert_before(Phase::Evaluate, p.stage_names(Phase::Evaluate).front(),
                    std::make_unique<HaloExchange<D>>("halo_positions", std::vector<Field>{Field::Position}, halo, c, 101));
    // A reference update sets the ghosts' x^r, F^r and V^r from their F (the owners').
    if (settings.formulation != Formulation::Total)
        p.insert_before(Phase::Update, "reference_update",
                        std::make_unique<HaloExchange<D>>("halo_gradient", std::vector<Field>{Field::DefGrad}, halo, c, 107));
    if (settings.formulation != Formulation::Stabilized) {
        // The force pass reads the neighbours' Lambda: on a lattice part it is the stencil's.
        const auto evaluate = p.stage_names(Phase::Evaluate);
        const bool stencil = std::find(evaluate.begin(), evaluate.end(), "stencil_internal_force") != evaluate.end();
        p.insert_before(Phase::Evaluate, stencil ? "stencil_internal_force" : "internal_force",
                        std::make_unique<HaloExchange<D>>(
                            "halo_stress", std::vector<Field>{Field::StressCorrection}, halo, c, 102,
                            [](State<D>& s, Index i) {
                                if (s.stress_record.size() != kernels::force_record::stride * s.n) return;
                                const auto Lam = std::as_const(s.particles).mat(Field::StressCorrection).c;
                                kernels::force_record::pack_stress<D>(Lam, {i, i + 1}, s.stress_record.data());
                            }));
        return;
    }
    namespace sr = kernels::stabilized_gradient_record;
    namespace qr = kernels::stabilized_stress_record;
    namespace fr = kernels::stabilized_force_record;
    if (settings.hessian == HessianForm::Quadratic) {
        // f2 between the F passes, P before the Q pass, Q after it; L, l and the reverse pairs'
        // weights after every correction.
        p.insert_before(Phase::Evaluate, "quadratic_stabilized_deformation_gradient",
                        std::make_unique<HaloExchange<D>>("halo_increment", std::vector<Field>{Field::IncDefGrad2}, halo, c, 103));
        p.insert_before(Phase::Evaluate, "quadratic_stabilized_stress_factor",
                        std::make_unique<HaloExchange<D>>("halo_stress", std::vector<Field>{Field::Piola}, halo, c, 102));
        p.insert_before(Phase::Evaluate, "quadratic_stabilized_internal_force",
                        std::make_unique<HaloRecords<D>>("halo_force_records", &State<D>::force_record,
                                                         static_cast<std::size_t>(D * D), halo, c, 104));
        for (Phase ph : {Phase::Setup, Phase::Update}) {
            p.add(ph, std::make_unique<HaloExchange<D>>("halo_correction",
                                                        std::vector<Field>{Field::Correction, Field::CorrectedH}, halo, c, 105));
            p.add(ph, std::make_unique<HaloPairWeights<D>>(halo, c, 108));
        }
        return;
    }
    p.insert_before(Phase::Evaluate, "stabilized_deformation_gradient",
                    std::make_unique<HaloExchange<D>>(
                        "halo_increment", std::vector<Field>{Field::IncDefGrad0}, halo, c, 103, [](State<D>& s, Index i) {
                            if (s.gradient_record.size() != sr::stride * s.n) return;
                            const auto f0 = std::as_const(s.particles).mat(Field::IncDefGrad0).c;
                            sr::pack_increment<D>(f0, {i, i + 1}, s.gradient_record.data());
                        }));
    p.insert_before(Phase::Evaluate, "stabilized_stress_factor",
                    std::make_unique<HaloExchange<D>>(
                        "halo_stress", std::vector<Field>{Field::Piola}, halo, c, 102, [](State<D>& s, Index i) {
                            if (s.stress_record.size() != qr::stride * s.n) return;
                            const auto P = std::as_const(s.particles).mat(Field::Piola).c;
                            qr::pack_stress<D>(P, {i, i + 1}, s.stress_record.data());
                        }));
    p.insert_before(Phase::Evaluate, "stabilized_internal_force",
                    std::make_unique<HaloRecords<D>>("halo_force_records", &State<D>::force_record,
                                                     static_cast<std::size_t>(fr::stride), halo, c, 104));
    // l = L h of the ghosts, which the Q pass gathers: after every correction.
    for (Phase ph : {Phase::Setup, Phase::Update})
        p.add(ph, std::make_unique<HaloExchange<D>>("halo_correction", std::vector<Field>{Field::CorrectedH}, halo, c, 105));
}

std::string why_not(const Settings& s) {
    if (s.formulation != Formulation::Total && s.reference == ReferenceKind::Filtered)
        return "the filtered reference (formulation.reference = \"filtered\") is not distributed yet: its update "
               "filters positions over the old neighbours, which no exchange carries";
    return "";
}

}  // namespace

template <int D>
struct DistributedSolver<D>::Dynamic {
    /// The particles held, by slot: slot k is particle globals[k] of the global order (ascending),
    /// or k itself when globals is empty (the whole body).
    std::vector<Index> globals;
    Index slot(Index g) const {
        if (globals.empty()) return g;
        return static_cast<Index>(std::lower_bound(globals.begin(), globals.end(), g) - globals.begin());
    }
    Index global(Index k) const { return globals.empty() ? k : globals[static_cast<std::size_t>(k)]; }
    std::vector<Vec<D>> x, v;   ///< positions and velocities (v^{n-1/2}), by slot
    std::vector<Mat<D>> F;      ///< F with the old reference (updates only)
    std::vector<Vec<D>> force;  ///< the host's external force (updates only; empty without one)
    std::array<std::vector<double>, D> power;  ///< the bound's power-iteration vector (updates only; may be empty)
};

template <int D>
DistributedSolver<D>::DistributedSolver(const Body<D>& body, const Settings& settings, Communicator comm, int threads)
    : settings_(settings), dist_(std::make_unique<MpiDistribution>(comm)) {
    settings.validate();
    body.validate();
    if (const std::string why = why_not(settings); !why.empty())
        throw std::invalid_argument("distributed runs: " + why);
    n_ = body.size();
    body_ = body;
    const int ranks = comm.size();

    // The one-process order and the initial configuration's neighbours (TL's for the whole run,
    // the first reference's of the updated family).
    ThreadPool pool(threads);
    FieldStore<D> X;
    X.allocate(Field::Position, n_);
    for (Index i = 0; i < n_; ++i) X.vec(Field::Position).set(i, body.position[static_cast<std::size_t>(i)]);
    // The engine's order and pair loops for the whole body: every part runs the one-process choice.
    LatticeCells<D> cells;
    settings_.pair_loops =
        resolve_pair_loops<D>(settings, std::as_const(X).vec(Field::Position), body.volume.data(), n_, cells);
    order_ = particle_order<D>(settings_.pair_loops, cells, std::as_const(X).vec(Field::Position), n_,
                               settings.support_radius());
    inverse_.assign(static_cast<std::size_t>(n_), 0);
    for (Index k = 0; k < n_; ++k) inverse_[static_cast<std::size_t>(order_[static_cast<std::size_t>(k)])] = k;
    Dynamic now;
    now.x.resize(static_cast<std::size_t>(n_));
    now.v.assign(static_cast<std::size_t>(n_), Vec<D>::Zero());
    FieldStore<D> Xo;
    Xo.allocate(Field::Position, n_);
    for (Index k = 0; k < n_; ++k) {
        const auto o = static_cast<std::size_t>(order_[static_cast<std::size_t>(k)]);
        now.x[static_cast<std::size_t>(k)] = body.position[o];
        if (!body.velocity.empty()) now.v[static_cast<std::size_t>(k)] = body.velocity[o];
        Xo.vec(Field::Position).set(k, body.position[o]);
    }
    build_neighbours<D>(std::as_const(Xo).vec(Field::Position), n_, settings.support_radius(), pool, initial_);

    const std::vector<double> loads = pair_loads(initial_.offsets);
    partition_ = partition_by_load(loads, ranks, ThreadPool::default_grain);
    balance_ = comm::balance(partition_, loads);
    Body<D> part;
    BodyPart<D> info;
    if (settings.formulation == Formulation::Total) {
        make_part(initial_, now, part, info);
    } else {
        // The updated family's ghosts reach ghost_skin further, so that the part can stay over
        // updates while no particle has moved more than half of that (reference_update).
        NeighbourList wide;
        build_neighbours<D>(std::as_const(Xo).vec(Field::Position), n_, wide_radius(), pool, wide);
        make_part(wide, now, part, info);
    }
    solver_ = std::make_unique<Solver<D>>(part, settings_, threads, std::move(info));
    if (settings.formulation == Formulation::Total) {
        // TL never makes its part again: the whole body's lists and copy go (the set-up's peak stays).
        initial_ = NeighbourList{};
        body_ = Body<D>{};
        order_ = {};
        inverse_ = {};
    }
}

template <int D>
void DistributedSolver<D>::make_part(const NeighbourList& reference, const Dynamic& now, Body<D>& part,
                                     BodyPart<D>& info) {
    const int me = dist_->communicator().rank(), ranks = dist_->communicator().size();
    const Index g0 = partition_.begin(me), g1 = partition_.end(me);
    // Neighbours of particle i in the reference and, for the updated family, the initial configuration
    // (the zero-energy-mode indicator's), in the global order.
    const bool two = &reference != &initial_;  // the updated family: the wide reference list and the initial one
    auto for_neighbours = [&](Index i, auto&& f) {
        const Index k = now.slot(i);  // the reference list is by slot
        for (Index p = reference.begin(k); p < reference.end(k); ++p)
            f(now.global(static_cast<Index>(reference.indices[static_cast<std::size_t>(p)])));
        if (two)
            for (Index p = initial_.begin(i); p < initial_.end(i); ++p) f(static_cast<Index>(initial_.indices[static_cast<std::size_t>(p)]));
    };

    // This process's particles: its own run and the ghosts its own particles reach, in global order.
    std::vector<Index> local;
    for (Index i = g0; i < g1; ++i)
        for_neighbours(i, [&](Index j) {
            if (j < g0 || j >= g1) local.push_back(j);
        });
    for (Index i = g0; i < g1; ++i) local.push_back(i);
    std::sort(local.begin(), local.end());
    local.erase(std::unique(local.begin(), local.end()), local.end());
    const Index owned_begin = static_cast<Index>(std::lower_bound(local.begin(), local.end(), g0) - local.begin());
    auto local_of = [&](Index g) {
        const auto it = std::lower_bound(local.begin(), local.end(), g);
        return it != local.end() && *it == g ? static_cast<Index>(it - local.begin()) : Index(-1);
    };

    // The halo, from the one-process lists (symmetric: a particle of mine is a ghost of the peer
    // exactly when it has a neighbour the peer owns).
    halo_.peers.clear();
    std::vector<HaloPlan::Peer> peers(static_cast<std::size_t>(ranks));
    for (int r = 0; r < ranks; ++r) peers[static_cast<std::size_t>(r)].rank = r;
    for (std::size_t k = 0; k < local.size(); ++k) {
        const Index g = local[k];
        if (g < g0 || g >= g1) peers[static_cast<std::size_t>(partition_.owner(g))].recv.push_back(static_cast<Index>(k));
    }
    std::vector<int> to;
    for (Index i = g0; i < g1; ++i) {
        to.clear();
        for_neighbours(i, [&](Index j) {
            const int q = partition_.owner(j);
            if (q != me) to.push_back(q);
        });
        std::sort(to.begin(), to.end());
        to.erase(std::unique(to.begin(), to.end()), to.end());
        for (int q : to) peers[static_cast<std::size_t>(q)].send.push_back(local_of(i));
    }
    for (auto& p : peers)
        if (!p.send.empty() || !p.recv.empty()) halo_.peers.push_back(std::move(p));

    // The part's body, in the local (global) order; constraints kept where they are local.
    part = Body<D>{};
    info = BodyPart<D>{};
    for (Index g : local) {
        const auto o = static_cast<std::size_t>(order_[static_cast<std::size_t>(g)]);
        const auto k = static_cast<std::size_t>(now.slot(g));
        part.position.push_back(now.x[k]);
        part.velocity.push_back(now.v[k]);
        part.volume.push_back(body_.volume[o]);
        if (!body_.mass.empty()) part.mass.push_back(body_.mass[o]);
        info.body_index.push_back(static_cast<Index>(o));
        info.global_index.push_back(g);
    }
    auto localize = [&](const std::vector<Index>& list) {
        std::vector<Index> out;
        for (Index b : list)
            if (const Index l = local_of(inverse_[static_cast<std::size_t>(b)]); l >= 0) out.push_back(l);
        return out;
    };
    part.fixed = localize(body_.fixed);
    for (const auto& sym : body_.symmetry) part.symmetry.push_back({localize(sym.particles), sym.normal});
    part.shapes = body_.shapes;  // each rank's contact stage acts on its own particles
    global_ = local;
    for (int a = 0; a < D; ++a) x_part_[static_cast<std::size_t>(a)].resize(static_cast<std::size_t>(g1 - g0));
    for (Index g = g0; g < g1; ++g)
        for (int a = 0; a < D; ++a)
            x_part_[static_cast<std::size_t>(a)][static_cast<std::size_t>(g - g0)] = now.x[static_cast<std::size_t>(now.slot(g))][a];
    info.owned_begin = owned_begin;
    info.owned_count = g1 - g0;
    info.distribution = dist_.get();
    const MPI_Comm c = dist_->communicator().get();
    info.add_stages = [this, c](Pipeline<D>& p) { add_exchanges<D>(p, settings_, halo_, c); };
    if (settings_.formulation != Formulation::Total)
        info.reference_update = [this](Solver<D>& s) { reference_update(s); };
}

namespace {

/// Every rank's values of one array, concatenated in rank order, on every rank.
template <class T>
std::vector<T> gather_all(const Communicator& comm, const std::vector<T>& mine) {
    static_assert(std::is_trivially_copyable_v<T>);
    const std::vector<char> bytes = comm.allgather_bytes(mine.data(), mine.size() * sizeof(T));
    std::vector<T> out(bytes.size() / sizeof(T));
    std::memcpy(static_cast<void*>(out.data()), bytes.data(), bytes.size());
    return out;
}

/// The same for D-vectors (Eigen's are not trivially copyable): through their components.
template <int D>
std::vector<Vec<D>> gather_all(const Communicator& comm, const std::vector<Vec<D>>& mine) {
    std::vector<double> flat;
    flat.reserve(mine.size() * D);
    for (const Vec<D>& v : mine)
        for (int a = 0; a < D; ++a) flat.push_back(v[a]);
    const std::vector<double> all = gather_all(comm, flat);
    std::vector<Vec<D>> out(all.size() / D);
    for (std::size_t k = 0; k < out.size(); ++k)
        for (int a = 0; a < D; ++a) out[k][a] = all[k * D + static_cast<std::size_t>(a)];
    return out;
}

/// Each process's buffer for each other process (out[q], doubles), delivered: in[q] is what q
/// sent this one. Counts first (MPI_Alltoall), then nonblocking sends and receives.
std::vector<std::vector<double>> exchange_all(const Communicator& comm, const std::vector<std::vector<double>>& out,
                                              int tag) {
    const int ranks = comm.size();
    std::vector<long long> send_counts(static_cast<std::size_t>(ranks)), recv_counts(static_cast<std::size_t>(ranks));
    for (int q = 0; q < ranks; ++q) send_counts[static_cast<std::size_t>(q)] = static_cast<long long>(out[static_cast<std::size_t>(q)].size());
    check(MPI_Alltoall(send_counts.data(), 1, MPI_LONG_LONG, recv_counts.data(), 1, MPI_LONG_LONG, comm.get()),
          "MPI_Alltoall");
    std::vector<std::vector<double>> in(static_cast<std::size_t>(ranks));
    std::vector<MPI_Request> requests;
    for (int q = 0; q < ranks; ++q) {
        auto& buf = in[static_cast<std::size_t>(q)];
        buf.resize(static_cast<std::size_t>(recv_counts[static_cast<std::size_t>(q)]));
        if (q == comm.rank() || buf.empty()) continue;
        requests.emplace_back();
        check(MPI_Irecv(buf.data(), static_cast<int>(buf.size()), MPI_DOUBLE, q, tag, comm.get(), &requests.back()),
              "MPI_Irecv");
    }
    for (int q = 0; q < ranks; ++q) {
        const auto& buf = out[static_cast<std::size_t>(q)];
        if (q == comm.rank() || buf.empty()) continue;
        requests.emplace_back();
        check(MPI_Isend(buf.data(), static_cast<int>(buf.size()), MPI_DOUBLE, q, tag, comm.get(), &requests.back()),
              "MPI_Isend");
    }
    check(MPI_Waitall(static_cast<int>(requests.size()), requests.data(), MPI_STATUSES_IGNORE), "MPI_Waitall");
    return in;
}

}  // namespace

template <int D>
void DistributedSolver<D>::reference_update(Solver<D>& s) {
    // F with the old reference has just been evaluated for this process's own particles; the new
    // reference is x. The part's ghosts reach wide_radius() = (1 + ghost_skin) times the support
    // radius from its own particles at the part's making: while no particle has moved more than
    // half the skin since, every new neighbour of an own particle is in the part, and the Update
    // phase runs on it as on one process (its F exchange first). Otherwise the ranks re-partition
    // around the new positions.
    const auto t0 = std::chrono::steady_clock::now();
    const State<D>& st = s.state();
    const auto x = st.particles.vec(Field::Position);
    double moved = 0.0;
    for (Index k = st.owned_begin; k < st.owned_end(); ++k) {
        double d2 = 0.0;
        for (int a = 0; a < D; ++a) {
            const double d = x.c[a][k] - x_part_[static_cast<std::size_t>(a)][static_cast<std::size_t>(k - st.owned_begin)];
            d2 += d * d;
        }
        moved = std::max(moved, d2);
    }
    moved = dist_->communicator().max(std::sqrt(moved));
    if (moved <= 0.5 * ghost_skin * settings_.support_radius()) {
        s.run_update_phase();
        ++kept_parts_;
    } else {
        local_repart(s);
    }
    ++repartitions_;
    if (rebalance(s)) global_repart(s);
    ref_step_ = s.state().step;
    repartition_seconds_ += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

template <int D>
bool DistributedSolver<D>::rebalance(Solver<D>& s) {
    // The own chunks' loads (exact neighbour counts of the new reference) to every process; a new
    // cut past the threshold when it gains enough.
    const State<D>& st = s.state();
    const Communicator& comm = dist_->communicator();
    std::vector<double> loads(static_cast<std::size_t>(st.owned_count));
    for (Index k = st.owned_begin; k < st.owned_end(); ++k)
        loads[static_cast<std::size_t>(k - st.owned_begin)] =
            static_cast<double>(st.neighbours.end(k) - st.neighbours.begin(k)) + rebalance_particle_cost_;
    const Index g0 = partition_.begin(comm.rank());
    const std::vector<double> chunks = gather_all(comm, chunk_loads(loads, ThreadPool::default_grain, g0));
    balance_ = balance_by_chunks(partition_, chunks, ThreadPool::default_grain);
    worst_imbalance_ = std::max(worst_imbalance_, balance_.imbalance());
    if (!(balance_.imbalance() > rebalance_threshold_)) return false;
    // Only a cut that is better by rebalance_gain: the chunk boundaries may allow no better one.
    Partition cut = partition_by_chunks(chunks, n_, comm.size(), ThreadPool::default_grain);
    const Balance b = balance_by_chunks(cut, chunks, ThreadPool::default_grain);
    if (cut.cuts == partition_.cuts || !(b.imbalance() < balance_.imbalance() - rebalance_gain_)) return false;
    partition_ = std::move(cut);
    balance_ = b;
    ++rebalances_;
    return true;
}

namespace {

/// What a re-partition moves of a particle: [global index, x, v, F, the external force, the power
/// vector], the last two only when the solver has them.
template <int D>
struct Records {
    bool forced = false, power = false;
    std::size_t size() const { return 1 + 2 * D + D * D + (forced ? D : 0) + (power ? D : 0); }
    std::size_t at_force() const { return 1 + 2 * D + D * D; }
    std::size_t at_power() const { return at_force() + (forced ? D : 0); }

    explicit Records(const Solver<D>& s)
        : forced(s.state().particles.has(Field::ExternalForce)),  // set collectively
          power(!s.power_vector()[0].empty()) {}                  // every process bounds the step together
    /// Appends own particle k's record.
    void pack(const Solver<D>& s, Index global, Index k, std::vector<double>& out) const {
        const auto& ps = s.state().particles;
        out.push_back(static_cast<double>(global));
        for (int a = 0; a < D; ++a) out.push_back(ps.vec(Field::Position).c[a][k]);
        for (int a = 0; a < D; ++a) out.push_back(ps.vec(Field::Velocity).c[a][k]);
        const Mat<D> F = ps.mat(Field::DefGrad).get(k);
        for (int a = 0; a < D; ++a)
            for (int b = 0; b < D; ++b) out.push_back(F(a, b));
        if (forced)
            for (int a = 0; a < D; ++a) out.push_back(ps.vec(Field::ExternalForce).c[a][k]);
        if (power)
            for (int a = 0; a < D; ++a) out.push_back(s.power_vector()[static_cast<std::size_t>(a)][static_cast<std::size_t>(k)]);
    }
};

}  // namespace

template <int D>
void DistributedSolver<D>::unpack(const double* r, bool forced, bool power, Dynamic& now, std::size_t slot) {
    const double* q = r + 1;
    for (int a = 0; a < D; ++a) now.x[slot][a] = q[a];
    for (int a = 0; a < D; ++a) now.v[slot][a] = q[D + a];
    for (int a = 0; a < D; ++a)
        for (int b = 0; b < D; ++b) now.F[slot](a, b) = q[2 * D + a * D + b];
    const std::size_t at_force = 1 + 2 * D + D * D, at_power = at_force + (forced ? D : 0);
    if (forced)
        for (int a = 0; a < D; ++a) now.force[slot][a] = r[at_force + static_cast<std::size_t>(a)];
    if (power)
        for (int a = 0; a < D; ++a) now.power[static_cast<std::size_t>(a)][slot] = r[at_power + static_cast<std::size_t>(a)];
}

template <int D>
typename DistributedSolver<D>::Dynamic DistributedSolver<D>::sized(std::size_t n, bool forced, bool power) {
    Dynamic now;
    now.x.resize(n);
    now.v.resize(n);
    now.F.resize(n);
    if (forced) now.force.resize(n);
    if (power)
        for (auto& p : now.power) p.resize(n);
    return now;
}

template <int D>
void DistributedSolver<D>::local_repart(Solver<D>& s) {
    // Each process sends its peers the own particles they may need: those within wide_radius() of
    // the box of the peer's own particles (x^r = x) and those with an initial neighbour the peer
    // owns (the mode indicator's); then it builds the wide neighbours over its own and the
    // received ones, complete for its own particles.
    const State<D>& st = s.state();
    const Communicator& comm = dist_->communicator();
    const int me = comm.rank(), ranks = comm.size();
    const Records<D> R(s);
    const std::size_t rec = R.size();
    const auto x = st.particles.vec(Field::Position);
    std::vector<double> box(2 * D);
    for (int a = 0; a < D; ++a) {
        box[static_cast<std::size_t>(a)] = std::numeric_limits<double>::infinity();
        box[static_cast<std::size_t>(D + a)] = -std::numeric_limits<double>::infinity();
    }
    for (Index k = st.owned_begin; k < st.owned_end(); ++k)
        for (int a = 0; a < D; ++a) {
            box[static_cast<std::size_t>(a)] = std::min(box[static_cast<std::size_t>(a)], x.c[a][k]);
            box[static_cast<std::size_t>(D + a)] = std::max(box[static_cast<std::size_t>(D + a)], x.c[a][k]);
        }
    const std::vector<double> boxes = gather_all(comm, box);
    const double reach = wide_radius();
    std::vector<std::vector<double>> out(static_cast<std::size_t>(ranks));
    std::vector<char> to(static_cast<std::size_t>(ranks));
    std::vector<double> own;
    own.reserve(static_cast<std::size_t>(st.owned_count) * rec);
    for (Index k = st.owned_begin; k < st.owned_end(); ++k) {
        const Index g = global_[static_cast<std::size_t>(k)];
        R.pack(s, g, k, own);
        std::fill(to.begin(), to.end(), 0);
        for (int q = 0; q < ranks; ++q) {
            if (q == me) continue;
            const double* bq = boxes.data() + static_cast<std::size_t>(q) * 2 * D;
            bool inside = true;
            for (int a = 0; a < D; ++a) inside = inside && x.c[a][k] >= bq[a] - reach && x.c[a][k] <= bq[D + a] + reach;
            to[static_cast<std::size_t>(q)] = inside;
        }
        for (Index p = initial_.begin(g); p < initial_.end(g); ++p)
            if (const int q = partition_.owner(static_cast<Index>(initial_.indices[static_cast<std::size_t>(p)])); q != me)
                to[static_cast<std::size_t>(q)] = 1;
        const double* mine = own.data() + own.size() - rec;
        for (int q = 0; q < ranks; ++q)
            if (to[static_cast<std::size_t>(q)]) out[static_cast<std::size_t>(q)].insert(out[static_cast<std::size_t>(q)].end(), mine, mine + rec);
    }
    const std::vector<std::vector<double>> in = exchange_all(comm, out, 106);

    // Own and received particles, by global index.
    std::vector<std::pair<Index, const double*>> held;
    for (std::size_t r = 0; r + rec <= own.size(); r += rec) held.emplace_back(static_cast<Index>(own[r]), own.data() + r);
    for (const auto& m : in)
        for (std::size_t r = 0; r + rec <= m.size(); r += rec) held.emplace_back(static_cast<Index>(m[r]), m.data() + r);
    std::sort(held.begin(), held.end(), [](const auto& p, const auto& q) { return p.first < q.first; });
    Dynamic now = sized(held.size(), R.forced, R.power);
    for (std::size_t k = 0; k < held.size(); ++k) {
        now.globals.push_back(held[k].first);
        unpack(held[k].second, R.forced, R.power, now, k);
    }
    FieldStore<D> Xr;
    const auto nh = static_cast<Index>(held.size());
    Xr.allocate(Field::Position, nh);
    for (Index k = 0; k < nh; ++k) Xr.vec(Field::Position).set(k, now.x[static_cast<std::size_t>(k)]);
    NeighbourList wide;
    build_neighbours<D>(std::as_const(Xr).vec(Field::Position), nh, reach, s.pool(), wide);
    install(s, wide, now, R.forced, R.power);
}

template <int D>
void DistributedSolver<D>::global_repart(Solver<D>& s) {
    // Particles change owner: every process's own particles to every process, the wide
    // neighbours of the whole body, as at the set-up.
    const State<D>& st = s.state();
    const Records<D> R(s);
    const std::size_t rec = R.size();
    std::vector<double> own;
    own.reserve(static_cast<std::size_t>(st.owned_count) * rec);
    for (Index k = st.owned_begin; k < st.owned_end(); ++k) R.pack(s, global_[static_cast<std::size_t>(k)], k, own);
    const std::vector<char> bytes = dist_->gather(own.data(), own.size() * sizeof(double));
    std::vector<double> all(bytes.size() / sizeof(double));
    std::memcpy(all.data(), bytes.data(), bytes.size());
    Dynamic now = sized(static_cast<std::size_t>(n_), R.forced, R.power);
    for (std::size_t r = 0; r + rec <= all.size(); r += rec)
        unpack(all.data() + r, R.forced, R.power, now, static_cast<std::size_t>(all[r]));
    FieldStore<D> Xa;
    Xa.allocate(Field::Position, n_);
    for (Index g = 0; g < n_; ++g) Xa.vec(Field::Position).set(g, now.x[static_cast<std::size_t>(g)]);
    NeighbourList wide;
    build_neighbours<D>(std::as_const(Xa).vec(Field::Position), n_, wide_radius(), s.pool(), wide);
    install(s, wide, now, R.forced, R.power);
}

template <int D>
void DistributedSolver<D>::install(Solver<D>& s, const NeighbourList& wide, const Dynamic& now, bool forced, bool power) {
    Body<D> part;
    BodyPart<D> info;
    make_part(wide, now, part, info);
    s.repart(part, std::move(info), [&](State<D>& fresh, std::array<std::vector<double>, D>& pv) {
        const auto X = fresh.particles.vec(Field::InitialPosition);
        const auto Fn = fresh.particles.mat(Field::DefGrad);
        std::vector<std::size_t> slot(static_cast<std::size_t>(fresh.n));
        for (Index k = 0; k < fresh.n; ++k) {
            const Index g = global_[static_cast<std::size_t>(k)];
            const auto q = static_cast<std::size_t>(now.slot(g));
            slot[static_cast<std::size_t>(k)] = q;
            X.set(k, body_.position[static_cast<std::size_t>(order_[static_cast<std::size_t>(g)])]);
            Fn.set(k, now.F[q]);
            if (forced) fresh.particles.vec(Field::ExternalForce).set(k, now.force[q]);
        }
        if (power)
            for (int a = 0; a < D; ++a) {
                auto& p = pv[static_cast<std::size_t>(a)];
                p.resize(static_cast<std::size_t>(fresh.n));
                for (Index k = 0; k < fresh.n; ++k)
                    p[static_cast<std::size_t>(k)] = now.power[static_cast<std::size_t>(a)][slot[static_cast<std::size_t>(k)]];
            }
    });
}

template <int D>
DistributedSolver<D>::~DistributedSolver() = default;

namespace {

}  // namespace

template <int D>
std::unique_ptr<DistributedSolver<D>> DistributedSolver<D>::from_parts(const Body<D>& mine, const Settings& settings,
                                                                       Communicator comm, int threads) {
    mine.validate();
    const std::vector<Index> counts = gather_all(comm, std::vector<Index>{mine.size()});
    Index offset = 0;
    for (int r = 0; r < comm.rank(); ++r) offset += counts[static_cast<std::size_t>(r)];
    auto shifted = [offset](const std::vector<Index>& v) {
        std::vector<Index> out(v);
        for (Index& i : out) i += offset;
        return out;
    };
    const int velocities = static_cast<int>(comm.max(mine.velocity.empty() ? 0.0 : 1.0));
    const int masses = static_cast<int>(comm.max(mine.mass.empty() ? 0.0 : 1.0));
    if ((velocities && mine.velocity.empty() && mine.size() > 0) || (masses && mine.mass.empty() && mine.size() > 0))
        throw std::invalid_argument("DistributedSolver::from_parts: some processes give velocities or masses and "
                                    "this one does not: give them on every process or on none");
    Body<D> whole;
    whole.position = gather_all<D>(comm, mine.position);
    whole.velocity = gather_all<D>(comm, mine.velocity);
    whole.volume = gather_all(comm, mine.volume);
    whole.mass = gather_all(comm, mine.mass);
    whole.fixed = gather_all(comm, shifted(mine.fixed));
    // Symmetry sets by their place in each process's list (the same sets on every process).
    const std::vector<Index> nsets = gather_all(comm, std::vector<Index>{static_cast<Index>(mine.symmetry.size())});
    for (Index k : nsets)
        if (k != static_cast<Index>(mine.symmetry.size()))
            throw std::invalid_argument("DistributedSolver::from_parts: every process must give the same number of "
                                        "symmetry sets (their particles may differ)");
    for (const auto& s : mine.symmetry) whole.symmetry.push_back({gather_all(comm, shifted(s.particles)), s.normal});
    whole.shapes = mine.shapes;  // the same tools on every process
    auto s = std::make_unique<DistributedSolver>(whole, settings, comm, threads);
    s->mine_begin_ = offset;
    s->mine_count_ = mine.size();
    return s;
}

template <int D>
std::vector<double> DistributedSolver<D>::read_mine(Quantity q) {
    if (mine_count_ < 0) throw std::logic_error("read_mine: this solver was not made by from_parts");
    const std::vector<double> all = read_all(q);
    const auto nc = static_cast<std::size_t>(quantity_components(q, D));
    return {all.begin() + static_cast<std::ptrdiff_t>(static_cast<std::size_t>(mine_begin_) * nc),
            all.begin() + static_cast<std::ptrdiff_t>(static_cast<std::size_t>(mine_begin_ + mine_count_) * nc)};
}

template <int D>
int DistributedSolver<D>::exchanges_per_step() const {
    return settings_.formulation == Formulation::Stabilized ? 4 : 2;
}

template <int D>
std::size_t DistributedSolver<D>::halo_bytes_per_step() const {
    std::size_t sent = 0;
    for (const auto& p : halo_.peers) sent += p.send.size();
    // Per ghost: x, then Lambda (TL, UL) or f0, P and the force records (stabilized).
    const std::size_t per = settings_.formulation == Formulation::Stabilized
                                ? D + 2 * D * D + kernels::stabilized_force_record::stride
                                : D + D * D;
    return sent * per * sizeof(double);
}

template <int D>
void DistributedSolver<D>::advance(std::int64_t steps) {
    solver_->advance(steps);
}

template <int D>
std::vector<double> DistributedSolver<D>::read_all(Quantity q) {
    Solver<D>& s = *solver_;
    const int nc = quantity_components(q, D);
    std::vector<double> mine(static_cast<std::size_t>(s.size() * nc));
    s.read(q, mine);
    // This process's own particles: (body index, values) records.
    const State<D>& st = s.state();
    const std::size_t rec = 1 + static_cast<std::size_t>(nc);
    std::vector<double> out_records;
    out_records.reserve(static_cast<std::size_t>(st.owned_end() - st.owned_begin) * rec);
    for (Index k = st.owned_begin; k < st.owned_end(); ++k) {
        out_records.push_back(static_cast<double>(st.original_id[static_cast<std::size_t>(k)]));
        for (int c = 0; c < nc; ++c) out_records.push_back(mine[static_cast<std::size_t>(k * nc + c)]);
    }
    const std::vector<char> all = dist_->gather(out_records.data(), out_records.size() * sizeof(double));
    std::vector<double> recs(all.size() / sizeof(double));
    std::memcpy(recs.data(), all.data(), all.size());
    std::vector<double> out(static_cast<std::size_t>(n_ * nc));
    for (std::size_t r = 0; r + rec <= recs.size(); r += rec) {
        const auto b = static_cast<std::size_t>(recs[r]);
        for (int c = 0; c < nc; ++c) out[b * static_cast<std::size_t>(nc) + static_cast<std::size_t>(c)] = recs[r + 1 + static_cast<std::size_t>(c)];
    }
    return out;
}

template <int D>
void DistributedSolver<D>::gather_into(Solver<D>* whole) {
    const State<D>& st = solver_->state();
    const auto x = st.particles.vec(Field::Position);
    const auto v = st.particles.vec(Field::Velocity);
    constexpr std::size_t rec = 1 + 2 * D;
    std::vector<double> mine;
    mine.reserve(static_cast<std::size_t>(st.owned_count) * rec);
    for (Index k = st.owned_begin; k < st.owned_end(); ++k) {
        mine.push_back(static_cast<double>(global_[static_cast<std::size_t>(k)]));
        for (int a = 0; a < D; ++a) mine.push_back(x.c[a][k]);
        for (int a = 0; a < D; ++a) mine.push_back(v.c[a][k]);
    }
    reference_into(whole);  // the updated family: the copy's reference first (it moves x); collective
    const std::vector<char> all = dist_->gather(mine.data(), mine.size() * sizeof(double));
    if (!whole) return;
    std::vector<double> recs(all.size() / sizeof(double));
    std::memcpy(recs.data(), all.data(), all.size());
    State<D>& w = whole->mutable_state();
    const auto wx = w.particles.vec(Field::Position);
    const auto wv = w.particles.vec(Field::Velocity);
    for (std::size_t r = 0; r + rec <= recs.size(); r += rec) {
        const auto g = static_cast<Index>(recs[r]);  // the whole solver's internal order is the global one
        for (int a = 0; a < D; ++a) wx.c[a][g] = recs[r + 1 + static_cast<std::size_t>(a)];
        for (int a = 0; a < D; ++a) wv.c[a][g] = recs[r + 1 + D + static_cast<std::size_t>(a)];
    }
    w.take_clock(st);
    if (const Contact<D>* c = solver_->contact())  // every rank holds the shapes' whole impulse
        for (std::size_t k = 0; k < c->shapes().size(); ++k) whole->contact()->set_impulse(k, c->impulse(k));
    whole->evaluate();
}

template <int D>
void DistributedSolver<D>::reference_into(Solver<D>* whole) {
    // Every process knows whether the reference changed since the copy took one (ref_step_ is
    // the same everywhere): then the own particles' x^r and F^r go to rank 0 (to every rank).
    if (ref_step_ < 0 || whole_ref_step_ == ref_step_) return;
    whole_ref_step_ = ref_step_;
    const State<D>& st = solver_->state();
    const auto xr = st.particles.vec(Field::RefPosition);
    const auto Fr = st.particles.mat(Field::RefDefGrad);
    constexpr std::size_t rec = 1 + D + D * D;
    std::vector<double> mine;
    mine.reserve(static_cast<std::size_t>(st.owned_count) * rec);
    for (Index k = st.owned_begin; k < st.owned_end(); ++k) {
        mine.push_back(static_cast<double>(global_[static_cast<std::size_t>(k)]));
        for (int a = 0; a < D; ++a) mine.push_back(xr.c[a][k]);
        const Mat<D> F = Fr.get(k);
        for (int a = 0; a < D; ++a)
            for (int b = 0; b < D; ++b) mine.push_back(F(a, b));
    }
    const std::vector<char> bytes = dist_->gather(mine.data(), mine.size() * sizeof(double));
    if (!whole) return;
    std::vector<double> all(bytes.size() / sizeof(double));
    std::memcpy(all.data(), bytes.data(), bytes.size());
    std::vector<Vec<D>> x(static_cast<std::size_t>(n_));
    std::vector<Mat<D>> F(static_cast<std::size_t>(n_));
    for (std::size_t r = 0; r + rec <= all.size(); r += rec) {
        const auto g = static_cast<std::size_t>(all[r]);
        for (int a = 0; a < D; ++a) x[g][a] = all[r + 1 + static_cast<std::size_t>(a)];
        for (int a = 0; a < D; ++a)
            for (int b = 0; b < D; ++b) F[g](a, b) = all[r + 1 + D + static_cast<std::size_t>(a * D + b)];
    }
    whole->adopt_reference(x, F, ref_step_);
}

namespace {

template <int D>
class MpiSolverGroup final : public SolverGroup<D> {
public:
    MpiSolverGroup(const Body<D>& body, const Settings& settings, Communicator comm, int threads)
        : comm_(comm), solver_(body, settings, comm, threads) {
        if (comm.rank() == 0) {
            // Only read at output times, its clock set from the ranks': no time-step bound of its own.
            Settings s = settings;
            s.dt_control = TimeStepControl::Cfl;
            whole_ = std::make_unique<Solver<D>>(body, s, threads);
        }
    }
    Solver<D>& stepper() override { return solver_.local(); }
    const Solver<D>* gather() override {
        solver_.gather_into(whole_.get());
        return whole_.get();
    }
    int max_of(int v) override { return static_cast<int>(comm_.max(static_cast<double>(v))); }
    double sum_of(double v) override {
        double s = 0.0;  // in rank order: the same bits on every rank
        for (double x : gather_all(comm_, std::vector<double>{v})) s += x;
        return s;
    }
    int rank() const override { return comm_.rank(); }
    int processes() const override { return comm_.size(); }
    std::vector<std::pair<std::string, double>> figures() const override {
        const auto& s = solver_;
        return {{"imbalance", s.balance().imbalance()},
                {"worst_imbalance", s.worst_imbalance()},
                {"updates_kept_part", static_cast<double>(s.kept_parts())},
                {"updates_made_part", static_cast<double>(s.repartitions() - s.kept_parts())},
                {"rebalances", static_cast<double>(s.rebalances())},
                {"repartition_seconds", s.repartition_seconds()}};
    }

private:
    Communicator comm_;
    DistributedSolver<D> solver_;
    std::unique_ptr<Solver<D>> whole_;
};

}  // namespace

void distributed_runs(RunOptions& options, Communicator comm) {
    options.group_2d = [comm](const Body<2>& b, const Settings& s, int threads) -> std::unique_ptr<SolverGroup<2>> {
        return std::make_unique<MpiSolverGroup<2>>(b, s, comm, threads);
    };
    options.group_3d = [comm](const Body<3>& b, const Settings& s, int threads) -> std::unique_ptr<SolverGroup<3>> {
        return std::make_unique<MpiSolverGroup<3>>(b, s, comm, threads);
    };
    options.write_outputs = comm.rank() == 0;
    if (comm.rank() != 0) options.progress = ProgressMode::Off;
    // The run's estimate per rank, and the memory guard's limit per rank alike on every rank.
    options.limits.processes = comm.size();
    options.limits.processes_per_host = comm.ranks_per_host();
    options.limits.available_memory = comm.min(available_memory_bytes());
}

std::string why_not_distributed(const Settings& settings) { return why_not(settings); }

std::string why_not_distributed(const SceneConfig& config) { return why_not(config.settings); }

template class DistributedSolver<2>;
template class DistributedSolver<3>;

}  // namespace ulsph::comm
