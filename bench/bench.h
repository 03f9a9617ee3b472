/*
 * Benchmark-only code (not shipped in the harness): shared declarations of the
 * timing driver (bench_main.c), the call recorder (record.c), the floor
 * kernels (floor.c) and the hand-written control law (hand_ctrl.c).
 * Built by tools/bench.py; see BENCHMARKS.md for what is measured.
 */
#ifndef HELI_BENCH_H
#define HELI_BENCH_H

#include "heli_layout.h"

/* Input points: the paper scenario's trajectory, written by tools/bench.py.
 * Text: "P dt", then refp[6] pc[30] pp[14], then P lines "t x[11]". */
typedef struct {
  int n;
  double dt;
  double refp[HELI_NREFP], pc[HELI_NPC], pp[HELI_NPP];
  double *t;   /* [n] */
  double *x;   /* [n][HELI_NX] */
  double *r;   /* [n][HELI_NREF], filled by the caller (heli_reference) */
} bench_points;

/* Read the points file; exits with a message on error. */
void bench_read_points(const char *path, bench_points *pts);

/* Outputs of one controller evaluation, in the order of heli_ctrl_step. */
typedef struct {
  double u[HELI_NU], hu[HELI_NHU], v_cmd[HELI_NV], v[HELI_NV], est_dot[HELI_NEST], diag[HELI_NDIAG];
} bench_ctrl_out;

/* hand_ctrl.c: the same law, written by hand in C (benchmark baseline only). */
void hand_reference(double t, const double *refp, double *r);
void hand_ctrl_step(double t, const double *z, const double *r, const double *est, const double *pc,
                    const double *pp, bench_ctrl_out *o);

/* floor.c: only the transcendental calls and divisions of one evaluation.
 * a: recorded arguments of one evaluation (layout in floor.c), out: results. */
void floor_ref(const double *a, double *out);
void floor_ctrl(const double *a, double *out);
void floor_rk4(const double *a, double *out);
/* Doubles of arguments per evaluation and results written. */
extern const int floor_ref_stride, floor_ctrl_stride, floor_rk4_stride;

#endif /* HELI_BENCH_H */
