/*
 * libFuzzer target: the scenario reader heli_scenario_parse (harness/src/scenario.c),
 * the parser of every scenario file the tools and the rig read (outside input).
 *
 * Properties checked beyond "no sanitizer report": the error message is a
 * NUL-terminated string inside its buffer; an accepted scenario has finite
 * vectors, a positive sample rate and dt, and ts < tp handled by the caller
 * (not asserted here: heli_law_init owns that check).
 */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "heli_scenario.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

static heli_scenario sc;

static void check_finite(const double *v, int n, const char *what) {
  int i;
  for (i = 0; i < n; ++i)
    if (!isfinite(v[i])) {
      fprintf(stderr, "fuzz_scenario: accepted a scenario with non-finite %s[%d]\n", what, i);
      abort();
    }
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
  char err[512];
  char *text = malloc(size + 1); /* exact size: ASan sees any read past the NUL */
  if (!text) return 0;
  memcpy(text, data, size);
  text[size] = '\0';
  memset(err, 'x', sizeof err);
  if (heli_scenario_parse(text, &sc, err, sizeof err) == 0) {
    check_finite(sc.refp, HELI_NREFP, "refp");
    check_finite(sc.pc, HELI_NPC, "pc");
    check_finite(sc.pp, HELI_NPP, "pp");
    check_finite(sc.x0, HELI_NX, "x0");
    if (!(sc.dt > 0.0) || !(sc.t_end > 0.0) || !(sc.rig.sample_rate_hz > 0.0)) {
      fprintf(stderr, "fuzz_scenario: accepted dt %g, t_end %g, sample rate %g\n", sc.dt, sc.t_end,
              sc.rig.sample_rate_hz);
      abort();
    }
  } else if (memchr(err, '\0', sizeof err) == NULL || err[0] == '\0') {
    fprintf(stderr, "fuzz_scenario: rejected without a NUL-terminated message\n");
    abort();
  }
  free(text);
  return 0;
}
