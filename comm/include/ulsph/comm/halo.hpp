/// A process's halo: which of its particles each peer holds as ghosts and which of its ghosts
/// each peer owns, and the Distribution (engine/distribution.hpp) that exchanges them over MPI
/// when the pipeline asks (the exchanges the stages' declared gathers place).
#pragma once

#include "ulsph/comm/communicator.hpp"
#include "ulsph/comm/transport.hpp"
#include "ulsph/distribution.hpp"

#include <vector>

namespace ulsph::comm {

/// Local indices of a process's part, ascending on both sides (so the same order): `send` the
/// own particles that are a peer's ghosts, `recv` the ghosts the peer owns.
struct HaloPlan {
    struct Peer {
        int rank = 0;
        std::vector<Index> send;
        std::vector<Index> recv;
    };
    std::vector<Peer> peers;
    /// Each local particle's owner (this rank for its own).
    std::vector<int> owner;
    Index ghosts() const;
    /// Doubles sent per particle-field double, summed over the peers (what one exchange of one
    /// double per particle sends).
    Index sent() const;
};

/// Distribution over an MPI communicator and the current halo plan (set_plan at every new part).
class MpiDistribution final : public Distribution {
public:
    explicit MpiDistribution(Communicator comm) : comm_(comm) {}
    std::vector<char> gather(const void* data, std::size_t bytes) override { return comm_.allgather_bytes(data, bytes); }
    double max(double v) override { return comm_.max(v); }
    void sum(std::span<ExactSum> sums) override { comm_.sum(sums); }
    void exchange(std::span<const Column> particle_columns) override;
    void exchange_pairs(const NeighbourList& neighbours, std::span<const Column> pair_columns) override;
    const Communicator& communicator() const { return comm_; }
    void set_plan(HaloPlan plan) { plan_ = std::move(plan); }
    const HaloPlan& plan() const { return plan_; }
    /// Doubles this process has sent and the exchanges made, since the start.
    double doubles_sent() const { return sent_; }
    std::int64_t exchanges() const { return exchanges_; }

private:
    /// Per peer: pack(peer, buffer) what it gets, count(peer) doubles from it, unpack(peer, data).
    template <class Pack, class Count, class Unpack>
    void transfer(int tag, Pack&& pack, Count&& count, Unpack&& unpack);
    Communicator comm_;
    HaloPlan plan_;
    std::vector<std::vector<double>> send_;
    std::vector<Incoming> recv_;
    double sent_ = 0.0;
    std::int64_t exchanges_ = 0;
};

}  // namespace ulsph::comm
