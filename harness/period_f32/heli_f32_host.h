/*
 * Host side of the single-precision period (issue 16): the configuration
 * from a scenario, and two simulators that run the law (or the whole period)
 * in float32 or in float64 against the same double plant, for the accuracy
 * study of docs/float32.md (the program heli_f32_sim, f32_sim_main.c, writes
 * their rows as CSV). Not target code: it reads JSON and uses the double
 * harness.
 *
 * heli_f32_run_continuous: the continuous closed loop by fixed-step RK4 in
 *   double, X_{k+1} = RK4(t_k, dt, X_k), t_k = k dt, N = round(t_end / dt);
 *   each stage's right-hand side is [plant_rhs(z, v_cmd, pp), est_dot] with
 *   (v_cmd, est_dot) from the law at the stage's (t, z, est): precision 64 the
 *   double heli_reference + heli_ctrl_step, precision 32 their float32
 *   variants (inputs rounded to float, outputs widened back: the only
 *   conversions). The plant (heli_plant_rhs) is double in both. One
 *   difference from heli_cl_rk4 (heli_sim's continuous mode): a stage past t_s
 *   uses the frozen psi (heli_cl_rk4 keeps the regime of the step's start), in
 *   the one step that straddles t_s; both precisions share it.
 *
 * heli_f32_run_rig: the rig-realistic run of heli_sim --mode rig (the sim
 *   backend: double plant sub-stepped, quantised encoders, the write path with
 *   clip, cable gain and DAC), period T = 1 / rig.sample_rate_hz, n =
 *   round(t_end / T): precision 64 the rig's own double period (heli_rig_step.h:
 *   jump check, sense, check, law, write, heli_law_integrate), precision 32
 *   heli_period_f32_step (counts -> float volts, widened for the write), then,
 *   with rig.estimator = kalman, heli_period_f32_written with the volts the
 *   write path sent to the motors (as heli_rig_written in double).
 *
 * Rows (row-major, HELI_F32_NCOL doubles each): t, the plant state z
 * (HELI_NZ), the estimates (HELI_NEST), the clipped volts of the law at t
 * (HELI_NV). A row at every decimate-th step and at the last.
 */
#ifndef HELI_F32_HOST_H
#define HELI_F32_HOST_H

#include <stddef.h>

#include "heli_layout.h"
#include "heli_period_f32.h"
#include "heli_scenario.h"

#define HELI_F32_NCOL (1 + HELI_NZ + HELI_NEST + HELI_NV)

/* The float configuration of a scenario at T = 1 / rig.sample_rate_hz (every value rounded to float;
 * rig.estimator = kalman: its gain from heli_kf_gain in double). Returns 0, or -1 with msg (the gain). */
int heli_f32_config_from_scenario(const heli_scenario *sc, heli_period_f32_config *cfg, char *msg, size_t len);

/* Called with every row; nonzero stops the run (an error). */
typedef int (*heli_f32_emit)(void *ctx, const double row[HELI_F32_NCOL]);

/* See above. precision: 32 or 64; t_end <= 0: the scenario's. Returns 0, or -1 with a message (bad
 * argument, scenario error, a failed step or safe stop, emit failed). */
int heli_f32_run_continuous(const char *scenario, int precision, double t_end, long decimate, heli_f32_emit emit,
                            void *ctx, char *msg, size_t len);
int heli_f32_run_rig(const char *scenario, int precision, double t_end, long decimate, heli_f32_emit emit, void *ctx,
                     char *msg, size_t len);

#endif /* HELI_F32_HOST_H */
