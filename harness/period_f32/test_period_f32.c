/*
 * heli_test_period_f32 SCENARIO: the SAFETY behaviour of heli_period_f32 (tests/test_float32_period.py).
 * Every refusal leaves 0 V and names its cause; a good period's volts are within +-V_max and equal the
 * double rig period's (heli_rig_sense + heli_law_step) to float accuracy. Prints one line per check;
 * exit 0 when all pass, 1 otherwise, 2 on bad usage.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "heli_f32_host.h"
#include "heli_law.h"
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
  heli_f32_config_from_scenario(&sc, &cfg);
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
  check(p.z[HELI_Z_THETA_DOT] == 0.0f && p.z[HELI_Z_PSI_DOT] == 0.0f, "the filter starts at rest (rates 0)");
  check(fabs((double)v[HELI_V_V_P] - law.out.v[HELI_V_V_P]) <= 1e-5 * (1.0 + fabs(law.out.v[HELI_V_V_P])) &&
            fabs((double)v[HELI_V_V_Y] - law.out.v[HELI_V_V_Y]) <= 1e-5 * (1.0 + fabs(law.out.v[HELI_V_V_Y])),
        "volts equal the double rig period's to 1e-5 (relative)");
  printf("     k = 0: float32 %.9g / %.9g V, float64 %.17g / %.17g V\n", (double)v[HELI_V_V_P], (double)v[HELI_V_V_Y],
         law.out.v[HELI_V_V_P], law.out.v[HELI_V_V_Y]);
  check(heli_period_f32_step(&p, 0, counts, v) == HELI_PERIOD_F32_ERR_ORDER && zero_volts(v),
        "SAFETY: a repeated period index is refused, 0 V");
  far[0] = counts[0] + 1000;
  far[1] = counts[1];
  check(heli_period_f32_step(&p, 1, far, v) == HELI_PERIOD_F32_ERR_JUMP && zero_volts(v),
        "SAFETY: an encoder jump of 1000 counts in one period is refused, 0 V");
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
  printf("%d of %d checks passed\n", checks - failures, checks);
  return failures ? 1 : 0;
}
