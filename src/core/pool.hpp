// The Workspace's worker threads (Workspace(max_segments, max_points, threads)): started once with the workspace,
// joined with it; a call hands them jobs and waits for each (no thread or allocation per call, no lock held between
// calls; the workers wait busy for a short while after a job, then sleep).
#pragma once

#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstddef>
#include <mutex>
#include <thread>
#include <vector>

namespace cobotsafe::detail {

class ThreadPool {
public:
    // threads - 1 workers (the calling thread is the first of the threads that run a job).
    explicit ThreadPool(std::size_t threads);
    ~ThreadPool();
    ThreadPool(const ThreadPool&) = delete;
    ThreadPool& operator=(const ThreadPool&) = delete;

    std::size_t threads() const noexcept { return workers_.size() + 1; }

    // Runs job(context, t) on every thread t = 0 .. threads() - 1, t = 0 on the caller, and returns once all have
    // returned. The job must not throw.
    void run(void (*job)(void* context, std::size_t thread), void* context) noexcept;

    // How long a worker waits busy for the next job, and the caller for the workers to finish, before sleeping on a
    // condition variable: a call hands out several jobs in a row (the cloud's passes, then the pair scan), and
    // waking a sleeping thread costs tens of microseconds (47 us p50 on the VM of docs/benchmarks.md), more than
    // a pass on a part of the cloud. After a call the workers spin this long, then sleep until the next.
    // The first pause_time of it with pause instructions only, the rest yielding the CPU at each step.
    static constexpr std::chrono::microseconds spin_time{200}, pause_time{10};

private:
    void work(std::size_t thread) noexcept;

    std::vector<std::thread> workers_;
    std::mutex mutex_;
    std::condition_variable start_, finished_;
    std::atomic<std::size_t> generation_{0};  // the job's number: a worker runs each once
    std::atomic<std::size_t> running_{0};     // workers still in the current job
    std::atomic<std::size_t> sleeping_{0};    // workers asleep on start_
    std::atomic<bool> caller_waiting_{false}; // the caller asleep on finished_
    std::atomic<bool> stopping_{false};
    // The current job, written by the caller before generation_ is advanced, read by the workers after they see it.
    void (*job_)(void*, std::size_t) = nullptr;
    void* context_ = nullptr;
};

// Runs part(t) for t = 0 .. parts - 1 on the pool's threads (t = 0 on the caller; parts at most pool.threads()), and
// returns once all have returned. part must not throw.
template <class Part>
void run_parts(ThreadPool& pool, std::size_t parts, Part& part) noexcept {
    if (parts <= 1) {
        part(std::size_t{0});
        return;
    }
    struct Job {
        Part& part;
        std::size_t parts;
        static void run(void* context, std::size_t thread) noexcept {
            const Job& job = *static_cast<const Job*>(context);
            if (thread < job.parts) job.part(thread);
        }
    } job{part, parts};
    pool.run(&Job::run, &job);
}

// Items [begin, end) of part t when n items are split into `parts` contiguous parts whose boundaries are multiples of
// `align` (so that each part's vector loops run whole vectors); the last part ends at n.
struct PartRange {
    std::size_t begin, end;
};
inline PartRange part_range(std::size_t n, std::size_t parts, std::size_t t, std::size_t align) noexcept {
    const auto boundary = [&](std::size_t u) { return u >= parts ? n : std::min(n, n / parts * u / align * align); };
    return {boundary(t), boundary(t + 1)};
}

}  // namespace cobotsafe::detail
