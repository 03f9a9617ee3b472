/* One control period of the rig, factored (heli_rig_step.h). */
#include "heli_rig_step.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "heli_rig.h"

int heli_rig_sensor_init(heli_rig_sensor *s, const heli_scenario *sc, double T, char *msg, size_t msglen) {
  if (heli_encoder_cfg_init(&s->enc, sc->rig.enc_counts_p, sc->rig.enc_sign_p, sc->rig.theta_rest,
                            sc->rig.enc_counts_y, sc->rig.enc_sign_y) != 0) {
    snprintf(msg, msglen, "rig.enc_sign_p / rig.enc_sign_y must be +1 or -1, counts > 0");
    return -1;
  }
  if (heli_velfilt_init(&s->vf[HELI_AXIS_PITCH], sc->rig.vel_wc, sc->rig.vel_zeta, T) != 0 ||
      heli_velfilt_init(&s->vf[HELI_AXIS_YAW], sc->rig.vel_wc, sc->rig.vel_zeta, T) != 0) {
    snprintf(msg, msglen, "rig.vel_filter_*: unusable values");
    return -1;
  }
  s->theta_limit = sc->rig.theta_limit;
  s->psi_limit = sc->rig.psi_limit;
  s->rate_limit = sc->rig.rate_limit;
  /* SAFETY: the largest physically possible encoder step in one period, in counts */
  s->jump_lim[HELI_AXIS_PITCH] = sc->rig.rate_limit * T / fabs(heli_encoder_gain(&s->enc, HELI_AXIS_PITCH));
  s->jump_lim[HELI_AXIS_YAW] = sc->rig.rate_limit * T / fabs(heli_encoder_gain(&s->enc, HELI_AXIS_YAW));
  s->counts_prev[0] = s->counts_prev[1] = 0;
  s->k_prev = -1;
  s->ang_sensed[0] = s->ang_sensed[1] = 0.0;
  s->k_sensed = -1;
  s->estimator = sc->rig.estimator;
  s->kf_failed = 0;
  memset(&s->kf, 0, sizeof s->kf);
  if (s->estimator == HELI_ESTIMATOR_KALMAN) {
    double rpc[HELI_NYM];
    rpc[HELI_YM_THETA] = fabs(heli_encoder_gain(&s->enc, HELI_AXIS_PITCH));
    rpc[HELI_YM_PSI] = fabs(heli_encoder_gain(&s->enc, HELI_AXIS_YAW));
    if (heli_kf_init(&s->kf, sc, T, rpc, msg, msglen) != 0) return -1;
  }
  return 0;
}

/* rig.estimator = kalman: see heli_rig_sense. */
static void sense_kalman(heli_rig_sensor *s, long k, double z[HELI_NZ]) {
  double y[HELI_NYM];
  y[HELI_YM_THETA] = z[HELI_Z_THETA];
  y[HELI_YM_PSI] = z[HELI_Z_PSI];
  s->ang_sensed[0] = y[HELI_YM_THETA]; /* the measured angles, for heli_rig_check's SAFETY limits */
  s->ang_sensed[1] = y[HELI_YM_PSI];
  if (k == 0 || s->k_sensed < 0 || !s->kf.started) {
    heli_kf_start(&s->kf, y);
  } else if (k - s->k_sensed > 1 && heli_kf_coast(&s->kf, k - s->k_sensed - 1) != 0) {
    s->kf_failed = 1;
  }
  s->k_sensed = k;
  if (!s->kf_failed && heli_kf_update(&s->kf, y) < 0) s->kf_failed = 1;
  if (s->kf_failed) { /* SAFETY: heli_rig_check refuses a non-finite state */
    z[HELI_Z_THETA_DOT] = z[HELI_Z_PSI_DOT] = NAN;
    return;
  }
  z[HELI_Z_THETA] = s->kf.x_post[HELI_XH_THETA];
  z[HELI_Z_THETA_DOT] = s->kf.x_post[HELI_XH_THETA_DOT];
  z[HELI_Z_PSI] = s->kf.x_post[HELI_XH_PSI];
  z[HELI_Z_PSI_DOT] = s->kf.x_post[HELI_XH_PSI_DOT];
}

int heli_rig_written(heli_rig_sensor *s, const heli_io *io, double t, char *msg, size_t msglen) {
  if (s->estimator != HELI_ESTIMATOR_KALMAN) return 0;
  /* the volts that really act: what the write path sent to the motors (clipped, cable gain, DAC) */
  if (heli_kf_advance(&s->kf, io->last_motor, 1) != 0) {
    s->kf_failed = 1;
    snprintf(msg, msglen, "estimator: non-finite prediction at t = %.6g s", t);
    return HELI_RIG_FAULT_NONFINITE;
  }
  return 0;
}

int heli_rig_check_jump(heli_rig_sensor *s, double t, long k, const int32_t counts[2], char *msg, size_t msglen) {
  int ax;
  if (s->k_prev >= 0) {
    for (ax = 0; ax < HELI_NAXES; ++ax) {
      double step = fabs((double)counts[ax] - (double)s->counts_prev[ax]); /* exact: |int32 - int32| < 2^53 */
      double lim = s->jump_lim[ax] * (double)(k - s->k_prev) + HELI_RIG_JUMP_MARGIN_COUNTS;
      if (step > lim) {
        snprintf(msg, msglen,
                 "encoder jump at t = %.6g s (period %ld): %s counts %ld -> %ld, more than %.1f counts "
                 "(rig.rate_limit_deg_s over %ld period(s) + %g counts)",
                 t, k, ax == 0 ? "pitch" : "yaw", (long)s->counts_prev[ax], (long)counts[ax], lim, k - s->k_prev,
                 HELI_RIG_JUMP_MARGIN_COUNTS);
        return HELI_RIG_FAULT_JUMP;
      }
    }
  }
  s->counts_prev[0] = counts[0];
  s->counts_prev[1] = counts[1];
  s->k_prev = k;
  return 0;
}

void heli_rig_sense(heli_rig_sensor *s, long k, const int32_t counts[2], double z[HELI_NZ]) {
  z[HELI_Z_THETA] = heli_counts_to_rad(&s->enc, HELI_AXIS_PITCH, counts[0]);
  z[HELI_Z_PSI] = heli_counts_to_rad(&s->enc, HELI_AXIS_YAW, counts[1]);
  if (s->estimator == HELI_ESTIMATOR_KALMAN) {
    sense_kalman(s, k, z);
    return;
  }
  if (k == 0 || s->k_sensed < 0) { /* start at rest: no filter transient */
    heli_velfilt_reset(&s->vf[HELI_AXIS_PITCH], z[HELI_Z_THETA]);
    heli_velfilt_reset(&s->vf[HELI_AXIS_YAW], z[HELI_Z_PSI]);
  } else if (k - s->k_sensed > 1) { /* skipped periods: step the filter through them */
    long j, n = k - s->k_sensed;
    for (j = 1; j < n; ++j) {
      double a = (double)j / (double)n;
      (void)heli_velfilt_step(&s->vf[HELI_AXIS_PITCH],
                              s->ang_sensed[0] + a * (z[HELI_Z_THETA] - s->ang_sensed[0]));
      (void)heli_velfilt_step(&s->vf[HELI_AXIS_YAW], s->ang_sensed[1] + a * (z[HELI_Z_PSI] - s->ang_sensed[1]));
    }
  }
  s->ang_sensed[0] = z[HELI_Z_THETA];
  s->ang_sensed[1] = z[HELI_Z_PSI];
  s->k_sensed = k;
  z[HELI_Z_THETA_DOT] = heli_velfilt_step(&s->vf[HELI_AXIS_PITCH], z[HELI_Z_THETA]);
  z[HELI_Z_PSI_DOT] = heli_velfilt_step(&s->vf[HELI_AXIS_YAW], z[HELI_Z_PSI]);
}

int heli_rig_check(const heli_rig_sensor *s, double t, long k, const double z[HELI_NZ], char *msg, size_t msglen) {
  int i;
  /* SAFETY: readings must be finite and within the rig's limits (as rig.c) */
  for (i = 0; i < HELI_NZ; ++i)
    if (!isfinite(z[i])) {
      snprintf(msg, msglen, "non-finite state z[%d] at t = %.6g s (period %ld)", i, t, k);
      return HELI_RIG_FAULT_NONFINITE;
    }
  /* SAFETY: the estimator's innovation streak (heli_estimator.h), before the limits it may explain */
  if (s->estimator == HELI_ESTIMATOR_KALMAN && s->kf.innov_streak >= s->kf.innov_periods) {
    snprintf(msg, msglen,
             "estimator innovation at t = %.6g s (period %ld): measured - predicted theta %.4g deg, psi %.4g deg, "
             "beyond its bound (%.4g / %.4g deg: estimator.innov_limit_counts plus estimator.innov_model_error "
             "times the model-error innovation) for %ld periods in a row (estimator.innov_periods): an encoder or "
             "model fault",
             t, k, s->kf.innov[HELI_YM_THETA] * 57.29577951308232, s->kf.innov[HELI_YM_PSI] * 57.29577951308232,
             s->kf.innov_bound[HELI_YM_THETA] * 57.29577951308232, s->kf.innov_bound[HELI_YM_PSI] * 57.29577951308232,
             s->kf.innov_streak);
    return HELI_RIG_FAULT_INNOVATION;
  }
  if (fabs(z[HELI_Z_THETA]) > s->theta_limit || fabs(z[HELI_Z_PSI]) > s->psi_limit) {
    snprintf(msg, msglen, "angle limit at t = %.6g s: theta %.4g deg, psi %.4g deg", t,
             z[HELI_Z_THETA] * 57.29577951308232, z[HELI_Z_PSI] * 57.29577951308232);
    return HELI_RIG_FAULT_ANGLE;
  }
  /* SAFETY: with the estimator, the measured angles too (the posterior may lag a real excursion) */
  if (s->estimator == HELI_ESTIMATOR_KALMAN &&
      (fabs(s->ang_sensed[0]) > s->theta_limit || fabs(s->ang_sensed[1]) > s->psi_limit)) {
    snprintf(msg, msglen, "angle limit at t = %.6g s: measured theta %.4g deg, psi %.4g deg (the estimate: %.4g, %.4g)",
             t, s->ang_sensed[0] * 57.29577951308232, s->ang_sensed[1] * 57.29577951308232,
             z[HELI_Z_THETA] * 57.29577951308232, z[HELI_Z_PSI] * 57.29577951308232);
    return HELI_RIG_FAULT_ANGLE;
  }
  if (fabs(z[HELI_Z_THETA_DOT]) > s->rate_limit || fabs(z[HELI_Z_PSI_DOT]) > s->rate_limit) {
    snprintf(msg, msglen, "rate limit at t = %.6g s: %.4g / %.4g deg/s", t, z[HELI_Z_THETA_DOT] * 57.29577951308232,
             z[HELI_Z_PSI_DOT] * 57.29577951308232);
    return HELI_RIG_FAULT_RATE;
  }
  return 0;
}

/* SAFETY: the law's volts go to the I/O layer as its motor channels [pitch (AO0), yaw (AO1)]: the V
 * layout of models/signals.py must be that channel order, or a model edit would drive the pitch voltage
 * into the yaw amplifier. A reordered or extended V stops the build here. */
typedef char heli_v_is_the_channel_order[(HELI_NV == 2 && HELI_V_V_P == HELI_AXIS_PITCH && HELI_V_V_Y == HELI_AXIS_YAW)
                                             ? 1
                                             : -1];

int heli_rig_control(heli_law *law, double t, const double z[HELI_NZ], char *msg, size_t msglen) {
  int rc = heli_law_step(law, t, z);
  if (rc != HELI_LAW_OK) { /* SAFETY: never write what the law could not compute */
    snprintf(msg, msglen, "control law at t = %.6g s: %s", t, heli_law_strerror(rc));
    return rc == HELI_LAW_ERR_NONFINITE_INPUT || rc == HELI_LAW_ERR_NONFINITE_OUTPUT ? HELI_RIG_FAULT_NONFINITE
                                                                                       : HELI_RIG_FAULT_LAW;
  }
  if (!isfinite(law->out.v[HELI_V_V_P]) || !isfinite(law->out.v[HELI_V_V_Y])) { /* SAFETY: defensive */
    snprintf(msg, msglen, "non-finite voltage at t = %.6g s", t);
    return HELI_RIG_FAULT_NONFINITE;
  }
  return 0;
}

int heli_rig_write(heli_io *io, double t, const double motor[2], char *msg, size_t msglen) {
  /* SAFETY: heli_io_write_volts clips again to +-V_MAX and to the DAC range */
  int rc = heli_io_write_volts(io, motor);
  if (rc != HELI_IO_OK) {
    snprintf(msg, msglen, "write at t = %.6g s: %s", t, io->msg);
    return HELI_RIG_FAULT_IO;
  }
  return 0;
}

/* The cause names of heli_rig.h (stats JSON, messages); here so heli_sim shares them. */
const char *heli_rig_cause_name(int cause) {
  switch (cause) {
    case HELI_RIG_END_RUN_TIME: return "run_time";
    case HELI_RIG_END_SIGNAL: return "signal";
    case HELI_RIG_FAULT_NONFINITE: return "nonfinite";
    case HELI_RIG_FAULT_ANGLE: return "angle_limit";
    case HELI_RIG_FAULT_RATE: return "rate_limit";
    case HELI_RIG_FAULT_IO: return "io";
    case HELI_RIG_FAULT_OVERRUN: return "overrun";
    case HELI_RIG_FAULT_LAW: return "law";
    case HELI_RIG_FAULT_OPEN: return "open";
    case HELI_RIG_FAULT_JUMP: return "encoder_jump";
    case HELI_RIG_FAULT_LOG: return "log";
    case HELI_RIG_REFUSED: return "refused";
    case HELI_RIG_FAULT_INNOVATION: return "estimator_innovation";
    default: return "unknown";
  }
}
