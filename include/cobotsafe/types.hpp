// Plain input, parameter and output types of the scaling kernel.
// All quantities are SI and expressed in one world frame; units stand beside each field.
#pragma once

#include <cstddef>
#include <cstdint>
#include <limits>

namespace cobotsafe {

// Which safety rule the kernel enforces (docs/design.md §2).
enum class Criterion : int {
    mixed = 0,  // paper eq. (3): delta*v <= d/T_s + c*sqrt(m_R^-1 + m_H^-1), pure PFL below d_min
    ssm = 1,    // speed and separation monitoring: delta*v <= d/T_s
    pfl = 2,    // sensorless power and force limiting: delta*|v_s| <= c_min*sqrt(m_R^-1 + m_H^-1)
};

// How the per-pair problem is solved (docs/design.md §4, §5).
enum class Solver : int {
    exact = 0,  // global optimum of the quasi-convex ratio (ERRATA §6)
    paper = 1,  // Algorithm 1 of the paper, errata fixed, verified before it is returned
};

// How the PFL term turns a contact into an allowed approach speed (docs/design.md §11, docs/validation.md).
enum class ImpactModel : int {
    // The robot's whole kinetic energy may end up in the contact's spring: delta^2 * qdot_n^T B qdot_n <=
    // F^2/k (plus the reaction's push, below). What a multibody robot does in MuJoCo stays within it (issue 20).
    energy = 0,
    // Paper eq. (2): the two-body model with the reflected mass m_R = (n^T J B^-1 J^T n)^-1 at the contact;
    // the paper's bound and the shared test vectors. A coasting arm can exceed it (docs/validation.md §4).
    two_body = 1,
};

// What the drive does once a contact is detected, contact_reaction_time after its onset (energy model).
enum class ContactReaction : int {
    torque_off = 0,  // the drive keeps the velocity for t_r, then the robot is torque-free
    brake = 1,       // the drive keeps the velocity for t_r, then brakes along the path (SegmentsView::braking_time)
};

// Result of a call. Every value other than ok means delta = 0 (protective stop).
enum class Status : int {
    ok = 0,
    stopped_time_budget = 1,           // the call ran out of Parameters::time_budget: delta = 0 (not an input error)
    error_null_pointer = -100,         // a required array pointer is null
    error_capacity = -101,             // more segments or points than the workspace holds
    error_non_finite = -102,           // NaN or inf in an input array or parameter
    error_negative_radius = -103,      // radius < 0
    error_negative_c = -104,           // c < 0
    error_negative_inv_human_mass = -105,  // inv_human_mass < 0
    error_stop_time = -106,            // stop_time <= 0
    error_min_distance = -107,         // min_distance < 0
    error_not_symmetric = -108,        // maa or mbb not symmetric
    error_not_psd = -109,              // maa, mbb or [[maa, mab], [mab^T, mbb]] not positive semi-definite
    error_not_rigid = -110,            // endpoint velocities or mass blocks violate rigidity
    error_unknown_criterion = -111,    // criterion outside the enum
    error_unknown_solver = -112,       // solver outside the enum
    error_iterations = -113,           // paper_max_iterations outside [1, max_paper_iterations]
    error_time_budget = -114,          // time_budget < 0 or not finite
    error_unknown_impact_model = -115,  // impact_model or contact_reaction outside its enum
    error_reaction_time = -116,         // contact_reaction_time < 0, above max_contact_reaction_time or not finite
    error_kinetic_energy = -117,        // kinetic_energy missing (NaN), negative, or below what va/vb and M imply
    error_braking_time = -118,          // braking_time missing (NaN) or negative under ContactReaction::brake
    error_stiffness = -119,             // stiffness null, not finite or <= 0 where the reaction needs it
    error_path_acceleration = -120,     // path_acceleration null, not finite or < 0 where the reaction needs it
    error_label = -121,                 // a LabelledCloudView's label is not a region code (cobotsafe/cloud.hpp)
    error_field_type = -122,            // a LabelledCloudView's xyz_type or label_type is not one it reads
};

// Largest k_max accepted for Algorithm 1; also the size of the iteration histogram minus one.
constexpr int max_paper_iterations = 64;

// Link segments, structure of arrays as NumPy lays out C-contiguous (L,3) and (L,3,3) arrays.
// Segment k is a capsule whose axis runs from a[k] to b[k]; both points are fixed on one rigid body.
struct SegmentsView {
    std::size_t count = 0;           // L, number of segments
    const double* a = nullptr;       // [m]    (L,3) axis start
    const double* b = nullptr;       // [m]    (L,3) axis end (a == b: a sphere)
    const double* va = nullptr;      // [m/s]  (L,3) J_a * qdot_n, velocity of a under the nominal joint velocity
    const double* vb = nullptr;      // [m/s]  (L,3) J_b * qdot_n
    const double* maa = nullptr;     // [1/kg] (L,3,3) J_a B^-1 J_a^T, row-major
    const double* mab = nullptr;     // [1/kg] (L,3,3) J_a B^-1 J_b^T
    const double* mbb = nullptr;     // [1/kg] (L,3,3) J_b B^-1 J_b^T
    const double* radius = nullptr;  // [m]    (L) capsule radius >= 0; nullptr means 0 for every segment
    // The robot as a whole, for ImpactModel::energy (NaN: not given, an error under that model):
    double kinetic_energy = std::numeric_limits<double>::quiet_NaN();  // [J] qdot_n^T B qdot_n / 2
    // [s] time the drive takes to bring qdot_n to rest along the path at its deceleration capability
    // (ContactReaction::brake only; scaled by delta, the braking time of delta * qdot_n is delta * braking_time)
    double braking_time = std::numeric_limits<double>::quiet_NaN();
    // [m/s^2] (L) max over the segment's axis points of |Jdot_s(q, qdot_n) qdot_n|: how fast their speed can
    // change as the robot moves along its path at qdot_n (needed by the reaction: t_r > 0, or brake)
    const double* path_acceleration = nullptr;
};

// Labelled human point cloud.
struct HumanView {
    std::size_t count = 0;                   // N, number of points
    const double* points = nullptr;          // [m]       (N,3) positions
    const double* c = nullptr;               // [sqrt(N*m)] (N) F_max/sqrt(k) of each point's body region, >= 0
    const double* inv_human_mass = nullptr;  // [1/kg]    (N) 1/m_H >= 0; nullptr means 0 (clamped, quasi-static)
    // [N/m] (N) k > 0 of each point's body region; needed by the energy model with a reaction time > 0 and by
    // ContactReaction::brake (nullptr otherwise allowed)
    const double* stiffness = nullptr;
};

// Longest contact_reaction_time accepted [s]: a drive that pushes a second on a person is not a reaction.
constexpr double max_contact_reaction_time = 1.0;

// ContactReaction::brake solves for delta by regula falsi over kernel calls (docs/design.md §11): at most this many
// calls, stopping when the delta found is this close (relative) to the exact one; the delta returned is always
// one the brake bound holds for (below the exact one).
constexpr int brake_evaluations = 24;
constexpr double brake_tolerance = 1e-4;

struct Parameters {
    double stop_time = 0.5;                 // [s] T_s > 0, robot stopping time
    double min_distance = 0.05;             // [m] d_min >= 0: closer pairs follow pure PFL (paper eq. 5), mixed only
    Criterion criterion = Criterion::mixed;
    Solver solver = Solver::exact;
    int paper_max_iterations = 10;          // [-] k_max of Algorithm 1, 1..max_paper_iterations
    bool prune = true;                      // skip pairs whose certified lower bound cannot limit (exact solver)
    bool per_point = false;                 // also compute the delta of every human point (slower)
    // [s] >= 0: when the call has run this long it stops with Status::stopped_time_budget and delta = 0,
    // so a monitor's protective stop goes out on time instead of after a slow cycle; 0: no budget. Checked
    // between groups of pairs, so the call may overrun the budget by a few microseconds, and once more at the
    // end: a call that took longer than its budget never returns ok.
    double time_budget = 0.0;
    // [s] The monotonic clock time_budget is measured by, read at the call's start and at its checks; nullptr:
    // std::chrono::steady_clock. For a controller's own time base, and for tests that must not depend on how
    // busy the machine is. It must not throw.
    double (*clock)() = nullptr;
    // The PFL term (ImpactModel): the energy bound by default, the paper's two-body bound as a named option.
    ImpactModel impact_model = ImpactModel::energy;
    // [s] t_r >= 0: from a contact's onset the drive keeps the velocity this long (detection + controller),
    // then does contact_reaction. 0: torque-free from the onset (coasting). Energy model only.
    double contact_reaction_time = 0.0;
    ContactReaction contact_reaction = ContactReaction::torque_off;
};

// The pair that sets delta.
struct LimitingPair {
    int segment = -1;             // [-] segment index, -1 when nothing limits
    int point = -1;               // [-] human point index, -1 when nothing limits
    double s = 0.0;               // [-] position along the axis, 0 at a, 1 at b
    double distance = 0.0;        // [m] distance from the point to the capsule surface at s (negative: inside)
    double approach_speed = 0.0;  // [m/s] nominal speed of the axis point at s toward the human point;
                                  //       pfl: the full speed |v_s|; pure-PFL pairs (mixed, closer than
                                  //       min_distance; s is then the closest axis point): max_s |v_s|
    double c = 0.0;               // [sqrt(N*m)] c of the limiting point's body region
};

// What went wrong, for messages: which quantity, at which index, with which value, and what was expected.
struct InputIssue {
    Status status = Status::ok;
    const char* quantity = "";  // e.g. "radius", "maa", "points"
    long index = -1;            // first offending segment or point, -1 for a parameter
    double value = 0.0;         // the offending value (for matrices: the smallest eigenvalue or residual)
    double limit = 0.0;         // the bound it violated
};

struct Result {
    Status status = Status::ok;
    // What was wrong with the input when status is an error (describe() makes the sentence): built by the check
    // that found it, so that a caller's message needs no second pass over the input.
    InputIssue issue;
    double delta = 0.0;           // [-] largest safe scaling of the nominal joint velocity, in [0, 1]
    LimitingPair limiting;
    int paper_iterations = 0;     // [-] most Algorithm 1 iterations any pair needed (paper solver)
    std::size_t pairs_solved = 0;     // [-] pairs handed to a per-pair solver (the rest were pruned)
    std::size_t paper_fallbacks = 0;  // [-] pairs where Algorithm 1's delta failed verification
    bool reordered = false;           // the cloud was copied in grid order first (every pruned call but one
                                      // whose box overflows, docs/design.md §8): the same result
};

}  // namespace cobotsafe
