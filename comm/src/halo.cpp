#include "ulsph/comm/halo.hpp"

#include "ulsph/comm/transport.hpp"

namespace ulsph::comm {
namespace {

constexpr int halo_tag = 101, pair_tag = 102;

/// Doubles per particle (or pair) of the columns.
std::size_t width_of(std::span<const Distribution::Column> columns) {
    std::size_t w = 0;
    for (const Distribution::Column& c : columns) w += c.width;
    return w;
}

}  // namespace

Index HaloPlan::ghosts() const {
    Index g = 0;
    for (const Peer& p : peers) g += static_cast<Index>(p.recv.size());
    return g;
}

Index HaloPlan::sent() const {
    Index s = 0;
    for (const Peer& p : peers) s += static_cast<Index>(p.send.size());
    return s;
}

template <class Pack, class Count, class Unpack>
void MpiDistribution::transfer(int tag, Pack&& pack, Count&& count, Unpack&& unpack) {
    const std::size_t np = plan_.peers.size();
    send_.resize(np);
    recv_.resize(np);
    std::vector<Outgoing> out(np);
    for (std::size_t p = 0; p < np; ++p) {
        const HaloPlan::Peer& peer = plan_.peers[p];
        send_[p].clear();
        pack(peer, send_[p]);
        out[p] = {peer.rank, send_[p]};
        recv_[p].rank = peer.rank;
        recv_[p].data.resize(count(peer));
        sent_ += static_cast<double>(send_[p].size());
    }
    comm::exchange(comm_, out, recv_, Receive::Sized, tag);
    for (std::size_t p = 0; p < np; ++p) unpack(plan_.peers[p], recv_[p].data.data());
    ++exchanges_;
}

void MpiDistribution::exchange(std::span<const Column> columns) {
    const std::size_t width = width_of(columns);
    transfer(
        halo_tag,
        [&](const HaloPlan::Peer& peer, std::vector<double>& buf) {
            for (Index i : peer.send)
                for (const Column& c : columns) {
                    const double* v = c.data + static_cast<std::size_t>(i) * c.width;
                    buf.insert(buf.end(), v, v + c.width);
                }
        },
        [&](const HaloPlan::Peer& peer) { return peer.recv.size() * width; },
        [&](const HaloPlan::Peer& peer, const double* at) {
            for (Index i : peer.recv)
                for (const Column& c : columns) {
                    std::copy(at, at + c.width, c.data + static_cast<std::size_t>(i) * c.width);
                    at += c.width;
                }
        });
}

void MpiDistribution::exchange_pairs(const NeighbourList& nl, std::span<const Column> columns) {
    // For a ghost j owned by a peer, the peer holds j's row in full: it sends the entries of the
    // pairs (j, i) with the receiver's own i. Both sides walk the halo lists (ascending) and each
    // row (ascending): the same sequence, since a ghost's row here holds every own particle of
    // this process within reach, as the owner's row does.
    const std::size_t width = width_of(columns);
    const int me = comm_.rank();
    const auto owner = [&](Index q) { return plan_.owner[static_cast<std::size_t>(nl.indices[static_cast<std::size_t>(q)])]; };
    transfer(
        pair_tag,
        [&](const HaloPlan::Peer& peer, std::vector<double>& buf) {
            for (Index j : peer.send)
                for (Index q = nl.begin(j); q < nl.end(j); ++q)
                    if (owner(q) == peer.rank)
                        for (const Column& c : columns) {
                            const double* v = c.data + static_cast<std::size_t>(q) * c.width;
                            buf.insert(buf.end(), v, v + c.width);
                        }
        },
        [&](const HaloPlan::Peer& peer) {
            std::size_t pairs = 0;
            for (Index j : peer.recv)
                for (Index q = nl.begin(j); q < nl.end(j); ++q) pairs += owner(q) == me;
            return pairs * width;
        },
        [&](const HaloPlan::Peer& peer, const double* at) {
            for (Index j : peer.recv)
                for (Index q = nl.begin(j); q < nl.end(j); ++q)
                    if (owner(q) == me)
                        for (const Column& c : columns) {
                            std::copy(at, at + c.width, c.data + static_cast<std::size_t>(q) * c.width);
                            at += c.width;
                        }
        });
}

}  // namespace ulsph::comm
