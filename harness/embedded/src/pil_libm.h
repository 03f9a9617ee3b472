/*
 * The libm trace/replay of the PIL program (see pil_libm_hook.h). Test hook:
 * compiled only with HELI_PIL_LIBM=trace|replay.
 *
 * A trace is a stream of entries of four doubles: function id, first
 * argument, second argument (0 if none), result (floats widened exactly).
 * The ids are listed on the console ("libm functions=1:sin/1,2:cos/1,...").
 */
#ifndef HELI_PIL_LIBM_H
#define HELI_PIL_LIBM_H

#include <stdint.h>

/* The trace file (trace: written, replay: read); -1 for none. */
void pil_libm_attach(int handle);
/* Entries written or replayed, and (replay) the calls whose function or
 * arguments differed from the trace, or that found the trace exhausted. */
uint32_t pil_libm_calls(void);
uint32_t pil_libm_mismatches(void);
/* "name/number of arguments" of trace function id (1, 2, ...), or NULL past the last. */
const char *pil_libm_function(int id);

/* trace: write the entries of the last law evaluation; 0 or -1. */
int pil_libm_flush(void);

#endif /* HELI_PIL_LIBM_H */
