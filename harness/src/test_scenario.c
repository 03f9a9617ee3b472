/*
 * heli_test_scenario PAPER.json: the C reader on the default scenario gives
 * vectors bit-identical to the ones Python computed (heli_default_* of
 * generated/heli_default_scenario.h), and heli_scenario_parse rejects bad text with a
 * message naming the key; the law refuses non-finite input and leaves 0 V.
 * Exit 0 when every check passes (exit codes: heli_exit.h; --help).
 *
 * heli_test_scenario --repr X...: print heli_fmt_repr of each number (one a
 * line), compared with Python's repr by tests/test_scenario_c.py.
 *
 * heli_test_scenario --batch: read scenario file names from standard input,
 * one a line; for each, print one line: "err MESSAGE" (heli_scenario_load's
 * message) or "ok" and the bits of refp, pc, pp, x0, t_end, dt as 16 hex
 * digits each, then sampled and decimate (tests/test_reader_agreement.py).
 */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "common.h"
#include "heli_cli.h"

#include "heli_law.h"
#include "heli_default_scenario.h"
#include "heli_params.h"
#include "heli_scenario.h"

static int failures = 0;

static void same(const char *what, const double *a, const double *b, int n) {
  int i;
  for (i = 0; i < n; ++i) {
    if (memcmp(&a[i], &b[i], sizeof(double)) != 0) {
      printf("FAIL %s[%d]: C %.17g, Python %.17g\n", what, i, a[i], b[i]);
      ++failures;
    }
  }
}

static void rejects(const char *json, const char *prefix) {
  static heli_scenario sc;
  char err[512];
  if (heli_scenario_parse(json, &sc, err, sizeof err) == 0) {
    printf("FAIL accepted: %s\n", json);
    ++failures;
  } else if (strncmp(err, prefix, strlen(prefix)) != 0) {
    printf("FAIL message '%s' does not start with '%s'\n", err, prefix);
    ++failures;
  }
}

static void print_bits(const double *x, int n) {
  int i;
  for (i = 0; i < n; ++i) {
    uint64_t u;
    memcpy(&u, &x[i], sizeof u);
    printf(" %016llx", (unsigned long long)u);
  }
}

static int batch(void) {
  static heli_scenario sc;
  char path[4096], err[512];
  while (fgets(path, sizeof path, stdin)) {
    size_t len = strlen(path);
    if (len > 0 && path[len - 1] == '\n') path[--len] = '\0';
    if (heli_scenario_load(path, &sc, err, sizeof err) != 0) {
      printf("err %s\n", err);
      continue;
    }
    printf("ok");
    print_bits(sc.refp, HELI_NREFP);
    print_bits(sc.pc, HELI_NPC);
    print_bits(sc.pp, HELI_NPP);
    print_bits(sc.x0, HELI_NX);
    print_bits(sc.pp_true, HELI_NPP);
    print_bits(&sc.t_end, 1);
    print_bits(&sc.dt, 1);
    printf(" %d %ld\n", sc.sampled, sc.decimate);
  }
  return 0;
}

/* the command line (heli_cli.h) */
enum { OPT_REPR = 256, OPT_BATCH };

static const heli_cli_option ts_opts[] = {
    {"repr", OPT_REPR, HELI_CLI_FLAG, NULL,
     "print heli_fmt_repr of each following argument (every one a number, also one starting with '-'), "
     "one a line, and exit",
     0},
    {"batch", OPT_BATCH, HELI_CLI_FLAG, NULL,
     "read scenario file names from standard input, one a line; print \"err MESSAGE\" or \"ok\" and the "
     "vectors' bits for each, and exit",
     0},
};

static const heli_cli_spec ts_spec = {
    "heli_test_scenario", "SCENARIO.json | --repr X... | --batch",
    "Test program of the C scenario reader. With SCENARIO.json (the default scenario, scenarios/paper.json): "
    "the C reader gives vectors bit-identical to Python's (generated/heli_default_scenario.h), bad text is "
    "rejected with a message naming the key, the law refuses non-finite input and leaves 0 V; prints ok "
    "or FAILED.",
    ts_opts, (int)(sizeof ts_opts / sizeof ts_opts[0])};

static int print_reprs(char **x, int n) {
  int i;
  for (i = 0; i < n; ++i) {
    char buf[64];
    heli_fmt_repr(buf, sizeof buf, strtod(x[i], NULL));
    printf("%s\n", buf);
  }
  return fflush(stdout) == 0 ? HELI_EXIT_OK : HELI_EXIT_FAILURE;
}

/* The mode (OPT_REPR, OPT_BATCH, or HELI_CLI_OPERAND with *path set), or HELI_CLI_EXIT with *status set. */
static int parse_args(int argc, char **argv, const char **path, int *first, int *status) {
  heli_cli c;
  int id, mode = 0;
  *path = NULL;
  heli_cli_init(&c, &ts_spec, argc, argv);
  while ((id = heli_cli_next(&c)) != HELI_CLI_DONE) {
    if (id == HELI_CLI_EXIT) {
      *status = c.status;
      return HELI_CLI_EXIT;
    }
    if (mode || *path) {
      *status = heli_cli_usage_error(&c, "give one of SCENARIO.json, --repr X... or --batch");
      return HELI_CLI_EXIT;
    }
    if (id == HELI_CLI_OPERAND) {
      *path = c.arg;
      continue;
    }
    mode = id;
    if (id == OPT_REPR) { /* every remaining argument is a number */
      *first = heli_cli_remaining(&c);
      return OPT_REPR;
    }
  }
  if (!mode && !*path) {
    *status = heli_cli_usage_error(&c, "give one of SCENARIO.json, --repr X... or --batch");
    return HELI_CLI_EXIT;
  }
  return mode ? mode : HELI_CLI_OPERAND;
}

/* The checks on the default scenario file at path; the exit status. */
static int check_default(const char *path) {
  static heli_scenario sc;
  static heli_law law;
  char err[512];
  double t_end = HELI_DEFAULT_T_END, dt = HELI_DEFAULT_DT;
  if (heli_scenario_load(path, &sc, err, sizeof err) != 0) {
    printf("FAIL load: %s\n", err);
    return HELI_EXIT_FAILURE;
  }
  same("refp", sc.refp, heli_default_refp, HELI_NREFP);
  same("pc", sc.pc, heli_default_pc, HELI_NPC);
  same("pp", sc.pp, heli_default_pp, HELI_NPP);
  same("x0", sc.x0, heli_default_x0, HELI_NX);
  same("t_end", &sc.t_end, &t_end, 1);
  same("dt", &sc.dt, &dt, 1);
  if (heli_law_init(&law, &sc, err, sizeof err) != HELI_LAW_OK) {
    printf("FAIL law init: %s\n", err);
    ++failures;
  }
  {
    /* SAFETY path: NaN in, error out, zero volts left in law.v */
    double z[HELI_NZ];
    int rc;
    memcpy(z, sc.x0, sizeof z);
    if (heli_law_step(&law, 0.0, z) != HELI_LAW_OK || law.out.v[HELI_V_V_P] == 0.0) {
      printf("FAIL law step at x0\n");
      ++failures;
    }
    z[HELI_Z_PSI_DOT] = NAN;
    rc = heli_law_step(&law, 0.0, z);
    if (rc != HELI_LAW_ERR_NONFINITE_INPUT || law.out.v[HELI_V_V_P] != 0.0 || law.out.v[HELI_V_V_Y] != 0.0) {
      printf("FAIL NaN input: rc %d, v = (%g, %g)\n", rc, law.out.v[HELI_V_V_P], law.out.v[HELI_V_V_Y]);
      ++failures;
    }
    z[HELI_Z_PSI_DOT] = 0.0;
    if (heli_law_step(&law, INFINITY, z) != HELI_LAW_ERR_NONFINITE_INPUT) {
      printf("FAIL infinite t accepted\n");
      ++failures;
    }
    law.in.est[HELI_EST_RHO1] = NAN;
    if (heli_law_step(&law, 0.0, z) != HELI_LAW_ERR_NONFINITE_INPUT) {
      printf("FAIL NaN estimate accepted\n");
      ++failures;
    }
    sc.pc[HELI_PC_TS] = sc.pc[HELI_PC_TP];
    if (heli_law_init(&law, &sc, err, sizeof err) != HELI_LAW_ERR_PARAMS) {
      printf("FAIL law init accepted ts = tp\n");
      ++failures;
    }
  }
  rejects("", "scenario: invalid JSON");
  rejects("[]", "scenario: the top level must be a JSON object");
  rejects("{}", "schema: required key is missing");
  rejects("{\"schema\": \"heli-scenario/1\", \"bogus\": 1}", "bogus: unknown key");
  rejects("{\"schema\": \"heli-scenario/1\", \"plant\": {}}", "plant: empty section");
  rejects("{\"schema\": 1}", "schema: expected one of heli-scenario/1");
  rejects("{\"schema\": \"heli-scenario/1\", \"x\": +1}", "scenario: invalid JSON at line 1 column 36");
  printf("%s\n", failures ? "FAILED" : "ok");
  return failures ? HELI_EXIT_FAILURE : HELI_EXIT_OK;
}

int main(int argc, char **argv) {
  const char *path;
  int first = argc, status = HELI_EXIT_USAGE;
  switch (parse_args(argc, argv, &path, &first, &status)) {
    case HELI_CLI_EXIT: return status;
    case OPT_REPR: return print_reprs(argv + first, argc - first);
    case OPT_BATCH: return batch();
    default: return check_default(path);
  }
}
