/*
 * JSON output of the rig programs (heli_rig's <log>.stats.json,
 * heli_plant_server --report), through cJSON.
 *
 * Numbers: a finite double is written as the shortest text that reads back
 * as exactly that double (heli_fmt_repr, Python's repr: "0.001", "10.0",
 * "1e+300"); a NON-FINITE value (inf, -inf, nan) is written as null, never as
 * a bare inf/nan (not JSON). Strings are escaped by cJSON.
 */
#ifndef HELI_JSON_OUT_H
#define HELI_JSON_OUT_H

#include <stddef.h>

#include <cjson/cJSON.h>

/* Add name: x (null when x is not finite). Returns 0, or -1 if cJSON failed. */
int heli_json_add_number(cJSON *obj, const char *name, double x);

/* Add name: v (an integer). */
int heli_json_add_int(cJSON *obj, const char *name, long v);

/* Add name: [x0, x1, ...] (each as heli_json_add_number). */
int heli_json_add_numbers(cJSON *obj, const char *name, const double *x, int n);

/* Add name: "s", or null when s is NULL. */
int heli_json_add_string(cJSON *obj, const char *name, const char *s);

/* Print obj (into a static buffer: no allocation) and write it to path
 * atomically: path.tmp is written, then renamed, so a reader never sees half
 * a file. Returns 0, or -1 with the reason in err. Not thread-safe. */
int heli_json_write_file(const char *path, const cJSON *obj, char *err, size_t errlen);

#endif /* HELI_JSON_OUT_H */
