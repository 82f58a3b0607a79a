// The hot call allocates nothing once its Workspace exists (issue 2: "the hot call is noexcept and
// allocates nothing after setup"), on every path: all criteria, both solvers, per-point output on and off,
// pruning on and off, and invalid input. Global operator new/delete are replaced for the whole test binary
// with versions that count while a test has armed them.
#include <gtest/gtest.h>

#include <atomic>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <new>
#include <random>
#include <utility>
#include <vector>

#include "cobotsafe/cloud.hpp"
#include "cobotsafe/cobotsafe.hpp"
#include "impact_reference.hpp"
#include "reference.hpp"
#include "support.hpp"

namespace {
std::atomic<bool> g_armed{false};
std::atomic<long> g_allocations{0};
std::atomic<long> g_deallocations{0};

void* counted_alloc(std::size_t size) {
    if (g_armed.load(std::memory_order_relaxed)) g_allocations.fetch_add(1, std::memory_order_relaxed);
    return std::malloc(size == 0 ? 1 : size);
}
void* counted_aligned_alloc(std::size_t size, std::align_val_t align) {
    if (g_armed.load(std::memory_order_relaxed)) g_allocations.fetch_add(1, std::memory_order_relaxed);
    void* p = nullptr;
    const std::size_t a = std::max(static_cast<std::size_t>(align), sizeof(void*));
    if (posix_memalign(&p, a, size == 0 ? 1 : size) != 0) return nullptr;
    return p;
}
void counted_free(void* p) noexcept {
    if (p == nullptr) return;
    if (g_armed.load(std::memory_order_relaxed)) g_deallocations.fetch_add(1, std::memory_order_relaxed);
    std::free(p);
}
}  // namespace

void* operator new(std::size_t size) {
    if (void* p = counted_alloc(size)) return p;
    throw std::bad_alloc();
}
void* operator new[](std::size_t size) {
    if (void* p = counted_alloc(size)) return p;
    throw std::bad_alloc();
}
void* operator new(std::size_t size, const std::nothrow_t&) noexcept { return counted_alloc(size); }
void* operator new[](std::size_t size, const std::nothrow_t&) noexcept { return counted_alloc(size); }
void* operator new(std::size_t size, std::align_val_t align) {
    if (void* p = counted_aligned_alloc(size, align)) return p;
    throw std::bad_alloc();
}
void* operator new[](std::size_t size, std::align_val_t align) {
    if (void* p = counted_aligned_alloc(size, align)) return p;
    throw std::bad_alloc();
}
void* operator new(std::size_t size, std::align_val_t align, const std::nothrow_t&) noexcept {
    return counted_aligned_alloc(size, align);
}
void* operator new[](std::size_t size, std::align_val_t align, const std::nothrow_t&) noexcept {
    return counted_aligned_alloc(size, align);
}
void operator delete(void* p) noexcept { counted_free(p); }
void operator delete[](void* p) noexcept { counted_free(p); }
void operator delete(void* p, std::size_t) noexcept { counted_free(p); }
void operator delete[](void* p, std::size_t) noexcept { counted_free(p); }
void operator delete(void* p, const std::nothrow_t&) noexcept { counted_free(p); }
void operator delete[](void* p, const std::nothrow_t&) noexcept { counted_free(p); }
void operator delete(void* p, std::align_val_t) noexcept { counted_free(p); }
void operator delete[](void* p, std::align_val_t) noexcept { counted_free(p); }
void operator delete(void* p, std::size_t, std::align_val_t) noexcept { counted_free(p); }
void operator delete[](void* p, std::size_t, std::align_val_t) noexcept { counted_free(p); }
void operator delete(void* p, std::align_val_t, const std::nothrow_t&) noexcept { counted_free(p); }
void operator delete[](void* p, std::align_val_t, const std::nothrow_t&) noexcept { counted_free(p); }

namespace {

using cobotsafe::Criterion;
using cobotsafe::Parameters;
using cobotsafe::Solver;
using cobotsafe::Status;
using reference::Scene;

// The hot call promises never to throw; that is part of its type.
static_assert(noexcept(cobotsafe::scale(std::declval<const cobotsafe::SegmentsView&>(),
                                        std::declval<const cobotsafe::HumanView&>(),
                                        std::declval<const cobotsafe::Parameters&>(),
                                        std::declval<cobotsafe::Workspace&>(), std::declval<cobotsafe::Result&>())),
              "cobotsafe::scale must be noexcept");

struct Counts {
    long allocations, deallocations;
    Status status;
};

// One scale() call with the counters armed around it and nothing else (no gtest macro inside). Human: a HumanView,
// or a LabelledCloudView (the cloud read in place).
template <class Human>
Counts counted_call(const cobotsafe::SegmentsView& s, const Human& h, const Parameters& p, cobotsafe::Workspace& ws,
                    cobotsafe::Result& result) {
    g_allocations = 0;
    g_deallocations = 0;
    g_armed = true;
    const Status status = cobotsafe::scale(s, h, p, ws, result);
    g_armed = false;
    return {g_allocations.load(), g_deallocations.load(), status};
}

// The counters see allocations at all (otherwise "0 allocations" would prove nothing).
TEST(Allocation, CounterWorks) {
    g_allocations = 0;
    g_armed = true;
    int* volatile p = new int(3);
    g_armed = false;
    delete p;
    EXPECT_EQ(g_allocations.load(), 1);
}

// Random scenes of up to 14 segments and 300 points (some in the pure-PFL zone, some inside capsules)
// through one workspace, as a controller would use it; the very first call counts too (no warm-up).
// With worker threads (1, 2 and 3 threads), whose scans the counters see too.
TEST(Allocation, ScaleAllocatesNothingAfterSetup) {
    constexpr std::size_t max_segments = 14, max_points = 300;
    for (std::size_t threads = 1; threads <= 3; ++threads) {
        SCOPED_TRACE(testing::Message() << threads << " threads");
        cobotsafe::Workspace ws(max_segments, max_points, threads);
        cobotsafe::Result result;
        int calls = 0, reordered = 0;
        for (std::uint64_t n = 0; n < 12; ++n) {
            std::mt19937_64 rng(support::case_seed(900, n));
            reference::GeneratorOptions opt;
            opt.max_segments = static_cast<int>(max_segments);
            opt.max_points = static_cast<int>(max_points);
            opt.radius = n % 2 == 0;
            opt.human_mass = n % 3 != 0;
            const Scene sc = reference::random_scene(rng, opt);
            const cobotsafe::SegmentsView sv = sc.segments_view();
            const cobotsafe::HumanView hv = sc.human_view();
            for (const Criterion criterion : {Criterion::mixed, Criterion::ssm, Criterion::pfl})
                for (const Solver solver : {Solver::exact, Solver::paper})
                    for (const bool per_point : {false, true})
                        for (const bool prune : {true, false}) {
                            Parameters params = sc.parameters(criterion);
                            params.solver = solver;
                            params.per_point = per_point;
                            params.prune = prune;
                            params.paper_max_iterations = (n % 2) ? 3 : 64;
                            const Counts c = counted_call(sv, hv, params, ws, result);
                            ++calls;
                            reordered += result.reordered;
                            ASSERT_EQ(c.status, Status::ok);
                            EXPECT_EQ(c.allocations, 0) << support::name(criterion) << " solver " << int(solver)
                                                        << " per_point " << per_point << " prune " << prune;
                            EXPECT_EQ(c.deallocations, 0);
                        }
        }
        EXPECT_EQ(calls, 12 * 24);
        EXPECT_GT(reordered, 0) << "no call took the re-ordering path (random clouds of over 128 points do)";
    }
}

// The impact models' paths (docs/design.md §11): the energy transform, the reaction's push, the brake's repeated
// kernel calls, their input errors: nothing allocates either.
TEST(Allocation, ImpactModelsAllocateNothing) {
    constexpr std::size_t max_segments = 14, max_points = 300;
    cobotsafe::Workspace ws(max_segments, max_points);
    cobotsafe::Result result;
    int calls = 0;
    for (std::uint64_t n = 0; n < 6; ++n) {
        std::mt19937_64 rng(support::case_seed(902, n));
        reference::GeneratorOptions opt;
        opt.max_segments = static_cast<int>(max_segments);
        opt.max_points = static_cast<int>(max_points);
        Scene sc = reference::random_scene(rng, opt);
        std::mt19937_64 impact_rng(n);
        reference::add_impact_inputs(sc, impact_rng);
        if (sc.braking_time == 0.0) sc.braking_time = 0.1;
        for (const Criterion criterion : {Criterion::mixed, Criterion::pfl})
            for (const auto reaction : {cobotsafe::ContactReaction::torque_off, cobotsafe::ContactReaction::brake})
                for (const double t_r : {0.0, 0.02})
                    for (const bool per_point : {false, true}) {
                        Parameters params = sc.parameters(criterion);
                        params.impact_model = cobotsafe::ImpactModel::energy;
                        params.contact_reaction = reaction;
                        params.contact_reaction_time = t_r;
                        params.per_point = per_point;
                        const Counts c = counted_call(sc.segments_view(), sc.human_view(), params, ws, result);
                        ++calls;
                        ASSERT_EQ(c.status, Status::ok);
                        EXPECT_EQ(c.allocations, 0) << support::name(criterion) << " reaction " << int(reaction)
                                                    << " t_r " << t_r << " per_point " << per_point;
                        EXPECT_EQ(c.deallocations, 0);
                    }
        Scene bad = sc;
        bad.kinetic_energy = 0.0;  // the Cauchy-Schwarz check's error path
        Parameters params = sc.parameters(Criterion::mixed);
        params.impact_model = cobotsafe::ImpactModel::energy;
        const Counts c = counted_call(bad.segments_view(), bad.human_view(), params, ws, result);
        EXPECT_EQ(c.allocations, 0);
        if (reference::push_speed(sc, 0.0) > 0.0) {
            EXPECT_EQ(c.status, Status::error_kinetic_energy);
        }
    }
    EXPECT_EQ(calls, 6 * 16);
}

// The error paths (including the failed PSD test, which computes an eigenvalue for the message) do not
// allocate either: scale() only records the status; only describe() and validate_*() build strings.
TEST(Allocation, InvalidInputAllocatesNothing) {
    std::mt19937_64 rng(support::case_seed(901, 0));
    const Scene base = reference::random_scene(rng, {});
    cobotsafe::Workspace ws(base.segment_count(), base.point_count());
    cobotsafe::Result result;
    struct Bad {
        const char* label;
        void (*mutate)(Scene&, Parameters&);
        Status status;
    };
    const Bad cases[] = {
        {"nan in a", [](Scene& s, Parameters&) { s.a[0] = std::numeric_limits<double>::quiet_NaN(); },
         Status::error_non_finite},
        {"nan in c", [](Scene& s, Parameters&) { s.c[0] = std::numeric_limits<double>::quiet_NaN(); },
         Status::error_non_finite},
        {"negative c", [](Scene& s, Parameters&) { s.c[0] = -1.0; }, Status::error_negative_c},
        {"maa not symmetric", [](Scene& s, Parameters&) { s.maa[1] += 1.0; }, Status::error_not_symmetric},
        {"maa not psd", [](Scene& s, Parameters&) { s.maa[0] = s.maa[4] = s.maa[8] = -1.0; }, Status::error_not_psd},
        {"velocity not rigid",
         [](Scene& s, Parameters&) {  // b moves away from a along the axis
             for (int i = 0; i < 3; ++i) {
                 s.b[i] = s.a[i] + (i == 0 ? 0.3 : 0.0);
                 s.vb[i] = s.va[i] + (i == 0 ? 1.0 : 0.0);
             }
         },
         Status::error_not_rigid},
        {"stop_time 0", [](Scene&, Parameters& p) { p.stop_time = 0.0; }, Status::error_stop_time},
        {"unknown criterion", [](Scene&, Parameters& p) { p.criterion = static_cast<Criterion>(7); },
         Status::error_unknown_criterion},
        {"k_max 0", [](Scene&, Parameters& p) { p.paper_max_iterations = 0; }, Status::error_iterations},
    };
    for (const Bad& bad : cases)
        for (const Solver solver : {Solver::exact, Solver::paper}) {
            Scene sc = base;
            Parameters params = sc.parameters(Criterion::mixed);
            params.solver = solver;
            bad.mutate(sc, params);
            const Counts c = counted_call(sc.segments_view(), sc.human_view(), params, ws, result);
            EXPECT_EQ(c.status, bad.status) << bad.label;
            EXPECT_EQ(c.allocations, 0) << bad.label;
            EXPECT_EQ(c.deallocations, 0) << bad.label;
        }
    // Capacity and null pointers.
    cobotsafe::Workspace small(0, 0);
    Counts c = counted_call(base.segments_view(), base.human_view(), base.parameters(Criterion::mixed), small, result);
    EXPECT_EQ(c.status, Status::error_capacity);
    EXPECT_EQ(c.allocations, 0);
    cobotsafe::SegmentsView sv = base.segments_view();
    sv.maa = nullptr;
    c = counted_call(sv, base.human_view(), base.parameters(Criterion::mixed), ws, result);
    EXPECT_EQ(c.status, Status::error_null_pointer);
    EXPECT_EQ(c.allocations, 0);
}

}  // namespace

namespace {

// A cloud read in place (PointCloud2-like float32 records, a uint16 label), every criterion, solver, pruning setting
// and impact model, 1 and 2 threads, a bad label too: nothing allocates.
TEST(Allocation, CloudReadInPlaceAllocatesNothing) {
    constexpr std::size_t max_segments = 14, max_points = 40000;
    for (std::size_t threads = 1; threads <= 2; ++threads) {
        cobotsafe::Workspace ws(max_segments, max_points, threads);
        cobotsafe::Result result;
        std::mt19937_64 rng(support::case_seed(903, threads));
        reference::GeneratorOptions opt;
        opt.max_segments = static_cast<int>(max_segments);
        Scene sc = reference::random_scene(rng, opt);
        std::mt19937_64 impact_rng(threads);
        reference::add_impact_inputs(sc, impact_rng);
        if (sc.braking_time == 0.0) sc.braking_time = 0.1;
        const std::size_t N = threads == 1 ? 3000 : 36000;  // 36,000: the cloud's passes split over the threads
        std::uniform_real_distribution<double> u(-1.0, 1.0);
        std::vector<unsigned char> records(16 * N);
        for (std::size_t i = 0; i < N; ++i) {
            for (int a = 0; a < 3; ++a) {
                const float x = static_cast<float>(u(rng));
                std::memcpy(records.data() + 16 * i + 4 * a, &x, 4);
            }
            const std::uint16_t code = static_cast<std::uint16_t>(i % 5);
            std::memcpy(records.data() + 16 * i + 12, &code, 2);
        }
        const std::vector<double> table_c{0.3, 0.5, 0.9, 1.1, 0.2}, table_h{0.0, 0.1, 0.05, 0.2, 0.0},
            table_k{2e4, 5e4, 7e4, 1e5, 3e4};
        cobotsafe::LabelledCloudView cloud;
        cloud.count = N;
        cloud.xyz = records.data();
        cloud.xyz_stride = 16;
        cloud.label = records.data() + 12;
        cloud.label_stride = 16;
        cloud.regions = 5;
        cloud.region_c = table_c.data();
        cloud.region_inv_human_mass = table_h.data();
        cloud.region_stiffness = table_k.data();
        sc.kinetic_energy = 1e4;
        int calls = 0;
        for (const Criterion criterion : {Criterion::mixed, Criterion::ssm, Criterion::pfl})
            for (const Solver solver : {Solver::exact, Solver::paper})
                for (const bool prune : {true, false})
                    for (const auto model : {cobotsafe::ImpactModel::two_body, cobotsafe::ImpactModel::energy})
                        for (const auto reaction :
                             {cobotsafe::ContactReaction::torque_off, cobotsafe::ContactReaction::brake}) {
                            if (model == cobotsafe::ImpactModel::two_body &&
                                reaction == cobotsafe::ContactReaction::brake)
                                continue;
                            Parameters params = sc.parameters(criterion);
                            params.solver = solver;
                            params.prune = prune;
                            params.impact_model = model;
                            params.contact_reaction = reaction;
                            params.contact_reaction_time = 0.01;
                            const Counts c = counted_call(sc.segments_view(), cloud, params, ws, result);
                            ++calls;
                            ASSERT_EQ(c.status, Status::ok);
                            EXPECT_EQ(c.allocations, 0) << support::name(criterion) << " solver " << int(solver)
                                                        << " prune " << prune << " model " << int(model);
                            EXPECT_EQ(c.deallocations, 0);
                        }
        EXPECT_EQ(calls, 3 * 2 * 2 * 3);
        const std::uint16_t bad = 9;
        std::memcpy(records.data() + 16 * (N - 2) + 12, &bad, 2);
        const Counts c = counted_call(sc.segments_view(), cloud, sc.parameters(Criterion::mixed), ws, result);
        EXPECT_EQ(c.status, Status::error_label);
        EXPECT_EQ(c.allocations, 0);
    }
}

}  // namespace
