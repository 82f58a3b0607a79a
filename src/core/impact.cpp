// The impact models' inputs to the kernel (docs/design.md §11).
#include "impact.hpp"

#include <algorithm>
#include <cmath>

#include "linalg.hpp"

namespace cobotsafe::detail {

double push_speed(const SegmentsView& s, double reaction_time) noexcept {
    double v = 0.0;
    for (std::size_t k = 0; k < s.count; ++k) {
        double u = std::sqrt(std::max(dot3(s.va + 3 * k, s.va + 3 * k), dot3(s.vb + 3 * k, s.vb + 3 * k)));
        if (reaction_time > 0.0) u += 0.5 * s.path_acceleration[k] * reaction_time;
        v = std::max(v, u);
    }
    return v;
}

namespace {
// Blocks v v^T / u^2 of segment k and its zone scale 1/u (u = 1: the energy model's own blocks).
void scaled_blocks(const SegmentsView& s, std::size_t k, double u, double* maa, double* mab, double* mbb,
                   double* zone_scale) noexcept {
    const double* va = s.va + 3 * k;
    const double* vb = s.vb + 3 * k;
    const double w = u > 0.0 ? 1.0 / (u * u) : 0.0;
    zone_scale[k] = u > 0.0 ? 1.0 / u : 1.0;
    for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) {
            maa[9 * k + 3 * i + j] = w * va[i] * va[j];
            mab[9 * k + 3 * i + j] = w * va[i] * vb[j];
            mbb[9 * k + 3 * i + j] = w * vb[i] * vb[j];
        }
}
}  // namespace

void energy_blocks(const SegmentsView& s, double* maa, double* mab, double* mbb, double* zone_scale) noexcept {
    for (std::size_t k = 0; k < s.count; ++k) scaled_blocks(s, k, 1.0, maa, mab, mbb, zone_scale);
}

void brake_blocks(const SegmentsView& s, double travel_time, double* maa, double* mab, double* mbb,
                  double* zone_scale) noexcept {
    for (std::size_t k = 0; k < s.count; ++k) {
        const double vmax = std::sqrt(std::max(dot3(s.va + 3 * k, s.va + 3 * k), dot3(s.vb + 3 * k, s.vb + 3 * k)));
        const double u = vmax > 0.0 ? vmax + 0.5 * s.path_acceleration[k] * travel_time : 0.0;
        scaled_blocks(s, k, u, maa, mab, mbb, zone_scale);
    }
}

bool energy_c(const HumanView& h, double kinetic_energy, double fastest_speed, double reaction_time,
              double* c_out) noexcept {
    const double two_e = 2.0 * kinetic_energy;
    const double v2 = fastest_speed * fastest_speed;
    const double* inv_mass = h.inv_human_mass;
    // 1 once a c or 1/m_H is NaN, infinite or negative (x * 0 is 0 for finite x, NaN otherwise): no branch per point
    double flag = 0.0;
    if (reaction_time > 0.0) {
        for (std::size_t i = 0; i < h.count; ++i) {
            const double c = h.c[i];
            const double inv_m = inv_mass != nullptr ? inv_mass[i] : 0.0;
            flag = ((c * 0.0 == 0.0) & (c >= 0.0) & (inv_m * 0.0 == 0.0) & (inv_m >= 0.0)) ? flag : 1.0;
            // [kg] the added mass of the drive's push: k t_r^2, at most 4 m_H (a free human mass)
            double push = h.stiffness[i] * reaction_time * reaction_time;
            if (inv_m > 0.0) push = std::min(push, 4.0 / inv_m);
            const double w = two_e + v2 * push;  // [J * 2]
            c_out[i] = w > 0.0 ? c / std::sqrt(w) : c;
        }
        return flag == 0.0;
    }
    // No reaction time: no push, one w for every point (computed as above, so the same bits: v2 * 0 is NaN for an
    // infinite v2, and then c passes unchanged).
    const double w = two_e + v2 * 0.0;
    const bool divide = w > 0.0;
    const double root = divide ? std::sqrt(w) : 1.0;
    for (std::size_t i = 0; i < h.count; ++i) {
        const double c = h.c[i];
        flag = ((c * 0.0 == 0.0) & (c >= 0.0)) ? flag : 1.0;
        c_out[i] = divide ? c / root : c;
    }
    if (inv_mass != nullptr)
        for (std::size_t i = 0; i < h.count; ++i)
            flag = ((inv_mass[i] * 0.0 == 0.0) & (inv_mass[i] >= 0.0)) ? flag : 1.0;
    return flag == 0.0;
}

void brake_c(const HumanView& h, double travel_time, double* c_out) noexcept {
    for (std::size_t i = 0; i < h.count; ++i) c_out[i] = h.c[i] / (std::sqrt(h.stiffness[i]) * travel_time);
}

}  // namespace cobotsafe::detail
