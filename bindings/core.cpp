// The one nanobind file: cobotsafe's C++ kernel as cobotsafe._core. Arrays are taken without copying and
// without conversion (C-contiguous float64 only, noconvert: any other dtype or layout is a TypeError, never a
// silent cast such as complex -> real); their shapes are checked here against the segment and point counts,
// whatever the Python layer checked, so that no call can make the kernel read or write out of bounds
// (issue 19). std::invalid_argument becomes ValueError.
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/optional.h>
#include <nanobind/stl/string.h>

#include <algorithm>
#include <cstdint>
#include <optional>
#include <stdexcept>
#include <string>
#include <type_traits>

#include "cobotsafe/cobotsafe.hpp"

namespace nb = nanobind;
using namespace nb::literals;
using cobotsafe::HumanView;
using cobotsafe::Parameters;
using cobotsafe::Result;
using cobotsafe::SegmentsView;

// Inputs: C-contiguous float64 of the documented rank and trailing dimensions (nb::shape), taken without copying
// and without conversion; the row counts, which must agree between arrays, are checked by check_rows.
template <class... Dims>
using Array = nb::ndarray<const double, nb::shape<Dims::value...>, nb::c_contig, nb::device::cpu>;
template <std::ptrdiff_t N>
using Dim = std::integral_constant<std::ptrdiff_t, N>;
using Rows = Dim<-1>;
using Vector = Array<Rows>;                  // (L,) or (N,)
using Points = Array<Rows, Dim<3>>;          // (L, 3) or (N, 3)
using Blocks = Array<Rows, Dim<3>, Dim<3>>;  // (L, 3, 3)
using OptVector = std::optional<Vector>;

namespace {

template <class T>
std::string shape_text(const T& x) {
    std::string s = "(";
    for (std::size_t i = 0; i < x.ndim(); ++i) s += (i ? ", " : "") + std::to_string(x.shape(i));
    return s + (x.ndim() == 1 ? ",)" : ")");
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

// Row counts that must agree across arrays (their trailing dimensions are fixed by nb::shape).
template <class T>
void check_rows(const char* function, const char* name, const T& x, std::size_t rows, const char* as) {
    if (x.shape(0) != rows)
        throw std::invalid_argument(std::string(function) + ": " + name + " has shape " + shape_text(x) + ": expected " +
                                    std::to_string(rows) + " rows (" + as + ")");
}

// The segment arrays, in SegmentsView's order (Python's Segments._arrays()).
struct SegmentArrays {
    Points a, b, va, vb;
    Blocks maa, mab, mbb;
    Vector radius;
    double kinetic_energy, braking_time;
    OptVector path_acceleration;
};

SegmentsView segments_view(const char* function, const SegmentArrays& s) {
    const std::size_t L = s.a.shape(0);
    const char* as = "one per segment, as a";
    check_rows(function, "b", s.b, L, as);
    check_rows(function, "va", s.va, L, as);
    check_rows(function, "vb", s.vb, L, as);
    check_rows(function, "maa", s.maa, L, as);
    check_rows(function, "mab", s.mab, L, as);
    check_rows(function, "mbb", s.mbb, L, as);
    check_rows(function, "radius", s.radius, L, as);
    if (s.path_acceleration) check_rows(function, "path_acceleration", *s.path_acceleration, L, as);
    SegmentsView v;
    v.count = L;
    v.a = s.a.data();
    v.b = s.b.data();
    v.va = s.va.data();
    v.vb = s.vb.data();
    v.maa = s.maa.data();
    v.mab = s.mab.data();
    v.mbb = s.mbb.data();
    v.radius = s.radius.data();
    v.kinetic_energy = s.kinetic_energy;
    v.braking_time = s.braking_time;
    v.path_acceleration = s.path_acceleration ? s.path_acceleration->data() : nullptr;
    return v;
}

HumanView human_view(const char* function, const Points& points, const Vector& c, const OptVector& inv_human_mass,
                     const OptVector& stiffness) {
    const std::size_t N = points.shape(0);
    const char* as = "one per point, as points";
    check_rows(function, "c", c, N, as);
    if (inv_human_mass) check_rows(function, "inv_human_mass", *inv_human_mass, N, as);
    if (stiffness) check_rows(function, "stiffness", *stiffness, N, as);
    HumanView h;
    h.count = N;
    h.points = points.data();
    h.c = c.data();
    h.inv_human_mass = inv_human_mass ? inv_human_mass->data() : nullptr;
    h.stiffness = stiffness ? stiffness->data() : nullptr;
    return h;
}

// A copy of n values as a read-only NumPy array the result owns (the workspace's are overwritten by its next call).
template <class T>
nb::ndarray<nb::numpy, const T> copy_array(const T* data, std::size_t n) {
    T* copy = new T[n];
    std::copy(data, data + n, copy);
    nb::capsule owner(copy, [](void* p) noexcept { delete[] static_cast<T*>(p); });
    return nb::ndarray<nb::numpy, const T>(copy, {n}, owner);
}

// Result as Python sees it: the C++ Result (same names) and copies of the workspace's per-call arrays, which in C++
// are read from the Workspace after the call (segment_delta(), point_delta(), paper_iteration_histogram()).
struct PyResult {
    Result result;
    nb::object segment_delta = nb::none();              // (L,) [-]
    nb::object point_delta = nb::none();                // (N,) [-] with Parameters::per_point, else None
    nb::object paper_iteration_histogram = nb::none();  // (k_max + 2,) pairs needing k iterations (paper solver)
};

// Runs the kernel on the arrays and fills `out`. Values are checked by scale() itself; a value error comes back
// as ValueError with the message of the check that found it (Result::issue), a time-budget stop as a result.
// Human: a HumanView or a LabelledCloudView (the cloud read in place).
template <class Human>
cobotsafe::Status run_scale(cobotsafe::Workspace& ws, const SegmentsView& seg, const Human& human,
                            const Parameters& params, PyResult& out) {
    cobotsafe::Status status;
    {
        // The kernel reads only the arrays (kept alive by their ndarray handles) and this workspace: other Python
        // threads (a monitor's message decoding) run meanwhile. A Workspace is one caller's: nanobind holds no
        // lock on it, so two threads must not share one (the one-shot scale() keeps one per thread).
        nb::gil_scoped_release unlocked;
        status = cobotsafe::scale(seg, human, params, ws, out.result);
    }
    if (status != cobotsafe::Status::ok && status != cobotsafe::Status::stopped_time_budget)
        throw std::invalid_argument(cobotsafe::describe(out.result.issue));
    out.segment_delta = nb::cast(copy_array(ws.segment_delta(), seg.count));
    out.point_delta = params.per_point ? nb::cast(copy_array(ws.point_delta(), human.count)) : nb::none();
    const auto& hist = ws.paper_iteration_histogram();
    const std::size_t bins = static_cast<std::size_t>(std::clamp(params.paper_max_iterations, 1,
                                                                 cobotsafe::max_paper_iterations)) + 2;
    out.paper_iteration_histogram = nb::cast(copy_array(hist.data(), bins));
    return status;
}

// load_cloud(xyz (N,3) any strides, labels (N,) any stride, table_c, table_inv_mass|None, points_out (>=N,3),
// c_out, inv_mass_out|None, codes_out (int32), workspace=None) -> (CloudIssue, index): cobotsafe::load_labelled_cloud on
// NumPy views of a message's buffer (split over the workspace's threads when one is given). Each (coordinate, label) dtype pair is its own overload, taken without conversion (noconvert), so
// an unsupported dtype is a TypeError for the caller to fall back on, never a silent copy.
using Out = nb::ndarray<double, nb::c_contig, nb::device::cpu>;
using OptOut = std::optional<Out>;
template <class T, std::size_t Dims>
using CloudArray = nb::ndarray<const T, nb::ndim<Dims>, nb::device::cpu>;  // xyz: 2, labels: 1

// A message's xyz (N, 3) and labels (N,) views, any strides, checked for shape, as the loader's strided records.
template <class Coord, class Label>
struct StridedCloud {
    std::size_t count;
    cobotsafe::Strided<Coord> xyz;
    cobotsafe::Strided<Label> label;
};

template <class Coord, class Label>
StridedCloud<Coord, Label> strided_cloud(const char* function, const CloudArray<Coord, 2>& xyz,
                                         const CloudArray<Label, 1>& labels) {
    if (xyz.shape(1) != 3)
        throw std::invalid_argument(std::string(function) + ": xyz has shape " + shape_text(xyz) +
                                    ": expected (N, 3)");
    const std::size_t n = xyz.shape(0);
    check_rows(function, "labels", labels, n, "one per point, as xyz");
    return {n,
            {reinterpret_cast<const unsigned char*>(xyz.data()),
             static_cast<std::ptrdiff_t>(xyz.stride(0) * sizeof(Coord)),
             static_cast<std::ptrdiff_t>(xyz.stride(1) * sizeof(Coord))},
            {reinterpret_cast<const unsigned char*>(labels.data()),
             static_cast<std::ptrdiff_t>(labels.stride(0) * sizeof(Label)), 0}};
}

template <class Coord, class Label>
void def_load_cloud(nb::module_& m) {
    m.def(
        "load_cloud",
        [](const CloudArray<Coord, 2>& xyz, const CloudArray<Label, 1>& labels, const Vector& table_c,
           const OptVector& table_inv_mass, Out points_out, Out c_out, const OptOut& inv_mass_out,
           nb::ndarray<std::int32_t, nb::c_contig, nb::device::cpu> codes_out, cobotsafe::Workspace* workspace) {
            const StridedCloud<Coord, Label> cloud = strided_cloud("load_cloud", xyz, labels);
            const std::size_t n = cloud.count;
            if (table_inv_mass)
                check_rows("load_cloud", "table_inv_mass", *table_inv_mass, table_c.shape(0),
                           "one per region code, as table_c");
            if (table_inv_mass.has_value() != inv_mass_out.has_value())
                throw std::invalid_argument("load_cloud: table_inv_mass and inv_mass_out must be given together");
            check_buffer("points_out", points_out, n, 3);
            check_buffer("c_out", c_out, n, 0);
            if (inv_mass_out) check_buffer("inv_mass_out", *inv_mass_out, n, 0);
            check_buffer("codes_out", codes_out, n, 0);
            const auto& coords = cloud.xyz;
            const auto& codes = cloud.label;
            cobotsafe::CloudCheck check;
            {
                nb::gil_scoped_release unlocked;
                const double* inv_mass_table = table_inv_mass ? table_inv_mass->data() : nullptr;
                double* inv_mass = inv_mass_out ? inv_mass_out->data() : nullptr;
                check = workspace != nullptr
                            ? cobotsafe::load_labelled_cloud(*workspace, n, coords, codes, table_c.data(), inv_mass_table,
                                                             table_c.shape(0), points_out.data(), c_out.data(),
                                                             inv_mass, codes_out.data())
                            : cobotsafe::load_labelled_cloud(n, coords, codes, table_c.data(), inv_mass_table,
                                                             table_c.shape(0), points_out.data(), c_out.data(),
                                                             inv_mass, codes_out.data());
            }
            return nb::make_tuple(check.issue, check.index);
        },
        "xyz"_a.noconvert(), "labels"_a.noconvert(), "table_c"_a.noconvert(), "table_inv_mass"_a.noconvert().none(),
        // outputs: a converted copy would be written and thrown away, so only the exact buffers are taken
        "points_out"_a.noconvert(), "c_out"_a.noconvert(), "inv_mass_out"_a.noconvert().none(),
        "codes_out"_a.noconvert(), "workspace"_a = nb::none());
}

// The FieldType of a coordinate or label type.
template <class T>
constexpr cobotsafe::FieldType field_type() {
    using cobotsafe::FieldType;
    if constexpr (std::is_same_v<T, std::int8_t>) return FieldType::int8;
    else if constexpr (std::is_same_v<T, std::uint8_t>) return FieldType::uint8;
    else if constexpr (std::is_same_v<T, std::int16_t>) return FieldType::int16;
    else if constexpr (std::is_same_v<T, std::uint16_t>) return FieldType::uint16;
    else if constexpr (std::is_same_v<T, std::int32_t>) return FieldType::int32;
    else if constexpr (std::is_same_v<T, std::uint32_t>) return FieldType::uint32;
    else if constexpr (std::is_same_v<T, float>) return FieldType::float32;
    else return FieldType::float64;
}

// scale_cloud(workspace, segments, xyz (N,3) any strides, labels (N,) any stride, table_c, table_inv_mass|None,
// table_stiffness|None, params, result) -> Status: cobotsafe::scale on a LabelledCloudView of NumPy views (a message's
// buffer read in place). One overload per (coordinate, label) dtype pair, without conversion (a TypeError otherwise).
template <class Coord, class Label>
void def_scale_cloud(nb::module_& m) {
    m.def(
        "scale_cloud",
        [](cobotsafe::Workspace& ws, const SegmentArrays& segments, const CloudArray<Coord, 2>& xyz,
           const CloudArray<Label, 1>& labels, const Vector& table_c, const OptVector& table_inv_mass,
           const OptVector& table_stiffness, const Parameters& params, PyResult& result) {
            const StridedCloud<Coord, Label> cloud = strided_cloud("scale_cloud", xyz, labels);
            const char* per_region = "one per region code, as table_c";
            if (table_inv_mass) check_rows("scale_cloud", "table_inv_mass", *table_inv_mass, table_c.shape(0), per_region);
            if (table_stiffness) check_rows("scale_cloud", "table_stiffness", *table_stiffness, table_c.shape(0), per_region);
            cobotsafe::LabelledCloudView view;
            view.count = cloud.count;
            view.xyz = cloud.xyz.data;
            view.xyz_stride = cloud.xyz.stride;
            view.xyz_component = cloud.xyz.component;
            view.xyz_type = field_type<Coord>();
            view.label = cloud.label.data;
            view.label_stride = cloud.label.stride;
            view.label_type = field_type<Label>();
            view.regions = table_c.shape(0);
            view.region_c = table_c.data();
            view.region_inv_human_mass = table_inv_mass ? table_inv_mass->data() : nullptr;
            view.region_stiffness = table_stiffness ? table_stiffness->data() : nullptr;
            return run_scale(ws, segments_view("scale_cloud", segments), view, params, result);
        },
        "workspace"_a, "segments"_a, "xyz"_a.noconvert(), "labels"_a.noconvert(), "table_c"_a.noconvert(),
        "table_inv_mass"_a.noconvert().none(), "table_stiffness"_a.noconvert().none(), "params"_a, "result"_a);
}

// check_cloud(xyz, labels, regions, workspace) -> (CloudIssue, index): cobotsafe::check_labelled_cloud (load_cloud's
// checks, nothing written) on the workspace's threads.
template <class Coord, class Label>
void def_check_cloud(nb::module_& m) {
    m.def(
        "check_cloud",
        [](const CloudArray<Coord, 2>& xyz, const CloudArray<Label, 1>& labels, std::size_t regions,
           cobotsafe::Workspace& workspace) {
            const StridedCloud<Coord, Label> cloud = strided_cloud("check_cloud", xyz, labels);
            cobotsafe::CloudCheck check;
            {
                nb::gil_scoped_release unlocked;
                check = cobotsafe::check_labelled_cloud(workspace, cloud.count, cloud.xyz, cloud.label, regions);
            }
            return nb::make_tuple(check.issue, check.index);
        },
        "xyz"_a.noconvert(), "labels"_a.noconvert(), "regions"_a, "workspace"_a);
}

// load_cloud, check_cloud and scale_cloud for every label type with coordinates of type Coord.
template <class Coord, class Label>
void def_cloud_functions(nb::module_& m) {
    def_load_cloud<Coord, Label>(m);
    def_check_cloud<Coord, Label>(m);
    def_scale_cloud<Coord, Label>(m);
}

template <class Coord>
void def_load_cloud_labels(nb::module_& m) {
    def_cloud_functions<Coord, std::uint8_t>(m);
    def_cloud_functions<Coord, std::uint16_t>(m);
    def_cloud_functions<Coord, std::uint32_t>(m);
    def_cloud_functions<Coord, std::int8_t>(m);
    def_cloud_functions<Coord, std::int16_t>(m);
    def_cloud_functions<Coord, std::int32_t>(m);
    def_cloud_functions<Coord, float>(m);
    def_cloud_functions<Coord, double>(m);
}

// An enum field's value from its member or its name ("ssm" for Criterion.ssm).
template <class E>
E enum_value(const std::string& field, nb::handle value) {
    if (nb::isinstance<nb::str>(value)) {
        const nb::object members = nb::type<E>().attr("__members__");   // a mappingproxy: name -> member
        if (!nb::cast<bool>(members.attr("__contains__")(value)))
            throw std::invalid_argument("Parameters: " + field + " = '" + nb::cast<std::string>(value) +
                                        "': expected one of " +
                                        nb::cast<std::string>(nb::str(", ").attr("join")(members)));
        return nb::cast<E>(members[value]);
    }
    return nb::cast<E>(value);
}

// Parameters(**fields): every field of cobotsafe::Parameters by name (the C++ defaults for the rest; an enum by
// member or name). An unknown name is a ValueError naming it; a value of the wrong type a TypeError from nanobind's
// conversion.
void set_parameter(Parameters& p, const std::string& name, nb::handle value) {
    if (name == "stop_time") p.stop_time = nb::cast<double>(value);
    else if (name == "min_distance") p.min_distance = nb::cast<double>(value);
    else if (name == "criterion") p.criterion = enum_value<cobotsafe::Criterion>(name, value);
    else if (name == "solver") p.solver = enum_value<cobotsafe::Solver>(name, value);
    else if (name == "paper_max_iterations") p.paper_max_iterations = nb::cast<int>(value);
    else if (name == "prune") p.prune = nb::cast<bool>(value);
    else if (name == "per_point") p.per_point = nb::cast<bool>(value);
    else if (name == "time_budget") p.time_budget = nb::cast<double>(value);
    else if (name == "impact_model") p.impact_model = enum_value<cobotsafe::ImpactModel>(name, value);
    else if (name == "contact_reaction_time") p.contact_reaction_time = nb::cast<double>(value);
    else if (name == "contact_reaction") p.contact_reaction = enum_value<cobotsafe::ContactReaction>(name, value);
    else
        throw std::invalid_argument("Parameters: no field '" + name +
                                    "': expected stop_time, min_distance, criterion, solver, paper_max_iterations, "
                                    "prune, per_point, time_budget, impact_model, contact_reaction_time or "
                                    "contact_reaction");
}

nb::tuple parameters_state(const Parameters& p) {
    return nb::make_tuple(p.stop_time, p.min_distance, p.criterion, p.solver, p.paper_max_iterations, p.prune,
                          p.per_point, p.time_budget, p.impact_model, p.contact_reaction_time, p.contact_reaction);
}

Parameters parameters_of_state(const nb::tuple& t) {
    Parameters p;
    p.stop_time = nb::cast<double>(t[0]);
    p.min_distance = nb::cast<double>(t[1]);
    p.criterion = nb::cast<cobotsafe::Criterion>(t[2]);
    p.solver = nb::cast<cobotsafe::Solver>(t[3]);
    p.paper_max_iterations = nb::cast<int>(t[4]);
    p.prune = nb::cast<bool>(t[5]);
    p.per_point = nb::cast<bool>(t[6]);
    p.time_budget = nb::cast<double>(t[7]);
    p.impact_model = nb::cast<cobotsafe::ImpactModel>(t[8]);
    p.contact_reaction_time = nb::cast<double>(t[9]);
    p.contact_reaction = nb::cast<cobotsafe::ContactReaction>(t[10]);
    return p;
}

using cobotsafe::LimitingPair;

nb::tuple pair_state(const LimitingPair& l) {
    return nb::make_tuple(l.segment, l.point, l.s, l.distance, l.approach_speed, l.c);
}

LimitingPair pair_of_state(const nb::tuple& t) {
    return {nb::cast<int>(t[0]),    nb::cast<int>(t[1]),    nb::cast<double>(t[2]),
            nb::cast<double>(t[3]), nb::cast<double>(t[4]), nb::cast<double>(t[5])};
}

}  // namespace

NB_MODULE(_core, m) {
    m.doc() = "cobotsafe C++ scaling kernel";
    m.attr("version") = cobotsafe::version;
    m.attr("max_paper_iterations") = cobotsafe::max_paper_iterations;
    m.attr("rigidity_tolerance") = cobotsafe::rigidity_tolerance;
    m.attr("psd_tolerance") = cobotsafe::psd_tolerance;
    m.attr("symmetry_tolerance") = cobotsafe::symmetry_tolerance;
    m.attr("max_contact_reaction_time") = cobotsafe::max_contact_reaction_time;
    m.attr("brake_tolerance") = cobotsafe::brake_tolerance;
    m.attr("max_workspace_points") = cobotsafe::Workspace::max_workspace_points;
    m.attr("max_threads") = cobotsafe::Workspace::max_threads;

    // The enums with the C++ names and values (Python enum.Enum subclasses).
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
    {
        using cobotsafe::Status;
        auto status = nb::enum_<Status>(m, "Status");
        // Every value, by its C++ name (status_name() is that name).
        for (const Status s :
             {Status::ok, Status::stopped_time_budget, Status::error_null_pointer, Status::error_capacity,
              Status::error_non_finite, Status::error_negative_radius, Status::error_negative_c,
              Status::error_negative_inv_human_mass, Status::error_stop_time, Status::error_min_distance,
              Status::error_not_symmetric, Status::error_not_psd, Status::error_not_rigid,
              Status::error_unknown_criterion, Status::error_unknown_solver, Status::error_iterations,
              Status::error_time_budget, Status::error_unknown_impact_model, Status::error_reaction_time,
              Status::error_kinetic_energy, Status::error_braking_time, Status::error_stiffness,
              Status::error_path_acceleration, Status::error_label, Status::error_field_type})
            status.value(cobotsafe::status_name(s), s);
    }
    nb::enum_<cobotsafe::CloudIssue>(m, "CloudIssue")
        .value("none", cobotsafe::CloudIssue::none)
        .value("non_finite", cobotsafe::CloudIssue::non_finite)
        .value("label_out_of_range", cobotsafe::CloudIssue::label_out_of_range)
        .value("label_not_integral", cobotsafe::CloudIssue::label_not_integral);

    nb::class_<Parameters>(m, "Parameters",
                           "cobotsafe::Parameters: the kernel's parameters, SI units, C++ defaults (docs/design.md)")
        .def("__init__",
             [](Parameters* p, nb::kwargs fields) {
                 new (p) Parameters();
                 for (auto [name, value] : fields) set_parameter(*p, nb::cast<std::string>(name), value);
             })
        .def_rw("stop_time", &Parameters::stop_time, "[s] T_s > 0, robot stopping time")
        .def_rw("min_distance", &Parameters::min_distance, "[m] d_min >= 0: closer pairs follow pure PFL (mixed)")
        .def_rw("criterion", &Parameters::criterion)
        .def_rw("solver", &Parameters::solver)
        .def_rw("paper_max_iterations", &Parameters::paper_max_iterations, "[-] k_max of Algorithm 1")
        .def_rw("prune", &Parameters::prune)
        .def_rw("per_point", &Parameters::per_point, "also compute the delta of every human point")
        .def_rw("time_budget", &Parameters::time_budget, "[s] >= 0; the call stops with delta = 0 after it; 0: none")
        .def_rw("impact_model", &Parameters::impact_model)
        .def_rw("contact_reaction_time", &Parameters::contact_reaction_time, "[s] t_r >= 0 (energy model)")
        .def_rw("contact_reaction", &Parameters::contact_reaction)
        .def("__getstate__", &parameters_state)
        .def("__setstate__", [](Parameters& p, const nb::tuple& t) { new (&p) Parameters(parameters_of_state(t)); })
        .def("__eq__", [](const Parameters& a, const Parameters& b) {
            return parameters_state(a).equal(parameters_state(b));
        })
        .def("__repr__", [](const Parameters& p) {
            return nb::str("Parameters(stop_time={}, min_distance={}, criterion={}, solver={}, paper_max_iterations={}, "
                           "prune={}, per_point={}, time_budget={}, impact_model={}, contact_reaction_time={}, "
                           "contact_reaction={})")
                .format(p.stop_time, p.min_distance, p.criterion, p.solver, p.paper_max_iterations, p.prune,
                        p.per_point, p.time_budget, p.impact_model, p.contact_reaction_time, p.contact_reaction);
        });

    nb::class_<cobotsafe::InputIssue>(m, "InputIssue", "what was wrong with an input: quantity, index, value, limit")
        .def_ro("status", &cobotsafe::InputIssue::status)
        .def_prop_ro("quantity", [](const cobotsafe::InputIssue& i) { return std::string(i.quantity); })
        .def_ro("index", &cobotsafe::InputIssue::index)
        .def_ro("value", &cobotsafe::InputIssue::value)
        .def_ro("limit", &cobotsafe::InputIssue::limit)
        .def("__str__", [](const cobotsafe::InputIssue& i) { return cobotsafe::describe(i); });

    nb::class_<LimitingPair>(m, "LimitingPair", "cobotsafe::LimitingPair: the pair that sets delta (-1: none)")
        .def(nb::init<>())
        .def("__init__",
             [](LimitingPair* l, int segment, int point, double s, double distance, double approach_speed,
                double c) { new (l) LimitingPair{segment, point, s, distance, approach_speed, c}; },
             "segment"_a, "point"_a, "s"_a = 0.0, "distance"_a = 0.0, "approach_speed"_a = 0.0, "c"_a = 0.0)
        .def_rw("segment", &LimitingPair::segment, "[-] segment index, -1 when nothing limits")
        .def_rw("point", &LimitingPair::point, "[-] human point index, -1 when nothing limits")
        .def_rw("s", &LimitingPair::s, "[-] position along the axis, 0 at a, 1 at b")
        .def_rw("distance", &LimitingPair::distance, "[m] from the point to the capsule surface at s")
        .def_rw("approach_speed", &LimitingPair::approach_speed, "[m/s] nominal approach speed at s")
        .def_rw("c", &LimitingPair::c, "[sqrt(N*m)] c of the limiting point's body region")
        .def_prop_ro("limited", [](const LimitingPair& l) { return l.segment >= 0; })
        .def("__getstate__", &pair_state)
        .def("__setstate__",
             [](LimitingPair& l, const nb::tuple& t) { new (&l) LimitingPair(pair_of_state(t)); })
        .def("__eq__", [](const LimitingPair& a, const LimitingPair& b) { return pair_state(a).equal(pair_state(b)); })
        .def("__repr__", [](const LimitingPair& l) {
            return nb::str("LimitingPair(segment={}, point={}, s={}, distance={}, approach_speed={}, c={})")
                .format(l.segment, l.point, l.s, l.distance, l.approach_speed, l.c);
        });

    nb::class_<PyResult>(m, "Result",
                         "cobotsafe::Result (same names) and the workspace's per-call arrays, copied: segment_delta "
                         "(L,), point_delta (N,) or None, paper_iteration_histogram (k_max + 2,)")
        .def(nb::init<>())
        .def_prop_ro("status", [](const PyResult& r) { return r.result.status; })
        .def_prop_ro("issue", [](const PyResult& r) { return r.result.issue; })
        .def_prop_ro("delta", [](const PyResult& r) { return r.result.delta; },
                     "[-] largest safe scaling of the nominal joint velocity, in [0, 1]")
        .def_prop_ro("limiting", [](const PyResult& r) { return r.result.limiting; })
        .def_prop_ro("paper_iterations", [](const PyResult& r) { return r.result.paper_iterations; })
        .def_prop_ro("pairs_solved", [](const PyResult& r) { return r.result.pairs_solved; })
        .def_prop_ro("paper_fallbacks", [](const PyResult& r) { return r.result.paper_fallbacks; })
        .def_prop_ro("reordered", [](const PyResult& r) { return r.result.reordered; })
        .def_ro("segment_delta", &PyResult::segment_delta)
        .def_ro("point_delta", &PyResult::point_delta)
        .def_ro("paper_iteration_histogram", &PyResult::paper_iteration_histogram)
        .def_prop_ro("limited", [](const PyResult& r) { return r.result.limiting.segment >= 0; },
                     "some pair limits (delta < 1, or delta = 1 reached exactly)")
        .def_prop_ro("timed_out",
                     [](const PyResult& r) { return r.result.status == cobotsafe::Status::stopped_time_budget; },
                     "the call stopped at its time budget: delta = 0 proves nothing about the scene, it is a stop")
        .def("__getstate__",
             [](const PyResult& r) {
                 const Result& x = r.result;
                 return nb::make_tuple(x.status, x.delta, pair_state(x.limiting), x.paper_iterations, x.pairs_solved,
                                       x.paper_fallbacks, x.reordered, r.segment_delta, r.point_delta,
                                       r.paper_iteration_histogram);
             })
        .def("__setstate__",
             [](PyResult& r, const nb::tuple& t) {
                 new (&r) PyResult();
                 r.result.status = nb::cast<cobotsafe::Status>(t[0]);
                 r.result.delta = nb::cast<double>(t[1]);
                 r.result.limiting = pair_of_state(nb::cast<nb::tuple>(t[2]));
                 r.result.paper_iterations = nb::cast<int>(t[3]);
                 r.result.pairs_solved = nb::cast<std::size_t>(t[4]);
                 r.result.paper_fallbacks = nb::cast<std::size_t>(t[5]);
                 r.result.reordered = nb::cast<bool>(t[6]);
                 r.segment_delta = nb::borrow(t[7]);
                 r.point_delta = nb::borrow(t[8]);
                 r.paper_iteration_histogram = nb::borrow(t[9]);
             })
        .def("__repr__", [](const PyResult& r) {
            return nb::str("Result(status={}, delta={}, limiting={}, pairs_solved={})")
                .format(r.result.status, r.result.delta, r.result.limiting, r.result.pairs_solved);
        });

    nb::class_<cobotsafe::Workspace>(m, "Workspace",
                                     "cobotsafe::Workspace: the kernel's memory for up to max_segments segments and "
                                     "max_points points, allocated here once; one caller (thread) at a time")
        .def(nb::init<std::size_t, std::size_t, std::size_t>(), "max_segments"_a, "max_points"_a, "threads"_a = 1)
        .def_prop_ro("max_segments", &cobotsafe::Workspace::max_segments)
        .def_prop_ro("max_points", &cobotsafe::Workspace::max_points)
        .def_prop_ro("threads", &cobotsafe::Workspace::threads)
        .def(
            "scale",
            [](cobotsafe::Workspace& ws, const SegmentArrays& segments, const Points& points, const Vector& c,
               const OptVector& inv_human_mass, const OptVector& stiffness, const Parameters& params,
               PyResult& result) {
                const SegmentsView seg = segments_view("scale", segments);
                const HumanView human = human_view("scale", points, c, inv_human_mass, stiffness);
                return run_scale(ws, seg, human, params, result);
            },
            "segments"_a, "points"_a.noconvert(), "c"_a.noconvert(), "inv_human_mass"_a.noconvert().none(),
            "stiffness"_a.noconvert().none(), "params"_a, "result"_a,
            "cobotsafe::scale into `result` (filled in place); returns its Status (ok or stopped_time_budget); "
            "invalid values raise ValueError with the check's message");

    // The segment arrays as one argument, a tuple in SegmentsView's order (Python's Segments._arrays()).
    m.def(
        "segment_arrays",
        [](Points a, Points b, Points va, Points vb, Blocks maa, Blocks mab, Blocks mbb, Vector radius,
           double kinetic_energy, double braking_time, OptVector path_acceleration) {
            return SegmentArrays{a, b, va, vb, maa, mab, mbb, radius, kinetic_energy, braking_time, path_acceleration};
        },
        "a"_a.noconvert(), "b"_a.noconvert(), "va"_a.noconvert(), "vb"_a.noconvert(), "maa"_a.noconvert(),
        "mab"_a.noconvert(), "mbb"_a.noconvert(), "radius"_a.noconvert(), "kinetic_energy"_a, "braking_time"_a,
        "path_acceleration"_a.noconvert().none());
    nb::class_<SegmentArrays>(m, "SegmentArrays", "the arrays of a Segments, checked for shape, as the kernel reads them")
        .def_prop_ro("count", [](const SegmentArrays& s) { return s.a.shape(0); });

    m.def(
        "validate_segments",
        [](const SegmentArrays& segments) {
            cobotsafe::validate_segments(segments_view("validate_segments", segments));
        },
        "segments"_a);
    m.def("validate_parameters", &cobotsafe::validate_parameters, "params"_a);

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
