/*
 * heli_rig: the real-time rig loop (harness/README-rig.md).
 *
 *   heli_rig CONFIG [--log out.csv] [--run-time S] [--backend sim|udp|quanser]
 *                   [--udp-port P] [--card TYPE[:ID]] [--no-realtime]
 *                   [--inject-nan K]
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

#include "heli_rig.h"

static void usage(void) {
  fprintf(stderr,
          "usage: heli_rig CONFIG [--log out.csv] [--run-time S] [--backend sim|udp|quanser] [--udp-port P]\n"
          "                [--card TYPE[:ID]] [--no-realtime] [--inject-nan K]\n"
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

int main(int argc, char **argv) {
  static char card_buf[128];
  heli_rig_options opt;
  heli_rig_result res;
  int i;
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
  return heli_rig_run(&opt, &res);
}
