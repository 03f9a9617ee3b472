/*
 * The control law wrapper: heli_reference + heli_ctrl_step with all memory
 * in the struct or on the stack (no heap), finite checks on every output.
 */
#include "heli_law.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "common.h"
#include "heli_cl.h"
#include "heli_ctrl.h"
#include "heli_plant.h"
#include "heli_reference.h"

/* ---- layout ties (build time) ---------------------------------------------
 * The harness's arrays are sized by the HELI_N* vector macros; every port
 * size macro of heli_layout.h must be the size of its vector. */
#define HELI_LAW_NELEM(a) (sizeof(a) / sizeof((a)[0]))
HELI_STATIC_ASSERT(HELI_LAW_NELEM(((heli_law *)0)->est) == HELI_NEST, law_est_is_nest);
HELI_STATIC_ASSERT(HELI_LAW_NELEM(((heli_law *)0)->pc) == HELI_NPC, law_pc_is_npc);
HELI_STATIC_ASSERT(HELI_LAW_NELEM(((heli_law *)0)->pp) == HELI_NPP, law_pp_is_npp);
HELI_STATIC_ASSERT(HELI_LAW_NELEM(((heli_law *)0)->refp) == HELI_NREFP, law_refp_is_nrefp);
HELI_STATIC_ASSERT(HELI_LAW_NELEM(((heli_law *)0)->diag) == HELI_NDIAG, law_diag_is_ndiag);
HELI_STATIC_ASSERT(HELI_LAW_NELEM(((heli_scenario *)0)->x0) == HELI_NX, scenario_x0_is_nx);
HELI_STATIC_ASSERT(HELI_LAW_NELEM(((heli_scenario *)0)->pc) == HELI_NPC, scenario_pc_is_npc);
HELI_STATIC_ASSERT(HELI_CTRL_STEP_SIZE_IN_Z == HELI_NZ, ctrl_z_port_is_nz);
HELI_STATIC_ASSERT(HELI_CTRL_STEP_SIZE_IN_R == HELI_NREF, ctrl_r_port_is_nref);
HELI_STATIC_ASSERT(HELI_CTRL_STEP_SIZE_IN_EST == HELI_NEST, ctrl_est_port_is_nest);
HELI_STATIC_ASSERT(HELI_CTRL_STEP_SIZE_IN_PC == HELI_NPC, ctrl_pc_port_is_npc);
HELI_STATIC_ASSERT(HELI_CTRL_STEP_SIZE_IN_PP == HELI_NPP, ctrl_pp_port_is_npp);
HELI_STATIC_ASSERT(HELI_CTRL_STEP_SIZE_OUT_EST_DOT == HELI_NEST, ctrl_est_dot_port_is_nest);
HELI_STATIC_ASSERT(HELI_CTRL_STEP_SIZE_OUT_DIAG == HELI_NDIAG, ctrl_diag_port_is_ndiag);
HELI_STATIC_ASSERT(HELI_CTRL_STEP_SIZE_OUT_V == HELI_NV, ctrl_v_port_is_nv);
HELI_STATIC_ASSERT(HELI_CL_RK4_SIZE_IN_X == HELI_NX, cl_x_port_is_nx);
HELI_STATIC_ASSERT(HELI_CL_RK4_SIZE_IN_PC == HELI_NPC, cl_pc_port_is_npc);
HELI_STATIC_ASSERT(HELI_CL_RHS_SIZE_IN_PC == HELI_NPC, clrhs_pc_port_is_npc);
HELI_STATIC_ASSERT(HELI_PLANT_RK4_SIZE_IN_PP == HELI_NPP, plant_pp_port_is_npp);
HELI_STATIC_ASSERT(HELI_REFERENCE_SIZE_IN_REFP == HELI_NREFP, ref_refp_port_is_nrefp);
HELI_STATIC_ASSERT(HELI_REFERENCE_SIZE_OUT_R == HELI_NREF, ref_r_port_is_nref);

/* Work arrays on the stack (CasADi sizes; at least one element for C99). */
#define HELI_MAX1(n) ((n) > 0 ? (n) : 1)

/* ---- layout check (start-up) ----------------------------------------------
 * Every port of every generated function must be a dense column of the size
 * the harness uses. CasADi's compact sparsity: [nrow, ncol, 1] when dense. */
typedef const casadi_int *(*heli_sp_fn)(casadi_int);
typedef casadi_int (*heli_n_fn)(void);
typedef const char *(*heli_name_fn)(casadi_int);

typedef struct {
  const char *name;
  heli_n_fn n_in, n_out;
  heli_sp_fn sp_in, sp_out;
  heli_name_fn name_in, name_out;
  int nin, nout;
  int in[8], out[8];
} heli_fn_layout;

static const heli_fn_layout heli_layouts[] = {
    {"heli_reference", heli_reference_n_in, heli_reference_n_out, heli_reference_sparsity_in,
     heli_reference_sparsity_out, heli_reference_name_in, heli_reference_name_out, 2, 1,
     {1, HELI_NREFP}, {HELI_NREF}},
    {"heli_ctrl_step", heli_ctrl_step_n_in, heli_ctrl_step_n_out, heli_ctrl_step_sparsity_in,
     heli_ctrl_step_sparsity_out, heli_ctrl_step_name_in, heli_ctrl_step_name_out, 6, 6,
     {1, HELI_NZ, HELI_NREF, HELI_NEST, HELI_NPC, HELI_NPP},
     {HELI_NU, HELI_NHU, HELI_NV, HELI_NV, HELI_NEST, HELI_NDIAG}},
    {"heli_plant_rhs", heli_plant_rhs_n_in, heli_plant_rhs_n_out, heli_plant_rhs_sparsity_in,
     heli_plant_rhs_sparsity_out, heli_plant_rhs_name_in, heli_plant_rhs_name_out, 3, 1,
     {HELI_NZ, HELI_NV, HELI_NPP}, {HELI_NZ}},
    {"heli_plant_rk4", heli_plant_rk4_n_in, heli_plant_rk4_n_out, heli_plant_rk4_sparsity_in,
     heli_plant_rk4_sparsity_out, heli_plant_rk4_name_in, heli_plant_rk4_name_out, 4, 1,
     {1, HELI_NZ, HELI_NV, HELI_NPP}, {HELI_NZ}},
    {"heli_cl_rhs", heli_cl_rhs_n_in, heli_cl_rhs_n_out, heli_cl_rhs_sparsity_in, heli_cl_rhs_sparsity_out,
     heli_cl_rhs_name_in, heli_cl_rhs_name_out, 5, 1, {1, HELI_NX, HELI_NREFP, HELI_NPC, HELI_NPP},
     {HELI_NX}},
    {"heli_cl_rk4", heli_cl_rk4_n_in, heli_cl_rk4_n_out, heli_cl_rk4_sparsity_in, heli_cl_rk4_sparsity_out,
     heli_cl_rk4_name_in, heli_cl_rk4_name_out, 6, 1, {1, 1, HELI_NX, HELI_NREFP, HELI_NPC, HELI_NPP},
     {HELI_NX}},
};

static int check_port(const heli_fn_layout *f, const char *io, int i, const char *pname,
                      const casadi_int *sp, int want, char *msg, size_t len) {
  if (!sp || sp[0] != want || sp[1] != 1 || sp[2] != 1) {
    if (msg && len) {
      snprintf(msg, len,
               "layout mismatch: %s %s %d (%s) is %lldx%lld%s in the generated C but heli_layout.h "
               "says %d; rebuild the harness against a consistent generated/ (make generate)",
               f->name, io, i, pname ? pname : "?", sp ? (long long)sp[0] : -1LL,
               sp ? (long long)sp[1] : -1LL, (sp && sp[2] != 1) ? " sparse" : "", want);
    }
    return -1;
  }
  return 0;
}

int heli_layout_check(char *msg, size_t len) {
  size_t k;
  int i;
#ifdef HELI_MANIFEST_INPUT_HASH
  if (strcmp(HELI_MANIFEST_INPUT_HASH, HELI_INPUT_HASH) != 0) {
    if (msg && len)
      snprintf(msg, len, "layout mismatch: heli_layout.h input hash %s differs from manifest.json's %s; run make generate",
               HELI_INPUT_HASH, HELI_MANIFEST_INPUT_HASH);
    return -1;
  }
#endif
  for (k = 0; k < sizeof heli_layouts / sizeof heli_layouts[0]; ++k) {
    const heli_fn_layout *f = &heli_layouts[k];
    if (f->n_in() != f->nin || f->n_out() != f->nout) {
      if (msg && len)
        snprintf(msg, len, "layout mismatch: %s has %lld inputs and %lld outputs in the generated C, "
                 "heli_layout.h says %d and %d; make generate", f->name, (long long)f->n_in(),
                 (long long)f->n_out(), f->nin, f->nout);
      return -1;
    }
    for (i = 0; i < f->nin; ++i)
      if (check_port(f, "input", i, f->name_in(i), f->sp_in(i), f->in[i], msg, len) != 0) return -1;
    for (i = 0; i < f->nout; ++i)
      if (check_port(f, "output", i, f->name_out(i), f->sp_out(i), f->out[i], msg, len) != 0) return -1;
  }
  return 0;
}

/* ---- init / step / integrate ------------------------------------------------ */

static int bad(char *msg, size_t len, int code, const char *what) {
  if (msg && len) snprintf(msg, len, "%s", what);
  return code;
}

int heli_law_init(heli_law *law, const heli_scenario *sc, char *msg, size_t msglen) {
  int i;
  if (!law || !sc) return bad(msg, msglen, HELI_LAW_ERR_PARAMS, "heli_law_init: NULL argument");
  memset(law, 0, sizeof *law);
  if (heli_layout_check(msg, msglen) != 0) return HELI_LAW_ERR_GENERATED;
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
  memcpy(law->refp, sc->refp, sizeof law->refp);
  memcpy(law->pc, sc->pc, sizeof law->pc);
  memcpy(law->pp, sc->pp, sizeof law->pp);
  for (i = 0; i < HELI_NEST; ++i) law->est[i] = sc->x0[HELI_NZ + i];
  if (msg && msglen) msg[0] = '\0';
  return HELI_LAW_OK;
}

/* SAFETY: whatever went wrong, leave zero volts in law->v. */
static int fail_safe(heli_law *law, int code) {
  int i;
  for (i = 0; i < HELI_NV; ++i) law->v[i] = 0.0;
  return code;
}

int heli_law_step(heli_law *law, double t, const double z[HELI_NZ]) {
  const casadi_real *arg[HELI_MAX1(heli_ctrl_step_SZ_ARG > heli_reference_SZ_ARG ? heli_ctrl_step_SZ_ARG
                                                                                  : heli_reference_SZ_ARG)];
  casadi_real *res[HELI_MAX1(heli_ctrl_step_SZ_RES > heli_reference_SZ_RES ? heli_ctrl_step_SZ_RES
                                                                            : heli_reference_SZ_RES)];
  casadi_int iw[HELI_MAX1(heli_ctrl_step_SZ_IW > heli_reference_SZ_IW ? heli_ctrl_step_SZ_IW
                                                                       : heli_reference_SZ_IW)];
  casadi_real w[HELI_MAX1(heli_ctrl_step_SZ_W > heli_reference_SZ_W ? heli_ctrl_step_SZ_W
                                                                     : heli_reference_SZ_W)];
  /* SAFETY: no NaN/Inf goes into the law. */
  if (!isfinite(t) || heli_first_nonfinite(z, HELI_NZ) >= 0 || heli_first_nonfinite(law->est, HELI_NEST) >= 0)
    return fail_safe(law, HELI_LAW_ERR_NONFINITE_INPUT);
  /* SAFETY: u = rho_hat * u_bar (5.23)-(5.24); rho_hat estimates 1/b > 0 (Assumption 5). An estimate
   * that has drifted to 0 or below would command no input or the opposite one: refuse, write 0 V. */
  if (!(law->est[HELI_EST_RHO1] > 0.0) || !(law->est[HELI_EST_RHO2] > 0.0))
    return fail_safe(law, HELI_LAW_ERR_ESTIMATE);
  arg[0] = &t;
  arg[1] = law->refp;
  res[0] = law->r;
  if (heli_reference(arg, res, iw, w, 0) != 0) return fail_safe(law, HELI_LAW_ERR_GENERATED);
  arg[HELI_CTRL_STEP_IN_T] = &t;
  arg[HELI_CTRL_STEP_IN_Z] = z;
  arg[HELI_CTRL_STEP_IN_R] = law->r;
  arg[HELI_CTRL_STEP_IN_EST] = law->est;
  arg[HELI_CTRL_STEP_IN_PC] = law->pc;
  arg[HELI_CTRL_STEP_IN_PP] = law->pp;
  res[HELI_CTRL_STEP_OUT_U] = law->u;
  res[HELI_CTRL_STEP_OUT_HU] = law->hu;
  res[HELI_CTRL_STEP_OUT_V_CMD] = law->v_cmd;
  res[HELI_CTRL_STEP_OUT_V] = law->v;
  res[HELI_CTRL_STEP_OUT_EST_DOT] = law->est_dot;
  res[HELI_CTRL_STEP_OUT_DIAG] = law->diag;
  if (heli_ctrl_step(arg, res, iw, w, 0) != 0) return fail_safe(law, HELI_LAW_ERR_GENERATED);
  /* SAFETY: never hand out a non-finite voltage or estimate derivative. */
  if (heli_first_nonfinite(law->r, HELI_NREF) >= 0 || heli_first_nonfinite(law->u, HELI_NU) >= 0 ||
      heli_first_nonfinite(law->hu, HELI_NHU) >= 0 || heli_first_nonfinite(law->v_cmd, HELI_NV) >= 0 ||
      heli_first_nonfinite(law->v, HELI_NV) >= 0 || heli_first_nonfinite(law->est_dot, HELI_NEST) >= 0 ||
      heli_first_nonfinite(law->diag, HELI_NDIAG) >= 0)
    return fail_safe(law, HELI_LAW_ERR_NONFINITE_OUTPUT);
  /* SAFETY: the generated clip already bounds v; check it anyway (defence in depth). */
  if (fabs(law->v[HELI_V_V_P]) > law->pp[HELI_PP_V_MAX_P] || fabs(law->v[HELI_V_V_Y]) > law->pp[HELI_PP_V_MAX_Y])
    return fail_safe(law, HELI_LAW_ERR_NONFINITE_OUTPUT);
  return HELI_LAW_OK;
}

void heli_law_integrate(heli_law *law, double T) {
  int i;
  for (i = 0; i < HELI_NEST; ++i) law->est[i] += T * law->est_dot[i];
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
