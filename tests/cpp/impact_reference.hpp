// Independent brute-force reference of the impact models (docs/design.md §11), from their definitions:
//
//   energy, torque-off after t_r: for every pair and every s where the axis point approaches the human point,
//       delta * v(s) <= d(s)/T_s + c'_i v(s),   c'_i = c_i / sqrt(2E + V^2 min(k_i t_r^2, 4 m_H,i)),
//     and delta <= c'_i for a pair closer than d_min (or inside the capsule) of a moving segment;
//   brake after t_r: delta * v(s) <= d(s)/T_s + w_i(delta), w_i(x) = c_i / (sqrt(k_i) (t_r + x T_b / 2)),
//     and delta * vmax <= w_i(delta) closer than d_min; solved per sample s in closed form (a quadratic in
//     delta), where the kernel iterates over whole calls.
//
// The distance and approach speed come from reference.hpp's definitions (mixed_ratio with c = 0 is d/(T_s v));
// the minimum over s is sampled densely and refined (sampled_minimum), so it is at or above the true one.
#pragma once

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include "reference.hpp"

namespace reference {

// Braking time and stiffness for a scene (its own stream: the scene's draws are not changed), and sometimes a
// kinetic energy above the links' own (a robot whose other links move too).
inline void add_impact_inputs(Scene& sc, std::mt19937_64& rng) {
    std::uniform_real_distribution<double> u(0.0, 1.0);
    sc.braking_time = u(rng) < 0.1 ? 0.0 : 0.02 + 0.6 * u(rng);
    sc.stiffness.clear();
    for (std::size_t i = 0; i < sc.point_count(); ++i) sc.stiffness.push_back(1e4 + 1.5e5 * u(rng));  // [N/m]
    if (u(rng) < 0.3) sc.kinetic_energy *= 1.0 + 2.0 * u(rng);
}

// max over segments of max(|va|, |vb|) [m/s].
inline double fastest_speed(const Scene& sc) {
    double v = 0.0;
    for (std::size_t k = 0; k < sc.segment_count(); ++k)
        v = std::max({v, norm(Scene::vec(sc.va, k)), norm(Scene::vec(sc.vb, k))});
    return v;
}

inline double segment_vmax(const Scene& sc, std::size_t k) {
    return std::max(norm(Scene::vec(sc.va, k)), norm(Scene::vec(sc.vb, k)));
}

// c'_i of the energy model (torque-off after t_r).
inline double energy_c(const Scene& sc, std::size_t i, double reaction_time) {
    double push = 0.0;
    if (reaction_time > 0.0) {
        push = sc.k(i) * reaction_time * reaction_time;
        if (sc.h(i) > 0.0) push = std::min(push, 4.0 / sc.h(i));
    }
    const double V = fastest_speed(sc);
    const double w = 2.0 * sc.kinetic_energy + V * V * push;
    return w > 0.0 ? sc.c[i] / std::sqrt(w) : sc.c[i];
}

// Largest delta with delta * v <= d/T + C / (t_r + delta T_b / 2) (v > 0, d >= 0, C >= 0): the positive root of
// (v T_b / 2) x^2 + (v t_r - d T_b / (2 T)) x - (d t_r / T + C) = 0, in long double.
inline double brake_root(double v, double d, double T, double C, double t_r, double T_b) {
    using Long = long double;
    const Long a = Long(v) * T_b / 2, b = Long(v) * t_r - Long(d) * T_b / (2 * Long(T)),
               c0 = -(Long(d) * t_r / T + C);
    if (a == 0) return b > 0 ? static_cast<double>(-c0 / b) : inf;
    if (c0 == 0) return b >= 0 ? 0.0 : static_cast<double>(-b / a);  // C = 0 and d = 0 (or t_r = 0)
    const Long disc = b * b - 4 * a * c0;  // > b^2: c0 < 0 (or = 0: root 0 or -b/a)
    const Long sq = std::sqrt(disc);
    // The positive root without cancellation: for b >= 0 it is 2 c / (-b - sq) ... written as (-2 c0)/(b + sq).
    const Long root = b >= 0 ? (-2 * c0) / (b + sq) : (sq - b) / (2 * a);
    return static_cast<double>(root);
}

struct ImpactSolution {
    double delta = 1.0;
    std::vector<double> segment, point;
    double kappa = 1.0;  // the largest of the pairs' (reference.hpp), for the rounding slack
};

enum class Reaction { torque_off, brake };

inline ImpactSolution solve_impact(const Scene& sc, cobotsafe::Criterion criterion, Reaction reaction,
                                   double reaction_time) {
    const std::size_t L = sc.segment_count(), N = sc.point_count();
    ImpactSolution out;
    out.segment.assign(L, 1.0);
    out.point.assign(N, 1.0);
    if (N == 0) return out;
    const Solution geometry = solve(sc, criterion);  // for the pairs' conditioning only
    for (const PairValue& p : geometry.pairs) out.kappa = std::max(out.kappa, p.kappa);
    const double T = sc.stop_time, t_r = reaction_time, T_b = sc.braking_time;
    const auto C = [&](std::size_t i) { return sc.c[i] / std::sqrt(sc.k(i)); };  // [m] F/k
    if (criterion == cobotsafe::Criterion::pfl) {
        double c_min = inf;
        for (std::size_t i = 0; i < N; ++i)
            c_min = std::min(c_min, reaction == Reaction::brake ? C(i) : energy_c(sc, i, t_r));
        for (std::size_t k = 0; k < L; ++k) {
            const double vmax = segment_vmax(sc, k);
            if (!(vmax > 0.0)) continue;
            const auto value = [&](double c) {
                return reaction == Reaction::brake ? brake_root(vmax, 0.0, T, c, t_r, T_b) : c;
            };
            out.segment[k] = std::min(1.0, value(c_min));
            for (std::size_t i = 0; i < N; ++i) {
                const double c = reaction == Reaction::brake ? C(i) : energy_c(sc, i, t_r);
                out.point[i] = std::min(out.point[i], value(c));
            }
            out.delta = std::min(out.delta, out.segment[k]);
        }
        return out;
    }
    for (std::size_t k = 0; k < L; ++k) {
        const double vmax = segment_vmax(sc, k);
        for (std::size_t i = 0; i < N; ++i) {
            double value = inf;
            const bool zone = pair_distance(sc, k, i) <= sc.min_distance;
            if (zone) {
                if (vmax > 0.0)
                    value = reaction == Reaction::brake ? brake_root(vmax, 0.0, T, C(i), t_r, T_b)
                                                        : energy_c(sc, i, t_r);
            } else if (reaction == Reaction::torque_off) {
                const Minimum ssm = sampled_minimum([&](double s) { return mixed_ratio(sc, k, i, s, 0.0); });
                if (ssm.value < inf) value = ssm.value + energy_c(sc, i, t_r);
            } else {
                const Minimum m = sampled_minimum([&](double s) {
                    const double r = mixed_ratio(sc, k, i, s, 0.0);  // d / (T v), +inf where not approaching
                    if (!(r < inf)) return inf;
                    // d and v from the ratio: one distance at s, v = d / (T r); d = 0 cannot occur beyond d_min.
                    const Vec3 w = sub(sc.point(i), axis_point(sc, k, s));
                    const double d = norm(w) - sc.rho(k);
                    const double v = dot(axis_velocity(sc, k, s), w) / norm(w);
                    return brake_root(v, d, T, C(i), t_r, T_b);
                });
                value = m.value;
            }
            out.segment[k] = std::min(out.segment[k], value);
            out.point[i] = std::min(out.point[i], value);
            out.delta = std::min(out.delta, value);
        }
    }
    out.delta = std::min(out.delta, 1.0);
    return out;
}

}  // namespace reference
