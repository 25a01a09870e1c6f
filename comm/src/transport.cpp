#include "ulsph/comm/transport.hpp"

#include <algorithm>
#include <limits>
#include <stdexcept>
#include <string>

namespace ulsph::comm {
namespace {

void check(int code, const char* what) {
    if (code != MPI_SUCCESS) throw std::runtime_error(std::string("MPI: ") + what + " failed: " + error_string(code));
}

int count_of(std::size_t n) {
    if (n > static_cast<std::size_t>(std::numeric_limits<int>::max()))
        throw std::runtime_error("MPI: a message of " + std::to_string(n) + " doubles is above MPI's int count");
    return static_cast<int>(n);
}

}  // namespace

namespace {

/// Receive::Any by the nonblocking consensus of Hoefler, Siebert and Lumsdaine (2010): each message
/// goes by a synchronous send, which completes once its receiver has matched it; the receivers
/// take what their probes find; a rank whose sends have all completed enters a nonblocking
/// barrier and keeps receiving until every rank has entered it, when nothing is left in flight.
/// No rank learns anything of the ranks that send it nothing (no count per rank is reduced).
void exchange_any(MPI_Comm c, std::span<const Outgoing> out, std::vector<Incoming>& in, int tag) {
    in.clear();
    std::vector<MPI_Request> sends(out.size());
    for (std::size_t k = 0; k < out.size(); ++k)
        check(MPI_Issend(out[k].data.data(), count_of(out[k].data.size()), MPI_DOUBLE, out[k].rank, tag, c, &sends[k]),
              "MPI_Issend");
    MPI_Request barrier = MPI_REQUEST_NULL;
    bool in_barrier = false;
    for (;;) {
        int flag = 0;
        MPI_Status status;
        check(MPI_Iprobe(MPI_ANY_SOURCE, tag, c, &flag, &status), "MPI_Iprobe");
        if (flag) {
            int count = 0;
            check(MPI_Get_count(&status, MPI_DOUBLE, &count), "MPI_Get_count");
            Incoming& m = in.emplace_back();
            m.rank = status.MPI_SOURCE;
            m.data.resize(static_cast<std::size_t>(count));
            check(MPI_Recv(m.data.data(), count, MPI_DOUBLE, m.rank, tag, c, MPI_STATUS_IGNORE), "MPI_Recv");
            continue;
        }
        if (!in_barrier) {
            int done = 0;
            check(MPI_Testall(static_cast<int>(sends.size()), sends.data(), &done, MPI_STATUSES_IGNORE), "MPI_Testall");
            if (done) {
                check(MPI_Ibarrier(c, &barrier), "MPI_Ibarrier");
                in_barrier = true;
            }
        } else {
            int done = 0;
            check(MPI_Test(&barrier, &done, MPI_STATUS_IGNORE), "MPI_Test");
            if (done) break;
        }
    }
    std::sort(in.begin(), in.end(), [](const Incoming& a, const Incoming& b) { return a.rank < b.rank; });
}

}  // namespace

void exchange(const Communicator& comm, std::span<const Outgoing> out, std::vector<Incoming>& in, Receive how, int tag) {
    const MPI_Comm c = comm.get();
    for (const Outgoing& m : out)
        if (m.rank == comm.rank()) throw std::logic_error("comm::exchange: a message to this rank itself");
    if (how == Receive::Any) return exchange_any(c, out, in, tag);
    std::vector<MPI_Request> requests;
    requests.reserve(out.size() + in.size());
    if (how == Receive::Sized)
        for (Incoming& m : in) {
            requests.emplace_back();
            check(MPI_Irecv(m.data.data(), count_of(m.data.size()), MPI_DOUBLE, m.rank, tag, c, &requests.back()),
                  "MPI_Irecv");
        }
    for (const Outgoing& m : out) {
        requests.emplace_back();
        check(MPI_Isend(m.data.data(), count_of(m.data.size()), MPI_DOUBLE, m.rank, tag, c, &requests.back()),
              "MPI_Isend");
    }
    if (how == Receive::Probed) {
        // Each message as it comes (its length from the probe); the sends are already posted.
        for (Incoming& m : in) {
            MPI_Status status;
            check(MPI_Probe(m.rank, tag, c, &status), "MPI_Probe");
            int count = 0;
            check(MPI_Get_count(&status, MPI_DOUBLE, &count), "MPI_Get_count");
            m.data.resize(static_cast<std::size_t>(count));
            check(MPI_Recv(m.data.data(), count, MPI_DOUBLE, m.rank, tag, c, MPI_STATUS_IGNORE), "MPI_Recv");
        }
    }
    check(MPI_Waitall(static_cast<int>(requests.size()), requests.data(), MPI_STATUSES_IGNORE), "MPI_Waitall");
}

}  // namespace ulsph::comm
