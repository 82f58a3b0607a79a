// The one nanobind file: cobotsafe's C++ kernel as cobotsafe._core. Arrays are taken without copying and
// without conversion (C-contiguous float64 only, noconvert: any other dtype or layout is a TypeError, never a
// silent cast such as complex -> real); their shapes are checked here against the segment and point counts,
// whatever the Python layer checked, so that no call can make the kernel read or write out of bounds
// (issue 19). std::invalid_argument becomes ValueError.
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/optional.h>
#include <nanobind/stl/string.h>

#include <cstdint>
#include <initializer_list>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>

#include "cobotsafe/cobotsafe.hpp"

namespace nb = nanobind;
using namespace nb::literals;
using cobotsafe::HumanView;
using cobotsafe::Parameters;
using cobotsafe::Result;
using cobotsafe::SegmentsView;

using Array = nb::ndarray<const double, nb::c_contig, nb::device::cpu>;
using OptArray = std::optional<Array>;

namespace {

template <class T>
std::string shape_text(const T& x) {
    std::string s = "(";
    for (std::size_t i = 0; i < x.ndim(); ++i) s += (i ? ", " : "") + std::to_string(x.shape(i));
    return s + (x.ndim() == 1 ? ",)" : ")");
}

// `x` must have exactly the shape `want`; `rows` says where its first length comes from, for the message.
template <class T>
void check_shape(const char* function, const char* name, const T& x, std::initializer_list<std::size_t> want,
                 const char* rows) {
    bool ok = x.ndim() == want.size();
    for (std::size_t i = 0; ok && i < want.size(); ++i) ok = x.shape(i) == want.begin()[i];
    if (ok) return;
    std::string expected = "(";
    for (std::size_t i = 0; i < want.size(); ++i) expected += (i ? ", " : "") + std::to_string(want.begin()[i]);
    expected += want.size() == 1 ? ",)" : ")";
    throw std::invalid_argument(std::string(function) + ": " + name + " has shape " + shape_text(x) + ": expected " +
                                expected + " (" + rows + ")");
}

// An output buffer: `cols` columns (0: one dimension) and at least `rows` rows.
template <class T>
void check_buffer(const char* name, const T& x, std::size_t rows, std::size_t cols) {
    const bool ok = cols == 0 ? x.ndim() == 1 && x.shape(0) >= rows
                              : x.ndim() == 2 && x.shape(0) >= rows && x.shape(1) == cols;
    if (!ok)
        throw std::invalid_argument(std::string("load_cloud: ") + name + " has shape " + shape_text(x) +
                                    ": expected (>= " + std::to_string(rows) +
                                    (cols ? ", " + std::to_string(cols) + ")" : ",)") + " for " +
                                    std::to_string(rows) + " points");
}

SegmentsView segments_view(const char* function, const Array& a, const Array& b, const Array& va, const Array& vb,
                           const Array& maa, const Array& mab, const Array& mbb, const OptArray& radius) {
    if (a.ndim() != 2 || a.shape(1) != 3)
        throw std::invalid_argument(std::string(function) + ": a has shape " + shape_text(a) + ": expected (L, 3)");
    const std::size_t L = a.shape(0);
    const char* rows = "L rows, as a";
    check_shape(function, "b", b, {L, 3}, rows);
    check_shape(function, "va", va, {L, 3}, rows);
    check_shape(function, "vb", vb, {L, 3}, rows);
    check_shape(function, "maa", maa, {L, 3, 3}, rows);
    check_shape(function, "mab", mab, {L, 3, 3}, rows);
    check_shape(function, "mbb", mbb, {L, 3, 3}, rows);
    if (radius) check_shape(function, "radius", *radius, {L}, rows);
    SegmentsView v;
    v.count = L;
    v.a = a.data();
    v.b = b.data();
    v.va = va.data();
    v.vb = vb.data();
    v.maa = maa.data();
    v.mab = mab.data();
    v.mbb = mbb.data();
    v.radius = radius ? radius->data() : nullptr;
    return v;
}

// One workspace per thread, grown on demand (setup-time allocation; the kernel call itself never allocates).
// Per thread because the kernel runs without the GIL: two Python threads may be in it at once.
cobotsafe::Workspace& workspace_for(std::size_t segments, std::size_t points) {
    thread_local std::unique_ptr<cobotsafe::Workspace> ws;
    if (!ws || ws->max_segments() < segments || ws->max_points() < points)
        ws = std::make_unique<cobotsafe::Workspace>(std::max<std::size_t>(segments, ws ? ws->max_segments() : 0),
                                                    std::max<std::size_t>(points, ws ? ws->max_points() : 0));
    return *ws;
}

template <class T>
nb::ndarray<nb::numpy, T> to_numpy(const T* data, std::size_t n) {
    T* copy = new T[n];
    std::copy(data, data + n, copy);
    nb::capsule owner(copy, [](void* p) noexcept { delete[] static_cast<T*>(p); });
    return nb::ndarray<nb::numpy, T>(copy, {n}, owner);
}

// load_cloud(xyz (N,3) any strides, labels (N,) any stride, table_c, table_inv_mass|None, points_out (>=N,3),
// c_out, inv_mass_out|None, codes_out (int32)) -> (issue, index): cobotsafe::load_labelled_cloud on NumPy views of a message's
// buffer. Each (coordinate, label) dtype pair is its own overload, taken without conversion (noconvert), so
// an unsupported dtype is a TypeError for the caller to fall back on, never a silent copy.
using Out = nb::ndarray<double, nb::c_contig, nb::device::cpu>;
using OptOut = std::optional<Out>;

template <class Coord, class Label>
void def_load_cloud(nb::module_& m) {
    m.def(
        "load_cloud",
        [](nb::ndarray<const Coord, nb::ndim<2>, nb::device::cpu> xyz,
           nb::ndarray<const Label, nb::ndim<1>, nb::device::cpu> labels, const Array& table_c,
           const OptArray& table_inv_mass, Out points_out, Out c_out, const OptOut& inv_mass_out,
           nb::ndarray<std::int32_t, nb::c_contig, nb::device::cpu> codes_out) {
            const std::size_t n = xyz.shape(0);
            if (xyz.shape(1) != 3)
                throw std::invalid_argument("load_cloud: xyz has shape " + shape_text(xyz) + ": expected (N, 3)");
            check_shape("load_cloud", "labels", labels, {n}, "N rows, as xyz");
            if (table_c.ndim() != 1)
                throw std::invalid_argument("load_cloud: table_c has shape " + shape_text(table_c) +
                                            ": expected (R,), one c per region code");
            if (table_inv_mass)
                check_shape("load_cloud", "table_inv_mass", *table_inv_mass, {table_c.shape(0)}, "R, as table_c");
            if (table_inv_mass.has_value() != inv_mass_out.has_value())
                throw std::invalid_argument("load_cloud: table_inv_mass and inv_mass_out must be given together");
            check_buffer("points_out", points_out, n, 3);
            check_buffer("c_out", c_out, n, 0);
            if (inv_mass_out) check_buffer("inv_mass_out", *inv_mass_out, n, 0);
            check_buffer("codes_out", codes_out, n, 0);
            cobotsafe::Strided<Coord> coords{reinterpret_cast<const unsigned char*>(xyz.data()),
                                             static_cast<std::ptrdiff_t>(xyz.stride(0) * sizeof(Coord)),
                                             static_cast<std::ptrdiff_t>(xyz.stride(1) * sizeof(Coord))};
            cobotsafe::Strided<Label> codes{reinterpret_cast<const unsigned char*>(labels.data()),
                                            static_cast<std::ptrdiff_t>(labels.stride(0) * sizeof(Label)), 0};
            cobotsafe::CloudCheck check;
            {
                nb::gil_scoped_release unlocked;
                check = cobotsafe::load_labelled_cloud(n, coords, codes, table_c.data(),
                                                       table_inv_mass ? table_inv_mass->data() : nullptr,
                                                       table_c.shape(0), points_out.data(), c_out.data(),
                                                       inv_mass_out ? inv_mass_out->data() : nullptr,
                                                       codes_out.data());
            }
            return nb::make_tuple(static_cast<int>(check.issue), check.index);
        },
        "xyz"_a.noconvert(), "labels"_a.noconvert(), "table_c"_a.noconvert(), "table_inv_mass"_a.noconvert().none(),
        // outputs: a converted copy would be written and thrown away, so only the exact buffers are taken
        "points_out"_a.noconvert(), "c_out"_a.noconvert(), "inv_mass_out"_a.noconvert().none(),
        "codes_out"_a.noconvert());
}

template <class Coord>
void def_load_cloud_labels(nb::module_& m) {
    def_load_cloud<Coord, std::uint8_t>(m);
    def_load_cloud<Coord, std::uint16_t>(m);
    def_load_cloud<Coord, std::uint32_t>(m);
    def_load_cloud<Coord, std::int8_t>(m);
    def_load_cloud<Coord, std::int16_t>(m);
    def_load_cloud<Coord, std::int32_t>(m);
    def_load_cloud<Coord, float>(m);
    def_load_cloud<Coord, double>(m);
}

}  // namespace

NB_MODULE(_core, m) {
    m.doc() = "cobotsafe C++ scaling kernel";
    m.attr("version") = cobotsafe::version;
    m.attr("max_paper_iterations") = cobotsafe::max_paper_iterations;
    m.attr("rigidity_tolerance") = cobotsafe::rigidity_tolerance;
    m.attr("psd_tolerance") = cobotsafe::psd_tolerance;
    m.attr("symmetry_tolerance") = cobotsafe::symmetry_tolerance;

    nb::enum_<cobotsafe::Criterion>(m, "Criterion")
        .value("mixed", cobotsafe::Criterion::mixed)
        .value("ssm", cobotsafe::Criterion::ssm)
        .value("pfl", cobotsafe::Criterion::pfl);
    nb::enum_<cobotsafe::Solver>(m, "Solver")
        .value("exact", cobotsafe::Solver::exact)
        .value("paper", cobotsafe::Solver::paper);
    nb::enum_<cobotsafe::ImpactModel>(m, "ImpactModel")
        .value("energy", cobotsafe::ImpactModel::energy)
        .value("two_body", cobotsafe::ImpactModel::two_body);
    nb::enum_<cobotsafe::ContactReaction>(m, "ContactReaction")
        .value("torque_off", cobotsafe::ContactReaction::torque_off)
        .value("brake", cobotsafe::ContactReaction::brake);
    m.attr("max_contact_reaction_time") = cobotsafe::max_contact_reaction_time;
    m.attr("brake_tolerance") = cobotsafe::brake_tolerance;

    nb::class_<Parameters>(m, "Parameters")
        .def(nb::init<>())
        .def_rw("stop_time", &Parameters::stop_time)
        .def_rw("min_distance", &Parameters::min_distance)
        .def_rw("criterion", &Parameters::criterion)
        .def_rw("solver", &Parameters::solver)
        .def_rw("paper_max_iterations", &Parameters::paper_max_iterations)
        .def_rw("prune", &Parameters::prune)
        .def_rw("per_point", &Parameters::per_point)
        .def_rw("time_budget", &Parameters::time_budget)
        .def_rw("impact_model", &Parameters::impact_model)
        .def_rw("contact_reaction_time", &Parameters::contact_reaction_time)
        .def_rw("contact_reaction", &Parameters::contact_reaction);

    nb::class_<cobotsafe::LimitingPair>(m, "LimitingPair")
        .def_ro("segment", &cobotsafe::LimitingPair::segment)
        .def_ro("point", &cobotsafe::LimitingPair::point)
        .def_ro("s", &cobotsafe::LimitingPair::s)
        .def_ro("distance", &cobotsafe::LimitingPair::distance)
        .def_ro("approach_speed", &cobotsafe::LimitingPair::approach_speed)
        .def_ro("c", &cobotsafe::LimitingPair::c);

    nb::class_<Result>(m, "Result")
        .def_prop_ro("status", [](const Result& r) { return std::string(cobotsafe::status_name(r.status)); })
        .def_ro("delta", &Result::delta)
        .def_ro("limiting", &Result::limiting)
        .def_ro("paper_iterations", &Result::paper_iterations)
        .def_ro("pairs_solved", &Result::pairs_solved)
        .def_ro("paper_fallbacks", &Result::paper_fallbacks)
        .def_ro("reordered", &Result::reordered);

    m.def(
        "validate_segments",
        [](const Array& a, const Array& b, const Array& va, const Array& vb, const Array& maa, const Array& mab,
           const Array& mbb, const OptArray& radius) {
            cobotsafe::validate_segments(segments_view("validate_segments", a, b, va, vb, maa, mab, mbb, radius));
        },
        "a"_a.noconvert(), "b"_a.noconvert(), "va"_a.noconvert(), "vb"_a.noconvert(), "maa"_a.noconvert(),
        "mab"_a.noconvert(), "mbb"_a.noconvert(), "radius"_a.noconvert().none());

    m.def("validate_parameters", &cobotsafe::validate_parameters, "params"_a);

    m.def(
        "scale",
        [](const Array& a, const Array& b, const Array& va, const Array& vb, const Array& maa, const Array& mab,
           const Array& mbb, const OptArray& radius, const Array& points, const Array& c,
           const OptArray& inv_human_mass, const OptArray& stiffness, double kinetic_energy, double braking_time,
           const OptArray& path_acceleration, const Parameters& params) {
            SegmentsView seg = segments_view("scale", a, b, va, vb, maa, mab, mbb, radius);
            seg.kinetic_energy = kinetic_energy;
            seg.braking_time = braking_time;
            if (path_acceleration) check_shape("scale", "path_acceleration", *path_acceleration, {seg.count},
                                               "L rows, as a");
            seg.path_acceleration = path_acceleration ? path_acceleration->data() : nullptr;
            if (points.ndim() != 2 || points.shape(1) != 3)
                throw std::invalid_argument("scale: points has shape " + shape_text(points) + ": expected (N, 3)");
            const char* rows = "N rows, as points";
            check_shape("scale", "c", c, {points.shape(0)}, rows);
            if (inv_human_mass) check_shape("scale", "inv_human_mass", *inv_human_mass, {points.shape(0)}, rows);
            if (stiffness) check_shape("scale", "stiffness", *stiffness, {points.shape(0)}, rows);
            HumanView human;
            human.count = points.shape(0);
            human.points = points.data();
            human.c = c.data();
            human.inv_human_mass = inv_human_mass ? inv_human_mass->data() : nullptr;
            human.stiffness = stiffness ? stiffness->data() : nullptr;
            cobotsafe::Workspace& ws = workspace_for(seg.count, human.count);
            Result result;
            cobotsafe::Status status;
            {
                // The kernel reads only the arrays above (kept alive by their ndarray handles) and the thread's
                // workspace: other Python threads (a monitor's message decoding) run meanwhile.
                nb::gil_scoped_release unlocked;
                status = cobotsafe::scale(seg, human, params, ws, result);
            }
            if (status != cobotsafe::Status::ok && status != cobotsafe::Status::stopped_time_budget) {
                // scale() ran the checks; the throwing variants of the same checks name the problem.
                cobotsafe::validate_parameters(params);
                cobotsafe::validate_segments(seg);
                cobotsafe::validate_human(human);
                cobotsafe::validate_impact(seg, human, params);
                throw std::runtime_error(cobotsafe::status_name(status));
            }
            nb::object point_delta = nb::none();
            if (params.per_point) point_delta = nb::cast(to_numpy(ws.point_delta(), human.count));
            const auto& hist = ws.paper_iteration_histogram();
            return nb::make_tuple(result, to_numpy(ws.segment_delta(), seg.count), point_delta,
                                  to_numpy(hist.data(), hist.size()));
        },
        "a"_a.noconvert(), "b"_a.noconvert(), "va"_a.noconvert(), "vb"_a.noconvert(), "maa"_a.noconvert(),
        "mab"_a.noconvert(), "mbb"_a.noconvert(), "radius"_a.noconvert().none(), "points"_a.noconvert(),
        "c"_a.noconvert(), "inv_human_mass"_a.noconvert().none(), "stiffness"_a.noconvert().none(),
        "kinetic_energy"_a, "braking_time"_a, "path_acceleration"_a.noconvert().none(), "params"_a);

    def_load_cloud_labels<float>(m);
    def_load_cloud_labels<double>(m);

    // The SIMD path (include/cobotsafe/simd.hpp), as names.
    m.def("simd_path", [] { return std::string(cobotsafe::simd_path_name(cobotsafe::simd_path())); });
    m.def("best_simd_path", [] { return std::string(cobotsafe::simd_path_name(cobotsafe::best_simd_path())); });
    m.def("simd_request", [] {
        switch (cobotsafe::simd_request()) {
            case cobotsafe::SimdRequest::granted: return std::string("granted");
            case cobotsafe::SimdRequest::unsupported: return std::string("unsupported");
            case cobotsafe::SimdRequest::unknown: return std::string("unknown");
            case cobotsafe::SimdRequest::automatic: break;
        }
        return std::string("automatic");
    });
}
