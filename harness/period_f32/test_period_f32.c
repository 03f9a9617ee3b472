/*
 * heli_test_period_f32 SCENARIO: the SAFETY behaviour of heli_period_f32 (tests/test_float32_period.py).
 * Every refusal leaves 0 V and names its cause; a good period's volts are within +-V_max and equal the
 * double rig period's (heli_rig_sense + heli_law_step) to float accuracy. With rig.estimator = kalman
 * also: the estimator's configuration refusals, its first periods against the double estimator, and the
 * innovation stop (a pitch encoder that slips by a constant, within the jump test). Prints one line per
 * check; exit 0 when all pass, 1 otherwise, 2 on bad usage.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "heli_f32_host.h"
#include "heli_law.h"
#include "heli_rig.h"
#include "heli_rig_step.h"

static int failures, checks;

static void check(int ok, const char *what) {
  ++checks;
  if (!ok) ++failures;
  printf("%s %s\n", ok ? "ok  " : "FAIL", what);
}

static int zero_volts(const float v[HELI_NV]) { return v[HELI_V_V_P] == 0.0f && v[HELI_V_V_Y] == 0.0f; }

static int init_with(const heli_period_f32_config *base, void (*edit)(heli_period_f32_config *), const char *bad) {
  static heli_period_f32 p;
  heli_period_f32_config c = *base;
  edit(&c);
  return heli_period_f32_init(&p, &c) == HELI_PERIOD_F32_ERR_CONFIG && p.bad && strcmp(p.bad, bad) == 0;
}

static void nan_refp(heli_period_f32_config *c) { c->refp[HELI_REFP_AMP_P] = NAN; }
static void ts_at_tp(heli_period_f32_config *c) { c->pc[HELI_PC_TS] = c->pc[HELI_PC_TP]; }
static void rho_zero(heli_period_f32_config *c) { c->est0[HELI_EST_RHO1] = 0.0f; }
static void sign_two(heli_period_f32_config *c) { c->sign[1] = 2.0f; }
static void period_zero(heli_period_f32_config *c) { c->period = 0.0f; }
static void kalman_two(heli_period_f32_config *c) { c->kalman = 2; }
static void kf_gain_nan(heli_period_f32_config *c) { c->kf_gain[0] = NAN; }
static void kf_substeps_zero(heli_period_f32_config *c) { c->kf_substeps = 0; }
static void kf_limit_zero(heli_period_f32_config *c) { c->kf_innov_limit_counts = 0.0f; }
static void kf_periods_zero(heli_period_f32_config *c) { c->kf_innov_periods = 0; }

/* rig.estimator = kalman: 20 periods against the double rig period (sense, law, write = the law's volts,
 * the estimator's prediction), then the innovation stop. */
static void kalman_checks(heli_period_f32 *p, const heli_period_f32_config *cfg, heli_rig_sensor *sens,
                          heli_law *law, const int32_t counts0[2], double T, const heli_scenario *sc) {
  static heli_io io; /* only last_motor is read by heli_rig_written */
  double zm[HELI_NZ], dmax = 0.0;
  float v[HELI_NV];
  int32_t c[2];
  long k, stop_k = -1;
  int rc = HELI_PERIOD_F32_OK, ok = 1;
  char msg[256];
  check(init_with(cfg, kalman_two, "kalman"), "kalman: init refuses kalman = 2 (bad = kalman)");
  check(init_with(cfg, kf_gain_nan, "kf_gain"), "kalman: init refuses a non-finite gain (bad = kf_gain)");
  check(init_with(cfg, kf_substeps_zero, "kf_substeps"), "kalman: init refuses 0 sub-steps");
  check(init_with(cfg, kf_limit_zero, "kf_innov_limit_counts"), "kalman: init refuses an innovation limit of 0");
  check(init_with(cfg, kf_periods_zero, "kf_innov_periods"), "kalman: init refuses 0 innovation periods");
  heli_period_f32_reset(p);
  for (k = 0; k < 20 && ok; ++k) {
    c[0] = counts0[0] + (int32_t)k / 4; /* some motion, so that the prediction matters */
    c[1] = counts0[1] - (int32_t)k / 5;
    heli_rig_sense(sens, k, c, zm);
    ok = heli_rig_check(sens, (double)k * T, k, zm, msg, sizeof msg) == 0 &&
         heli_law_step(law, (double)k * T, zm) == HELI_LAW_OK;
    rc = heli_period_f32_step(p, k, c, v);
    ok = ok && rc == HELI_PERIOD_F32_OK;
    if (!ok) break;
    dmax = fmax(dmax, fabs((double)v[HELI_V_V_P] - law->out.v[HELI_V_V_P]) / (1.0 + fabs(law->out.v[HELI_V_V_P])));
    dmax = fmax(dmax, fabs((double)v[HELI_V_V_Y] - law->out.v[HELI_V_V_Y]) / (1.0 + fabs(law->out.v[HELI_V_V_Y])));
    io.last_motor[0] = law->out.v[HELI_V_V_P];
    io.last_motor[1] = law->out.v[HELI_V_V_Y];
    ok = heli_rig_written(sens, &io, (double)k * T, msg, sizeof msg) == 0 && heli_period_f32_written(p, v) == 0;
    heli_law_integrate(law, T);
  }
  check(ok, "kalman: 20 periods run in float and in double");
  check(dmax <= 1e-4, "kalman: their volts agree to 1e-4 (relative)");
  printf("     kalman: max relative |dV| over 20 periods %.3g\n", dmax);
  /* SAFETY: the pitch encoder slips by 3 counts a period (inside the jump test) up to twice the innovation
   * limit and stays there: the innovation streak must stop the period with 0 V */
  for (; k < 20 + 200 && stop_k < 0; ++k) {
    long d = (k - 19) * 3;
    if (d > (long)(2.0f * cfg->kf_innov_limit_counts)) d = (long)(2.0f * cfg->kf_innov_limit_counts);
    c[0] = counts0[0] + 4 + (int32_t)d;
    c[1] = counts0[1] - 4;
    rc = heli_period_f32_step(p, k, c, v);
    if (rc != HELI_PERIOD_F32_OK) stop_k = k;
    else (void)heli_period_f32_written(p, v);
  }
  check(rc == HELI_PERIOD_F32_ERR_INNOVATION && zero_volts(v), "SAFETY kalman: a slipping encoder stops on the "
        "innovation (HELI_PERIOD_F32_ERR_INNOVATION), 0 V");
  printf("     kalman: stopped at period %ld: %s\n", stop_k, heli_period_f32_strerror(rc));
  /* SAFETY, the double rig period: a reading 88 deg away in the next period (the jump test, which runs
   * first, is left out here) gives a posterior inside the limit; the measured angle must stop it */
  if (heli_rig_sensor_init(sens, sc, T, msg, sizeof msg) != 0) {
    check(0, msg);
    return;
  }
  heli_rig_sense(sens, 0, counts0, zm);
  c[0] = counts0[0] + 1000;
  c[1] = counts0[1];
  heli_rig_sense(sens, 1, c, zm);
  check(fabs(zm[HELI_Z_THETA]) < sens->theta_limit, "kalman (double): the posterior is inside the pitch limit");
  check(heli_rig_check(sens, T, 1, zm, msg, sizeof msg) == HELI_RIG_FAULT_ANGLE,
        "SAFETY kalman (double rig period): the measured angle beyond the limit stops");
  printf("     %s\n", msg);
  /* SAFETY: a non-finite prediction at the end of a step stops for good, as heli_rig_written's kf_failed
   * (the double rig) and heli_period_f32_written: the next step must not run on the stale prior */
  {
    float pp0[HELI_NPP];
    int i;
    (void)memcpy(pp0, p->kf.pin.pp, sizeof pp0);
    heli_period_f32_reset(p);
    rc = heli_period_f32_step(p, 0, counts0, v);
    for (i = 0; i < HELI_NPP; ++i) p->kf.pin.pp[i] = NAN; /* the estimator model's plant only, not the law's */
    check(rc == HELI_PERIOD_F32_OK && heli_period_f32_step(p, 1, counts0, v) == HELI_PERIOD_F32_ERR_NONFINITE &&
              zero_volts(v),
          "SAFETY kalman: a non-finite prediction in the step stops, 0 V");
    (void)memcpy(p->kf.pin.pp, pp0, sizeof pp0); /* the prediction would be finite again */
    check(heli_period_f32_written(p, v) == HELI_PERIOD_F32_ERR_NONFINITE,
          "SAFETY kalman: ... reporting the 0 V written then is refused (it would predict a finite prior again)");
    check(heli_period_f32_step(p, 2, counts0, v) == HELI_PERIOD_F32_ERR_NONFINITE && zero_volts(v),
          "SAFETY kalman: ... and the next step stops too (no volts from the stale prior)");
  }
}

int main(int argc, char **argv) {
  static heli_scenario sc;
  static heli_period_f32 p;
  static heli_law law;
  static heli_rig_sensor sens;
  heli_period_f32_config cfg;
  char msg[256];
  float v[HELI_NV] = {1.0f, 1.0f};
  double zm[HELI_NZ], T;
  int32_t counts[2], far[2];
  int rc;
  if (argc != 2) {
    fprintf(stderr, "usage: heli_test_period_f32 SCENARIO\n");
    return 2;
  }
  if (heli_scenario_load(argv[1], &sc, msg, sizeof msg) != 0) {
    fprintf(stderr, "heli_test_period_f32: %s\n", msg);
    return 2;
  }
  if (heli_f32_config_from_scenario(&sc, &cfg, msg, sizeof msg) != 0) {
    fprintf(stderr, "heli_test_period_f32: %s\n", msg);
    return 2;
  }
  check(init_with(&cfg, nan_refp, "refp"), "init refuses a non-finite reference parameter (bad = refp)");
  check(init_with(&cfg, ts_at_tp, "pc[ts]"), "init refuses ts >= tp (bad = pc[ts])");
  check(init_with(&cfg, rho_zero, "est0[rho]"), "init refuses rho_hat(0) <= 0 (bad = est0[rho])");
  check(init_with(&cfg, sign_two, "sign"), "init refuses an encoder sign other than +-1 (bad = sign)");
  check(init_with(&cfg, period_zero, "period"), "init refuses T = 0 (bad = period)");
  check(heli_period_f32_init(&p, &cfg) == HELI_PERIOD_F32_OK, "init accepts the scenario");

  /* the scenario's initial state as counts (the double encoder model), and the double rig period there */
  T = 1.0 / sc.rig.sample_rate_hz;
  if (heli_rig_sensor_init(&sens, &sc, T, msg, sizeof msg) != 0 || heli_law_init(&law, &sc, msg, sizeof msg) != 0) {
    fprintf(stderr, "heli_test_period_f32: %s\n", msg);
    return 2;
  }
  counts[0] = heli_rad_to_counts(&sens.enc, HELI_AXIS_PITCH, sc.x0[HELI_X_THETA]);
  counts[1] = heli_rad_to_counts(&sens.enc, HELI_AXIS_YAW, sc.x0[HELI_X_PSI]);
  heli_rig_sense(&sens, 0, counts, zm);
  rc = heli_law_step(&law, 0.0, zm);
  check(rc == HELI_LAW_OK, "the double rig period runs at k = 0");
  rc = heli_period_f32_step(&p, 0, counts, v);
  check(rc == HELI_PERIOD_F32_OK, "a good period: OK");
  check(fabsf(v[0]) <= cfg.pp[HELI_PP_V_MAX_P] && fabsf(v[1]) <= cfg.pp[HELI_PP_V_MAX_Y], "volts within +-V_max");
  check(p.z[HELI_Z_THETA_DOT] == 0.0f && p.z[HELI_Z_PSI_DOT] == 0.0f, "the estimate starts at rest (rates 0)");
  check(fabs((double)v[HELI_V_V_P] - law.out.v[HELI_V_V_P]) <= 1e-5 * (1.0 + fabs(law.out.v[HELI_V_V_P])) &&
            fabs((double)v[HELI_V_V_Y] - law.out.v[HELI_V_V_Y]) <= 1e-5 * (1.0 + fabs(law.out.v[HELI_V_V_Y])),
        "volts equal the double rig period's to 1e-5 (relative)");
  printf("     k = 0: float32 %.9g / %.9g V, float64 %.17g / %.17g V\n", (double)v[HELI_V_V_P], (double)v[HELI_V_V_Y],
         law.out.v[HELI_V_V_P], law.out.v[HELI_V_V_Y]);
  check(heli_period_f32_step(&p, 0, counts, v) == HELI_PERIOD_F32_ERR_ORDER && zero_volts(v),
        "SAFETY: a repeated period index is refused, 0 V");
  check(heli_period_f32_step(&p, 1, counts, v) == HELI_PERIOD_F32_ERR_ORDER && zero_volts(v),
        "SAFETY: an error stops the run: the next period returns it again, 0 V (until reset)");
  heli_period_f32_reset(&p);
  check(heli_period_f32_step(&p, 0, counts, v) == HELI_PERIOD_F32_OK, "after reset the period runs again");
  far[0] = counts[0] + 1000;
  far[1] = counts[1];
  check(heli_period_f32_step(&p, 1, far, v) == HELI_PERIOD_F32_ERR_JUMP && zero_volts(v),
        "SAFETY: an encoder jump of 1000 counts in one period is refused, 0 V");
  check(heli_period_f32_step(&p, 2, counts, v) == HELI_PERIOD_F32_ERR_JUMP && zero_volts(v),
        "SAFETY: ... and the good reading of the next period gets no volts either (the fault is latched)");
  heli_period_f32_reset(&p);
  check(heli_period_f32_step(&p, 0, counts, v) == HELI_PERIOD_F32_OK, "after reset the period runs again");
  /* with the estimator the posterior may stay inside the limit: the measured angle must stop it */
  check(heli_period_f32_step(&p, 1000, far, v) == HELI_PERIOD_F32_ERR_ANGLE && zero_volts(v),
        "SAFETY: the same counts 999 periods later pass the jump test but the pitch limit stops, 0 V");
  heli_period_f32_reset(&p);
  p.in.est[HELI_EST_RHO2] = -1.0f;
  check(heli_period_f32_step(&p, 0, counts, v) == HELI_PERIOD_F32_ERR_ESTIMATE && zero_volts(v),
        "SAFETY: rho_hat <= 0 is refused, 0 V");
  heli_period_f32_reset(&p);
  p.in.est[HELI_EST_PHI1_0] = INFINITY;
  check(heli_period_f32_step(&p, 0, counts, v) == HELI_PERIOD_F32_ERR_NONFINITE && zero_volts(v),
        "SAFETY: a non-finite estimate is refused, 0 V");
  heli_period_f32_reset(&p);
  check(heli_period_f32_step(&p, 0, counts, v) == HELI_PERIOD_F32_OK, "after reset the period runs again");
  if (cfg.kalman) {
    if (heli_rig_sensor_init(&sens, &sc, T, msg, sizeof msg) != 0 || heli_law_init(&law, &sc, msg, sizeof msg) != 0) {
      fprintf(stderr, "heli_test_period_f32: %s\n", msg);
      return 2;
    }
    kalman_checks(&p, &cfg, &sens, &law, counts, T, &sc);
  }
  printf("%d of %d checks passed\n", checks - failures, checks);
  return failures ? 1 : 0;
}
