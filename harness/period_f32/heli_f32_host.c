/* Host side of the single-precision period: see heli_f32_host.h. */
#include "heli_f32_host.h"

#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "heli_api.h"
#include "heli_estimator.h"
#include "heli_io.h"
#include "heli_law.h"
#include "heli_plant_model.h"
#include "heli_rig.h"
#include "heli_rig_step.h"

static void to_f(float *dst, const double *src, int n) {
  int i;
  for (i = 0; i < n; ++i) dst[i] = (float)src[i];
}

static void to_d(double *dst, const float *src, int n) {
  int i;
  for (i = 0; i < n; ++i) dst[i] = (double)src[i];
}

/* SAFETY: the float period and heli_f32_sim's rig runs write the volts of the period they computed them in; a
 * scenario that says the rig writes them one period later is refused, not run without its delay (the gain check
 * of that scenario is of the delayed loop, heli_limit.h). Returns -1 (msg set) for a delayed scenario, else 0. */
static int refuse_delay(const heli_scenario *sc, char *msg, size_t len) {
  if (sc->rig.delay_samples == 0) return 0;
  snprintf(msg, len, "rig.delay_samples = %d: the float32 period and heli_f32_sim's rig runs have no computation "
           "delay (only 0)", sc->rig.delay_samples);
  return -1;
}

int heli_f32_config_from_scenario(const heli_scenario *sc, heli_period_f32_config *c, char *msg, size_t len) {
  memset(c, 0, sizeof *c);
  if (refuse_delay(sc, msg, len) != 0) return -1;
  to_f(c->refp, sc->refp, HELI_NREFP);
  to_f(c->pc, sc->pc, HELI_NPC);
  to_f(c->pp, sc->pp, HELI_NPP);
  to_f(c->est0, sc->x0 + HELI_NZ, HELI_NEST);
  c->period = (float)(1.0 / sc->rig.sample_rate_hz);
  c->counts_per_rev[HELI_AXIS_PITCH_F32] = (float)sc->rig.enc_counts_p;
  c->counts_per_rev[HELI_AXIS_YAW_F32] = (float)sc->rig.enc_counts_y;
  c->sign[HELI_AXIS_PITCH_F32] = (float)sc->rig.enc_sign_p;
  c->sign[HELI_AXIS_YAW_F32] = (float)sc->rig.enc_sign_y;
  c->theta_rest = (float)sc->rig.theta_rest;
  c->vel_wc = (float)sc->rig.vel_wc;
  c->vel_zeta = (float)sc->rig.vel_zeta;
  c->theta_limit = (float)sc->rig.theta_limit;
  c->psi_limit = (float)sc->rig.psi_limit;
  c->rate_limit = (float)sc->rig.rate_limit;
  if (sc->rig.estimator == HELI_ESTIMATOR_KALMAN) {
    /* the gain and the allowance's model in double, computed by the double rig's own start-up
     * (heli_rig_sensor_init -> heli_kf_init, heli_estimator.h), rounded to float */
    static heli_rig_sensor sens;
    const heli_kf *kf = &sens.kf;
    if (heli_rig_sensor_init(&sens, sc, 1.0 / sc->rig.sample_rate_hz, msg, len) != 0) return -1;
    c->kalman = 1;
    to_f(c->kf_gain, kf->l, HELI_NKL);
    c->kf_substeps = (int32_t)kf->substeps;
    c->kf_innov_limit_counts = (float)sc->est.innov_limit_counts;
    c->kf_innov_periods = (int32_t)kf->innov_periods;
    c->kf_innov_model_error = (float)kf->innov_model_error;
    to_f(c->kf_ad, kf->ad, HELI_NXH * HELI_NXH);
    to_f(c->kf_bacc, kf->bacc, 4);
  } else if (sc->rig.estimator != HELI_ESTIMATOR_FILTER) {
    snprintf(msg, len, "rig.estimator: the float32 period has the velocity filter and the Kalman estimator");
    return -1;
  }
  return 0;
}

/* ---- the law at one instant, in either precision ------------------------------ */

typedef struct {
  int precision;
  heli_reference_in ref_in;
  heli_reference_out ref;
  heli_ctrl_step_in in;
  heli_ctrl_step_out out;
  heli_reference_f32_in ref_in32;
  heli_reference_f32_out ref32;
  heli_ctrl_step_f32_in in32;
  heli_ctrl_step_f32_out out32;
} law_any;

static void law_any_init(law_any *l, const heli_scenario *sc, int precision) {
  memset(l, 0, sizeof *l);
  l->precision = precision;
  memcpy(l->ref_in.refp, sc->refp, sizeof l->ref_in.refp);
  memcpy(l->in.pc, sc->pc, sizeof l->in.pc);
  memcpy(l->in.pp, sc->pp, sizeof l->in.pp);
  to_f(l->ref_in32.refp, sc->refp, HELI_NREFP);
  to_f(l->in32.pc, sc->pc, HELI_NPC);
  to_f(l->in32.pp, sc->pp, HELI_NPP);
}

/* the law at (t, x = [z, est]): l->out (double, widened from float for precision 32). Returns 0 or -1. */
static int law_any_eval(law_any *l, double t, const double x[HELI_NX]) {
  if (l->precision == 64) {
    l->ref_in.t = t;
    if (heli_reference_eval(&l->ref_in, &l->ref) != 0) return -1;
    l->in.t = t;
    memcpy(l->in.z, x, sizeof l->in.z);
    memcpy(l->in.est, x + HELI_NZ, sizeof l->in.est);
    memcpy(l->in.r, l->ref.r, sizeof l->in.r);
    if (heli_ctrl_step_eval(&l->in, &l->out) != 0) return -1;
    return heli_ctrl_step_out_nonfinite(&l->out) >= 0 ? -1 : 0;
  }
  l->ref_in32.t = (float)t;
  if (heli_reference_f32_eval(&l->ref_in32, &l->ref32) != 0) return -1;
  l->in32.t = (float)t;
  to_f(l->in32.z, x, HELI_NZ);
  to_f(l->in32.est, x + HELI_NZ, HELI_NEST);
  memcpy(l->in32.r, l->ref32.r, sizeof l->in32.r);
  if (heli_ctrl_step_f32_eval(&l->in32, &l->out32) != 0 || heli_ctrl_step_f32_out_nonfinite(&l->out32) >= 0)
    return -1;
  to_d(l->out.v_cmd, l->out32.v_cmd, HELI_NV);
  to_d(l->out.v, l->out32.v, HELI_NV);
  to_d(l->out.est_dot, l->out32.est_dot, HELI_NEST);
  return 0;
}

/* pp: the simulated plant's parameters (the scenario's pp_true; the law keeps its own pp) */
static int closed_loop_rhs(law_any *l, const double pp[HELI_NPP], double t, const double x[HELI_NX],
                           double f[HELI_NX]) {
  heli_plant_rhs_in pin;
  heli_plant_rhs_out pout;
  if (law_any_eval(l, t, x) != 0) return -1;
  memcpy(pin.z, x, sizeof pin.z);
  memcpy(pin.v, l->out.v_cmd, sizeof pin.v); /* as models/closedloop.py rhs: the plant clips v_cmd itself */
  memcpy(pin.pp, pp, sizeof pin.pp);
  if (heli_plant_rhs_eval(&pin, &pout) != 0) return -1;
  memcpy(f, pout.z_dot, sizeof pout.z_dot);
  memcpy(f + HELI_NZ, l->out.est_dot, sizeof l->out.est_dot);
  return 0;
}

static int put_row(heli_f32_emit emit, void *ctx, double t, const double z[HELI_NZ], const double est[HELI_NEST],
                   const double v[HELI_NV]) {
  double r[HELI_F32_NCOL];
  r[0] = t;
  memcpy(r + 1, z, HELI_NZ * sizeof(double));
  memcpy(r + 1 + HELI_NZ, est, HELI_NEST * sizeof(double));
  memcpy(r + 1 + HELI_NZ + HELI_NEST, v, HELI_NV * sizeof(double));
  return emit(ctx, r);
}

static int args_ok(const char *scenario, int precision, long decimate, heli_f32_emit emit, char *msg, size_t len) {
  if (!scenario || !emit) {
    snprintf(msg, len, "scenario, emit: NULL argument");
    return 0;
  }
  if (precision != 32 && precision != 64) {
    snprintf(msg, len, "precision: must be 32 or 64, got %d", precision);
    return 0;
  }
  if (decimate < 1) {
    snprintf(msg, len, "decimate: must be >= 1, got %ld", decimate);
    return 0;
  }
  return 1;
}

int heli_f32_run_continuous(const char *scenario, int precision, double t_end, long decimate, heli_f32_emit emit,
                            void *ctx, char *msg, size_t len) {
  static heli_scenario sc;
  static law_any law;
  double x[HELI_NX], k1[HELI_NX], k2[HELI_NX], k3[HELI_NX], k4[HELI_NX], xs[HELI_NX], dt;
  long k, n;
  int i;
  if (!args_ok(scenario, precision, decimate, emit, msg, len)) return -1;
  if (heli_scenario_load(scenario, &sc, msg, len) != 0) return -1;
  if (t_end <= 0.0) t_end = sc.t_end;
  dt = sc.dt;
  n = lround(t_end / dt);
  law_any_init(&law, &sc, precision);
  memcpy(x, sc.x0, sizeof x);
  for (k = 0;; ++k) {
    double t = (double)k * dt; /* t_k = k dt, not accumulated */
    if (closed_loop_rhs(&law, sc.pp_true, t, x, k1) != 0) break; /* the first stage: the law at (t_k, X_k) */
    if ((k % decimate == 0 || k == n) && put_row(emit, ctx, t, x, x + HELI_NZ, law.out.v) != 0) {
      snprintf(msg, len, "writing the row at t = %.17g s failed", t);
      return -1;
    }
    if (k == n) {
      msg[0] = '\0';
      return 0;
    }
    for (i = 0; i < HELI_NX; ++i) xs[i] = x[i] + dt / 2 * k1[i];
    if (closed_loop_rhs(&law, sc.pp_true, t + dt / 2, xs, k2) != 0) break;
    for (i = 0; i < HELI_NX; ++i) xs[i] = x[i] + dt / 2 * k2[i];
    if (closed_loop_rhs(&law, sc.pp_true, t + dt / 2, xs, k3) != 0) break;
    for (i = 0; i < HELI_NX; ++i) xs[i] = x[i] + dt * k3[i];
    if (closed_loop_rhs(&law, sc.pp_true, t + dt, xs, k4) != 0) break;
    for (i = 0; i < HELI_NX; ++i) x[i] += dt / 6 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]);
  }
  snprintf(msg, len, "continuous (law float%d): a law or plant evaluation failed or went non-finite at step %ld",
           precision, k);
  return -1;
}

static heli_io rig_io; /* static: no allocation */

int heli_f32_run_rig(const char *scenario, int precision, double t_end, long decimate, heli_f32_emit emit, void *ctx,
                     char *msg, size_t len) {
  static heli_scenario sc;
  static heli_rig_sensor sens;
  static heli_law law;
  static heli_period_f32 p32;
  heli_period_f32_config cfg32;
  heli_io_config cfg;
  double T, zm[HELI_NZ], v[HELI_NV];
  float v32[HELI_NV];
  long k, n;
  int cause = 0, rc;
  if (!args_ok(scenario, precision, decimate, emit, msg, len)) return -1;
  if (heli_scenario_load(scenario, &sc, msg, len) != 0) return -1;
  if (refuse_delay(&sc, msg, len) != 0) return -1; /* SAFETY: both precisions (float64 takes no config) */
  if (t_end <= 0.0) t_end = sc.t_end;
  T = 1.0 / sc.rig.sample_rate_hz;
  n = lround(t_end / T);
  if (precision == 64) {
    if (heli_law_init(&law, &sc, msg, len) != HELI_LAW_OK || heli_rig_sensor_init(&sens, &sc, T, msg, len) != 0)
      return -1;
  } else {
    if (heli_f32_config_from_scenario(&sc, &cfg32, msg, len) != 0) return -1;
    rc = heli_period_f32_init(&p32, &cfg32);
    if (rc != HELI_PERIOD_F32_OK) {
      snprintf(msg, len, "heli_period_f32_init: %s (%s)", heli_period_f32_strerror(rc), p32.bad ? p32.bad : "-");
      return -1;
    }
  }
  memset(&cfg, 0, sizeof cfg);
  cfg.sc = &sc;
  cfg.period = T;
  cfg.sim_substeps = HELI_IO_SIM_SUBSTEPS;
  if (heli_io_open(&rig_io, &heli_io_sim_ops, &cfg) != HELI_IO_OK) {
    snprintf(msg, len, "rig: backend sim: %s", rig_io.msg);
    return -1;
  }
  for (k = 0;; ++k) {
    int32_t counts[2];
    double t = (double)k * T; /* t_k = k T, not accumulated */
    const double *est;
    double est32[HELI_NEST], ztrue[HELI_NZ];
    if (heli_io_read(&rig_io, k, counts) != HELI_IO_OK) { /* the plant advanced (volts held) to t_k */
      snprintf(msg, len, "read at t = %.6g s: %s", t, rig_io.msg);
      cause = HELI_RIG_FAULT_IO;
      break;
    }
    memcpy(ztrue, ((const heli_plant_model *)rig_io.ctx)->z, sizeof ztrue);
    if (precision == 64) { /* the rig's period, in the order of heli_sim --mode rig */
      if ((cause = heli_rig_check_jump(&sens, t, k, counts, msg, len)) != 0) break;
      heli_rig_sense(&sens, k, counts, zm);
      if ((cause = heli_rig_check(&sens, t, k, zm, msg, len)) != 0) break;
      if ((cause = heli_rig_control(&law, t, zm, msg, len)) != 0) break;
      memcpy(v, law.out.v, sizeof v);
      est = law.in.est;
    } else {
      to_d(est32, p32.in.est, HELI_NEST); /* the estimates the law uses in this period */
      rc = heli_period_f32_step(&p32, k, counts, v32);
      if (rc != HELI_PERIOD_F32_OK) {
        snprintf(msg, len, "heli_period_f32_step at t = %.6g s: %s", t, heli_period_f32_strerror(rc));
        cause = HELI_RIG_FAULT_LAW;
        break;
      }
      to_d(v, v32, HELI_NV);
      est = est32;
    }
    if (k < n) {
      if ((cause = heli_rig_write(&rig_io, t, v, msg, len)) != 0) break;
      if (precision == 64) { /* the estimator's prediction with the volts written (as heli_sim --mode rig) */
        if ((cause = heli_rig_written(&sens, &rig_io, t, msg, len)) != 0) break;
      } else {
        float motor[HELI_NV];
        to_f(motor, rig_io.last_motor, HELI_NV);
        if ((rc = heli_period_f32_written(&p32, motor)) != HELI_PERIOD_F32_OK) {
          snprintf(msg, len, "heli_period_f32_written at t = %.6g s: %s", t, heli_period_f32_strerror(rc));
          cause = HELI_RIG_FAULT_NONFINITE;
          break;
        }
      }
    }
    if ((k % decimate == 0 || k == n) && put_row(emit, ctx, t, ztrue, est, v) != 0) {
      snprintf(msg, len, "writing the row at t = %.17g s failed", t);
      cause = -1;
      break;
    }
    if (k == n) break;
    if (precision == 64) heli_law_integrate(&law, T);
  }
  heli_io_safe_stop(&rig_io); /* SAFETY: 0 V is the last write */
  heli_io_close(&rig_io);
  if (cause != 0) return -1;
  msg[0] = '\0';
  return 0;
}
