// The impact models' inputs to the kernel (docs/design.md §11): the energy bound and the brake reaction are
// the kernel's own problem, delta * v_n <= d/T_s + c * sqrt(n^T M(s) n + h), with other blocks and other c.
#pragma once

#include <cstddef>

#include "cobotsafe/types.hpp"

namespace cobotsafe::detail {

// max over segments of max(|va|, |vb|) [m/s]: the fastest axis point, which bounds how fast any contact is
// compressed while the drive keeps the velocity.
double fastest_axis_speed(const SegmentsView& segments) noexcept;

// The energy model's blocks: v_a v_a^T, v_a v_b^T, v_b v_b^T [m^2/s^2] (B^-1 replaced by qdot_n qdot_n^T, so that
// n^T M(s) n = (n.v_s)^2), each (L,3,3) row-major.
void energy_blocks(const SegmentsView& segments, double* maa, double* mab, double* mbb) noexcept;

// The energy model's c of each point [sqrt(N*m)/(m/s*sqrt(kg))], torque-off reaction:
//   c_i / sqrt(2E + V^2 min(k_i t_r^2, 4 m_H,i))
// (2E = qdot_n^T B qdot_n, V = fastest_axis_speed; the second term is the push of the drive during t_r).
// Where nothing moves (2E = V = 0) no pair can limit and c_i is passed on unchanged.
void energy_c(const HumanView& human, double kinetic_energy, double fastest_speed, double reaction_time,
              double* c_out) noexcept;

// The brake reaction's c of each point [m/s] for a robot scaled by `delta`: the contact speed w at which the
// drive's travel after the onset, w (t_r + delta T_b / 2), equals the region's allowed compression F/k = c/sqrt(k):
//   c_i / (sqrt(k_i) (t_r + delta T_b / 2)).
void brake_c(const HumanView& human, double reaction_time, double braking_time, double delta,
             double* c_out) noexcept;

}  // namespace cobotsafe::detail
