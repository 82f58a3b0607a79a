// The Workspace's thread pool (src/core/pool.hpp), a building block tested on its own: every part of every job runs
// exactly once and before run() returns, whether the workers are spinning or asleep when a job comes and whether the
// caller or a worker is the last to finish; part_range covers the items exactly, in aligned parts.
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <cstddef>
#include <thread>
#include <vector>

#include "pool.hpp"

namespace {

using cobotsafe::detail::part_range;
using cobotsafe::detail::PartRange;
using cobotsafe::detail::run_parts;
using cobotsafe::detail::ThreadPool;

TEST(ThreadPool, EveryPartRunsOnceBeforeRunReturns) {
    const auto past_spin = ThreadPool::spin_time + std::chrono::microseconds(300);
    for (std::size_t threads = 1; threads <= 4; ++threads) {
        ThreadPool pool(threads);
        ASSERT_EQ(pool.threads(), threads);
        std::vector<std::atomic<int>> runs(threads);
        std::vector<int> job_seen(threads, -1);
        for (int job = 0; job < 400; ++job) {
            for (auto& r : runs) r.store(0);
            // Every 50th job the workers have gone to sleep first; every 7th a worker is slow (the caller sleeps on
            // the workers), every 11th the caller is (the workers finish first).
            if (job % 50 == 49) std::this_thread::sleep_for(past_spin);
            auto part = [&](std::size_t t) {
                if (job % 7 == 3 && t == threads - 1) std::this_thread::sleep_for(past_spin);
                if (job % 11 == 5 && t == 0) std::this_thread::sleep_for(past_spin);
                runs[t].fetch_add(1);
                job_seen[t] = job;
            };
            run_parts(pool, threads, part);
            for (std::size_t t = 0; t < threads; ++t) {
                ASSERT_EQ(runs[t].load(), 1) << "job " << job << " part " << t << " threads " << threads;
                ASSERT_EQ(job_seen[t], job) << "job " << job << " part " << t << " threads " << threads;
            }
        }
        // Fewer parts than threads: the others run nothing.
        for (auto& r : runs) r.store(0);
        auto one = [&](std::size_t t) { runs[t].fetch_add(1); };
        run_parts(pool, 1, one);
        EXPECT_EQ(runs[0].load(), 1);
        for (std::size_t t = 1; t < threads; ++t) EXPECT_EQ(runs[t].load(), 0);
    }
    // Destroyed while its workers spin, and while they sleep.
    for (const bool asleep : {false, true}) {
        ThreadPool pool(3);
        std::atomic<int> runs{0};
        auto part = [&](std::size_t) { runs.fetch_add(1); };
        run_parts(pool, 3, part);
        if (asleep) std::this_thread::sleep_for(past_spin);
        EXPECT_EQ(runs.load(), 3);
    }
}

TEST(ThreadPool, PartRangesCoverTheItemsInAlignedParts) {
    for (const std::size_t align : {1u, 16u, 64u})
        for (std::size_t parts = 1; parts <= 6; ++parts)
            for (std::size_t n = 0; n < 700; n += 1 + n / 7) {
                std::size_t next = 0;
                for (std::size_t t = 0; t < parts; ++t) {
                    const PartRange r = part_range(n, parts, t, align);
                    ASSERT_EQ(r.begin, next) << n << " items, part " << t << " of " << parts;
                    ASSERT_LE(r.begin, r.end);
                    if (t + 1 < parts) {
                        ASSERT_TRUE(r.end % align == 0 || r.end == n) << r.end;
                    }
                    next = r.end;
                }
                ASSERT_EQ(next, n) << n << " items in " << parts << " parts, align " << align;
            }
}

}  // namespace
