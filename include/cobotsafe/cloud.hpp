// From a sensor's labelled cloud to the kernel's HumanView arrays in one pass.
//
// A depth camera's cloud arrives as interleaved records (a ROS 2 sensor_msgs/PointCloud2: x, y, z as
// float32 and an integer or float label field at fixed byte offsets, point_step bytes per point). The
// kernel wants float64 positions and c (and 1/m_H) per point. load_labelled_cloud converts them in a
// single pass, checks every coordinate is finite and every label is an integral code of a region in the
// table, and reports the first offending point: a monitor rejects such a cloud as a whole (a point cannot
// be dropped silently). Records are read with memcpy, so any alignment and any stride is fine; the data
// must be in the machine's byte order.
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <type_traits>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

#include "cobotsafe/types.hpp"
#include "cobotsafe/workspace.hpp"

namespace cobotsafe {

enum class CloudIssue : int {
    none = 0,
    non_finite = 1,          // a coordinate is NaN or inf
    label_out_of_range = 2,  // a label is not a code 0..regions-1
    label_not_integral = 3,  // a floating-point label with a fractional part (or NaN)
};

struct CloudCheck {
    CloudIssue issue = CloudIssue::none;
    std::size_t index = 0;   // the first offending point (when issue != none)
};

// A strided array of records: element i starts at data + i * stride (bytes).
template <class T>
struct Strided {
    const unsigned char* data = nullptr;
    std::ptrdiff_t stride = sizeof(T);         // [bytes] between consecutive points
    std::ptrdiff_t component = sizeof(T);      // [bytes] between x, y and z of one point (coordinates only)

    T at(std::size_t i, std::size_t k = 0) const noexcept {
        T value;
        std::memcpy(&value, data + static_cast<std::ptrdiff_t>(i) * stride + static_cast<std::ptrdiff_t>(k) * component,
                    sizeof(T));
        return value;
    }
};

// Converts count points: xyz -> points (count x 3, float64, C order) [m]; label -> c[i] = table_c[label]
// [sqrt(N*m)] and, when table_inv_mass and inv_mass are not null, inv_mass[i] = table_inv_mass[label]
// [1/kg]; when codes is not null, codes[i] = the label as an integer (to name the region of a point later).
// regions is the table's length. Stops at the first offending point and reports it (the outputs are then
// partly written: do not use them). noexcept, allocates nothing.
template <class Coord, class Label>
CloudCheck load_labelled_cloud(std::size_t count, Strided<Coord> xyz, Strided<Label> label, const double* table_c,
                               const double* table_inv_mass, std::size_t regions, double* points, double* c,
                               double* inv_mass, std::int32_t* codes = nullptr) noexcept {
    CloudCheck check;
    const bool with_mass = table_inv_mass != nullptr && inv_mass != nullptr;
    for (std::size_t i = 0; i < count; ++i) {
        const double x = static_cast<double>(xyz.at(i, 0));
        const double y = static_cast<double>(xyz.at(i, 1));
        const double z = static_cast<double>(xyz.at(i, 2));
        // x - x is 0 for finite x and NaN for NaN or inf: one test for all three coordinates
        if (!((x - x) + (y - y) + (z - z) == 0.0)) {
            check.issue = CloudIssue::non_finite;
            check.index = i;
            return check;
        }
        points[3 * i] = x;
        points[3 * i + 1] = y;
        points[3 * i + 2] = z;
        const Label raw = label.at(i);
        std::size_t code;
        if constexpr (std::is_floating_point_v<Label>) {
            if (!(raw == std::floor(raw))) {
                check.issue = CloudIssue::label_not_integral;
                check.index = i;
                return check;
            }
            if (!(raw >= 0 && raw < static_cast<Label>(regions))) {
                check.issue = CloudIssue::label_out_of_range;
                check.index = i;
                return check;
            }
            code = static_cast<std::size_t>(raw);
        } else {
            if constexpr (std::is_signed_v<Label>) {
                if (raw < 0) {
                    check.issue = CloudIssue::label_out_of_range;
                    check.index = i;
                    return check;
                }
            }
            code = static_cast<std::size_t>(raw);
            if (code >= regions) {
                check.issue = CloudIssue::label_out_of_range;
                check.index = i;
                return check;
            }
        }
        c[i] = table_c[code];
        if (codes != nullptr) codes[i] = static_cast<std::int32_t>(code);
        if (with_mass) inv_mass[i] = table_inv_mass[code];
    }
    return check;
}

// load_labelled_cloud on the workspace's threads (Workspace::run_parts), in contiguous parts of at least
// split_cloud_points points each (one part below that): the same outputs, and the same first offending point (each
// part stops at its own first; the earliest part with one holds the cloud's first).
constexpr std::size_t split_cloud_points = 16384;

namespace detail {
// part(n, xyz, label, begin) -> the CloudCheck of points [begin, begin + n) (xyz and label start at point begin), run
// on the workspace's threads in contiguous parts of at least split_cloud_points points (one part below that); the
// earliest part with an issue holds the cloud's first, with its index in the cloud.
template <class Coord, class Label, class Part>
CloudCheck run_in_parts(Workspace& workspace, std::size_t count, Strided<Coord> xyz, Strided<Label> label,
                        const Part& part) noexcept {
    std::size_t parts = count / split_cloud_points;
    parts = parts < 1 ? 1 : (parts > workspace.threads() ? workspace.threads() : parts);
    if (parts <= 1) return part(count, xyz, label, std::size_t{0});
    struct Job {
        std::size_t count, parts;
        Strided<Coord> xyz;
        Strided<Label> label;
        const Part& part;
        CloudCheck checks[Workspace::max_threads];

        static void run(void* context, std::size_t t) noexcept {
            Job& j = *static_cast<Job*>(context);
            const std::size_t begin = j.count * t / j.parts, end = j.count * (t + 1) / j.parts;
            Strided<Coord> xyz = j.xyz;
            Strided<Label> label = j.label;
            xyz.data += static_cast<std::ptrdiff_t>(begin) * xyz.stride;
            label.data += static_cast<std::ptrdiff_t>(begin) * label.stride;
            CloudCheck check = j.part(end - begin, xyz, label, begin);
            check.index += begin;
            j.checks[t] = check;
        }
    } job{count, parts, xyz, label, part, {}};
    workspace.run_parts(parts, &Job::run, &job);
    for (std::size_t t = 0; t < parts; ++t)
        if (job.checks[t].issue != CloudIssue::none) return job.checks[t];
    return {};
}
}  // namespace detail

template <class Coord, class Label>
CloudCheck load_labelled_cloud(Workspace& workspace, std::size_t count, Strided<Coord> xyz, Strided<Label> label,
                               const double* table_c, const double* table_inv_mass, std::size_t regions,
                               double* points, double* c, double* inv_mass, std::int32_t* codes = nullptr) noexcept {
    const auto part = [&](std::size_t n, Strided<Coord> part_xyz, Strided<Label> part_label, std::size_t begin) {
        return load_labelled_cloud(n, part_xyz, part_label, table_c, table_inv_mass, regions, points + 3 * begin,
                                   c + begin, inv_mass ? inv_mass + begin : nullptr, codes ? codes + begin : nullptr);
    };
    return detail::run_in_parts(workspace, count, xyz, label, part);
}

// load_labelled_cloud's checks alone, writing nothing: the same first offending point. For a cloud the kernel reads in
// place (below), checked when it arrives so that a bad one is refused then.
template <class Coord, class Label>
CloudCheck check_labelled_cloud(std::size_t count, Strided<Coord> xyz, Strided<Label> label,
                                std::size_t regions) noexcept;

namespace detail {
// Whether a label is a region code 0 .. regions - 1 (a floating-point one must be integral): load_labelled_cloud's
// test, without a branch.
template <class Label>
bool is_region_code(Label raw, std::size_t regions) noexcept {
    if constexpr (std::is_floating_point_v<Label>)
        return (raw == std::floor(raw)) & (raw >= 0) & (raw < static_cast<Label>(regions));
    else if constexpr (std::is_signed_v<Label>)
        return (raw >= 0) & (static_cast<std::size_t>(raw) < regions);
    else
        return static_cast<std::size_t>(raw) < regions;
}

// check_labelled_cloud's points one by one.
template <class Coord, class Label>
CloudCheck check_points(std::size_t count, Strided<Coord> xyz, Strided<Label> label, std::size_t regions) noexcept {
    for (std::size_t i = 0; i < count; ++i) {
        const double x = static_cast<double>(xyz.at(i, 0));
        const double y = static_cast<double>(xyz.at(i, 1));
        const double z = static_cast<double>(xyz.at(i, 2));
        if (!((x - x) + (y - y) + (z - z) == 0.0)) return {CloudIssue::non_finite, i};
        const Label raw = label.at(i);
        if constexpr (std::is_floating_point_v<Label>) {
            if (!(raw == std::floor(raw))) return {CloudIssue::label_not_integral, i};
            if (!(raw >= 0 && raw < static_cast<Label>(regions))) return {CloudIssue::label_out_of_range, i};
        } else {
            if constexpr (std::is_signed_v<Label>) {
                if (raw < 0) return {CloudIssue::label_out_of_range, i};
            }
            if (static_cast<std::size_t>(raw) >= regions) return {CloudIssue::label_out_of_range, i};
        }
    }
    return {};
}
}  // namespace detail

template <class Coord, class Label>
CloudCheck check_labelled_cloud(std::size_t count, Strided<Coord> xyz, Strided<Label> label,
                                std::size_t regions) noexcept {
#if defined(__SSE2__)
    // float32 x, y, z side by side at increasing addresses (a PointCloud2's): one 16-byte load a point, the lanes'
    // x * 0 OR-ed (0 while finite), 256 points at a time; a run with a bad point, and the cloud's last point (the 16
    // bytes from its x may end outside the buffer), go through the point-by-point checks.
    if (std::is_same_v<Coord, float> && xyz.component == 4 && xyz.stride >= 12 && count > 0) {
        constexpr std::size_t run = 256;
        const __m128 xyz_lanes = _mm_castsi128_ps(_mm_set_epi32(0, -1, -1, -1));
        const __m128 zero = _mm_setzero_ps();
        for (std::size_t first = 0; first < count; first += run) {
            const std::size_t n = first + run < count ? run : count - first;
            const std::size_t packed = first + n < count ? n : n - 1;
            const unsigned char* x = xyz.data + static_cast<std::ptrdiff_t>(first) * xyz.stride;
            __m128 poison = zero;
            bool labels_ok = true;
            for (std::size_t i = 0; i < packed; ++i, x += xyz.stride) {
                const __m128 p = _mm_and_ps(_mm_loadu_ps(reinterpret_cast<const float*>(x)), xyz_lanes);
                poison = _mm_or_ps(poison, _mm_mul_ps(p, zero));
                labels_ok &= detail::is_region_code(label.at(first + i), regions);
            }
            if (labels_ok && _mm_movemask_ps(_mm_cmpeq_ps(poison, zero)) == 0xF && packed == n) continue;
            Strided<Coord> part_xyz = xyz;
            Strided<Label> part_label = label;
            part_xyz.data += static_cast<std::ptrdiff_t>(first) * xyz.stride;
            part_label.data += static_cast<std::ptrdiff_t>(first) * label.stride;
            CloudCheck check = detail::check_points(n, part_xyz, part_label, regions);
            if (check.issue != CloudIssue::none) {
                check.index += first;
                return check;
            }
        }
        return {};
    }
#endif
    return detail::check_points(count, xyz, label, regions);
}

// check_labelled_cloud on the workspace's threads, in parts as load_labelled_cloud's (the same first point).
template <class Coord, class Label>
CloudCheck check_labelled_cloud(Workspace& workspace, std::size_t count, Strided<Coord> xyz, Strided<Label> label,
                                std::size_t regions) noexcept {
    const auto part = [regions](std::size_t n, Strided<Coord> part_xyz, Strided<Label> part_label, std::size_t) {
        return check_labelled_cloud(n, part_xyz, part_label, regions);
    };
    return detail::run_in_parts(workspace, count, xyz, label, part);
}

// -- The cloud read in place by the kernel ---------------------------------------------------------------------------
//
// load_labelled_cloud writes 44 bytes a point (float64 positions, c, 1/m_H, the code) that the kernel then reads
// in three passes more: on three cameras' 651,264 points that is ~36 MB, more than a server's L3 holds. scale() on a
// LabelledCloudView reads the sensor's records where they are instead: each of its passes over the cloud converts
// a few hundred records at a time into a buffer on its thread's stack and runs the kernel's own pass on it, and only
// the points of the cells that may limit are copied (docs/design.md §18).

// The field types of a sensor_msgs/PointField, with its numbers.
enum class FieldType : int {
    int8 = 1,
    uint8 = 2,
    int16 = 3,
    uint16 = 4,
    int32 = 5,
    uint32 = 6,
    float32 = 7,
    float64 = 8,
};

// A labelled cloud in the sensor's layout, e.g. a PointCloud2's data: point i's x at xyz + i * xyz_stride, its y and
// z xyz_component and 2 * xyz_component bytes after it, its label at label + i * label_stride. Read with memcpy (any
// alignment), in the machine's byte order. The per-point c, 1/m_H and k are the tables' entries of the point's
// label: the call is exactly scale() on the HumanView that load_labelled_cloud makes of it (the same result, bit
// for bit), except that every table entry is checked, not only those of the labels present.
struct LabelledCloudView {
    std::size_t count = 0;                    // N, number of points
    const unsigned char* xyz = nullptr;       // [m] x of point 0 (float32 or float64, xyz_type)
    std::ptrdiff_t xyz_stride = 12;           // [bytes] from a point's x to the next point's
    std::ptrdiff_t xyz_component = 4;         // [bytes] from x to y and from y to z
    FieldType xyz_type = FieldType::float32;  // float32 or float64
    const unsigned char* label = nullptr;     // [-] the label of point 0: a region code 0 .. regions - 1
    std::ptrdiff_t label_stride = 2;          // [bytes] from a point's label to the next point's
    FieldType label_type = FieldType::uint16;  // any FieldType; a floating-point label must be integral
    std::size_t regions = 0;                  // entries of each table, at most max_cloud_regions
    const double* region_c = nullptr;         // [sqrt(N*m)] (regions) F_max/sqrt(k) of each region, >= 0
    const double* region_inv_human_mass = nullptr;  // [1/kg] (regions) 1/m_H >= 0; nullptr: 0 (quasi-static)
    const double* region_stiffness = nullptr;  // [N/m] (regions) k > 0, where HumanView::stiffness is needed
};

// The most regions a LabelledCloudView's tables may have (error_capacity, quantity "regions", above).
constexpr std::size_t max_cloud_regions = 4096;

// scale() on a cloud read in place. A bad point is named as load_labelled_cloud names it: Status::error_non_finite
// with quantity "points" (a coordinate NaN or inf), Status::error_label with quantity "labels" (a label that is not
// a code 0 .. regions - 1, or a floating-point label with a fraction); a bad table entry with the HumanView's status
// and quantity "region_c", "region_inv_human_mass" or "region_stiffness" at its index. The points are checked in the
// kernel's first pass over them, after the segments, the parameters and the tables. Result::limiting.point is the
// record's index, limiting.c its region's c. Never allocates, never throws.
Status scale(const SegmentsView& segments, const LabelledCloudView& cloud, const Parameters& params,
             Workspace& workspace, Result& result) noexcept;

}  // namespace cobotsafe
