/*
 * What a sample rate carries: the stability limit of the rig's sampled loop
 * in C, the same algorithm as tests/sampling_oracle.py (its Python oracle), on the same generated map.
 *
 * The sampled closed loop (models/sampled.py) is a discrete map of
 * S = [z (4), estimates (7), velocity-filter states (4)], exported to C as
 * heli_sampled_step (S_{k+1}, v_cmd_k) and heli_sampled_jac (the 8x8
 * column-major Jacobian of its fast part, FAST = z + filter states, the
 * estimates held; the law on the model pp, the plant integrating the
 * scenario's pp_true) for sensing ideal and filter; with the Kalman estimator
 * (sensing kalman, rig.estimator = kalman) a map of SK = [z (4), estimates
 * (7), the estimator's prior (6)], heli_sampled_kf_step and heli_sampled_kf_jac
 * (10x10: z + prior), with the estimator's gain at T computed as heli_rig
 * computes it (heli_kf_gain), the law's and the estimator's model pp and the
 * plant pp_true. With the scenario's rig.delay_samples = 1 (a one-sample
 * computation delay: the volts computed at t_k are written at t_{k+1}) the
 * delayed maps heli_sampled_delay_step/_jac and heli_sampled_kf_delay_step/_jac
 * (models/sampled.py step_delayed, step_kalman_delayed): the state carries the
 * held volts (0 V at k = 0), which the plant and the estimator's prediction
 * hold over the period; the fast part adds them (12x12, 14x14). heli_sim
 * --delay sets rig.delay_samples before the check. One run (heli_limit_simulate):
 *
 *   S(0) = [X(0), b2 theta0, b2 theta0, b2 psi0, b2 psi0]  (filter at rest,
 *          heli_velfilt_reset); kalman: SK(0) = [X(0), theta0, 0, psi0, 0, 0, 0]
 *          (the prior at rest at the first reading, heli_kf_start);
 *   S_{k+1} = heli_sampled_step(k T, T, S_k, ...),  k = 0 .. n-1,
 *          n = round(horizon / T);
 *   diverged: non-finite, or at the end of every 500 samples (and the last)
 *          |theta| > pi or |theta_dot| > 1e3 (tests/sampling_oracle.py (its Python oracle)'s chunked
 *          check, mirrored exactly);
 *   Lyapunov: from k0 = ceil(t_s / T): d_{k+1} = J_k d_k / |J_k d_k|, the
 *          exponent = sum log|J_k d_k| / ((n - k0) T) (inf when diverged,
 *          when a J is non-finite, or when n <= k0); d_0 = the unit vector
 *          of the unit vector with equal entries;
 *   clip fraction: of the samples k < n with t_k > t_s + 0.5 s, those at
 *          which some |v_cmd| exceeds its amplifier limit (pp V_max_p/y);
 *   carried = not diverged and Lyapunov < 0 and clip fraction < 1 %.
 *
 * The horizon of a candidate t_s is max(t_end, t_s + t_after) (t_after =
 * HELI_LIMIT_T_AFTER = 5 s), as the oracle's ts_limit. The bisection
 * (heli_limit_search) brackets t_s in [0, t_p (1 - 1e-6)], bisecting on
 * log(t_p - t_s), to a bracket width tol (HELI_LIMIT_TOL = 0.01 s).
 *
 * No allocation: each run keeps a fixed-size state on the stack; the cost of
 * one run is n sampled steps and n - k0 Jacobians.
 *
 * Bounded (SAFETY: a start-up check must end): every run of a check or a
 * search draws on one heli_limit_budget, at most HELI_LIMIT_MAX_SAMPLES
 * sampled steps in all and HELI_LIMIT_MAX_SECONDS of wall time, and stops
 * within 1000 samples when its stop flag (set by a signal handler) is set.
 * The step count is the deterministic bound; the wall time only a backstop
 * (on a heavily loaded machine it can bind first). A check that exhausts it
 * refuses the configuration like an uncarried gain (heli_limit_check returns
 * 1; --allow-unsafe-gain overrides, logged); a stopped one is an error
 * (HELI_LIMIT_ERR_STOPPED).
 */
#ifndef HELI_LIMIT_H
#define HELI_LIMIT_H

#include <signal.h>

#include "heli_layout.h"
#include "heli_scenario.h"

#define HELI_LIMIT_SENSING_IDEAL 0
#define HELI_LIMIT_SENSING_FILTER 1
#define HELI_LIMIT_SENSING_KALMAN 2 /* rig.estimator = kalman: heli_sampled_kf_step / _jac */
#define HELI_LIMIT_T_AFTER 5.0    /* s: the oracle's ts_limit t_after */
#define HELI_LIMIT_TOL 0.01       /* s: the oracle's ts_limit tol */
#define HELI_LIMIT_CLIP_MAX 0.01  /* the oracle's carried: clip active on < 1 % of samples */
#define HELI_LIMIT_SETTLE 0.5     /* s: clip fraction measured from t_s + 0.5 s (the oracle's chatter) */
#define HELI_LIMIT_NFAST (HELI_NS - HELI_NEST) /* size of the fast part: z and the filter (models/sampled.py FAST) */
/* kalman: z and the estimator's prior (models/sampled.py FAST_KALMAN) */
#define HELI_LIMIT_NFAST_KALMAN (HELI_NSK - HELI_NEST)
/* rig.delay_samples = 1: the same fast parts and the held volts (models/sampled.py FAST_DELAYED,
 * FAST_KALMAN_DELAYED) */
#define HELI_LIMIT_NFAST_DELAY (HELI_NSD - HELI_NEST)
#define HELI_LIMIT_NFAST_KALMAN_DELAY (HELI_NSKD - HELI_NEST)
#define HELI_LIMIT_MAX2(a, b) ((a) > (b) ? (a) : (b))
#define HELI_LIMIT_NFAST_MAX                                                                   \
  HELI_LIMIT_MAX2(HELI_LIMIT_MAX2(HELI_LIMIT_NFAST, HELI_LIMIT_NFAST_KALMAN),                  \
                  HELI_LIMIT_MAX2(HELI_LIMIT_NFAST_DELAY, HELI_LIMIT_NFAST_KALMAN_DELAY)) /* the largest */

/* The tangent start vector: the unit vector with equal entries (limit.c; tests/sampling_oracle.py uses the same). */

typedef struct {
  double ts;            /* s: freeze time of the run */
  double psi;           /* psi(t_s): the held gain */
  double horizon;       /* s: simulated time */
  long n;               /* samples simulated (n = round(horizon / T), fewer when diverged) */
  int diverged;         /* 1: non-finite or out of the physical range */
  double lyapunov;      /* 1/s: largest Lyapunov exponent of the fast part from t_s on (inf: diverged) */
  double clip_fraction; /* fraction of samples from t_s + 0.5 s with |v_cmd| beyond the amplifier limit */
  int carried;          /* 1: not diverged, lyapunov < 0, clip_fraction < 1 % */
} heli_limit_run;

typedef struct {
  double T;            /* s: sample period */
  int sensing;         /* HELI_LIMIT_SENSING_* */
  double ts_max;       /* s: latest carried t_s found (0: even t_s = 0 is not carried) */
  double psi_max;      /* psi(ts_max) */
  double lyapunov_at;  /* 1/s: Lyapunov exponent at ts_max */
  double ts_unstable;  /* s: smallest t_s found not carried (inf: t_p (1 - 1e-6) is carried) */
  int runs;            /* simulations made */
} heli_limit_result;

#define HELI_LIMIT_MAX_SAMPLES 20000000L /* sampled steps of one check or search, all runs together: the bound */
#define HELI_LIMIT_MAX_SECONDS 120.0     /* s of wall time: a backstop (about 4-17 us a step on the 2-core VM) */

enum { HELI_LIMIT_OK = 0, HELI_LIMIT_ERR_ARGS = -1, HELI_LIMIT_ERR_BUDGET = -2, HELI_LIMIT_ERR_STOPPED = -3 };

typedef struct {
  const volatile sig_atomic_t *stop; /* nonzero: stop (checked every 1000 samples); may be NULL */
  long max_samples;                  /* HELI_LIMIT_MAX_SAMPLES unless set smaller */
  double max_seconds;                /* HELI_LIMIT_MAX_SECONDS unless set smaller */
  long samples;                      /* spent so far */
  double start;                      /* monotonic clock at init, s */
} heli_limit_budget;

/* A fresh budget with the default bounds and the given stop flag (may be NULL). */
void heli_limit_budget_init(heli_limit_budget *b, const volatile sig_atomic_t *stop);

/* "the gain check exceeded its budget of ..." / "interrupted by a signal" / "unusable arguments". */
const char *heli_limit_strerror(int code);

/* psi(t_s) for the scenario's psi family (pc psi_kind, psi_m, tp). */
double heli_limit_psi_held(const double *pc, double ts);

/* One run of the sampled loop at period T with freeze time ts, simulated over
 * max(t_end, ts + t_after). Returns 0, or -1 on unusable arguments (T, t_end
 * not finite positive, ts outside [0, tp), sensing unknown, filter
 * coefficients unusable, rig.delay_samples not 0 or 1, kalman: estimator.substeps < 1 (the readers bound it above by
 * models/estimator.py MAX_SUBSTEPS, the sub-steps the map has) or no converged estimator gain) or if a generated function fails. */
int heli_limit_simulate(const heli_scenario *sc, double T, double ts, double t_end, double t_after, int sensing,
                        heli_limit_run *out, heli_limit_budget *budget);

/* Bisection for the latest carried t_s (the oracle's ts_limit). Returns 0
 * or -1 as heli_limit_simulate. */
int heli_limit_search(const heli_scenario *sc, double T, double t_end, double t_after, double tol, int sensing,
                      heli_limit_result *out, heli_limit_budget *budget);

/* The start-up gain check of heli_rig and heli_sim --mode rig. SAFETY: it
 * decides whether a configuration may drive the motors. One run at the
 * configured t_s (cheap); only if that run is not carried, the bisection
 * for the limit, to name it in the refusal. */
typedef struct {
  heli_limit_run run;        /* the configured t_s */
  int searched;              /* 1: limit below holds the bisection */
  heli_limit_result limit;
} heli_limit_check_result;

/* Returns 0 if the configured t_s is carried at period T with the given
 * sensing over the horizon rule above (msg: a one-line summary), 1 if not
 * (msg: the refusal, naming the limit and the override), < 0 on error (msg; HELI_LIMIT_ERR_*). */
int heli_limit_check(const heli_scenario *sc, double T, double t_end, int sensing, heli_limit_check_result *out,
                     char *msg, size_t msglen, heli_limit_budget *budget);

/* "ideal sensing" / "the velocity filter" / "the Kalman estimator" (for messages). */
const char *heli_limit_sensing_name(int sensing);

/* "ideal" / "filter" / "kalman" (JSON, the --sensing argument). */
const char *heli_limit_sensing_key(int sensing);

/* The sensing the rig runs with rig.estimator = HELI_ESTIMATOR_* (what its gain check analyses). */
int heli_limit_sensing_of(int estimator);

#endif /* HELI_LIMIT_H */
