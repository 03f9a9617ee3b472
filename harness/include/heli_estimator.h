/*
 * The rig's model-based state estimator (models/estimator.py): a Kalman
 * filter on the nominal plant with one acceleration disturbance per axis,
 * x_hat = [theta, theta_dot, psi, psi_dot, d_p, d_y] (HELI_XH_*), through the
 * generated heli_kf_* functions (heli_api.h). No allocation.
 *
 * Gain (heli_kf_gain): heli_kf_setup (the model linearised at theta = 0,
 * zero rates, ZOH at T, Van Loan Q_d from estimator.q_acc / q_dist, R from
 * the encoder counts), then heli_kf_riccati iterated from P = 0 until its
 * `converged` output is 1 (delta <= models/estimator.py GAIN_TOL), at most
 * HELI_KF_GAIN_MAX_ITER steps; L is the gain of that last step. Python
 * (models/estimator.py steady_gain) iterates the same generated step in the
 * same way: the same L, bit for bit (tests/test_estimator_c.py).
 *
 * One period (heli_rig_step.h calls these):
 *   y_k (encoder angles) -> heli_kf_update: x_post = x_prior + L (y - C x_prior),
 *       the innovation y - C x_prior and its SAFETY streak;
 *   the law on x_post[z];
 *   the volts actually written (clipped, after the cable/DAC path) ->
 *   heli_kf_advance: x_prior of the next period, estimator.substeps RK4
 *       sub-steps of T / substeps of the model with those volts held.
 *
 * SAFETY, the innovation stop: |innovation| of an axis beyond its bound for
 * estimator.innov_periods periods in a row. The bound is
 * estimator.innov_limit_counts counts plus estimator.innov_model_error (rho)
 * times |C w_k|, w the prior error that a unit relative error of the model's
 * input acceleration would cause (heli_kf_mismatch, models/estimator.py
 * mismatch_step: the estimator's linearised error dynamics driven by the
 * changes of B_acc V of the written volts; w = 0 at rest, v = 0 before the
 * first write). A model off by up to rho in K/J is tolerated in the start-up
 * and reference transients; in steady tracking w decays and the fixed bound
 * catches an encoder jump, a stuck or a wrong-signed encoder.
 */
#ifndef HELI_ESTIMATOR_H
#define HELI_ESTIMATOR_H

#include <stddef.h>

#include "heli_layout.h"
#include "heli_scenario.h"

/* models/estimator.py GAIN_MAX_ITER (tests/test_estimator_c.py checks they agree) */
#define HELI_KF_GAIN_MAX_ITER 2000000L

typedef struct {
  double l[HELI_NKL];        /* gain L (HELI_KL_*) */
  long gain_iterations;      /* Riccati steps to convergence */
  double pp[HELI_NPP];       /* the model's plant parameters (the scenario's) */
  double h;                  /* s: prediction sub-step T / substeps */
  int substeps;
  double x_prior[HELI_NXH];  /* x_hat before this period's correction */
  double x_post[HELI_NXH];   /* after it: what the law sees */
  double innov[HELI_NYM];    /* y - C x_prior, rad */
  double innov_lim[HELI_NYM]; /* SAFETY: rad, estimator.innov_limit_counts counts of each axis */
  long innov_periods;        /* SAFETY: periods in a row beyond innov_lim before the stop */
  long innov_streak;         /* periods in a row beyond it so far */
  double innov_model_error;  /* SAFETY: rho, estimator.innov_model_error */
  double innov_bound[HELI_NYM]; /* rad: this period's bound, innov_lim + rho |C w| */
  double ad[HELI_NXH * HELI_NXH]; /* A_d at T (heli_kf_setup), for heli_kf_mismatch */
  double bacc[4];            /* B_acc (heli_kf_input_gain) */
  double w[HELI_NXH];        /* prior error per unit relative input error (heli_kf_mismatch) */
  double v_prev[HELI_NV];    /* the volts of the period before (0 before the first write) */
  double v_last[HELI_NV];    /* the volts written last (held while periods are skipped) */
  int started;               /* 0 until the first reading */
} heli_kf;

/* The steady-state gain at period T for the scenario (see above). Returns
 * 0, or -1 with msg (setup failed or non-finite, or not converged). */
int heli_kf_gain(const heli_scenario *sc, double T, double l[HELI_NKL], long *iterations, char *msg,
                 size_t msglen);

/* Gain, limits and the innovation allowance's model (A_d, B_acc); rad_per_count: |encoder gain| of each
 * axis. Returns 0 or -1 with msg. */
int heli_kf_init(heli_kf *kf, const heli_scenario *sc, double T, const double rad_per_count[HELI_NYM], char *msg,
                 size_t msglen);

/* At rest at the first reading: x_prior = [theta, 0, psi, 0, 0, 0]. */
void heli_kf_start(heli_kf *kf, const double y[HELI_NYM]);

/* The correction with the angles y; x_post, innov, the streak. Returns 0, 1
 * when the innovation streak reached innov_periods (SAFETY: the caller stops),
 * or -1 if the generated function failed or gave a non-finite result. */
int heli_kf_update(heli_kf *kf, const double y[HELI_NYM]);

/* x_prior of the next period from x_post with the volts written held over one
 * period (periods > 1: the periods skipped with the same volts held).
 * Returns 0 or -1 (non-finite). */
int heli_kf_advance(heli_kf *kf, const double v_written[HELI_NV], long periods);

/* x_prior moved on through periods skipped (an overrun) with the last written volts still held. */
int heli_kf_coast(heli_kf *kf, long periods);

#endif /* HELI_ESTIMATOR_H */
