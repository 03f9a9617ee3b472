/* The sample-rate limit of the sampled loop: see heli_limit.h (its Python oracle: tests/sampling_oracle.py). */
#define _POSIX_C_SOURCE 200809L /* clock_gettime */
#include "heli_limit.h"

#include <math.h>
#include <stdio.h>
#include <string.h>
#include <time.h>

#include "common.h"
#include "heli_api.h"
#include "heli_layout.h"

#define LIMIT_CHUNK 500 /* range check after every 500 samples (as the oracle tests/sampling_oracle.py) */

/* The tangent start vector: all slots equal, unit norm (tests/sampling_oracle.py uses the same). */
#define HELI_NFILT (HELI_NS - HELI_NX) /* velocity filter states of S */
HELI_STATIC_ASSERT(HELI_LIMIT_NFAST * HELI_LIMIT_NFAST == HELI_SAMPLED_JAC_SIZE_OUT_JAC, jac_is_nfast_squared);

static double now_s(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

void heli_limit_budget_init(heli_limit_budget *b, const volatile sig_atomic_t *stop) {
  b->stop = stop;
  b->max_samples = HELI_LIMIT_MAX_SAMPLES;
  b->max_seconds = HELI_LIMIT_MAX_SECONDS;
  b->samples = 0;
  b->start = now_s();
}

const char *heli_limit_strerror(int code) {
  switch (code) {
    case HELI_LIMIT_ERR_BUDGET:
      return "the gain check exceeded its budget (heli_limit.h: at most HELI_LIMIT_MAX_SAMPLES = 2e7 sampled "
             "steps, and HELI_LIMIT_MAX_SECONDS = 120 s of wall time as a backstop): not shown to be carried";
    case HELI_LIMIT_ERR_STOPPED:
      return "the gain check was interrupted by a signal";
    default:
      return "the gain check could not run on these arguments";
  }
}

/* SAFETY: a start-up check must end: every 1000 samples, the stop flag and the budget. */
static int budget_spend(heli_limit_budget *b, long k) {
  if (!b) return HELI_LIMIT_OK;
  b->samples++;
  if (k % 1000 != 0) return HELI_LIMIT_OK;
  if (b->stop && *b->stop) return HELI_LIMIT_ERR_STOPPED;
  if (b->samples > b->max_samples || now_s() - b->start > b->max_seconds) return HELI_LIMIT_ERR_BUDGET;
  return HELI_LIMIT_OK;
}

const char *heli_limit_sensing_name(int sensing) {
  return sensing == HELI_LIMIT_SENSING_FILTER ? "the velocity filter" : "ideal sensing";
}

/* psi(t_s) held from t_s on: the generated heli_psi (models/timing.py), nothing retyped here. */
double heli_limit_psi_held(const double *pc, double ts) {
  heli_psi_in in;
  heli_psi_out out;
  memcpy(in.pc, pc, sizeof in.pc);
  in.pc[HELI_PC_TS] = ts;
  in.t = ts;
  if (heli_psi_eval(&in, &out) != 0) return NAN;
  return out.psi;
}

/* Filter states of S at rest at the initial angles (heli_velfilt_reset: s1 = s2 = b2 x0). */
static void filter_at_rest(double s[HELI_NS], const double fc[HELI_NFC]) {
  s[HELI_S_FILT_P_S1] = fc[HELI_FC_B2] * s[HELI_S_THETA];
  s[HELI_S_FILT_P_S2] = fc[HELI_FC_B2] * s[HELI_S_THETA];
  s[HELI_S_FILT_Y_S1] = fc[HELI_FC_B2] * s[HELI_S_PSI];
  s[HELI_S_FILT_Y_S2] = fc[HELI_FC_B2] * s[HELI_S_PSI];
}

/* heli_sampled_jac takes the ports of heli_sampled_step. */
static void jac_in_of(const heli_sampled_step_in *in, heli_sampled_jac_in *j) {
  j->t = in->t;
  j->period = in->period;
  memcpy(j->s, in->s, sizeof j->s);
  memcpy(j->refp, in->refp, sizeof j->refp);
  memcpy(j->pc, in->pc, sizeof j->pc);
  memcpy(j->pp, in->pp, sizeof j->pp);
  memcpy(j->fc, in->fc, sizeof j->fc);
  j->sensing = in->sensing;
}

/* d <- J d / |J d|; returns log |J d| (column-major J). */
static double tangent_step(const double *jac, double d[HELI_LIMIT_NFAST]) {
  double dn[HELI_LIMIT_NFAST], nrm = 0.0;
  int i, j;
  for (i = 0; i < HELI_LIMIT_NFAST; ++i) {
    double acc = 0.0;
    for (j = 0; j < HELI_LIMIT_NFAST; ++j) acc += jac[j * HELI_LIMIT_NFAST + i] * d[j];
    dn[i] = acc;
    nrm += acc * acc;
  }
  nrm = sqrt(nrm);
  for (i = 0; i < HELI_LIMIT_NFAST; ++i) d[i] = nrm > 0.0 ? dn[i] / nrm : dn[i];
  return nrm > 0.0 ? log(nrm) : -745.0;
}

int heli_limit_simulate(const heli_scenario *sc, double T, double ts, double t_end, double t_after, int sensing,
                        heli_limit_run *out, heli_limit_budget *budget) {
  heli_sampled_step_in in;
  heli_sampled_step_out o;
  heli_sampled_jac_in jin;
  heli_sampled_jac_out jo;
  heli_velfilt_coeffs_in fin;
  heli_velfilt_coeffs_out fout;
  double d[HELI_LIMIT_NFAST], horizon, logsum = 0.0, lim_p, lim_y;
  long n, k, k0, n_clip_window = 0, n_clip = 0;
  int i, jac_bad = 0, brc;

  memset(out, 0, sizeof *out);
  if (!(isfinite(T) && T > 0.0 && isfinite(t_end) && t_end > 0.0 && isfinite(t_after) && t_after >= 0.0))
    return -1;
  if (!(isfinite(ts) && ts >= 0.0 && ts < sc->pc[HELI_PC_TP])) return -1;
  if (sensing != HELI_LIMIT_SENSING_IDEAL && sensing != HELI_LIMIT_SENSING_FILTER) return -1;
  fin.wc = sc->rig.vel_wc;
  fin.zeta = sc->rig.vel_zeta;
  fin.period = T;
  if (!(fin.wc > 0.0 && fin.zeta > 0.0) || heli_velfilt_coeffs_eval(&fin, &fout) != 0 ||
      heli_velfilt_coeffs_out_nonfinite(&fout) >= 0)
    return -1;
  memcpy(in.fc, fout.fc, sizeof in.fc);
  memcpy(in.pc, sc->pc, sizeof in.pc);
  in.pc[HELI_PC_TS] = ts;
  memcpy(in.refp, sc->refp, sizeof in.refp);
  memcpy(in.pp, sc->pp, sizeof in.pp);
  in.period = T;
  in.sensing = (double)sensing;
  horizon = t_end > ts + t_after ? t_end : ts + t_after;
  n = (long)llround(horizon / T);
  k0 = (long)ceil(ts / T);
  lim_p = sc->pp[HELI_PP_V_MAX_P];
  lim_y = sc->pp[HELI_PP_V_MAX_Y];
  out->ts = ts;
  out->psi = heli_limit_psi_held(in.pc, ts);
  out->horizon = horizon;

  /* S(0): X(0), the filter at rest at the initial angles */
  memcpy(in.s, sc->x0, HELI_NX * sizeof(double));
  filter_at_rest(in.s, in.fc);
  for (i = 0; i < HELI_LIMIT_NFAST; ++i) d[i] = 1.0 / sqrt((double)HELI_LIMIT_NFAST);

  for (k = 0; k < n; ++k) {
    if ((brc = budget_spend(budget, k)) != HELI_LIMIT_OK) return brc;
    in.t = (double)k * T; /* t_k = k T */
    if (k >= k0 && !jac_bad) {
      /* tangent dynamics at (t_k, S_k), estimates held */
      jac_in_of(&in, &jin);
      if (heli_sampled_jac_eval(&jin, &jo) != 0) return -1;
      if (heli_sampled_jac_out_nonfinite(&jo) >= 0) jac_bad = 1;
      else logsum += tangent_step(jo.jac, d);
    }
    if (heli_sampled_step_eval(&in, &o) != 0) return -1;
    if (in.t > ts + HELI_LIMIT_SETTLE) {
      n_clip_window++;
      if (fabs(o.v_cmd[HELI_V_V_P]) > lim_p || fabs(o.v_cmd[HELI_V_V_Y]) > lim_y) n_clip++;
    }
    memcpy(in.s, o.s_next, sizeof in.s);
    /* SAFETY of the analysis: a run that leaves the physical range is not carried */
    if (heli_first_nonfinite(in.s, HELI_NS) >= 0 ||
        (((k + 1) % LIMIT_CHUNK == 0 || k + 1 == n) &&
         (fabs(in.s[HELI_S_THETA]) > 3.141592653589793 || fabs(in.s[HELI_S_THETA_DOT]) > 1e3))) {
      out->diverged = 1;
      out->n = k + 1;
      break;
    }
  }
  if (!out->diverged) out->n = n;
  out->clip_fraction = n_clip_window > 0 ? (double)n_clip / (double)n_clip_window : 0.0;
  if (out->diverged || n <= k0 || jac_bad) out->lyapunov = INFINITY;
  else out->lyapunov = logsum / ((double)(n - k0) * T);
  out->carried = !out->diverged && out->lyapunov < 0.0 && out->clip_fraction < HELI_LIMIT_CLIP_MAX;
  return 0;
}

int heli_limit_search(const heli_scenario *sc, double T, double t_end, double t_after, double tol, int sensing,
                      heli_limit_result *out, heli_limit_budget *budget) {
  double tp = sc->pc[HELI_PC_TP], lo = 0.0, hi = tp * (1.0 - 1e-6), r_at;
  heli_limit_run run;
  int rc;
  memset(out, 0, sizeof *out);
  out->T = T;
  out->sensing = sensing;
  if (!(isfinite(tol) && tol > 0.0)) return -1;
  if ((rc = heli_limit_simulate(sc, T, lo, t_end, t_after, sensing, &run, budget)) != 0) return rc;
  out->runs++;
  if (!run.carried) {
    out->ts_max = 0.0;
    out->psi_max = heli_limit_psi_held(sc->pc, 0.0);
    out->lyapunov_at = run.lyapunov;
    out->ts_unstable = 0.0;
    return 0;
  }
  r_at = run.lyapunov;
  if ((rc = heli_limit_simulate(sc, T, hi, t_end, t_after, sensing, &run, budget)) != 0) return rc;
  out->runs++;
  if (run.carried) {
    out->ts_max = hi;
    out->psi_max = heli_limit_psi_held(sc->pc, hi);
    out->lyapunov_at = run.lyapunov;
    out->ts_unstable = INFINITY;
    return 0;
  }
  /* psi grows like 1/(tp - ts): bisect on log(tp - ts) (tight in psi as well as in time) */
  while (hi - lo > tol) {
    double mid = tp - sqrt((tp - lo) * (tp - hi));
    if ((rc = heli_limit_simulate(sc, T, mid, t_end, t_after, sensing, &run, budget)) != 0) return rc;
    out->runs++;
    if (run.carried) {
      lo = mid;
      r_at = run.lyapunov;
    } else {
      hi = mid;
    }
  }
  out->ts_max = lo;
  out->psi_max = heli_limit_psi_held(sc->pc, lo);
  out->lyapunov_at = r_at;
  out->ts_unstable = hi;
  return 0;
}

int heli_limit_check(const heli_scenario *sc, double T, double t_end, int sensing, heli_limit_check_result *out,
                     char *msg, size_t msglen, heli_limit_budget *budget) {
  double ts = sc->pc[HELI_PC_TS];
  const heli_limit_run *r = &out->run;
  int rc;
  memset(out, 0, sizeof *out);
  rc = heli_limit_simulate(sc, T, ts, t_end, HELI_LIMIT_T_AFTER, sensing, &out->run, budget);
  if (rc == HELI_LIMIT_ERR_BUDGET) { /* SAFETY: not shown to be carried: refused like an uncarried gain */
    snprintf(msg, msglen, "gain check at timing.ts = %g s, %.6g Hz: %s; lower timing.tp/timing.ts or the run "
             "time, or --allow-unsafe-gain overrides", ts, 1.0 / T, heli_limit_strerror(rc));
    return 1;
  }
  if (rc != 0) {
    snprintf(msg, msglen, "gain check at timing.ts = %g s, %.6g Hz: %s", ts, 1.0 / T, heli_limit_strerror(rc));
    return rc;
  }
  if (r->carried) {
    snprintf(msg, msglen,
             "timing.ts = %.4g s holds psi = %.4g: carried at %.6g Hz with %s (Lyapunov exponent %.3g/s, "
             "clip on %.2f %% of samples, %.4g s simulated)",
             ts, r->psi, 1.0 / T, heli_limit_sensing_name(sensing), r->lyapunov, 100.0 * r->clip_fraction, r->horizon);
    return 0;
  }
  /* SAFETY: refusing: find the limit so that the message names it */
  rc = heli_limit_search(sc, T, t_end, HELI_LIMIT_T_AFTER, HELI_LIMIT_TOL, sensing, &out->limit, budget);
  if (rc == HELI_LIMIT_ERR_STOPPED) {
    snprintf(msg, msglen, "gain check: %s", heli_limit_strerror(rc));
    return rc;
  }
  if (rc != 0) { /* the configured t_s is not carried: refuse, without the limit */
    snprintf(msg, msglen,
             "timing.ts = %.4g s holds psi = %.4g, not carried at %.6g Hz with %s (%s, Lyapunov exponent %.3g/s, clip "
             "on %.2f %% of samples); the search for the limit stopped: %s; lower timing.ts or raise "
             "rig.sample_rate_hz; --allow-unsafe-gain overrides",
             ts, r->psi, 1.0 / T, heli_limit_sensing_name(sensing), r->diverged ? "diverged" : "not diverged",
             r->lyapunov, 100.0 * r->clip_fraction, heli_limit_strerror(rc));
    return 1;
  }
  out->searched = 1;
  if (out->limit.ts_max <= 0.0 && out->limit.ts_unstable <= 0.0) {
    snprintf(msg, msglen,
             "timing.ts = %.4g s holds psi = %.4g, but %.6g Hz with %s carries no held psi at all (not even t_s = 0, "
             "psi = %.4g); configured run: %s, Lyapunov exponent %.3g/s, clip on %.2f %% of samples; raise "
             "rig.sample_rate_hz or change the gains; --allow-unsafe-gain overrides",
             ts, r->psi, 1.0 / T, heli_limit_sensing_name(sensing), out->limit.psi_max,
             r->diverged ? "diverged" : "not diverged", r->lyapunov, 100.0 * r->clip_fraction);
  } else {
    snprintf(msg, msglen,
             "timing.ts = %.4g s holds psi = %.4g, but %.6g Hz with %s carries at most psi = %.3g (t_s <= %.3f s); "
             "configured run: %s, Lyapunov exponent %.3g/s, clip on %.2f %% of samples; lower timing.ts or raise "
             "rig.sample_rate_hz; --allow-unsafe-gain overrides",
             ts, r->psi, 1.0 / T, heli_limit_sensing_name(sensing), out->limit.psi_max, out->limit.ts_max,
             r->diverged ? "diverged" : "not diverged", r->lyapunov, 100.0 * r->clip_fraction);
  }
  return 1;
}
