#include "ulsph/thread_pool.hpp"

namespace ulsph {

ThreadPool::ThreadPool(int threads) {
    if (threads <= 0) threads = static_cast<int>(std::thread::hardware_concurrency());
    if (threads <= 0) threads = 1;
    workers_.reserve(static_cast<std::size_t>(threads - 1));
    for (int t = 1; t < threads; ++t) workers_.emplace_back([this] { worker_loop(); });
}

ThreadPool::~ThreadPool() {
    {
        std::lock_guard<std::mutex> lock(mutex_);
        stop_ = true;
    }
    wake_.notify_all();
    for (auto& w : workers_) w.join();
}

void ThreadPool::drain(const std::function<void(Index)>& task, Index chunks) {
    for (;;) {
        const Index c = next_.fetch_add(1, std::memory_order_relaxed);
        if (c >= chunks) break;
        try {
            task(c);
        } catch (...) {
            std::lock_guard<std::mutex> lock(mutex_);
            errors_[static_cast<std::size_t>(c)] = std::current_exception();
        }
        finished_.fetch_add(1, std::memory_order_acq_rel);
    }
}

void ThreadPool::worker_loop() {
    std::uint64_t seen = 0;
    for (;;) {
        const std::function<void(Index)>* task = nullptr;
        Index chunks = 0;
        {
            std::unique_lock<std::mutex> lock(mutex_);
            wake_.wait(lock, [&] { return stop_ || generation_ != seen; });
            if (stop_) return;
            seen = generation_;
            if (task_ == nullptr) continue;  // woke after that job had already finished
            task = task_;
            chunks = chunks_;
            ++busy_workers_;
        }
        drain(*task, chunks);
        {
            std::lock_guard<std::mutex> lock(mutex_);
            --busy_workers_;
        }
        done_.notify_one();
    }
}

void ThreadPool::run_chunks(Index chunks, const std::function<void(Index)>& task) {
    if (chunks <= 0) return;
    errors_.assign(static_cast<std::size_t>(chunks), nullptr);
    if (executor_) {
        // Nothing throws into the host's executor: each chunk keeps its own exception.
        executor_->run(chunks, [&](Index c) {
            try {
                task(c);
            } catch (...) {
                errors_[static_cast<std::size_t>(c)] = std::current_exception();
            }
        });
    } else if (workers_.empty() || chunks == 1) {
        next_.store(0);
        finished_.store(0);
        drain(task, chunks);
    } else {
        {
            std::lock_guard<std::mutex> lock(mutex_);
            task_ = &task;
            chunks_ = chunks;
            next_.store(0);
            finished_.store(0);
            ++generation_;
        }
        wake_.notify_all();
        drain(task, chunks);
        std::unique_lock<std::mutex> lock(mutex_);
        done_.wait(lock, [&] { return busy_workers_ == 0 && finished_.load() == chunks; });
        task_ = nullptr;
    }
    for (auto& e : errors_)
        if (e) std::rethrow_exception(e);
}

}  // namespace ulsph
