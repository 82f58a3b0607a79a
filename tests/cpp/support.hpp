// Helpers shared by the GoogleTest files: running the kernel on a reference::Scene, case counts, seeds.
#pragma once

#include <gtest/gtest.h>

#include <cstdint>
#include <cstdlib>
#include <string>
#include <vector>

#include "cobotsafe/cobotsafe.hpp"
#include "reference.hpp"

namespace cobotsafe {
// gtest prints a Status by name rather than as raw bytes.
inline void PrintTo(Status s, std::ostream* os) { *os << status_name(s) << " (" << static_cast<int>(s) << ")"; }
}  // namespace cobotsafe

namespace support {

// Number of random cases each randomized test runs: COBOTSAFE_CASES, or `fallback` (sized so the whole
// suite runs in well under a minute on two cores). `make test-long CASES=1000000` raises it.
inline std::size_t case_count(std::size_t fallback) {
    const char* env = std::getenv("COBOTSAFE_CASES");
    if (env == nullptr || *env == '\0') return fallback;
    const long long n = std::atoll(env);
    return n > 0 ? static_cast<std::size_t>(n) : fallback;
}

// Base of every random seed: COBOTSAFE_SEED, or a fixed value so runs are reproducible.
inline std::uint64_t base_seed() {
    const char* env = std::getenv("COBOTSAFE_SEED");
    return (env != nullptr && *env != '\0') ? std::strtoull(env, nullptr, 0) : 0x15066C0B07ULL;
}

// Seed of case `index` of stream `stream` (a test's own number), well mixed (splitmix64).
inline std::uint64_t case_seed(std::uint64_t stream, std::uint64_t index) {
    std::uint64_t z = base_seed() + 0x9E3779B97F4A7C15ULL * (stream * 0x100000001ULL + index + 1);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
    return z ^ (z >> 31);
}

// Everything one call leaves behind, copied out of the workspace.
struct Run {
    cobotsafe::Status status = cobotsafe::Status::ok;
    cobotsafe::Result result;
    std::vector<double> segment_delta, point_delta;
    std::array<std::uint64_t, cobotsafe::max_paper_iterations + 2> histogram{};
};

inline Run run(const reference::Scene& sc, const cobotsafe::Parameters& params) {
    cobotsafe::Workspace ws(sc.segment_count(), sc.point_count());
    Run out;
    out.status = cobotsafe::scale(sc.segments_view(), sc.human_view(), params, ws, out.result);
    out.segment_delta.assign(ws.segment_delta(), ws.segment_delta() + sc.segment_count());
    if (params.per_point) out.point_delta.assign(ws.point_delta(), ws.point_delta() + sc.point_count());
    out.histogram = ws.paper_iteration_histogram();
    return out;
}

inline const char* name(cobotsafe::Criterion c) {
    switch (c) {
        case cobotsafe::Criterion::mixed: return "mixed";
        case cobotsafe::Criterion::ssm: return "ssm";
        case cobotsafe::Criterion::pfl: return "pfl";
    }
    return "?";
}

// Number of failures recorded so far in the running test (to print a failing scene once).
inline int failures_so_far() {
    const testing::TestResult* r = testing::UnitTest::GetInstance()->current_test_info()->result();
    int n = 0;
    for (int i = 0; i < r->total_part_count(); ++i)
        if (r->GetTestPartResult(i).failed()) ++n;
    return n;
}

// Prints the scene of a case that failed (the first few per test), so it can be reproduced and filed.
class CaseGuard {
public:
    CaseGuard(const reference::Scene& sc, std::uint64_t seed, std::size_t index)
        : scene_(sc), seed_(seed), index_(index), before_(failures_so_far()) {}
    ~CaseGuard() {
        if (failures_so_far() == before_) return;
        ++failing_cases();
        if (failing_cases() <= 3)
            std::printf("failing case %zu (seed 0x%llx), scene:\n%s\n", index_,
                        static_cast<unsigned long long>(seed_), reference::to_text(scene_).c_str());
    }
    // Stop a randomized loop once this many cases failed: the first ones tell the story.
    static bool too_many() { return failing_cases() >= 20; }
    static void reset() { failing_cases() = 0; }

private:
    static int& failing_cases() {
        static int n = 0;
        return n;
    }
    const reference::Scene& scene_;
    std::uint64_t seed_;
    std::size_t index_;
    int before_;
};

}  // namespace support
