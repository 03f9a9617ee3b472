/*
 * The continuous-mode simulator core: fixed-step RK4 and variable-step RODAS5P
 * over the generated steps (heli_cl_rk4, heli_cl_rodas5p). See heli_simulate.h
 * for the method, the error control, the breakpoint at t_s and the output.
 * No heap: every array is on the stack or the caller's.
 */
#include "heli_simulate.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#include "heli_api.h"

static void say(char *msg, size_t len, const char *fmt, ...) {
  va_list ap;
  if (!msg || !len) return;
  va_start(ap, fmt);
  vsnprintf(msg, len, fmt, ap);
  va_end(ap);
}

static int all_finite(const double *v, int n) {
  int i;
  for (i = 0; i < n; ++i)
    if (!isfinite(v[i])) return 0;
  return 1;
}

/* Grid steps N = round(t_end / dt), or -1. */
static long grid_steps(const heli_sim_options *o, char *msg, size_t len) {
  double n;
  if (!o || !(o->dt > 0.0) || !isfinite(o->dt) || !(o->t_end > 0.0) || !isfinite(o->t_end)) {
    say(msg, len, "options: t_end and dt must be finite and > 0");
    return -1;
  }
  n = o->t_end / o->dt;
  if (!(n >= 0.5) || n > 1e9) {
    say(msg, len, "options: t_end / dt = %g grid steps, expected 1 to 1e9", n);
    return -1;
  }
  return (long)llround(n);
}

long heli_sim_rows(const heli_sim_options *o, char *msg, size_t len) {
  long n = grid_steps(o, msg, len);
  if (n < 0) return -1;
  if (o->decimate < 1) {
    say(msg, len, "options: decimate must be >= 1, got %ld", o->decimate);
    return -1;
  }
  if (o->integrator != HELI_INTEGRATOR_RK4 && o->integrator != HELI_INTEGRATOR_RODAS5P) {
    say(msg, len, "options: integrator must be %d (rk4) or %d (rodas5p), got %d", HELI_INTEGRATOR_RK4,
        HELI_INTEGRATOR_RODAS5P, o->integrator);
    return -1;
  }
  if (o->integrator == HELI_INTEGRATOR_RODAS5P &&
      (!(o->rtol > 0.0) || !(o->atol > 0.0) || !isfinite(o->rtol) || !isfinite(o->atol) || !(o->h0 >= 0.0) ||
       !isfinite(o->h0) || !(o->h_max >= 0.0) || !isfinite(o->h_max) || o->max_steps < 0)) {
    say(msg, len, "options: rodas5p needs rtol, atol > 0, h0, h_max >= 0 (finite) and max_steps >= 0");
    return -1;
  }
  return n / o->decimate + 1 + (n % o->decimate != 0);
}

/* Grid index of the row after the one at grid index k (-1: none). */
static long next_row_k(long k, long n, long decimate) {
  if (k >= n) return -1;
  return k + decimate <= n ? k + decimate : n;
}

static int run_rk4(const double *refp, const double *pc, const double *pp, const double *pp_true, const double *x0,
                   const heli_sim_options *o, long n, heli_sim_emit emit, void *ctx, heli_sim_stats *st, char *msg,
                   size_t len) {
  heli_cl_rk4_in in;
  heli_cl_rk4_out out;
  long k, row = 0;
  int rc;
  in.dt = o->dt;
  memcpy(in.x, x0, sizeof in.x);
  memcpy(in.refp, refp, sizeof in.refp);
  memcpy(in.pc, pc, sizeof in.pc);
  memcpy(in.pp, pp, sizeof in.pp);
  memcpy(in.pp_true, pp_true, sizeof in.pp_true);
  for (k = 0;; ++k) {
    in.t = (double)k * in.dt; /* t_k = k*dt, not accumulated (as heli_sim) */
    if (k % o->decimate == 0 || k == n) {
      if ((rc = emit(ctx, row++, in.t, in.x)) != 0) return rc;
    }
    if (k == n) break;
    if (heli_cl_rk4_eval(&in, &out) != 0 || !all_finite(out.x_next, HELI_NX)) {
      say(msg, len, "the state became non-finite at t = %.17g s (rk4)", (double)(k + 1) * in.dt);
      return HELI_SIM_ERR_RUNTIME;
    }
    memcpy(in.x, out.x_next, sizeof in.x);
    st->steps++;
    st->rhs_evals += 4;
  }
  return HELI_SIM_OK;
}

/* Weighted RMS norm of v with weights 1 / (atol + rtol max(|a_i|, |b_i|)). */
static double wrms(const double *v, const double *a, const double *b, double rtol, double atol) {
  double s = 0.0;
  int i;
  for (i = 0; i < HELI_NX; ++i) {
    double w = atol + rtol * fmax(fabs(a[i]), fabs(b[i]));
    double q = v[i] / w;
    s += q * q;
  }
  return sqrt(s / HELI_NX);
}

/* The step's dense output (models/rosenbrock.py Tableau.dense) at theta in (0, 1). */
static void dense_output(double theta, const double *x0, const heli_cl_rodas5p_out *o, double *x) {
  int i;
  for (i = 0; i < HELI_NX; ++i) {
    double acc = o->dense0[i] + theta * (o->dense1[i] + theta * o->dense2[i]);
    x[i] = (1.0 - theta) * x0[i] + theta * (o->x_next[i] + (1.0 - theta) * acc);
  }
}

/* The clip-branch view of the closed loop at (t, x) in mode: dX/dt, margins, the clip's own branch. */
static int clip_at(double t, const double *x, const double *mode, const double *refp, const double *pc,
                   const double *pp, const double *pp_true, heli_cl_clip_out *out) {
  heli_cl_clip_in in;
  in.t = t;
  memcpy(in.x, x, sizeof in.x);
  memcpy(in.mode, mode, sizeof in.mode);
  memcpy(in.refp, refp, sizeof in.refp);
  memcpy(in.pc, pc, sizeof in.pc);
  memcpy(in.pp, pp, sizeof in.pp);
  memcpy(in.pp_true, pp_true, sizeof in.pp_true);
  if (heli_cl_clip_eval(&in, out) != 0 || heli_cl_clip_out_nonfinite(out) >= 0) return -1;
  return 0;
}

static double min_margin(const double *m) {
  double v = m[0];
  int k;
  for (k = 1; k < HELI_NV; ++k) v = fmin(v, m[k]);
  return v;
}

/* What a step needs at a start or restart (t, x) in mode (heli_cl_rodas5p_start): f, J's nonzeros and df/dt
 * into the step's inputs; returns the smallest margin there in *m_start. */
static int start_at(double t, heli_cl_rodas5p_in *step, double *m_start) {
  heli_cl_rodas5p_start_in in;
  heli_cl_rodas5p_start_out out;
  in.t = t;
  memcpy(in.x, step->x, sizeof in.x);
  memcpy(in.mode, step->mode, sizeof in.mode);
  memcpy(in.refp, step->refp, sizeof in.refp);
  memcpy(in.pc, step->pc, sizeof in.pc);
  memcpy(in.pp, step->pp, sizeof in.pp);
  memcpy(in.pp_true, step->pp_true, sizeof in.pp_true);
  if (heli_cl_rodas5p_start_eval(&in, &out) != 0 || heli_cl_rodas5p_start_out_nonfinite(&out) >= 0) return -1;
  memcpy(step->f0, out.f, sizeof step->f0);
  memcpy(step->jac, out.jac, sizeof step->jac);
  memcpy(step->f_t, out.f_t, sizeof step->f_t);
  *m_start = min_margin(out.margin);
  return 0;
}

/* Where in the accepted step (t, h; margin m0 >= 0 at its start, m1 < 0 at its end, both the minimum over the
 * channels in the step's mode) a margin first crosses zero, on the step's dense output: Illinois' regula falsi
 * on theta in (0, 1], to HELI_ROS_EVENT_TOL_T in time. Returns theta_hi, the end of the last bracket (the margin
 * < 0 there: past the switch), or -1 if the right-hand side became non-finite. */
static double locate_switch(double t, double h, const double *x0, const heli_cl_rodas5p_out *o, const double *mode,
                            double m0, double m1, const double *refp, const double *pc, const double *pp,
                            const double *pp_true, heli_sim_stats *st) {
  double lo = 0.0, hi = 1.0, flo = m0, fhi = m1, xo[HELI_NX];
  int side = 0, it;
  heli_cl_clip_out c;
  for (it = 0; it < HELI_ROS_EVENT_MAX_ITER && (hi - lo) * h > HELI_ROS_EVENT_TOL_T * fmax(1.0, fabs(t)); ++it) {
    double th = (it % 8 == 7) ? 0.5 * (lo + hi) : hi - fhi * (hi - lo) / (fhi - flo); /* a bisection now and then */
    double f;
    if (!(th > lo && th < hi)) th = 0.5 * (lo + hi);
    dense_output(th, x0, o, xo);
    if (clip_at(t + th * h, xo, mode, refp, pc, pp, pp_true, &c) != 0) return -1.0;
    st->clip_evals++;
    f = min_margin(c.margin);
    if (f < 0.0) {
      hi = th;
      fhi = f;
      if (side == -1) flo *= 0.5; /* Illinois: the retained end's value halved */
      side = -1;
    } else {
      lo = th;
      flo = f;
      if (side == 1) fhi *= 0.5;
      side = 1;
    }
  }
  return hi;
}

static int run_rodas5p(const double *refp, const double *pc, const double *pp, const double *pp_true,
                       const double *x0,
                      const heli_sim_options *o, long n, heli_sim_emit emit, void *ctx, heli_sim_stats *st,
                      char *msg, size_t len) {
  heli_cl_rodas5p_in in;
  heli_cl_rodas5p_out out;
  heli_cl_clip_out c;
  const double dt = o->dt, t_final = (double)n * o->dt, ts = pc[HELI_PC_TS];
  const long max_steps = o->max_steps > 0 ? o->max_steps : HELI_ROS_MAX_STEPS_DEFAULT;
  double t = 0.0, h, h_resume = 0.0, m_start, xo[HELI_NX], pending[HELI_NV] = {0.0};
  long k_next, row = 0, attempts = 0;
  int rc, k, rejected_last = 0, event_step = 0;

  memcpy(in.x, x0, sizeof in.x);
  memcpy(in.refp, refp, sizeof in.refp);
  memcpy(in.pc, pc, sizeof in.pc);
  memcpy(in.pp, pp, sizeof in.pp);
  memcpy(in.pp_true, pp_true, sizeof in.pp_true);
  memset(in.mode, 0, sizeof in.mode);
  /* the clip's own branch at the start, then f, J and df/dt in it (f = heli_cl_rhs: the branch is the clip's own) */
  if (clip_at(0.0, in.x, in.mode, refp, pc, pp, pp_true, &c) != 0 ||
      (memcpy(in.mode, c.own, sizeof in.mode), start_at(0.0, &in, &m_start)) != 0) {
    say(msg, len, "the right-hand side is non-finite at t = 0 (rodas5p)");
    return HELI_SIM_ERR_RUNTIME;
  }
  st->rhs_evals += 2;
  st->jac_evals++;
  if ((rc = emit(ctx, row++, 0.0, in.x)) != 0) return rc;
  k_next = next_row_k(0, n, o->decimate);
  if (o->h0 > 0.0) {
    h = o->h0;
  } else { /* Hairer & Wanner's first guess 0.01 |x|_w / |f|_w */
    double d0 = wrms(in.x, in.x, in.x, o->rtol, o->atol), d1 = wrms(in.f0, in.x, in.x, o->rtol, o->atol);
    h = (d0 < 1e-5 || d1 < 1e-5) ? 1e-6 : 0.01 * d0 / d1;
  }
  st->h_min = INFINITY;
  st->h_max = 0.0;
  st->min_pivot = INFINITY;
  while (t < t_final) {
    const double t_stop = (t < ts && ts < t_final) ? ts : t_final;
    double err, t_new;
    int last = 0, changed = 0;
    if (event_step) { /* ending at a located switch: no stretching to the breakpoint */
      if (t + h >= t_stop) {
        h = t_stop - t;
        last = 1;
      }
    } else {
      if (o->h_max > 0.0 && h > o->h_max) h = o->h_max;
      if (t + 1.05 * h >= t_stop) { /* land on the breakpoint exactly (no sliver step after it) */
        h = t_stop - t;
        last = 1;
      }
    }
    if (!(h > 1e-14 * fmax(1.0, fabs(t)))) {
      say(msg, len, "rodas5p: step size %.3g s too small at t = %.17g s", h, t);
      return HELI_SIM_ERR_RUNTIME;
    }
    if (++attempts > max_steps) {
      say(msg, len, "rodas5p: more than %ld attempted steps (t = %.17g s)", max_steps, t);
      return HELI_SIM_ERR_RUNTIME;
    }
    in.t = t;
    in.h = h;
    rc = heli_cl_rodas5p_eval(&in, &out); /* J, df/dt of in (the step's start) reused by a retry from it */
    st->jac_evals++;                      /* the one at the attempt's end (jac_next) */
    st->lu++;
    st->rhs_evals += HELI_ROS_RHS_PER_STEP;
    if (rc != 0 || heli_cl_rodas5p_out_nonfinite(&out) >= 0 || !(out.pivot >= HELI_ROS_MIN_PIVOT)) {
      st->failed++;
      h *= 0.25;
      rejected_last = 1;
      event_step = 0;
      continue;
    }
    err = wrms(out.err, in.x, out.x_next, o->rtol, o->atol);
    if (!(err <= 1.0)) {
      st->rejected++;
      h *= fmax(HELI_ROS_FAC_MIN, HELI_ROS_SAFETY * pow(err, -HELI_ROS_EXP));
      rejected_last = 1;
      event_step = 0;
      continue;
    }
    if (!event_step && min_margin(out.margin) < 0.0) {
      /* the clip's branch changes inside the step: end the step where it does (and restart there) */
      double th = locate_switch(t, h, in.x, &out, in.mode, fmax(m_start, 0.0), min_margin(out.margin), refp, pc,
                                pp, pp_true, st);
      if (th < 0.0) {
        say(msg, len, "the right-hand side is non-finite near t = %.17g s (rodas5p switch location)", t);
        return HELI_SIM_ERR_RUNTIME;
      }
      {
        double fac = err > 0.0 ? HELI_ROS_SAFETY * pow(err, -HELI_ROS_EXP) : HELI_ROS_FAC_MAX;
        h_resume = h * fmin(HELI_ROS_FAC_MAX, fmax(HELI_ROS_FAC_MIN, fac)); /* the step size after the switch */
      }
      for (k = 0; k < HELI_NV; ++k) /* the branch each crossing channel enters: the neighbouring one */
        pending[k] = !(out.margin[k] < 0.0) ? in.mode[k] : in.mode[k] != 0.0 ? 0.0 : out.own[k];
      /* a switch right at the start (a branch entered a hair before the surface and left again: the loop chatters
       * across the limit) still advances by HELI_ROS_EVENT_TOL_T x 10 */
      h = fmin(h, fmax(h * th, 10.0 * HELI_ROS_EVENT_TOL_T * fmax(1.0, fabs(t))));
      event_step = 1;
      continue;
    }
    /* accepted: rows in (t, t_new] */
    t_new = last ? t_stop : t + h;
    while (k_next >= 0) {
      const double tk = (double)k_next * dt; /* t_k = k dt, as the RK4 rows */
      if (tk > t_new) break; /* the last row, k = N: tk = N dt = t_final, reached exactly */
      if (tk == t_new) {
        rc = emit(ctx, row++, tk, out.x_next);
      } else {
        dense_output((tk - t) / h, in.x, &out, xo);
        rc = emit(ctx, row++, tk, xo);
      }
      if (rc != 0) return rc;
      k_next = next_row_k(k_next, n, o->decimate);
    }
    st->steps++;
    if (h < st->h_min) st->h_min = h;
    if (h > st->h_max) st->h_max = h;
    if (out.pivot < st->min_pivot) st->min_pivot = out.pivot;
    memcpy(in.x, out.x_next, sizeof in.x);
    if (event_step) st->events++;
    {
      /* the next step's branch: the clip's own at its start (out.own). After a located switch the channel at
       * the surface (the smallest margin) may have ended a hair before it (within HELI_ROS_EVENT_TOL_T, margin
       * >= 0): it enters its neighbouring branch all the same (|margin| there: st->max_overshoot). */
      int kmin = 0;
      for (k = 1; k < HELI_NV; ++k)
        if (out.margin[k] < out.margin[kmin]) kmin = k;
      for (k = 0; k < HELI_NV; ++k) {
        double next = out.own[k];
        if (event_step && k == kmin) {
          if (out.margin[k] >= 0.0 && (in.mode[k] != 0.0 || pending[k] != 0.0))
            next = in.mode[k] != 0.0 ? 0.0 : pending[k];
          if (fabs(out.margin[k]) > st->max_overshoot) st->max_overshoot = fabs(out.margin[k]);
        }
        if (next != in.mode[k]) {
          in.mode[k] = next;
          changed = 1;
        }
      }
    }
    if (last && t_stop == ts && ts < t_final) {
      /* restart at the freeze: psi_dot jumps to 0, so V_cmd jumps: the clip's own branch there, f, J, df/dt in
       * it in the frozen regime (the step's end values are of the live one) */
      if (clip_at(ts, in.x, in.mode, refp, pc, pp, pp_true, &c) != 0 ||
          (memcpy(in.mode, c.own, sizeof in.mode), start_at(ts, &in, &m_start)) != 0) {
        say(msg, len, "the right-hand side is non-finite at t_s = %.17g s (rodas5p)", ts);
        return HELI_SIM_ERR_RUNTIME;
      }
      st->rhs_evals += 2;
      st->jac_evals++;
    } else if (changed) { /* restart in the new branch of the clip: f, J, df/dt in it */
      if (start_at(t_new, &in, &m_start) != 0) {
        say(msg, len, "the right-hand side is non-finite at t = %.17g s (rodas5p restart)", t_new);
        return HELI_SIM_ERR_RUNTIME;
      }
      st->rhs_evals++;
      st->jac_evals++;
    } else { /* the step's end values (t_new = t + h: the same regime and branch) start the next step */
      memcpy(in.f0, out.f_next, sizeof in.f0);
      memcpy(in.jac, out.jac_next, sizeof in.jac);
      memcpy(in.f_t, out.f_t_next, sizeof in.f_t);
      m_start = min_margin(out.margin);
    }
    t = t_new;
    if (event_step) {
      h = h_resume;
    } else {
      double fac = err > 0.0 ? HELI_ROS_SAFETY * pow(err, -HELI_ROS_EXP) : HELI_ROS_FAC_MAX;
      fac = fmin(HELI_ROS_FAC_MAX, fmax(HELI_ROS_FAC_MIN, fac));
      if (rejected_last && fac > 1.0) fac = 1.0;
      h *= fac;
    }
    rejected_last = 0;
    event_step = 0;
  }
  return HELI_SIM_OK;
}

int heli_sim_run(const double refp[HELI_NREFP], const double pc[HELI_NPC], const double pp[HELI_NPP],
                 const double pp_true[HELI_NPP], const double x0[HELI_NX], const heli_sim_options *o, heli_sim_emit emit, void *ctx,
                 heli_sim_stats *stats, char *msg, size_t len) {
  heli_sim_stats local;
  heli_sim_stats *st = stats ? stats : &local;
  long n;
  memset(st, 0, sizeof *st);
  if (msg && len) msg[0] = '\0';
  if (!refp || !pc || !pp || !pp_true || !x0 || !emit || heli_sim_rows(o, msg, len) < 0) {
    if (!(msg && len && msg[0])) say(msg, len, "options: a NULL argument");
    return HELI_SIM_ERR_INPUT;
  }
  if (!all_finite(x0, HELI_NX) || !all_finite(refp, HELI_NREFP) || !all_finite(pc, HELI_NPC) ||
      !all_finite(pp, HELI_NPP) || !all_finite(pp_true, HELI_NPP)) {
    say(msg, len, "inputs: a parameter or x0 is not finite");
    return HELI_SIM_ERR_INPUT;
  }
  n = grid_steps(o, msg, len);
  if (o->integrator == HELI_INTEGRATOR_RK4) return run_rk4(refp, pc, pp, pp_true, x0, o, n, emit, ctx, st, msg, len);
  return run_rodas5p(refp, pc, pp, pp_true, x0, o, n, emit, ctx, st, msg, len);
}

typedef struct {
  double *t, *x;
  size_t n;
} heli_sim_arrays;

static int to_arrays(void *ctx, long row, double t, const double x[HELI_NX]) {
  heli_sim_arrays *a = (heli_sim_arrays *)ctx;
  if (row < 0 || (size_t)row >= a->n) return HELI_SIM_ERR_INPUT;
  a->t[row] = t;
  memcpy(a->x + (size_t)row * HELI_NX, x, HELI_NX * sizeof(double));
  return 0;
}

int heli_simulate(const double refp[HELI_NREFP], const double pc[HELI_NPC], const double pp[HELI_NPP],
                  const double pp_true[HELI_NPP], const double x0[HELI_NX], const heli_sim_options *o, double *t_out, double *x_out, size_t n_out,
                  heli_sim_stats *stats, char *msg, size_t len) {
  heli_sim_arrays a;
  long rows = heli_sim_rows(o, msg, len);
  if (rows < 0) return HELI_SIM_ERR_INPUT;
  if (!t_out || !x_out || (size_t)rows != n_out) {
    say(msg, len, "outputs: %ld rows needed, got room for %lu", rows, (unsigned long)n_out);
    return HELI_SIM_ERR_INPUT;
  }
  a.t = t_out;
  a.x = x_out;
  a.n = n_out;
  return heli_sim_run(refp, pc, pp, pp_true, x0, o, to_arrays, &a, stats, msg, len);
}

long heli_sim_abi(int what) {
  switch (what) {
    case 0: return (long)sizeof(heli_sim_options);
    case 1: return (long)sizeof(heli_sim_stats);
    case 2: return HELI_NX;
    case 3: return HELI_NREFP;
    case 4: return HELI_NPC;
    case 5: return HELI_NPP;
    case 6: return 2; /* plant-parameter vectors taken: the controller's model pp and the plant's pp_true */
    default: return -1;
  }
}
