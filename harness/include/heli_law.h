/*
 * The control law as a struct plus init/step functions (Crazyflie style): a
 * thin wrapper around the generated heli_reference and heli_ctrl_step with all
 * work memory inside the struct, so nothing is allocated after init.
 */
#ifndef HELI_LAW_H
#define HELI_LAW_H

#include <stddef.h>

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

typedef struct {
  /* parameters (copied from the scenario at init) */
  double refp[HELI_NREFP];
  double pc[HELI_NPC];
  double pp[HELI_NPP];
  /* adaptive estimates, integrated by heli_law_integrate */
  double est[HELI_NEST];
  /* outputs of the last heli_law_step */
  double r[HELI_NREF];        /* reference at t */
  double u[HELI_NU];          /* N m */
  double hu[HELI_NHU];        /* N m */
  double v_cmd[HELI_NV];      /* V, before the clip */
  double v[HELI_NV];          /* V, clipped: what may be written */
  double est_dot[HELI_NEST];
  double diag[HELI_NDIAG];
} heli_law;

/* Copy parameters and X(0)'s estimates from the scenario; verify the generated
 * code's layout (sparsity of every port) against heli_layout.h. Returns
 * HELI_LAW_OK or an error code; msg (if non-NULL) gets a description. */
int heli_law_init(heli_law *law, const heli_scenario *sc, char *msg, size_t msglen);

/* Evaluate reference and law at (t, z) with the current estimates. */
int heli_law_step(heli_law *law, double t, const double z[HELI_NZ]);

/* est += T * est_dot (forward Euler over one sample period; sampled mode / rig). */
void heli_law_integrate(heli_law *law, double T);

const char *heli_law_strerror(int code);

/* Check every port of every generated function (CasADi sparsity: a dense
 * column of the heli_layout.h size) and the manifest's input hash against
 * heli_layout.h. Returns 0, or -1 with a message naming the port. Called by
 * heli_law_init; callable on its own at start-up. */
int heli_layout_check(char *msg, size_t msglen);

#endif /* HELI_LAW_H */
