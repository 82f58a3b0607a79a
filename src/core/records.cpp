// The kernel's passes over a LabelledCloudView's records (records.hpp).
#include "records.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <type_traits>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

namespace cobotsafe::detail {

namespace {

// Records converted a chunk at a time: 10 kB of doubles on the stack, in L1 while the kernel's pass reads them back.
constexpr std::size_t chunk = 256;

template <class Coord>
Strided<Coord> coordinates(const LabelledCloudView& v, std::size_t first) noexcept {
    return {v.xyz + static_cast<std::ptrdiff_t>(first) * v.xyz_stride, v.xyz_stride, v.xyz_component};
}

template <class Label>
Strided<Label> labels(const LabelledCloudView& v, std::size_t first) noexcept {
    return {v.label + static_cast<std::ptrdiff_t>(first) * v.label_stride, v.label_stride, sizeof(Label)};
}

// Whether float32 x, y, z lie side by side in records at increasing addresses: then the 16 bytes from a point's x
// are within the buffer for every point but the last (they end at or before the next point's x, or inside its x, y,
// z when the records are 12 bytes apart), and a point's coordinates are one unaligned 16-byte load.
template <class Coord>
bool packed_float_xyz(const LabelledCloudView& v) noexcept {
    return std::is_same_v<Coord, float> && v.xyz_component == 4 && v.xyz_stride >= 12;
}

template <class Coord, class Label>
struct Passes {
#if defined(__SSE2__)
    // The extent of packed float32 points [first, first + n) (not the cloud's last point): minima and maxima of the
    // floats (exact: the conversion to double is monotone), the lanes' x * 0 (0 while finite, NaN otherwise), and each
    // label's region marked present. False at a bad coordinate or label (the caller finds the first).
    static bool packed_extent(const RecordSource& s, std::size_t first, std::size_t n, __m128& lo, __m128& hi,
                              unsigned char* present) noexcept {
        const LabelledCloudView& v = *s.view;
        const unsigned char* x = v.xyz + static_cast<std::ptrdiff_t>(first) * v.xyz_stride;
        const Strided<Label> label = labels<Label>(v, first);
        const __m128 xyz_lanes = _mm_castsi128_ps(_mm_set_epi32(0, -1, -1, -1));  // lane 3 is not a coordinate
        const __m128 zero = _mm_setzero_ps();
        __m128 poison = zero;
        bool labels_ok = true;
        for (std::size_t i = 0; i < n; ++i) {
            const __m128 p = _mm_and_ps(_mm_loadu_ps(reinterpret_cast<const float*>(x)), xyz_lanes);
            x += v.xyz_stride;
            lo = _mm_min_ps(p, lo);  // p < lo ? p : lo, and hi < p ? p : hi: cloud_extent's operand order
            hi = _mm_max_ps(p, hi);
            poison = _mm_or_ps(poison, _mm_mul_ps(p, zero));
            const Label raw = label.at(i);
            labels_ok &= is_region_code(raw, v.regions);
            present[labels_ok ? static_cast<std::size_t>(raw) : 0] = 1;
        }
        return labels_ok && _mm_movemask_ps(_mm_cmpeq_ps(poison, zero)) == 0xF;
    }
#endif

    static Extent measure(const RecordSource& s, std::size_t begin, std::size_t end, CloudCheck& check) noexcept {
        constexpr double inf = std::numeric_limits<double>::infinity();
        check = {};
#if defined(__SSE2__)
        if (packed_float_xyz<Coord>(*s.view) && end > begin) {
            // The points but the cloud's last through the 16-byte loads; the regions present give the ranges of c
            // and 1/m_H (the same minima and maxima as over the points).
            const LabelledCloudView& v = *s.view;
            unsigned char present[max_cloud_regions] = {};
            __m128 lo = _mm_set1_ps(std::numeric_limits<float>::infinity()), hi = _mm_set1_ps(-std::numeric_limits<float>::infinity());
            const std::size_t packed_end = std::min(end, v.count - 1);
            for (std::size_t first = begin; first < packed_end; first += chunk) {
                const std::size_t n = std::min(chunk, packed_end - first);
                if (!packed_extent(s, first, n, lo, hi, present)) {
                    check = check_labelled_cloud(n, coordinates<Coord>(v, first), labels<Label>(v, first), v.regions);
                    // (both tests find the same points; were they to disagree, the cloud is refused, never passed)
                    if (check.issue == CloudIssue::none) check.issue = CloudIssue::non_finite;
                    check.index += first;
                    return {};
                }
            }
            float lo_f[4], hi_f[4];
            _mm_storeu_ps(lo_f, lo);
            _mm_storeu_ps(hi_f, hi);
            Extent e{{lo_f[0], lo_f[1], lo_f[2]}, {hi_f[0], hi_f[1], hi_f[2]}, inf, -inf, s.h != nullptr ? inf : 0.0,
                     true};
            if (packed_end < end) {  // the cloud's last point, read field by field
                check = check_labelled_cloud(1, coordinates<Coord>(v, packed_end), labels<Label>(v, packed_end),
                                             v.regions);
                if (check.issue != CloudIssue::none) {
                    check.index += packed_end;
                    return {};
                }
                double p[3];
                point(s, packed_end, p);
                for (int a = 0; a < 3; ++a) e.lo[a] = std::min(e.lo[a], p[a]), e.hi[a] = std::max(e.hi[a], p[a]);
                present[code(s, packed_end)] = 1;
            }
            for (std::size_t r = 0; r < v.regions; ++r) {
                if (!present[r]) continue;
                e.c_min = std::min(e.c_min, s.c[r]);
                e.c_max = std::max(e.c_max, s.c[r]);
                if (s.h != nullptr) e.h_min = std::min(e.h_min, s.h[r]);
            }
            return e;
        }
#endif
        double points[3 * chunk], c[chunk], h[chunk];
        double* h_out = s.h != nullptr ? h : nullptr;
        // cloud_extent's identity: minima at +inf, maxima at -inf, h_min 0 without 1/m_H
        Extent e{{inf, inf, inf}, {-inf, -inf, -inf}, inf, -inf, s.h != nullptr ? inf : 0.0, true};
        for (std::size_t first = begin; first < end; first += chunk) {
            const std::size_t n = std::min(chunk, end - first);
            const CloudCheck found =
                load_labelled_cloud(n, coordinates<Coord>(*s.view, first), labels<Label>(*s.view, first), s.c, s.h,
                                    s.view->regions, points, c, h_out);
            if (found.issue != CloudIssue::none) {
                check = {found.issue, first + found.index};
                e.valid = false;
                return e;
            }
            merge_extent(e, cloud_extent(points, c, h_out, n));
        }
        return e;
    }

    static void keys(const RecordSource& s, const SortGrid& grid, std::size_t begin, std::size_t end,
                     std::uint32_t* key) noexcept {
        double points[3 * chunk + 1];  // + 1: the packed conversion stores a point's 4 lanes (x, y, z, the next's x)
        const LabelledCloudView& v = *s.view;
        if (packed_float_xyz<Coord>(v)) {
            // the points but the cloud's last straight from the records (AVX2), the last one field by field
            const std::size_t packed_end = std::min(end, v.count - 1);
            if (packed_end > begin &&
                packed_float_keys(grid, v.xyz + static_cast<std::ptrdiff_t>(begin) * v.xyz_stride, v.xyz_stride,
                                  packed_end - begin, key)) {
                if (packed_end < end) {
                    point(s, packed_end, points);
                    sort_keys(grid, points, 1, key + (packed_end - begin));
                }
                return;
            }
        }
        for (std::size_t first = begin; first < end; first += chunk) {
            const std::size_t n = std::min(chunk, end - first);
            const Strided<Coord> xyz = coordinates<Coord>(v, first);
            std::size_t i = 0;
#if defined(__SSE2__)
            if (packed_float_xyz<Coord>(v)) {
                const std::size_t packed = first + n < v.count ? n : n - 1;  // not the cloud's last point
                const unsigned char* x = xyz.data;
                for (; i < packed; ++i, x += v.xyz_stride) {
                    const __m128 p = _mm_loadu_ps(reinterpret_cast<const float*>(x));
                    _mm_storeu_pd(points + 3 * i, _mm_cvtps_pd(p));
                    _mm_storeu_pd(points + 3 * i + 2, _mm_cvtps_pd(_mm_movehl_ps(p, p)));
                }
            }
#endif
            for (; i < n; ++i)
                for (std::size_t a = 0; a < 3; ++a) points[3 * i + a] = static_cast<double>(xyz.at(i, a));
            sort_keys(grid, points, n, key + (first - begin));
        }
    }

    static void convert(const RecordSource& s, std::size_t begin, std::size_t end, double* points, double* c,
                        double* h) noexcept {
        load_labelled_cloud(end - begin, coordinates<Coord>(*s.view, begin), labels<Label>(*s.view, begin), s.c, s.h,
                            s.view->regions, points, c, s.h != nullptr ? h : nullptr);
    }

    static void point(const RecordSource& s, std::size_t i, double* xyz) noexcept {
        const Strided<Coord> p = coordinates<Coord>(*s.view, i);
        for (std::size_t a = 0; a < 3; ++a) xyz[a] = static_cast<double>(p.at(0, a));
    }

    static std::size_t code(const RecordSource& s, std::size_t i) noexcept {
        return static_cast<std::size_t>(labels<Label>(*s.view, i).at(0));
    }

    static double label(const RecordSource& s, std::size_t i) noexcept {
        return static_cast<double>(labels<Label>(*s.view, i).at(0));
    }

    static constexpr RecordPasses table{&measure, &keys, &convert, &point, &code, &label};
};

template <class Coord>
const RecordPasses* with_label(FieldType label) noexcept {
    switch (label) {
        case FieldType::int8: return &Passes<Coord, std::int8_t>::table;
        case FieldType::uint8: return &Passes<Coord, std::uint8_t>::table;
        case FieldType::int16: return &Passes<Coord, std::int16_t>::table;
        case FieldType::uint16: return &Passes<Coord, std::uint16_t>::table;
        case FieldType::int32: return &Passes<Coord, std::int32_t>::table;
        case FieldType::uint32: return &Passes<Coord, std::uint32_t>::table;
        case FieldType::float32: return &Passes<Coord, float>::table;
        case FieldType::float64: return &Passes<Coord, double>::table;
    }
    return nullptr;
}

}  // namespace

const RecordPasses* record_passes(FieldType xyz, FieldType label) noexcept {
    if (xyz == FieldType::float32) return with_label<float>(label);
    if (xyz == FieldType::float64) return with_label<double>(label);
    return nullptr;
}

}  // namespace cobotsafe::detail
