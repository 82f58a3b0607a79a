// The kernel's passes over a LabelledCloudView's records (records.hpp).
#include "records.hpp"

#include <algorithm>
#include <cstring>
#include <limits>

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

template <class Coord, class Label>
struct Passes {
    static Extent measure(const RecordSource& s, std::size_t begin, std::size_t end, CloudCheck& check) noexcept {
        constexpr double inf = std::numeric_limits<double>::infinity();
        double points[3 * chunk], c[chunk], h[chunk];
        double* h_out = s.h != nullptr ? h : nullptr;
        // cloud_extent's identity: minima at +inf, maxima at -inf, h_min 0 without 1/m_H
        Extent e{{inf, inf, inf}, {-inf, -inf, -inf}, inf, -inf, s.h != nullptr ? inf : 0.0, true};
        check = {};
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
        double points[3 * chunk];
        for (std::size_t first = begin; first < end; first += chunk) {
            const std::size_t n = std::min(chunk, end - first);
            const Strided<Coord> xyz = coordinates<Coord>(*s.view, first);
            for (std::size_t i = 0; i < n; ++i)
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
