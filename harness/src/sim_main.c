/*
 * heli_sim: the closed-loop simulator.
 *
 *   heli_sim [OPTION]... SCENARIO.json     (every option: heli_sim --help; the table sim_opts)
 *
 * continuous: X_{k+1} = heli_cl_rk4(t_k, dt, X_k, ...) for k = 0..N-1 with
 *   N = round(t_end/dt) and t_k = k*dt (computed as a product, never
 *   accumulated, so the Python reference can reproduce it bit for bit).
 *   Row k of the CSV holds X_k and heli_ctrl_step at (t_k, X_k, reference at
 *   t_k); rows are written for k % decimate == 0 and for k = N.
 * sampled: the controller runs at rig.sample_rate_hz (period T = 1/rate,
 *   which must be an integer multiple m of dt within 1e-9 relative); sample j
 *   is at t_j = j*T; the voltages are held (zero-order hold) over m plant RK4
 *   sub-steps heli_plant_rk4(dt); the estimates are integrated by forward
 *   Euler est += T*est_dot (heli_law_integrate), as on the rig. One CSV row
 *   per sample (decimate counts samples), j = 0..round(t_end/T).
 * rig: rig-realistic: the sampled loop through the rig's own per-period code
 *   (heli_rig_step.h: encoder counts -> radians, the velocity filter, the
 *   SAFETY checks, the law, heli_io_write_volts with its clip and cable/DAC
 *   conversion) against the rig's sim backend (heli_io_sim_ops: the plant,
 *   HELI_IO_SIM_SUBSTEPS RK4 sub-steps per period, amplifier = DAC x cable
 *   gain, encoders rounded to counts), plus optional seeded measurement noise
 *   in counts (--noise-counts) and a one-sample computation delay (rig.delay_samples = 1, or --delay 1,
 *   which wins over the key; the gain check analyses the delay the run has).
 *   SAFETY: refuses (exit 2) a timing.ts whose held psi the sample rate does
 *   not carry with the configured rig.estimator (filter or kalman, heli_limit.h), unless
 *   --allow-unsafe-gain. Rows: the TRUE plant state, then the rig-log extras.
 * --limit: print the limit (latest carried t_s, largest held psi) as JSON.
 *
 * Exit codes: harness/include/heli_exit.h (heli_sim --help prints them).
 */
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "common.h"
#include "heli_cl.h"
#include "heli_law.h"
#include "heli_limit.h"
#include "heli_plant.h"
#include "heli_plant_model.h"
#include "heli_rig.h"
#include "heli_rig_step.h"
#include "heli_scenario.h"
#include "heli_scenario_schema.h"
#include "heli_simulate.h"

#include <cjson/cJSON.h>

#include "heli_cli.h"
#include "heli_json_out.h"

#define EXIT_RUNTIME HELI_EXIT_FAILURE
#define EXIT_USAGE HELI_EXIT_USAGE
#define HELI_MAX1(n) ((n) > 0 ? (n) : 1)
#define SIM_DEFAULT_SEED 1 /* --seed */

/* ---- the command line (heli_cli.h): this table is the getopt_long table and the --help text ---- */
enum {
  OPT_OUTPUT = 'o',
  OPT_DECIMATE = 256,
  OPT_T_END,
  OPT_MODE,
  OPT_NOISE_COUNTS,
  OPT_DELAY,
  OPT_SEED,
  OPT_ALLOW_UNSAFE,
  OPT_LIMIT,
  OPT_LIMIT_AT,
  OPT_SENSING,
  OPT_RATE,
  OPT_GAIN_CHECK_SECONDS,
  OPT_INTEGRATOR,
  OPT_STATS,
  OPT_DUMP_VECTORS,
  OPT_DUMP_ESTIMATOR_GAIN,
  OPT_PLANT_SCALE,
#ifdef HELI_TEST_HOOKS /* TEST ONLY */
  OPT_FAULT_ENCODER,
  OPT_FAULT_NAN_AT,
#endif
};

static const heli_cli_option sim_opts[] = {
    {"output", OPT_OUTPUT, HELI_CLI_ARG, "FILE", "the CSV file (default: standard output)", 0},
    {"decimate", OPT_DECIMATE, HELI_CLI_ARG, "N",
     "write every N-th step (sampled, rig: sample) plus the last (default: sim.decimate)", 0},
    {"t-end", OPT_T_END, HELI_CLI_ARG, "T", "end time in s (default: sim.t_end)", 0},
    {"mode", OPT_MODE, HELI_CLI_ARG, "M",
     "continuous, sampled or rig (default: sim.mode):\n"
     "continuous: the controller in every RK4 stage (heli_cl_rk4);\n"
     "sampled: the controller at rig.sample_rate_hz, voltages held, plant RK4 sub-steps of sim.dt;\n"
     "rig: rig-realistic: encoders (counts), the velocity filter, the rig's checks and volts write path, "
     "the rig's sim plant (" HELI_CLI_STR(HELI_IO_SIM_SUBSTEPS) " RK4 sub-steps a period); refuses a timing.ts whose held psi "
     "rig.sample_rate_hz does not carry (exit 2)",
     0},
    {"integrator", OPT_INTEGRATOR, HELI_CLI_ARG, "I",
     "continuous mode: rk4 (fixed step sim.dt) or rodas5p (variable step, sim.rtol/sim.atol; rows on the "
     "same grid, heli_simulate.h) (default: sim.integrator)",
     0},
    {"stats", OPT_STATS, HELI_CLI_FLAG, NULL, "continuous mode: print the integrator's counts on stderr", 0},
    {"noise-counts", OPT_NOISE_COUNTS, HELI_CLI_ARG, "S",
     "rig mode: seeded Gaussian noise of S counts (rounded) on each encoder reading (default 0: none)", 0},
    {"delay", OPT_DELAY, HELI_CLI_ARG, "D",
     "rig and sampled modes, --limit, --limit-at: the computation delay in samples: 1 = the volts of period k "
     "are written at period k+1 (0 V first), 0 = at period k; given, it wins over the scenario's "
     "rig.delay_samples, which the gain check then analyses too (default: rig.delay_samples)",
     0},
    {"seed", OPT_SEED, HELI_CLI_ARG, "N", "rig mode: the noise seed (default " HELI_CLI_STR(SIM_DEFAULT_SEED) ")", 0},
    {"allow-unsafe-gain", OPT_ALLOW_UNSAFE, HELI_CLI_FLAG, NULL,
     "rig mode: run even if the sample rate does not carry the held psi (logged on stderr)", 0},
    {"plant-scale", OPT_PLANT_SCALE, HELI_CLI_ARG, "NAME=F[,...]",
     "rig mode: the simulated plant's PP slot NAME (or K: all four K_*) times F > 0; the law and the "
     "estimator keep the scenario's (default: none)",
     0},
    {"rate", OPT_RATE, HELI_CLI_ARG, "HZ",
     "the sample rate for --limit, --limit-at and rig mode (default: rig.sample_rate_hz)", 0},
    {"limit", OPT_LIMIT, HELI_CLI_FLAG, NULL,
     "print the latest t_s (largest held psi) the sample rate carries (bisection, heli_limit.h) as JSON and exit",
     0},
    {"limit-at", OPT_LIMIT_AT, HELI_CLI_ARG, "TS", "print one sampled-loop stability run at t_s = TS as JSON and exit",
     0},
    {"sensing", OPT_SENSING, HELI_CLI_ARG, "S",
     "for --limit and --limit-at: filter, kalman or ideal (default: what rig.estimator runs, filter or kalman)", 0},
    {"gain-check-seconds", OPT_GAIN_CHECK_SECONDS, HELI_CLI_ARG, "S",
     "wall-time backstop of the gain check and of --limit (default and maximum "
     HELI_CLI_STR(HELI_LIMIT_MAX_SECONDS) " s; the bound is HELI_LIMIT_MAX_SAMPLES sampled steps, heli_limit.h): "
     "exhausted, the gain check refuses (exit 2), --limit fails (exit 1)",
     0},
    {"dump-vectors", OPT_DUMP_VECTORS, HELI_CLI_FLAG, NULL, "print the scenario's SI vectors as JSON and exit", 0},
    {"dump-estimator-gain", OPT_DUMP_ESTIMATOR_GAIN, HELI_CLI_FLAG, NULL,
     "print the estimator's gain at rig.sample_rate_hz as JSON and exit", 0},
#ifdef HELI_TEST_HOOKS /* TEST ONLY: compiled only with HELI_TEST_HOOKS (never the rig build) */
    {"fault-encoder", OPT_FAULT_ENCODER, HELI_CLI_ARG, "F",
     "rig mode: jump:T:N | stuck:T | sign:T, the pitch encoder wrong from time T on (the estimator's "
     "innovation stop)",
     HELI_CLI_TEST_HOOK},
    {"fault-nan-at", OPT_FAULT_NAN_AT, HELI_CLI_ARG, "T",
     "make theta NaN from time T on (the non-finite exit, status 1)", HELI_CLI_TEST_HOOK},
#endif
};

static const heli_cli_spec sim_spec = {
    "heli_sim", "[OPTION]... SCENARIO.json",
    "Simulate the closed loop of the scenario and write a trajectory CSV (header: models/signals.py "
    "CSV_COLUMNS, SI units, %.17g); rig mode adds the measured state and the rig-log columns. "
    "The options override the scenario's values.",
    sim_opts, (int)(sizeof sim_opts / sizeof sim_opts[0])};

static char stdio_buf[1 << 16];

/* One CSV row (heli_csv_fill, models/signals.py CSV): X = [z, the estimates the law used]. */
static void write_row_open(FILE *f, double t, const double *z, const heli_law *law) {
  double x[HELI_NX], row[HELI_NCSV];
  int i;
  memcpy(x, z, HELI_NZ * sizeof(double));
  memcpy(x + HELI_NZ, law->in.est, sizeof law->in.est);
  heli_csv_fill(row, t, x, &law->ref, &law->out);
  fprintf(f, "%.17g", row[0]);
  for (i = 1; i < HELI_NCSV; ++i) fprintf(f, ",%.17g", row[i]);
}

static void write_row(FILE *f, double t, const double *z, const heli_law *law) {
  write_row_open(f, t, z, law);
  fputc('\n', f);
}

/* ---- JSON output: through cJSON, so every document parses (non-finite numbers print as null) ---- */

/* Numbers through heli_json_out.h: the shortest exact text, null when not finite. */
static void json_add(cJSON *o, const char *name, double x) { (void)heli_json_add_number(o, name, x); }

static void json_array(cJSON *o, const char *name, const double *v, int n) {
  (void)heli_json_add_numbers(o, name, v, n);
}

/* Print and free a document; 0 when it was written whole. */
static int json_emit(FILE *f, cJSON *doc) {
  char *text = doc ? cJSON_PrintUnformatted(doc) : NULL;
  int rc = (text && fputs(text, f) >= 0 && fputc('\n', f) != EOF) ? 0 : -1;
  cJSON_free(text);
  cJSON_Delete(doc);
  return rc;
}

static int dump_vectors(FILE *f, const heli_scenario *sc) {
  cJSON *o = cJSON_CreateObject(), *rig = cJSON_CreateObject();
  cJSON_AddStringToObject(o, "name", sc->name);
  json_add(o, "param_set", sc->param_set);
  json_add(o, "sampled", sc->sampled);
  json_add(o, "decimate", (double)sc->decimate);
  json_add(o, "t_end", sc->t_end);
  json_add(o, "dt", sc->dt);
  json_array(o, "refp", sc->refp, HELI_NREFP);
  json_array(o, "pc", sc->pc, HELI_NPC);
  json_array(o, "pp", sc->pp, HELI_NPP);
  json_array(o, "x0", sc->x0, HELI_NX);
  json_add(rig, "sample_rate_hz", sc->rig.sample_rate_hz);
  json_add(rig, "run_time_s", sc->rig.run_time_s);
  json_add(rig, "backend", sc->rig.backend);
  json_add(rig, "theta_limit", sc->rig.theta_limit);
  json_add(rig, "psi_limit", sc->rig.psi_limit);
  json_add(rig, "rate_limit", sc->rig.rate_limit);
  json_add(rig, "theta_rest", sc->rig.theta_rest);
  json_add(rig, "enc_counts_p", sc->rig.enc_counts_p);
  json_add(rig, "enc_counts_y", sc->rig.enc_counts_y);
  json_add(rig, "enc_sign_p", sc->rig.enc_sign_p);
  json_add(rig, "enc_sign_y", sc->rig.enc_sign_y);
  json_add(rig, "vel_wc", sc->rig.vel_wc);
  json_add(rig, "vel_zeta", sc->rig.vel_zeta);
  json_add(rig, "udp_port", sc->rig.udp_port);
  json_add(rig, "udp_timeout_s", sc->rig.udp_timeout_s);
  json_add(rig, "udp_max_lost", sc->rig.udp_max_lost);
  json_add(rig, "max_overrun_streak", sc->rig.max_overrun_streak);
  json_add(rig, "lock_memory", sc->rig.lock_memory);
  json_add(rig, "realtime", sc->rig.realtime);
  (void)heli_json_add_int(rig, "delay_samples", sc->rig.delay_samples);
  cJSON_AddItemToObject(o, "rig", rig);
  return json_emit(f, o);
}

/* Report a non-finite state: name the time and the first bad slot. */
static int check_state(const char *what, double t, const double *x, int n, int offset) {
  int i = heli_first_nonfinite(x, n);
  if (i < 0) return 0;
  fprintf(stderr, "heli_sim: %s became non-finite at t = %.17g s: X[%d] (%s) = %g\n", what, t, i + offset,
          heli_x_slot_name(i + offset), x[i]);
  return -1;
}

static int law_failed(int rc, double t) {
  fprintf(stderr, "heli_sim: control law failed at t = %.17g s: %s\n", t, heli_law_strerror(rc));
  return EXIT_RUNTIME;
}

/* Number of steps (continuous) or samples and sub-steps (sampled), checked
 * before any output is opened. */
typedef struct {
  long n; /* continuous: RK4 steps N; sampled: samples */
  long m; /* sampled: plant sub-steps per sample */
  double T; /* sampled: sample period, s */
} heli_plan;

/* Steps of t_end / h, or -1 when that is below one or above HELI_SIM_MAX_STEPS (the readers' bound on
 * sim.t_end / sim.dt, which --t-end could otherwise bypass). Every message names the key to change. */
#define HELI_SIM_MAX_STEPS 1e9
static long count_steps(double t_end, double h, const char *what) {
  double n = t_end / h;
  if (!(n >= 0.5)) {
    fprintf(stderr, "heli_sim: sim.t_end (or --t-end) = %g s is shorter than one %s of %g s\n", t_end, what, h);
    return -1;
  }
  if (n > HELI_SIM_MAX_STEPS) {
    fprintf(stderr, "heli_sim: sim.dt: t_end / %s = %.3g steps, more than %g; raise sim.dt or lower --t-end\n", what,
            n, HELI_SIM_MAX_STEPS);
    return -1;
  }
  return (long)llround(n);
}

static int make_plan(const heli_scenario *sc, double t_end, heli_plan *p) {
  double dt = sc->dt;
  p->m = 1;
  p->T = dt;
  if (!sc->sampled) {
    p->n = count_steps(t_end, dt, "step sim.dt");
    return p->n < 1 ? -1 : 0;
  }
  p->T = 1.0 / sc->rig.sample_rate_hz;
  p->m = (long)llround(p->T / dt);
  if (p->m < 1 || fabs((double)p->m * dt - p->T) > 1e-9 * p->T) {
    fprintf(stderr,
            "heli_sim: rig.sample_rate_hz: the sample period 1/%g s is not an integer multiple of "
            "sim.dt = %g s (within 1e-9 relative)\n",
            sc->rig.sample_rate_hz, dt);
    return -1;
  }
  p->n = count_steps(t_end, p->T, "sample period 1/rig.sample_rate_hz");
  return p->n < 1 ? -1 : 0;
}

#ifdef HELI_TEST_HOOKS
/* ---- TEST ONLY: the test hooks, compiled only with the compile definition HELI_TEST_HOOKS (CMake
 * -DHELI_TEST_HOOKS=ON, tools/harness.py's "rig-test" build; never the equiv or rig build). ---- */

/* Test hook (--fault-nan-at T): overwrite theta with NaN at the first state
 * at or after T, to exercise the non-finite exit path. */
static double fault_t = -1.0;

static void inject_fault(double t, double *z) {
  if (fault_t >= 0.0 && t >= fault_t) z[HELI_Z_THETA] = NAN;
}

/* Test hook (--fault-encoder KIND:T[:N], rig mode): from time T on the pitch encoder reads wrong:
 * jump = N counts added (a slipped encoder), stuck = the reading at T held, sign = mirrored about the
 * reading at T (counting the wrong way). Exercises the estimator's innovation safe stop. */
enum { ENC_FAULT_NONE = 0, ENC_FAULT_JUMP, ENC_FAULT_STUCK, ENC_FAULT_SIGN };
static int enc_fault = ENC_FAULT_NONE;
static double enc_fault_t = 0.0;
static long enc_fault_n = 0;

static int parse_enc_fault(const char *s) {
  char kind[8];
  int used = 0;
  if (sscanf(s, "%7[a-z]:%lf%n", kind, &enc_fault_t, &used) != 2 || !(enc_fault_t >= 0.0)) return -1;
  if (s[used] == ':') {
    char *end;
    enc_fault_n = strtol(s + used + 1, &end, 10);
    if (*end != '\0' || end == s + used + 1) return -1;
  } else if (s[used] != '\0') {
    return -1;
  }
  if (strcmp(kind, "jump") == 0 && enc_fault_n != 0) enc_fault = ENC_FAULT_JUMP;
  else if (strcmp(kind, "stuck") == 0) enc_fault = ENC_FAULT_STUCK;
  else if (strcmp(kind, "sign") == 0) enc_fault = ENC_FAULT_SIGN;
  else return -1;
  return 0;
}

static void inject_enc_fault(double t, int32_t counts[2]) {
  static int32_t at_fault;
  static int armed = 0;
  if (enc_fault == ENC_FAULT_NONE || t < enc_fault_t) return;
  if (!armed) {
    at_fault = counts[0];
    armed = 1;
  }
  if (enc_fault == ENC_FAULT_JUMP) counts[0] = (int32_t)(counts[0] + enc_fault_n);
  else if (enc_fault == ENC_FAULT_STUCK) counts[0] = at_fault;
  else counts[0] = (int32_t)(2 * (long)at_fault - (long)counts[0]);
}
#endif /* HELI_TEST_HOOKS */

static int run_continuous(FILE *out, const heli_scenario *sc, heli_law *law, const heli_plan *p,
                          long decimate) {
  heli_cl_rk4_in in;
  heli_cl_rk4_out o;
  long k, n = p->n;
  int rc;
  in.dt = sc->dt;
  memcpy(in.x, sc->x0, sizeof in.x);
  memcpy(in.refp, sc->refp, sizeof in.refp);
  memcpy(in.pc, sc->pc, sizeof in.pc);
  memcpy(in.pp, sc->pp, sizeof in.pp);
  memcpy(in.pp_true, sc->pp_true, sizeof in.pp_true); /* the plant (true_plant.*); the law keeps pp */
  for (k = 0;; ++k) {
    in.t = (double)k * in.dt; /* t_k = k*dt, not accumulated */
    if (k % decimate == 0 || k == n) {
      memcpy(law->in.est, in.x + HELI_NZ, sizeof law->in.est);
      rc = heli_law_step(law, in.t, in.x);
      if (rc != HELI_LAW_OK) return law_failed(rc, in.t);
      write_row(out, in.t, in.x, law);
    }
    if (k == n) break;
    if (heli_cl_rk4_eval(&in, &o) != 0) {
      fprintf(stderr, "heli_sim: heli_cl_rk4 failed at t = %.17g s\n", in.t);
      return EXIT_RUNTIME;
    }
#ifdef HELI_TEST_HOOKS
    inject_fault((double)(k + 1) * in.dt, o.x_next); /* TEST ONLY (--fault-nan-at) */
#endif
    if (check_state("the state", (double)(k + 1) * in.dt, o.x_next, HELI_NX, 0) != 0) return EXIT_RUNTIME;
    memcpy(in.x, o.x_next, sizeof in.x);
  }
  return 0;
}

/* continuous mode through the simulator core (heli_simulate.h): one CSV row per output row */
typedef struct {
  FILE *out;
  heli_law *law;
} heli_row_sink;

static int emit_row(void *ctx, long row, double t, const double x[HELI_NX]) {
  heli_row_sink *k = (heli_row_sink *)ctx;
  int rc;
  (void)row;
  memcpy(k->law->in.est, x + HELI_NZ, sizeof k->law->in.est);
  rc = heli_law_step(k->law, t, x);
  if (rc != HELI_LAW_OK) return law_failed(rc, t);
  write_row(k->out, t, x, k->law);
  return 0;
}

static int run_core(FILE *out, const heli_scenario *sc, heli_law *law, long decimate, int integrator, int stats) {
  heli_sim_options o;
  heli_sim_stats st;
  heli_row_sink sink;
  char msg[512];
  int rc;
  memset(&o, 0, sizeof o);
  o.integrator = integrator;
  o.t_end = sc->t_end;
  o.dt = sc->dt;
  o.decimate = decimate;
  o.rtol = sc->rtol;
  o.atol = sc->atol;
  sink.out = out;
  sink.law = law;
  rc = heli_sim_run(sc->refp, sc->pc, sc->pp, sc->pp_true, sc->x0, &o, emit_row, &sink, &st, msg, sizeof msg);
  if (rc == HELI_SIM_ERR_INPUT || rc == HELI_SIM_ERR_RUNTIME) {
    fprintf(stderr, "heli_sim: %s\n", msg);
    return rc == HELI_SIM_ERR_INPUT ? EXIT_USAGE : EXIT_RUNTIME;
  }
  if (stats)
    fprintf(stderr,
            "heli_sim: %s: steps %ld, rejected %ld (+%ld failed), rhs evaluations %ld, Jacobians %ld, "
            "LU factorisations %ld, h in [%.3g, %.3g] s, smallest pivot %.3g, clip switches %ld (%ld margin "
            "evaluations)\n",
            integrator == HELI_INTEGRATOR_RODAS5P ? "rodas5p" : "rk4", st.steps, st.rejected, st.failed,
            st.rhs_evals, st.jac_evals, st.lu, st.h_min, st.h_max, st.min_pivot, st.events, st.clip_evals);
  return rc;
}

static int run_sampled(FILE *out, const heli_scenario *sc, heli_law *law, const heli_plan *p, long decimate) {
  heli_plant_rk4_in in;
  heli_plant_rk4_out o;
  double T = p->T, held[HELI_NV] = {0.0, 0.0}; /* rig.delay_samples = 1: 0 V first */
  long j, s, n = p->n, m = p->m;
  int rc;
  in.dt = sc->dt;
  memcpy(in.z, sc->x0, sizeof in.z);
  memcpy(in.pp, sc->pp_true, sizeof in.pp); /* the plant (true_plant.*); the law keeps sc->pp */
  for (j = 0;; ++j) {
    double t = (double)j * T; /* t_j = j*T, not accumulated */
    rc = heli_law_step(law, t, in.z);
    if (rc != HELI_LAW_OK) return law_failed(rc, t);
    if (j % decimate == 0 || j == n) write_row(out, t, in.z, law);
    if (j == n) break;
    /* zero-order hold of the law's volts; rig.delay_samples = 1: of the volts computed one sample before */
    memcpy(in.v, sc->rig.delay_samples ? held : law->out.v, sizeof in.v);
    memcpy(held, law->out.v, sizeof held);
    for (s = 0; s < m; ++s) {
      if (heli_plant_rk4_eval(&in, &o) != 0) {
        fprintf(stderr, "heli_sim: heli_plant_rk4 failed at t = %.17g s\n", t);
        return EXIT_RUNTIME;
      }
#ifdef HELI_TEST_HOOKS
      inject_fault(t + (double)(s + 1) * in.dt, o.z_next); /* TEST ONLY (--fault-nan-at) */
#endif
      if (check_state("the plant state", t + (double)(s + 1) * in.dt, o.z_next, HELI_NZ, 0) != 0) return EXIT_RUNTIME;
      memcpy(in.z, o.z_next, sizeof in.z);
    }
    heli_law_integrate(law, T);
    if (check_state("an estimate", (double)(j + 1) * T, law->in.est, HELI_NEST, HELI_NZ) != 0) return EXIT_RUNTIME;
  }
  return 0;
}


/* ---- rig-realistic mode ---------------------------------------------------- */

/* rig mode: after the CSV columns, the measured state (<slot>_meas for every slot of Z) and then these */
#define RIG_EXTRA_COLUMNS ",count_p,count_y,dac_p,dac_y,motor_p,motor_y"

typedef struct {
  double noise_counts; /* sigma of the encoder noise, counts (0: none) */
  int delay;           /* --delay: 0 or 1, -1 not given (then rig.delay_samples) */
  unsigned long long seed;
} heli_rig_sim_opts;

/* splitmix64 + Box-Muller: seeded, portable, no allocation. */
static unsigned long long rng_state;

static double rng_uniform(void) {
  unsigned long long z = (rng_state += 0x9E3779B97F4A7C15ULL);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
  z ^= z >> 31;
  return ((double)(z >> 11) + 0.5) * (1.0 / 9007199254740992.0); /* (0, 1) */
}

static double rng_gauss(void) {
  double u1 = rng_uniform(), u2 = rng_uniform();
  return sqrt(-2.0 * log(u1)) * cos(6.283185307179586 * u2);
}

static int32_t add_noise(int32_t c, double sigma) {
  double x = (double)c + floor(sigma * rng_gauss() + 0.5);
  if (x > 2147483647.0) return INT32_MAX;
  if (x < -2147483648.0) return INT32_MIN;
  return (int32_t)x;
}

/* --plant-scale NAME=F[,NAME=F...] (rig mode): the simulated plant's parameters (the scenario's pp_true,
 * true_plant.*) times F, while the law and the estimator keep the model pp (model mismatch); NAME is a PP
 * slot, or K for all four of K_pp, K_py, K_yp, K_yy. */
#define MAX_PLANT_SCALES 16
static int n_plant_scales = 0;
static int plant_scale_slot[MAX_PLANT_SCALES];
static double plant_scale_f[MAX_PLANT_SCALES];

static int add_plant_scale(const char *name, size_t len, double f) {
  int j;
  if (len == 1 && name[0] == 'K') {
    static const int ks[4] = {HELI_PP_K_PP, HELI_PP_K_PY, HELI_PP_K_YP, HELI_PP_K_YY};
    for (j = 0; j < 4; ++j)
      if (add_plant_scale(heli_names_PP[ks[j]], strlen(heli_names_PP[ks[j]]), f) != 0) return -1;
    return 0;
  }
  for (j = 0; j < HELI_NPP; ++j)
    if (strlen(heli_names_PP[j]) == len && strncmp(heli_names_PP[j], name, len) == 0) {
      if (n_plant_scales >= MAX_PLANT_SCALES) return -1;
      plant_scale_slot[n_plant_scales] = j;
      plant_scale_f[n_plant_scales++] = f;
      return 0;
    }
  return -1;
}

static int parse_plant_scales(const char *s) {
  while (*s) {
    const char *eq = strchr(s, '=');
    char *end;
    double f;
    if (!eq) return -1;
    f = strtod(eq + 1, &end);
    if (end == eq + 1 || !(isfinite(f) && f > 0.0) || (*end != ',' && *end != '\0')) return -1;
    if (add_plant_scale(s, (size_t)(eq - s), f) != 0) return -1;
    s = *end == ',' ? end + 1 : end;
  }
  return 0;
}

static heli_io rig_io; /* static: no allocation */

static int run_rig(FILE *out, const heli_scenario *sc, heli_law *law, double T, long n, long decimate,
                   const heli_rig_sim_opts *o) {
  static heli_rig_sensor sens;
  heli_io_config cfg;
  const heli_plant_model *plant;
  char msg[512];
  double zm[HELI_NZ], held[2] = {0.0, 0.0};
  long k;
  int rc, cause = 0, i;

  if (heli_rig_sensor_init(&sens, sc, T, msg, sizeof msg) != 0) {
    fprintf(stderr, "heli_sim: %s\n", msg);
    return EXIT_USAGE;
  }
  memset(&cfg, 0, sizeof cfg);
  {
    static heli_scenario plant_sc; /* the simulated plant: the scenario's pp_true, times --plant-scale */
    plant_sc = *sc;
    for (i = 0; i < n_plant_scales; ++i) plant_sc.pp_true[plant_scale_slot[i]] *= plant_scale_f[i];
    cfg.sc = &plant_sc;
  }
  cfg.period = T;
  cfg.sim_substeps = HELI_IO_SIM_SUBSTEPS;
  rc = heli_io_open(&rig_io, &heli_io_sim_ops, &cfg);
  if (rc != HELI_IO_OK) {
    fprintf(stderr, "heli_sim: rig mode: backend sim: %s\n", rig_io.msg);
    return EXIT_USAGE;
  }
  plant = (const heli_plant_model *)rig_io.ctx;
  rng_state = o->seed;
  for (k = 0;; ++k) {
    int32_t counts[2];
    double t = (double)k * T; /* t_k = k T, not accumulated */
    double ztrue[HELI_NZ];
    rc = heli_io_read(&rig_io, k, counts); /* the plant advanced (volts held) to t_k */
    if (rc != HELI_IO_OK) {
      snprintf(msg, sizeof msg, "read at t = %.6g s: %s", t, rig_io.msg);
      cause = HELI_RIG_FAULT_IO;
      break;
    }
    memcpy(ztrue, plant->z, sizeof ztrue);
    if (o->noise_counts > 0.0)
      for (i = 0; i < 2; ++i) counts[i] = add_noise(counts[i], o->noise_counts);
#ifdef HELI_TEST_HOOKS
    inject_enc_fault(t, counts); /* TEST ONLY (--fault-encoder) */
#endif
    cause = heli_rig_check_jump(&sens, t, k, counts, msg, sizeof msg); /* SAFETY: as the rig loop */
    if (cause) break;
    heli_rig_sense(&sens, k, counts, zm);
#ifdef HELI_TEST_HOOKS
    inject_fault(t, zm); /* TEST ONLY (--fault-nan-at): the NaN reaches the rig's checks */
#endif
    cause = heli_rig_check(&sens, t, k, zm, msg, sizeof msg);
    if (cause) break;
    cause = heli_rig_control(law, t, zm, msg, sizeof msg);
    if (cause) break;
    if (k < n) {
      /* SAFETY: the rig's write path (clip, cable gain, DAC clip) */
      const double *v = sc->rig.delay_samples ? held : law->out.v; /* rig.delay_samples (or --delay) */
      cause = heli_rig_write(&rig_io, t, v, msg, sizeof msg);
      if (cause) break;
      cause = heli_rig_written(&sens, &rig_io, t, msg, sizeof msg); /* the estimator's prediction */
      if (cause) break;
      held[HELI_V_V_P] = law->out.v[HELI_V_V_P];
      held[HELI_V_V_Y] = law->out.v[HELI_V_V_Y];
    }
    if (k % decimate == 0 || k == n) {
      write_row_open(out, t, ztrue, law);
      for (i = 0; i < HELI_NZ; ++i) fprintf(out, ",%.17g", zm[i]);
      fprintf(out, ",%ld,%ld,%.17g,%.17g,%.17g,%.17g\n", (long)counts[0], (long)counts[1], rig_io.last_dac[0],
              rig_io.last_dac[1], rig_io.last_motor[0], rig_io.last_motor[1]);
    }
    if (k == n) break;
    heli_law_integrate(law, T);
    if (check_state("an estimate", (double)(k + 1) * T, law->in.est, HELI_NEST, HELI_NZ) != 0) {
      cause = -1;
      break;
    }
  }
  /* SAFETY: the rig's exit: 0 V is the last write */
  heli_io_safe_stop(&rig_io);
  heli_io_close(&rig_io);
  if (cause > 0) {
    fprintf(stderr, "heli_sim: rig mode: safe stop (%s): %s; last write: dac %.17g / %.17g V\n",
            heli_rig_cause_name(cause), msg, rig_io.last_dac[0], rig_io.last_dac[1]);
    return EXIT_RUNTIME;
  }
  return cause ? EXIT_RUNTIME : 0;
}

static cJSON *limit_json(double T, int sensing, int delay) {
  cJSON *o = cJSON_CreateObject();
  json_add(o, "T", T);
  json_add(o, "rate_hz", 1.0 / T);
  cJSON_AddStringToObject(o, "sensing", heli_limit_sensing_key(sensing));
  (void)heli_json_add_int(o, "delay_samples", delay);
  return o;
}

static int print_run_json(FILE *f, const heli_limit_run *r, double T, int sensing, int delay) {
  cJSON *o = limit_json(T, sensing, delay);
  json_add(o, "ts", r->ts);
  json_add(o, "psi", r->psi);
  json_add(o, "horizon", r->horizon);
  json_add(o, "n", (double)r->n);
  cJSON_AddBoolToObject(o, "diverged", r->diverged);
  json_add(o, "lyapunov", r->lyapunov);
  json_add(o, "clip_fraction", r->clip_fraction);
  cJSON_AddBoolToObject(o, "carried", r->carried);
  return json_emit(f, o);
}

static int print_limit_json(FILE *f, const heli_limit_result *lim, double T, int sensing, int delay, double cpu_s) {
  cJSON *o = limit_json(T, sensing, delay);
  json_add(o, "ts_max", lim->ts_max);
  json_add(o, "psi_max", lim->psi_max);
  json_add(o, "lyapunov_at", lim->lyapunov_at);
  json_add(o, "ts_unstable", lim->ts_unstable); /* inf (never unstable) prints as null */
  json_add(o, "runs", lim->runs);
  json_add(o, "cpu_s", cpu_s);
  return json_emit(f, o);
}

/* --dump-estimator-gain: the estimator's gain at 1/rig.sample_rate_hz as heli_rig computes it (JSON). */
static int dump_estimator_gain(FILE *f, const heli_scenario *sc) {
  double l[HELI_NKL], T = 1.0 / sc->rig.sample_rate_hz;
  long iters;
  char msg[256];
  cJSON *o;
  if (heli_kf_gain(sc, T, l, &iters, msg, sizeof msg) != 0) {
    fprintf(stderr, "heli_sim: %s\n", msg);
    return EXIT_RUNTIME;
  }
  o = cJSON_CreateObject();
  json_add(o, "T", T);
  json_add(o, "iterations", (double)iters);
  json_array(o, "l", l, HELI_NKL);
  return json_emit(f, o) == 0 && fflush(f) == 0 ? 0 : EXIT_RUNTIME;
}

static int parse_double(const char *s, double *out) {
  char *end;
  errno = 0;
  *out = strtod(s, &end);
  return (end != s && *end == '\0' && errno == 0 && isfinite(*out)) ? 0 : -1;
}

/* Command-line options of heli_sim (defaults: the scenario's). */
typedef struct {
  const char *scen, *outpath, *mode;
  double t_end, rate, limit_at, check_seconds; /* <= 0 / < 0: not given */
  long decimate;                               /* 0: not given */
  int integrator;                              /* -1: not given */
  int want_stats, dump, want_limit, sensing, allow_unsafe;
  heli_rig_sim_opts ro;
} sim_args;

/* A bad option value: "heli_sim: --NAME: expected WHAT, got 'VAL'" on stderr; returns EXIT_USAGE. */
static int bad_value(const char *name, const char *what, const char *val) {
  fprintf(stderr, "heli_sim: --%s: expected %s, got '%s'\n", name, what, val);
  return EXIT_USAGE;
}

/* One option (its value v) into a; -1 to go on, else the exit status. */
static int parse_option(int id, const char *v, sim_args *a) {
  char *end, what[96];
  switch (id) {
    case OPT_OUTPUT:
      a->outpath = v;
      break;
    case OPT_DECIMATE:
      errno = 0;
      a->decimate = strtol(v, &end, 10);
      if (end == v || *end || errno || a->decimate < 1) return bad_value("decimate", "a positive integer", v);
      break;
    case OPT_T_END: {
      const heli_key *k = &heli_scenario_schema[HELI_KEY_SIM_T_END];
      snprintf(what, sizeof what, "a number in (%g, %g]", k->lo, k->hi);
      if (parse_double(v, &a->t_end) != 0 || !(a->t_end > k->lo) || a->t_end > k->hi) return bad_value("t-end", what, v);
      break;
    }
    case OPT_MODE:
      a->mode = v;
      if (strcmp(v, "continuous") != 0 && strcmp(v, "sampled") != 0 && strcmp(v, "rig") != 0)
        return bad_value("mode", "continuous, sampled or rig", v);
      break;
    case OPT_NOISE_COUNTS:
      if (parse_double(v, &a->ro.noise_counts) != 0 || a->ro.noise_counts < 0.0 || a->ro.noise_counts > 1e6)
        return bad_value("noise-counts", "a standard deviation in counts >= 0", v);
      break;
    case OPT_DELAY:
      if (strcmp(v, "0") != 0 && strcmp(v, "1") != 0) return bad_value("delay", "0 or 1 (samples)", v);
      a->ro.delay = v[0] == '1';
      break;
    case OPT_SEED: {
      unsigned long long s;
      errno = 0;
      s = strtoull(v, &end, 10);
      if (end == v || *end || errno || v[0] == '-') return bad_value("seed", "a non-negative integer", v);
      a->ro.seed = s;
      break;
    }
    case OPT_ALLOW_UNSAFE:
      a->allow_unsafe = 1;
      break;
    case OPT_LIMIT:
      a->want_limit = 1;
      break;
    case OPT_LIMIT_AT:
      if (parse_double(v, &a->limit_at) != 0 || a->limit_at < 0.0) return bad_value("limit-at", "a freeze time >= 0", v);
      break;
    case OPT_SENSING:
      if (strcmp(v, "filter") == 0) a->sensing = HELI_LIMIT_SENSING_FILTER;
      else if (strcmp(v, "kalman") == 0) a->sensing = HELI_LIMIT_SENSING_KALMAN;
      else if (strcmp(v, "ideal") == 0) a->sensing = HELI_LIMIT_SENSING_IDEAL;
      else return bad_value("sensing", "filter, kalman or ideal", v);
      break;
    case OPT_RATE:
      if (parse_double(v, &a->rate) != 0 || a->rate <= 0.0 || a->rate > 1e6)
        return bad_value("rate", "a sample rate in Hz in (0, 1e6]", v);
      break;
    case OPT_GAIN_CHECK_SECONDS:
      snprintf(what, sizeof what, "seconds in (0, %g]", HELI_LIMIT_MAX_SECONDS);
      if (parse_double(v, &a->check_seconds) != 0 || a->check_seconds <= 0.0 || a->check_seconds > HELI_LIMIT_MAX_SECONDS)
        return bad_value("gain-check-seconds", what, v);
      break;
#ifdef HELI_TEST_HOOKS /* TEST ONLY */
    case OPT_FAULT_NAN_AT:
      if (parse_double(v, &fault_t) != 0 || fault_t < 0.0) return bad_value("fault-nan-at", "a time >= 0", v);
      break;
    case OPT_FAULT_ENCODER:
      if (parse_enc_fault(v) != 0) return bad_value("fault-encoder", "jump:T:N (N != 0), stuck:T or sign:T", v);
      break;
#endif
    case OPT_PLANT_SCALE:
      if (parse_plant_scales(v) != 0)
        return bad_value("plant-scale", "NAME=F[,NAME=F...] (a PP slot or K, F > 0)", v);
      break;
    case OPT_DUMP_ESTIMATOR_GAIN:
      a->dump = 2;
      break;
    case OPT_INTEGRATOR:
      if (strcmp(v, "rk4") == 0) a->integrator = HELI_INTEGRATOR_RK4;
      else if (strcmp(v, "rodas5p") == 0) a->integrator = HELI_INTEGRATOR_RODAS5P;
      else return bad_value("integrator", "rk4 or rodas5p", v);
      break;
    case OPT_STATS:
      a->want_stats = 1;
      break;
    case OPT_DUMP_VECTORS:
      a->dump = 1;
      break;
    default: /* an id in sim_opts without a case: a programming error */
      fprintf(stderr, "heli_sim: internal error: option %d not handled\n", id);
      return EXIT_RUNTIME;
  }
  return -1;
}


/* Parse argv into a; -1 to go on, else the exit status (0 after --help). */
static int parse_args(int argc, char **argv, sim_args *a) {
  static const heli_rig_sim_opts ro0 = {0.0, -1, SIM_DEFAULT_SEED};
  heli_cli c;
  int id, rc;
  memset(a, 0, sizeof *a);
  a->outpath = "-";
  a->t_end = a->rate = a->limit_at = a->check_seconds = -1.0;
  a->integrator = -1;
  a->sensing = -1; /* not given: the scenario's rig.estimator */
  a->ro = ro0;
  heli_cli_init(&c, &sim_spec, argc, argv);
  while ((id = heli_cli_next(&c)) != HELI_CLI_DONE) {
    if (id == HELI_CLI_EXIT) return c.status;
    if (id == HELI_CLI_OPERAND) {
      if (a->scen) return heli_cli_usage_error(&c, "more than one scenario given ('%s', '%s')", a->scen, c.arg);
      a->scen = c.arg;
    } else if ((rc = parse_option(id, c.arg, a)) >= 0) {
      return rc;
    }
  }
  if (!a->scen) return heli_cli_usage_error(&c, "missing operand SCENARIO.json");
  return -1;
}

/* --limit / --limit-at: what the sample rate carries, as JSON on stdout. */
static int run_limit(const heli_scenario *sc, const sim_args *a) {
    double T = 1.0 / sc->rig.sample_rate_hz;
    int sensing = a->sensing >= 0 ? a->sensing : heli_limit_sensing_of(sc->rig.estimator);
    heli_limit_result lim;
    heli_limit_run run;
    heli_limit_budget budget;
    int lrc;
    clock_t c0 = clock();
    heli_limit_budget_init(&budget, NULL);
    if (a->check_seconds > 0.0) budget.max_seconds = a->check_seconds;
    if (a->limit_at >= 0.0) {
      if (a->limit_at >= sc->pc[HELI_PC_TP] ||
          heli_limit_simulate(sc, T, a->limit_at, sc->t_end, HELI_LIMIT_T_AFTER, sensing, &run, &budget) != 0) {
        fprintf(stderr, "heli_sim: --limit-at %g: unusable (t_s must be < timing.tp)\n", a->limit_at);
        return EXIT_USAGE;
      }
      return print_run_json(stdout, &run, T, sensing, sc->rig.delay_samples) == 0 && fflush(stdout) == 0 ? 0 : EXIT_RUNTIME;
    }
    if ((lrc = heli_limit_search(sc, T, sc->t_end, HELI_LIMIT_T_AFTER, HELI_LIMIT_TOL, sensing, &lim, &budget)) != 0) {
      fprintf(stderr, "heli_sim: --limit: %s\n", heli_limit_strerror(lrc));
      return EXIT_RUNTIME;
    }
    if (print_limit_json(stdout, &lim, T, sensing, sc->rig.delay_samples, (double)(clock() - c0) / CLOCKS_PER_SEC) !=
        0)
      return EXIT_RUNTIME;
    fprintf(stderr,
            "heli_sim: %.6g Hz with %s, delay %d sample%s, carries t_s <= %.4g s (held psi <= %.4g); not carried "
            "from t_s = %.4g s\n",
            1.0 / T, heli_limit_sensing_name(sensing), sc->rig.delay_samples, sc->rig.delay_samples == 1 ? "" : "s",
            lim.ts_max, lim.psi_max, lim.ts_unstable);
    return fflush(stdout) == 0 ? 0 : EXIT_RUNTIME;
}

/* SAFETY: rig mode's gain check (the check heli_rig applies) and its plan; -1 to go on, else the exit status. */
static int rig_mode_check(const heli_scenario *sc, const sim_args *a, heli_plan *plan) {
    /* SAFETY: the rig's gain check, before anything runs (heli_limit.h) */
    static heli_limit_check_result chk;
    char cmsg[1024];
    double T = 1.0 / sc->rig.sample_rate_hz;
    clock_t c0 = clock();
    heli_limit_budget budget;
    int crc;
    heli_limit_budget_init(&budget, NULL);
    if (a->check_seconds > 0.0) budget.max_seconds = a->check_seconds;
    /* SAFETY: the check of the sensing the run uses (rig.estimator) */
    crc = heli_limit_check(sc, T, sc->t_end, heli_limit_sensing_of(sc->rig.estimator), &chk, cmsg, sizeof cmsg,
                           &budget);
    double cpu = (double)(clock() - c0) / CLOCKS_PER_SEC;
    if (crc < 0) {
      fprintf(stderr, "heli_sim: %s\n", cmsg);
      return EXIT_USAGE;
    }
    if (crc > 0 && !a->allow_unsafe) {
      fprintf(stderr, "heli_sim: refusing: %s\n", cmsg);
      return EXIT_USAGE;
    }
    if (crc > 0)
      fprintf(stderr, "heli_sim: WARNING: unsafe gain override (--allow-unsafe-gain): %s\n", cmsg);
    else
      fprintf(stderr, "heli_sim: gain check: %s\n", cmsg);
    fprintf(stderr, "heli_sim: gain check took %.3f s CPU (%d simulation%s)\n", cpu,
            1 + (chk.searched ? chk.limit.runs : 0), chk.searched ? "s" : "");
    if (a->ro.noise_counts > 0.0 || sc->rig.delay_samples)
      fprintf(stderr, "heli_sim: rig mode: encoder noise %g counts (seed %llu), delay %d sample%s (%s)\n",
              a->ro.noise_counts, a->ro.seed, sc->rig.delay_samples, sc->rig.delay_samples == 1 ? "" : "s",
              a->ro.delay >= 0 ? "--delay" : "rig.delay_samples");
    plan->T = T;
    plan->n = count_steps(sc->t_end, T, "sample period 1/rig.sample_rate_hz");
    plan->m = HELI_IO_SIM_SUBSTEPS;
    return plan->n < 1 ? EXIT_USAGE : -1;
}

int main(int argc, char **argv) {
  sim_args A;
  static heli_scenario sc;
  static heli_law law;
  char err[512];
  heli_plan plan;
  FILE *out;
  int i, rc, rig_mode = 0;

  if ((rc = parse_args(argc, argv, &A)) >= 0) return rc;
  if (heli_scenario_load(A.scen, &sc, err, sizeof err) != 0) {
    fprintf(stderr, "heli_sim: %s\n", err);
    return EXIT_USAGE;
  }
  if (A.t_end > 0.0) sc.t_end = A.t_end;
  if (A.decimate > 0) sc.decimate = A.decimate;
  if (A.mode) {
    rig_mode = strcmp(A.mode, "rig") == 0;
    sc.sampled = strcmp(A.mode, "sampled") == 0 || rig_mode;
  }
  if (A.rate > 0.0) sc.rig.sample_rate_hz = A.rate;
  if (A.integrator >= 0) sc.integrator = A.integrator;
  if ((A.ro.noise_counts > 0.0 || A.allow_unsafe || n_plant_scales) && !rig_mode) {
    fprintf(stderr, "heli_sim: --noise-counts, --allow-unsafe-gain and --plant-scale need --mode rig\n");
    return EXIT_USAGE;
  }
  if (A.ro.delay >= 0 && !sc.sampled && !A.want_limit && A.limit_at < 0.0) {
    fprintf(stderr, "heli_sim: --delay needs --mode rig or sampled, --limit or --limit-at\n");
    return EXIT_USAGE;
  }
  if (A.ro.delay >= 0) sc.rig.delay_samples = A.ro.delay; /* --delay wins over rig.delay_samples */
#ifdef HELI_TEST_HOOKS /* TEST ONLY */
  if (enc_fault && !rig_mode) {
    fprintf(stderr, "heli_sim: --fault-encoder needs --mode rig\n");
    return EXIT_USAGE;
  }
#endif
  if (A.dump == 2) return dump_estimator_gain(stdout, &sc);
  if (A.dump) {
    return dump_vectors(stdout, &sc) == 0 && fflush(stdout) == 0 ? 0 : EXIT_RUNTIME;
  }
  rc = heli_law_init(&law, &sc, err, sizeof err);
  if (rc != HELI_LAW_OK) {
    fprintf(stderr, "heli_sim: %s\n", err[0] ? err : heli_law_strerror(rc));
    return EXIT_USAGE;
  }
  if (A.want_limit || A.limit_at >= 0.0) return run_limit(&sc, &A);
  if (rig_mode) {
    if ((rc = rig_mode_check(&sc, &A, &plan)) >= 0) return rc;
  } else if (make_plan(&sc, sc.t_end, &plan) != 0) {
    return EXIT_USAGE;
  }
  if (strcmp(A.outpath, "-") == 0) {
    out = stdout;
  } else {
    out = fopen(A.outpath, "w");
    if (!out) {
      fprintf(stderr, "heli_sim: %s: cannot write: %s\n", A.outpath, strerror(errno));
      return EXIT_USAGE;
    }
  }
  setvbuf(out, stdio_buf, _IOFBF, sizeof stdio_buf);
  if (!rig_mode && !sc.sampled && sc.integrator == HELI_INTEGRATOR_RK4) {
    /* heli_cl_rk4 decides the side of t_s by the start of each step (a breakpoint at t_s): exact
     * only when t_s is on the time grid k*dt. Say so when it is not. */
    double q = sc.pc[HELI_PC_TS] / sc.dt;
    if (fabs(q - floor(q + 0.5)) > 1e-9 * (q > 1.0 ? q : 1.0))
      fprintf(stderr,
              "heli_sim: note: timing.ts = %.17g s is not a multiple of sim.dt = %.17g s: the RK4 step that "
              "contains t_s integrates the live psi to its end (an error of order dt there)\n",
              sc.pc[HELI_PC_TS], sc.dt);
  }
  fputs(HELI_CSV_HEADER, out);
  if (rig_mode) {
    for (i = 0; i < HELI_NZ; ++i) fprintf(out, ",%s_meas", heli_names_Z[i]);
    fputs(RIG_EXTRA_COLUMNS, out);
  }
  fputc('\n', out);
  if (rig_mode) rc = run_rig(out, &sc, &law, plan.T, plan.n, sc.decimate, &A.ro);
  else rc = sc.sampled ? run_sampled(out, &sc, &law, &plan, sc.decimate)
                       : (sc.integrator == HELI_INTEGRATOR_RK4 && !A.want_stats)
                             ? run_continuous(out, &sc, &law, &plan, sc.decimate)
                             : run_core(out, &sc, &law, sc.decimate, sc.integrator, A.want_stats);
  if (fflush(out) != 0 || ferror(out)) {
    fprintf(stderr, "heli_sim: %s: write error\n", A.outpath);
    rc = rc ? rc : EXIT_RUNTIME;
  }
  if (out != stdout && fclose(out) != 0) {
    fprintf(stderr, "heli_sim: %s: write error\n", A.outpath);
    rc = rc ? rc : EXIT_RUNTIME;
  }
  return rc;
}
