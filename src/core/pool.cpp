// The Workspace's worker threads (pool.hpp).
#include "pool.hpp"

#include <chrono>

#if defined(__x86_64__) || defined(__i386__)
#include <immintrin.h>
#endif

namespace cobotsafe::detail {

namespace {

// One step of a busy wait: a pause (it lets the core's other hardware thread run and keeps the wait from flooding the
// memory system), or a yield where there is no such instruction.
inline void spin_pause() noexcept {
#if defined(__x86_64__) || defined(__i386__)
    _mm_pause();
#else
    std::this_thread::yield();
#endif
}

// Waits up to spin_time for done() to hold, busy; returns whether it did. The first microseconds with pauses only,
// the rest yielding the CPU at each step: on a machine with more runnable threads than CPUs the thread waited for may
// be waiting for this CPU (a pure spin then holds it off for a whole time slice).
template <class Done>
bool spin_until(Done done) noexcept {
    using clock = std::chrono::steady_clock;
    const clock::time_point start = clock::now();
    const clock::time_point pausing_until = start + ThreadPool::pause_time, until = start + ThreadPool::spin_time;
    for (;;) {
        for (int i = 0; i < 32; ++i) {
            if (done()) return true;
            spin_pause();
        }
        const clock::time_point now = clock::now();
        if (now >= until) return done();
        if (now >= pausing_until) std::this_thread::yield();
    }
}

}  // namespace

ThreadPool::ThreadPool(std::size_t threads) {
    for (std::size_t t = 1; t < threads; ++t) workers_.emplace_back([this, t] { work(t); });
}

ThreadPool::~ThreadPool() {
    {
        std::lock_guard<std::mutex> lock(mutex_);
        stopping_.store(true);
        generation_.fetch_add(1);  // ends the spinning waits too
    }
    start_.notify_all();
    for (std::thread& w : workers_) w.join();
}

void ThreadPool::run(void (*job)(void*, std::size_t), void* context) noexcept {
    if (workers_.empty()) {
        job(context, 0);
        return;
    }
    job_ = job, context_ = context;
    running_.store(workers_.size());
    generation_.fetch_add(1);  // publishes job_ and context_ to the workers (sequentially consistent)
    // A worker that went to sleep is woken; one still spinning sees the new generation by itself. (A worker counts
    // itself asleep, under the mutex, before it checks the generation a last time: either it sees this job, or
    // this load sees it asleep.)
    if (sleeping_.load() > 0) {
        std::lock_guard<std::mutex> lock(mutex_);
        start_.notify_all();
    }
    job(context, 0);
    if (spin_until([this] { return running_.load() == 0; })) return;
    std::unique_lock<std::mutex> lock(mutex_);
    caller_waiting_.store(true);
    finished_.wait(lock, [this] { return running_.load() == 0; });
    caller_waiting_.store(false);
}

void ThreadPool::work(std::size_t thread) noexcept {
    std::size_t seen = 0;
    for (;;) {
        if (!spin_until([&] { return generation_.load() != seen; })) {
            std::unique_lock<std::mutex> lock(mutex_);
            sleeping_.fetch_add(1);
            start_.wait(lock, [&] { return generation_.load() != seen; });
            sleeping_.fetch_sub(1);
        }
        if (stopping_.load()) return;
        seen = generation_.load();
        job_(context_, thread);
        if (running_.fetch_sub(1) == 1 && caller_waiting_.load()) {
            std::lock_guard<std::mutex> lock(mutex_);
            finished_.notify_one();
        }
    }
}

}  // namespace cobotsafe::detail
