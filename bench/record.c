/*
 * Benchmark-only call recorder: evaluates heli_reference, heli_ctrl_step and
 * heli_cl_rk4 (compiled with record.h) at every input point and prints the
 * argument of every transcendental call, one line per call:
 *   KERNEL POINT OP A B      (KERNEL: ref|ctrl|rk4, OP: s c t p)
 * tools/bench.py turns these into the floor kernels' inputs, so the floor
 * evaluates libm on exactly the arguments the generated code sees.
 *
 *   bench_record POINTS > calls.txt
 */
#define _GNU_SOURCE
#include <math.h>
#include <stdio.h>
#include <stdlib.h>

#include "bench.h"
#include "heli_cl.h"
#include "heli_ctrl.h"
#include "heli_reference.h"

static const char *kernel = "none";
static int point = -1;

static void log_call(char op, double a, double b) { printf("%s %d %c %.17g %.17g\n", kernel, point, op, a, b); }

double bench_rec_sin(double x) { log_call('s', x, 0.0); return sin(x); }
double bench_rec_cos(double x) { log_call('c', x, 0.0); return cos(x); }
double bench_rec_tanh(double x) { log_call('t', x, 0.0); return tanh(x); }
double bench_rec_pow(double x, double y) { log_call('p', x, y); return pow(x, y); }
void bench_rec_sincos(double x, double *s, double *c) {
  log_call('s', x, 0.0);
  log_call('c', x, 0.0);
  sincos(x, s, c);
}

int main(int argc, char **argv) {
  bench_points P;
  int i;
  if (argc != 2) {
    fprintf(stderr, "usage: bench_record POINTS\n");
    return 2;
  }
  bench_read_points(argv[1], &P);
  for (i = 0; i < P.n; ++i) {
    double *x = &P.x[i * HELI_NX], *r = &P.r[i * HELI_NREF];
    double u[HELI_NU], hu[HELI_NHU], vc[HELI_NV], v[HELI_NV], ed[HELI_NEST], dg[HELI_NDIAG], xn[HELI_NX];
    const double *a_ref[2], *a_ctrl[6], *a_rk4[7];
    double *r_ref[1], *r_ctrl[6], *r_rk4[1];
    point = i;
    a_ref[0] = &P.t[i]; a_ref[1] = P.refp; r_ref[0] = r;
    kernel = "ref";
    if (heli_reference(a_ref, r_ref, NULL, NULL, 0)) return 1;
    a_ctrl[0] = &P.t[i]; a_ctrl[1] = x; a_ctrl[2] = r; a_ctrl[3] = x + HELI_NZ; a_ctrl[4] = P.pc; a_ctrl[5] = P.pp;
    r_ctrl[0] = u; r_ctrl[1] = hu; r_ctrl[2] = vc; r_ctrl[3] = v; r_ctrl[4] = ed; r_ctrl[5] = dg;
    kernel = "ctrl";
    if (heli_ctrl_step(a_ctrl, r_ctrl, NULL, NULL, 0)) return 1;
    a_rk4[0] = &P.t[i]; a_rk4[1] = &P.dt; a_rk4[2] = x; a_rk4[3] = P.refp; a_rk4[4] = P.pc; a_rk4[5] = P.pp;
  a_rk4[6] = P.pp; /* pp_true = pp */
    r_rk4[0] = xn;
    kernel = "rk4";
    if (heli_cl_rk4(a_rk4, r_rk4, NULL, NULL, 0)) return 1;
  }
  return 0;
}
