/* The composed loop's per-period work, compiled: N control periods of two MuJoCo robots (leader,
 * follower) with their sensor model and the bilateral / motion-copying law, in one call.
 *
 * The reference is Python (control/law.py BilateralController, control/loop.py ControlLoop,
 * robots/robot.py MujocoRobot, robots/robot_model.py BrushRobot, core/replay.py ReplayPlan,
 * operator/hand.py HandImpedance); every formula below is theirs, written with the
 * same IEEE operations in the same order, so that both give the same numbers (built with
 * -ffp-contract=off: no fused multiply-add the Python path does not do). The Python wrapper
 * (control/compiled.py) validates every input, packs the Python objects' state into these
 * structs, calls mo2mo_run_periods and unpacks the state back: nothing here checks shapes.
 *
 * Each period, as nodes/robot_loop.py RobotLoop.step runs it:
 *   read both robots (sensor sample of the last step; the force sensor: paper contact + hand)
 *   -> the hand's force on the leader (impedance to a plan sample, when given) -> the law
 *   (mode: idle, bilateral, motion copy, hold; enabled = 0: zero force, the e-stop)
 *   -> write both robots (command clamped to the actuator range, substeps x mj_step, sample).
 */
#include <math.h>
#include <stdint.h>
#include <string.h>

#include <mujoco/mujoco.h>

#define GRAVITY 9.81
enum { LEADER = 0, FOLLOWER = 1 };
enum { MODE_IDLE = 0, MODE_BILATERAL = 1, MODE_MOTION_COPY = 2, MODE_HOLD = 3 };
/* columns of a period's record (compiled.py RECORD_COLUMNS says the same) */
enum {
  REC_READING = 0,       /* 2 x (position 3, velocity 3, external force 3): 0..17 */
  REC_HAND = 18,         /* the hand force given to the leader this period (3) */
  REC_COMMAND = 21,      /* 2 x the law's answer (3) */
  REC_OBSERVER = 27,     /* 2 x observer (position 3, velocity 3, external force 3) */
  REC_VIRTUAL = 45,      /* the replay's sample (p 3, v 3, f 3) in its trajectory, else NaN */
  REC_SATURATION = 54,   /* bits: 1 force, 2 workspace, 4 envelope */
  REC_HAND_PROBLEM = 55, /* 0 clean, 1 not finite, 2 beyond range */
  REC_COMMAND_PROBLEM = 56, /* 2 x: 0 clean, 1 not finite, 2 clamped */
  REC_COLUMNS = 58
};

typedef struct {
  double position[3], velocity[3], observer_velocity[3], dob_state[3], rfob_state[3];
  double disturbance[3], external_force[3];
  int32_t has_position, primed;
} Observer;

typedef struct {
  double period, kp, kd, kf, common_mode_damping[3], pseudo_derivative_pole, force_filter_pole;
  double dob_pole, observer_velocity_pole, nominal_mass[3], viscous_friction[3];
  double gravity_axis_mass, max_force, workspace_min[3], workspace_max[3];
} Config;

typedef struct {
  Observer observer[2];
  double applied[2][3];
  double sync_offset[3];
  int64_t sync_periods, sync_remaining, limit_hits;
  int32_t enabled, sat_force, sat_workspace, sat_envelope;
} Law;

typedef struct {
  double measured_position[3], measured_velocity[3], force_sample[3], measured_force[3];
  double hand[3];          /* MujocoRobot.hand: the leader's hand input for write() */
  double hand_force[3];    /* BrushRobot._hand_force: what the last step applied */
  double command_min[3], command_max[3];
  double resolution, encoder_noise, force_noise, max_hand_force, timestep;
  int64_t substeps, stamp_ns, period_ns;
  int64_t rejected_inputs, out_of_range_inputs, clamped_inputs, non_finite_states;
  int32_t has_sensors, tool_body, paper_geom, tip_geom, with_hand, pad;
} Robot;

typedef struct {
  const double *position, *velocity, *force;   /* (length, 3) C order */
  int64_t length, trajectory_start, trajectory_end, index;
  int64_t limited_periods, enveloped_periods, errors_recorded;
  double reference[3], squared_position_error[3], squared_force_error[3];
  double position_error[3], force_error[3];
  double max_force, max_speed;
  int32_t has_reference, has_error;
} Replay;

typedef struct {
  const double *plan;      /* (n, 7): plan position 3, plan velocity 3, press force */
  double stiffness[3], damping[3], max_force;
} Hand;

/* ---- the law (control/law.py) --------------------------------------------------------------- */
static double lowpass(double previous, double value, double pole, double period) {
  double a = pole * period;
  return (previous + a * value) / (1.0 + a);
}

static void observer_update(Observer *o, const Config *c, const double position[3],
                            const double applied[3]) {
  double raw[3], momentum[3];
  if (!o->has_position) {
    memcpy(o->position, position, sizeof raw);
    o->has_position = 1;
  }
  for (int i = 0; i < 3; i++) {
    raw[i] = (position[i] - o->position[i]) / c->period;
    o->position[i] = position[i];
    o->velocity[i] = lowpass(o->velocity[i], raw[i], c->pseudo_derivative_pole, c->period);
    o->observer_velocity[i] = lowpass(o->observer_velocity[i], raw[i],
                                      c->observer_velocity_pole, c->period);
    momentum[i] = c->nominal_mass[i] * o->observer_velocity[i];
  }
  if (!o->primed) {
    for (int i = 0; i < 3; i++) {
      o->dob_state[i] = applied[i] + c->dob_pole * momentum[i];
      o->rfob_state[i] = applied[i] + c->force_filter_pole * momentum[i];
    }
    o->primed = 1;
  }
  for (int i = 0; i < 3; i++) {
    o->dob_state[i] = lowpass(o->dob_state[i], applied[i] + c->dob_pole * momentum[i],
                              c->dob_pole, c->period);
    o->disturbance[i] = o->dob_state[i] - c->dob_pole * momentum[i];
    o->rfob_state[i] = lowpass(o->rfob_state[i], applied[i] + c->force_filter_pole * momentum[i],
                               c->force_filter_pole, c->period);
    double rfob = o->rfob_state[i] - c->force_filter_pole * momentum[i];
    double gravity = i == 2 ? c->gravity_axis_mass * GRAVITY : 0.0;
    double known = gravity + c->viscous_friction[i] * o->observer_velocity[i];
    o->external_force[i] = -(rfob - known);
  }
}

/* np.minimum(np.maximum(x, lo), hi), NaN propagated as numpy does */
static double clip(double x, double lo, double hi) {
  double y = (x != x || x >= lo) ? x : lo;
  return (y != y || y <= hi) ? y : hi;
}

/* BilateralController._saturate: returns bits 1 (force), 2 (workspace) */
static int saturate(const Config *c, double tau[3], const double position[3]) {
  int bits = 0, blocked[3];
  for (int i = 0; i < 3; i++) {
    blocked[i] = (position[i] < c->workspace_min[i] && tau[i] < 0)
                 || (position[i] > c->workspace_max[i] && tau[i] > 0);
    if (blocked[i]) bits |= 2;
  }
  for (int i = 0; i < 3; i++) {
    double t = blocked[i] ? 0.0 : tau[i];
    double clipped = clip(t, -c->max_force, c->max_force);
    if (clipped != t) bits |= 1;
    tau[i] = clipped;
  }
  return bits;
}

static void set_saturation(Law *law, int bits) {
  law->sat_force = (bits & 1) != 0;
  law->sat_workspace = (bits & 2) != 0;
  law->sat_envelope = (bits & 4) != 0;
}

/* _apply: tau when enabled, else zero; kept as the applied force */
static void apply(Law *law, int role, double tau[3]) {
  for (int i = 0; i < 3; i++) {
    if (!law->enabled) tau[i] = 0.0;
    law->applied[role][i] = tau[i];
  }
}

/* step_idle (idle = 1: gravity compensation) or step_released (idle = 0: zero force) */
static void step_constant(Law *law, const Config *c, int role, const double position[3],
                          int idle, double tau[3]) {
  observer_update(&law->observer[role], c, position, law->applied[role]);
  set_saturation(law, 0);
  tau[0] = 0.0;
  tau[1] = 0.0;
  tau[2] = idle ? c->gravity_axis_mass * GRAVITY : 0.0;
  apply(law, role, tau);
}

static void references(const Config *c, const double xl[3], const double vl[3], const double fl[3],
                       const double xf[3], const double vf[3], const double ff[3],
                       const double sync[3], double diff[3], double comm[3]) {
  for (int i = 0; i < 3; i++) {
    diff[i] = -c->kp * (xl[i] - xf[i] - sync[i]) - c->kd * (vl[i] - vf[i]);
    comm[i] = c->kf * (fl[i] + ff[i]) / c->nominal_mass[i]
              - c->common_mode_damping[i] * (vl[i] + vf[i]) / 2;
  }
}

static int step_bilateral(Law *law, const Config *c, const double xl[3], const double xf[3],
                          double tau_l[3], double tau_f[3]) {
  Observer *l = &law->observer[LEADER], *f = &law->observer[FOLLOWER];
  observer_update(l, c, xl, law->applied[LEADER]);
  observer_update(f, c, xf, law->applied[FOLLOWER]);
  if (law->sync_remaining < 0) {
    for (int i = 0; i < 3; i++) law->sync_offset[i] = l->position[i] - f->position[i];
    law->sync_remaining = law->sync_periods;
  }
  if (law->sync_remaining > 0) {
    law->sync_remaining -= 1;
    double ratio = (double)law->sync_remaining / (double)(law->sync_remaining + 1);
    for (int i = 0; i < 3; i++) law->sync_offset[i] *= ratio;
  } else {
    for (int i = 0; i < 3; i++) law->sync_offset[i] = 0.0;
  }
  double diff[3], comm[3];
  references(c, l->position, l->velocity, l->external_force, f->position, f->velocity,
             f->external_force, law->sync_offset, diff, comm);
  for (int i = 0; i < 3; i++) {
    tau_l[i] = c->nominal_mass[i] * (comm[i] + diff[i]) / 2 + l->disturbance[i];
    tau_f[i] = c->nominal_mass[i] * (comm[i] - diff[i]) / 2 + f->disturbance[i];
  }
  int bits = saturate(c, tau_l, l->position) | saturate(c, tau_f, f->position);
  set_saturation(law, bits);
  apply(law, LEADER, tau_l);
  apply(law, FOLLOWER, tau_f);
  return bits;
}

/* ReplayPlan.limited_sample(max_speed, period) */
static void limited_sample(Replay *r, double period, double p[3], double v[3], double f[3]) {
  int64_t i = r->index < r->length - 1 ? r->index : r->length - 1;
  double previous[3], delta[3];
  int slowed[3], any = 0;
  double step = r->max_speed * period;
  for (int a = 0; a < 3; a++) {
    p[a] = r->position[3 * i + a];
    v[a] = r->velocity[3 * i + a];
    f[a] = r->force[3 * i + a];
    previous[a] = r->has_reference ? r->reference[a] : p[a];
    delta[a] = p[a] - previous[a];
    slowed[a] = fabs(delta[a]) > step * (1 + 1e-9);
    any |= slowed[a] || fabs(v[a]) > r->max_speed * (1 + 1e-9);
  }
  if (any) {
    r->limited_periods += 1;
    for (int a = 0; a < 3; a++) {
      if (slowed[a]) {
        p[a] = previous[a] + clip(delta[a], -step, step);
        double sign = delta[a] > 0 ? 1.0 : delta[a] < 0 ? -1.0 : delta[a];
        v[a] = sign * r->max_speed;
      } else {
        v[a] = clip(v[a], -r->max_speed, r->max_speed);
      }
    }
  }
  memcpy(r->reference, p, 3 * sizeof(double));
  r->has_reference = 1;
}

/* step_motion_copy with the replay envelope; returns the saturation bits */
static int step_motion_copy(Law *law, const Config *c, Replay *r, const double xf[3],
                            const double p[3], const double v[3], const double fv[3],
                            double tau[3]) {
  Observer *f = &law->observer[FOLLOWER];
  observer_update(f, c, xf, law->applied[FOLLOWER]);
  static const double zero[3] = {0.0, 0.0, 0.0};
  double diff[3], comm[3], net[3], limited[3];
  references(c, p, v, fv, f->position, f->velocity, f->external_force, zero, diff, comm);
  double gravity[3] = {0.0, 0.0, c->gravity_axis_mass * GRAVITY};
  int equal = 1;
  for (int i = 0; i < 3; i++) {
    tau[i] = c->nominal_mass[i] * (comm[i] - diff[i]) / 2 + f->disturbance[i];
    net[i] = tau[i] - gravity[i];
    limited[i] = clip(net[i], -r->max_force, r->max_force);
    double velocity = f->observer_velocity[i];
    if (fabs(velocity) > r->max_speed && limited[i] * velocity > 0) limited[i] = 0.0;
    equal &= limited[i] == net[i];
  }
  int bits = 0;
  if (!equal) {
    for (int i = 0; i < 3; i++) tau[i] = gravity[i] + limited[i];
    bits = 4;
  }
  bits |= saturate(c, tau, f->position);
  set_saturation(law, bits);
  apply(law, FOLLOWER, tau);
  return bits;
}

/* ---- the robots (robots/robot.py, robots/robot_model.py) ---------------------------------------- */
static void contact_force(const mjModel *m, const mjData *d, const Robot *rb, double total[3]) {
  mjtNum wrench[6];
  total[0] = total[1] = total[2] = 0.0;
  for (int i = 0; i < d->ncon; i++) {
    const mjContact *con = d->contact + i;
    int g1 = con->geom1, g2 = con->geom2;
    if (!((g1 == rb->paper_geom && g2 == rb->tip_geom) || (g1 == rb->tip_geom && g2 == rb->paper_geom)))
      continue;
    mj_contactForce(m, d, i, wrench);
    for (int k = 0; k < 3; k++) {
      double force = con->frame[k] * wrench[0] + con->frame[3 + k] * wrench[1]
                     + con->frame[6 + k] * wrench[2];
      total[k] += g2 == rb->tip_geom ? force : -force;
    }
  }
}

/* RobotReading of the current period: position, velocity, external force; 0: not finite */
static int robot_read(const mjModel *m, const mjData *d, Robot *rb, double out[9]) {
  double f[3];
  contact_force(m, d, rb, f);
  for (int i = 0; i < 3; i++) f[i] += rb->hand_force[i];
  if (rb->has_sensors) {
    for (int i = 0; i < 3; i++) {
      rb->measured_force[i] = f[i] + rb->force_sample[i];
      out[i] = rb->measured_position[i];
      out[3 + i] = rb->measured_velocity[i];
      out[6 + i] = rb->measured_force[i];
    }
  } else {
    for (int i = 0; i < 3; i++) {
      out[i] = d->qpos[i];
      out[3 + i] = d->qvel[i];
      out[6 + i] = f[i];
    }
  }
  /* RobotReading.finite: one sum of the three sums, as Python adds them */
  double sums[3];
  for (int j = 0; j < 3; j++) sums[j] = ((0.0 + out[3 * j]) + out[3 * j + 1]) + out[3 * j + 2];
  if (!isfinite((sums[0] + sums[1]) + sums[2])) {
    rb->non_finite_states += 1;
    return 0;
  }
  return 1;
}

/* BrushRobot._sample(elapsed) with the period's 6 standard normals */
static void sample(const mjData *d, Robot *rb, const double n[6], double elapsed) {
  double p[3];
  double en = rb->encoder_noise, res = rb->resolution;
  for (int i = 0; i < 3; i++) {
    double q = d->qpos[i];
    p[i] = res > 0.0 ? rint((q + en * n[i]) / res) * res : q + en * n[i];
  }
  for (int i = 0; i < 3; i++) {
    rb->measured_velocity[i] = elapsed > 0.0 ? (p[i] - rb->measured_position[i]) / elapsed : 0.0;
    rb->measured_position[i] = p[i];
    rb->force_sample[i] = rb->force_noise * n[3 + i];
  }
}

/* MujocoRobot.write: sanitized command, one period of physics, a sensor sample; the problem */
static int robot_write(const mjModel *m, mjData *d, Robot *rb, int role, const double command[3],
                       const double normals[6]) {
  double force[3];
  int problem = 0;
  if (!(isfinite(command[0]) && isfinite(command[1]) && isfinite(command[2]))) {
    force[0] = force[1] = force[2] = 0.0;
    problem = 1;
    rb->rejected_inputs += 1;
  } else {
    int inside = 1;
    for (int i = 0; i < 3; i++)
      inside &= rb->command_min[i] <= command[i] && command[i] <= rb->command_max[i];
    for (int i = 0; i < 3; i++) {
      /* Python's min(max(x, lo), hi) on finite floats */
      double x = command[i];
      double y = rb->command_min[i] > x ? rb->command_min[i] : x;
      force[i] = inside ? x : (rb->command_max[i] < y ? rb->command_max[i] : y);
    }
    if (!inside) {
      problem = 2;
      rb->clamped_inputs += 1;
    }
  }
  for (int i = 0; i < m->nu && i < 3; i++) d->ctrl[i] = force[i];
  for (int i = 0; i < 3; i++) {
    rb->hand_force[i] = role == LEADER ? rb->hand[i] : 0.0;
    d->xfrc_applied[6 * rb->tool_body + i] = rb->hand_force[i];
  }
  for (int64_t s = 0; s < rb->substeps; s++) mj_step(m, d);
  if (rb->has_sensors && rb->substeps >= 1) sample(d, rb, normals, (double)rb->substeps * rb->timestep);
  rb->stamp_ns += rb->period_ns;
  return problem;
}

/* HandImpedance.force, then MujocoRobot.sensed_hand: the hand on the leader; the problem */
static int hand_force(const Hand *h, const double plan[7], Robot *rb, const double x[3],
                      const double v[3], double out[3]) {
  double f[3];
  for (int i = 0; i < 3; i++)
    f[i] = h->stiffness[i] * (plan[i] - x[i]) + h->damping[i] * (plan[3 + i] - v[i]);
  f[2] -= plan[6];
  double norm = sqrt(f[0] * f[0] + f[1] * f[1] + f[2] * f[2]);
  if (norm > h->max_force) {
    double scale = h->max_force / norm;
    for (int i = 0; i < 3; i++) f[i] *= scale;
  }
  memcpy(out, f, sizeof f);
  if (!(isfinite(f[0]) && isfinite(f[1]) && isfinite(f[2]))) {
    rb->rejected_inputs += 1;
    rb->hand[0] = rb->hand[1] = rb->hand[2] = 0.0;
    return 1;
  }
  double limit = rb->max_hand_force;
  if (fabs(f[0]) > limit || fabs(f[1]) > limit || fabs(f[2]) > limit) {
    rb->out_of_range_inputs += 1;
    rb->hand[0] = rb->hand[1] = rb->hand[2] = 0.0;
    return 2;
  }
  memcpy(rb->hand, f, sizeof f);
  return 0;
}

/* ---- N periods ---------------------------------------------------------------------------- */
/* Runs n periods (fewer when a robot's reading is not finite: that period is not run) and
 * returns how many ran. normals: (n, 6) per robot; record: (n, REC_COLUMNS) or NULL; replay
 * NULL unless mode is MODE_MOTION_COPY; hand NULL: the leader keeps robots[LEADER].hand. */
int64_t mo2mo_run_periods(const mjModel *model_l, mjData *data_l, const mjModel *model_f,
                          mjData *data_f, Robot *robots, Law *law, const Config *c, int32_t mode,
                          Replay *replay, const Hand *hand, const double *normals_l,
                          const double *normals_f, int64_t n, int64_t *stamps, double *record) {
  const mjModel *models[2] = {model_l, model_f};
  mjData *datas[2] = {data_l, data_f};
  const double *normals[2] = {normals_l, normals_f};
  double scratch[REC_COLUMNS];
  for (int64_t k = 0; k < n; k++) {
    double *rec = record ? record + k * REC_COLUMNS : scratch;
    double tau[2][3];
    if (!robot_read(models[LEADER], datas[LEADER], &robots[LEADER], rec + REC_READING))
      return k;
    if (!robot_read(models[FOLLOWER], datas[FOLLOWER], &robots[FOLLOWER], rec + REC_READING + 9))
      return k;
    const double *x_l = rec + REC_READING, *x_f = rec + REC_READING + 9;
    stamps[k] = robots[LEADER].stamp_ns;
    rec[REC_HAND_PROBLEM] = 0.0;
    if (hand) {
      rec[REC_HAND_PROBLEM] = hand_force(hand, hand->plan + 7 * k, &robots[LEADER], x_l,
                                         rec + REC_READING + 3, rec + REC_HAND);
    } else {
      memcpy(rec + REC_HAND, robots[LEADER].hand, 3 * sizeof(double));
    }
    for (int i = 0; i < 9; i++) rec[REC_VIRTUAL + i] = NAN;
    int bits = 0;
    if (mode == MODE_BILATERAL) {
      bits = step_bilateral(law, c, x_l, x_f, tau[LEADER], tau[FOLLOWER]);
      if (bits) law->limit_hits += 1;
    } else if (mode == MODE_HOLD) {
      step_constant(law, c, LEADER, x_l, 0, tau[LEADER]);
      step_constant(law, c, FOLLOWER, x_f, 0, tau[FOLLOWER]);
    } else {
      step_constant(law, c, LEADER, x_l, 1, tau[LEADER]);
      if (mode == MODE_MOTION_COPY && replay && replay->index < replay->length) {
        double p[3], v[3], f[3];
        int64_t i = replay->index < replay->length - 1 ? replay->index : replay->length - 1;
        int in_trajectory = replay->trajectory_start <= replay->index
                            && replay->index < replay->trajectory_end;
        if (in_trajectory)
          for (int a = 0; a < 3; a++) {
            rec[REC_VIRTUAL + a] = replay->position[3 * i + a];
            rec[REC_VIRTUAL + 3 + a] = replay->velocity[3 * i + a];
            rec[REC_VIRTUAL + 6 + a] = replay->force[3 * i + a];
          }
        limited_sample(replay, c->period, p, v, f);
        bits = step_motion_copy(law, c, replay, x_f, p, v, f, tau[FOLLOWER]);
        replay->enveloped_periods += (bits & 4) != 0;
        if (in_trajectory) {   /* record_error: against the plan's sample, not the limited one */
          const Observer *o = &law->observer[FOLLOWER];
          for (int a = 0; a < 3; a++) {
            double ep = o->position[a] - replay->position[3 * i + a];
            double ef = o->external_force[a] + replay->force[3 * i + a];
            replay->position_error[a] = ep;
            replay->force_error[a] = ef;
            replay->squared_position_error[a] += ep * ep;
            replay->squared_force_error[a] += ef * ef;
          }
          replay->has_error = 1;
          replay->errors_recorded += 1;
        }
        replay->index += 1;
        if (bits) law->limit_hits += 1;
      } else {
        step_constant(law, c, FOLLOWER, x_f, 1, tau[FOLLOWER]);
      }
    }
    rec[REC_SATURATION] = bits;
    for (int r = 0; r < 2; r++) {
      const Observer *o = &law->observer[r];
      for (int i = 0; i < 3; i++) {
        rec[REC_COMMAND + 3 * r + i] = tau[r][i];
        rec[REC_OBSERVER + 9 * r + i] = o->position[i];
        rec[REC_OBSERVER + 9 * r + 3 + i] = o->velocity[i];
        rec[REC_OBSERVER + 9 * r + 6 + i] = o->external_force[i];
      }
    }
    for (int r = 0; r < 2; r++)
      rec[REC_COMMAND_PROBLEM + r] = robot_write(models[r], datas[r], &robots[r], r, tau[r],
                                                 normals[r] + 6 * k);
  }
  return n;
}

/* the struct sizes, for the wrapper to check its ctypes mirror against */
int64_t mo2mo_struct_sizes(int64_t *out) {
  out[0] = sizeof(Observer); out[1] = sizeof(Config); out[2] = sizeof(Law);
  out[3] = sizeof(Robot); out[4] = sizeof(Replay); out[5] = sizeof(Hand);
  return REC_COLUMNS;
}

/* d->time and m->nq through the pointers the bindings give: the wrapper's check that
 * MjModel._address / MjData._address are what they are taken for */
double mo2mo_probe(const mjModel *m, const mjData *d, int64_t *nq) {
  *nq = m->nq;
  return d->time;
}
