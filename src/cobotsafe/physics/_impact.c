/* The impact audit's step loop (docs/validation.md): MuJoCo's own mj_step1/mj_step2 with a unilateral
 * contact spring between one human point and the robot's capsules, evaluated in C every step.
 *
 * Compiled on first use by cobotsafe/physics/impact.py (gcc/cc against the headers and the libmujoco
 * of the installed `mujoco` wheel) and called through ctypes with the addresses of the Python
 * bindings' mjModel and mjData; impact.py also has a pure-Python loop with the same semantics, used
 * when no C compiler is found and, in the tests, to check this one.
 *
 * Contact law (per capsule i, axis [a_i, b_i] on body i, radius rho_i; human point p):
 *   r_i = closest axis point to p, D_i = |p - r_i|, n_i = (p - r_i)/D_i, pen_i = rho_i - D_i,
 *   F_i = k * max(0, pen_i)   [N], on the human +F_i n_i at p, on the robot -F_i n_i at r_i.
 * The force is computed from the state at the start of each step (after mj_step1) and written to
 * qfrc_applied, so MuJoCo's semi-implicit Euler integrates it like a passive force.
 *
 * Robot behaviour: for t < t_drive the robot's joints follow a prescribed motion (an ideal velocity
 * source: qdot = qd0 until t_react, then, if t_brake >= 0, a linear ramp to rest over t_brake, then
 * rest); from t_drive on they are torque-free (only the contact force acts). t_drive = t_react when
 * t_brake < 0 (torque-free after the reaction time), +inf otherwise. Coasting is t_react = 0,
 * t_brake < 0.
 */
#include <math.h>
#include <string.h>
#include <mujoco/mujoco.h>

typedef struct {
  int nseg;
  const int* seg_body;       /* (nseg) MuJoCo body id of each capsule */
  const double* seg_a;       /* (nseg, 3) endpoint a in that body's frame [m] */
  const double* seg_b;       /* (nseg, 3) endpoint b in that body's frame [m] */
  const double* seg_radius;  /* (nseg) [m] */
  double k;                  /* [N/m] contact spring; 0 = no contact force (kinematics only) */
  int human_body;            /* body id of the human point (its frame origin is the point) */
  int human_free;            /* 1: the human's slide joints integrate (transient); 0: clamped */
  int nr;                    /* robot dofs */
  const int* robot_qpos;     /* (nr) qpos addresses */
  const int* robot_dof;      /* (nr) qvel addresses */
  const double* q0;          /* (nr) robot joint positions at contact onset */
  const double* qd0;         /* (nr) robot joint velocities at contact onset */
  double t_react;            /* [s] the drive keeps qd0 until then */
  double t_brake;            /* [s] then ramps qdot to 0 over t_brake; < 0: torque-free from t_react on */
  double t_max;              /* [s] stop there (status 2) */
  double t_nocontact;        /* [s] stop if no contact force by then (status 3) */
  int record_every;          /* store a sample every that many steps (0: none) */
  int max_samples;
  double* samples;           /* (max_samples, 5): t, |F| [N], max pen [m], human speed along n0 [m/s], robot KE [J] */
  const double* n0;          /* (3) the contact normal at onset (for the recorded human speed) */
  int union_surface;         /* 1: the robot's surface is the union of its capsules: only the deepest one presses
                                the point (one spring); 0: every penetrated capsule is a spring of its own (sum) */
} cs_impact_params;

typedef struct {
  double peak_force;   /* [N] max over time of |sum_i F_i n_i| (parabolic refinement over 3 samples) */
  double peak_time;    /* [s] */
  double peak_pen;     /* [m] max penetration at the peak sample */
  double peak_energy;  /* [J] sum_i k pen_i^2 / 2 at the peak sample */
  double onset_time;   /* [s] first step with a force */
  double end_time;     /* [s] first step without force after the onset (or the stop time) */
  double impulse;      /* [N s] integral of |F| */
  double final_force;  /* [N] force at the last step */
  double peak_s;       /* [-] axis parameter of the largest pair force at the peak */
  double peak_n[3];    /* contact normal (robot -> human) of that pair at the peak */
  int peak_segment;    /* its capsule index */
  int status;          /* 0 separated, 1 at rest and clamped (force constant from then on), 2 t_max, 3 no contact */
  int steps;
  int nsamples;
} cs_impact_result;

static void prescribed(const cs_impact_params* P, double t, double* q, double* qd) {
  /* the ideal drive: q(t), qdot(t) for the robot's joints */
  const int nr = P->nr;
  double tr = P->t_react, tb = P->t_brake;
  if (t <= tr || tb < 0.0) {  /* at constant velocity (also the step that hands over to torque-free motion) */
    for (int j = 0; j < nr; j++) { q[j] = P->q0[j] + P->qd0[j] * t; qd[j] = P->qd0[j]; }
    return;
  }
  double tau = t - tr;
  double g, f;  /* position gain along qd0 after t_react, velocity fraction */
  if (tau >= tb) { g = 0.5 * tb; f = 0.0; }
  else { g = tau - 0.5 * tau * tau / tb; f = 1.0 - tau / tb; }
  for (int j = 0; j < nr; j++) { q[j] = P->q0[j] + P->qd0[j] * (tr + g); qd[j] = P->qd0[j] * f; }
}

/* capsule i at the current kinematics against the point p: the closest axis point rpt, w = p - rpt and the axis
   parameter s; returns |w| */
static double capsule_closest(const mjData* d, const cs_impact_params* P, int i, const double* p, double rpt[3],
                              double w[3], double* s_out) {
  int b = P->seg_body[i];
  const double* xp = d->xpos + 3 * b;
  const double* R = d->xmat + 9 * b;
  double a[3], e[3], ba[3];
  for (int r = 0; r < 3; r++) {
    a[r] = xp[r] + R[3 * r] * P->seg_a[3 * i] + R[3 * r + 1] * P->seg_a[3 * i + 1] + R[3 * r + 2] * P->seg_a[3 * i + 2];
    e[r] = xp[r] + R[3 * r] * P->seg_b[3 * i] + R[3 * r + 1] * P->seg_b[3 * i + 1] + R[3 * r + 2] * P->seg_b[3 * i + 2];
    ba[r] = e[r] - a[r];
  }
  double L2 = ba[0] * ba[0] + ba[1] * ba[1] + ba[2] * ba[2];
  double s = 0.0;
  if (L2 > 0.0) {
    s = ((p[0] - a[0]) * ba[0] + (p[1] - a[1]) * ba[1] + (p[2] - a[2]) * ba[2]) / L2;
    s = s < 0.0 ? 0.0 : (s > 1.0 ? 1.0 : s);
  }
  for (int r = 0; r < 3; r++) { rpt[r] = a[r] + s * ba[r]; w[r] = p[r] - rpt[r]; }
  *s_out = s;
  return sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2]);
}

#define CS_MAX_CAPSULES 256

/* contact forces at the current kinematics; returns |sum F| and fills the diagnostics */
static double contact(const mjModel* m, mjData* d, const cs_impact_params* P, int apply, double* maxpen,
                      double* energy, int* seg_max, double* s_max, double n_max[3]) {
  const double* p = d->xpos + 3 * P->human_body;
  double Ftot[3] = {0.0, 0.0, 0.0};
  double fbest = 0.0;
  *maxpen = -INFINITY;
  *energy = 0.0;
  /* every capsule's geometry once; under the union surface only the deepest penetrated capsule presses */
  double rpt[CS_MAX_CAPSULES][3], w[CS_MAX_CAPSULES][3], s[CS_MAX_CAPSULES], D[CS_MAX_CAPSULES];
  int deepest = -1;
  double deepest_pen = 0.0;
  for (int i = 0; i < P->nseg; i++) {
    D[i] = capsule_closest(d, P, i, p, rpt[i], w[i], &s[i]);
    double pen = P->seg_radius[i] - D[i];
    if (pen > *maxpen) *maxpen = pen;
    if (pen > deepest_pen) { deepest_pen = pen; deepest = i; }
  }
  for (int i = 0; i < P->nseg; i++) {
    double pen = P->seg_radius[i] - D[i];
    if (pen <= 0.0 || D[i] <= 0.0 || P->k <= 0.0) continue;
    if (P->union_surface && i != deepest) continue;
    double F = P->k * pen;
    double n[3] = {w[i][0] / D[i], w[i][1] / D[i], w[i][2] / D[i]};
    *energy += 0.5 * P->k * pen * pen;
    for (int r = 0; r < 3; r++) Ftot[r] += F * n[r];
    if (F > fbest) {
      fbest = F; *seg_max = i; *s_max = s[i];
      n_max[0] = n[0]; n_max[1] = n[1]; n_max[2] = n[2];
    }
    if (apply) {
      double fr[3] = {-F * n[0], -F * n[1], -F * n[2]};
      mj_applyFT(m, d, fr, NULL, rpt[i], P->seg_body[i], d->qfrc_applied);
    }
  }
  if (apply && P->human_free && (Ftot[0] != 0.0 || Ftot[1] != 0.0 || Ftot[2] != 0.0))
    mj_applyFT(m, d, Ftot, NULL, p, P->human_body, d->qfrc_applied);
  return sqrt(Ftot[0] * Ftot[0] + Ftot[1] * Ftot[1] + Ftot[2] * Ftot[2]);
}

static double robot_ke(const mjModel* m, mjData* d, const cs_impact_params* P) {
  /* 1/2 qdot^T B qdot over the robot's dofs (the human's are a separate tree) */
  double tmp[512], x[512], ke = 0.0;
  int nv = m->nv;
  if (nv > 512) return NAN;
  for (int i = 0; i < nv; i++) x[i] = 0.0;
  for (int j = 0; j < P->nr; j++) x[P->robot_dof[j]] = d->qvel[P->robot_dof[j]];
  mj_mulM(m, d, tmp, x);
  for (int i = 0; i < nv; i++) ke += 0.5 * x[i] * tmp[i];
  return ke;
}

int cs_impact_run(const mjModel* m, mjData* d, const cs_impact_params* P, cs_impact_result* out,
                  double* q_peak) {
  const int nr = P->nr;
  if (nr > 256 || m->nv > 512 || P->nseg > CS_MAX_CAPSULES) return -1;
  double q[256], qd[256];
  const double dt = m->opt.timestep;
  const double t_drive = (P->t_brake < 0.0) ? P->t_react : INFINITY;
  const double t_rest = (P->t_brake < 0.0) ? INFINITY : P->t_react + P->t_brake;
  memset(out, 0, sizeof(*out));
  out->onset_time = NAN; out->end_time = NAN; out->peak_segment = -1; out->status = 2;
  double F_prev = 0.0, f_before = 0.0, raw_peak = 0.0;
  int started = 0;
  long peak_step = -1;
  d->time = 0.0;
  for (int j = 0; j < nr; j++) { d->qpos[P->robot_qpos[j]] = P->q0[j]; d->qvel[P->robot_dof[j]] = P->qd0[j]; }
  for (long step = 0;; step++) {
    double t = d->time;
    mj_step1(m, d);
    mju_zero(d->qfrc_applied, m->nv);
    double pen, energy, s_i = 0.0, n_i[3] = {0, 0, 0};
    int seg_i = -1;
    double F = contact(m, d, P, 1, &pen, &energy, &seg_i, &s_i, n_i);
    if (P->record_every > 0 && step % P->record_every == 0 && out->nsamples < P->max_samples) {
      double* row = P->samples + 5 * out->nsamples++;
      double vel[6];
      mj_objectVelocity(m, d, mjOBJ_XBODY, P->human_body, vel, 0);
      row[0] = t; row[1] = F; row[2] = pen;
      row[3] = vel[3] * P->n0[0] + vel[4] * P->n0[1] + vel[5] * P->n0[2];
      row[4] = robot_ke(m, d, P);
    }
    if (F > 0.0) {
      if (!started) { started = 1; out->onset_time = t; }
      out->impulse += F * dt;
    }
    if (F > raw_peak) {
      raw_peak = F; f_before = F_prev; peak_step = step;
      out->peak_force = F; out->peak_time = t; out->peak_pen = pen; out->peak_energy = energy;
      out->peak_segment = seg_i; out->peak_s = s_i;
      out->peak_n[0] = n_i[0]; out->peak_n[1] = n_i[1]; out->peak_n[2] = n_i[2];
      if (q_peak) for (int j = 0; j < nr; j++) q_peak[j] = d->qpos[P->robot_qpos[j]];
    } else if (step == peak_step + 1 && peak_step >= 1) {
      /* the vertex of the parabola through the samples before, at and after the peak */
      double den = f_before - 2.0 * raw_peak + F;
      if (den < 0.0) {
        double x = 0.5 * (f_before - F) / den;
        if (x > -1.0 && x < 1.0) {
          out->peak_force = raw_peak - 0.25 * (f_before - F) * x;
          out->peak_time += x * dt;
        }
      }
    }
    F_prev = F;
    out->final_force = F;
    if (started && F == 0.0) { out->status = 0; out->end_time = t; break; }
    if (!started && t >= P->t_nocontact) { out->status = 3; out->end_time = t; break; }
    if (!P->human_free && t >= t_rest) { out->status = 1; out->end_time = t; break; }
    if (t >= P->t_max) { out->status = 2; out->end_time = t; break; }
    mj_step2(m, d);
    out->steps++;
    if (t < t_drive) {  /* the ideal drive sets the robot's state (also on the step that crosses t_drive) */
      prescribed(P, d->time, q, qd);
      for (int j = 0; j < nr; j++) { d->qpos[P->robot_qpos[j]] = q[j]; d->qvel[P->robot_dof[j]] = qd[j]; }
    }
  }
  return 0;
}
