/*
 * Small helpers shared by the harness sources: layout ties between the
 * harness's arrays and the generated heli_layout.h, finite checks, number
 * formatting for messages and JSON, and the trajectory CSV row.
 */
#ifndef HELI_COMMON_H
#define HELI_COMMON_H

#include <stddef.h>
#include <stdio.h>

#include "heli_layout.h"

/* C99 static assertion (negative array size when cond is false). */
#define HELI_STATIC_ASSERT(cond, tag) typedef char heli_static_assert_##tag[(cond) ? 1 : -1]


/* Index of the first non-finite element of v[0..n), or -1. */
int heli_first_nonfinite(const double *v, int n);

/* Name of slot i of X (heli_names_X), "?" if out of range. */
const char *heli_x_slot_name(int i);

/* Shortest text that reads back as exactly x (like Python's repr of a float:
 * "10.0", "0.1", "inf"). */
void heli_fmt_repr(char *buf, size_t len, double x);


#endif /* HELI_COMMON_H */
