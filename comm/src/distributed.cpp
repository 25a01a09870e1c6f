#include "ulsph/comm/distributed.hpp"

#include "ulsph/kernels/total_lagrangian.hpp"

#include <algorithm>
#include <type_traits>
#include <cstring>
#include <stdexcept>
#include <string>
#include <utility>

namespace ulsph::comm {

namespace {

const char* const not_total = "only formulation.kind = \"total\" is distributed so far (the updated Lagrangian family "
                              "rebuilds neighbours, which needs migration)";

}  // namespace

Index HaloPlan::ghosts() const {
    Index g = 0;
    for (const Peer& p : peers) g += static_cast<Index>(p.recv.size());
    return g;
}

namespace {

void check(int code, const char* what) {
    if (code != MPI_SUCCESS) throw std::runtime_error(std::string("MPI: ") + what + " failed: " + error_string(code));
}

/// Copies the owners' values of some particle fields into the ghosts, peer by peer, with
/// nonblocking sends and receives. A stage of its own, placed by the pipeline before the stage
/// that gathers them. With `records`, it also refreshes the ghosts' entries of the force stage's
/// gather records of the stress (State::stress_record) from the exchanged Lambda.
template <int D>
class HaloExchange final : public Stage<D> {
public:
    HaloExchange(std::string name, std::vector<Field> fields, const HaloPlan& plan, MPI_Comm comm, int tag,
                 bool records = false)
        : name_(std::move(name)), fields_(std::move(fields)), plan_(plan), comm_(comm), tag_(tag), records_(records) {}
    std::string name() const override { return name_; }
    Access access() const override { return {fields_, fields_}; }

    void run(StepContext<D>& ctx) override {
        auto& s = ctx.state;
        std::vector<double*> cols;
        for (Field f : fields_)
            for (int a = 0; a < component_count<D>(field_info(f).shape); ++a) cols.push_back(s.particles.component(f, a));
        const std::size_t nc = cols.size();
        send_.resize(plan_.peers.size());
        recv_.resize(plan_.peers.size());
        std::vector<MPI_Request> requests;
        requests.reserve(2 * plan_.peers.size());
        for (std::size_t p = 0; p < plan_.peers.size(); ++p) {
            const auto& peer = plan_.peers[p];
            recv_[p].resize(peer.recv.size() * nc);
            requests.emplace_back();
            check(MPI_Irecv(recv_[p].data(), static_cast<int>(recv_[p].size()), MPI_DOUBLE, peer.rank, tag_, comm_,
                            &requests.back()),
                  "MPI_Irecv");
        }
        for (std::size_t p = 0; p < plan_.peers.size(); ++p) {
            const auto& peer = plan_.peers[p];
            auto& buf = send_[p];
            buf.resize(peer.send.size() * nc);
            for (std::size_t k = 0; k < peer.send.size(); ++k)
                for (std::size_t c = 0; c < nc; ++c) buf[k * nc + c] = cols[c][peer.send[k]];
            requests.emplace_back();
            check(MPI_Isend(buf.data(), static_cast<int>(buf.size()), MPI_DOUBLE, peer.rank, tag_, comm_,
                            &requests.back()),
                  "MPI_Isend");
        }
        check(MPI_Waitall(static_cast<int>(requests.size()), requests.data(), MPI_STATUSES_IGNORE), "MPI_Waitall");
        for (std::size_t p = 0; p < plan_.peers.size(); ++p) {
            const auto& peer = plan_.peers[p];
            for (std::size_t k = 0; k < peer.recv.size(); ++k)
                for (std::size_t c = 0; c < nc; ++c) cols[c][peer.recv[k]] = recv_[p][k * nc + c];
        }
        if (records_ && s.stress_record.size() == kernels::force_record::stride * s.n) {
            const auto Lam = std::as_const(s.particles).mat(Field::StressCorrection).c;
            for (const auto& peer : plan_.peers)
                for (Index i : peer.recv) kernels::force_record::pack_stress<D>(Lam, {i, i + 1}, s.stress_record.data());
        }
    }

private:
    std::string name_;
    std::vector<Field> fields_;
    const HaloPlan& plan_;
    MPI_Comm comm_;
    int tag_;
    bool records_;
    std::vector<std::vector<double>> send_, recv_;
};

}  // namespace

template <int D>
DistributedSolver<D>::DistributedSolver(const Body<D>& body, const Settings& settings, Communicator comm, int threads)
    : dist_(std::make_unique<MpiDistribution>(comm)) {
    settings.validate();
    body.validate();
    if (settings.formulation != Formulation::Total) throw std::invalid_argument(std::string("distributed runs: ") + not_total);
    n_ = body.size();
    const int ranks = comm.size(), me = comm.rank();

    // The one-process order and neighbours (the initial configuration: TL never rebuilds them).
    ThreadPool pool(threads);
    FieldStore<D> X;
    X.allocate(Field::Position, n_);
    for (Index i = 0; i < n_; ++i) X.vec(Field::Position).set(i, body.position[static_cast<std::size_t>(i)]);
    const std::vector<Index> order = spatial_order<D>(std::as_const(X).vec(Field::Position), n_, settings.support_radius());
    FieldStore<D> Xo;
    Xo.allocate(Field::Position, n_);
    for (Index k = 0; k < n_; ++k) Xo.vec(Field::Position).set(k, body.position[static_cast<std::size_t>(order[static_cast<std::size_t>(k)])]);
    NeighbourList nl;
    build_neighbours<D>(std::as_const(Xo).vec(Field::Position), n_, settings.support_radius(), pool, nl);

    const std::vector<double> loads = pair_loads(nl.offsets);
    partition_ = partition_by_load(loads, ranks, ThreadPool::default_grain);
    balance_ = comm::balance(partition_, loads);
    const Index g0 = partition_.begin(me), g1 = partition_.end(me);

    // This process's particles: its own run and the ghosts its own particles reach, in global order.
    std::vector<Index> local;
    for (Index i = g0; i < g1; ++i)
        for (Index p = nl.begin(i); p < nl.end(i); ++p) {
            const Index j = nl.indices[static_cast<std::size_t>(p)];
            if (j < g0 || j >= g1) local.push_back(j);
        }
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
    std::vector<HaloPlan::Peer> peers(static_cast<std::size_t>(ranks));
    for (int r = 0; r < ranks; ++r) peers[static_cast<std::size_t>(r)].rank = r;
    for (std::size_t k = 0; k < local.size(); ++k) {
        const Index g = local[k];
        if (g < g0 || g >= g1) peers[static_cast<std::size_t>(partition_.owner(g))].recv.push_back(static_cast<Index>(k));
    }
    for (Index i = g0; i < g1; ++i) {
        int last = -1;
        std::vector<int> to;
        for (Index p = nl.begin(i); p < nl.end(i); ++p) {
            const int q = partition_.owner(nl.indices[static_cast<std::size_t>(p)]);
            if (q != me) to.push_back(q);
        }
        std::sort(to.begin(), to.end());
        for (int q : to)
            if (q != last) peers[static_cast<std::size_t>(q)].send.push_back(local_of(i)), last = q;
    }
    for (auto& p : peers)
        if (!p.send.empty() || !p.recv.empty()) halo_.peers.push_back(std::move(p));

    // The part's body, in the local (global) order; constraints kept where they are local.
    std::vector<Index> inverse(static_cast<std::size_t>(n_));
    for (Index k = 0; k < n_; ++k) inverse[static_cast<std::size_t>(order[static_cast<std::size_t>(k)])] = k;
    Body<D> part;
    BodyPart<D> info;
    for (Index g : local) {
        const std::size_t o = static_cast<std::size_t>(order[static_cast<std::size_t>(g)]);
        part.position.push_back(body.position[o]);
        if (!body.velocity.empty()) part.velocity.push_back(body.velocity[o]);
        part.volume.push_back(body.volume[o]);
        if (!body.mass.empty()) part.mass.push_back(body.mass[o]);
        info.body_index.push_back(static_cast<Index>(o));
        info.global_index.push_back(g);
    }
    auto localize = [&](const std::vector<Index>& list) {
        std::vector<Index> out;
        for (Index b : list)
            if (const Index l = local_of(inverse[static_cast<std::size_t>(b)]); l >= 0) out.push_back(l);
        return out;
    };
    part.fixed = localize(body.fixed);
    for (const auto& s : body.symmetry) part.symmetry.push_back({localize(s.particles), s.normal});
    part.shapes = body.shapes;  // each rank's contact stage acts on its own particles
    global_ = local;
    info.owned_begin = owned_begin;
    info.owned_count = g1 - g0;
    info.distribution = dist_.get();
    const MPI_Comm c = comm.get();
    info.add_stages = [this, c](Pipeline<D>& p) {
        p.insert_before(Phase::Evaluate, "deformation_gradient",
                        std::make_unique<HaloExchange<D>>("halo_positions", std::vector<Field>{Field::Position}, halo_, c, 101));
        p.insert_before(Phase::Evaluate, "internal_force",
                        std::make_unique<HaloExchange<D>>("halo_stress", std::vector<Field>{Field::StressCorrection}, halo_,
                                                          c, 102, true));
    };
    solver_ = std::make_unique<Solver<D>>(part, settings, threads, std::move(info));
}

template <int D>
DistributedSolver<D>::~DistributedSolver() = default;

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
std::size_t DistributedSolver<D>::halo_bytes_per_step() const {
    std::size_t sent = 0;
    for (const auto& p : halo_.peers) sent += p.send.size();
    return sent * static_cast<std::size_t>(D + D * D) * sizeof(double);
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
    w.step = st.step;
    w.time = st.time;
    w.dt = st.dt;
    w.dt_prev = st.dt_prev;
    w.time_base = st.time_base;
    w.step_base = st.step_base;
    if (const Contact<D>* c = solver_->contact())  // every rank holds the shapes' whole impulse
        for (std::size_t k = 0; k < c->shapes().size(); ++k) whole->contact()->set_impulse(k, c->impulse(k));
    whole->evaluate();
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

std::string why_not_distributed(const SceneConfig& config) {
    return config.settings.formulation != Formulation::Total ? not_total : "";
}

template class DistributedSolver<2>;
template class DistributedSolver<3>;

}  // namespace ulsph::comm
