// The impact models' inputs to the kernel (docs/design.md §11): the energy bound and the brake reaction are
// the kernel's own problem, delta * v_n <= d/T_s + c * sqrt(n^T M(s) n + h), with other blocks and other c.
#pragma once

#include <cstddef>

#include "cobotsafe/types.hpp"

namespace cobotsafe::detail {

// max over segments of max(|va|, |vb|) + path_acceleration * t_r / 2 [m/s]: while the drive keeps qdot_n for t_r
// (the robot scaled by delta <= 1), no axis point travels farther than delta * t_r times this, which bounds how far
// any contact is compressed meanwhile. path_acceleration may be null when t_r = 0.
double push_speed(const SegmentsView& segments, double reaction_time) noexcept;

// The energy model's blocks: v_a v_a^T, v_a v_b^T, v_b v_b^T [m^2/s^2] (B^-1 replaced by qdot_n qdot_n^T, so that
// n^T M(s) n = (n.v_s)^2), each (L,3,3) row-major, and the zone's scale 1 of each segment.
void energy_blocks(const SegmentsView& segments, double* maa, double* mab, double* mbb, double* zone_scale) noexcept;

// The brake's blocks for a drive that travels for `travel_time` [s] along the path after the onset: the same divided
// by u^2, zone scale 1/u [s/m], with u = vmax + path_acceleration * travel_time / 2 the segment's fastest point
// speed over the travel (n^T M(s) n = (v(s)/u)^2). A segment at rest gets zero blocks and scale 1 (never limits).
void brake_blocks(const SegmentsView& segments, double travel_time, double* maa, double* mab, double* mbb,
                  double* zone_scale) noexcept;

// The energy model's c of each point [sqrt(N*m)/(m/s*sqrt(kg))], torque-off reaction:
//   c_i / sqrt(2E + V^2 min(k_i t_r^2, 4 m_H,i))
// (2E = qdot_n^T B qdot_n, V = push_speed; the second term is the push of the drive during t_r).
// Where nothing moves (2E = V = 0) no pair can limit and c_i is passed on unchanged.
// Returns whether every c_i and 1/m_H,i (when given) is finite and >= 0: the cloud's c and masses are checked in
// this pass (run_impact then names a problem with check_human); the points are checked by the kernel's run().
// human.c must not be null when human.count > 0.
bool energy_c(const HumanView& human, double kinetic_energy, double fastest_speed, double reaction_time,
              double* c_out) noexcept;

// The brake reaction's c of each point [m/s] for a drive that travels `travel_time` = t_r + delta T_b / 2: the speed
// at which that travel equals the region's allowed compression F/k = c/sqrt(k): c_i / (sqrt(k_i) travel_time).
void brake_c(const HumanView& human, double travel_time, double* c_out) noexcept;

}  // namespace cobotsafe::detail
