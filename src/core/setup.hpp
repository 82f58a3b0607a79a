// The kernel's per-call data (per-segment setup, point blocks, sphere arrays, the batch of pairs) and its sizes:
// internal to src/core, held by the workspace's KernelBuffers (buffers.hpp).
#pragma once

#include <cstddef>
#include <vector>

namespace cobotsafe::detail {

// Quantities of one segment that do not depend on the human point (docs/design.md §3).
// Symmetric 3x3 matrices are packed as {xx, yy, zz, xy, xz, yz}.
struct SegmentSetup {
    double a[3];        // [m]    axis start
    double rba[3];      // [m]    b - a
    double va[3];       // [m/s]  velocity of a
    double dv[3];       // [m/s]  vb - va
    double rba2;        // [m^2]  |b - a|^2
    double inv_rba2;    // [1/m^2] 1/|b - a|^2, 0 for a sphere
    double l1_const;    // [m^2/s] s-coefficient of L(s) not depending on the point: -va.rba + max(0, -dv.rba)
    double l_slack;     // [m^2/s] |dv.rba|: how far the affine L(s) may exceed the true one (rigidity residual)
    double radius;      // [m]
    // The zones of docs/design.md §2, widened by the rounding of the computed distance (zone_margin, §7): a pair
    // whose computed squared axis distance is at most contact2 is on or inside the capsule; at most zone2 (mixed),
    // within d_min of it (pure PFL). When the float test cannot tell, the pair is in the stricter zone.
    double contact_radius, zone_radius;  // [m]   rho + margin, rho + d_min + margin
    double contact2, zone2;              // [m^2] their squares
    double vmax;        // [m/s]  max(|va|, |vb|) = max over the segment of |v_s| (norm of an affine map)
    // The mass polynomial M(s) = J_s B^-1 J_s^T = K0 + s K1 + s^2 K2 (packed symmetric 3x3, off-diagonals doubled:
    // x^T K x is the dot product with x's monomials {xx, yy, zz, xy, xz, yz}), with K1 halved, and the products
    // the coefficients of Q need (make_problem, docs/design.md §3.2).
    double k0_form[6], k1_half_form[6], k2_form[6];  // [1/kg]   maa, sym(mab) - maa, maa + mbb - 2 sym(mab)
    double k0_rba[3], k1_rba[3], k2_rba[3];          // [m/kg]   K_i r_ba
    double h0_rba[3];                                // [m/kg]   (mab^T - maa) r_ba
    double rba_k_rba[3];                             // [m^2/kg] r_ba^T K_i r_ba
    double nu;          // [m/kg] |M6 z|, z = [r_ba; -r_ba]: mass-block rigidity residual (0 when rigid)
    double eps;         // [m/sqrt(kg)] sqrt(sqrt(2)|r_ba| nu) >= sqrt(z^T M6 z): bound on |sqrt(Q~) - sqrt(Q)|
    double mu;          // [1/kg] certified lower bound of lambda_min(M(s)) over s in [0,1]
    double sqrt_mu;     // [1/sqrt(kg)]
    bool mu_known;      // mu holds the cheap bound (computed on demand: 0, also a lower bound, until then)
    bool mu_refined;    // mu already refined to 1e-8 relative (done on the first pure-PFL pair)
    // ImpactModel::energy: the pure-PFL zone's value is c * zone_scale (the blocks are v_s v_s^T times zone_scale^2,
    // whose smallest eigenvalue is 0: any direction gives delta * v_n <= c * zone_scale * v_n, docs/design.md §11),
    // not c * sqrt(mu + h) / vmax. 0: the two-body rule.
    double zone_scale;
    bool may_limit;     // some point may limit the segment: false once the spatial sort's cell tests rule out
                        // every point at threshold 1 (then every pair is at 1 or above)
};

// A run of consecutive human points (or, for a grid cell, of entries of the block order) with a
// bounding sphere, for pruning whole runs at once.
struct PointBlock {
    std::size_t begin, end;  // [-] point indices [begin, end) (cells: indices into the block order)
    double lo[3], hi[3];     // [m] axis-aligned bounding box
    double center[3];        // [m] bounding sphere
    double radius;           // [m]
    double c_min;            // [sqrt(N*m)]
    double c_max;            // [sqrt(N*m)]
    double h_min;            // [1/kg]
    double first;            // [-] smallest point index inside, as a double (ties go to the lowest index)
};

// The bounding spheres of blocks or cells as a structure of arrays, so that the bound of docs/design.md §8
// is tested for many spheres in one vectorised loop.
struct SphereArrays {
    std::vector<double> x, y, z;     // [m] centre
    std::vector<double> radius;      // [m]
    std::vector<double> hx, hy, hz;  // [m] half extents of the bounding box
    std::vector<double> c_min;       // [sqrt(N*m)]
    std::vector<double> c_max;       // [sqrt(N*m)]
    std::vector<double> h_min;       // [1/kg]
    std::vector<double> first;       // [-] smallest point index inside
    std::vector<double> pruned;      // [-] output of the test: 1 where the bound rules the sphere out
    std::vector<double> distance;    // [m] output: distance from the axis to the sphere (may be negative)

    // Entries past the last sphere that a test may compute and write (filter_spheres, prune.hpp, rounds its count up
    // to a whole number of 8-lane vectors, so that no scalar remainder loop runs).
    static constexpr std::size_t lanes = 8;

    explicit SphereArrays(std::size_t n)
        : x(n + lanes), y(n + lanes), z(n + lanes), radius(n + lanes), hx(n + lanes), hy(n + lanes), hz(n + lanes),
          c_min(n + lanes), c_max(n + lanes), h_min(n + lanes), first(n + lanes), pruned(n + lanes),
          distance(n + lanes) {}

    void set(std::size_t i, const PointBlock& b) {
        x[i] = b.center[0], y[i] = b.center[1], z[i] = b.center[2];
        radius[i] = b.radius;
        hx[i] = 0.5 * (b.hi[0] - b.lo[0]), hy[i] = 0.5 * (b.hi[1] - b.lo[1]), hz[i] = 0.5 * (b.hi[2] - b.lo[2]);
        c_min[i] = b.c_min, c_max[i] = b.c_max, h_min[i] = b.h_min, first[i] = b.first;
    }
};

// Best pair found so far for one segment.
struct SegmentBest {
    double delta;     // [-]
    int point;        // [-]
    double s;         // [-]
    bool full_speed;  // the rule bounds |v_s| (pure PFL) rather than the approach speed
};

// Up to pair_batch_size pairs of one segment, for the batched exact solve (src/core/batch.cpp, exact_pairs),
// structure of arrays. Large enough that the pairs whose minimum needs Newton (a tenth of a
// close person's) fill vectors too.
constexpr std::size_t pair_batch_size = 256;
struct PairBatch {
    using Lanes = double[pair_batch_size];
    std::size_t n = 0;
    std::size_t point[pair_batch_size];  // the points, by index into the cloud the kernel reads (point_of)
    bool range = false;                  // pair j is point point[0] + j, and only point[0] is set
    std::size_t point_of(std::size_t j) const { return range ? point[0] + j : point[j]; }
    // pair()'s first tests, per pair: squared axis distance [m^2], L's majorant [m^2/s]. (The AVX-512 packing of a
    // range batch does not store them per pair: it keeps D2, make_problem's |w0|^2, per packed pair.)
    Lanes D2, l_max;
    // The pairs that go to the ratio, packed: entry j is pair solved[j] of the batch, with its point [m] (the AVX-512
    // packing: r = point - a), c [sqrt(N*m)] and 1/m_H [1/kg].
    std::size_t m = 0;
    std::size_t solved[pair_batch_size];
    Lanes px, py, pz, pc, ph;
    // Their problems, as far as evaluate() and end_decision() read them (RatioProblem's fields, same units),
    // the ends of {L > 0} (EndValues) and what end_decision makes of them.
    Lanes s_line, m2, s0, L0, l1, Q0, Q1, Q2, eps;
    Lanes root, lo, hi, first_lo, phi_first, value;
    // What end_decision makes of them, and the output: per packed pair j, end_state[j] is end_solved, with
    // end_delta[j] [-] and end_s[j] [-] bit for bit pair()'s delta and s, or end_windows (for the one-pair code).
    Lanes end_delta, end_s, end_state;
    // After the first tests a pair goes to the ratio (packed, above), or is listed here for the one-pair code
    // (pure PFL or inside the capsule: the contact zone), in order, or is neither (moving away: it cannot limit).
    std::size_t n_single = 0;
    std::size_t singles[pair_batch_size];
    // The packed pairs whose minimum is not at the end tested first, packed again with their problems (contiguous:
    // the vectoriser does not gather them): their other end (SecondEnd), then the Newton searches (NewtonLane) of
    // those whose minimum lies inside.
    std::size_t searched[pair_batch_size];  // entry into the packed pairs
    Lanes n_s_line, n_m2, n_s0, n_L0, n_l1, n_Q0, n_Q1, n_Q2, n_eps, n_c;
    Lanes n_lo, n_hi, n_first_lo, n_phi_lo, n_phi_hi, n_s, n_step, n_final, n_done, n_A, n_L;
    Lanes n_value, n_state;  // a finished search's result: its delta [-] and EndState, for its packed pair
};

constexpr std::size_t block_size = 16;     // points per pruning block
constexpr std::size_t sort_side = 32;      // the cloud is re-ordered through a grid of at most 32^3 cells ...
constexpr double sort_min_cell = 0.1;      // [m] ... no smaller than this
constexpr std::size_t grid_side = 16;      // blocks are grouped in a grid of at most 16^3 cells ...
constexpr double grid_min_cell = 0.15;     // [m] ... no smaller than this
// The cloud's passes (measuring, sorting, blocking) are split over the workspace's threads when each thread gets at
// least split_min_points points (below, handing the parts out costs more than it saves), in parts whose boundaries
// are multiples of split_align points (whole vectors and whole blocks).
constexpr std::size_t split_min_points = 16384;
constexpr std::size_t split_align = 64;

}  // namespace cobotsafe::detail
