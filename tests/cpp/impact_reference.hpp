// Independent brute-force reference of the impact models (docs/design.md §11), from their definitions:
//
//   energy, torque-off after t_r: for every pair and every s where the axis point approaches the human point,
//       delta * v(s) <= d(s)/T_s + c'_i v(s),   c'_i = c_i / sqrt(2E + V^2 min(k_i t_r^2, 4 m_H,i)),
//     V = max_k (vmax_k + A_k t_r / 2),
//     and delta <= c'_i for a pair closer than d_min (or inside the capsule) of a moving segment;
//   brake after t_r: delta * v(s) <= d(s)/T_s + (C_i / tau) v(s)/u, tau = t_r + delta T_b / 2, C_i = c_i/sqrt(k_i),
//     u = vmax + A tau / 2 (the segment's fastest point over the travel), and delta * u <= C_i / tau closer than
//     d_min; solved per sample s by bisection in delta, where the kernel iterates over whole calls.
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
    sc.path_acceleration.clear();
    for (std::size_t k = 0; k < sc.segment_count(); ++k)
        sc.path_acceleration.push_back(u(rng) < 0.2 ? 0.0 : 4.0 * u(rng));  // [m/s^2]
}

// max over segments of max(|va|, |vb|) + A_k t_r / 2 [m/s]: the fastest axis point over the drive's push.
inline double push_speed(const Scene& sc, double reaction_time) {
    double v = 0.0;
    for (std::size_t k = 0; k < sc.segment_count(); ++k)
        v = std::max(v, std::max(norm(Scene::vec(sc.va, k)), norm(Scene::vec(sc.vb, k))) +
                            (reaction_time > 0.0 ? 0.5 * sc.path_acceleration[k] * reaction_time : 0.0));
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
    const double V = push_speed(sc, reaction_time);
    const double w = 2.0 * sc.kinetic_energy + V * V * push;
    return w > 0.0 ? sc.c[i] / std::sqrt(w) : sc.c[i];
}

// Largest delta with (delta - e) tau(delta) u(delta) <= C, tau = t_r + delta T_b / 2 and u = vmax + A tau / 2 (the
// segment's fastest point over the drive's travel): the brake's pair constraint at one s, e = d/(T_s v) the SSM
// ratio there (0 in the pure-PFL zone). The left side increases with delta beyond e, so bisection finds it.
inline double brake_delta(double e, double vmax, double A, double C, double t_r, double T_b) {
    const auto lhs = [&](long double x) {
        const long double tau = t_r + x * T_b / 2;
        return (x - e) * tau * (vmax + A * tau / 2);
    };
    long double lo = e, hi = e + 1;
    while (lhs(hi) <= C) {
        hi = e + 2 * (hi - e);
        if (hi > 1e300) return inf;
    }
    for (int i = 0; i < 200 && hi - lo > 1e-17L * hi; ++i) {
        const long double mid = 0.5L * (lo + hi);
        (lhs(mid) <= C ? lo : hi) = mid;
    }
    return static_cast<double>(lo);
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
    const double t_r = reaction_time, T_b = sc.braking_time;
    const auto C = [&](std::size_t i) { return sc.c[i] / std::sqrt(sc.k(i)); };  // [m] F/k
    if (criterion == cobotsafe::Criterion::pfl) {
        double c_min = inf;
        for (std::size_t i = 0; i < N; ++i)
            c_min = std::min(c_min, reaction == Reaction::brake ? C(i) : energy_c(sc, i, t_r));
        for (std::size_t k = 0; k < L; ++k) {
            const double vmax = segment_vmax(sc, k);
            if (!(vmax > 0.0)) continue;
            const auto value = [&](double c) {
                return reaction == Reaction::brake ? brake_delta(0.0, vmax, sc.path_acceleration[k], c, t_r, T_b) : c;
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
                    value = reaction == Reaction::brake
                                ? brake_delta(0.0, vmax, sc.path_acceleration[k], C(i), t_r, T_b)
                                : energy_c(sc, i, t_r);
            } else if (reaction == Reaction::torque_off) {
                const Minimum ssm = sampled_minimum([&](double s) { return mixed_ratio(sc, k, i, s, 0.0); });
                if (ssm.value < inf) value = ssm.value + energy_c(sc, i, t_r);
            } else {
                // delta <= d/(T v) + C/(tau u): the SSM ratio e at s, then delta - e against the segment's fastest
                // point over the travel.
                const Minimum m = sampled_minimum([&](double s) {
                    const double e = mixed_ratio(sc, k, i, s, 0.0);  // d / (T v), +inf where not approaching
                    if (!(e < inf)) return inf;
                    return brake_delta(e, vmax, sc.path_acceleration[k], C(i), t_r, T_b);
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
