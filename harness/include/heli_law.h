/*
 * The control law as a struct plus init/step functions (Crazyflie style): a
 * thin wrapper around the generated typed wrappers heli_reference_eval and
 * heli_ctrl_step_eval (work arrays on their stack), so nothing is allocated.
 */
#ifndef HELI_LAW_H
#define HELI_LAW_H

#include <stddef.h>

#include "heli_api.h"
#include "heli_layout.h"
#include "heli_scenario.h"

enum {
  HELI_LAW_OK = 0,
  HELI_LAW_ERR_NONFINITE_INPUT = 1,   /* t, z or an estimate is NaN/Inf */
  HELI_LAW_ERR_NONFINITE_OUTPUT = 2,  /* the law produced NaN/Inf (SAFETY: do not write it) */
  HELI_LAW_ERR_GENERATED = 3,         /* a generated function returned nonzero */
  HELI_LAW_ERR_PARAMS = 4,            /* invalid parameters (e.g. ts >= tp, rho_hat(0) <= 0) */
  HELI_LAW_ERR_ESTIMATE = 5           /* rho_hat <= 0 reached during a run (SAFETY: the input sign would flip) */
};

/* The law's state is the generated typed boundary itself (generated/heli_api.h): whatever ports
 * the model gives heli_reference and heli_ctrl_step are fields here, by name. */
typedef struct {
  heli_reference_in ref_in;   /* t, refp (copied from the scenario at init) */
  heli_reference_out ref;     /* r: the reference at t of the last step */
  heli_ctrl_step_in in;       /* t, z, r, est (integrated by heli_law_integrate), pc, pp */
  heli_ctrl_step_out out;     /* outputs of the last heli_law_step: u, hu, v_cmd, v (clipped: what may be
                                 written), est_dot, diag */
} heli_law;

/* Copy parameters and X(0)'s estimates from the scenario; verify the generated
 * code's layout (heli_api_layout_check: every port of every export). Returns
 * HELI_LAW_OK or an error code; msg (if non-NULL) gets a description. */
int heli_law_init(heli_law *law, const heli_scenario *sc, char *msg, size_t msglen);

/* Evaluate reference and law at (t, z) with the current estimates. */
int heli_law_step(heli_law *law, double t, const double z[HELI_NZ]);

/* est += T * est_dot (forward Euler over one sample period; sampled mode / rig). */
void heli_law_integrate(heli_law *law, double T);

const char *heli_law_strerror(int code);

#endif /* HELI_LAW_H */
