/*
 * One control period of the rig, factored: encoder counts -> radians and the
 * velocity filter (heli_sensing.h), the SAFETY checks on the measured state,
 * the law, and the write through heli_io_write_volts (the SAFETY clip and
 * cable/DAC conversion of heli_io.h). Used by the rig-realistic simulator
 * (heli_sim --mode rig) so that it runs the rig's own sensing and write code.
 *
 * The rig loop (harness/src/rig/rig.c) calls the same functions in the same
 * order, so the rig and its simulation share one copy of this logic.
 */
#ifndef HELI_RIG_STEP_H
#define HELI_RIG_STEP_H

#include <stddef.h>
#include <stdint.h>

#include "heli_estimator.h"
#include "heli_io.h"
#include "heli_law.h"
#include "heli_scenario.h"
#include "heli_sensing.h"

typedef struct {
  heli_encoder_cfg enc;
  heli_velfilt vf[HELI_NAXES];
  double theta_limit, psi_limit, rate_limit; /* rad, rad, rad/s (rig.*_limit) */
  double jump_lim[HELI_NAXES];               /* counts: the largest physical step in one period */
  int32_t counts_prev[HELI_NAXES];           /* last accepted reading */
  long k_prev;                               /* its period, -1 before the first */
  double ang_sensed[HELI_NAXES];             /* angles of the last sensed period */
  long k_sensed;                             /* that period, -1 before the first */
  int estimator;                             /* HELI_ESTIMATOR_* (rig.estimator) */
  heli_kf kf;                                /* rig.estimator = kalman: the state estimator */
  int kf_failed;                             /* 1: the estimator's generated step failed (non-finite) */
} heli_rig_sensor;

/* SAFETY: an encoder step larger than rig.rate_limit * T * (periods since the
 * last reading) plus this many counts is not motion but a fault (a glitch on
 * the encoder line, a counter reset, a corrupted reply). The margin covers
 * quantisation (round-to-nearest on both readings) and jitter. */
#define HELI_RIG_JUMP_MARGIN_COUNTS 4.0

/* Encoders and filters from the scenario's rig.* values at period T.
 * Returns 0, or -1 (message in msg) on unusable values. */
int heli_rig_sensor_init(heli_rig_sensor *s, const heli_scenario *sc, double T, char *msg, size_t msglen);

/* SAFETY: the encoder-jump test on the counts of period k (against the last
 * accepted reading); accepts the reading when it passes. Returns 0, or
 * HELI_RIG_FAULT_JUMP with msg. */
int heli_rig_check_jump(heli_rig_sensor *s, double t, long k, const int32_t counts[2], char *msg, size_t msglen);

/* Counts of period k -> z = [theta, theta_dot, psi, psi_dot].
 * rig.estimator = kalman: y = the angles from the counts; the estimator's
 * prior (predicted after the last write, heli_rig_written; moved on with the
 * held volts through skipped periods) corrected with y (heli_estimator.h);
 * z = the posterior's plant part; the innovation streak for heli_rig_check.
 * Started at rest at the first reading.
 * rig.estimator = filter: angles from the
 * counts, rates from the velocity filter (reset at rest at k = 0). When periods
 * were skipped (an overrun), the filter is first stepped through them with the
 * angle interpolated linearly between the two readings, so that its state
 * stays that of a filter at period T (one step over several periods' motion
 * would inflate the rate estimate by that factor). */
void heli_rig_sense(heli_rig_sensor *s, long k, const int32_t counts[2], double z[HELI_NZ]);

/* SAFETY: the measured state must be finite and within rig.theta/psi/rate
 * limits; with the estimator, its innovation must not have exceeded
 * estimator.innov_limit_counts for estimator.innov_periods periods in a row
 * (HELI_RIG_FAULT_INNOVATION). Returns 0, or the HELI_RIG_FAULT_* cause
 * (heli_rig.h) with msg. */
int heli_rig_check(const heli_rig_sensor *s, double t, long k, const double z[HELI_NZ], char *msg, size_t msglen);

/* The law at (t, z). Returns 0, or the HELI_RIG_FAULT_* cause with msg;
 * SAFETY: on an error nothing may be written. */
int heli_rig_control(heli_law *law, double t, const double z[HELI_NZ], char *msg, size_t msglen);

/* SAFETY: write motor volts through heli_io_write_volts (clip, cable gain,
 * DAC clip). Returns 0, or HELI_RIG_FAULT_IO with msg. */
int heli_rig_write(heli_io *io, double t, const double motor[2], char *msg, size_t msglen);

/* After a successful write: the estimator's prior of the next period from the
 * volts actually written (io->last_motor: clipped, through the cable/DAC path).
 * No-op with the velocity filter. Returns 0, or HELI_RIG_FAULT_NONFINITE with msg. */
int heli_rig_written(heli_rig_sensor *s, const heli_io *io, double t, char *msg, size_t msglen);

#endif /* HELI_RIG_STEP_H */
