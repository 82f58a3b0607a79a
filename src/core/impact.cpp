// The impact models' inputs to the kernel (docs/design.md §11).
#include "impact.hpp"

#include <algorithm>
#include <cmath>

#include "linalg.hpp"

namespace cobotsafe::detail {

double fastest_axis_speed(const SegmentsView& s) noexcept {
    double v2 = 0.0;
    for (std::size_t k = 0; k < s.count; ++k)
        v2 = std::max({v2, dot3(s.va + 3 * k, s.va + 3 * k), dot3(s.vb + 3 * k, s.vb + 3 * k)});
    return std::sqrt(v2);
}

void energy_blocks(const SegmentsView& s, double* maa, double* mab, double* mbb) noexcept {
    for (std::size_t k = 0; k < s.count; ++k) {
        const double* va = s.va + 3 * k;
        const double* vb = s.vb + 3 * k;
        for (int i = 0; i < 3; ++i)
            for (int j = 0; j < 3; ++j) {
                maa[9 * k + 3 * i + j] = va[i] * va[j];
                mab[9 * k + 3 * i + j] = va[i] * vb[j];
                mbb[9 * k + 3 * i + j] = vb[i] * vb[j];
            }
    }
}

void energy_c(const HumanView& h, double kinetic_energy, double fastest_speed, double reaction_time,
              double* c_out) noexcept {
    const double two_e = 2.0 * kinetic_energy;
    const double v2 = fastest_speed * fastest_speed;
    for (std::size_t i = 0; i < h.count; ++i) {
        double push = 0.0;  // [kg] the added mass of the drive's push: k t_r^2, at most 4 m_H (a free human mass)
        if (reaction_time > 0.0) {
            push = h.stiffness[i] * reaction_time * reaction_time;
            const double inv_m = h.inv_human_mass != nullptr ? h.inv_human_mass[i] : 0.0;
            if (inv_m > 0.0) push = std::min(push, 4.0 / inv_m);
        }
        const double w = two_e + v2 * push;  // [J * 2]
        c_out[i] = w > 0.0 ? h.c[i] / std::sqrt(w) : h.c[i];
    }
}

void brake_c(const HumanView& h, double reaction_time, double braking_time, double delta, double* c_out) noexcept {
    const double travel_time = reaction_time + 0.5 * delta * braking_time;  // [s] > 0 (checked inputs, delta > 0)
    for (std::size_t i = 0; i < h.count; ++i) c_out[i] = h.c[i] / (std::sqrt(h.stiffness[i]) * travel_time);
}

}  // namespace cobotsafe::detail
