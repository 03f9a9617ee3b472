/*
 * The platform under the processor-in-the-loop program (heli_pil.c): one
 * implementation for the Cortex-M4F target (target/pil_port_m4.c: Arm
 * semihosting, SysTick, a painted stack) and one for the host
 * (src/pil_port_host.c: stdio, clock_gettime). The law and the PIL logic are
 * the same C on both.
 *
 * Test program only: nothing here is part of the rig's control path.
 */
#ifndef HELI_PIL_PORT_H
#define HELI_PIL_PORT_H

#include <stddef.h>
#include <stdint.h>

/* Host files: open for reading (write = 0) or writing (write = 1, truncating);
 * a handle >= 0, or -1. */
int pil_open(const char *name, int write);
/* Bytes transferred (short on end of file or error). */
size_t pil_read(int handle, void *buf, size_t n);
size_t pil_write(int handle, const void *buf, size_t n);
/* 0, or -1. */
int pil_close(int handle);

/* A line of text on the console (standard output on the host). */
void pil_puts(const char *s);

/* A free-running tick counter (32 bits, wraps; differences modulo 2^32):
 * target: SysTick at the core clock, 24 bits extended in software by a
 * wrap counter; host: nanoseconds of CLOCK_MONOTONIC. */
uint32_t pil_ticks(void);
/* What one tick is: "systick" (core clock cycles) or "ns". */
const char *pil_tick_unit(void);

/* Stack high-water measurement (target only; the host returns 0): fill the
 * unused stack below the caller's frame with a pattern; then the lowest
 * address written since, as the number of bytes below `sp_ref` (an address
 * in the caller's frame, from pil_sp()). */
void pil_stack_paint(void);
size_t pil_stack_used_below(uintptr_t sp_ref);
uintptr_t pil_sp(void);

#endif /* HELI_PIL_PORT_H */
