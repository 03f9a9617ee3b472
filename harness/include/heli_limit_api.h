/*
 * The limit tool (heli_sim --limit) as a library call, for foreign-function
 * callers (heli_ptc.api.limit through libheli_simulate.so): the scenario as
 * JSON text, read by the C reader (heli_scenario_parse: the same checks and
 * messages as heli_sim's), then heli_limit_search at T = 1 / rig.sample_rate_hz
 * with the defaults of heli_limit.h (HELI_LIMIT_T_AFTER, HELI_LIMIT_TOL,
 * horizon from sim.t_end), exactly as heli_sim --limit --sensing S computes it
 * (the rate is the scenario's key, so its range is the schema's; the delay is
 * the scenario's rig.delay_samples, as heli_sim without --delay).
 *
 * Thread-safe: no static state (every buffer on the caller's or the callee's
 * stack; the JSON reader's tree is allocated and freed inside the call).
 * Not for the rig loop: it allocates (once, while parsing).
 */
#ifndef HELI_LIMIT_API_H
#define HELI_LIMIT_API_H

#include <stddef.h>

#include "heli_limit.h"

enum { HELI_LIMIT_API_OK = 0, HELI_LIMIT_API_ERR_INPUT = 2, HELI_LIMIT_API_ERR_RUNTIME = 1 };

/* The latest carried t_s at the scenario's rig.sample_rate_hz with sensing HELI_LIMIT_SENSING_*.
 * max_seconds > 0 lowers the wall-time backstop of the budget (0: HELI_LIMIT_MAX_SECONDS).
 * Returns HELI_LIMIT_API_OK; HELI_LIMIT_API_ERR_INPUT for an invalid scenario or argument (msg: the reader's
 * message, starting with the key, or the argument's name); HELI_LIMIT_API_ERR_RUNTIME when the search fails
 * (budget exhausted, a generated function failed; msg says which). */
int heli_limit_json(const char *scenario_json, int sensing, double max_seconds,
                    heli_limit_result *out, char *msg, size_t len);

/* Layout facts for a foreign-function caller: 0 sizeof(heli_limit_result), 1 HELI_LIMIT_SENSING_IDEAL,
 * 2 HELI_LIMIT_SENSING_FILTER, 3 HELI_LIMIT_SENSING_KALMAN; -1 otherwise. */
long heli_limit_abi(int what);

#endif /* HELI_LIMIT_API_H */
