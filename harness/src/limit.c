/* The sample-rate limit of the sampled loop: see heli_limit.h (its Python oracle: tests/sampling_oracle.py). */
#define _POSIX_C_SOURCE 200809L /* clock_gettime */
#include "heli_limit.h"

#include <math.h>
#include <stdio.h>
#include <string.h>
#include <time.h>

#include "common.h"
#include "heli_api.h"
#include "heli_estimator.h"
#include "heli_layout.h"

#define LIMIT_CHUNK 500 /* range check after every 500 samples (as the oracle tests/sampling_oracle.py) */

/* The tangent start vector: all slots equal, unit norm (tests/sampling_oracle.py uses the same). */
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
  switch (sensing) {
    case HELI_LIMIT_SENSING_FILTER: return "the velocity filter";
    case HELI_LIMIT_SENSING_KALMAN: return "the Kalman estimator";
    default: return "ideal sensing";
  }
}

int heli_limit_sensing_of(int estimator) {
  return estimator == HELI_ESTIMATOR_KALMAN ? HELI_LIMIT_SENSING_KALMAN : HELI_LIMIT_SENSING_FILTER;
}

const char *heli_limit_sensing_key(int sensing) {
  switch (sensing) {
    case HELI_LIMIT_SENSING_FILTER: return "filter";
    case HELI_LIMIT_SENSING_KALMAN: return "kalman";
    default: return "ideal";
  }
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

/* The sampled map of one sensing and delay (models/sampled.py): heli_sampled_step/_jac (ideal, filter) or
 * heli_sampled_kf_step/_jac (kalman); with rig.delay_samples = 1 their delayed versions
 * heli_sampled_delay_step/_jac and heli_sampled_kf_delay_step/_jac (the state carries the held volts);
 * behind one interface so that the run below is written once. */
typedef struct {
  int sensing;
  int delay;                        /* 0 or 1: rig.delay_samples */
  int ns, nfast;                    /* state size (HELI_NS, HELI_NSK, HELI_NSD, HELI_NSKD) and its fast part */
  heli_sampled_step_in f;           /* ideal, filter */
  heli_sampled_kf_step_in k;        /* kalman */
  heli_sampled_delay_step_in fd;    /* ideal, filter, delay 1 */
  heli_sampled_kf_delay_step_in kd; /* kalman, delay 1 */
  double *s;                        /* the state slot of the active in-struct */
} limit_map;

HELI_STATIC_ASSERT(HELI_LIMIT_NFAST_KALMAN * HELI_LIMIT_NFAST_KALMAN == HELI_SAMPLED_KF_JAC_SIZE_OUT_JAC,
                   kf_jac_is_nfast_squared);
/* the range check reads theta and theta_dot at the Z slots of either state (X, then the rest) */
HELI_STATIC_ASSERT(HELI_S_THETA == HELI_Z_THETA && HELI_SK_THETA == HELI_Z_THETA && HELI_S_THETA_DOT == HELI_Z_THETA_DOT &&
                       HELI_SK_THETA_DOT == HELI_Z_THETA_DOT,
                   z_leads_both_states);
/* each Jacobian export takes the ports of its step (map_jac copies the step's in-struct) */
HELI_STATIC_ASSERT(sizeof(heli_sampled_jac_in) == sizeof(heli_sampled_step_in), jac_takes_the_step_ports);
HELI_STATIC_ASSERT(sizeof(heli_sampled_kf_jac_in) == sizeof(heli_sampled_kf_step_in), kf_jac_takes_the_step_ports);
HELI_STATIC_ASSERT(sizeof(heli_sampled_delay_jac_in) == sizeof(heli_sampled_delay_step_in),
                   delay_jac_takes_the_step_ports);
HELI_STATIC_ASSERT(sizeof(heli_sampled_kf_delay_jac_in) == sizeof(heli_sampled_kf_delay_step_in),
                   kf_delay_jac_takes_the_step_ports);
HELI_STATIC_ASSERT(HELI_LIMIT_NFAST_DELAY * HELI_LIMIT_NFAST_DELAY == HELI_SAMPLED_DELAY_JAC_SIZE_OUT_JAC,
                   delay_jac_is_nfast_squared);
HELI_STATIC_ASSERT(HELI_LIMIT_NFAST_KALMAN_DELAY * HELI_LIMIT_NFAST_KALMAN_DELAY ==
                       HELI_SAMPLED_KF_DELAY_JAC_SIZE_OUT_JAC,
                   kf_delay_jac_is_nfast_squared);
/* the delayed states lead with the undelayed ones (X, then the filter or the prior), the held volts last */
HELI_STATIC_ASSERT(HELI_SD_FILT_Y_S2 == HELI_S_FILT_Y_S2 && HELI_SKD_KF_D_Y == HELI_SK_KF_D_Y &&
                       HELI_SD_HELD_V_P == HELI_NS && HELI_SKD_HELD_V_P == HELI_NSK && HELI_NSD == HELI_NS + HELI_NV &&
                       HELI_NSKD == HELI_NSK + HELI_NV,
                   delayed_states_extend_the_undelayed);

/* delay 1: the delayed map's in-struct from the undelayed one, the held volts 0 V (nothing written before k = 0,
 * as heli_sim --mode rig --delay 1 and heli_rig with rig.delay_samples = 1 write 0 V first) */
static void map_delay_init(limit_map *m) {
  m->delay = 1;
  if (m->sensing == HELI_LIMIT_SENSING_KALMAN) {
    heli_sampled_kf_delay_step_in *d = &m->kd;
    d->period = m->k.period;
    memcpy(d->refp, m->k.refp, sizeof d->refp);
    memcpy(d->pc, m->k.pc, sizeof d->pc);
    memcpy(d->pp, m->k.pp, sizeof d->pp);
    memcpy(d->pp_true, m->k.pp_true, sizeof d->pp_true);
    memcpy(d->l, m->k.l, sizeof d->l);
    d->substeps = m->k.substeps;
    memcpy(d->skd, m->k.sk, sizeof m->k.sk);
    d->skd[HELI_SKD_HELD_V_P] = d->skd[HELI_SKD_HELD_V_Y] = 0.0;
    m->ns = HELI_NSKD;
    m->nfast = HELI_LIMIT_NFAST_KALMAN_DELAY;
    m->s = d->skd;
  } else {
    heli_sampled_delay_step_in *d = &m->fd;
    d->period = m->f.period;
    memcpy(d->refp, m->f.refp, sizeof d->refp);
    memcpy(d->pc, m->f.pc, sizeof d->pc);
    memcpy(d->pp, m->f.pp, sizeof d->pp);
    memcpy(d->pp_true, m->f.pp_true, sizeof d->pp_true);
    memcpy(d->fc, m->f.fc, sizeof d->fc);
    d->sensing = m->f.sensing;
    memcpy(d->sd, m->f.s, sizeof m->f.s);
    d->sd[HELI_SD_HELD_V_P] = d->sd[HELI_SD_HELD_V_Y] = 0.0;
    m->ns = HELI_NSD;
    m->nfast = HELI_LIMIT_NFAST_DELAY;
    m->s = d->sd;
  }
}

/* The map's parameters at period T and freeze time ts, and its state at k = 0:
 * ideal/filter: X(0), the filter at rest at the initial angles (heli_velfilt_reset: s1 = s2 = b2 x0);
 * kalman: X(0), the estimator's prior at rest at the initial angles (heli_kf_start), its gain at T
 * (heli_kf_gain, as heli_rig computes it at start-up). Returns 0 or -1. */
static int map_init_undelayed(limit_map *m, const heli_scenario *sc, double T, double ts, int sensing) {
  memset(m, 0, sizeof *m);
  m->sensing = sensing;
  if (sensing == HELI_LIMIT_SENSING_KALMAN) {
    heli_sampled_kf_step_in *in = &m->k;
    char msg[256];
    long iters;
    if (sc->est.substeps < 1) return -1; /* above: the readers' bound (schema hi = MAX_SUBSTEPS) */
    if (heli_kf_gain(sc, T, in->l, &iters, msg, sizeof msg) != 0) return -1;
    memcpy(in->pc, sc->pc, sizeof in->pc);
    in->pc[HELI_PC_TS] = ts;
    memcpy(in->refp, sc->refp, sizeof in->refp);
    memcpy(in->pp, sc->pp, sizeof in->pp);
    memcpy(in->pp_true, sc->pp_true, sizeof in->pp_true);
    in->period = T;
    in->substeps = (double)sc->est.substeps;
    memcpy(in->sk, sc->x0, HELI_NX * sizeof(double));
    in->sk[HELI_SK_KF_THETA] = sc->x0[HELI_X_THETA];
    in->sk[HELI_SK_KF_PSI] = sc->x0[HELI_X_PSI];
    m->ns = HELI_NSK;
    m->nfast = HELI_LIMIT_NFAST_KALMAN;
    m->s = in->sk;
    return 0;
  } else {
    heli_sampled_step_in *in = &m->f;
    heli_velfilt_coeffs_in fin;
    heli_velfilt_coeffs_out fout;
    fin.wc = sc->rig.vel_wc;
    fin.zeta = sc->rig.vel_zeta;
    fin.period = T;
    if (!(fin.wc > 0.0 && fin.zeta > 0.0) || heli_velfilt_coeffs_eval(&fin, &fout) != 0 ||
        heli_velfilt_coeffs_out_nonfinite(&fout) >= 0)
      return -1;
    memcpy(in->fc, fout.fc, sizeof in->fc);
    memcpy(in->pc, sc->pc, sizeof in->pc);
    in->pc[HELI_PC_TS] = ts;
    memcpy(in->refp, sc->refp, sizeof in->refp);
    memcpy(in->pp, sc->pp, sizeof in->pp);
    memcpy(in->pp_true, sc->pp_true, sizeof in->pp_true);
    in->period = T;
    in->sensing = (double)sensing;
    memcpy(in->s, sc->x0, HELI_NX * sizeof(double));
    in->s[HELI_S_FILT_P_S1] = in->fc[HELI_FC_B2] * in->s[HELI_S_THETA];
    in->s[HELI_S_FILT_P_S2] = in->fc[HELI_FC_B2] * in->s[HELI_S_THETA];
    in->s[HELI_S_FILT_Y_S1] = in->fc[HELI_FC_B2] * in->s[HELI_S_PSI];
    in->s[HELI_S_FILT_Y_S2] = in->fc[HELI_FC_B2] * in->s[HELI_S_PSI];
    m->ns = HELI_NS;
    m->nfast = HELI_LIMIT_NFAST;
    m->s = in->s;
    return 0;
  }
}

/* The map of the scenario's rig.delay_samples (0 or 1; SAFETY: any other value is refused). Returns 0 or -1. */
static int map_init(limit_map *m, const heli_scenario *sc, double T, double ts, int sensing) {
  if (sc->rig.delay_samples != 0 && sc->rig.delay_samples != 1) return -1;
  if (map_init_undelayed(m, sc, T, ts, sensing) != 0) return -1;
  if (sc->rig.delay_samples == 1) map_delay_init(m);
  return 0;
}

/* The Jacobian of the fast part at (t, S) into jac (nfast x nfast, column-major); 0, 1 non-finite, -1 failed.
 * Each Jacobian export takes the ports of its step. */
static int map_jac(limit_map *m, double t, double *jac) {
  if (m->delay && m->sensing == HELI_LIMIT_SENSING_KALMAN) {
    heli_sampled_kf_delay_jac_in jin;
    heli_sampled_kf_delay_jac_out jo;
    m->kd.t = t;
    memcpy(&jin, &m->kd, sizeof jin);
    if (heli_sampled_kf_delay_jac_eval(&jin, &jo) != 0) return -1;
    if (heli_sampled_kf_delay_jac_out_nonfinite(&jo) >= 0) return 1;
    memcpy(jac, jo.jac, sizeof jo.jac);
  } else if (m->delay) {
    heli_sampled_delay_jac_in jin;
    heli_sampled_delay_jac_out jo;
    m->fd.t = t;
    memcpy(&jin, &m->fd, sizeof jin);
    if (heli_sampled_delay_jac_eval(&jin, &jo) != 0) return -1;
    if (heli_sampled_delay_jac_out_nonfinite(&jo) >= 0) return 1;
    memcpy(jac, jo.jac, sizeof jo.jac);
  } else if (m->sensing == HELI_LIMIT_SENSING_KALMAN) {
    heli_sampled_kf_jac_in jin;
    heli_sampled_kf_jac_out jo;
    m->k.t = t;
    memcpy(&jin, &m->k, sizeof jin);
    if (heli_sampled_kf_jac_eval(&jin, &jo) != 0) return -1;
    if (heli_sampled_kf_jac_out_nonfinite(&jo) >= 0) return 1;
    memcpy(jac, jo.jac, sizeof jo.jac);
  } else {
    heli_sampled_jac_in jin;
    heli_sampled_jac_out jo;
    m->f.t = t;
    memcpy(&jin, &m->f, sizeof jin);
    if (heli_sampled_jac_eval(&jin, &jo) != 0) return -1;
    if (heli_sampled_jac_out_nonfinite(&jo) >= 0) return 1;
    memcpy(jac, jo.jac, sizeof jo.jac);
  }
  return 0;
}

/* S <- the map's S_{k+1} at t; v_cmd: the volts commanded at t. Returns 0 or -1. */
static int map_step(limit_map *m, double t, double v_cmd[HELI_NV]) {
  if (m->delay && m->sensing == HELI_LIMIT_SENSING_KALMAN) {
    heli_sampled_kf_delay_step_out o;
    m->kd.t = t;
    if (heli_sampled_kf_delay_step_eval(&m->kd, &o) != 0) return -1;
    memcpy(m->kd.skd, o.skd_next, sizeof o.skd_next);
    memcpy(v_cmd, o.v_cmd, sizeof o.v_cmd);
  } else if (m->delay) {
    heli_sampled_delay_step_out o;
    m->fd.t = t;
    if (heli_sampled_delay_step_eval(&m->fd, &o) != 0) return -1;
    memcpy(m->fd.sd, o.sd_next, sizeof o.sd_next);
    memcpy(v_cmd, o.v_cmd, sizeof o.v_cmd);
  } else if (m->sensing == HELI_LIMIT_SENSING_KALMAN) {
    heli_sampled_kf_step_out o;
    m->k.t = t;
    if (heli_sampled_kf_step_eval(&m->k, &o) != 0) return -1;
    memcpy(m->k.sk, o.sk_next, sizeof o.sk_next);
    memcpy(v_cmd, o.v_cmd, sizeof o.v_cmd);
  } else {
    heli_sampled_step_out o;
    m->f.t = t;
    if (heli_sampled_step_eval(&m->f, &o) != 0) return -1;
    memcpy(m->f.s, o.s_next, sizeof o.s_next);
    memcpy(v_cmd, o.v_cmd, sizeof o.v_cmd);
  }
  return 0;
}

/* d <- J d / |J d|; returns log |J d| (column-major nf x nf J). */
static double tangent_step(const double *jac, double *d, int nf) {
  double dn[HELI_LIMIT_NFAST_MAX], nrm = 0.0;
  int i, j;
  for (i = 0; i < nf; ++i) {
    double acc = 0.0;
    for (j = 0; j < nf; ++j) acc += jac[j * nf + i] * d[j];
    dn[i] = acc;
    nrm += acc * acc;
  }
  nrm = sqrt(nrm);
  for (i = 0; i < nf; ++i) d[i] = nrm > 0.0 ? dn[i] / nrm : dn[i];
  return nrm > 0.0 ? log(nrm) : -745.0;
}

int heli_limit_simulate(const heli_scenario *sc, double T, double ts, double t_end, double t_after, int sensing,
                        heli_limit_run *out, heli_limit_budget *budget) {
  limit_map map;
  double d[HELI_LIMIT_NFAST_MAX], jac[HELI_LIMIT_NFAST_MAX * HELI_LIMIT_NFAST_MAX], v_cmd[HELI_NV];
  double horizon, logsum = 0.0, lim_p, lim_y;
  long n, k, k0, n_clip_window = 0, n_clip = 0;
  int i, jac_bad = 0, brc;

  memset(out, 0, sizeof *out);
  if (!(isfinite(T) && T > 0.0 && isfinite(t_end) && t_end > 0.0 && isfinite(t_after) && t_after >= 0.0))
    return -1;
  if (!(isfinite(ts) && ts >= 0.0 && ts < sc->pc[HELI_PC_TP])) return -1;
  if (sensing != HELI_LIMIT_SENSING_IDEAL && sensing != HELI_LIMIT_SENSING_FILTER &&
      sensing != HELI_LIMIT_SENSING_KALMAN)
    return -1;
  if (map_init(&map, sc, T, ts, sensing) != 0) return -1;
  horizon = t_end > ts + t_after ? t_end : ts + t_after;
  n = (long)llround(horizon / T);
  k0 = (long)ceil(ts / T);
  lim_p = sc->pp[HELI_PP_V_MAX_P];
  lim_y = sc->pp[HELI_PP_V_MAX_Y];
  out->ts = ts;
  out->psi = heli_limit_psi_held(sc->pc, ts);
  out->horizon = horizon;
  for (i = 0; i < map.nfast; ++i) d[i] = 1.0 / sqrt((double)map.nfast);

  for (k = 0; k < n; ++k) {
    double t = (double)k * T; /* t_k = k T */
    if ((brc = budget_spend(budget, k)) != HELI_LIMIT_OK) return brc;
    if (k >= k0 && !jac_bad) {
      /* tangent dynamics at (t_k, S_k), estimates held */
      int jrc = map_jac(&map, t, jac);
      if (jrc < 0) return -1;
      if (jrc > 0) jac_bad = 1;
      else logsum += tangent_step(jac, d, map.nfast);
    }
    if (map_step(&map, t, v_cmd) != 0) return -1;
    if (t > ts + HELI_LIMIT_SETTLE) {
      n_clip_window++;
      if (fabs(v_cmd[HELI_V_V_P]) > lim_p || fabs(v_cmd[HELI_V_V_Y]) > lim_y) n_clip++;
    }
    /* SAFETY of the analysis: a run that leaves the physical range is not carried */
    if (heli_first_nonfinite(map.s, map.ns) >= 0 ||
        (((k + 1) % LIMIT_CHUNK == 0 || k + 1 == n) &&
         (fabs(map.s[HELI_Z_THETA]) > 3.141592653589793 || fabs(map.s[HELI_Z_THETA_DOT]) > 1e3))) {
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
  char what[128]; /* the sensing, and the delay when there is one */
  int rc;
  memset(out, 0, sizeof *out);
  snprintf(what, sizeof what, "%s%s", heli_limit_sensing_name(sensing),
           sc->rig.delay_samples == 1 ? " and a one-sample delay (rig.delay_samples = 1)" : "");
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
             ts, r->psi, 1.0 / T, what, r->lyapunov, 100.0 * r->clip_fraction, r->horizon);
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
             ts, r->psi, 1.0 / T, what, r->diverged ? "diverged" : "not diverged",
             r->lyapunov, 100.0 * r->clip_fraction, heli_limit_strerror(rc));
    return 1;
  }
  out->searched = 1;
  if (out->limit.ts_max <= 0.0 && out->limit.ts_unstable <= 0.0) {
    snprintf(msg, msglen,
             "timing.ts = %.4g s holds psi = %.4g, but %.6g Hz with %s carries no held psi at all (not even t_s = 0, "
             "psi = %.4g); configured run: %s, Lyapunov exponent %.3g/s, clip on %.2f %% of samples; raise "
             "rig.sample_rate_hz or change the gains; --allow-unsafe-gain overrides",
             ts, r->psi, 1.0 / T, what, out->limit.psi_max,
             r->diverged ? "diverged" : "not diverged", r->lyapunov, 100.0 * r->clip_fraction);
  } else {
    snprintf(msg, msglen,
             "timing.ts = %.4g s holds psi = %.4g, but %.6g Hz with %s carries at most psi = %.3g (t_s <= %.3f s); "
             "configured run: %s, Lyapunov exponent %.3g/s, clip on %.2f %% of samples; lower timing.ts or raise "
             "rig.sample_rate_hz; --allow-unsafe-gain overrides",
             ts, r->psi, 1.0 / T, what, out->limit.psi_max, out->limit.ts_max,
             r->diverged ? "diverged" : "not diverged", r->lyapunov, 100.0 * r->clip_fraction);
  }
  return 1;
}
