/*
 * Benchmark-only timing driver (built and run by tools/bench.py).
 *
 *   bench_time POINTS FLOORDATA [--reps R] [--calls N] [--rk4-calls M]
 *   bench_time POINTS --sim-steps S
 *
 * First form: checks the hand-written law against the generated one at every
 * point ("check ..." lines), then R repetitions of every subject in a fixed
 * interleaved order (floor, generated, hand, ... : ABAB within one process),
 * each N calls cycling over the P input points, timed with
 * clock_gettime(CLOCK_MONOTONIC): "time REP SUBJECT NS_PER_CALL".
 * Second form: S steps of heli_cl_rk4 from the first point (t_k = k dt),
 * "sim S SECONDS x..." (the simulator's stepping alone, no I/O).
 */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "bench.h"
#include "heli_cl.h"
#include "heli_ctrl.h"
#include "heli_reference.h"

static double now(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

typedef struct {
  bench_points *P;
  const double *fd_ref, *fd_ctrl, *fd_rk4; /* floor arguments, [n][stride] */
  double *r_scratch;                        /* reference output used as the law's input */
  bench_ctrl_out out;
  double fout[4096];
  double xn[HELI_NX];
} ctx;

static void gen_ctrl_at(ctx *c, int p, const double *r) {
  bench_points *P = c->P;
  const double *x = &P->x[p * HELI_NX];
  const double *arg[heli_ctrl_step_SZ_ARG];
  double *res[heli_ctrl_step_SZ_RES];
  arg[0] = &P->t[p]; arg[1] = x; arg[2] = r; arg[3] = x + HELI_NZ; arg[4] = P->pc; arg[5] = P->pp;
  res[0] = c->out.u; res[1] = c->out.hu; res[2] = c->out.v_cmd; res[3] = c->out.v; res[4] = c->out.est_dot;
  res[5] = c->out.diag;
  heli_ctrl_step(arg, res, NULL, NULL, 0);
}

static void gen_ref_at(ctx *c, int p, double *r) {
  const double *arg[heli_reference_SZ_ARG];
  double *res[heli_reference_SZ_RES];
  arg[0] = &c->P->t[p]; arg[1] = c->P->refp; res[0] = r;
  heli_reference(arg, res, NULL, NULL, 0);
}

static void gen_rk4_at(ctx *c, int p) {
  bench_points *P = c->P;
  const double *arg[heli_cl_rk4_SZ_ARG];
  double *res[heli_cl_rk4_SZ_RES];
  arg[0] = &P->t[p]; arg[1] = &P->dt; arg[2] = &P->x[p * HELI_NX]; arg[3] = P->refp; arg[4] = P->pc;
  arg[5] = P->pp; arg[6] = P->pp; res[0] = c->xn; /* pp_true = pp: the exact model */
  heli_cl_rk4(arg, res, NULL, NULL, 0);
}

static void hand_ctrl_at(ctx *c, int p, const double *r) {
  bench_points *P = c->P;
  const double *x = &P->x[p * HELI_NX];
  hand_ctrl_step(P->t[p], x, r, x + HELI_NZ, P->pc, P->pp, &c->out);
}

/* The subjects: one evaluation at point p. */
static void s_floor_ctrl(ctx *c, int p) { floor_ctrl(c->fd_ctrl + (size_t)p * floor_ctrl_stride, c->fout); }
static void s_gen_ctrl(ctx *c, int p) { gen_ctrl_at(c, p, &c->P->r[p * HELI_NREF]); }
static void s_hand_ctrl(ctx *c, int p) { hand_ctrl_at(c, p, &c->P->r[p * HELI_NREF]); }
static void s_floor_refctrl(ctx *c, int p) {
  floor_ref(c->fd_ref + (size_t)p * floor_ref_stride, c->fout);
  floor_ctrl(c->fd_ctrl + (size_t)p * floor_ctrl_stride, c->fout + 64);
}
static void s_gen_refctrl(ctx *c, int p) {
  gen_ref_at(c, p, c->r_scratch);
  gen_ctrl_at(c, p, c->r_scratch);
}
static void s_hand_refctrl(ctx *c, int p) {
  hand_reference(c->P->t[p], c->P->refp, c->r_scratch);
  hand_ctrl_at(c, p, c->r_scratch);
}
static void s_floor_rk4(ctx *c, int p) { floor_rk4(c->fd_rk4 + (size_t)p * floor_rk4_stride, c->fout); }
static void s_gen_rk4(ctx *c, int p) { gen_rk4_at(c, p); }

typedef struct {
  const char *name;
  void (*fn)(ctx *, int);
  int rk4; /* uses --rk4-calls */
} subject;

static const subject SUBJECTS[] = {
    {"floor_ctrl", s_floor_ctrl, 0},       {"gen_ctrl", s_gen_ctrl, 0},
    {"hand_ctrl", s_hand_ctrl, 0},         {"floor_refctrl", s_floor_refctrl, 0},
    {"gen_refctrl", s_gen_refctrl, 0},     {"hand_refctrl", s_hand_refctrl, 0},
    {"floor_rk4", s_floor_rk4, 1},         {"gen_rk4", s_gen_rk4, 1},
};
#define NSUBJECTS ((int)(sizeof SUBJECTS / sizeof SUBJECTS[0]))

static volatile double sink; /* results are read after every timed block */

static double time_subject(ctx *c, const subject *s, long calls) {
  long k = 0;
  double t0, t1, acc = 0.0;
  int p;
  t0 = now();
  while (k < calls) {
    for (p = 0; p < c->P->n && k < calls; ++p, ++k) s->fn(c, p);
  }
  t1 = now();
  acc = c->out.v[HELI_V_V_P] + c->out.est_dot[HELI_NEST - 1] + c->fout[0] + c->fout[64] + c->xn[HELI_X_THETA] + c->r_scratch[0];
  sink = acc;
  return (t1 - t0) * 1e9 / (double)calls;
}

static const char *const OUT_NAMES[] = {"u", "hu", "v_cmd", "v", "est_dot", "diag"};

/* Hand-written vs generated: max |a - b| / max over points |b| per output. */
static int check(ctx *c) {
  bench_points *P = c->P;
  enum { NO = HELI_NU + HELI_NHU + 2 * HELI_NV + HELI_NEST + HELI_NDIAG };
  static const int sizes[6] = {HELI_NU, HELI_NHU, HELI_NV, HELI_NV, HELI_NEST, HELI_NDIAG};
  double *gen = malloc(sizeof(double) * (size_t)P->n * NO), *hand = malloc(sizeof(double) * (size_t)P->n * NO);
  double scale[NO], rscale[HELI_NREF], worst = 0.0, rworst = 0.0, r_h[HELI_NREF];
  int p, i, wi = 0;
  if (!gen || !hand) return 1;
  for (i = 0; i < NO; ++i) scale[i] = 0.0;
  for (i = 0; i < HELI_NREF; ++i) rscale[i] = 0.0;
  for (p = 0; p < P->n; ++p) {
    const double *r = &P->r[p * HELI_NREF];
    for (i = 0; i < HELI_NREF; ++i) rscale[i] = fmax(rscale[i], fabs(r[i]));
    gen_ctrl_at(c, p, r);
    memcpy(&gen[p * NO], &c->out, sizeof(double) * NO);
    hand_ctrl_at(c, p, r);
    memcpy(&hand[p * NO], &c->out, sizeof(double) * NO);
    for (i = 0; i < NO; ++i) scale[i] = fmax(scale[i], fabs(gen[p * NO + i]));
  }
  for (p = 0; p < P->n; ++p) {
    hand_reference(P->t[p], P->refp, r_h);
    for (i = 0; i < HELI_NREF; ++i) {
      double e = fabs(r_h[i] - P->r[p * HELI_NREF + i]) / (rscale[i] > 0 ? rscale[i] : 1.0);
      if (!(e <= rworst)) rworst = e;
    }
    for (i = 0; i < NO; ++i) {
      double e = fabs(hand[p * NO + i] - gen[p * NO + i]) / (scale[i] > 0 ? scale[i] : 1.0);
      if (!(e <= worst)) {
        worst = e;
        wi = i;
      }
    }
  }
  {
    int o = 0, k = wi;
    while (k >= sizes[o]) k -= sizes[o++];
    printf("check ctrl %.3e %s[%d]\n", worst, OUT_NAMES[o], k);
  }
  printf("check ref %.3e\n", rworst);
  free(gen);
  free(hand);
  return 0;
}

static double *read_floor(const char *path, size_t n) {
  FILE *f = fopen(path, "rb");
  double *d = malloc(sizeof(double) * (n ? n : 1));
  if (!f || !d || fread(d, sizeof(double), n, f) != n) {
    fprintf(stderr, "bench_time: %s: cannot read %zu doubles (counts do not match this build?)\n", path, n);
    exit(2);
  }
  fclose(f);
  return d;
}

int main(int argc, char **argv) {
  static bench_points P;
  ctx c;
  long reps = 11, calls = 20000, rk4_calls = 4000, sim_steps = 0;
  int i, p;
  double *fd;
  size_t nref, nctrl;
  if (argc < 3) {
    fprintf(stderr, "usage: bench_time POINTS FLOORDATA [--reps R] [--calls N] [--rk4-calls M]\n"
                    "       bench_time POINTS --sim-steps S\n");
    return 2;
  }
  for (i = 2; i < argc; ++i) {
    if (i + 1 < argc && !strcmp(argv[i], "--reps")) reps = atol(argv[++i]);
    else if (i + 1 < argc && !strcmp(argv[i], "--calls")) calls = atol(argv[++i]);
    else if (i + 1 < argc && !strcmp(argv[i], "--rk4-calls")) rk4_calls = atol(argv[++i]);
    else if (i + 1 < argc && !strcmp(argv[i], "--sim-steps")) sim_steps = atol(argv[++i]);
  }
  bench_read_points(argv[1], &P);
  memset(&c, 0, sizeof c);
  c.P = &P;
  if (sim_steps > 0) {
    double x[HELI_NX], xn[HELI_NX], t, t0, t1;
    const double *arg[heli_cl_rk4_SZ_ARG];
    double *res[heli_cl_rk4_SZ_RES];
    long k;
    memcpy(x, P.x, sizeof x);
    arg[0] = &t; arg[1] = &P.dt; arg[2] = x; arg[3] = P.refp; arg[4] = P.pc; arg[5] = P.pp; arg[6] = P.pp; res[0] = xn;
    t0 = now();
    for (k = 0; k < sim_steps; ++k) {
      t = (double)k * P.dt;
      heli_cl_rk4(arg, res, NULL, NULL, 0);
      memcpy(x, xn, sizeof x);
    }
    t1 = now();
    printf("sim %ld %.9g", sim_steps, t1 - t0);
    for (i = 0; i < HELI_NX; ++i) printf(" %.17g", x[i]);
    printf("\n");
    return 0;
  }
  c.r_scratch = malloc(sizeof(double) * HELI_NREF);
  for (p = 0; p < P.n; ++p) gen_ref_at(&c, p, &P.r[p * HELI_NREF]);
  nref = (size_t)P.n * (size_t)floor_ref_stride;
  nctrl = (size_t)P.n * (size_t)floor_ctrl_stride;
  fd = read_floor(argv[2], nref + nctrl + (size_t)P.n * (size_t)floor_rk4_stride);
  c.fd_ref = fd;
  c.fd_ctrl = fd + nref;
  c.fd_rk4 = fd + nref + nctrl;
  if (check(&c)) return 1;
  for (i = 0; i < NSUBJECTS; ++i) time_subject(&c, &SUBJECTS[i], SUBJECTS[i].rk4 ? rk4_calls / 4 : calls / 4);
  for (p = 0; p < reps; ++p) {
    for (i = 0; i < NSUBJECTS; ++i) {
      double ns = time_subject(&c, &SUBJECTS[i], SUBJECTS[i].rk4 ? rk4_calls : calls);
      printf("time %d %s %.4f\n", p, SUBJECTS[i].name, ns);
    }
    fflush(stdout);
  }
  return 0;
}
