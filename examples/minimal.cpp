// Minimal use of the cobotsafe C++ core: one link of a robot, three human points, delta out.
// Build: as part of the project (add_subdirectory) or against an install (examples/consumer).
#include <cstdio>
#include <limits>

#include "cobotsafe/cobotsafe.hpp"

int main() {
    // One capsule of radius 5 cm from (0,0,0.5) to (0.4,0,0.5), translating at 1 m/s toward +x, with the
    // inverse mass of a 14 kg point mass at every point (maa = mab = mbb = I/14) [SI units].
    const double a[3] = {0.0, 0.0, 0.5}, b[3] = {0.4, 0.0, 0.5};
    const double va[3] = {1.0, 0.0, 0.0}, vb[3] = {1.0, 0.0, 0.0};
    const double m = 1.0 / 14.0;
    const double M[9] = {m, 0, 0, 0, m, 0, 0, 0, m};
    const double radius[1] = {0.05};
    cobotsafe::SegmentsView segments;
    segments.count = 1;
    segments.a = a;
    segments.b = b;
    segments.va = va;
    segments.vb = vb;
    segments.maa = M;
    segments.mab = M;
    segments.mbb = M;
    segments.radius = radius;
    // The robot's kinetic energy qdot^T B qdot / 2 [J], which the default energy impact model needs: the 14 kg body
    // at 1 m/s (docs/design.md §11; ImpactModel::two_body is the paper's bound, which needs none).
    segments.kinetic_energy = 0.5 * 14.0 * 1.0 * 1.0;

    // Human points [m] with c = F/sqrt(k) of their body region: upper arm 150 N, 30 000 N/m.
    const double points[9] = {0.7, 0.0, 0.5, 0.8, 0.1, 0.5, 0.2, 0.6, 0.5};
    const double c[3] = {0.866, 0.866, 0.866};
    cobotsafe::HumanView human;
    human.count = 3;
    human.points = points;
    human.c = c;

    cobotsafe::Parameters params;  // mixed criterion, exact solver, energy model, T_s = 0.5 s, d_min = 0.05 m
    cobotsafe::Workspace workspace(1, 3);  // the only allocation; scale() allocates nothing
    cobotsafe::Result result;
    cobotsafe::Status status = cobotsafe::scale(segments, human, params, workspace, result);
    std::printf("status %s, delta %.4f, limiting segment %d, point %d, s %.3f, distance %.3f m, approach %.3f m/s\n",
                cobotsafe::status_name(status), result.delta, result.limiting.segment, result.limiting.point,
                result.limiting.s, result.limiting.distance, result.limiting.approach_speed);
    if (status != cobotsafe::Status::ok || !(result.delta > 0.0 && result.delta < 1.0)) return 1;

    // Invalid input never passes: a NaN coordinate gives a status that names it and delta = 0.
    const double nan = std::numeric_limits<double>::quiet_NaN();
    const double bad_points[9] = {0.7, 0.0, 0.5, nan, 0.1, 0.5, 0.2, 0.6, 0.5};
    human.points = bad_points;
    status = cobotsafe::scale(segments, human, params, workspace, result);
    std::printf("bad input: status %s, delta %.1f\n", cobotsafe::status_name(status), result.delta);
    return (status == cobotsafe::Status::error_non_finite && result.delta == 0.0) ? 0 : 1;
}
