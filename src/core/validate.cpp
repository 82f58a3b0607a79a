// Input checks shared by the status path (scale) and the throwing path (bindings).
#include <cmath>
#include <cstdio>
#include <stdexcept>
#include <string>

#include "cobotsafe/scale.hpp"
#include "criterion.hpp"
#include "linalg.hpp"

namespace cobotsafe {
namespace {

InputIssue issue(Status status, const char* quantity, long index, double value, double limit = 0.0) {
    InputIssue out;
    out.status = status;
    out.quantity = quantity;
    out.index = index;
    out.value = value;
    out.limit = limit;
    return out;
}

// The hot call validates every input every cycle, so the common all-valid case is one branch-free,
// vectorisable pass (a select, which GCC vectorises without fast-math); the index is searched only
// when something is wrong.
bool any_non_finite(const double* x, std::size_t n) {
    double flag = 0.0;
    for (std::size_t i = 0; i < n; ++i) {
        const double z = x[i] * 0.0;  // NaN exactly when x is NaN or inf
        flag = (z == z) ? flag : 1.0;
    }
    return flag != 0.0;
}

bool any_negative(const double* x, std::size_t n) {
    double flag = 0.0;
    for (std::size_t i = 0; i < n; ++i) flag = (x[i] < 0.0) ? 1.0 : flag;
    return flag != 0.0;
}

bool all_finite_non_negative(const double* x, std::size_t n) {
    double flag = 0.0;
    for (std::size_t i = 0; i < n; ++i) {
        const double z = x[i] * 0.0;
        flag = ((z == z) & (x[i] >= 0.0)) ? flag : 1.0;
    }
    return flag == 0.0;
}

// First non-finite entry of an array, or -1.
long first_non_finite(const double* x, std::size_t n) {
    if (!any_non_finite(x, n)) return -1;
    for (std::size_t i = 0; i < n; ++i)
        if (!std::isfinite(x[i])) return static_cast<long>(i);
    return -1;
}

// First entry below zero (-0.0 counts as zero), or -1.
long first_negative(const double* x, std::size_t n) {
    if (!any_negative(x, n)) return -1;
    for (std::size_t i = 0; i < n; ++i)
        if (x[i] < 0.0) return static_cast<long>(i);
    return -1;
}

// The symmetric part of a row-major n x n: a slightly asymmetric maa passed the symmetry check and is used
// through its symmetric part.
void symmetrise(const double* m, int n, double* out) {
    for (int i = 0; i < n; ++i) {
        out[i * n + i] = m[i * n + i];
        for (int j = i + 1; j < n; ++j) out[i * n + j] = out[j * n + i] = 0.5 * (m[i * n + j] + m[j * n + i]);
    }
}

InputIssue check_symmetric(const double* m, const char* name, long k) {
    double largest = 0.0, asym = 0.0;
    for (int i = 0; i < 9; ++i) largest = std::max(largest, std::abs(m[i]));
    asym = std::max({std::abs(m[1] - m[3]), std::abs(m[2] - m[6]), std::abs(m[5] - m[7])});
    const double limit = symmetry_tolerance * largest;
    if (asym > limit) return issue(Status::error_not_symmetric, name, k, asym, limit);
    return {};
}

// PSD within tolerance of a symmetric n x n (row-major); on failure reports the smallest eigenvalue.
InputIssue check_psd(const double* m, int n, const char* name, long k) {
    double trace = 0.0;
    for (int i = 0; i < n; ++i) trace += m[i * n + i];
    const double tol = psd_tolerance * std::max(trace, 0.0);
    double work[36];
    symmetrise(m, n, work);
    double worst = 0.0;
    const auto psd = [&] {  // n is 3 (maa, mbb) or 6 (the joint block)
        return n == 3 ? detail::psd_within<3>(work, tol, &worst) : detail::psd_within<6>(work, tol, &worst);
    };
    if (trace >= 0.0 && psd()) return {};
    double sym[36];  // for the message only (the test overwrote work)
    symmetrise(m, n, sym);
    return issue(Status::error_not_psd, name, k, detail::jacobi_lambda_min(sym, n), -tol);
}

}  // namespace

InputIssue check_segments(const SegmentsView& s) noexcept {
    const std::size_t L = s.count;
    if (L == 0) return {};
    const struct {
        const double* data;
        const char* name;
        std::size_t width;
    } arrays[] = {{s.a, "a", 3},     {s.b, "b", 3},     {s.va, "va", 3},  {s.vb, "vb", 3},
                  {s.maa, "maa", 9}, {s.mab, "mab", 9}, {s.mbb, "mbb", 9}};
    for (const auto& arr : arrays) {
        if (arr.data == nullptr) return issue(Status::error_null_pointer, arr.name, -1, static_cast<double>(L));
        const long bad = first_non_finite(arr.data, L * arr.width);
        if (bad >= 0)
            return issue(Status::error_non_finite, arr.name, bad / static_cast<long>(arr.width), arr.data[bad]);
    }
    if (s.radius != nullptr) {
        const long bad = first_non_finite(s.radius, L);
        if (bad >= 0) return issue(Status::error_non_finite, "radius", bad, s.radius[bad]);
        const long neg = first_negative(s.radius, L);
        if (neg >= 0) return issue(Status::error_negative_radius, "radius", neg, s.radius[neg]);
    }
    for (std::size_t k = 0; k < L; ++k) {
        const long kk = static_cast<long>(k);
        const double* maa = s.maa + 9 * k;
        const double* mab = s.mab + 9 * k;
        const double* mbb = s.mbb + 9 * k;
        InputIssue found = check_symmetric(maa, "maa", kk);
        if (found.status == Status::ok) found = check_symmetric(mbb, "mbb", kk);
        // The PSD tests: a block that is clearly definite (definite_ldlt3) and a 6x6 whose Schur complement passes
        // (schur_psd6) are accepted at once; the rest, and every failure and its message, are check_psd's.
        double maa_s[9], mbb_s[9];
        symmetrise(maa, 3, maa_s);
        symmetrise(mbb, 3, mbb_s);
        detail::Ldlt3 maa_f, mbb_f;
        const bool maa_definite = detail::definite_ldlt3(maa_s, &maa_f);
        const bool mbb_definite = detail::definite_ldlt3(mbb_s, &mbb_f);
        const auto block_accepted = [](const double* m, const detail::Ldlt3& f) {
            return detail::ldlt3_psd_within(f, psd_tolerance * std::max(m[0] + m[4] + m[8], 0.0));
        };
        if (found.status == Status::ok && !block_accepted(maa_s, maa_f)) found = check_psd(maa, 3, "maa", kk);
        if (found.status == Status::ok && !block_accepted(mbb_s, mbb_f)) found = check_psd(mbb, 3, "mbb", kk);
        const double trace6 = maa_s[0] + maa_s[4] + maa_s[8] + mbb_s[0] + mbb_s[4] + mbb_s[8];
        const double tol6 = psd_tolerance * std::max(trace6, 0.0);
        const auto schur_accepts = [&] {  // about maa, or where maa is singular (a link near the base) about mbb
            return maa_definite ? detail::schur_psd6(maa_f, mab, mbb_s, trace6, tol6)
                                : mbb_definite && detail::schur_psd6(mbb_f, mab, maa_s, trace6, tol6, true);
        };
        if (found.status == Status::ok && !schur_accepts()) {
            double m6[36];
            for (int i = 0; i < 3; ++i)
                for (int j = 0; j < 3; ++j) {
                    m6[i * 6 + j] = maa[3 * i + j];
                    m6[i * 6 + j + 3] = mab[3 * i + j];
                    m6[(i + 3) * 6 + j] = mab[3 * j + i];
                    m6[(i + 3) * 6 + j + 3] = mbb[3 * i + j];
                }
            found = check_psd(m6, 6, "[[maa, mab], [mab^T, mbb]]", kk);
        }
        if (found.status != Status::ok) return found;

        // Rigidity (ERRATA §8): the velocity of b relative to a is orthogonal to b - a, and the
        // mass blocks agree along b - a because J_a^T r_ba = J_b^T r_ba.
        double rba[3], dv[3];
        detail::sub3(s.b + 3 * k, s.a + 3 * k, rba);
        detail::sub3(s.vb + 3 * k, s.va + 3 * k, dv);
        const double len = detail::norm3(rba);
        const double speed = detail::norm3(s.va + 3 * k) + detail::norm3(s.vb + 3 * k);
        const double v_res = std::abs(detail::dot3(rba, dv));
        const double v_lim = rigidity_tolerance * len * speed;
        if (v_res > v_lim) return issue(Status::error_not_rigid, "r_ba . (vb - va)", kk, v_res, v_lim);
        if (len == 0.0) {
            // A sphere (a = b) is one point: one velocity and one inverse-mass block.
            const double dv_norm = detail::norm3(dv);
            const double dv_lim = rigidity_tolerance * speed;
            if (dv_norm > dv_lim) return issue(Status::error_not_rigid, "vb - va (a sphere, a = b)", kk, dv_norm, dv_lim);
            double dm = 0.0;
            for (int i = 0; i < 9; ++i)
                dm = std::max({dm, std::abs(maa[i] - mab[i]), std::abs(mbb[i] - mab[i])});
            const double m_scale = std::abs(maa[0] + maa[4] + maa[8]) + std::abs(mbb[0] + mbb[4] + mbb[8]);
            if (dm > rigidity_tolerance * m_scale)
                return issue(Status::error_not_rigid, "maa - mab, mbb - mab (a sphere, a = b)", kk, dm,
                             rigidity_tolerance * m_scale);
        }
        const double mass_scale = std::abs(maa[0] + maa[4] + maa[8]) + std::abs(mbb[0] + mbb[4] + mbb[8]);
        double x1[3], x2[3], y1[3], y2[3];
        detail::matvec3(maa, rba, x1);
        detail::matvec3(mab, rba, x2);
        detail::matTvec3(mab, rba, y1);
        detail::matvec3(mbb, rba, y2);
        double d1[3], d2[3];
        detail::sub3(x1, x2, d1);
        detail::sub3(y1, y2, d2);
        const double m_lim = rigidity_tolerance * mass_scale * len;
        const double r1 = detail::norm3(d1), r2 = detail::norm3(d2);
        if (r1 > m_lim) return issue(Status::error_not_rigid, "(maa - mab) r_ba", kk, r1, m_lim);
        if (r2 > m_lim) return issue(Status::error_not_rigid, "(mab^T - mbb) r_ba", kk, r2, m_lim);
    }
    return {};
}

InputIssue check_human(const HumanView& h) noexcept {
    const std::size_t N = h.count;
    if (N == 0) return {};
    if (h.points == nullptr) return issue(Status::error_null_pointer, "points", -1, static_cast<double>(N));
    if (h.c == nullptr) return issue(Status::error_null_pointer, "c", -1, static_cast<double>(N));
    long bad = first_non_finite(h.points, 3 * N);
    if (bad >= 0) return issue(Status::error_non_finite, "points", bad / 3, h.points[bad]);
    if (!all_finite_non_negative(h.c, N)) {
        bad = first_non_finite(h.c, N);
        if (bad >= 0) return issue(Status::error_non_finite, "c", bad, h.c[bad]);
        bad = first_negative(h.c, N);
        if (bad >= 0) return issue(Status::error_negative_c, "c", bad, h.c[bad]);
    }
    if (h.inv_human_mass != nullptr) {
        if (!all_finite_non_negative(h.inv_human_mass, N)) {
            bad = first_non_finite(h.inv_human_mass, N);
            if (bad >= 0) return issue(Status::error_non_finite, "inv_human_mass", bad, h.inv_human_mass[bad]);
            bad = first_negative(h.inv_human_mass, N);
            if (bad >= 0)
                return issue(Status::error_negative_inv_human_mass, "inv_human_mass", bad, h.inv_human_mass[bad]);
        }
    }
    return {};
}

InputIssue check_parameters(const Parameters& p) noexcept {
    if (!std::isfinite(p.stop_time)) return issue(Status::error_non_finite, "stop_time", -1, p.stop_time);
    if (p.stop_time <= 0.0) return issue(Status::error_stop_time, "stop_time", -1, p.stop_time);
    if (!std::isfinite(p.min_distance)) return issue(Status::error_non_finite, "min_distance", -1, p.min_distance);
    if (p.min_distance < 0.0) return issue(Status::error_min_distance, "min_distance", -1, p.min_distance);
    if (detail::find_criterion(p.criterion) == nullptr)
        return issue(Status::error_unknown_criterion, "criterion", -1, static_cast<int>(p.criterion));
    const int solver = static_cast<int>(p.solver);
    if (solver < 0 || solver > 1) return issue(Status::error_unknown_solver, "solver", -1, solver);
    if (p.paper_max_iterations < 1 || p.paper_max_iterations > max_paper_iterations)
        return issue(Status::error_iterations, "paper_max_iterations", -1, p.paper_max_iterations,
                     max_paper_iterations);
    if (!std::isfinite(p.time_budget) || p.time_budget < 0.0)
        return issue(Status::error_time_budget, "time_budget", -1, p.time_budget);
    const int model = static_cast<int>(p.impact_model);
    if (model < 0 || model > 1) return issue(Status::error_unknown_impact_model, "impact_model", -1, model);
    const int reaction = static_cast<int>(p.contact_reaction);
    if (reaction < 0 || reaction > 1)
        return issue(Status::error_unknown_impact_model, "contact_reaction", -1, reaction);
    if (!(p.contact_reaction_time >= 0.0 && p.contact_reaction_time <= max_contact_reaction_time))
        return issue(Status::error_reaction_time, "contact_reaction_time", -1, p.contact_reaction_time,
                     max_contact_reaction_time);
    return {};
}

bool impact_needs_stiffness(const Parameters& p) noexcept {
    return p.impact_model == ImpactModel::energy && detail::has_contact_term(p.criterion) &&
           (p.contact_reaction == ContactReaction::brake || p.contact_reaction_time > 0.0);
}

InputIssue check_impact(const SegmentsView& s, const HumanView& h, const Parameters& p) noexcept {
    if (p.impact_model != ImpactModel::energy || !detail::has_contact_term(p.criterion)) return {};
    if (p.contact_reaction == ContactReaction::brake) {
        if (!(s.braking_time >= 0.0) || !std::isfinite(s.braking_time))
            return issue(Status::error_braking_time, "braking_time", -1, s.braking_time);
        if (s.braking_time == 0.0 && p.contact_reaction_time == 0.0)
            return issue(Status::error_braking_time, "braking_time", -1, s.braking_time, 1.0);
    } else {
        const double E = s.kinetic_energy;
        if (!(E >= 0.0) || !std::isfinite(E)) return issue(Status::error_kinetic_energy, "kinetic_energy", -1, E);
        // Cauchy-Schwarz: for v = J q and M = J B^-1 J^T, (n.v)^2 <= (n^T M n)(q^T B q) for every n; with n = v/|v|,
        // |v|^4 <= (v^T M v) 2E. A kinetic energy below that (e.g. 0 for a moving robot) would let delta grow.
        for (std::size_t k = 0; k < s.count; ++k) {
            const double* ends[2][2] = {{s.va + 3 * k, s.maa + 9 * k}, {s.vb + 3 * k, s.mbb + 9 * k}};
            for (const auto& end : ends) {
                const double* v = end[0];
                double Mv[3];
                detail::matvec3(end[1], v, Mv);
                const double v2 = detail::dot3(v, v);
                const double needed = v2 * v2;                   // [m^4/s^4]
                const double available = detail::dot3(v, Mv) * 2.0 * E;  // [1/kg m^2/s^2 J]
                if (needed > available * (1.0 + kinetic_energy_tolerance))
                    return issue(Status::error_kinetic_energy, "kinetic_energy", static_cast<long>(k), E,
                                 needed / (2.0 * detail::dot3(v, Mv)));
            }
        }
    }
    if (impact_needs_stiffness(p)) {
        if (s.count > 0 && s.path_acceleration == nullptr)
            return issue(Status::error_path_acceleration, "path_acceleration", -1, static_cast<double>(s.count));
        for (std::size_t k = 0; k < s.count; ++k)
            if (!(s.path_acceleration[k] >= 0.0) || !std::isfinite(s.path_acceleration[k]))
                return issue(Status::error_path_acceleration, "path_acceleration", static_cast<long>(k),
                             s.path_acceleration[k]);
        if (h.count > 0 && h.stiffness == nullptr)
            return issue(Status::error_stiffness, "stiffness", -1, static_cast<double>(h.count));
        for (std::size_t i = 0; i < h.count; ++i)
            if (!(h.stiffness[i] > 0.0) || !std::isfinite(h.stiffness[i]))
                return issue(Status::error_stiffness, "stiffness", static_cast<long>(i), h.stiffness[i]);
    }
    return {};
}

const char* status_name(Status status) noexcept {
    switch (status) {
        case Status::ok: return "ok";
        case Status::stopped_time_budget: return "stopped_time_budget";
        case Status::error_null_pointer: return "error_null_pointer";
        case Status::error_capacity: return "error_capacity";
        case Status::error_non_finite: return "error_non_finite";
        case Status::error_negative_radius: return "error_negative_radius";
        case Status::error_negative_c: return "error_negative_c";
        case Status::error_negative_inv_human_mass: return "error_negative_inv_human_mass";
        case Status::error_stop_time: return "error_stop_time";
        case Status::error_min_distance: return "error_min_distance";
        case Status::error_not_symmetric: return "error_not_symmetric";
        case Status::error_not_psd: return "error_not_psd";
        case Status::error_not_rigid: return "error_not_rigid";
        case Status::error_unknown_criterion: return "error_unknown_criterion";
        case Status::error_unknown_solver: return "error_unknown_solver";
        case Status::error_iterations: return "error_iterations";
        case Status::error_time_budget: return "error_time_budget";
        case Status::error_unknown_impact_model: return "error_unknown_impact_model";
        case Status::error_reaction_time: return "error_reaction_time";
        case Status::error_kinetic_energy: return "error_kinetic_energy";
        case Status::error_braking_time: return "error_braking_time";
        case Status::error_stiffness: return "error_stiffness";
        case Status::error_path_acceleration: return "error_path_acceleration";
        case Status::error_label: return "error_label";
        case Status::error_field_type: return "error_field_type";
    }
    return "unknown status";
}

const char* criterion_name(Criterion criterion) noexcept {
    const detail::CriterionRule* rule = detail::find_criterion(criterion);
    return rule != nullptr ? rule->name : "unknown criterion";
}

std::string describe(const InputIssue& is) {
    char buf[512];
    const std::string where =
        is.index >= 0 ? std::string(is.quantity) + "[" + std::to_string(is.index) + "]" : std::string(is.quantity);
    const char* w = where.c_str();
    switch (is.status) {
        case Status::ok: return "ok";
        case Status::stopped_time_budget: return "the call ran out of its time budget";
        case Status::error_time_budget:
            std::snprintf(buf, sizeof buf, "time_budget = %g s: expected a finite number >= 0 (0: no budget)",
                          is.value);
            break;
        case Status::error_null_pointer:
            std::snprintf(buf, sizeof buf, "%s is null but %.0f entries were announced: expected an array", is.quantity,
                          is.value);
            break;
        case Status::error_capacity:
            std::snprintf(buf, sizeof buf, "%s count %.0f exceeds the workspace capacity: expected at most %.0f",
                          is.quantity, is.value, is.limit);
            break;
        case Status::error_non_finite:
            std::snprintf(buf, sizeof buf, "%s = %g: expected a finite number", w, is.value);
            break;
        case Status::error_negative_radius:
            std::snprintf(buf, sizeof buf, "%s = %g m: expected a radius >= 0", w, is.value);
            break;
        case Status::error_negative_c:
            std::snprintf(buf, sizeof buf, "%s = %g sqrt(N*m): expected c = F/sqrt(k) >= 0", w, is.value);
            break;
        case Status::error_negative_inv_human_mass:
            std::snprintf(buf, sizeof buf, "%s = %g 1/kg: expected 1/m_H >= 0 (0 for a clamped contact)", w,
                          is.value);
            break;
        case Status::error_stop_time:
            std::snprintf(buf, sizeof buf, "stop_time = %g s: expected T_s > 0", is.value);
            break;
        case Status::error_min_distance:
            std::snprintf(buf, sizeof buf, "min_distance = %g m: expected >= 0", is.value);
            break;
        case Status::error_not_symmetric:
            std::snprintf(buf, sizeof buf, "%s is not symmetric: largest |m_ij - m_ji| = %g 1/kg, expected <= %g", w,
                          is.value, is.limit);
            break;
        case Status::error_not_psd:
            std::snprintf(buf, sizeof buf,
                          "%s is not positive semi-definite: smallest eigenvalue %g 1/kg, expected >= %g", w,
                          is.value, is.limit);
            break;
        case Status::error_not_rigid:
            std::snprintf(buf, sizeof buf,
                          "segment %ld is not rigid: |%s| = %g, expected <= %g (both endpoints must be fixed on one "
                          "rigid body with exact Jacobians; split the segment otherwise)",
                          is.index, is.quantity, is.value, is.limit);
            break;
        case Status::error_unknown_criterion: {
            // "mixed (0), ssm (1) or pfl (2)": every criterion of the table.
            std::string expected;
            for (std::size_t i = 0; i < detail::criterion_count; ++i) {
                if (i > 0) expected += i + 1 < detail::criterion_count ? ", " : " or ";
                expected += std::string(detail::criterion_rules[i].name) + " (" + std::to_string(i) + ")";
            }
            std::snprintf(buf, sizeof buf, "criterion = %.0f: expected %s", is.value, expected.c_str());
            break;
        }
        case Status::error_unknown_solver:
            std::snprintf(buf, sizeof buf, "solver = %.0f: expected exact (0) or paper (1)", is.value);
            break;
        case Status::error_unknown_impact_model:
            std::snprintf(buf, sizeof buf, "%s = %.0f: expected %s", is.quantity, is.value,
                          std::string(is.quantity) == "impact_model" ? "energy (0) or two_body (1)"
                                                                     : "torque_off (0) or brake (1)");
            break;
        case Status::error_reaction_time:
            std::snprintf(buf, sizeof buf, "contact_reaction_time = %g s: expected a finite time in [0, %g] s",
                          is.value, is.limit);
            break;
        case Status::error_kinetic_energy:
            if (std::isnan(is.value))
                std::snprintf(buf, sizeof buf,
                              "kinetic_energy is not given (NaN): impact_model energy needs qdot_n^T B qdot_n / 2 "
                              "[J] of the robot (or impact_model two_body, the paper's bound)");
            else if (is.index >= 0)
                std::snprintf(buf, sizeof buf,
                              "kinetic_energy = %g J is below what segment %ld's endpoint velocity and mass block "
                              "imply (Cauchy-Schwarz): expected at least %g J",
                              is.value, is.index, is.limit);
            else
                std::snprintf(buf, sizeof buf, "kinetic_energy = %g J: expected a finite energy >= 0", is.value);
            break;
        case Status::error_braking_time:
            if (is.limit > 0.0)
                std::snprintf(buf, sizeof buf,
                              "braking_time = 0 s with contact_reaction_time = 0: the brake reaction needs a "
                              "braking_time > 0 s or a reaction time > 0 s");
            else
                std::snprintf(buf, sizeof buf,
                              "braking_time = %g s: expected a finite time >= 0 s (contact_reaction brake needs "
                              "the time to stop qdot_n)",
                              is.value);
            break;
        case Status::error_path_acceleration:
            if (is.index < 0)
                std::snprintf(buf, sizeof buf,
                              "path_acceleration is null but %.0f segments were given: the contact reaction needs "
                              "each segment's max |Jdot qdot_n| [m/s^2]",
                              is.value);
            else
                std::snprintf(buf, sizeof buf, "%s = %g m/s^2: expected a finite acceleration >= 0", w, is.value);
            break;
        case Status::error_stiffness:
            if (is.index < 0)
                std::snprintf(buf, sizeof buf,
                              "stiffness is null but %.0f points were given: the contact reaction needs each "
                              "point's k [N/m]",
                              is.value);
            else
                std::snprintf(buf, sizeof buf, "%s = %g N/m: expected a finite spring constant k > 0", w, is.value);
            break;
        case Status::error_label:
            std::snprintf(buf, sizeof buf, "%s = %g: expected an integer region code in 0..%.0f", w, is.value,
                          is.limit - 1);
            break;
        case Status::error_field_type:
            std::snprintf(buf, sizeof buf, "%s = %.0f: expected a sensor_msgs/PointField datatype (1-8)%s", w,
                          is.value, std::string(is.quantity) == "xyz_type" ? " of float32 (7) or float64 (8)" : "");
            break;
        case Status::error_iterations:
            std::snprintf(buf, sizeof buf, "paper_max_iterations = %.0f: expected an integer in [1, %.0f]", is.value,
                          is.limit);
            break;
        default:
            std::snprintf(buf, sizeof buf, "%s: invalid input", w);
    }
    return buf;
}

namespace {
void throw_if(const InputIssue& is) {
    if (is.status != Status::ok) throw std::invalid_argument(describe(is));
}
}  // namespace

void validate_segments(const SegmentsView& segments) { throw_if(check_segments(segments)); }
void validate_human(const HumanView& human) { throw_if(check_human(human)); }
void validate_impact(const SegmentsView& segments, const HumanView& human, const Parameters& params) {
    throw_if(check_impact(segments, human, params));
}
void validate_parameters(const Parameters& params) { throw_if(check_parameters(params)); }

}  // namespace cobotsafe
