/*
 * Benchmark-only call counter: linked with the compiled generated objects of
 * one build and -Wl,--wrap=sin,--wrap=cos,--wrap=sincos,--wrap=tanh,--wrap=pow,
 * so it counts the libm calls the *compiled* code makes in one evaluation of
 * each function (after GCC's own sin/cos -> sincos fusion and any path
 * duplication), at the first input point. Prints "KERNEL sincos sin cos tanh pow".
 *
 *   bench_count POINTS
 */
#define _GNU_SOURCE
#include <math.h>
#include <stdio.h>

#include "bench.h"
#include "heli_cl.h"
#include "heli_ctrl.h"
#include "heli_reference.h"

double __real_sin(double x);
double __real_cos(double x);
void __real_sincos(double x, double *s, double *c);
double __real_tanh(double x);
double __real_pow(double x, double y);
double __wrap_sin(double x);
double __wrap_cos(double x);
void __wrap_sincos(double x, double *s, double *c);
double __wrap_tanh(double x);
double __wrap_pow(double x, double y);

static long n_sc, n_s, n_c, n_t, n_p;
double __wrap_sin(double x) { ++n_s; return __real_sin(x); }
double __wrap_cos(double x) { ++n_c; return __real_cos(x); }
void __wrap_sincos(double x, double *s, double *c) { ++n_sc; __real_sincos(x, s, c); }
double __wrap_tanh(double x) { ++n_t; return __real_tanh(x); }
double __wrap_pow(double x, double y) { ++n_p; return __real_pow(x, y); }

static void report(const char *k) {
  printf("%s %ld %ld %ld %ld %ld\n", k, n_sc, n_s, n_c, n_t, n_p);
  n_sc = n_s = n_c = n_t = n_p = 0;
}

int main(int argc, char **argv) {
  bench_points P;
  double r[HELI_NREF], u[HELI_NU], hu[HELI_NHU], vc[HELI_NV], v[HELI_NV], ed[HELI_NEST], dg[HELI_NDIAG], xn[HELI_NX];
  const double *a_ref[2], *a_ctrl[6], *a_rk4[7];
  double *r_ref[1], *r_ctrl[6], *r_rk4[1];
  if (argc != 2) {
    fprintf(stderr, "usage: bench_count POINTS\n");
    return 2;
  }
  bench_read_points(argv[1], &P);
  a_ref[0] = &P.t[0]; a_ref[1] = P.refp; r_ref[0] = r;
  if (heli_reference(a_ref, r_ref, NULL, NULL, 0)) return 1;
  report("ref");
  a_ctrl[0] = &P.t[0]; a_ctrl[1] = P.x; a_ctrl[2] = r; a_ctrl[3] = P.x + HELI_NZ; a_ctrl[4] = P.pc; a_ctrl[5] = P.pp;
  r_ctrl[0] = u; r_ctrl[1] = hu; r_ctrl[2] = vc; r_ctrl[3] = v; r_ctrl[4] = ed; r_ctrl[5] = dg;
  if (heli_ctrl_step(a_ctrl, r_ctrl, NULL, NULL, 0)) return 1;
  report("ctrl");
  a_rk4[0] = &P.t[0]; a_rk4[1] = &P.dt; a_rk4[2] = P.x; a_rk4[3] = P.refp; a_rk4[4] = P.pc; a_rk4[5] = P.pp;
  a_rk4[6] = P.pp; /* pp_true = pp */
  r_rk4[0] = xn;
  if (heli_cl_rk4(a_rk4, r_rk4, NULL, NULL, 0)) return 1;
  report("rk4");
  return 0;
}
