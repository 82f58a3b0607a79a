// The zones decided at their exact boundaries (docs/design.md §7, "Zone boundaries"): a point that the float
// test cannot place belongs to the stricter zone. Points on the axis, at both endpoints, on the capsule surface
// and at d_min from it, each also moved by one ulp of every coordinate inward and outward, are placed by their
// distance in long double, independently of the kernel; then every point the long double distance puts on or
// inside the capsule must get delta 0 under ssm, and every point within d_min (inside included) no more than
// the pure-PFL value under mixed, with and without pruning (the filters, the one-pair code and both batch
// packings), whichever SIMD path runs (make test runs this file on each, COBOTSAFE_SIMD).
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include "cobotsafe/cobotsafe.hpp"
#include "reference.hpp"
#include "support.hpp"

namespace {

using cobotsafe::Criterion;
using reference::Vec3;

// Distance from p to the segment [a, b] in long double (64-bit significand on x86-64): the inputs are doubles, so
// this is within about 1e-19 relative of the exact distance, far inside the kernel's margin (~7e-15).
long double segment_distance(const Vec3& a, const Vec3& b, const Vec3& p) {
    using Long = long double;
    Long r[3], rba[3], rr = 0, rb = 0, bb = 0;
    for (int i = 0; i < 3; ++i) {
        r[i] = Long(p[i]) - Long(a[i]);
        rba[i] = Long(b[i]) - Long(a[i]);
        rb += r[i] * rba[i];
        bb += rba[i] * rba[i];
    }
    const Long t = bb > 0 ? std::clamp(rb / bb, Long(0), Long(1)) : Long(0);
    for (int i = 0; i < 3; ++i) {
        const Long w = r[i] - t * rba[i];
        rr += w * w;
    }
    return std::sqrt(rr);
}

// p moved by one ulp in every coordinate, toward +inf where `direction` is positive (and -inf where negative):
// with direction the outward normal, outward; with its negative, inward.
Vec3 nudged(const Vec3& p, const Vec3& direction) {
    Vec3 out = p;
    for (int i = 0; i < 3; ++i) {
        if (direction[i] == 0.0) continue;
        out[i] = std::nextafter(p[i], direction[i] > 0 ? std::numeric_limits<double>::infinity()
                                                       : -std::numeric_limits<double>::infinity());
    }
    return out;
}

Vec3 unit_perpendicular(const Vec3& axis, std::mt19937_64& rng) {
    for (;;) {
        const Vec3 d = reference::random_direction(rng);
        const double len = reference::norm(axis);
        const Vec3 perp = len > 0 ? reference::sub(d, reference::scaled(reference::dot(d, axis) / (len * len), axis))
                                  : d;
        const double n = reference::norm(perp);
        if (n > 0.1) return reference::scaled(1.0 / n, perp);
    }
}

// One segment and its boundary points: on the axis, at the ends, on the surface, at d_min, and nudged by an ulp.
reference::Scene boundary_scene(std::mt19937_64& rng, std::size_t n) {
    std::uniform_real_distribution<double> u(0.0, 1.0);
    reference::Scene sc;
    sc.stop_time = 0.1 + 0.9 * u(rng);
    const double md = u(rng);
    sc.min_distance = md < 0.3 ? 0.0 : (md < 0.6 ? 0.05 : 0.15 * u(rng));
    // Offsets from the origin of up to a few metres (a cell's coordinates), lengths from 1 cm to 1 m, and spheres.
    const double scale = n % 3 == 0 ? 0.3 : (n % 3 == 1 ? 3.0 : 20.0);
    const Vec3 a = {scale * (2 * u(rng) - 1), scale * (2 * u(rng) - 1), scale * (2 * u(rng) - 1)};
    const Vec3 r_ba = n % 7 == 0 ? Vec3{0, 0, 0}
                                 : reference::scaled(0.01 + u(rng), reference::random_direction(rng));
    const double rho = n % 2 == 0 ? 0.0 : 0.01 + 0.1 * u(rng);
    const reference::Link link = reference::random_link(rng, r_ba, 4 + static_cast<int>(u(rng) * 4), 0.3 + 2 * u(rng));
    const Vec3 b = reference::add(a, r_ba);
    reference::append_segment(sc, link, a, b, rho, true);
    const double len = reference::norm(r_ba);
    const Vec3 along = len > 0 ? reference::scaled(1.0 / len, r_ba) : reference::random_direction(rng);
    std::vector<std::pair<Vec3, Vec3>> base;  // point, outward direction
    const auto add_point = [&](const Vec3& p, const Vec3& out) { base.push_back({p, out}); };
    add_point(a, reference::scaled(-1.0, along));
    add_point(b, along);
    for (const double t : {0.25, 0.5, 0.75}) add_point(reference::add(a, reference::scaled(t, r_ba)), unit_perpendicular(r_ba, rng));
    for (const double gap : {rho, rho + sc.min_distance}) {
        for (const double t : {0.0, 0.4, 1.0}) {
            const Vec3 perp = unit_perpendicular(r_ba, rng);
            add_point(reference::add(reference::add(a, reference::scaled(t, r_ba)), reference::scaled(gap, perp)), perp);
        }
        add_point(reference::add(b, reference::scaled(gap, along)), along);                  // the cap at b
        add_point(reference::sub(a, reference::scaled(gap, along)), reference::scaled(-1.0, along));  // at a
        const Vec3 oblique = reference::random_direction(rng);                               // the cap, obliquely
        if (reference::dot(oblique, along) > 0) add_point(reference::add(b, reference::scaled(gap, oblique)), oblique);
    }
    for (const auto& [p, out] : base)
        for (const Vec3& q : {p, nudged(p, out), nudged(p, reference::scaled(-1.0, out))}) {
            sc.points.insert(sc.points.end(), q.begin(), q.end());
            sc.c.push_back(0.2 + u(rng));
            sc.inv_human_mass.push_back(u(rng) < 0.5 ? 0.0 : 0.5 * u(rng));
        }
    return sc;
}

TEST(ZoneBoundary, UndecidablePointsGoToTheStricterZone) {
    std::size_t contact = 0, zone = 0, beyond_contact = 0, checked = 0;
    const std::size_t cases = support::case_count(300);
    for (std::size_t n = 0; n < cases; ++n) {
        const std::uint64_t seed = support::case_seed(1900, n);
        std::mt19937_64 rng(seed);
        const reference::Scene sc = boundary_scene(rng, n);
        SCOPED_TRACE(testing::Message() << "case " << n << " seed 0x" << std::hex << seed);
        const Vec3 a = reference::Scene::vec(sc.a, 0), b = reference::Scene::vec(sc.b, 0);
        const double rho = sc.rho(0), len = reference::norm(reference::sub(b, a));
        const double vmax = std::max(reference::norm(reference::Scene::vec(sc.va, 0)),
                                     reference::norm(reference::Scene::vec(sc.vb, 0)));
        const double mu = reference::sampled_mu(sc, 0);  // sampled: at or above the certified bound
        // Long double rounding of the distance (relative to the sizes of r = p - a and r_ba, which it is computed
        // from: not to the coordinates, whose difference is exact), and how far beyond a boundary a point must be
        // to count as outside. (An absolute slack of 7e-18 m, used first, took a point 4e-18 m beyond a d_min of
        // 0.87 mm for one inside it: beyond the kernel's margin of 32 u (d_min + |r_ba|) = 3e-18 m there.)
        const long double slack =
            64 * std::numeric_limits<long double>::epsilon() * (rho + sc.min_distance + len);
        const double outside = 1e-12 * (rho + sc.min_distance + len);
        for (const bool prune : {true, false}) {
            for (const Criterion criterion : {Criterion::ssm, Criterion::mixed}) {
                cobotsafe::Parameters params = sc.parameters(criterion);
                params.prune = prune;
                params.per_point = true;
                const support::Run run = support::run(sc, params);
                ASSERT_EQ(run.status, cobotsafe::Status::ok);
                double lowest_bound = 1.0;
                for (std::size_t i = 0; i < sc.point_count(); ++i) {
                    const long double D = segment_distance(a, b, sc.point(i));
                    const double got = run.point_delta[i];
                    const auto where = testing::Message() << (prune ? "pruned " : "unpruned ") << support::name(criterion)
                                                          << " point " << i << " at " << double(D - rho) << " m";
                    if (criterion == Criterion::ssm) {
                        if (D <= rho + slack) {
                            EXPECT_EQ(got, 0.0) << where << ": on or inside the capsule";
                            ++contact;
                        } else if (D > rho + outside && vmax > 0) {
                            EXPECT_GT(got, 0.0) << where << ": outside the capsule";
                            ++beyond_contact;
                        }
                    } else if (D <= rho + sc.min_distance + slack && vmax > 0) {
                        const double pure_pfl = sc.c[i] * std::sqrt(mu + sc.h(i)) / vmax;
                        const double bound = std::min(1.0, pure_pfl * (1.0 + 1e-12));
                        EXPECT_LE(got, bound) << where << ": within d_min, pure PFL " << pure_pfl;
                        lowest_bound = std::min(lowest_bound, bound);
                        ++zone;
                    }
                    ++checked;
                }
                // The call's delta without per-point deltas: the same zones.
                params.per_point = false;
                const support::Run whole = support::run(sc, params);
                if (criterion == Criterion::ssm && contact > 0)
                    for (std::size_t i = 0; i < sc.point_count(); ++i)
                        if (segment_distance(a, b, sc.point(i)) <= rho + slack && vmax > 0) {
                            EXPECT_EQ(whole.result.delta, 0.0);
                            break;
                        }
                if (criterion == Criterion::mixed) {
                    EXPECT_LE(whole.result.delta, lowest_bound);
                }
            }
        }
    }
    std::printf("  %zu point checks: %zu on or inside a capsule (ssm), %zu within d_min (mixed), %zu just outside\n",
                checked, contact, zone, beyond_contact);
    EXPECT_GT(contact, 3 * cases);
    EXPECT_GT(zone, 6 * cases);
    EXPECT_GT(beyond_contact, 3 * cases);
}

}  // namespace
