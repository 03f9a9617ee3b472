/*
 * The control law wrapper: heli_reference + heli_ctrl_step with all memory
 * in the struct or on the stack (no heap), finite checks on every output.
 */
#include "heli_law.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "common.h"
#include "heli_api.h"

/* The scenario's vectors are the law's ports (build-time ties; the generated
 * heli_api_layout_check covers every port of every export at start-up). */
#define HELI_LAW_NELEM(a) (sizeof(a) / sizeof((a)[0]))
HELI_STATIC_ASSERT(HELI_LAW_NELEM(((heli_scenario *)0)->refp) == HELI_LAW_NELEM(((heli_reference_in *)0)->refp),
                   scenario_refp_is_the_reference_port);
HELI_STATIC_ASSERT(HELI_LAW_NELEM(((heli_scenario *)0)->pc) == HELI_LAW_NELEM(((heli_ctrl_step_in *)0)->pc),
                   scenario_pc_is_the_law_port);
HELI_STATIC_ASSERT(HELI_LAW_NELEM(((heli_scenario *)0)->pp) == HELI_LAW_NELEM(((heli_ctrl_step_in *)0)->pp),
                   scenario_pp_is_the_law_port);
HELI_STATIC_ASSERT(HELI_NX == HELI_NZ + HELI_NEST, x_is_z_then_est);

/* ---- init / step / integrate ------------------------------------------------ */

static int bad(char *msg, size_t len, int code, const char *what) {
  if (msg && len) snprintf(msg, len, "%s", what);
  return code;
}

int heli_law_init(heli_law *law, const heli_scenario *sc, char *msg, size_t msglen) {
  int i;
  if (!law || !sc) return bad(msg, msglen, HELI_LAW_ERR_PARAMS, "heli_law_init: NULL argument");
  memset(law, 0, sizeof *law);
  if (heli_api_layout_check(msg, msglen) != 0) return HELI_LAW_ERR_GENERATED;
  if ((i = heli_first_nonfinite(sc->refp, HELI_NREFP)) >= 0)
    return bad(msg, msglen, HELI_LAW_ERR_PARAMS, "non-finite reference parameter");
  if ((i = heli_first_nonfinite(sc->pc, HELI_NPC)) >= 0)
    return bad(msg, msglen, HELI_LAW_ERR_PARAMS, "non-finite controller parameter");
  if ((i = heli_first_nonfinite(sc->pp, HELI_NPP)) >= 0)
    return bad(msg, msglen, HELI_LAW_ERR_PARAMS, "non-finite plant parameter");
  if ((i = heli_first_nonfinite(sc->x0, HELI_NX)) >= 0)
    return bad(msg, msglen, HELI_LAW_ERR_PARAMS, "non-finite initial state");
  /* SAFETY: the law is singular at t = tp unless psi is frozen before it. */
  if (!(sc->pc[HELI_PC_TS] >= 0.0 && sc->pc[HELI_PC_TS] < sc->pc[HELI_PC_TP]))
    return bad(msg, msglen, HELI_LAW_ERR_PARAMS, "timing.ts: must be 0 <= ts < tp");
  /* SAFETY: rho_hat = 1/b scales the control input; a non-positive start flips its sign. */
  if (!(sc->x0[HELI_X_RHO1] > 0.0 && sc->x0[HELI_X_RHO2] > 0.0))
    return bad(msg, msglen, HELI_LAW_ERR_PARAMS, "estimates.rho: rho_hat(0) must be > 0");
  if (!(sc->pp[HELI_PP_V_MAX_P] > 0.0 && sc->pp[HELI_PP_V_MAX_Y] > 0.0))
    return bad(msg, msglen, HELI_LAW_ERR_PARAMS, "amplifier limits must be > 0");
  memcpy(law->ref_in.refp, sc->refp, sizeof law->ref_in.refp);
  memcpy(law->in.pc, sc->pc, sizeof law->in.pc);
  memcpy(law->in.pp, sc->pp, sizeof law->in.pp);
  memcpy(law->in.est, sc->x0 + HELI_NZ, sizeof law->in.est);
  if (msg && msglen) msg[0] = '\0';
  return HELI_LAW_OK;
}

/* SAFETY: whatever went wrong, leave zero volts in law->v. */
static int fail_safe(heli_law *law, int code) {
  int i;
  for (i = 0; i < HELI_NV; ++i) law->out.v[i] = 0.0;
  return code;
}

int heli_law_step(heli_law *law, double t, const double z[HELI_NZ]) {
  heli_ctrl_step_out *o = &law->out;
  /* SAFETY: no NaN/Inf goes into the law. */
  if (!isfinite(t) || heli_first_nonfinite(z, HELI_NZ) >= 0 || heli_first_nonfinite(law->in.est, HELI_NEST) >= 0)
    return fail_safe(law, HELI_LAW_ERR_NONFINITE_INPUT);
  /* SAFETY: u = rho_hat * u_bar (5.23)-(5.24); rho_hat estimates 1/b > 0 (Assumption 5). An estimate
   * that has drifted to 0 or below would command no input or the opposite one: refuse, write 0 V. */
  if (!(law->in.est[HELI_EST_RHO1] > 0.0) || !(law->in.est[HELI_EST_RHO2] > 0.0))
    return fail_safe(law, HELI_LAW_ERR_ESTIMATE);
  law->ref_in.t = t;
  if (heli_reference_eval(&law->ref_in, &law->ref) != 0) return fail_safe(law, HELI_LAW_ERR_GENERATED);
  law->in.t = t;
  memcpy(law->in.z, z, sizeof law->in.z);
  memcpy(law->in.r, law->ref.r, sizeof law->in.r);
  if (heli_ctrl_step_eval(&law->in, o) != 0) return fail_safe(law, HELI_LAW_ERR_GENERATED);
  /* SAFETY: never hand out a non-finite voltage or estimate derivative (every output of the law). */
  if (heli_reference_out_nonfinite(&law->ref) >= 0 || heli_ctrl_step_out_nonfinite(o) >= 0)
    return fail_safe(law, HELI_LAW_ERR_NONFINITE_OUTPUT);
  /* SAFETY: the generated clip already bounds v; check it anyway (defence in depth). */
  if (fabs(o->v[HELI_V_V_P]) > law->in.pp[HELI_PP_V_MAX_P] || fabs(o->v[HELI_V_V_Y]) > law->in.pp[HELI_PP_V_MAX_Y])
    return fail_safe(law, HELI_LAW_ERR_NONFINITE_OUTPUT);
  return HELI_LAW_OK;
}

void heli_law_integrate(heli_law *law, double T) {
  int i;
  for (i = 0; i < HELI_NEST; ++i) law->in.est[i] += T * law->out.est_dot[i];
}

const char *heli_law_strerror(int code) {
  switch (code) {
    case HELI_LAW_OK:
      return "ok";
    case HELI_LAW_ERR_NONFINITE_INPUT:
      return "non-finite input to the law (t, z or an estimate is NaN/Inf)";
    case HELI_LAW_ERR_NONFINITE_OUTPUT:
      return "the law produced a non-finite or out-of-limit output (not written)";
    case HELI_LAW_ERR_GENERATED:
      return "a generated function failed or the generated layout does not match";
    case HELI_LAW_ERR_PARAMS:
      return "invalid parameters";
    case HELI_LAW_ERR_ESTIMATE:
      return "rho_hat <= 0: the law would command no input or reverse its sign (not written)";
    default:
      return "unknown error";
  }
}
