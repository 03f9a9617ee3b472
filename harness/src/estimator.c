/* The rig's state estimator: see heli_estimator.h (the model: models/estimator.py). */
#include "heli_estimator.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "common.h"
#include "heli_api.h"

/* The inputs of heli_kf_setup for the scenario at period T. */
static void setup_in_of(const heli_scenario *sc, double T, heli_kf_setup_in *in) {
  memcpy(in->pp, sc->pp, sizeof in->pp);
  in->period = T;
  in->q_acc = sc->est.q_acc;
  in->q_dist = sc->est.q_dist;
  in->counts_p = sc->rig.enc_counts_p;
  in->counts_y = sc->rig.enc_counts_y;
}

int heli_kf_gain(const heli_scenario *sc, double T, double l[HELI_NKL], long *iterations, char *msg,
                 size_t msglen) {
  /* on the stack (about 2 KB): reentrant, so the gain check's thread (heli_limit.h) may call it too */
  heli_kf_setup_in sin_;
  heli_kf_setup_out sout;
  heli_kf_riccati_in rin;
  heli_kf_riccati_out rout;
  long k;
  *iterations = 0;
  setup_in_of(sc, T, &sin_);
  if (heli_kf_setup_eval(&sin_, &sout) != 0 || heli_kf_setup_out_nonfinite(&sout) >= 0) {
    snprintf(msg, msglen, "estimator: the model's discretisation (heli_kf_setup) failed at T = %g s", T);
    return -1;
  }
  memset(rin.p, 0, sizeof rin.p); /* P = 0: the iteration rises monotonically to the fixed point */
  memcpy(rin.ad, sout.ad, sizeof rin.ad);
  memcpy(rin.qdisc, sout.qdisc, sizeof rin.qdisc);
  memcpy(rin.r, sout.r, sizeof rin.r);
  for (k = 0; k < HELI_KF_GAIN_MAX_ITER; ++k) {
    if (heli_kf_riccati_eval(&rin, &rout) != 0 || heli_first_nonfinite(rout.p_next, HELI_NXH * HELI_NXH) >= 0 ||
        heli_first_nonfinite(rout.l, HELI_NKL) >= 0) {
      snprintf(msg, msglen, "estimator gain: non-finite Riccati iterate at step %ld", k + 1);
      return -1;
    }
    if (rout.converged != 0.0) {
      memcpy(l, rout.l, sizeof rout.l);
      *iterations = k + 1;
      return 0;
    }
    memcpy(rin.p, rout.p_next, sizeof rin.p);
  }
  /* SAFETY: no gain that is not the converged one */
  snprintf(msg, msglen, "estimator gain: the Riccati iteration did not converge in %ld steps (delta %.3g)",
           HELI_KF_GAIN_MAX_ITER, rout.delta);
  return -1;
}

int heli_kf_init(heli_kf *kf, const heli_scenario *sc, double T, const double rad_per_count[HELI_NYM], char *msg,
                 size_t msglen) {
  memset(kf, 0, sizeof *kf);
  if (!(isfinite(T) && T > 0.0) || sc->est.substeps < 1) {
    snprintf(msg, msglen, "estimator: unusable period or estimator.substeps");
    return -1;
  }
  if (heli_kf_gain(sc, T, kf->l, &kf->gain_iterations, msg, msglen) != 0) return -1;
  {
    heli_kf_setup_in sin_;
    heli_kf_setup_out sout;
    heli_kf_input_gain_in gin;
    heli_kf_input_gain_out gout;
    setup_in_of(sc, T, &sin_);
    memcpy(gin.pp, sc->pp, sizeof gin.pp);
    if (heli_kf_setup_eval(&sin_, &sout) != 0 || heli_kf_setup_out_nonfinite(&sout) >= 0 ||
        heli_kf_input_gain_eval(&gin, &gout) != 0 || heli_kf_input_gain_out_nonfinite(&gout) >= 0) {
      snprintf(msg, msglen, "estimator: the innovation allowance's model (heli_kf_setup, heli_kf_input_gain) failed");
      return -1;
    }
    memcpy(kf->ad, sout.ad, sizeof kf->ad);
    memcpy(kf->bacc, gout.bacc, sizeof kf->bacc);
  }
  kf->innov_model_error = sc->est.innov_model_error;
  memcpy(kf->pp, sc->pp, sizeof kf->pp);
  kf->substeps = sc->est.substeps;
  kf->h = T / (double)sc->est.substeps; /* models/estimator.py predict: h = T / substeps */
  kf->innov_lim[HELI_YM_THETA] = sc->est.innov_limit_counts * rad_per_count[HELI_YM_THETA];
  kf->innov_lim[HELI_YM_PSI] = sc->est.innov_limit_counts * rad_per_count[HELI_YM_PSI];
  kf->innov_periods = sc->est.innov_periods;
  return 0;
}

void heli_kf_start(heli_kf *kf, const double y[HELI_NYM]) {
  memset(kf->x_prior, 0, sizeof kf->x_prior);
  kf->x_prior[HELI_XH_THETA] = y[HELI_YM_THETA];
  kf->x_prior[HELI_XH_PSI] = y[HELI_YM_PSI];
  kf->innov_streak = 0;
  memset(kf->w, 0, sizeof kf->w); /* at rest, nothing written yet: v = 0 before the first write */
  memset(kf->v_prev, 0, sizeof kf->v_prev);
  kf->started = 1;
}

int heli_kf_update(heli_kf *kf, const double y[HELI_NYM]) {
  heli_kf_correct_in in;
  heli_kf_correct_out out;
  memcpy(in.xh, kf->x_prior, sizeof in.xh);
  memcpy(in.y, y, sizeof in.y);
  memcpy(in.l, kf->l, sizeof in.l);
  if (heli_kf_correct_eval(&in, &out) != 0 || heli_kf_correct_out_nonfinite(&out) >= 0) return -1;
  memcpy(kf->x_post, out.xh_post, sizeof kf->x_post);
  memcpy(kf->innov, out.innov, sizeof kf->innov);
  /* SAFETY: a measurement the model cannot explain, period after period, is a fault (a slipping or
   * stuck encoder, a wrong sign, a plant far from the model): the estimate is not to be trusted.
   * The bound tolerates a model error of innov_model_error in the input acceleration (heli_estimator.h). */
  kf->innov_bound[HELI_YM_THETA] = kf->innov_lim[HELI_YM_THETA] + kf->innov_model_error * fabs(kf->w[HELI_XH_THETA]);
  kf->innov_bound[HELI_YM_PSI] = kf->innov_lim[HELI_YM_PSI] + kf->innov_model_error * fabs(kf->w[HELI_XH_PSI]);
  if (!(fabs(out.innov[HELI_YM_THETA]) <= kf->innov_bound[HELI_YM_THETA]) ||
      !(fabs(out.innov[HELI_YM_PSI]) <= kf->innov_bound[HELI_YM_PSI])) /* a NaN bound counts as beyond */
    kf->innov_streak++;
  else
    kf->innov_streak = 0;
  return kf->innov_streak >= kf->innov_periods ? 1 : 0;
}

static int predict_from(heli_kf *kf, const double x0[HELI_NXH], long periods) {
  heli_kf_predict_in in;
  heli_kf_predict_out out;
  long j;
  int i;
  in.h = kf->h;
  memcpy(in.xh, x0, sizeof in.xh);
  memcpy(in.v, kf->v_last, sizeof in.v);
  memcpy(in.pp, kf->pp, sizeof in.pp);
  for (j = 0; j < periods; ++j)
    for (i = 0; i < kf->substeps; ++i) { /* models/estimator.py predict */
      if (heli_kf_predict_eval(&in, &out) != 0) return -1;
      memcpy(in.xh, out.xh_next, sizeof in.xh);
    }
  if (heli_first_nonfinite(in.xh, HELI_NXH) >= 0) return -1;
  memcpy(kf->x_prior, in.xh, sizeof kf->x_prior);
  return 0;
}

/* The allowance's error state through `periods` periods with v written at the first (heli_kf_mismatch). */
static int mismatch_from(heli_kf *kf, const double v[HELI_NV], long periods) {
  heli_kf_mismatch_in in;
  heli_kf_mismatch_out out;
  long j;
  memcpy(in.w, kf->w, sizeof in.w);
  memcpy(in.ad, kf->ad, sizeof in.ad);
  memcpy(in.l, kf->l, sizeof in.l);
  memcpy(in.bacc, kf->bacc, sizeof in.bacc);
  memcpy(in.v, v, sizeof in.v);
  for (j = 0; j < periods; ++j) {
    memcpy(in.v_prev, j == 0 ? kf->v_prev : v, sizeof in.v_prev);
    if (heli_kf_mismatch_eval(&in, &out) != 0) return -1;
    memcpy(in.w, out.w_next, sizeof in.w);
  }
  if (heli_first_nonfinite(in.w, HELI_NXH) >= 0) return -1;
  memcpy(kf->w, in.w, sizeof kf->w);
  memcpy(kf->v_prev, v, sizeof kf->v_prev);
  return 0;
}

int heli_kf_advance(heli_kf *kf, const double v_written[HELI_NV], long periods) {
  memcpy(kf->v_last, v_written, sizeof kf->v_last);
  if (mismatch_from(kf, v_written, periods) != 0) return -1;
  return predict_from(kf, kf->x_post, periods);
}

int heli_kf_coast(heli_kf *kf, long periods) {
  double x0[HELI_NXH];
  memcpy(x0, kf->x_prior, sizeof x0);
  if (mismatch_from(kf, kf->v_last, periods) != 0) return -1;
  return predict_from(kf, x0, periods);
}
