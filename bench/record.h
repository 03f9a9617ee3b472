/*
 * Benchmark-only: force-included (-include record.h) when tools/bench.py
 * compiles the generated C for the call recorder. <math.h> is included first,
 * so the generated file's own #include <math.h> is a no-op and every sin, cos,
 * tanh and pow call below goes through a recording wrapper (record.c) that
 * logs its arguments and returns the libm result unchanged.
 */
#ifndef HELI_BENCH_RECORD_H
#define HELI_BENCH_RECORD_H
#ifndef _GNU_SOURCE
#define _GNU_SOURCE /* sincos, if the C calls it */
#endif
#include <math.h>
double bench_rec_sin(double x);
double bench_rec_cos(double x);
double bench_rec_tanh(double x);
double bench_rec_pow(double x, double y);
void bench_rec_sincos(double x, double *s, double *c);
#define sin(x) bench_rec_sin(x)
#define cos(x) bench_rec_cos(x)
#define tanh(x) bench_rec_tanh(x)
#define pow(x, y) bench_rec_pow(x, y)
#define sincos(x, s, c) bench_rec_sincos(x, s, c)
#endif
