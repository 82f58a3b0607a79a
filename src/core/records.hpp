// A LabelledCloudView (cobotsafe/cloud.hpp) as the kernel reads it: the passes over the sensor's records, for
// each pair of field types, each converting a few hundred records at a time into a buffer on the stack and running
// the kernel's own pass on it (docs/design.md §18).
#pragma once

#include <cstddef>
#include <cstdint>

#include "cloud_sort.hpp"
#include "cobotsafe/cloud.hpp"
#include "extent.hpp"

namespace cobotsafe::detail {

struct RecordPasses;

// The view and the c and 1/m_H of each region that the kernel uses: the view's own, or an impact model's c.
struct RecordSource {
    const LabelledCloudView* view = nullptr;
    const double* c = nullptr;  // [sqrt(N*m)] (regions) the kernel's c of each region
    const double* h = nullptr;  // [1/kg] (regions) 1/m_H of each region, or null (0)
    const RecordPasses* passes = nullptr;
};

struct RecordPasses {
    // The extent of points [begin, end) (cloud_extent's values, with each point's c and 1/m_H from the tables); or,
    // when a point is bad, check names the first (its index in the view) and the extent is not to be used.
    Extent (*measure)(const RecordSource& source, std::size_t begin, std::size_t end, CloudCheck& check) noexcept;
    // key[i - begin] = sort_keys' key of point i, for i in [begin, end) (validated points).
    void (*keys)(const RecordSource& source, const SortGrid& grid, std::size_t begin, std::size_t end,
                 std::uint32_t* key) noexcept;
    // Points [begin, end) as load_labelled_cloud writes them: positions (x, y, z rows), c and, when h is not null, 1/m_H.
    void (*convert)(const RecordSource& source, std::size_t begin, std::size_t end, double* points, double* c,
                    double* h) noexcept;
    // Point i's coordinates [m] and its region code (a validated point), and its label as given (for messages).
    void (*point)(const RecordSource& source, std::size_t i, double* xyz) noexcept;
    std::size_t (*code)(const RecordSource& source, std::size_t i) noexcept;
    double (*label)(const RecordSource& source, std::size_t i) noexcept;
};

// The passes for these field types; null when xyz is not float32 or float64, or label is not a FieldType.
const RecordPasses* record_passes(FieldType xyz, FieldType label) noexcept;

}  // namespace cobotsafe::detail
