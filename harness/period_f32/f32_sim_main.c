/*
 * heli_f32_sim: the float32 law (continuous mode) or the float32 period (rig
 * mode) against the same double plant, or their float64 counterparts, as a
 * CSV trajectory (heli_f32_host.h). For the accuracy study of
 * docs/float32.md; not a rig program.
 *
 * Exit codes: 0 success, 1 the run failed (or the scenario was refused), 2 bad usage.
 */
#include <getopt.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "heli_api.h"
#include "heli_f32_host.h"
#include "heli_scenario.h"

static const char USAGE[] =
    "usage: heli_f32_sim [--mode continuous|rig] [--precision float32|float64] [--t-end S] [--decimate N]\n"
    "                    [-o FILE] SCENARIO\n"
    "       heli_f32_sim --dump-config FILE SCENARIO\n"
    "  --mode M        continuous: RK4 closed loop, the law in the given precision at every stage (default)\n"
    "                  rig: the rig-realistic run (sim backend), the whole period in the given precision\n"
    "  --precision P   float32 (default) or float64\n"
    "  --t-end S       end time, s (default: the scenario's sim.t_end)\n"
    "  --decimate N    a row every N-th step (default 10) and the last\n"
    "  -o, --output F  CSV file (default: standard output)\n"
    "  --dump-config F write the scenario's heli_period_f32_config (heli_f32_config_from_scenario) to F as\n"
    "                  its raw bytes (what a target's period is initialised with; harness/embedded's PIL\n"
    "                  reads it) and exit\n"
    "  -h, --help      this text\n"
    "Columns: t, z, the estimates, the clipped volts of the law at t (SI units).\n";

static int emit_csv(void *ctx, const double row[HELI_F32_NCOL]) {
  FILE *f = (FILE *)ctx;
  int i;
  for (i = 0; i < HELI_F32_NCOL; ++i)
    if (fprintf(f, i ? ",%.17g" : "%.17g", row[i]) < 0) return -1;
  return fputc('\n', f) == EOF ? -1 : 0;
}

/* --dump-config: the period's configuration of a scenario as the struct's bytes. Exit code as main's. */
static int dump_config(const char *scenario, const char *path) {
  static heli_scenario sc;
  heli_period_f32_config cfg;
  char msg[512];
  FILE *f;
  if (heli_scenario_load(scenario, &sc, msg, sizeof msg) != 0 ||
      heli_f32_config_from_scenario(&sc, &cfg, msg, sizeof msg) != 0) {
    fprintf(stderr, "heli_f32_sim: %s\n", msg);
    return 1;
  }
  f = fopen(path, "wb");
  if (!f) {
    fprintf(stderr, "heli_f32_sim: --dump-config %s: cannot open for writing\n", path);
    return 2;
  }
  if (fwrite(&cfg, sizeof cfg, 1, f) != 1 || fclose(f) != 0) {
    fprintf(stderr, "heli_f32_sim: --dump-config %s: write failed\n", path);
    return 1;
  }
  return 0;
}

static int usage_error(const char *what) {
  fprintf(stderr, "heli_f32_sim: %s\n%s", what, USAGE);
  return 2;
}

int main(int argc, char **argv) {
  static const struct option opts[] = {{"mode", required_argument, 0, 'm'},
                                       {"precision", required_argument, 0, 'p'},
                                       {"t-end", required_argument, 0, 't'},
                                       {"decimate", required_argument, 0, 'd'},
                                       {"output", required_argument, 0, 'o'},
                                       {"dump-config", required_argument, 0, 'c'},
                                       {"help", no_argument, 0, 'h'},
                                       {0, 0, 0, 0}};
  const char *mode = "continuous", *out_path = 0, *cfg_path = 0;
  int precision = 32, c, i, rc;
  double t_end = 0.0;
  long decimate = 10;
  char msg[512], *end;
  FILE *out;
  while ((c = getopt_long(argc, argv, "o:h", opts, 0)) != -1) {
    switch (c) {
      case 'm':
        if (strcmp(optarg, "continuous") != 0 && strcmp(optarg, "rig") != 0)
          return usage_error("--mode: must be continuous or rig");
        mode = optarg;
        break;
      case 'p':
        if (strcmp(optarg, "float32") == 0) precision = 32;
        else if (strcmp(optarg, "float64") == 0) precision = 64;
        else return usage_error("--precision: must be float32 or float64");
        break;
      case 't':
        t_end = strtod(optarg, &end);
        if (end == optarg || *end || !(t_end > 0.0)) return usage_error("--t-end: must be a number > 0");
        break;
      case 'd':
        decimate = strtol(optarg, &end, 10);
        if (end == optarg || *end || decimate < 1) return usage_error("--decimate: must be an integer >= 1");
        break;
      case 'o':
        out_path = optarg;
        break;
      case 'c':
        cfg_path = optarg;
        break;
      case 'h':
        fputs(USAGE, stdout);
        return 0;
      default:
        return usage_error("unknown option");
    }
  }
  if (optind != argc - 1) return usage_error("exactly one SCENARIO file expected");
  if (cfg_path) return dump_config(argv[optind], cfg_path);
  out = out_path ? fopen(out_path, "w") : stdout;
  if (!out) {
    fprintf(stderr, "heli_f32_sim: -o %s: cannot open for writing\n", out_path);
    return 2;
  }
  fputs("t", out);
  for (i = 0; i < HELI_NZ; ++i) fprintf(out, ",%s", heli_names_Z[i]);
  for (i = 0; i < HELI_NEST; ++i) fprintf(out, ",%s", heli_names_EST[i]);
  for (i = 0; i < HELI_NV; ++i) fprintf(out, ",%s", heli_names_V[i]);
  fputc('\n', out);
  rc = strcmp(mode, "rig") == 0
           ? heli_f32_run_rig(argv[optind], precision, t_end, decimate, emit_csv, out, msg, sizeof msg)
           : heli_f32_run_continuous(argv[optind], precision, t_end, decimate, emit_csv, out, msg, sizeof msg);
  if (out != stdout && fclose(out) != 0 && rc == 0) {
    fprintf(stderr, "heli_f32_sim: %s: write failed\n", out_path);
    return 1;
  }
  if (rc != 0) {
    fprintf(stderr, "heli_f32_sim: %s\n", msg);
    return 1;
  }
  return 0;
}
