/*
 * The rig's control period in single precision (issue 16), for a target with
 * a float FPU: encoder counts -> angles, the velocity filter, the SAFETY
 * checks, reference + law (generated/heli_*_f32.c, heli_api_f32.h), the volts clipped
 * to the amplifier limits, the estimates integrated. Every operation is on
 * float (compiled with -Wdouble-promotion -Wfloat-conversion -Werror); no
 * heap, no globals, no libm double symbol, no stdio (init runs the generated
 * layout check heli_api_f32_layout_find, which formats no message).
 *
 * The same period as the double rig code (harness/src/rig_step.c,
 * harness/src/rig/sensing.c, harness/src/estimator.c, harness/src/law.c):
 *   theta = count_p * gain_p + theta_rest, psi = count_y * gain_y,
 *     gain = sign * 2 pi / counts_per_rev (heli_sensing.h);
 *   rig.estimator = filter (cfg.kalman = 0): the rates from Quanser's filter,
 *     Tustin biquad, coefficients from the generated heli_velfilt_coeffs_f32 at
 *     init (heli_sensing.h for the maths); started at rest at the first reading;
 *     skipped periods stepped through with the angle interpolated (as heli_rig_sense);
 *   rig.estimator = kalman (cfg.kalman = 1, heli_estimator.h): the prior
 *     corrected with the angles (heli_kf_correct_f32, gain cfg.kf_gain computed in
 *     double by heli_kf_gain at start-up or on the host), z = the posterior's
 *     plant part; after the law, the prior of the next period predicted with the
 *     volts returned (cfg.kf_substeps RK4 sub-steps of heli_kf_predict_f32), or
 *     with the volts really written if the caller reports them
 *     (heli_period_f32_written: cable gain, DAC); skipped periods coasted with
 *     the last volts held; started at rest at the first reading; SAFETY: the
 *     innovation beyond cfg.kf_innov_limit_counts plus the model-error
 *     allowance (cfg.kf_innov_model_error times |C w|, w stepped by
 *     heli_kf_mismatch_f32 with the volts written: heli_estimator.h) for
 *     cfg.kf_innov_periods periods in a row stops (HELI_PERIOD_F32_ERR_INNOVATION);
 *   SAFETY: encoder jump, finite state, angle and rate limits, rho_hat > 0,
 *     every law output finite, |v| <= V_max: otherwise the step fails and the
 *     volts are 0;
 *   t = k T (a product, never accumulated), the law at (t, z, est);
 *   est += T est_dot (forward Euler, as heli_law_integrate).
 *
 * Use (Crazyflie style):
 *   heli_period_f32 p;  heli_period_f32_config c = {...};
 *   heli_period_f32_init(&p, &c);          once, at start-up (computes the filter)
 *   heli_period_f32_reset(&p);             before a run (estimates from c.est0)
 *   heli_period_f32_step(&p, k, counts, v) every period k = 0, 1, ...
 *
 * Where float32 is short (docs/float32.md): t = k T has a resolution of ulp(t)
 * (0.24 ms at t = 3600 s); a small increment T est_dot is rounded into est.
 */
#ifndef HELI_PERIOD_F32_H
#define HELI_PERIOD_F32_H

#include <stdint.h>

#include "heli_api_f32.h"
#include "heli_layout.h"

enum {
  HELI_PERIOD_F32_OK = 0,
  HELI_PERIOD_F32_ERR_CONFIG = 1,    /* init: an unusable configuration value (the field: heli_period_f32.bad) */
  HELI_PERIOD_F32_ERR_JUMP = 2,      /* SAFETY: an encoder step beyond rate_limit * T (a glitch, not motion) */
  HELI_PERIOD_F32_ERR_NONFINITE = 3, /* SAFETY: a non-finite state, estimate or law output */
  HELI_PERIOD_F32_ERR_ANGLE = 4,     /* SAFETY: |theta| or |psi| beyond its limit */
  HELI_PERIOD_F32_ERR_RATE = 5,      /* SAFETY: a rate beyond rate_limit */
  HELI_PERIOD_F32_ERR_ESTIMATE = 6,  /* SAFETY: rho_hat <= 0 (the input sign would flip) */
  HELI_PERIOD_F32_ERR_LAW = 7,       /* a generated function failed or the layout does not match */
  HELI_PERIOD_F32_ERR_ORDER = 8,     /* step called with k not after the last period */
  HELI_PERIOD_F32_ERR_INNOVATION = 9 /* SAFETY: the estimator's innovation beyond its limit, periods in a row */
};

/* the axes of counts[2], counts_per_rev, sign (as HELI_AXIS_* of heli_sensing.h, which a target need not include) */
enum { HELI_AXIS_PITCH_F32 = 0, HELI_AXIS_YAW_F32 = 1 };

/* SAFETY: the margin of the encoder-jump test, counts (as HELI_RIG_JUMP_MARGIN_COUNTS, heli_rig_step.h) */
#define HELI_PERIOD_F32_JUMP_MARGIN_COUNTS 4.0f

typedef struct {
  float refp[HELI_NREFP];      /* reference parameters (REFP) */
  float pc[HELI_NPC];          /* controller parameters (PC) */
  float pp[HELI_NPP];          /* plant parameters (PP): V_max_p/V_max_y are the clip */
  float est0[HELI_NEST];       /* estimates at k = 0 (X(0)'s EST part) */
  float period;                /* s, T */
  float counts_per_rev[2];     /* [pitch, yaw] counts/rev (4X quadrature) */
  float sign[2];               /* +1 / -1 */
  float theta_rest;            /* rad: pitch angle at count 0 */
  float vel_wc;                /* velocity filter: rad/s */
  float vel_zeta;              /* velocity filter: 1 */
  float theta_limit;           /* SAFETY: rad */
  float psi_limit;             /* SAFETY: rad */
  float rate_limit;            /* SAFETY: rad/s */
  /* rig.estimator = kalman (all zero: the velocity filter above) */
  int32_t kalman;              /* 1: the Kalman estimator instead of the velocity filter */
  float kf_gain[HELI_NKL];     /* its steady-state gain L (HELI_KL_*; heli_kf_gain, in double) */
  int32_t kf_substeps;         /* prediction sub-steps per period (estimator.substeps) */
  float kf_innov_limit_counts; /* SAFETY: estimator.innov_limit_counts */
  int32_t kf_innov_periods;    /* SAFETY: estimator.innov_periods */
  float kf_innov_model_error;  /* SAFETY: estimator.innov_model_error (rho of heli_estimator.h) */
  float kf_ad[HELI_NXH * HELI_NXH]; /* the allowance's A_d (heli_kf_setup, in double) */
  float kf_bacc[4];            /* the allowance's B_acc (heli_kf_input_gain, in double) */
} heli_period_f32_config;

typedef struct {
  float b0;                    /* Tustin coefficients (b1 = 0) */
  float b2;
  float a1;
  float a2;
  float s1;                    /* transposed direct form II states */
  float s2;
} heli_velfilt_f32;

typedef struct {
  heli_kf_correct_f32_in cin;  /* xh: the prior; y: the angles; l: the gain */
  heli_kf_correct_f32_out cout; /* xh_post: what the law sees; innov */
  heli_kf_predict_f32_in pin;  /* h, pp (the model's: cfg.pp), xh, v: the volts held */
  heli_kf_mismatch_f32_in min; /* w: the allowance's prior error per unit input error (of the prior in cin.xh);
                                * v_prev: the volts written last; ad, l, bacc from the configuration */
  float w_post[HELI_NXH];      /* w and v_prev at this period's correction: where an advance starts from */
  float v_prev_post[HELI_NV];
  float innov_lim[2];          /* SAFETY: rad [pitch, yaw] */
  float innov_bound[2];        /* SAFETY: this period's bound, innov_lim + rho |C w| */
  int32_t innov_streak;        /* periods in a row beyond innov_bound */
} heli_kf_f32;

typedef struct {
  heli_period_f32_config cfg;
  float gain[2];               /* rad/count */
  float offset[2];             /* rad at count 0 */
  float jump_lim[2];           /* SAFETY: counts per period at rate_limit */
  heli_velfilt_f32 vf[2];
  int32_t counts_prev[2];      /* last accepted reading */
  long k_prev;                 /* its period, -1 before the first */
  float ang_prev[2];           /* angles of that period */
  heli_kf_f32 kf;              /* cfg.kalman = 1 */
  float z[HELI_NZ];            /* the state the law saw last */
  heli_reference_f32_in ref_in;
  heli_reference_f32_out ref;
  heli_ctrl_step_f32_in in;    /* in.est: the estimates (integrated by step) */
  heli_ctrl_step_f32_out out;  /* outputs of the last law evaluation */
  const char *bad;             /* init: the name of the unusable field, or 0 */
  int32_t fault;               /* SAFETY: the first error of this run (latched until reset), or _OK */
} heli_period_f32;

/* Check the configuration and the generated layout, compute the filter's
 * coefficients, reset. Returns HELI_PERIOD_F32_OK or _ERR_CONFIG (p->bad names
 * the field) or _ERR_LAW. */
int heli_period_f32_init(heli_period_f32 *p, const heli_period_f32_config *cfg);

/* Before a run: estimates from cfg.est0, no reading yet (the filter starts at rest at the first), no fault. */
void heli_period_f32_reset(heli_period_f32 *p);

/* Period k (k = 0, 1, ...; gaps are skipped periods): sense counts [pitch, yaw], check, law, clip,
 * integrate the estimates over T. v[2] (HELI_V_*: pitch, yaw) gets the volts to write, within
 * +-V_max. Returns HELI_PERIOD_F32_OK, or an error code with v = 0 V (SAFETY: write nothing else).
 * SAFETY: the first error stops the run: every later step returns it with 0 V until reset. */
int heli_period_f32_step(heli_period_f32 *p, long k, const int32_t counts[2], float v[HELI_NV]);

/* cfg.kalman = 1, optional: after a successful step, the volts that really reached the motors (the
 * caller's write path: cable gain, DAC) instead of those the step returned; the estimator's next prior
 * is predicted again from them. Returns HELI_PERIOD_F32_OK, or _ERR_NONFINITE (SAFETY: the next step
 * then fails; also when a prediction has failed before, which stays failed until reset), or _ERR_ORDER
 * without a step to follow, or the latched error of a stopped run (nothing predicted). No effect with the
 * velocity filter. */
int heli_period_f32_written(heli_period_f32 *p, const float motor[HELI_NV]);

/* A short description of an error code. */
const char *heli_period_f32_strerror(int code);

#endif /* HELI_PERIOD_F32_H */
