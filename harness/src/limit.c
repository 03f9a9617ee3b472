/* The sample-rate limit of the sampled loop: see heli_limit.h (mirrors tools/sampling.py). */
#include "heli_limit.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "heli_layout.h"
#include "heli_sampled.h"

#define HELI_MAX1(n) ((n) > 0 ? (n) : 1)
#define LIMIT_CHUNK 500 /* tools/sampling.py simulate(): range check after every 500 samples */

/* numpy.random.default_rng(0).standard_normal(8) (tools/sampling.py's tangent
 * start vector; tests/test_limit.py compares these against numpy). */
const double HELI_LIMIT_SEED[HELI_LIMIT_NFAST] = {
    0.1257302210933933,  -0.1321048632913019, 0.6404226504432821, 0.10490011715303971,
    -0.535669373161111, 0.36159505490948474, 1.3040000451301372, 0.9470809631292422};

/* The fast part of S (models/sampled.py FAST) is z, then the four filter
 * states: (0, 1, 2, 3, 11, 12, 13, 14); heli_sampled_jac returns it directly. */

typedef char heli_limit_assert_ns[(HELI_NS == 15 && HELI_NFC == 4 && HELI_NX == 11) ? 1 : -1];
typedef char heli_limit_assert_jac[(HELI_SAMPLED_JAC_SIZE_OUT_JAC == HELI_LIMIT_NFAST * HELI_LIMIT_NFAST) ? 1 : -1];

const char *heli_limit_sensing_name(int sensing) {
  return sensing == HELI_LIMIT_SENSING_FILTER ? "the velocity filter" : "ideal sensing";
}

double heli_limit_psi_held(const double *pc, double ts) {
  double tp = pc[HELI_PC_TP];
  int kind = (int)pc[HELI_PC_PSI_KIND];
  if (kind == 1) return 1.0 / (tp - ts);
  if (kind == 2) return pow(tp / (tp - ts), pc[HELI_PC_PSI_M]);
  return tp / (tp - ts);
}

double heli_limit_ts_for_psi(const double *pc, double psi) {
  double lo = 0.0, hi = pc[HELI_PC_TP];
  if (psi <= heli_limit_psi_held(pc, 0.0)) return 0.0;
  while (hi - lo > 1e-12 * (hi > 1.0 ? hi : 1.0)) {
    double mid = 0.5 * (lo + hi);
    if (heli_limit_psi_held(pc, mid) < psi) lo = mid;
    else hi = mid;
  }
  return lo;
}

/* Tustin coefficients [b0, b2, a1, a2] in the floating-point order of
 * heli_velfilt_init (sensing.c) and models/sampled.py velfilt_coefficients. */
static int velfilt_coefficients(double wc, double zeta, double T, double fc[HELI_NFC]) {
  double K, a0;
  if (!(isfinite(wc) && wc > 0.0 && isfinite(zeta) && zeta > 0.0 && isfinite(T) && T > 0.0)) return -1;
  K = 2.0 / T;
  a0 = K * K + 2.0 * zeta * wc * K + wc * wc;
  fc[0] = wc * wc * K / a0;
  fc[1] = -fc[0];
  fc[2] = 2.0 * (wc * wc - K * K) / a0;
  fc[3] = (K * K - 2.0 * zeta * wc * K + wc * wc) / a0;
  return 0;
}

int heli_limit_simulate(const heli_scenario *sc, double T, double ts, double t_end, double t_after, int sensing,
                        heli_limit_run *out) {
  double pc[HELI_NPC], fc[HELI_NFC], s[HELI_NS], sn[HELI_NS], v_cmd[HELI_NV], jac[HELI_SAMPLED_JAC_SIZE_OUT_JAC];
  double d[HELI_LIMIT_NFAST], dn[HELI_LIMIT_NFAST], t, sens, horizon, nrm, logsum = 0.0, lim_p, lim_y;
  const casadi_real *arg_s[HELI_MAX1(heli_sampled_step_SZ_ARG)], *arg_j[HELI_MAX1(heli_sampled_jac_SZ_ARG)];
  casadi_real *res_s[HELI_MAX1(heli_sampled_step_SZ_RES)], *res_j[HELI_MAX1(heli_sampled_jac_SZ_RES)];
  casadi_int iw_s[HELI_MAX1(heli_sampled_step_SZ_IW)], iw_j[HELI_MAX1(heli_sampled_jac_SZ_IW)];
  casadi_real w_s[HELI_MAX1(heli_sampled_step_SZ_W)], w_j[HELI_MAX1(heli_sampled_jac_SZ_W)];
  long n, k, k0, n_clip_window = 0, n_clip = 0;
  int i, j, jac_bad = 0;

  memset(out, 0, sizeof *out);
  if (!(isfinite(T) && T > 0.0 && isfinite(t_end) && t_end > 0.0 && isfinite(t_after) && t_after >= 0.0))
    return -1;
  if (!(isfinite(ts) && ts >= 0.0 && ts < sc->pc[HELI_PC_TP])) return -1;
  if (sensing != HELI_LIMIT_SENSING_IDEAL && sensing != HELI_LIMIT_SENSING_FILTER) return -1;
  if (velfilt_coefficients(sc->rig.vel_wc, sc->rig.vel_zeta, T, fc) != 0) return -1;
  memcpy(pc, sc->pc, sizeof pc);
  pc[HELI_PC_TS] = ts;
  sens = (double)sensing;
  horizon = t_end > ts + t_after ? t_end : ts + t_after;
  n = (long)llround(horizon / T);
  k0 = (long)ceil(ts / T);
  lim_p = sc->pp[HELI_PP_V_MAX_P];
  lim_y = sc->pp[HELI_PP_V_MAX_Y];
  out->ts = ts;
  out->psi = heli_limit_psi_held(pc, ts);
  out->horizon = horizon;

  /* S(0): X(0), the filter at rest at the initial angles (heli_velfilt_reset: s1 = s2 = b2 x0) */
  memcpy(s, sc->x0, HELI_NX * sizeof(double));
  s[11] = fc[1] * sc->x0[HELI_X_THETA];
  s[12] = fc[1] * sc->x0[HELI_X_THETA];
  s[13] = fc[1] * sc->x0[HELI_X_PSI];
  s[14] = fc[1] * sc->x0[HELI_X_PSI];
  nrm = 0.0;
  for (i = 0; i < HELI_LIMIT_NFAST; ++i) nrm += HELI_LIMIT_SEED[i] * HELI_LIMIT_SEED[i];
  nrm = sqrt(nrm);
  for (i = 0; i < HELI_LIMIT_NFAST; ++i) d[i] = HELI_LIMIT_SEED[i] / nrm;

  arg_s[HELI_SAMPLED_STEP_IN_T] = &t;
  arg_s[HELI_SAMPLED_STEP_IN_PERIOD] = &T;
  arg_s[HELI_SAMPLED_STEP_IN_S] = s;
  arg_s[HELI_SAMPLED_STEP_IN_REFP] = sc->refp;
  arg_s[HELI_SAMPLED_STEP_IN_PC] = pc;
  arg_s[HELI_SAMPLED_STEP_IN_PP] = sc->pp;
  arg_s[HELI_SAMPLED_STEP_IN_FC] = fc;
  arg_s[HELI_SAMPLED_STEP_IN_SENSING] = &sens;
  res_s[HELI_SAMPLED_STEP_OUT_S_NEXT] = sn;
  res_s[HELI_SAMPLED_STEP_OUT_V_CMD] = v_cmd;
  for (i = 0; i < heli_sampled_jac_SZ_ARG; ++i) arg_j[i] = arg_s[i];
  res_j[HELI_SAMPLED_JAC_OUT_JAC] = jac;

  for (k = 0; k < n; ++k) {
    t = (double)k * T; /* t_k = k T, as np.arange(n + 1) * T */
    if (k >= k0 && !jac_bad) {
      /* tangent dynamics at (t_k, S_k): d <- J_k d, renormalised */
      if (heli_sampled_jac(arg_j, res_j, iw_j, w_j, 0) != 0) return -1;
      for (i = 0; i < HELI_LIMIT_NFAST * HELI_LIMIT_NFAST; ++i)
        if (!isfinite(jac[i])) jac_bad = 1;
      if (!jac_bad) {
        nrm = 0.0;
        for (i = 0; i < HELI_LIMIT_NFAST; ++i) {
          double acc = 0.0;
          for (j = 0; j < HELI_LIMIT_NFAST; ++j) acc += jac[j * HELI_LIMIT_NFAST + i] * d[j]; /* column-major */
          dn[i] = acc;
          nrm += acc * acc;
        }
        nrm = sqrt(nrm);
        logsum += nrm > 0.0 ? log(nrm) : -745.0;
        for (i = 0; i < HELI_LIMIT_NFAST; ++i) d[i] = nrm > 0.0 ? dn[i] / nrm : dn[i];
      }
    }
    if (heli_sampled_step(arg_s, res_s, iw_s, w_s, 0) != 0) return -1;
    if (t > ts + HELI_LIMIT_SETTLE) {
      n_clip_window++;
      if (fabs(v_cmd[0]) > lim_p || fabs(v_cmd[1]) > lim_y) n_clip++;
    }
    memcpy(s, sn, sizeof s);
    /* SAFETY of the analysis: a run that leaves the physical range is not carried */
    for (i = 0; i < HELI_NS; ++i)
      if (!isfinite(s[i])) break;
    if (i < HELI_NS || (((k + 1) % LIMIT_CHUNK == 0 || k + 1 == n) &&
                        (fabs(s[HELI_S_THETA]) > 3.141592653589793 || fabs(s[HELI_S_THETA_DOT]) > 1e3))) {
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
                      heli_limit_result *out) {
  double tp = sc->pc[HELI_PC_TP], lo = 0.0, hi = tp * (1.0 - 1e-6), r_at;
  heli_limit_run run;
  memset(out, 0, sizeof *out);
  out->T = T;
  out->sensing = sensing;
  if (!(isfinite(tol) && tol > 0.0)) return -1;
  if (heli_limit_simulate(sc, T, lo, t_end, t_after, sensing, &run) != 0) return -1;
  out->runs++;
  if (!run.carried) {
    out->ts_max = 0.0;
    out->psi_max = heli_limit_psi_held(sc->pc, 0.0);
    out->lyapunov_at = run.lyapunov;
    out->ts_unstable = 0.0;
    return 0;
  }
  r_at = run.lyapunov;
  if (heli_limit_simulate(sc, T, hi, t_end, t_after, sensing, &run) != 0) return -1;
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
    if (heli_limit_simulate(sc, T, mid, t_end, t_after, sensing, &run) != 0) return -1;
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
                     char *msg, size_t msglen) {
  double ts = sc->pc[HELI_PC_TS];
  const heli_limit_run *r = &out->run;
  memset(out, 0, sizeof *out);
  if (heli_limit_simulate(sc, T, ts, t_end, HELI_LIMIT_T_AFTER, sensing, &out->run) != 0) {
    snprintf(msg, msglen, "gain check: the sampled-loop simulation failed (T = %g s, timing.ts = %g s)", T, ts);
    return -1;
  }
  if (r->carried) {
    snprintf(msg, msglen,
             "timing.ts = %.4g s holds psi = %.4g: carried at %.6g Hz with %s (Lyapunov exponent %.3g/s, "
             "clip on %.2f %% of samples, %.4g s simulated)",
             ts, r->psi, 1.0 / T, heli_limit_sensing_name(sensing), r->lyapunov, 100.0 * r->clip_fraction, r->horizon);
    return 0;
  }
  /* SAFETY: refusing: find the limit so that the message names it */
  if (heli_limit_search(sc, T, t_end, HELI_LIMIT_T_AFTER, HELI_LIMIT_TOL, sensing, &out->limit) != 0) {
    snprintf(msg, msglen, "gain check: the limit search failed (T = %g s)", T);
    return -1;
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
