/// The one way the distributed engine moves particle data between ranks: messages of doubles,
/// nonblocking, each between a pair of ranks that both know they exchange (halos, migrations,
/// ghosts, a host's own particles). No data goes to a rank that does not need it.
#pragma once

#include "ulsph/comm/communicator.hpp"

#include <span>
#include <vector>

namespace ulsph::comm {

/// A message to a rank: its doubles.
struct Outgoing {
    int rank = 0;
    std::span<const double> data;
};
/// A message from a rank, into `data`.
struct Incoming {
    int rank = 0;
    std::vector<double> data;
};

/// How the receivers know what comes.
enum class Receive {
    Sized,   ///< from the ranks of `in`, each filling its buffer as it is sized (a halo: both sides know the counts)
    Probed,  ///< from the ranks of `in`, of whatever length comes
    Any,     ///< from whichever ranks send to this one: `in` is replaced by their messages, by rank
};

/// Collective over the ranks that take part (with Receive::Any, every rank of the communicator:
/// synchronous sends and a nonblocking barrier tell each when all its messages have come, with no
/// count per rank reduced, so a rank's cost grows with its own messages and log P). Sends every message
/// of `out` and fills `in`; returns when all have arrived. A message to this rank itself is not
/// allowed. `tag` separates exchanges that may overlap.
void exchange(const Communicator& comm, std::span<const Outgoing> out, std::vector<Incoming>& in, Receive how, int tag);

}  // namespace ulsph::comm
