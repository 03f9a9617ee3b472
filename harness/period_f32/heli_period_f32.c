/* The rig's control period in single precision: see heli_period_f32.h. */
#include "heli_period_f32.h"

#include <math.h>
#include <stddef.h>
#include <string.h>

/* SAFETY: the volts of a failed period; the first error is latched (every later step returns it, 0 V,
 * until heli_period_f32_reset), as the double rig loop ends at its first fault */
static int fail(heli_period_f32 *p, int code, float v[HELI_NV]) {
  int i;
  for (i = 0; i < HELI_NV; ++i) v[i] = 0.0f;
  (void)memset(p->out.v, 0, sizeof p->out.v);
  if (p->fault == HELI_PERIOD_F32_OK) p->fault = code;
  return code;
}

static int all_finite(const float *x, int n) {
  int i;
  for (i = 0; i < n; ++i)
    if (!isfinite(x[i])) return 0;
  return 1;
}

static int config_ok(heli_period_f32 *p, const heli_period_f32_config *c) {
  int ax;
  p->bad = NULL;
  if (!all_finite(c->refp, HELI_NREFP)) p->bad = "refp";
  else if (!all_finite(c->pc, HELI_NPC)) p->bad = "pc";
  else if (!all_finite(c->pp, HELI_NPP)) p->bad = "pp";
  else if (!all_finite(c->est0, HELI_NEST)) p->bad = "est0";
  else if (!(isfinite(c->period) && c->period > 0.0f)) p->bad = "period";
  /* SAFETY: the law is singular at t = tp unless psi is frozen before it (as heli_law_init) */
  else if (!(c->pc[HELI_PC_TS] >= 0.0f && c->pc[HELI_PC_TS] < c->pc[HELI_PC_TP])) p->bad = "pc[ts]";
  /* SAFETY: rho_hat = 1/b scales the control input; a non-positive start flips its sign */
  else if (!(c->est0[HELI_EST_RHO1] > 0.0f && c->est0[HELI_EST_RHO2] > 0.0f)) p->bad = "est0[rho]";
  else if (!(c->pp[HELI_PP_V_MAX_P] > 0.0f && c->pp[HELI_PP_V_MAX_Y] > 0.0f)) p->bad = "pp[V_max]";
  else if (!(isfinite(c->theta_rest))) p->bad = "theta_rest";
  else if (!(isfinite(c->vel_wc) && c->vel_wc > 0.0f && isfinite(c->vel_zeta) && c->vel_zeta > 0.0f)) p->bad = "vel";
  else if (!(c->theta_limit > 0.0f && c->psi_limit > 0.0f && c->rate_limit > 0.0f && isfinite(c->theta_limit) &&
             isfinite(c->psi_limit) && isfinite(c->rate_limit)))
    p->bad = "limits";
  else {
    /* every field above is usable */
  }
  for (ax = 0; ax < 2 && p->bad == NULL; ++ax) {
    if (!(isfinite(c->counts_per_rev[ax]) && c->counts_per_rev[ax] > 0.0f)) p->bad = "counts_per_rev";
    else if (!(c->sign[ax] == 1.0f || c->sign[ax] == -1.0f)) p->bad = "sign";
    else {
      /* this axis is usable */
    }
  }
  if (p->bad != NULL) return 0;
  if (c->kalman != 0 && c->kalman != 1) p->bad = "kalman";
  else if (c->kalman == 1) {
    if (!all_finite(c->kf_gain, HELI_NKL)) p->bad = "kf_gain";
    else if (c->kf_substeps < 1) p->bad = "kf_substeps";
    /* SAFETY: the innovation test must be able to fire */
    else if (!(isfinite(c->kf_innov_limit_counts) && c->kf_innov_limit_counts > 0.0f)) p->bad = "kf_innov_limit_counts";
    else if (c->kf_innov_periods < 1) p->bad = "kf_innov_periods";
    else if (!(isfinite(c->kf_innov_model_error) && c->kf_innov_model_error >= 0.0f)) p->bad = "kf_innov_model_error";
    else if (!all_finite(c->kf_ad, HELI_NXH * HELI_NXH) || !all_finite(c->kf_bacc, 4)) p->bad = "kf_ad";
    else {
      /* the estimator's fields are usable */
    }
  } else {
    /* the velocity filter: the estimator's fields are not used */
  }
  return p->bad == NULL;
}

int heli_period_f32_init(heli_period_f32 *p, const heli_period_f32_config *cfg) {
  const float two_pi = 6.28318548f; /* 2 pi rounded to float (the encoder gain: sign 2 pi / counts, heli_sensing.h) */
  heli_velfilt_coeffs_f32_in fin;
  heli_velfilt_coeffs_f32_out fout;
  int ax;
  (void)memset(p, 0, sizeof *p);
  if (!config_ok(p, cfg)) return HELI_PERIOD_F32_ERR_CONFIG;
  if (heli_api_f32_layout_find(0) != 0) return HELI_PERIOD_F32_ERR_LAW; /* no stdio: heli_api_f32.h */
  p->cfg = *cfg;
  fin.wc = cfg->vel_wc;
  fin.zeta = cfg->vel_zeta;
  fin.period = cfg->period;
  if (heli_velfilt_coeffs_f32_eval(&fin, &fout) != 0 || heli_velfilt_coeffs_f32_out_nonfinite(&fout) >= 0) {
    p->bad = "vel";
    return HELI_PERIOD_F32_ERR_CONFIG;
  }
  for (ax = 0; ax < 2; ++ax) {
    p->gain[ax] = cfg->sign[ax] * two_pi / cfg->counts_per_rev[ax];
    p->jump_lim[ax] = cfg->rate_limit * cfg->period / fabsf(p->gain[ax]);
    p->vf[ax].b0 = fout.fc[HELI_FC_B0];
    p->vf[ax].b2 = fout.fc[HELI_FC_B2];
    p->vf[ax].a1 = fout.fc[HELI_FC_A1];
    p->vf[ax].a2 = fout.fc[HELI_FC_A2];
  }
  if (cfg->kalman == 1) {
    p->kf.pin.h = cfg->period / (float)cfg->kf_substeps; /* models/estimator.py predict: h = T / substeps */
    (void)memcpy(p->kf.pin.pp, cfg->pp, sizeof p->kf.pin.pp);  /* the model's plant: the controller's parameters */
    (void)memcpy(p->kf.cin.l, cfg->kf_gain, sizeof p->kf.cin.l);
    p->kf.innov_lim[HELI_AXIS_PITCH_F32] = cfg->kf_innov_limit_counts * fabsf(p->gain[HELI_AXIS_PITCH_F32]);
    p->kf.innov_lim[HELI_AXIS_YAW_F32] = cfg->kf_innov_limit_counts * fabsf(p->gain[HELI_AXIS_YAW_F32]);
    (void)memcpy(p->kf.min.ad, cfg->kf_ad, sizeof p->kf.min.ad);
    (void)memcpy(p->kf.min.l, cfg->kf_gain, sizeof p->kf.min.l);
    (void)memcpy(p->kf.min.bacc, cfg->kf_bacc, sizeof p->kf.min.bacc);
  }
  p->offset[HELI_AXIS_PITCH_F32] = cfg->theta_rest;
  p->offset[HELI_AXIS_YAW_F32] = 0.0f;
  (void)memcpy(p->ref_in.refp, cfg->refp, sizeof p->ref_in.refp);
  (void)memcpy(p->in.pc, cfg->pc, sizeof p->in.pc);
  (void)memcpy(p->in.pp, cfg->pp, sizeof p->in.pp);
  heli_period_f32_reset(p);
  return HELI_PERIOD_F32_OK;
}

void heli_period_f32_reset(heli_period_f32 *p) {
  (void)memcpy(p->in.est, p->cfg.est0, sizeof p->in.est);
  (void)memset(&p->out, 0, sizeof p->out);
  p->k_prev = -1;
  (void)memset(p->counts_prev, 0, sizeof p->counts_prev);
  (void)memset(p->ang_prev, 0, sizeof p->ang_prev);
  (void)memset(p->kf.cin.xh, 0, sizeof p->kf.cin.xh);
  (void)memset(p->kf.pin.v, 0, sizeof p->kf.pin.v);
  (void)memset(&p->kf.cout, 0, sizeof p->kf.cout);
  (void)memset(p->kf.min.w, 0, sizeof p->kf.min.w);
  (void)memset(p->kf.min.v_prev, 0, sizeof p->kf.min.v_prev);
  p->kf.innov_streak = 0;
  p->fault = HELI_PERIOD_F32_OK;
}

/* ---- rig.estimator = kalman (heli_estimator.h in float) ---- */

/* The allowance's error w over `periods` periods from w0, v_prev0, the volts v written at the first and held
 * (heli_estimator.h mismatch_from): min.w, min.v_prev. Returns 0 or -1 (a failed or non-finite step). */
static int kf_mismatch(heli_kf_f32 *kf, const float w0[HELI_NXH], const float v_prev0[HELI_NV], const float v[HELI_NV],
                       long periods) {
  heli_kf_mismatch_f32_out out;
  long j;
  (void)memset(&out, 0, sizeof out);
  (void)memcpy(kf->min.w, w0, sizeof kf->min.w);
  (void)memcpy(kf->min.v, v, sizeof kf->min.v);
  for (j = 0; j < periods; ++j) {
    (void)memcpy(kf->min.v_prev, (j == 0) ? v_prev0 : v, sizeof kf->min.v_prev);
    if (heli_kf_mismatch_f32_eval(&kf->min, &out) != 0) return -1;
    (void)memcpy(kf->min.w, out.w_next, sizeof kf->min.w);
  }
  if (!all_finite(kf->min.w, HELI_NXH)) return -1;
  (void)memcpy(kf->min.v_prev, v, sizeof kf->min.v_prev);
  return 0;
}

/* The prior from x0 over `periods` periods with the volts pin.v held (heli_kf_advance / heli_kf_coast).
 * Returns 0 or -1 (a failed or non-finite prediction). */
static int kf_predict(heli_kf_f32 *kf, const float x0[HELI_NXH], long periods, int32_t substeps) {
  heli_kf_predict_f32_out out;
  long j;
  int32_t i;
  (void)memcpy(kf->pin.xh, x0, sizeof kf->pin.xh);
  for (j = 0; j < periods; ++j)
    for (i = 0; i < substeps; ++i) {
      if (heli_kf_predict_f32_eval(&kf->pin, &out) != 0) return -1;
      (void)memcpy(kf->pin.xh, out.xh_next, sizeof kf->pin.xh);
    }
  if (!all_finite(kf->pin.xh, HELI_NXH)) return -1;
  (void)memcpy(kf->cin.xh, kf->pin.xh, sizeof kf->cin.xh);
  return 0;
}

/* The next prior and the allowance's error from this period's posterior, with the volts v held over the
 * period (heli_kf_advance). On a failure the prior is marked non-finite (SAFETY: as heli_rig_written's
 * kf_failed, the next correction fails). Returns 0 or -1. */
static int kf_advance(heli_period_f32 *p, const float v[HELI_NV]) {
  heli_kf_f32 *kf = &p->kf;
  (void)memcpy(kf->pin.v, v, sizeof kf->pin.v);
  if (kf_mismatch(kf, kf->w_post, kf->v_prev_post, v, 1) != 0 ||
      kf_predict(kf, kf->cout.xh_post, 1, p->cfg.kf_substeps) != 0) {
    kf->cin.xh[HELI_XH_THETA] = NAN;
    return -1;
  }
  return 0;
}

/* The correction with the angles of period k: z from the posterior, the innovation streak.
 * Returns 0 or HELI_PERIOD_F32_ERR_NONFINITE. */
static int kf_sense(heli_period_f32 *p, long k, const float ang[2]) {
  heli_kf_f32 *kf = &p->kf;
  int ax;
  if (p->k_prev < 0 || k == 0) { /* start at rest: x_prior = [theta, 0, psi, 0, 0, 0] */
    (void)memset(kf->cin.xh, 0, sizeof kf->cin.xh);
    kf->cin.xh[HELI_XH_THETA] = ang[HELI_AXIS_PITCH_F32];
    kf->cin.xh[HELI_XH_PSI] = ang[HELI_AXIS_YAW_F32];
    kf->innov_streak = 0;
    (void)memset(kf->min.w, 0, sizeof kf->min.w); /* at rest, nothing written yet */
    (void)memset(kf->min.v_prev, 0, sizeof kf->min.v_prev);
  } else if (k - p->k_prev > 1) { /* skipped periods: coast with the last volts held */
    float x0[HELI_NXH];
    float w0[HELI_NXH];
    float vp0[HELI_NV];
    (void)memcpy(x0, kf->cin.xh, sizeof x0);
    (void)memcpy(w0, kf->min.w, sizeof w0);
    (void)memcpy(vp0, kf->min.v_prev, sizeof vp0);
    if (kf_mismatch(kf, w0, vp0, kf->pin.v, k - p->k_prev - 1) != 0 ||
        kf_predict(kf, x0, k - p->k_prev - 1, p->cfg.kf_substeps) != 0)
      return HELI_PERIOD_F32_ERR_NONFINITE;
  } else {
    /* the next period: the prior predicted after the last step */
  }
  kf->cin.y[HELI_YM_THETA] = ang[HELI_AXIS_PITCH_F32];
  kf->cin.y[HELI_YM_PSI] = ang[HELI_AXIS_YAW_F32];
  if (heli_kf_correct_f32_eval(&kf->cin, &kf->cout) != 0 || heli_kf_correct_f32_out_nonfinite(&kf->cout) >= 0)
    return HELI_PERIOD_F32_ERR_NONFINITE;
  /* SAFETY: a measurement the model cannot explain, period after period, is a fault; the bound tolerates
   * a model error of kf_innov_model_error in the input acceleration (heli_estimator.h) */
  kf->innov_bound[HELI_AXIS_PITCH_F32] =
      kf->innov_lim[HELI_AXIS_PITCH_F32] + p->cfg.kf_innov_model_error * fabsf(kf->min.w[HELI_XH_THETA]);
  kf->innov_bound[HELI_AXIS_YAW_F32] =
      kf->innov_lim[HELI_AXIS_YAW_F32] + p->cfg.kf_innov_model_error * fabsf(kf->min.w[HELI_XH_PSI]);
  if (!(fabsf(kf->cout.innov[HELI_YM_THETA]) <= kf->innov_bound[HELI_AXIS_PITCH_F32]) ||
      !(fabsf(kf->cout.innov[HELI_YM_PSI]) <= kf->innov_bound[HELI_AXIS_YAW_F32])) /* NaN counts as beyond */
    kf->innov_streak++;
  else
    kf->innov_streak = 0;
  (void)memcpy(kf->w_post, kf->min.w, sizeof kf->w_post); /* an advance (step, written) starts here */
  (void)memcpy(kf->v_prev_post, kf->min.v_prev, sizeof kf->v_prev_post);
  for (ax = 0; ax < 2; ++ax) p->ang_prev[ax] = ang[ax];
  p->z[HELI_Z_THETA] = kf->cout.xh_post[HELI_XH_THETA];
  p->z[HELI_Z_THETA_DOT] = kf->cout.xh_post[HELI_XH_THETA_DOT];
  p->z[HELI_Z_PSI] = kf->cout.xh_post[HELI_XH_PSI];
  p->z[HELI_Z_PSI_DOT] = kf->cout.xh_post[HELI_XH_PSI_DOT];
  return 0;
}

/* the Tustin biquad (heli_velfilt_reset / heli_velfilt_step in float) */
static void vf_reset(heli_velfilt_f32 *f, float x0) {
  f->s1 = f->b2 * x0;
  f->s2 = f->b2 * x0;
}

static float vf_step(heli_velfilt_f32 *f, float x) {
  float y = f->b0 * x + f->s1;
  f->s1 = -f->a1 * y + f->s2;
  f->s2 = f->b2 * x - f->a2 * y;
  return y;
}

/* counts -> z; SAFETY: the jump test first. Returns 0 or an error code. */
static int sense(heli_period_f32 *p, long k, const int32_t counts[2]) {
  float ang[2];
  int ax;
  if (p->k_prev >= 0) {
    const long dk = k - p->k_prev;
    const float periods = (float)dk;
    for (ax = 0; ax < 2; ++ax) {
      /* the difference of two int32 in int64 is exact; its float rounding is far below the margin */
      const int64_t dc = (int64_t)counts[ax] - (int64_t)p->counts_prev[ax];
      const float step = fabsf((float)dc);
      if (step > p->jump_lim[ax] * periods + HELI_PERIOD_F32_JUMP_MARGIN_COUNTS) return HELI_PERIOD_F32_ERR_JUMP;
    }
  }
  for (ax = 0; ax < 2; ++ax) ang[ax] = (float)counts[ax] * p->gain[ax] + p->offset[ax];
  if (p->cfg.kalman == 1) {
    int rc = kf_sense(p, k, ang);
    for (ax = 0; ax < 2; ++ax) p->counts_prev[ax] = counts[ax];
    p->k_prev = k;
    return rc;
  }
  if (p->k_prev < 0 || k == 0) { /* start at rest: no filter transient */
    vf_reset(&p->vf[HELI_AXIS_PITCH_F32], ang[HELI_AXIS_PITCH_F32]);
    vf_reset(&p->vf[HELI_AXIS_YAW_F32], ang[HELI_AXIS_YAW_F32]);
  } else if (k - p->k_prev > 1) { /* skipped periods: step the filter through them (as heli_rig_sense) */
    const long n = k - p->k_prev;
    long j;
    for (j = 1; j < n; ++j) {
      float a = (float)j / (float)n;
      for (ax = 0; ax < 2; ++ax) (void)vf_step(&p->vf[ax], p->ang_prev[ax] + a * (ang[ax] - p->ang_prev[ax]));
    }
  } else {
    /* the next period */
  }
  p->z[HELI_Z_THETA] = ang[HELI_AXIS_PITCH_F32];
  p->z[HELI_Z_PSI] = ang[HELI_AXIS_YAW_F32];
  p->z[HELI_Z_THETA_DOT] = vf_step(&p->vf[HELI_AXIS_PITCH_F32], ang[HELI_AXIS_PITCH_F32]);
  p->z[HELI_Z_PSI_DOT] = vf_step(&p->vf[HELI_AXIS_YAW_F32], ang[HELI_AXIS_YAW_F32]);
  for (ax = 0; ax < 2; ++ax) {
    p->counts_prev[ax] = counts[ax];
    p->ang_prev[ax] = ang[ax];
  }
  p->k_prev = k;
  return 0;
}

int heli_period_f32_step(heli_period_f32 *p, long k, const int32_t counts[2], float v[HELI_NV]) {
  const heli_period_f32_config *c = &p->cfg;
  float t;
  int rc;
  int i;
  if (p->fault != HELI_PERIOD_F32_OK) return fail(p, p->fault, v); /* SAFETY: stopped until reset */
  if (k < 0 || k <= p->k_prev) return fail(p, HELI_PERIOD_F32_ERR_ORDER, v);
  rc = sense(p, k, counts);
  if (rc != 0) return fail(p, rc, v);
  /* SAFETY: the measured state must be finite and within the rig's limits (as heli_rig_check) */
  if (!all_finite(p->z, HELI_NZ)) return fail(p, HELI_PERIOD_F32_ERR_NONFINITE, v);
  /* SAFETY: the estimator's innovation streak, before the limits it may explain (as heli_rig_check) */
  if (c->kalman == 1 && p->kf.innov_streak >= c->kf_innov_periods) return fail(p, HELI_PERIOD_F32_ERR_INNOVATION, v);
  if (fabsf(p->z[HELI_Z_THETA]) > c->theta_limit || fabsf(p->z[HELI_Z_PSI]) > c->psi_limit)
    return fail(p, HELI_PERIOD_F32_ERR_ANGLE, v);
  /* SAFETY: with the estimator, the measured angles too (the posterior may lag a real excursion) */
  if (fabsf(p->ang_prev[HELI_AXIS_PITCH_F32]) > c->theta_limit || fabsf(p->ang_prev[HELI_AXIS_YAW_F32]) > c->psi_limit)
    return fail(p, HELI_PERIOD_F32_ERR_ANGLE, v);
  if (fabsf(p->z[HELI_Z_THETA_DOT]) > c->rate_limit || fabsf(p->z[HELI_Z_PSI_DOT]) > c->rate_limit)
    return fail(p, HELI_PERIOD_F32_ERR_RATE, v);
  /* SAFETY: no NaN/Inf estimate into the law; rho_hat estimates 1/b > 0 (as heli_law_step) */
  if (!all_finite(p->in.est, HELI_NEST)) return fail(p, HELI_PERIOD_F32_ERR_NONFINITE, v);
  if (!(p->in.est[HELI_EST_RHO1] > 0.0f) || !(p->in.est[HELI_EST_RHO2] > 0.0f))
    return fail(p, HELI_PERIOD_F32_ERR_ESTIMATE, v);
  t = (float)k * c->period; /* t_k = k T, not accumulated (exact k up to 2^24) */
  p->ref_in.t = t;
  if (heli_reference_f32_eval(&p->ref_in, &p->ref) != 0) return fail(p, HELI_PERIOD_F32_ERR_LAW, v);
  p->in.t = t;
  (void)memcpy(p->in.z, p->z, sizeof p->in.z);
  (void)memcpy(p->in.r, p->ref.r, sizeof p->in.r);
  if (heli_ctrl_step_f32_eval(&p->in, &p->out) != 0) return fail(p, HELI_PERIOD_F32_ERR_LAW, v);
  /* SAFETY: never hand out a non-finite voltage or estimate derivative (every output of the law) */
  if (heli_reference_f32_out_nonfinite(&p->ref) >= 0 || heli_ctrl_step_f32_out_nonfinite(&p->out) >= 0)
    return fail(p, HELI_PERIOD_F32_ERR_NONFINITE, v);
  /* SAFETY: the generated clip already bounds v; check it anyway (defence in depth) */
  if (fabsf(p->out.v[HELI_V_V_P]) > c->pp[HELI_PP_V_MAX_P] || fabsf(p->out.v[HELI_V_V_Y]) > c->pp[HELI_PP_V_MAX_Y])
    return fail(p, HELI_PERIOD_F32_ERR_NONFINITE, v);
  for (i = 0; i < HELI_NV; ++i) v[i] = p->out.v[i];
  for (i = 0; i < HELI_NEST; ++i) p->in.est[i] += c->period * p->out.est_dot[i]; /* as heli_law_integrate */
  if (c->kalman == 1) { /* the next prior, with the volts returned (heli_period_f32_written: those written) */
    if (kf_advance(p, v) != 0) return fail(p, HELI_PERIOD_F32_ERR_NONFINITE, v); /* SAFETY: stop now, 0 V */
  }
  return HELI_PERIOD_F32_OK;
}

int heli_period_f32_written(heli_period_f32 *p, const float motor[HELI_NV]) {
  if (p->cfg.kalman != 1) return HELI_PERIOD_F32_OK;
  if (p->fault != HELI_PERIOD_F32_OK) return p->fault; /* SAFETY: stopped until reset: nothing predicted */
  if (p->k_prev < 0) return HELI_PERIOD_F32_ERR_ORDER;
  /* SAFETY: a failed prediction stays failed (as heli_rig_written's kf_failed): not predicted over */
  if (!all_finite(p->kf.cin.xh, HELI_NXH)) return HELI_PERIOD_F32_ERR_NONFINITE;
  if (kf_advance(p, motor) != 0) {
    p->fault = HELI_PERIOD_F32_ERR_NONFINITE;
    return HELI_PERIOD_F32_ERR_NONFINITE;
  }
  return HELI_PERIOD_F32_OK;
}

const char *heli_period_f32_strerror(int code) {
  switch (code) {
    case HELI_PERIOD_F32_OK: return "ok";
    case HELI_PERIOD_F32_ERR_CONFIG: return "unusable configuration value";
    case HELI_PERIOD_F32_ERR_JUMP: return "encoder jump beyond rate_limit * T (a fault, not motion)";
    case HELI_PERIOD_F32_ERR_NONFINITE: return "non-finite state, estimate or law output (not written)";
    case HELI_PERIOD_F32_ERR_ANGLE: return "angle beyond its limit";
    case HELI_PERIOD_F32_ERR_RATE: return "rate beyond rate_limit";
    case HELI_PERIOD_F32_ERR_ESTIMATE: return "rho_hat <= 0: the law would reverse the input's sign (not written)";
    case HELI_PERIOD_F32_ERR_LAW: return "a generated function failed or its layout does not match";
    case HELI_PERIOD_F32_ERR_ORDER: return "period index not after the last one";
    case HELI_PERIOD_F32_ERR_INNOVATION:
      return "estimator innovation beyond kf_innov_limit_counts for kf_innov_periods periods (an encoder or model fault)";
    default: return "unknown error";
  }
}
