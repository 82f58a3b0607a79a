// Per-call precomputed data the kernel keeps in its workspace. Not part of the stable API.
#pragma once

#include <cstddef>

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
    double vmax;        // [m/s]  max(|va|, |vb|) = max over the segment of |v_s| (norm of an affine map)
    double maa_s[6];    // [1/kg] maa, packed symmetric part
    double mbb_s[6];    // [1/kg] mbb, packed symmetric part
    double mab[9];      // [1/kg] mab, row-major
    double nu;          // [m/kg] |M6 z|, z = [r_ba; -r_ba]: mass-block rigidity residual (0 when rigid)
    double eps;         // [m/sqrt(kg)] sqrt(sqrt(2)|r_ba| nu) >= sqrt(z^T M6 z): bound on |sqrt(Q~) - sqrt(Q)|
    double mu;          // [1/kg] certified lower bound of lambda_min(M(s)) over s in [0,1]
    double sqrt_mu;     // [1/sqrt(kg)]
    bool mu_refined;    // mu already refined to 1e-10 relative (done on the first pure-PFL pair)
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
};

// Best pair found so far for one segment.
struct SegmentBest {
    double delta;     // [-]
    int point;        // [-]
    double s;         // [-]
    bool full_speed;  // the rule bounds |v_s| (pure PFL) rather than the approach speed
};

constexpr std::size_t block_size = 16;    // points per pruning block
constexpr std::size_t grid_side = 16;      // blocks are grouped in a grid of at most 16^3 cells ...
constexpr double grid_min_cell = 0.15;     // [m] ... no smaller than this

}  // namespace cobotsafe::detail
