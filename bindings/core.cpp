// The one nanobind file: cobotsafe's C++ kernel as cobotsafe._core. Arrays are taken without copying
// (C-contiguous float64, shapes checked by the Python layer); std::invalid_argument becomes ValueError.
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/optional.h>
#include <nanobind/stl/string.h>

#include <memory>
#include <optional>
#include <stdexcept>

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

SegmentsView segments_view(const Array& a, const Array& b, const Array& va, const Array& vb, const Array& maa,
                           const Array& mab, const Array& mbb, const OptArray& radius) {
    SegmentsView v;
    v.count = a.shape(0);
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

    nb::class_<Parameters>(m, "Parameters")
        .def(nb::init<>())
        .def_rw("stop_time", &Parameters::stop_time)
        .def_rw("min_distance", &Parameters::min_distance)
        .def_rw("criterion", &Parameters::criterion)
        .def_rw("solver", &Parameters::solver)
        .def_rw("paper_max_iterations", &Parameters::paper_max_iterations)
        .def_rw("prune", &Parameters::prune)
        .def_rw("per_point", &Parameters::per_point);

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
        .def_ro("paper_fallbacks", &Result::paper_fallbacks);

    m.def(
        "validate_segments",
        [](const Array& a, const Array& b, const Array& va, const Array& vb, const Array& maa, const Array& mab,
           const Array& mbb, const OptArray& radius) {
            cobotsafe::validate_segments(segments_view(a, b, va, vb, maa, mab, mbb, radius));
        },
        "a"_a, "b"_a, "va"_a, "vb"_a, "maa"_a, "mab"_a, "mbb"_a, "radius"_a.none());

    m.def("validate_parameters", &cobotsafe::validate_parameters, "params"_a);

    m.def(
        "scale",
        [](const Array& a, const Array& b, const Array& va, const Array& vb, const Array& maa, const Array& mab,
           const Array& mbb, const OptArray& radius, const Array& points, const Array& c,
           const OptArray& inv_human_mass, const Parameters& params) {
            const SegmentsView seg = segments_view(a, b, va, vb, maa, mab, mbb, radius);
            HumanView human;
            human.count = points.shape(0);
            human.points = points.data();
            human.c = c.data();
            human.inv_human_mass = inv_human_mass ? inv_human_mass->data() : nullptr;
            cobotsafe::Workspace& ws = workspace_for(seg.count, human.count);
            Result result;
            cobotsafe::Status status;
            {
                // The kernel reads only the arrays above (kept alive by their ndarray handles) and the thread's
                // workspace: other Python threads (a monitor's message decoding) run meanwhile.
                nb::gil_scoped_release unlocked;
                status = cobotsafe::scale(seg, human, params, ws, result);
            }
            if (status != cobotsafe::Status::ok) {
                // scale() ran the checks; the throwing variants of the same checks name the problem.
                cobotsafe::validate_parameters(params);
                cobotsafe::validate_segments(seg);
                cobotsafe::validate_human(human);
                throw std::runtime_error(cobotsafe::status_name(status));
            }
            nb::object point_delta = nb::none();
            if (params.per_point) point_delta = nb::cast(to_numpy(ws.point_delta(), human.count));
            const auto& hist = ws.paper_iteration_histogram();
            return nb::make_tuple(result, to_numpy(ws.segment_delta(), seg.count), point_delta,
                                  to_numpy(hist.data(), hist.size()));
        },
        "a"_a, "b"_a, "va"_a, "vb"_a, "maa"_a, "mab"_a, "mbb"_a, "radius"_a.none(), "points"_a, "c"_a,
        "inv_human_mass"_a.none(), "params"_a);
}
