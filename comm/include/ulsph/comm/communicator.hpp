/// MPI, as the distributed engine uses it: a communicator handed in by the host (or the world's,
/// for the command line), and the reductions that keep a run's bits independent of the ranks
/// (exact: maxima, minima, integer sums and ExactSum's words).
#pragma once

#include "ulsph/exact_sum.hpp"

#include <mpi.h>

#include <cstdint>
#include <span>
#include <string>
#include <vector>

namespace ulsph::comm {

/// Initializes MPI for the lifetime of the object unless the host already did (then the host
/// finalizes it). Requests MPI_THREAD_FUNNELED: only the thread that made the object calls MPI;
/// the thread pool's workers never do.
class Session {
public:
    Session(int* argc, char*** argv);
    ~Session();
    Session(const Session&) = delete;
    Session& operator=(const Session&) = delete;

private:
    bool owns_ = false;
};

/// A communicator the engine does not own (MPI_COMM_WORLD or the host's).
class Communicator {
public:
    explicit Communicator(MPI_Comm comm = MPI_COMM_WORLD);
    /// From a Fortran handle (MPI_Fint), as the C API takes it.
    static Communicator from_fortran(MPI_Fint comm) { return Communicator(MPI_Comm_f2c(comm)); }

    MPI_Comm get() const { return comm_; }
    int rank() const { return rank_; }
    int size() const { return size_; }

    /// Every rank's bytes, concatenated in rank order (MPI_Allgatherv).
    std::vector<char> allgather_bytes(const void* data, std::size_t bytes) const;
    /// The largest value over the ranks; exact, so the same on any rank count.
    double max(double v) const;
    double min(double v) const;
    /// Every rank's accumulators added (an integer sum of their words, exact), in place on every rank.
    void sum(std::span<ExactSum> sums) const;
    /// The integers summed over the ranks, in place on every rank.
    void sum(std::span<std::int64_t> values) const;
    /// True on every rank if any rank passed true (a failure seen on one rank stops them all).
    bool any(bool v) const;
    void barrier() const;
    /// Collective: the largest number of this communicator's ranks that share one host's memory
    /// (MPI_Comm_split_type, MPI_COMM_TYPE_SHARED), the same on every rank.
    int ranks_per_host() const;

private:
    MPI_Comm comm_;
    int rank_ = 0;
    int size_ = 1;
};

/// The message of the MPI error code `code`.
std::string error_string(int code);

}  // namespace ulsph::comm
