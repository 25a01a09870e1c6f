/// A persistent thread pool with a chunked parallel-for and deterministic reductions.
///
/// The pool knows nothing of physics. Work over [0, n) is cut into chunks whose boundaries
/// depend only on n and the grain, never on the number of threads, so any computation whose
/// chunks write disjoint data, and any reduction combined in chunk order, is bitwise identical
/// at every thread count.
#pragma once

#include "ulsph/types.hpp"

#include <atomic>
#include <condition_variable>
#include <exception>
#include <functional>
#include <mutex>
#include <thread>
#include <vector>

namespace ulsph {

/// The host's own threads (OpenMP, TBB, a job system), handed to a solver so that the engine
/// never starts threads of its own. run() must call task(c) exactly once for every chunk
/// c in [0, chunks), in any order and on any threads, and return when all have finished. Results
/// do not depend on how the chunks are spread. The tasks never throw (the engine catches inside
/// them and rethrows on its side).
class Executor {
public:
    virtual ~Executor() = default;
    /// How many threads run() uses (reported only; it does not change the results).
    virtual int concurrency() const = 0;
    virtual void run(Index chunks, const std::function<void(Index)>& task) = 0;
};

class ThreadPool {
public:
    /// threads <= 0 picks std::thread::hardware_concurrency(); threads = 1 runs every loop on the
    /// calling thread and starts none.
    explicit ThreadPool(int threads = 0);
    /// Runs every loop through the host's executor, which must outlive the pool; starts no threads.
    explicit ThreadPool(Executor& executor) : executor_(&executor) {}
    ~ThreadPool();
    ThreadPool(const ThreadPool&) = delete;
    ThreadPool& operator=(const ThreadPool&) = delete;

    int threads() const { return executor_ ? executor_->concurrency() : static_cast<int>(workers_.size()) + 1; }

    /// Default number of items per chunk.
    static constexpr Index default_grain = 256;

    static Index chunk_count(Index n, Index grain = default_grain) {
        return n <= 0 ? 0 : (n + grain - 1) / grain;
    }

    /// Calls body(begin, end) once per chunk of [0, n), in parallel. The first exception thrown
    /// by a body (in chunk order) is rethrown to the caller after all chunks have finished.
    template <class Body>
    void for_ranges(Index n, Body&& body, Index grain = default_grain) {
        const Index chunks = chunk_count(n, grain);
        run_chunks(chunks, [&](Index c) {
            const Index b = c * grain;
            const Index e = b + grain < n ? b + grain : n;
            body(b, e);
        });
    }

    /// Deterministic reduction: partial(begin, end) per chunk, then combine(acc, part) in chunk
    /// order on the calling thread.
    template <class T, class Partial, class Combine>
    T reduce(Index n, T init, Partial&& partial, Combine&& combine, Index grain = default_grain) {
        const Index chunks = chunk_count(n, grain);
        std::vector<T> parts(static_cast<std::size_t>(chunks), init);
        run_chunks(chunks, [&](Index c) {
            const Index b = c * grain;
            const Index e = b + grain < n ? b + grain : n;
            parts[static_cast<std::size_t>(c)] = partial(b, e);
        });
        T acc = init;
        for (const T& p : parts) acc = combine(acc, p);
        return acc;
    }

private:
    void run_chunks(Index chunks, const std::function<void(Index)>& task);
    void worker_loop();
    void drain(const std::function<void(Index)>& task, Index chunks);

    Executor* executor_ = nullptr;
    std::vector<std::thread> workers_;
    std::mutex mutex_;
    std::condition_variable wake_;
    std::condition_variable done_;
    const std::function<void(Index)>* task_ = nullptr;
    Index chunks_ = 0;
    std::atomic<Index> next_{0};
    std::atomic<Index> finished_{0};
    std::uint64_t generation_ = 0;
    int busy_workers_ = 0;
    bool stop_ = false;
    std::vector<std::exception_ptr> errors_;
};

}  // namespace ulsph
