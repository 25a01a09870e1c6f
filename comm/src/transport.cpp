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

void exchange(const Communicator& comm, std::span<const Outgoing> out, std::vector<Incoming>& in, Receive how, int tag) {
    const MPI_Comm c = comm.get();
    std::vector<MPI_Request> requests;
    requests.reserve(out.size() + in.size());
    for (const Outgoing& m : out)
        if (m.rank == comm.rank()) throw std::logic_error("comm::exchange: a message to this rank itself");
    if (how == Receive::Any) {
        // How many messages come here: one count per rank, summed over the senders.
        std::vector<int> to(static_cast<std::size_t>(comm.size()), 0);
        for (const Outgoing& m : out) ++to[static_cast<std::size_t>(m.rank)];
        int coming = 0;
        check(MPI_Reduce_scatter_block(to.data(), &coming, 1, MPI_INT, MPI_SUM, c), "MPI_Reduce_scatter_block");
        in.assign(static_cast<std::size_t>(coming), Incoming{});
    }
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
    if (how != Receive::Sized) {
        // Each message as it comes (its length from the probe); the sends are already posted.
        for (Incoming& m : in) {
            MPI_Status status;
            check(MPI_Probe(how == Receive::Any ? MPI_ANY_SOURCE : m.rank, tag, c, &status), "MPI_Probe");
            int count = 0;
            check(MPI_Get_count(&status, MPI_DOUBLE, &count), "MPI_Get_count");
            m.rank = status.MPI_SOURCE;
            m.data.resize(static_cast<std::size_t>(count));
            check(MPI_Recv(m.data.data(), count, MPI_DOUBLE, m.rank, tag, c, MPI_STATUS_IGNORE), "MPI_Recv");
        }
    }
    check(MPI_Waitall(static_cast<int>(requests.size()), requests.data(), MPI_STATUSES_IGNORE), "MPI_Waitall");
    if (how == Receive::Any)
        std::sort(in.begin(), in.end(), [](const Incoming& a, const Incoming& b) { return a.rank < b.rank; });
}

}  // namespace ulsph::comm
