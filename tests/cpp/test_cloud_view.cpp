// scale() on a LabelledCloudView (cobotsafe/cloud.hpp): the sensor's records read in place give, bit for bit, what
// load_labelled_cloud's HumanView gives (delta, the limiting pair, every count, the per-segment and per-point deltas),
// on every criterion, solver, pruning setting, impact model and contact reaction, with 1 and 3 threads, in the layouts
// a sensor sends (a PointCloud2's 16-byte records, float64 records, separate arrays, padded strides), and names the
// same first bad point. Run on every SIMD path by `make test`.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <limits>
#include <random>
#include <vector>

#include "cobotsafe/cloud.hpp"
#include "cobotsafe/cobotsafe.hpp"
#include "impact_reference.hpp"
#include "outcome.hpp"
#include "reference.hpp"
#include "support.hpp"

namespace {

using cobotsafe::ContactReaction;
using cobotsafe::Criterion;
using cobotsafe::FieldType;
using cobotsafe::ImpactModel;
using cobotsafe::LabelledCloudView;
using cobotsafe::Parameters;
using cobotsafe::Solver;
using cobotsafe::Status;
using outcome::Outcome;
using reference::Scene;

// A region table: c, 1/m_H (0 for some: clamped) and k of each region.
struct Regions {
    std::vector<double> c, h, k;
};

Regions random_regions(std::mt19937_64& rng, std::size_t count) {
    std::uniform_real_distribution<double> u(0.0, 1.0);
    Regions r;
    for (std::size_t i = 0; i < count; ++i) {
        r.c.push_back(0.1 + 1.1 * u(rng));
        r.h.push_back(u(rng) < 0.3 ? 0.0 : 0.02 + 0.5 * u(rng));
        r.k.push_back(1e4 + 1.5e5 * u(rng));
    }
    return r;
}

// How the records are laid out.
enum class Layout {
    point_cloud2,   // x, y, z float32 at 0, 4, 8 and a uint16 label at 12: 16 bytes a point
    float64_record, // x, y, z float64 at 0, 8, 16, a float32 label at 28: 32 bytes a point
    arrays,         // xyz float32 contiguous (12 bytes a point), labels uint8 in their own array
    padded,         // x, y, z float32 at 4, 8, 12 and an int32 label at 20 of 28-byte records
};
constexpr Layout layouts[] = {Layout::point_cloud2, Layout::float64_record, Layout::arrays, Layout::padded};

// The scene's points in a layout, each labelled; the scene's c, 1/m_H and k become the tables' entries of the label.
struct Records {
    std::vector<unsigned char> bytes, label_bytes;
    LabelledCloudView view;
};

template <class T>
void put(std::vector<unsigned char>& bytes, std::size_t at, T value) {
    std::memcpy(bytes.data() + at, &value, sizeof value);
}

Records make_records(Scene& sc, const std::vector<std::size_t>& label, const Regions& regions, Layout layout) {
    Records r;
    const std::size_t n = sc.point_count();
    LabelledCloudView& v = r.view;
    std::size_t step = 16, x_at = 0, label_at = 12;
    v.xyz_component = 4;
    v.xyz_type = FieldType::float32;
    switch (layout) {
        case Layout::point_cloud2: v.label_type = FieldType::uint16; break;
        case Layout::float64_record:
            step = 32, label_at = 28, v.xyz_component = 8, v.xyz_type = FieldType::float64;
            v.label_type = FieldType::float32;
            break;
        case Layout::arrays: step = 12, v.label_type = FieldType::uint8; break;
        case Layout::padded: step = 28, x_at = 4, label_at = 20, v.label_type = FieldType::int32; break;
    }
    r.bytes.assign(n * step + 1, 0);  // one byte more: the records start at an odd address
    const std::size_t base = 1;
    for (std::size_t i = 0; i < n; ++i)
        for (std::size_t a = 0; a < 3; ++a) {
            // the coordinates as the sensor has them (float32 in most layouts): the scene gets the same values back
            const std::size_t at = base + i * step + x_at + a * static_cast<std::size_t>(v.xyz_component);
            if (v.xyz_type == FieldType::float32) {
                const float x = static_cast<float>(sc.points[3 * i + a]);
                put(r.bytes, at, x);
                sc.points[3 * i + a] = x;
            } else {
                put(r.bytes, at, sc.points[3 * i + a]);
            }
        }
    unsigned char* label_base = r.bytes.data() + base + label_at;
    std::ptrdiff_t label_stride = static_cast<std::ptrdiff_t>(step);
    if (layout == Layout::arrays) {
        r.label_bytes.assign(n + 1, 0);
        label_base = r.label_bytes.data() + 1;
        label_stride = 1;
    }
    for (std::size_t i = 0; i < n; ++i) {
        unsigned char* at = label_base + static_cast<std::ptrdiff_t>(i) * label_stride;
        switch (v.label_type) {
            case FieldType::uint16: { const auto x = static_cast<std::uint16_t>(label[i]); std::memcpy(at, &x, 2); break; }
            case FieldType::float32: { const auto x = static_cast<float>(label[i]); std::memcpy(at, &x, 4); break; }
            case FieldType::uint8: { const auto x = static_cast<std::uint8_t>(label[i]); std::memcpy(at, &x, 1); break; }
            default: { const auto x = static_cast<std::int32_t>(label[i]); std::memcpy(at, &x, 4); break; }
        }
    }
    const bool with_h = !sc.inv_human_mass.empty();
    for (std::size_t i = 0; i < n; ++i) {
        sc.c[i] = regions.c[label[i]];
        if (with_h) sc.inv_human_mass[i] = regions.h[label[i]];
    }
    sc.stiffness.assign(n, 0.0);
    for (std::size_t i = 0; i < n; ++i) sc.stiffness[i] = regions.k[label[i]];
    v.count = n;
    v.xyz = r.bytes.data() + base + x_at;
    v.xyz_stride = static_cast<std::ptrdiff_t>(step);
    v.label = label_base;
    v.label_stride = label_stride;
    v.regions = regions.c.size();
    v.region_c = regions.c.data();
    v.region_inv_human_mass = with_h ? regions.h.data() : nullptr;
    v.region_stiffness = regions.k.data();
    return r;
}

Outcome run_view(const Scene& sc, const LabelledCloudView& view, const Parameters& params,
                 cobotsafe::Workspace& ws) {
    Outcome o;
    o.status = cobotsafe::scale(sc.segments_view(), view, params, ws, o.result);
    o.segment_delta.assign(ws.segment_delta(), ws.segment_delta() + sc.segment_count());
    if (params.per_point) o.point_delta.assign(ws.point_delta(), ws.point_delta() + sc.point_count());
    o.histogram.assign(ws.paper_iteration_histogram().begin(), ws.paper_iteration_histogram().end());
    return o;
}

struct Model {
    ImpactModel model;
    ContactReaction reaction;
    double reaction_time;  // [s]
};
constexpr Model models[] = {{ImpactModel::two_body, ContactReaction::torque_off, 0.0},
                            {ImpactModel::energy, ContactReaction::torque_off, 0.0},
                            {ImpactModel::energy, ContactReaction::torque_off, 0.02},
                            {ImpactModel::energy, ContactReaction::brake, 0.01}};

// The scene of case n: a random one, a crowded one, or a large one whose passes are split over the threads.
Scene scene_of(std::size_t n, std::mt19937_64& rng) {
    Scene sc;
    switch (n % 3) {
        case 0: sc = reference::random_scene(rng, {}); break;
        case 1: sc = outcome::crowded_scene(rng, 3 + static_cast<int>(n % 7), 200 + static_cast<int>(n % 5) * 500); break;
        default: sc = outcome::crowded_scene(rng, 4, 16384 * 2 + 37 * static_cast<int>(n % 4)); break;
    }
    std::mt19937_64 impact_rng(rng());
    reference::add_impact_inputs(sc, impact_rng);
    if (sc.braking_time == 0.0) sc.braking_time = 0.1;
    outcome::give_energy(sc);
    if (n % 4 == 3) sc.inv_human_mass.clear();  // no 1/m_H: the view's table is null too
    return sc;
}

TEST(CloudView, RecordsReadInPlaceGiveTheLoadedCloudsResult) {
    std::size_t compared = 0, limited = 0, reordered = 0;
    const std::size_t cases = support::case_count(24);
    for (std::size_t n = 0; n < cases; ++n) {
        std::mt19937_64 rng(support::case_seed(951, n));
        Scene sc = scene_of(n, rng);
        const std::size_t points = sc.point_count();
        const Regions regions = random_regions(rng, 1 + n % 29);
        std::vector<std::size_t> label(points);
        for (std::size_t i = 0; i < points; ++i) label[i] = rng() % regions.c.size();
        const Layout layout = layouts[n % 4];
        const Records records = make_records(sc, label, regions, layout);  // sc now holds the records' values
        cobotsafe::Workspace one(sc.segment_count(), points, 1), three(sc.segment_count(), points, 3);
        const bool large = points >= 16384;
        for (const Criterion criterion : {Criterion::mixed, Criterion::ssm, Criterion::pfl})
            for (const Solver solver : {Solver::exact, Solver::paper})
                for (const bool prune : {true, false})
                    for (const Model& m : models)
                        for (const bool per_point : {false, true}) {
                            if (solver == Solver::paper && !prune) continue;
                            if (large && (per_point || !prune || solver == Solver::paper)) continue;  // time
                            Parameters params = sc.parameters(criterion);
                            params.solver = solver;
                            params.prune = prune;
                            params.per_point = per_point;
                            params.impact_model = m.model;
                            params.contact_reaction = m.reaction;
                            params.contact_reaction_time = m.reaction_time;
                            SCOPED_TRACE(testing::Message()
                                         << "case " << n << " layout " << int(layout) << " "
                                         << support::name(criterion) << " solver " << int(solver) << " prune "
                                         << prune << " model " << int(m.model) << " reaction " << int(m.reaction)
                                         << " t_r " << m.reaction_time << " per_point " << per_point);
                            const Outcome loaded = outcome::run(sc, params, one);
                            ASSERT_EQ(loaded.status, Status::ok);
                            limited += loaded.result.delta < 1.0;
                            reordered += loaded.result.reordered;
                            outcome::ExpectSame(loaded, run_view(sc, records.view, params, one));
                            outcome::ExpectSame(loaded, run_view(sc, records.view, params, three));
                            compared += 2;
                        }
        if (support::failures_so_far() > 0) break;
    }
    EXPECT_GT(limited, compared / 2 / 8);
    EXPECT_GT(reordered, compared / 2 / 6);
    std::printf("[          ] %zu comparisons of records read in place with the loaded cloud on %s\n", compared,
                cobotsafe::simd_path_name(cobotsafe::simd_path()));
}

// A bad point is named as load_labelled_cloud names it (the first one, whichever part of the split it is in), and
// the call stops: delta 0 and every segment's delta 0.
TEST(CloudView, TheFirstBadPointIsNamedWhateverTheThreads) {
    std::mt19937_64 rng(support::case_seed(952, 0));
    Scene sc = outcome::crowded_scene(rng, 5, 16384 * 3 + 11);
    outcome::give_energy(sc);
    const std::size_t points = sc.point_count();
    const Regions regions = random_regions(rng, 7);
    std::vector<std::size_t> label(points);
    for (std::size_t i = 0; i < points; ++i) label[i] = rng() % regions.c.size();
    cobotsafe::Workspace one(sc.segment_count(), points, 1), three(sc.segment_count(), points, 3);
    struct Fault {
        Layout layout;
        int kind;  // 0: a NaN coordinate, 1: an infinite one, 2: a label out of range, 3: a fractional label
    };
    for (const Fault f : {Fault{Layout::point_cloud2, 0}, Fault{Layout::float64_record, 1},
                          Fault{Layout::point_cloud2, 2}, Fault{Layout::float64_record, 3},
                          Fault{Layout::padded, 2}, Fault{Layout::arrays, 2}}) {
        for (const std::size_t bad : {points - 3, points / 2 + 5, std::size_t{7}, points - 1}) {
            Scene s = sc;
            Records r = make_records(s, label, regions, f.layout);
            const LabelledCloudView& v = r.view;
            unsigned char* xyz = const_cast<unsigned char*>(v.xyz) + static_cast<std::ptrdiff_t>(bad) * v.xyz_stride;
            unsigned char* lab = const_cast<unsigned char*>(v.label) + static_cast<std::ptrdiff_t>(bad) * v.label_stride;
            // a second, later fault: the first must be named
            unsigned char* later = const_cast<unsigned char*>(v.xyz) + static_cast<std::ptrdiff_t>(points - 1) * v.xyz_stride;
            const double value = f.kind == 0 ? std::nan("") : std::numeric_limits<double>::infinity();
            if (f.kind <= 1) {
                if (v.xyz_type == FieldType::float32) {
                    const float x = static_cast<float>(value);
                    std::memcpy(xyz + v.xyz_component, &x, 4);
                    std::memcpy(later, &x, 4);
                } else {
                    std::memcpy(xyz + v.xyz_component, &value, 8);
                    std::memcpy(later, &value, 8);
                }
            } else if (f.kind == 2) {
                switch (v.label_type) {
                    case FieldType::uint16: { const std::uint16_t x = 7; std::memcpy(lab, &x, 2); break; }
                    case FieldType::uint8: { const std::uint8_t x = 200; std::memcpy(lab, &x, 1); break; }
                    default: { const std::int32_t x = -1; std::memcpy(lab, &x, 4); break; }
                }
            } else {
                const float x = 2.5f;
                std::memcpy(lab, &x, 4);
            }
            SCOPED_TRACE(testing::Message() << "layout " << int(f.layout) << " fault " << f.kind << " at " << bad);
            for (const ImpactModel model : {ImpactModel::two_body, ImpactModel::energy})
                for (cobotsafe::Workspace* ws : {&one, &three}) {
                    Parameters params = s.parameters(Criterion::mixed);
                    params.impact_model = model;
                    const Outcome got = run_view(s, v, params, *ws);
                    EXPECT_EQ(got.status, f.kind <= 1 ? Status::error_non_finite : Status::error_label);
                    EXPECT_STREQ(got.result.issue.quantity, f.kind <= 1 ? "points" : "labels");
                    EXPECT_EQ(got.result.issue.index, static_cast<long>(bad));
                    EXPECT_EQ(got.result.delta, 0.0);
                    for (double d : got.segment_delta) EXPECT_EQ(d, 0.0);
                    // load_labelled_cloud names the same point (the layouts with a uint16 or a float32 label)
                    if (f.layout == Layout::point_cloud2 || f.layout == Layout::float64_record) {
                        std::vector<double> p(3 * points), c(points);
                        cobotsafe::CloudCheck check;
                        if (v.xyz_type == FieldType::float32)
                            check = cobotsafe::load_labelled_cloud(
                                points, cobotsafe::Strided<float>{v.xyz, v.xyz_stride, v.xyz_component},
                                cobotsafe::Strided<std::uint16_t>{v.label, v.label_stride, 2}, regions.c.data(),
                                nullptr, regions.c.size(), p.data(), c.data(), nullptr);
                        else
                            check = cobotsafe::load_labelled_cloud(
                                points, cobotsafe::Strided<double>{v.xyz, v.xyz_stride, v.xyz_component},
                                cobotsafe::Strided<float>{v.label, v.label_stride, 4}, regions.c.data(), nullptr,
                                regions.c.size(), p.data(), c.data(), nullptr);
                        EXPECT_NE(check.issue, cobotsafe::CloudIssue::none);
                        EXPECT_EQ(check.index, bad);
                        // and so do its checks alone (check_labelled_cloud: what the monitor runs on arrival)
                        const cobotsafe::CloudCheck alone =
                            v.xyz_type == FieldType::float32
                                ? cobotsafe::check_labelled_cloud(
                                      *ws, points, cobotsafe::Strided<float>{v.xyz, v.xyz_stride, v.xyz_component},
                                      cobotsafe::Strided<std::uint16_t>{v.label, v.label_stride, 2}, regions.c.size())
                                : cobotsafe::check_labelled_cloud(
                                      *ws, points, cobotsafe::Strided<double>{v.xyz, v.xyz_stride, v.xyz_component},
                                      cobotsafe::Strided<float>{v.label, v.label_stride, 4}, regions.c.size());
                        EXPECT_EQ(alone.issue, check.issue);
                        EXPECT_EQ(alone.index, check.index);
                    }
                    std::string message = cobotsafe::describe(got.result.issue);
                    EXPECT_NE(message.find("[" + std::to_string(bad) + "]"), std::string::npos) << message;
                }
        }
    }
}

// The tables and field types are checked before the points, each entry, naming the table and the entry.
TEST(CloudView, BadTablesAndFieldTypesAreNamed) {
    std::mt19937_64 rng(support::case_seed(953, 0));
    Scene sc = outcome::crowded_scene(rng, 3, 300);
    outcome::give_energy(sc);
    const Regions regions = random_regions(rng, 5);
    std::vector<std::size_t> label(sc.point_count(), 1);
    cobotsafe::Workspace ws(sc.segment_count(), sc.point_count(), 1);
    const auto expect = [&](const LabelledCloudView& v, const Parameters& p, Status status, const char* quantity,
                            long index) {
        const Outcome got = run_view(sc, v, p, ws);
        EXPECT_EQ(got.status, status);
        EXPECT_STREQ(got.result.issue.quantity, quantity);
        EXPECT_EQ(got.result.issue.index, index);
        EXPECT_EQ(got.result.delta, 0.0);
        EXPECT_FALSE(cobotsafe::describe(got.result.issue).empty());
    };
    Scene s = sc;
    const Records good = make_records(s, label, regions, Layout::point_cloud2);
    Parameters two_body = s.parameters(Criterion::mixed);
    two_body.impact_model = ImpactModel::two_body;
    ASSERT_EQ(run_view(s, good.view, two_body, ws).status, Status::ok);
    Regions bad = regions;
    LabelledCloudView v = good.view;
    bad.c[3] = -0.1;
    v.region_c = bad.c.data();
    expect(v, two_body, Status::error_negative_c, "region_c", 3);
    bad.c[3] = std::nan("");
    expect(v, two_body, Status::error_non_finite, "region_c", 3);
    bad = regions;
    bad.h[4] = -1.0;
    v = good.view;
    v.region_inv_human_mass = bad.h.data();
    expect(v, two_body, Status::error_negative_inv_human_mass, "region_inv_human_mass", 4);
    bad = regions;
    bad.k[2] = 0.0;
    v = good.view;
    v.region_stiffness = bad.k.data();
    Parameters reacting = two_body;
    reacting.impact_model = ImpactModel::energy;
    reacting.contact_reaction_time = 0.01;
    s.path_acceleration.assign(s.segment_count(), 1.0);
    sc.path_acceleration = s.path_acceleration;
    expect(v, reacting, Status::error_stiffness, "region_stiffness", 2);
    v = good.view;
    v.xyz_type = FieldType::int16;
    expect(v, two_body, Status::error_field_type, "xyz_type", -1);
    v = good.view;
    v.label_type = static_cast<FieldType>(9);
    expect(v, two_body, Status::error_field_type, "label_type", -1);
    v = good.view;
    v.regions = cobotsafe::max_cloud_regions + 1;
    expect(v, two_body, Status::error_capacity, "regions", -1);
    v = good.view;
    v.label = nullptr;
    expect(v, two_body, Status::error_null_pointer, "labels", -1);
    v = good.view;
    v.regions = 1;  // every label 1 is out of range: the first point is named
    expect(v, two_body, Status::error_label, "labels", 0);
    v = good.view;
    v.count = sc.point_count() + 1;
    expect(v, two_body, Status::error_capacity, "points", -1);
    // No points: delta 1, as for an empty HumanView.
    v = good.view;
    v.count = 0;
    const Outcome empty = run_view(sc, v, two_body, ws);
    EXPECT_EQ(empty.status, Status::ok);
    EXPECT_EQ(empty.result.delta, 1.0);
}

}  // namespace
