/*
 * bench_law_f32 POINTS REPEATS: host time of one law evaluation (heli_reference + heli_ctrl_step, the
 * generated CasADi functions called directly) in float64 and in float32, side by side: every repeat times
 * the double law over all points, then the float law over the same points (inputs converted beforehand),
 * and prints one line "repeat <r> f64_ns <x> f32_ns <y>" (ns per law evaluation). tools/bench_f32.py
 * writes the points and takes the medians. Benchmark only, not shipped.
 *
 * POINTS: binary, little-endian doubles: n, then per point t, z[HELI_NZ], est[HELI_NEST], refp[HELI_NREFP],
 * pc[HELI_NPC], pp[HELI_NPP].
 */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "heli_layout.h"

/* the raw CasADi entry points of both precisions (their headers cannot share a translation unit:
 * each defines casadi_real) */
int heli_reference(const double **arg, double **res, long long *iw, double *w, int mem);
int heli_ctrl_step(const double **arg, double **res, long long *iw, double *w, int mem);
int heli_reference_f32(const float **arg, float **res, long long *iw, float *w, int mem);
int heli_ctrl_step_f32(const float **arg, float **res, long long *iw, float *w, int mem);

#define NP (1 + HELI_NZ + HELI_NEST + HELI_NREFP + HELI_NPC + HELI_NPP)
#define MAXPTS 4096

static double pd[MAXPTS][NP];
static float pf[MAXPTS][NP];
static volatile double sink;

static double now_ns(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (double)ts.tv_sec * 1e9 + (double)ts.tv_nsec;
}

static double run_f64(long n) {
  double r[HELI_NREF], u[HELI_NU], hu[HELI_NHU], vc[HELI_NV], v[HELI_NV], ed[HELI_NEST], dg[HELI_NDIAG], acc = 0.0;
  double *res[6];
  const double *arg[6];
  double t0 = now_ns();
  long i;
  for (i = 0; i < n; ++i) {
    const double *p = pd[i];
    arg[0] = p;
    arg[1] = p + 1 + HELI_NZ + HELI_NEST;
    res[0] = r;
    heli_reference(arg, res, 0, 0, 0);
    arg[0] = p;
    arg[1] = p + 1;
    arg[2] = r;
    arg[3] = p + 1 + HELI_NZ;
    arg[4] = p + 1 + HELI_NZ + HELI_NEST + HELI_NREFP;
    arg[5] = p + 1 + HELI_NZ + HELI_NEST + HELI_NREFP + HELI_NPC;
    res[0] = u, res[1] = hu, res[2] = vc, res[3] = v, res[4] = ed, res[5] = dg;
    heli_ctrl_step(arg, res, 0, 0, 0);
    acc += v[0];
  }
  sink = acc;
  return (now_ns() - t0) / (double)n;
}

static double run_f32(long n) {
  float r[HELI_NREF], u[HELI_NU], hu[HELI_NHU], vc[HELI_NV], v[HELI_NV], ed[HELI_NEST], dg[HELI_NDIAG];
  float *res[6];
  const float *arg[6];
  double acc = 0.0, t0 = now_ns();
  long i;
  for (i = 0; i < n; ++i) {
    const float *p = pf[i];
    arg[0] = p;
    arg[1] = p + 1 + HELI_NZ + HELI_NEST;
    res[0] = r;
    heli_reference_f32(arg, res, 0, 0, 0);
    arg[0] = p;
    arg[1] = p + 1;
    arg[2] = r;
    arg[3] = p + 1 + HELI_NZ;
    arg[4] = p + 1 + HELI_NZ + HELI_NEST + HELI_NREFP;
    arg[5] = p + 1 + HELI_NZ + HELI_NEST + HELI_NREFP + HELI_NPC;
    res[0] = u, res[1] = hu, res[2] = vc, res[3] = v, res[4] = ed, res[5] = dg;
    heli_ctrl_step_f32(arg, res, 0, 0, 0);
    acc += (double)v[0];
  }
  sink = acc;
  return (now_ns() - t0) / (double)n;
}

int main(int argc, char **argv) {
  FILE *f;
  double nd;
  long n, i, j, reps, r;
  if (argc != 3 || (reps = strtol(argv[2], 0, 10)) < 1) {
    fprintf(stderr, "usage: bench_law_f32 POINTS REPEATS\n");
    return 2;
  }
  f = fopen(argv[1], "rb");
  if (!f || fread(&nd, sizeof nd, 1, f) != 1 || !(nd >= 1 && nd <= MAXPTS)) {
    fprintf(stderr, "bench_law_f32: %s: unreadable or more than %d points\n", argv[1], MAXPTS);
    return 2;
  }
  n = (long)nd;
  if (fread(pd, sizeof(double) * NP, (size_t)n, f) != (size_t)n) {
    fprintf(stderr, "bench_law_f32: %s: truncated\n", argv[1]);
    return 2;
  }
  fclose(f);
  for (i = 0; i < n; ++i)
    for (j = 0; j < NP; ++j) pf[i][j] = (float)pd[i][j];
  run_f64(n), run_f32(n); /* warm-up */
  for (r = 0; r < reps; ++r) {
    double a = run_f64(n), b = run_f32(n);
    printf("repeat %ld f64_ns %.3f f32_ns %.3f\n", r, a, b);
  }
  return 0;
}
