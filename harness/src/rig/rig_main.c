/*
 * heli_rig: the real-time rig loop (harness/README-rig.md).
 *
 *   heli_rig [OPTION]... CONFIG     (every option: heli_rig --help; the table rig_opts)
 *
 * SAFETY: before the loop drives anything, the gain check (heli_limit.h):
 * the sampled loop at rig.sample_rate_hz with the rig's estimator (rig.estimator:
 * the velocity filter or the Kalman estimator) is
 * simulated once at the configured timing.ts over the run time (at least
 * t_s + 5 s); if that run is not carried (unstable tangent dynamics, or the
 * amplifier clip active on 1 % or more of the samples from t_s + 0.5 s on),
 * the limit is found by bisection and heli_rig refuses with exit 2, naming it.
 * It runs after the checks that fail fast (log writable, backend reachable)
 * and is abandoned at once on a stop signal (heli_rig_gate).
 * --allow-unsafe-gain runs anyway; the override is printed on stderr and
 * recorded in <log>.stats.json ("unsafe_gain_override": true, "gain_check").
 *
 * Exit codes: harness/include/heli_exit.h (heli_rig --help prints them; the
 * signals: harness/README-rig.md).
 */
#define _POSIX_C_SOURCE 200809L
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "heli_cli.h"
#include "heli_json_out.h"
#include "heli_limit.h"
#include "heli_rig.h"

static int parse_long(const char *s, long lo, long hi, long *out) {
  char *end;
  long v;
  errno = 0;
  v = strtol(s, &end, 10);
  if (errno || end == s || *end || v < lo || v > hi) return -1;
  *out = v;
  return 0;
}

/* ---- the start-up gain check (heli_rig_gate): called by heli_rig_run after
 * the log and the backend were opened, in a thread of its own. */
typedef struct {
  int allow_unsafe;
  int crc;                         /* heli_limit_check: 0 carried, 1 not, -1 error */
  double check_s;                  /* s: CPU wall time of the check */
  double sample_rate_hz;
  int sensing;                     /* HELI_LIMIT_SENSING_* of rig.estimator */
  heli_limit_check_result res;
  heli_scenario sc;                /* the checked copy (x0 moved to rest for quanser) */
} gain_gate;

static gain_gate gate_ctx; /* static: large struct off the stack */

static int gate_check(void *ctx, const heli_scenario *sc, int backend, double T, double run_time) {
  gain_gate *g = (gain_gate *)ctx;
  char cmsg[1024];
  struct timespec c0, c1;
  heli_limit_budget budget;
  g->sc = *sc;
  g->sample_rate_hz = sc->rig.sample_rate_hz;
  if (backend == HELI_BACKEND_QUANSER) {
    /* SAFETY: the real rig starts at rest at the rest angle (encoders zeroed there), not at the
     * scenario's z(0): check the gain along the run the rig will actually make. */
    g->sc.x0[HELI_Z_THETA] = g->sc.rig.theta_rest;
    g->sc.x0[HELI_Z_THETA_DOT] = 0.0;
    g->sc.x0[HELI_Z_PSI] = 0.0;
    g->sc.x0[HELI_Z_PSI_DOT] = 0.0;
    fprintf(stderr, "heli_rig: gain check from rest at the rest angle (%.4g deg), where the rig starts\n",
            g->sc.rig.theta_rest * 57.29577951308232);
  }
  fprintf(stderr, "heli_rig: gain check running (%.6g s at %.6g Hz)\n", run_time, 1.0 / T);
  clock_gettime(CLOCK_MONOTONIC, &c0);
  heli_limit_budget_init(&budget, NULL); /* bounded (heli_limit.h); a stop signal abandons the check thread */
  g->sensing = heli_limit_sensing_of(sc->rig.estimator); /* SAFETY: the check of what the loop runs */
  g->crc = heli_limit_check(&g->sc, T, run_time, g->sensing, &g->res, cmsg, sizeof cmsg, &budget);
  clock_gettime(CLOCK_MONOTONIC, &c1);
  g->check_s = (double)(c1.tv_sec - c0.tv_sec) + 1e-9 * (double)(c1.tv_nsec - c0.tv_nsec);
  if (heli_rig_stop_signal()) return g->crc < 0 ? -1 : g->crc; /* stopping anyway: no verdict to print */
  if (g->crc < 0) {
    fprintf(stderr, "heli_rig: %s\n", cmsg);
    return -1;
  }
  if (g->crc > 0 && !g->allow_unsafe) {
    fprintf(stderr, "heli_rig: refusing: %s\n", cmsg);
    return 1;
  }
  if (g->crc > 0)
    fprintf(stderr, "heli_rig: WARNING: unsafe gain override (--allow-unsafe-gain): %s\n", cmsg);
  else
    fprintf(stderr, "heli_rig: gain check: %s\n", cmsg);
  fprintf(stderr, "heli_rig: gain check took %.3f s (%d simulation%s)\n", g->check_s,
          1 + (g->res.searched ? g->res.limit.runs : 0), g->res.searched ? "s" : "");
  return 0;
}

/* "unsafe_gain_override" and "gain_check" of <log>.stats.json (null: the check did not finish). */
static void gate_stats(void *ctx, cJSON *root, int completed) {
  const gain_gate *g = (const gain_gate *)ctx;
  const heli_limit_run *r = &g->res.run;
  cJSON *o;
  cJSON_AddBoolToObject(root, "unsafe_gain_override", completed && g->crc > 0);
  if (!completed || !(o = cJSON_AddObjectToObject(root, "gain_check"))) {
    cJSON_AddNullToObject(root, "gain_check");
    return;
  }
  heli_json_add_number(o, "ts", r->ts);
  heli_json_add_number(o, "psi", r->psi);
  heli_json_add_number(o, "sample_rate_hz", g->sample_rate_hz);
  heli_json_add_string(o, "sensing", heli_limit_sensing_key(g->sensing));
  heli_json_add_int(o, "delay_samples", g->sc.rig.delay_samples); /* SAFETY: the delay the check analysed */
  cJSON_AddBoolToObject(o, "carried", r->carried);
  cJSON_AddBoolToObject(o, "diverged", r->diverged);
  heli_json_add_number(o, "lyapunov", r->lyapunov); /* inf when diverged: null */
  heli_json_add_number(o, "clip_fraction", r->clip_fraction);
  heli_json_add_number(o, "horizon_s", r->horizon);
  heli_json_add_number(o, "check_s", g->check_s);
  if (!g->res.searched) return;
  heli_json_add_number(o, "ts_max", g->res.limit.ts_max);
  heli_json_add_number(o, "psi_max", g->res.limit.psi_max);
  heli_json_add_number(o, "lyapunov_at_ts_max", g->res.limit.lyapunov_at);
  heli_json_add_number(o, "ts_unstable", g->res.limit.ts_unstable); /* inf: the whole bracket carried: null */
  heli_json_add_int(o, "search_runs", g->res.limit.runs);
}

static const heli_rig_gate gain_gate_ops = {gate_check, gate_stats, &gate_ctx};

/* ---- the command line (heli_cli.h): this table is the getopt_long table and the --help text ---- */
#define RIG_MAX_RUN_TIME_S 3600 /* --run-time's bound, s */

enum {
  OPT_LOG = 256,
  OPT_RUN_TIME,
  OPT_BACKEND,
  OPT_UDP_PORT,
  OPT_CARD,
  OPT_NO_REALTIME,
  OPT_ALLOW_UNSAFE,
#ifdef HELI_TEST_HOOKS
  OPT_INJECT_NAN, /* TEST ONLY */
#endif
};

static const heli_cli_option rig_opts[] = {
    {"log", OPT_LOG, HELI_CLI_ARG, "FILE",
     "the log CSV (HELI_CSV_HEADER columns, then the rig's) and FILE.stats.json (default: no log)", 0},
    {"run-time", OPT_RUN_TIME, HELI_CLI_ARG, "S", "run time in s, (0, " HELI_CLI_STR(RIG_MAX_RUN_TIME_S) "] (default: rig.run_time_s)", 0},
    {"backend", OPT_BACKEND, HELI_CLI_ARG, "B",
     "sim, udp (heli_plant_server on 127.0.0.1) or quanser (only when built with the Quanser SDK) "
     "(default: rig.backend)",
     0},
    {"udp-port", OPT_UDP_PORT, HELI_CLI_ARG, "P", "udp backend: the server's port, 1..65535 (default: rig.udp_port)",
     0},
    {"card", OPT_CARD, HELI_CLI_ARG, "TYPE[:ID]", "quanser backend: the HIL board (default: io_quanser.c's, the first Q8-USB)", 0},
    {"no-realtime", OPT_NO_REALTIME, HELI_CLI_FLAG, NULL,
     "skip mlockall and SCHED_FIFO (default: rig.lock_memory, rig.realtime)", 0},
    {"allow-unsafe-gain", OPT_ALLOW_UNSAFE, HELI_CLI_FLAG, NULL,
     "SAFETY override: run even if rig.sample_rate_hz does not carry the held psi of timing.ts (refused "
     "otherwise, exit 2); printed on stderr and recorded in FILE.stats.json",
     0},
#ifdef HELI_TEST_HOOKS /* TEST ONLY: compiled only with HELI_TEST_HOOKS (never the rig build) */
    {"inject-nan", OPT_INJECT_NAN, HELI_CLI_ARG, "K",
     "the pitch reading of the first period at or after K (an overrun may skip K itself) is replaced by "
     "NaN, once (must safe-stop, exit 1); also the environment HELI_RIG_INJECT_STALL=K:MS (every period "
     "from K on sleeps MS ms: an overrun streak)",
     HELI_CLI_TEST_HOOK},
#endif
};

static const heli_cli_spec rig_spec = {
    "heli_rig", "[OPTION]... CONFIG",
    "The real-time rig loop on the scenario file CONFIG (harness/README-rig.md). SAFETY: before any "
    "period runs, the gain check (heli_limit.h) refuses a timing.ts the sample rate does not carry; every "
    "end of the run (run time, fault, stop signal) writes 0 V last. The options override CONFIG's values.",
    rig_opts, (int)(sizeof rig_opts / sizeof rig_opts[0])};

/* A bad option value: "heli_rig: --NAME: expected WHAT, got 'VAL'" on stderr; returns HELI_RIG_EXIT_USAGE. */
static int bad_value(const char *name, const char *what, const char *val) {
  fprintf(stderr, "heli_rig: --%s: expected %s, got '%s'\n", name, what, val);
  return HELI_RIG_EXIT_USAGE;
}

/* One option (its value val) into opt; 0, or HELI_RIG_EXIT_USAGE with the message printed. */
static int parse_option(int id, const char *val, heli_rig_options *opt) {
  static char card_buf[128];
  long v;
  switch (id) {
    case OPT_LOG:
      opt->log_path = val;
      break;
    case OPT_RUN_TIME: {
      char *end;
      double d = strtod(val, &end);
      if (end == val || *end || !isfinite(d) || d <= 0.0 || d > RIG_MAX_RUN_TIME_S)
        return bad_value("run-time", "seconds in (0, " HELI_CLI_STR(RIG_MAX_RUN_TIME_S) "]", val);
      opt->run_time = d;
      break;
    }
    case OPT_BACKEND:
      if (!strcmp(val, "sim")) opt->backend = HELI_BACKEND_SIM;
      else if (!strcmp(val, "udp")) opt->backend = HELI_BACKEND_UDP;
      else if (!strcmp(val, "quanser")) opt->backend = HELI_BACKEND_QUANSER;
      else return bad_value("backend", "sim, udp or quanser", val);
      break;
    case OPT_UDP_PORT:
      if (parse_long(val, 1, 65535, &v)) return bad_value("udp-port", "1..65535", val);
      opt->udp_port = (int)v;
      break;
#ifdef HELI_TEST_HOOKS /* TEST ONLY */
    case OPT_INJECT_NAN:
      if (parse_long(val, 0, 1000000000L, &v)) return bad_value("inject-nan", "a period index >= 0", val);
      opt->inject_nan = v;
      break;
#endif
    case OPT_CARD: {
      char *c;
      if (snprintf(card_buf, sizeof card_buf, "%s", val) >= (int)sizeof card_buf)
        return bad_value("card", "TYPE[:ID] of fewer than 128 characters", val);
      c = strchr(card_buf, ':');
      if (c) {
        *c = '\0';
        opt->card_id = c + 1;
      }
      opt->card_type = card_buf;
      break;
    }
    case OPT_NO_REALTIME:
      opt->no_realtime = 1;
      break;
    case OPT_ALLOW_UNSAFE:
      gate_ctx.allow_unsafe = 1;
      break;
    default: /* an id in rig_opts without a case: a programming error */
      fprintf(stderr, "heli_rig: internal error: option %d not handled\n", id);
      return HELI_RIG_EXIT_USAGE;
  }
  return 0;
}

/* The command line into opt. Returns -1 to go on, or the exit code (0 for --help). */
static int parse_args(int argc, char **argv, heli_rig_options *opt) {
  heli_cli c;
  int id, rc;
  heli_cli_init(&c, &rig_spec, argc, argv);
  while ((id = heli_cli_next(&c)) != HELI_CLI_DONE) {
    if (id == HELI_CLI_EXIT) return c.status;
    if (id == HELI_CLI_OPERAND) {
      if (opt->config) return heli_cli_usage_error(&c, "more than one CONFIG given ('%s', '%s')", opt->config, c.arg);
      opt->config = c.arg;
    } else if ((rc = parse_option(id, c.arg, opt)) != 0) {
      return rc;
    }
  }
  if (!opt->config) return heli_cli_usage_error(&c, "missing operand CONFIG");
  return -1;
}

int main(int argc, char **argv) {
  heli_rig_options opt;
  heli_rig_result res;
  int rc;
  heli_rig_guard_std_fds();   /* a closed stderr must not become the log's fd */
  heli_rig_install_signals(); /* SAFETY: before the start-up checks, so no signal is lost */
  memset(&opt, 0, sizeof opt);
  memset(&gate_ctx, 0, sizeof gate_ctx);
  opt.run_time = -1.0;
  opt.backend = -1;
  opt.udp_port = -1;
#ifdef HELI_TEST_HOOKS
  opt.inject_nan = -1; /* TEST ONLY */
#endif
  if ((rc = parse_args(argc, argv, &opt)) >= 0) return rc;
  opt.gate = &gain_gate_ops; /* SAFETY: heli_rig_run runs it after the fail-fast checks, before the loop */
  return heli_rig_run(&opt, &res);
}
