#include "particles.hpp"

#include "ulsph/comm/transport.hpp"

#include <algorithm>
#include <cstring>
#include <limits>
#include <numeric>
#include <stdexcept>
#include <string>

namespace ulsph::comm::detail {

template <int D>
std::size_t Particles<D>::record() const {
    return 5 + 3 * D + (with_F ? D * D : 0) + (with_force ? D : 0) + (with_power ? D : 0);
}

template <int D>
void Particles<D>::pack(std::size_t k, std::vector<double>& out) const {
    out.push_back(static_cast<double>(index[k]));
    out.push_back(static_cast<double>(owner[k]));
    out.push_back(static_cast<double>(flags[k]));  // at most 53 bits of constraints: exact
    out.push_back(volume[k]);
    out.push_back(mass[k]);
    for (const auto* v : {&X[k], &x[k], &this->v[k]})
        for (int a = 0; a < D; ++a) out.push_back((*v)[a]);
    if (with_F)
        for (int a = 0; a < D; ++a)
            for (int b = 0; b < D; ++b) out.push_back(F[k](a, b));
    if (with_force)
        for (int a = 0; a < D; ++a) out.push_back(force[k][a]);
    if (with_power)
        for (int a = 0; a < D; ++a) out.push_back(power[k][a]);
}

template <int D>
void Particles<D>::unpack(std::span<const double> r) {
    const std::size_t w = record();
    for (std::size_t at = 0; at + w <= r.size(); at += w) {
        const double* q = r.data() + at;
        index.push_back(static_cast<Index>(q[0]));
        owner.push_back(static_cast<int>(q[1]));
        flags.push_back(static_cast<std::uint64_t>(q[2]));
        volume.push_back(q[3]);
        mass.push_back(q[4]);
        q += 5;
        for (auto* v : {&X, &x, &this->v}) {
            Vec<D> e;
            for (int a = 0; a < D; ++a) e[a] = q[a];
            v->push_back(e);
            q += D;
        }
        if (with_F) {
            Mat<D> m;
            for (int a = 0; a < D; ++a)
                for (int b = 0; b < D; ++b) m(a, b) = q[a * D + b];
            F.push_back(m);
            q += D * D;
        }
        if (with_force) {
            Vec<D> e;
            for (int a = 0; a < D; ++a) e[a] = q[a];
            force.push_back(e);
            q += D;
        }
        if (with_power) {
            Vec<D> e;
            for (int a = 0; a < D; ++a) e[a] = q[a];
            power.push_back(e);
        }
    }
}

template <int D>
Particles<D> Particles<D>::subset(std::span<const std::size_t> keep) const {
    Particles<D> s;
    s.with_F = with_F, s.with_force = with_force, s.with_power = with_power;
    const auto take = [&](auto& to, const auto& from) {
        if (from.empty()) return;
        to.reserve(keep.size());
        for (std::size_t k : keep) to.push_back(from[k]);
    };
    take(s.index, index), take(s.owner, owner), take(s.flags, flags), take(s.volume, volume), take(s.mass, mass);
    take(s.X, X), take(s.x, x), take(s.v, v), take(s.F, F), take(s.force, force), take(s.power, power);
    return s;
}

template <int D>
void Particles<D>::append(const Particles& o) {
    const auto add = [](auto& to, const auto& from) { to.insert(to.end(), from.begin(), from.end()); };
    add(index, o.index), add(owner, o.owner), add(flags, o.flags), add(volume, o.volume), add(mass, o.mass);
    add(X, o.X), add(x, o.x), add(v, o.v), add(F, o.F), add(force, o.force), add(power, o.power);
}

namespace {

/// Sends out[q] (records) to each rank q that has any and returns what comes here (Receive::Any).
template <int D>
Particles<D> send_records(const PartContext<D>& c, const Particles<D>& like, const std::vector<std::vector<double>>& out) {
    std::vector<Outgoing> msgs;
    for (int q = 0; q < c.comm.size(); ++q)
        if (!out[static_cast<std::size_t>(q)].empty()) msgs.push_back({q, out[static_cast<std::size_t>(q)]});
    std::vector<Incoming> in;
    exchange(c.comm, msgs, in, Receive::Any, (*c.tag)++);
    Particles<D> got;
    got.with_F = like.with_F, got.with_force = like.with_force, got.with_power = like.with_power;
    for (const Incoming& m : in) got.unpack(m.data);
    return got;
}

template <int D>
struct Box {
    std::array<double, D> lo, hi;
};

}  // namespace

template <int D>
Particles<D> migrate(const PartContext<D>& c, const Particles<D>& own, std::span<const int> owners) {
    const int me = c.comm.rank();
    std::vector<std::vector<double>> out(static_cast<std::size_t>(c.comm.size()));
    std::vector<std::size_t> stay;
    for (std::size_t k = 0; k < own.size(); ++k) {
        const int q = owners[k];
        if (q == me)
            stay.push_back(k);
        else
            own.pack(k, out[static_cast<std::size_t>(q)]);
    }
    Particles<D> mine = own.subset(stay);
    mine.append(send_records(c, own, out));
    std::fill(mine.owner.begin(), mine.owner.end(), me);
    return mine;
}

template <int D>
Particles<D> candidates(const PartContext<D>& c, const Particles<D>& own) {
    const int me = c.comm.rank(), ranks = c.comm.size();
    // Every rank's bounding boxes of its own particles in x and in X (empty: inverted).
    std::vector<double> box(4 * D);
    for (int a = 0; a < D; ++a) {
        box[static_cast<std::size_t>(a)] = box[static_cast<std::size_t>(2 * D + a)] = std::numeric_limits<double>::infinity();
        box[static_cast<std::size_t>(D + a)] = box[static_cast<std::size_t>(3 * D + a)] = -std::numeric_limits<double>::infinity();
    }
    for (std::size_t k = 0; k < own.size(); ++k)
        for (int a = 0; a < D; ++a) {
            box[static_cast<std::size_t>(a)] = std::min(box[static_cast<std::size_t>(a)], own.x[k][a]);
            box[static_cast<std::size_t>(D + a)] = std::max(box[static_cast<std::size_t>(D + a)], own.x[k][a]);
            box[static_cast<std::size_t>(2 * D + a)] = std::min(box[static_cast<std::size_t>(2 * D + a)], own.X[k][a]);
            box[static_cast<std::size_t>(3 * D + a)] = std::max(box[static_cast<std::size_t>(3 * D + a)], own.X[k][a]);
        }
    const std::vector<char> bytes = c.comm.allgather_bytes(box.data(), box.size() * sizeof(double));
    std::vector<double> boxes(bytes.size() / sizeof(double));
    std::memcpy(boxes.data(), bytes.data(), bytes.size());
    const auto near = [&](const Vec<D>& p, const double* lo, const double* hi, double r) {
        for (int a = 0; a < D; ++a)
            if (p[a] < lo[a] - r || p[a] > hi[a] + r) return false;
        return true;
    };
    std::vector<std::vector<double>> out(static_cast<std::size_t>(ranks));
    for (int q = 0; q < ranks; ++q) {
        if (q == me) continue;
        const double* b = boxes.data() + static_cast<std::size_t>(q) * 4 * D;
        for (std::size_t k = 0; k < own.size(); ++k)
            if (near(own.x[k], b, b + D, c.reach) || near(own.X[k], b + 2 * D, b + 3 * D, c.radius))
                own.pack(k, out[static_cast<std::size_t>(q)]);
    }
    return send_records(c, own, out);
}

template <int D>
Part<D> make_part(const PartContext<D>& c, Particles<D> own, Particles<D> cand, ThreadPool& pool,
                  const std::vector<Vec<D>>& symmetry, const std::vector<RigidShape<D>>& shapes, double particle_cost) {
    const int me = c.comm.rank();
    // Own and candidates together, in the engine's order (keys by X and index).
    Particles<D> all = std::move(own);
    const std::size_t n_own = all.size();
    all.append(cand);
    cand = Particles<D>{};
    std::vector<std::pair<OrderKey, std::size_t>> keyed(all.size());
    for (std::size_t k = 0; k < all.size(); ++k) keyed[k] = {c.order.key(all.X[k], all.index[k]), k};
    std::sort(keyed.begin(), keyed.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
    for (std::size_t k = 1; k < keyed.size(); ++k)
        if (keyed[k].first == keyed[k - 1].first)
            throw std::logic_error("distributed part: particle " + std::to_string(keyed[k].first.index) + " held twice");
    std::vector<std::size_t> sorted(keyed.size());
    for (std::size_t k = 0; k < keyed.size(); ++k) sorted[k] = keyed[k].second;
    std::vector<char> mine(all.size());
    for (std::size_t k = 0; k < keyed.size(); ++k) mine[k] = sorted[k] < n_own;
    all = all.subset(sorted);
    const Index n = static_cast<Index>(all.size());

    // The relations: neighbours in X within the radius, and (the updated family) in x within
    // reach, visited from the own particles without storing their lists (which would be the
    // set-up's peak): each own particle's load, the ghosts to keep, and the ranks each own
    // particle goes to (those owning one of its neighbours, by the same relations, which its
    // peers find too). Without pair loads only the own particles near another rank's are
    // visited (the others have no ghost neighbour and go nowhere).
    std::vector<char> foreign;
    if (!c.pair_loads && !(c.reach > c.radius))
        for (char m : mine) foreign.push_back(m ? 0 : 1);
    std::vector<char> keep(mine);
    std::vector<std::int64_t> pairs(static_cast<std::size_t>(n), 0);
    std::vector<std::pair<Index, int>> sends;  // (own particle, rank), ascending
    {
        FieldStore<D> s;
        s.allocate(Field::Position, n);
        std::vector<int> to;
        Index at = -1;
        const auto flush = [&] {
            std::sort(to.begin(), to.end());
            to.erase(std::unique(to.begin(), to.end()), to.end());
            for (int q : to) sends.emplace_back(at, q);
            to.clear();
        };
        const auto relation = [&](const std::vector<Vec<D>>& p, double r, bool count) {
            const auto view = s.vec(Field::Position);
            for (Index k = 0; k < n; ++k) view.set(k, p[static_cast<std::size_t>(k)]);
            visit_neighbours<D>(
                std::as_const(s).vec(Field::Position), n, r, [&](Index i) { return mine[static_cast<std::size_t>(i)] != 0; },
                [&](Index i, Index j) {
                    if (i != at) flush(), at = i;
                    if (count) ++pairs[static_cast<std::size_t>(i)];
                    keep[static_cast<std::size_t>(j)] = 1;
                    if (const int q = all.owner[static_cast<std::size_t>(j)]; q != me) to.push_back(q);
                },
                count && !foreign.empty() ? foreign.data() : nullptr);
            flush();
            at = -1;
        };
        relation(all.X, c.radius, true);
        if (c.reach > c.radius) relation(all.x, c.reach, false);
        std::sort(sends.begin(), sends.end());
        sends.erase(std::unique(sends.begin(), sends.end()), sends.end());
    }
    std::vector<std::int64_t> loads;
    for (Index i = 0; i < n; ++i)
        if (mine[static_cast<std::size_t>(i)])
            loads.push_back(c.pair_loads ? pairs[static_cast<std::size_t>(i)] + static_cast<std::int64_t>(particle_cost)
                                         : std::max<std::int64_t>(1, static_cast<std::int64_t>(particle_cost)));
    pairs = {};
    // The halo plan, in the kept particles' numbering.
    std::vector<Index> local(static_cast<std::size_t>(n), -1);
    std::vector<std::size_t> kept;
    for (Index i = 0; i < n; ++i)
        if (keep[static_cast<std::size_t>(i)]) local[static_cast<std::size_t>(i)] = static_cast<Index>(kept.size()), kept.push_back(static_cast<std::size_t>(i));
    Part<D> part;
    std::vector<HaloPlan::Peer> peers(static_cast<std::size_t>(c.comm.size()));
    for (int r = 0; r < c.comm.size(); ++r) peers[static_cast<std::size_t>(r)].rank = r;
    for (std::size_t k : kept) {
        const int o = all.owner[k];
        if (o != me) peers[static_cast<std::size_t>(o)].recv.push_back(local[k]);
    }
    for (const auto& [i, q] : sends) peers[static_cast<std::size_t>(q)].send.push_back(local[static_cast<std::size_t>(i)]);
    for (auto& p : peers)
        if (!p.send.empty() || !p.recv.empty()) part.plan.peers.push_back(std::move(p));
    part.held = all.subset(kept);
    all = Particles<D>{};
    part.loads = std::move(loads);
    const Particles<D>& h = part.held;
    part.plan.owner = h.owner;

    // The part's body and its place in the whole one.
    Body<D>& b = part.body;
    b.position = h.x;
    b.velocity = h.v;
    b.volume = h.volume;
    b.mass = h.mass;
    b.symmetry.resize(symmetry.size());
    for (std::size_t s = 0; s < symmetry.size(); ++s) b.symmetry[s].normal = symmetry[s];
    BodyPart<D>& info = part.info;
    for (std::size_t k = 0; k < h.size(); ++k) {
        const bool own_k = h.owner[k] == me;
        if (own_k) {
            if (info.owned.empty() || info.owned.back().end != static_cast<Index>(k))
                info.owned.push_back({static_cast<Index>(k), static_cast<Index>(k) + 1});
            else
                ++info.owned.back().end;
        }
        // Constraints on every particle of the part (a ghost's velocity is its owner's anyway).
        if (h.flags[k] & 1u) b.fixed.push_back(static_cast<Index>(k));
        for (std::size_t s = 0; s < symmetry.size(); ++s)
            if ((h.flags[k] >> (s + 1)) & 1u) b.symmetry[s].particles.push_back(static_cast<Index>(k));
        info.body_index.push_back(h.index[k]);
        info.order_key.push_back(c.order.key(h.X[k], h.index[k]));
    }
    b.shapes = shapes;
    if (info.owned.empty())
        throw std::invalid_argument("distributed part: rank " + std::to_string(me) + " owns no particle (use fewer ranks)");
    return part;
}

template struct Particles<2>;
template struct Particles<3>;
template Particles<2> migrate<2>(const PartContext<2>&, const Particles<2>&, std::span<const int>);
template Particles<3> migrate<3>(const PartContext<3>&, const Particles<3>&, std::span<const int>);
template Particles<2> candidates<2>(const PartContext<2>&, const Particles<2>&);
template Particles<3> candidates<3>(const PartContext<3>&, const Particles<3>&);
template Part<2> make_part<2>(const PartContext<2>&, Particles<2>, Particles<2>, ThreadPool&, const std::vector<Vec<2>>&,
                              const std::vector<RigidShape<2>>&, double);
template Part<3> make_part<3>(const PartContext<3>&, Particles<3>, Particles<3>, ThreadPool&, const std::vector<Vec<3>>&,
                              const std::vector<RigidShape<3>>&, double);

}  // namespace ulsph::comm::detail
