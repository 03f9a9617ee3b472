/*
 * heli_rig: the real-time rig loop (harness/README-rig.md).
 *
 *   heli_rig CONFIG [--log out.csv] [--run-time S] [--backend sim|udp|quanser]
 *                   [--udp-port P] [--card TYPE[:ID]] [--no-realtime]
 *                   [--inject-nan K] [--allow-unsafe-gain]
 *
 * SAFETY: before anything is opened or driven, the gain check (heli_limit.h):
 * the sampled loop at rig.sample_rate_hz with the rig's velocity filter is
 * simulated once at the configured timing.ts over the run time (at least
 * t_s + 5 s); if that run is not carried (unstable tangent dynamics, or the
 * amplifier clip active on 1 % or more of the samples from t_s + 0.5 s on),
 * the limit is found by bisection and heli_rig refuses with exit 2, naming it.
 * --allow-unsafe-gain runs anyway; the override is printed on stderr and
 * recorded in <log>.stats.json ("unsafe_gain_override": true, "gain_check").
 *
 * Exit codes: 0 run time reached; 1 a fault ended the run (safe stop done);
 * 2 bad command line or configuration (nothing started); 128 + N stopped by
 * signal N (130 SIGINT, 143 SIGTERM, 129 SIGHUP; safe stop done).
 */
#define _POSIX_C_SOURCE 200809L
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "heli_limit.h"
#include "heli_rig.h"

static void usage(void) {
  fprintf(stderr,
          "usage: heli_rig CONFIG [--log out.csv] [--run-time S] [--backend sim|udp|quanser] [--udp-port P]\n"
          "                [--card TYPE[:ID]] [--no-realtime] [--inject-nan K] [--allow-unsafe-gain]\n"
          "  --allow-unsafe-gain  run even if rig.sample_rate_hz does not carry the held psi of timing.ts\n"
          "                       (refused otherwise, exit 2; the override is logged)\n"
          "  --inject-nan K   TEST HOOK: the pitch reading of period K is replaced by NaN (must safe-stop)\n");
}

static int parse_long(const char *s, long lo, long hi, long *out) {
  char *end;
  long v;
  errno = 0;
  v = strtol(s, &end, 10);
  if (errno || end == s || *end || v < lo || v > hi) return -1;
  *out = v;
  return 0;
}

static heli_scenario check_sc;           /* static: large struct off the stack */
static heli_limit_check_result check_res;
static char stats_buf[1 << 16];

/* Add the gain check to <log>.stats.json (written by heli_rig_run): the
 * fields go before the closing brace. */
static void stats_append(const char *log_path, int override, double cpu_s) {
  char path[1024];
  FILE *f;
  size_t n;
  char *end;
  const heli_limit_run *r = &check_res.run;
  snprintf(path, sizeof path, "%s.stats.json", log_path);
  f = fopen(path, "r");
  if (!f) return;
  n = fread(stats_buf, 1, sizeof stats_buf - 1, f);
  fclose(f);
  stats_buf[n] = '\0';
  end = strrchr(stats_buf, '}');
  if (!end) return;
  while (end > stats_buf && (end[-1] == '\n' || end[-1] == ' ')) --end;
  *end = '\0';
  f = fopen(path, "w");
  if (!f) return;
  fprintf(f, "%s,\n  \"unsafe_gain_override\": %s,\n  \"gain_check\": {\"ts\": %.17g, \"psi\": %.17g, "
             "\"sample_rate_hz\": %.17g, \"sensing\": \"filter\", \"carried\": %s, \"lyapunov\": %.9g, "
             "\"clip_fraction\": %.9g, \"horizon_s\": %.9g, \"check_s\": %.6g",
          stats_buf, override ? "true" : "false", r->ts, r->psi, check_sc.rig.sample_rate_hz,
          r->carried ? "true" : "false", isfinite(r->lyapunov) ? r->lyapunov : 1e300, r->clip_fraction, r->horizon,
          cpu_s);
  if (check_res.searched)
    fprintf(f, ", \"ts_max\": %.17g, \"psi_max\": %.17g", check_res.limit.ts_max, check_res.limit.psi_max);
  fputs("}\n}\n", f);
  fclose(f);
}

int main(int argc, char **argv) {
  static char card_buf[128];
  char err[512], cmsg[1024];
  int allow_unsafe = 0, crc = 0, rc;
  double check_s = 0.0;
  heli_rig_options opt;
  heli_rig_result res;
  int i;
  heli_rig_install_signals(); /* SAFETY: before the start-up checks, so no signal is lost */
  memset(&opt, 0, sizeof opt);
  opt.run_time = -1.0;
  opt.backend = -1;
  opt.udp_port = -1;
  opt.inject_nan = -1;
  for (i = 1; i < argc; ++i) {
    const char *a = argv[i];
    int has = i + 1 < argc;
    long v;
    if (!strcmp(a, "-h") || !strcmp(a, "--help")) {
      usage();
      return 0;
    } else if (!strcmp(a, "--log") && has) {
      opt.log_path = argv[++i];
    } else if (!strcmp(a, "--run-time") && has) {
      char *end;
      double d = strtod(argv[++i], &end);
      if (end == argv[i] || *end || !isfinite(d) || d <= 0.0 || d > 3600.0) {
        fprintf(stderr, "heli_rig: --run-time: expected seconds in (0, 3600], got '%s'\n", argv[i]);
        return HELI_RIG_EXIT_USAGE;
      }
      opt.run_time = d;
    } else if (!strcmp(a, "--backend") && has) {
      const char *b = argv[++i];
      if (!strcmp(b, "sim")) opt.backend = HELI_BACKEND_SIM;
      else if (!strcmp(b, "udp")) opt.backend = HELI_BACKEND_UDP;
      else if (!strcmp(b, "quanser")) opt.backend = HELI_BACKEND_QUANSER;
      else {
        fprintf(stderr, "heli_rig: --backend: expected sim, udp or quanser, got '%s'\n", b);
        return HELI_RIG_EXIT_USAGE;
      }
    } else if (!strcmp(a, "--udp-port") && has) {
      if (parse_long(argv[++i], 1, 65535, &v)) {
        fprintf(stderr, "heli_rig: --udp-port: expected 1..65535, got '%s'\n", argv[i]);
        return HELI_RIG_EXIT_USAGE;
      }
      opt.udp_port = (int)v;
    } else if (!strcmp(a, "--inject-nan") && has) {
      if (parse_long(argv[++i], 0, 1000000000L, &v)) {
        fprintf(stderr, "heli_rig: --inject-nan: expected a period index >= 0, got '%s'\n", argv[i]);
        return HELI_RIG_EXIT_USAGE;
      }
      opt.inject_nan = v;
    } else if (!strcmp(a, "--card") && has) {
      char *c;
      snprintf(card_buf, sizeof card_buf, "%s", argv[++i]);
      c = strchr(card_buf, ':');
      if (c) {
        *c = '\0';
        opt.card_id = c + 1;
      }
      opt.card_type = card_buf;
    } else if (!strcmp(a, "--no-realtime")) {
      opt.no_realtime = 1;
    } else if (!strcmp(a, "--allow-unsafe-gain")) {
      allow_unsafe = 1;
    } else if (a[0] == '-' || opt.config) {
      fprintf(stderr, "heli_rig: unexpected argument '%s'\n", a);
      usage();
      return HELI_RIG_EXIT_USAGE;
    } else {
      opt.config = a;
    }
  }
  if (!opt.config) {
    usage();
    return HELI_RIG_EXIT_USAGE;
  }
  /* SAFETY: the gain check, before any backend is opened or motor driven.
   * A configuration the reader rejects is left to heli_rig_run (same message). */
  if (heli_scenario_load(opt.config, &check_sc, err, sizeof err) == 0) {
    struct timespec c0, c1;
    heli_limit_budget budget;
    double T = 1.0 / check_sc.rig.sample_rate_hz;
    double run_time = opt.run_time >= 0.0 ? opt.run_time : check_sc.rig.run_time_s;
    int backend = opt.backend >= 0 ? opt.backend : check_sc.rig.backend;
    if (backend == HELI_BACKEND_QUANSER) {
      /* SAFETY: the real rig starts at rest at the rest angle (encoders zeroed there), not at the
       * scenario's z(0): check the gain along the run the rig will actually make. */
      check_sc.x0[HELI_Z_THETA] = check_sc.rig.theta_rest;
      check_sc.x0[HELI_Z_THETA_DOT] = 0.0;
      check_sc.x0[HELI_Z_PSI] = 0.0;
      check_sc.x0[HELI_Z_PSI_DOT] = 0.0;
      fprintf(stderr, "heli_rig: gain check from rest at the rest angle (%.4g deg), where the rig starts\n",
              check_sc.rig.theta_rest * 57.29577951308232);
    }
    clock_gettime(CLOCK_MONOTONIC, &c0);
    heli_limit_budget_init(&budget, NULL);
    crc = heli_limit_check(&check_sc, T, run_time, HELI_LIMIT_SENSING_FILTER, &check_res, cmsg, sizeof cmsg, &budget);
    clock_gettime(CLOCK_MONOTONIC, &c1);
    check_s = (double)(c1.tv_sec - c0.tv_sec) + 1e-9 * (double)(c1.tv_nsec - c0.tv_nsec);
    if (crc < 0) {
      fprintf(stderr, "heli_rig: %s\n", cmsg);
      return HELI_RIG_EXIT_USAGE;
    }
    if (crc > 0 && !allow_unsafe) {
      fprintf(stderr, "heli_rig: refusing: %s\n", cmsg);
      return HELI_RIG_EXIT_USAGE;
    }
    if (crc > 0)
      fprintf(stderr, "heli_rig: WARNING: unsafe gain override (--allow-unsafe-gain): %s\n", cmsg);
    else
      fprintf(stderr, "heli_rig: gain check: %s\n", cmsg);
    fprintf(stderr, "heli_rig: gain check took %.3f s (%d simulation%s)\n", check_s,
            1 + (check_res.searched ? check_res.limit.runs : 0), check_res.searched ? "s" : "");
  }
  rc = heli_rig_run(&opt, &res);
  if (opt.log_path && rc != HELI_RIG_EXIT_USAGE) stats_append(opt.log_path, crc > 0, check_s);
  return rc;
}
