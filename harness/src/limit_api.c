/* The limit tool as a library call: see heli_limit_api.h. */
#include "heli_limit_api.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "heli_scenario.h"

int heli_limit_json(const char *scenario_json, int sensing, double max_seconds,
                    heli_limit_result *out, char *msg, size_t len) {
  heli_scenario sc;
  heli_limit_budget budget;
  char err[512];
  int rc;
  if (msg && len) msg[0] = '\0';
  if (!out) {
    if (msg) snprintf(msg, len, "out: NULL");
    return HELI_LIMIT_API_ERR_INPUT;
  }
  memset(out, 0, sizeof *out);
  if (!scenario_json) {
    if (msg) snprintf(msg, len, "scenario_json: NULL");
    return HELI_LIMIT_API_ERR_INPUT;
  }
  if (sensing != HELI_LIMIT_SENSING_IDEAL && sensing != HELI_LIMIT_SENSING_FILTER &&
      sensing != HELI_LIMIT_SENSING_KALMAN) {
    if (msg)
      snprintf(msg, len, "sensing: must be %d (ideal), %d (filter) or %d (kalman), got %d", HELI_LIMIT_SENSING_IDEAL,
               HELI_LIMIT_SENSING_FILTER, HELI_LIMIT_SENSING_KALMAN, sensing);
    return HELI_LIMIT_API_ERR_INPUT;
  }
  if (!(isfinite(max_seconds) && max_seconds >= 0.0)) {
    if (msg) snprintf(msg, len, "max_seconds: must be finite and >= 0, got %.17g", max_seconds);
    return HELI_LIMIT_API_ERR_INPUT;
  }
  if (heli_scenario_parse(scenario_json, &sc, err, sizeof err) != 0) {
    if (msg) snprintf(msg, len, "%s", err);
    return HELI_LIMIT_API_ERR_INPUT;
  }
  heli_limit_budget_init(&budget, NULL);
  if (max_seconds > 0.0 && max_seconds < budget.max_seconds) budget.max_seconds = max_seconds;
  rc = heli_limit_search(&sc, 1.0 / sc.rig.sample_rate_hz, sc.t_end, HELI_LIMIT_T_AFTER, HELI_LIMIT_TOL, sensing,
                         out, &budget);
  if (rc != 0) {
    if (msg) snprintf(msg, len, "limit search: %s", heli_limit_strerror(rc));
    return HELI_LIMIT_API_ERR_RUNTIME;
  }
  return HELI_LIMIT_API_OK;
}

long heli_limit_abi(int what) {
  switch (what) {
    case 0:
      return (long)sizeof(heli_limit_result);
    case 1:
      return HELI_LIMIT_SENSING_IDEAL;
    case 2:
      return HELI_LIMIT_SENSING_FILTER;
    case 3:
      return HELI_LIMIT_SENSING_KALMAN;
    default:
      return -1;
  }
}
