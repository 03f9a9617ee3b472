/*
 * The continuous-mode closed-loop simulator as a library (heli_sim's
 * continuous mode, and libheli_simulate.so for tools/sim_api.py).
 *
 * Integrators (heli_sim_options.integrator, scenario key sim.integrator):
 *
 * HELI_INTEGRATOR_RK4: X_{k+1} = heli_cl_rk4(t_k, dt, X_k), t_k = k dt (a
 *   product, never accumulated), k = 0..N-1, N = round(t_end / dt): the same
 *   arithmetic as heli_sim's continuous mode (bit for bit).
 *
 * HELI_INTEGRATOR_RODAS5P: variable-step RODAS5P (Steinebach 2023: order 5,
 *   embedded order 4, stiffly accurate, L-stable, free of the Prothero-Robinson
 *   order reduction that costs RODAS5P its order on this stiff loop;
 *   models/rosenbrock.py), one generated call heli_cl_rodas5p per attempted
 *   step (the LU of I/(gamma h) - J in a fill-reducing order of J's structure
 *   (models/rosenbrock.py closed_loop_order) and the eight stages inside it;
 *   no heap anywhere). The step takes f, J (its structural nonzeros,
 *   models/rosenbrock.py closed_loop_jac_pattern) and df/dt at its start and
 *   returns them at its end, by CasADi's AD from the same evaluation of the
 *   closed loop that gives f_next and the clip's margins there; the next step
 *   starts from them, a rejected or redone attempt from the same start reuses
 *   them, and a start or restart (t = 0, t_s, a new branch of the clip)
 *   computes them with heli_cl_rodas5p_start.
 *   Error control: err = RMS_i(k6_i / (atol + rtol max(|x_i|, |x_next_i|)));
 *   accept when err <= 1; h_new = h min(HELI_ROS_FAC_MAX, max(HELI_ROS_FAC_MIN,
 *   HELI_ROS_SAFETY err^(-1/5))), not growing right after a rejection. A step
 *   with a non-finite result or an LU pivot below HELI_ROS_MIN_PIVOT (relative
 *   to its row) is rejected and h divided by 4.
 *   Breakpoints: t_s (when 0 < t_s < N dt): a step ends exactly at t_s, the
 *   regime of every step is decided by its start (as heli_cl_rk4), and the
 *   integration restarts at t_s with f, J, df/dt = heli_cl_rodas5p_start(t_s, x)
 *   (frozen psi; the step that lands on t_s returned them in the live regime). The
 *   reference is a sum of sinusoids: no other non-smooth point in time.
 *   The amplifier clip (the exact min/max of the plant, a kink of the right-hand side in x at
 *   |V_cmd| = V_max; never smoothed): every step integrates one branch of it per channel, in.mode
 *   (+1 held at +V_max, -1 at -V_max, 0 passing; models/plant.py clip_in_mode), with that branch's
 *   Jacobian, so the right-hand side is smooth inside every step. The step returns the branch's margins
 *   at its end (clip_margin: >= 0 while the branch is the clip's own) and the clip's own branch there.
 *   An accepted step whose end margin is < 0 is not taken: the first zero of the smallest margin is
 *   located on the step's dense output (heli_cl_clip evaluated there; Illinois regula falsi to
 *   HELI_ROS_EVENT_TOL_T in time), the step is redone from its start to end just past it (not stretched
 *   to a breakpoint, error-tested again), and the integration restarts there in the new branch with f,
 *   J and df/dt recomputed in it (heli_cl_rodas5p_start); the next step size is the one proposed before the switch. The
 *   channel at the surface enters its neighbouring branch even if the redone step ended a hair before it
 *   (its |margin| is reported as max_overshoot); every other channel takes the clip's own branch. The
 *   right-hand side is continuous across the surface (the clip is), so the surface is crossed, not slid
 *   along (no Filippov sliding mode); a loop that chatters across the limit gets a located switch per
 *   crossing, each step at least 10 HELI_ROS_EVENT_TOL_T long. A double crossing inside one step (out and
 *   back) is not seen (as in any event location by end-of-step signs). The branch at the start and after
 *   the restart at t_s (where V_cmd jumps) is the clip's own there.
 *   Output: rows at t_k = k dt for k % decimate == 0 and k = N (the RK4 rows);
 *   inside a step by the method's own dense output (Steinebach's continuous
 *   extension, three vectors from the stages, generated with the step); a row
 *   at a step's end is the step's x exactly.
 */
#ifndef HELI_SIMULATE_H
#define HELI_SIMULATE_H

#include <stddef.h>

#include "heli_layout.h"

enum { HELI_INTEGRATOR_RK4 = 0, HELI_INTEGRATOR_RODAS5P = 1 };

enum { HELI_SIM_OK = 0, HELI_SIM_ERR_RUNTIME = 1, HELI_SIM_ERR_INPUT = 2 };

#define HELI_ROS_EXP (1.0 / HELI_ROS_ORDER) /* 1 / (order of the error estimate + 1), heli_layout.h */
#define HELI_ROS_RHS_PER_STEP HELI_ROS_STAGES /* right-hand sides per attempted step: stages 2..s and f_next */
#define HELI_ROS_SAFETY 0.9
#define HELI_ROS_FAC_MIN 0.2
#define HELI_ROS_FAC_MAX 6.0
#define HELI_ROS_MIN_PIVOT 1e-8
#define HELI_ROS_MAX_STEPS_DEFAULT 10000000L
#define HELI_ROS_EVENT_TOL_T 1e-13  /* a switch of the clip located to this (relative to max(1, t)) in time */
#define HELI_ROS_EVENT_MAX_ITER 100 /* cap on margin evaluations per located switch */

typedef struct {
  int integrator;  /* HELI_INTEGRATOR_* */
  double t_end;    /* s; the run ends at N dt, N = round(t_end / dt) */
  double dt;       /* s: RK4 step; output grid unit for both */
  long decimate;   /* a row every decimate-th grid point, and the last */
  double rtol;     /* rodas5p */
  double atol;     /* rodas5p */
  double h0;       /* rodas5p: first step, s (0: automatic) */
  double h_max;    /* rodas5p: largest step, s (0: none) */
  long max_steps;  /* rodas5p: cap on attempted steps (0: HELI_ROS_MAX_STEPS_DEFAULT) */
} heli_sim_options;

typedef struct {
  long steps;          /* accepted steps (RK4: N) */
  long rejected;       /* rodas5p: rejected by the error test */
  long failed;         /* rodas5p: rejected for a non-finite result or a small pivot */
  long rhs_evals;      /* right-hand side evaluations (RK4: 4 per step) */
  long jac_evals;      /* rodas5p: Jacobian evaluations: one at the end of every attempted step (a rejected or
                        * redone attempt's is discarded) and one per start or restart (heli_cl_rodas5p_start) */
  long lu;             /* rodas5p: LU factorisations (one per attempted step) */
  double h_min, h_max; /* rodas5p: smallest and largest accepted step, s */
  double min_pivot;    /* rodas5p: smallest relative LU pivot of an accepted step */
  long events;         /* rodas5p: steps ended at a located switch of the amplifier clip */
  long clip_evals;     /* rodas5p: margin evaluations (heli_cl_clip) to locate them */
  double max_overshoot; /* rodas5p: largest |margin| (V) past a switch at the end of such a step */
} heli_sim_stats;

/* Called for every output row (row = 0, 1, ...): t and X(t). Nonzero stops the run (returned). */
typedef int (*heli_sim_emit)(void *ctx, long row, double t, const double x[HELI_NX]);

/* Rows a run writes (N / decimate + 1, plus the last when N % decimate != 0); -1 if the options are invalid
 * (msg says why). */
long heli_sim_rows(const heli_sim_options *o, char *msg, size_t len);

/* Run the closed loop from x0 (the controller with its model pp, the plant with pp_true: the same values unless
 * the scenario says true_plant.*); every row goes to emit. Returns HELI_SIM_OK, HELI_SIM_ERR_INPUT (invalid
 * options) or HELI_SIM_ERR_RUNTIME (non-finite state, step size underflow, too many steps), or emit's
 * nonzero value; msg (if non-NULL) says what happened. stats may be NULL. */
int heli_sim_run(const double refp[HELI_NREFP], const double pc[HELI_NPC], const double pp[HELI_NPP],
                 const double pp_true[HELI_NPP], const double x0[HELI_NX], const heli_sim_options *o, heli_sim_emit emit, void *ctx,
                 heli_sim_stats *stats, char *msg, size_t len);

/* Same, into arrays: t_out[n_out], x_out[n_out * HELI_NX] (row-major); n_out must equal heli_sim_rows. */
int heli_simulate(const double refp[HELI_NREFP], const double pc[HELI_NPC], const double pp[HELI_NPP],
                  const double pp_true[HELI_NPP], const double x0[HELI_NX], const heli_sim_options *o, double *t_out, double *x_out, size_t n_out,
                  heli_sim_stats *stats, char *msg, size_t len);

/* Layout facts for a foreign-function caller: 0 sizeof(heli_sim_options), 1 sizeof(heli_sim_stats),
 * 2 HELI_NX, 3 HELI_NREFP, 4 HELI_NPC, 5 HELI_NPP, 6 the number of PP vectors taken (2); -1 otherwise. */
long heli_sim_abi(int what);

#endif /* HELI_SIMULATE_H */
