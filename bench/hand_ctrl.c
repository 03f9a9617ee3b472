/*
 * Benchmark-only baseline: the chapter's control law (5.16)-(5.28) and the
 * (5.11) input path written by hand in C, as a careful engineer would: one
 * sincos for theta, each tanh evaluated once for h and its derivative, pow
 * only when psi_kind selects it, the tanh of the tanh_volts path only when
 * input_path selects it. NOT shipped in the harness; checked against the
 * generated heli_ctrl_step to ~1e-12 relative (bench_time check) before any
 * timing. Same outputs and layouts as heli_ctrl_step (heli_layout.h).
 */
#define _GNU_SOURCE
#include <math.h>

#include "bench.h"

void hand_reference(double t, const double *refp, double *r) {
  int k;
  for (k = 0; k < 2; ++k) {
    const double amp = refp[3 * k], w = 6.283185307179586 * refp[3 * k + 1], off = refp[3 * k + 2];
    double s, c;
    sincos(w * t, &s, &c);
    r[3 * k] = amp * s + off;
    r[3 * k + 1] = amp * w * c;
    r[3 * k + 2] = -amp * w * w * s;
  }
}

static double clip(double v, double lim) { return v > lim ? lim : (v < -lim ? -lim : v); }

void hand_ctrl_step(double t, const double *z, const double *r, const double *est, const double *pc,
                    const double *pp, bench_ctrl_out *o) {
  const double g1 = pc[HELI_PC_GAMMA1], g2 = pc[HELI_PC_GAMMA2], g3 = pc[HELI_PC_GAMMA3], g4 = pc[HELI_PC_GAMMA4];
  const double a1 = pc[HELI_PC_A1], a2 = pc[HELI_PC_A2];
  const double q1 = pc[HELI_PC_Q1], qp = pc[HELI_PC_QP], q2 = pc[HELI_PC_Q2], qy = pc[HELI_PC_QY];
  const double tp = pc[HELI_PC_TP], ts = pc[HELI_PC_TS];
  const int kind = (int)pc[HELI_PC_PSI_KIND], path = (int)pc[HELI_PC_INPUT_PATH];
  const double kpp = pp[HELI_PP_K_PP], kpy = pp[HELI_PP_K_PY], kyp = pp[HELI_PP_K_YP], kyy = pp[HELI_PP_K_YY];
  const double *xi1 = &pc[HELI_PC_XI1_00], *xi2 = &pc[HELI_PC_XI2_00];
  double psi, dpsi, s, c, th1[3], th2[2];
  double x1, x2, x3, x4, s1, s2, e1, e2, h1, h2, h1d, h2d, up, uy, vp, vy, det;
  int i;

  /* psi(t, tp) held from ts on (models/timing.py) */
  {
    const double d = tp - (t < ts ? t : ts), f = tp / d;
    if (kind == HELI_PSI_KIND_TP_OVER) {
      psi = f;
      dpsi = f / d;
    } else if (kind == HELI_PSI_KIND_INVERSE) {
      psi = 1.0 / d;
      dpsi = psi / d;
    } else {
      const double m = pc[HELI_PC_PSI_M], fm1 = pow(f, m - 1.0);
      psi = fm1 * f;
      dpsi = m * fm1 * (f / d);
    }
    if (!(t < ts)) dpsi = 0.0;
  }
  /* (5.16)-(5.21): errors, virtual controls, their bounds and derivatives */
  x1 = z[HELI_Z_THETA] - r[HELI_REF_ZD1];
  x3 = z[HELI_Z_PSI] - r[HELI_REF_ZD3];
  s1 = -g1 * psi * x1;
  s2 = -g3 * psi * x3;
  e1 = tanh(s1 / q1);
  e2 = tanh(s2 / q2);
  h1 = q1 * e1;
  h2 = q2 * e2;
  h1d = -(1.0 - e1 * e1) * g1 * (dpsi * x1 + psi * (z[HELI_Z_THETA_DOT] - r[HELI_REF_ZD1_DOT]));
  h2d = -(1.0 - e2 * e2) * g3 * (dpsi * x3 + psi * (z[HELI_Z_PSI_DOT] - r[HELI_REF_ZD3_DOT]));
  x2 = z[HELI_Z_THETA_DOT] - h1 - r[HELI_REF_ZD1_DOT];
  x4 = z[HELI_Z_PSI_DOT] - h2 - r[HELI_REF_ZD3_DOT];
  /* regressors of (5.11) */
  sincos(z[HELI_Z_THETA], &s, &c);
  th1[0] = -z[HELI_Z_THETA_DOT];
  th1[1] = -c;
  th1[2] = -z[HELI_Z_PSI_DOT] * z[HELI_Z_PSI_DOT] * c * s;
  th2[0] = -z[HELI_Z_PSI_DOT];
  th2[1] = z[HELI_Z_THETA_DOT] * z[HELI_Z_PSI_DOT] * c * s;
  /* (5.23)-(5.24) */
  up = -a1 * x1 -
       a1 * (th1[0] * est[HELI_EST_PHI1_0] + th1[1] * est[HELI_EST_PHI1_1] + th1[2] * est[HELI_EST_PHI1_2]) -
       g2 * psi * x2 + h1d +
       r[HELI_REF_ZD1_DDOT];
  uy = -a2 * x3 - a2 * (th2[0] * est[HELI_EST_PHI2_0] + th2[1] * est[HELI_EST_PHI2_1]) - g4 * psi * x4 + h2d + r[HELI_REF_ZD3_DDOT];
  o->u[HELI_U_U_P] = est[HELI_EST_RHO1] * up;
  o->u[HELI_U_U_Y] = est[HELI_EST_RHO2] * uy;
  o->hu[HELI_HU_HU_P] = qp * tanh(o->u[HELI_U_U_P] / qp);
  o->hu[HELI_HU_HU_Y] = qy * tanh(o->u[HELI_U_U_Y] / qy);
  /* input path (5.11): V = K^-1 h(u), then the amplifier clip */
  det = kpp * kyy - kpy * kyp;
  if (path == HELI_INPUT_PATH_TORQUE) {
    vp = (kyy * o->hu[HELI_HU_HU_P] - kpy * o->hu[HELI_HU_HU_Y]) / det;
    vy = (kpp * o->hu[HELI_HU_HU_Y] - kyp * o->hu[HELI_HU_HU_P]) / det;
  } else if (path == HELI_INPUT_PATH_TANH_VOLTS) {
    vp = qp * tanh((kyy * o->u[HELI_U_U_P] - kpy * o->u[HELI_U_U_Y]) / det / qp);
    vy = qy * tanh((kpp * o->u[HELI_U_U_Y] - kyp * o->u[HELI_U_U_P]) / det / qy);
  } else {
    vp = o->hu[HELI_HU_HU_P];
    vy = o->hu[HELI_HU_HU_Y];
  }
  o->v_cmd[HELI_V_V_P] = vp;
  o->v_cmd[HELI_V_V_Y] = vy;
  o->v[HELI_V_V_P] = clip(vp, pp[HELI_PP_V_MAX_P]);
  o->v[HELI_V_V_Y] = clip(vy, pp[HELI_PP_V_MAX_Y]);
  /* adaptive laws (5.25)-(5.28) */
  for (i = 0; i < 3; ++i) o->est_dot[i] = (xi1[3 * i] * th1[0] + xi1[3 * i + 1] * th1[1] + xi1[3 * i + 2] * th1[2]) * x2;
  for (i = 0; i < 2; ++i) o->est_dot[3 + i] = (xi2[2 * i] * th2[0] + xi2[2 * i + 1] * th2[1]) * x4;
  o->est_dot[HELI_EST_RHO1] = -pc[HELI_PC_UPS1] * up * x2;
  o->est_dot[HELI_EST_RHO2] = -pc[HELI_PC_UPS2] * uy * x4;
  o->diag[HELI_DIAG_X1] = x1;
  o->diag[HELI_DIAG_X2] = x2;
  o->diag[HELI_DIAG_X3] = x3;
  o->diag[HELI_DIAG_X4] = x4;
  o->diag[HELI_DIAG_SIGMA1] = s1;
  o->diag[HELI_DIAG_SIGMA2] = s2;
  o->diag[HELI_DIAG_H1] = h1;
  o->diag[HELI_DIAG_H2] = h2;
  o->diag[HELI_DIAG_H1_DOT] = h1d;
  o->diag[HELI_DIAG_H2_DOT] = h2d;
  o->diag[HELI_DIAG_PSI_T] = psi;
  o->diag[HELI_DIAG_PSI_T_DOT] = dpsi;
  o->diag[HELI_DIAG_UBAR_P] = up;
  o->diag[HELI_DIAG_UBAR_Y] = uy;
}
