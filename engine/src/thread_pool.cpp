#include "ulsph/thread_pool.hpp"

#include <limits>
#include <stdexcept>

#if defined(__x86_64__) || defined(__i386__)
#include <immintrin.h>
#endif
#if defined(__linux__)
#include <linux/futex.h>
#include <sys/syscall.h>
#include <unistd.h>
#endif

namespace ulsph {
namespace {

inline void cpu_relax() {
#if defined(__x86_64__) || defined(__i386__)
    _mm_pause();
#else
    std::this_thread::yield();
#endif
}

/// How long a thread spins for the next loop (a worker) or for the last chunks (the caller)
/// before it sleeps on a futex: 4096 pause instructions (some tens of microseconds), longer than
/// the gaps between the loops of one step, so that a small scene's loops do not each pay a
/// futex wake-up. Measured on the 2-D plate (4.8k particles, bench_throughput, 2 threads, AMD EPYC,
/// quiet machine): 20.4 M particle-steps/s with 4096 against 14.3 M/s with 64. On a machine whose
/// cores are all busy with other processes a long spin costs instead (64 was measured better there
/// at load 12); docs/PERFORMANCE.md has both.
constexpr int spin_rounds = 4096;

/// Spins until ready() or spin_rounds pauses; true if ready.
template <class Ready>
bool spin_until(Ready&& ready) {
    for (int k = 0; k < spin_rounds; ++k) {
        if (ready()) return true;
        cpu_relax();
    }
    return ready();
}

constexpr std::uint64_t chunk_mask = 0xffffffffu;

// Sleeping and waking on a 32-bit word. The futex is called directly on Linux: libstdc++ 12's
// std::atomic<>::wait was seen to miss a notify_all here (a worker never woke at shutdown).
#if defined(__linux__)
void sleep_while_equal(std::atomic<std::uint32_t>& word, std::uint32_t value) {
    static_assert(sizeof(std::atomic<std::uint32_t>) == sizeof(std::uint32_t));
    syscall(SYS_futex, reinterpret_cast<std::uint32_t*>(&word), FUTEX_WAIT_PRIVATE, value, nullptr, nullptr, 0);
}
void wake_all(std::atomic<std::uint32_t>& word) {
    syscall(SYS_futex, reinterpret_cast<std::uint32_t*>(&word), FUTEX_WAKE_PRIVATE, INT32_MAX, nullptr, nullptr, 0);
}
#else
void sleep_while_equal(std::atomic<std::uint32_t>& word, std::uint32_t value) { word.wait(value); }
void wake_all(std::atomic<std::uint32_t>& word) { word.notify_all(); }
#endif

}  // namespace

ThreadPool::ThreadPool(int threads) {
    if (threads <= 0) threads = static_cast<int>(std::thread::hardware_concurrency());
    if (threads <= 0) threads = 1;
    participants_ = threads;
    tickets_ = std::make_unique<Ticket[]>(static_cast<std::size_t>(threads));
    workers_.reserve(static_cast<std::size_t>(threads - 1));
    for (int t = 1; t < threads; ++t) workers_.emplace_back([this, t] { worker_loop(t); });
}

ThreadPool::~ThreadPool() {
    stop_.store(true);
    job_.fetch_add(1);
    wake_all(job_);
    for (auto& w : workers_) w.join();
}

void ThreadPool::run_chunk(void* object, void (*call)(void*, Index), Index c) {
    try {
        call(object, c);
    } catch (...) {
        std::lock_guard<std::mutex> lock(error_mutex_);
        if (error_chunk_ < 0 || c < error_chunk_) {
            error_chunk_ = c;
            error_ = std::current_exception();
        }
    }
}

void ThreadPool::work_on(std::uint32_t job, int me) {
    // A seqlock read of the job's task: the caller closes every ticket (tagged with the next job)
    // before it rewrites the task, so a task read between an open ticket of this job and a second
    // look at the same ticket is this job's own. Claims then succeed only while a ticket is still
    // this job's, that is while the caller waits for it.
    std::atomic<std::uint64_t>& mine = tickets_[static_cast<std::size_t>(me)].value;
    const std::uint64_t first = mine.load(std::memory_order_acquire);
    if ((first >> 32) != job || (first & chunk_mask) == chunk_mask) return;
    void* object = task_object_.load(std::memory_order_relaxed);
    void (*call)(void*, Index) = task_call_.load(std::memory_order_relaxed);
    const std::uint32_t chunks = chunks_.load(std::memory_order_relaxed);
    std::atomic_thread_fence(std::memory_order_acquire);
    if ((mine.load(std::memory_order_relaxed) >> 32) != job) return;
    const auto P = static_cast<std::uint64_t>(participants_);
    // Finished chunks are counted once, when nothing is left to claim: one shared write per
    // participant and loop rather than one per chunk.
    std::uint32_t finished = 0;
    const auto report = [&] {
        // seq_cst with the caller's store of caller_sleeping_: one of the two sees the other.
        if (finished > 0 && done_.fetch_add(finished) + finished == chunks && caller_sleeping_.load()) wake_all(done_);
    };
    for (int k = 0; k < participants_; ++k) {
        const auto q = static_cast<std::uint64_t>((me + k) % participants_);
        const auto end = static_cast<std::uint32_t>((q + 1) * chunks / P);
        std::atomic<std::uint64_t>& ticket = tickets_[q].value;
        std::uint64_t t = ticket.load(std::memory_order_acquire);
        for (;;) {
            if ((t >> 32) != job) return report();  // the job is over: nothing left anywhere
            if ((t & chunk_mask) >= end) break;  // this block is done (or closed): the next one
            if (!ticket.compare_exchange_weak(t, t + 1, std::memory_order_acq_rel, std::memory_order_acquire)) continue;
            run_chunk(object, call, static_cast<Index>(t & chunk_mask));
            ++finished;
            t = ticket.load(std::memory_order_acquire);
        }
    }
    report();
}

void ThreadPool::worker_loop(int me) {
    std::uint32_t seen = 0;  // not job_'s value now: the first job, or the stop, may come before
    for (;;) {
        if (!spin_until([&] { return job_.load(std::memory_order_acquire) != seen; })) {
            // seq_cst with the caller's increment of job_: either it sees a sleeper and
            // notifies, or this thread sees the new job before it sleeps.
            sleeping_workers_.fetch_add(1);
            while (job_.load() == seen) sleep_while_equal(job_, seen);
            sleeping_workers_.fetch_sub(1);
        }
        seen = job_.load(std::memory_order_acquire);
        if (stop_.load()) return;
        work_on(seen, me);
    }
}

void ThreadPool::wait_done(std::uint32_t chunks) {
    if (spin_until([&] { return done_.load(std::memory_order_acquire) == chunks; })) return;
    caller_sleeping_.store(true);
    for (std::uint32_t d = done_.load(); d != chunks; d = done_.load()) sleep_while_equal(done_, d);
    caller_sleeping_.store(false);
}

void ThreadPool::rethrow_first_error() {
    if (!error_) return;
    std::exception_ptr e = std::move(error_);
    error_ = nullptr;
    error_chunk_ = -1;
    std::rethrow_exception(e);
}

void ThreadPool::run_chunks(Index chunks, ChunkTask task) {
    if (chunks <= 0) return;
    if (chunks >= static_cast<Index>(chunk_mask))
        throw std::length_error("thread pool: 2^32 - 1 chunks or more in one loop");
    if (executor_) {
        // Nothing throws into the host's executor: each chunk keeps its own exception. The
        // std::function holds two pointers, within its small-object buffer: no allocation.
        executor_->run(chunks, [this, &task](Index c) { run_chunk(task.object(), task.call(), c); });
    } else if (workers_.empty() || chunks == 1) {
        for (Index c = 0; c < chunks; ++c) run_chunk(task.object(), task.call(), c);
    } else {
        const std::uint32_t job = job_.load(std::memory_order_relaxed) + 1;  // only this thread writes it
        const auto n = static_cast<std::uint32_t>(chunks);
        // Closed first (no chunk to claim, and a late reader of the task sees the job change),
        // then the task, then open, each block at its first chunk.
        const auto tag = std::uint64_t(job) << 32;
        for (int p = 0; p < participants_; ++p) tickets_[static_cast<std::size_t>(p)].value.store(tag | chunk_mask, std::memory_order_relaxed);
        std::atomic_thread_fence(std::memory_order_release);
        task_object_.store(task.object(), std::memory_order_relaxed);
        task_call_.store(task.call(), std::memory_order_relaxed);
        chunks_.store(n, std::memory_order_relaxed);
        done_.store(0, std::memory_order_relaxed);
        const auto P = static_cast<std::uint64_t>(participants_);
        for (int p = 0; p < participants_; ++p)
            tickets_[static_cast<std::size_t>(p)].value.store(tag | (std::uint64_t(p) * n / P), std::memory_order_release);
        job_.store(job);
        if (sleeping_workers_.load() > 0) wake_all(job_);
        work_on(job, 0);
        wait_done(n);
    }
    rethrow_first_error();
}

}  // namespace ulsph
