#include "ulsph/comm/communicator.hpp"

#include <algorithm>
#include <limits>
#include <stdexcept>

namespace ulsph::comm {

namespace {

void check(int code, const char* what) {
    if (code != MPI_SUCCESS) throw std::runtime_error(std::string("MPI: ") + what + " failed: " + error_string(code));
}

}  // namespace

std::string error_string(int code) {
    char text[MPI_MAX_ERROR_STRING];
    int len = 0;
    if (MPI_Error_string(code, text, &len) != MPI_SUCCESS) return "MPI error " + std::to_string(code);
    return std::string(text, static_cast<std::size_t>(len));
}

Session::Session(int* argc, char*** argv) {
    int ready = 0;
    MPI_Initialized(&ready);
    if (ready) return;
    int provided = 0;
    check(MPI_Init_thread(argc, argv, MPI_THREAD_FUNNELED, &provided), "MPI_Init_thread");
    owns_ = true;
    // Errors come back as codes (and become exceptions with the message) instead of aborting.
    MPI_Comm_set_errhandler(MPI_COMM_WORLD, MPI_ERRORS_RETURN);
}

Session::~Session() {
    int done = 0;
    MPI_Finalized(&done);
    if (owns_ && !done) MPI_Finalize();
}

Communicator::Communicator(MPI_Comm comm) : comm_(comm) {
    check(MPI_Comm_rank(comm_, &rank_), "MPI_Comm_rank");
    check(MPI_Comm_size(comm_, &size_), "MPI_Comm_size");
}

std::vector<char> Communicator::allgather_bytes(const void* data, std::size_t bytes) const {
    if (bytes > static_cast<std::size_t>(std::numeric_limits<int>::max()))
        throw std::runtime_error("MPI: a rank's part of a gather is " + std::to_string(bytes) + " bytes, above MPI's int count");
    const int mine = static_cast<int>(bytes);
    std::vector<int> counts(static_cast<std::size_t>(size_)), displs(static_cast<std::size_t>(size_));
    check(MPI_Allgather(&mine, 1, MPI_INT, counts.data(), 1, MPI_INT, comm_), "MPI_Allgather");
    long long total = 0;
    for (int r = 0; r < size_; ++r) {
        displs[static_cast<std::size_t>(r)] = static_cast<int>(total);
        total += counts[static_cast<std::size_t>(r)];
    }
    if (total > std::numeric_limits<int>::max())
        throw std::runtime_error("MPI: a gather of " + std::to_string(total) + " bytes is above MPI's int count");
    std::vector<char> all(static_cast<std::size_t>(total));
    check(MPI_Allgatherv(data, mine, MPI_BYTE, all.data(), counts.data(), displs.data(), MPI_BYTE, comm_),
          "MPI_Allgatherv");
    return all;
}

double Communicator::max(double v) const {
    double out = v;
    check(MPI_Allreduce(&v, &out, 1, MPI_DOUBLE, MPI_MAX, comm_), "MPI_Allreduce (max)");
    return out;
}

double Communicator::min(double v) const {
    double out = v;
    check(MPI_Allreduce(&v, &out, 1, MPI_DOUBLE, MPI_MIN, comm_), "MPI_Allreduce (min)");
    return out;
}

void Communicator::sum(std::span<std::int64_t> values) const {
    if (values.size() > static_cast<std::size_t>(std::numeric_limits<int>::max()))
        throw std::runtime_error("MPI: a sum of " + std::to_string(values.size()) + " integers is above MPI's int count");
    check(MPI_Allreduce(MPI_IN_PLACE, values.data(), static_cast<int>(values.size()), MPI_INT64_T, MPI_SUM, comm_),
          "MPI_Allreduce (sum)");
}

void Communicator::sum(std::span<ExactSum> sums) const {
    if (sums.empty()) return;
    std::vector<std::int64_t> words;
    words.reserve(sums.size() * ExactSum::word_count);
    for (ExactSum& s : sums)
        for (std::int64_t w : s.words()) words.push_back(w);
    sum(std::span<std::int64_t>(words));
    for (std::size_t k = 0; k < sums.size(); ++k) {
        const auto w = sums[k].words();
        std::copy(words.begin() + static_cast<std::ptrdiff_t>(k * ExactSum::word_count),
                  words.begin() + static_cast<std::ptrdiff_t>((k + 1) * ExactSum::word_count), w.begin());
        sums[k].words_changed();
    }
}

int Communicator::ranks_per_host() const {
    MPI_Comm host = MPI_COMM_NULL;
    check(MPI_Comm_split_type(comm_, MPI_COMM_TYPE_SHARED, rank_, MPI_INFO_NULL, &host), "MPI_Comm_split_type");
    int mine = 1;
    check(MPI_Comm_size(host, &mine), "MPI_Comm_size");
    check(MPI_Comm_free(&host), "MPI_Comm_free");
    return static_cast<int>(max(static_cast<double>(mine)));
}

bool Communicator::any(bool v) const {
    int in = v ? 1 : 0, out = 0;
    check(MPI_Allreduce(&in, &out, 1, MPI_INT, MPI_LOR, comm_), "MPI_Allreduce (or)");
    return out != 0;
}

void Communicator::barrier() const { check(MPI_Barrier(comm_), "MPI_Barrier"); }

}  // namespace ulsph::comm
