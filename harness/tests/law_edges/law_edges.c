/*
 * heli_law_edges SCENARIO: the control-law wrapper (heli_law_init /
 * heli_law_step, harness/src/law.c) at the edges of its domain. One line per
 * case on stdout:
 *
 *   CASE <name> init=<rc> step=<rc> v=<v_p>,<v_y> finite=<0|1> msg=<text>
 *
 * rc are HELI_LAW_* codes. tests/test_hardening_controller_edges.py checks
 * that every case either gives finite voltages within the amplifier limits
 * (step=0) or a named error with 0 V left in law.v -- never a silent NaN.
 * Exit 0 unless the scenario cannot be read.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "heli_law.h"
#include "heli_params.h"
#include "heli_scenario.h"

static heli_scenario base, sc;
static heli_law law;

static void report(const char *name, int init_rc, int step_rc, const char *msg) {
  int fin = isfinite(law.out.v[HELI_V_V_P]) && isfinite(law.out.v[HELI_V_V_Y]);
  printf("CASE %s init=%d step=%d v=%.17g,%.17g finite=%d msg=%s\n", name, init_rc, step_rc, law.out.v[HELI_V_V_P], law.out.v[HELI_V_V_Y], fin,
         msg ? msg : "");
}

/* init with sc, then set estimates (if est != NULL) and step at (t, z). */
static void run_case(const char *name, double t, const double z[HELI_NZ], const double *est) {
  char msg[512] = "";
  int rc = heli_law_init(&law, &sc, msg, sizeof msg), src = -1;
  if (rc == HELI_LAW_OK) {
    if (est) memcpy(law.in.est, est, sizeof law.in.est);
    src = heli_law_step(&law, t, z);
    if (src != HELI_LAW_OK) snprintf(msg, sizeof msg, "%s", heli_law_strerror(src));
  }
  report(name, rc, src, msg);
}

int main(int argc, char **argv) {
  char err[512];
  const double inf = HUGE_VAL;
  double z0[HELI_NZ], est0[HELI_NEST], z[HELI_NZ], est[HELI_NEST], tp, ts_list[] = {0.0, 1e-9, 0.5, 5.0, 9.9, 0.0};
  int i, j;
  if (argc != 2 || heli_scenario_load(argv[1], &base, err, sizeof err) != 0) {
    fprintf(stderr, "usage: heli_law_edges SCENARIO (%s)\n", argc == 2 ? err : "no file");
    return 2;
  }
  tp = base.pc[HELI_PC_TP];
  ts_list[5] = nextafter(tp, 0.0); /* just below tp */
  memcpy(z0, base.x0, sizeof z0);
  memcpy(est0, base.x0 + HELI_NZ, sizeof est0);

  /* time: at, just before and long after tp, for every freeze time */
  for (i = 0; i < 6; ++i) {
    double ts = ts_list[i], times[] = {0.0, ts, nextafter(tp, 0.0), tp, nextafter(tp, 2 * tp), 2 * tp, 1e6};
    char name[96];
    sc = base;
    sc.pc[HELI_PC_TS] = ts;
    for (j = 0; j < 7; ++j) {
      snprintf(name, sizeof name, "time_ts%.17g_t%.17g", ts, times[j]);
      run_case(name, times[j], z0, NULL);
    }
  }
  /* psi not frozen: ts = tp and ts > tp are refused by init (the law is singular at tp) */
  sc = base;
  sc.pc[HELI_PC_TS] = tp;
  run_case("unfrozen_ts_eq_tp", nextafter(tp, 0.0), z0, NULL);
  sc.pc[HELI_PC_TS] = 2 * tp;
  run_case("unfrozen_ts_gt_tp", tp, z0, NULL);
  sc = base;
  sc.pc[HELI_PC_TS] = -1.0;
  run_case("negative_ts", 0.0, z0, NULL);

  /* states at the configured rig limits and beyond */
  sc = base;
  sc.pc[HELI_PC_TS] = 0.5;
  {
    const double th = base.rig.theta_limit, ps = base.rig.psi_limit, rl = base.rig.rate_limit;
    double zs[][HELI_NZ] = {{th, rl, ps, rl},    {-th, -rl, -ps, -rl},  {th, -rl, -ps, rl},
                            {1.5707963267948966, 0, 0, 0}, {3.141592653589793, 100, 1e3, -100},
                            {1e6, 1e6, 1e6, 1e6}, {-1e300, 1e300, 1e300, -1e300}};
    const char *names[] = {"limits_pos", "limits_neg", "limits_mixed", "pitch_vertical", "pitch_upside_down",
                           "huge_state", "extreme_state"};
    for (i = 0; i < 7; ++i) run_case(names[i], 1.0, zs[i], NULL);
    memcpy(z, z0, sizeof z);
    z[HELI_Z_THETA] = NAN;
    run_case("nan_state", 1.0, z, NULL);
    z[HELI_Z_THETA] = inf;
    run_case("inf_state", 1.0, z, NULL);
    run_case("nan_time", NAN, z0, NULL);
  }
  /* saturated constraints: tiny bounds q, huge gains */
  sc = base;
  sc.pc[HELI_PC_TS] = 0.5;
  sc.pc[HELI_PC_Q1] = sc.pc[HELI_PC_Q2] = sc.pc[HELI_PC_QP] = sc.pc[HELI_PC_QY] = 1e-6;
  run_case("tiny_bounds", 1.0, z0, NULL);
  sc = base;
  sc.pc[HELI_PC_TS] = 0.5;
  for (i = HELI_PC_GAMMA1; i <= HELI_PC_GAMMA4; ++i) sc.pc[i] = 1e6;
  run_case("huge_gains", 1.0, z0, NULL);

  /* extreme, zero and negative estimates */
  sc = base;
  sc.pc[HELI_PC_TS] = 0.5;
  {
    const double vals[] = {0.0, -1.0, 1e-300, 1e300, -1e300};
    const char *names[] = {"zero", "negative", "tiny", "huge", "huge_negative"};
    for (i = 0; i < 5; ++i) {
      char name[64];
      memcpy(est, est0, sizeof est);
      est[HELI_EST_RHO1] = est[HELI_EST_RHO2] = vals[i];
      snprintf(name, sizeof name, "rho_hat_%s_in_step", names[i]);
      run_case(name, 1.0, z0, est);
      for (j = 0; j < HELI_NEST; ++j) est[j] = vals[i];
      snprintf(name, sizeof name, "all_est_%s", names[i]);
      run_case(name, 1.0, z0, est);
    }
    memcpy(est, est0, sizeof est);
    est[HELI_EST_PHI1_1] = NAN;
    run_case("nan_estimate", 1.0, z0, est);
  }
  /* rho_hat(0) <= 0 in the scenario: refused by init */
  sc = base;
  sc.pc[HELI_PC_TS] = 0.5;
  sc.x0[HELI_X_RHO1] = 0.0;
  run_case("rho0_zero", 1.0, z0, NULL);
  sc.x0[HELI_X_RHO1] = -0.1;
  run_case("rho0_negative", 1.0, z0, NULL);
  sc = base;
  sc.pc[HELI_PC_GAMMA2] = NAN;
  run_case("nan_gain", 1.0, z0, NULL);
  return 0;
}
