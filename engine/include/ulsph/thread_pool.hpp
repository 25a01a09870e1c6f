/// A persistent thread pool with a chunked parallel-for and deterministic reductions.
///
/// The pool knows nothing of physics. Work over [0, n) is cut into chunks whose boundaries
/// depend only on n and the grain, never on the number of threads, so any computation whose
/// chunks write disjoint data, and any reduction combined in chunk order, is bitwise identical
/// at every thread count.
///
/// A loop costs no allocation and no type erasure beyond one indirect call per chunk: the body
/// is passed by reference (ChunkTask), and between loops the workers spin briefly (bounded,
/// then they sleep on a futex), so that the many short loops of a small scene do not each pay
/// a wake-up.
#pragma once

#include "ulsph/types.hpp"

#include <atomic>
#include <cstdint>
#include <cstring>
#include <exception>
#include <functional>
#include <memory>
#include <mutex>
#include <span>
#include <thread>
#include <type_traits>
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

/// A non-owning reference to a callable void(Index): two pointers, no allocation. The callable
/// must outlive the call it is passed to.
class ChunkTask {
public:
    template <class F, class = std::enable_if_t<!std::is_same_v<std::decay_t<F>, ChunkTask>>>
    ChunkTask(F& f) noexcept  // NOLINT: implicit on purpose, like std::function_ref
        : object_(const_cast<void*>(static_cast<const void*>(std::addressof(f)))),
          call_([](void* o, Index c) { (*static_cast<F*>(o))(c); }) {}
    void operator()(Index c) const { call_(object_, c); }
    void* object() const { return object_; }
    auto call() const { return call_; }

private:
    void* object_;
    void (*call_)(void*, Index);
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
        for_ranges(Index(0), n, std::forward<Body>(body), grain);
    }
    /// The same over [begin, end), in chunks of `grain` from begin.
    template <class Body>
    void for_ranges(Index begin, Index end, Body&& body, Index grain = default_grain) {
        const Index chunks = chunk_count(end - begin, grain);
        auto task = [&](Index c) {
            const Index b = begin + c * grain;
            const Index e = b + grain < end ? b + grain : end;
            body(b, e);
        };
        run_chunks(chunks, task);
    }

    /// Calls body(c.begin, c.end) once per range c of `chunks`, in parallel (a process's own
    /// particles of a distributed body, State::owned_chunks).
    template <class Body>
    void for_chunks(std::span<const IndexRange> chunks, Body&& body) {
        auto task = [&](Index c) { body(chunks[static_cast<std::size_t>(c)].begin, chunks[static_cast<std::size_t>(c)].end); };
        run_chunks(static_cast<Index>(chunks.size()), task);
    }
    /// reduce() over the given ranges as its chunks, combined in their order.
    template <class T, class Partial, class Combine>
    T reduce_chunks(std::span<const IndexRange> chunks, T init, Partial&& partial, Combine&& combine) {
        std::vector<T> parts(chunks.size(), init);
        auto task = [&](Index c) {
            parts[static_cast<std::size_t>(c)] = partial(chunks[static_cast<std::size_t>(c)].begin, chunks[static_cast<std::size_t>(c)].end);
        };
        run_chunks(static_cast<Index>(chunks.size()), task);
        T acc = init;
        for (const T& p : parts) acc = combine(acc, p);
        return acc;
    }

    /// Deterministic reduction: partial(begin, end) per chunk, then combine(acc, part) in chunk
    /// order on the calling thread.
    template <class T, class Partial, class Combine>
    T reduce(Index n, T init, Partial&& partial, Combine&& combine, Index grain = default_grain) {
        return reduce<T>(Index(0), n, init, std::forward<Partial>(partial), std::forward<Combine>(combine), grain);
    }
    template <class T, class Partial, class Combine>
    T reduce(Index begin, Index end, T init, Partial&& partial, Combine&& combine, Index grain = default_grain) {
        const auto count = static_cast<std::size_t>(chunk_count(end - begin, grain));
        std::vector<T> owned;
        T* parts = nullptr;
        if constexpr (std::is_trivially_copyable_v<T> && std::is_trivially_destructible_v<T> &&
                      alignof(T) <= alignof(std::max_align_t)) {
            // Reused storage: a reduction allocates only when it needs more than any before it.
            if (reduce_scratch_.size() * sizeof(std::max_align_t) < count * sizeof(T))
                reduce_scratch_.resize((count * sizeof(T) + sizeof(std::max_align_t) - 1) / sizeof(std::max_align_t));
            parts = std::uninitialized_fill_n(reinterpret_cast<T*>(reduce_scratch_.data()), count, init) - count;
        } else {
            owned.assign(count, init);
            parts = owned.data();
        }
        run_partials(begin, end, partial, grain, parts);
        T acc = init;
        for (std::size_t c = 0; c < count; ++c) acc = combine(acc, parts[c]);
        return acc;
    }

private:
    template <class T, class Partial>
    void run_partials(Index begin, Index end, Partial& partial, Index grain, T* parts) {
        auto task = [&](Index c) {
            const Index b = begin + c * grain;
            const Index e = b + grain < end ? b + grain : end;
            parts[static_cast<std::size_t>(c)] = partial(b, e);
        };
        run_chunks(chunk_count(end - begin, grain), task);
    }
    void run_chunks(Index chunks, ChunkTask task);
    void worker_loop(int me);
    /// Claims and runs chunks of job `job` until none is left (none at all if it is over):
    /// first from participant `me`'s own block, then from the others'.
    void work_on(std::uint32_t job, int me);
    /// Runs chunk c, keeping the exception of the lowest failing chunk.
    void run_chunk(void* object, void (*call)(void*, Index), Index c);
    void wait_done(std::uint32_t chunks);
    void rethrow_first_error();

    Executor* executor_ = nullptr;
    std::vector<std::thread> workers_;

    // The current job. Chunk c of C belongs to participant floor(c P / C) of P (the caller is 0,
    // worker k is k): each participant runs its own contiguous block first, so a loop that follows
    // another touches the data the same core wrote (small scenes live in the cores' caches), then
    // helps with the others' blocks. Each block has a ticket (job << 32 | next chunk of the block
    // to claim), on its own cache line, closed (all ones) while the task is rewritten; a chunk is
    // claimed by a compare-exchange that also checks the job, so a worker that wakes late can
    // never run a chunk of a later job with an earlier job's task (thread_pool.cpp, work_on).
    struct alignas(64) Ticket {
        std::atomic<std::uint64_t> value{0};
    };
    std::atomic<void*> task_object_{nullptr};
    std::atomic<void (*)(void*, Index)> task_call_{nullptr};
    std::atomic<std::uint32_t> chunks_{0};
    std::unique_ptr<Ticket[]> tickets_;
    int participants_ = 1;
    alignas(64) std::atomic<std::uint32_t> done_{0};  ///< chunks of the current job finished
    std::atomic<bool> caller_sleeping_{false};
    alignas(64) std::atomic<std::uint32_t> job_{0};  ///< workers wait for this to change
    std::atomic<int> sleeping_workers_{0};
    std::atomic<bool> stop_{false};

    std::mutex error_mutex_;
    Index error_chunk_ = -1;
    std::exception_ptr error_;
    std::vector<std::max_align_t> reduce_scratch_;
};

}  // namespace ulsph
