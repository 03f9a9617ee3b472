/* Sensor model of the rig: see heli_sensing.h for the maths and the choices. */
#include "heli_sensing.h"

#include <math.h>

#include "heli_api.h"

static const double HELI_TWO_PI = 6.283185307179586476925286766559;

int heli_encoder_cfg_init(heli_encoder_cfg *cfg, double counts_p, double sign_p, double theta_rest,
                          double counts_y, double sign_y) {
  if (!(isfinite(counts_p) && counts_p > 0.0 && isfinite(counts_y) && counts_y > 0.0)) return -1;
  if (!((sign_p == 1.0 || sign_p == -1.0) && (sign_y == 1.0 || sign_y == -1.0))) return -1;
  if (!isfinite(theta_rest)) return -1;
  cfg->counts_per_rev[HELI_AXIS_PITCH] = counts_p;
  cfg->counts_per_rev[HELI_AXIS_YAW] = counts_y;
  cfg->sign[HELI_AXIS_PITCH] = sign_p;
  cfg->sign[HELI_AXIS_YAW] = sign_y;
  cfg->offset[HELI_AXIS_PITCH] = theta_rest;
  cfg->offset[HELI_AXIS_YAW] = 0.0;
  return 0;
}

double heli_encoder_gain(const heli_encoder_cfg *cfg, int axis) {
  return cfg->sign[axis] * HELI_TWO_PI / cfg->counts_per_rev[axis];
}

double heli_counts_to_rad(const heli_encoder_cfg *cfg, int axis, int32_t count) {
  return (double)count * heli_encoder_gain(cfg, axis) + cfg->offset[axis];
}

int32_t heli_rad_to_counts(const heli_encoder_cfg *cfg, int axis, double angle) {
  double x = (angle - cfg->offset[axis]) / heli_encoder_gain(cfg, axis);
  double c = floor(x + 0.5);
  if (!(c == c)) return 0; /* NaN angle: no meaningful count (callers check finiteness) */
  if (c > 2147483647.0) return INT32_MAX;
  if (c < -2147483648.0) return INT32_MIN;
  return (int32_t)c;
}

int heli_velfilt_init(heli_velfilt *f, double wc, double zeta, double T) {
  heli_velfilt_coeffs_in in;
  heli_velfilt_coeffs_out out;
  if (!(isfinite(wc) && wc > 0.0 && isfinite(zeta) && zeta > 0.0 && isfinite(T) && T > 0.0)) return -1;
  in.wc = wc;
  in.zeta = zeta;
  in.period = T;
  /* the coefficients of models/sampled.py velfilt_coefficients, generated */
  if (heli_velfilt_coeffs_eval(&in, &out) != 0 || heli_velfilt_coeffs_out_nonfinite(&out) >= 0) return -1;
  f->b0 = out.fc[HELI_FC_B0];
  f->b2 = out.fc[HELI_FC_B2];
  f->a1 = out.fc[HELI_FC_A1];
  f->a2 = out.fc[HELI_FC_A2];
  f->s1 = 0.0;
  f->s2 = 0.0;
  return 0;
}

void heli_velfilt_reset(heli_velfilt *f, double x0) {
  /* steady state of input x0, output 0: s2 = b2 x0, s1 = b1 x0 + s2 = b2 x0 */
  f->s1 = f->b2 * x0;
  f->s2 = f->b2 * x0;
}

double heli_velfilt_step(heli_velfilt *f, double x) {
  double y = f->b0 * x + f->s1;
  f->s1 = -f->a1 * y + f->s2; /* b1 = 0 */
  f->s2 = f->b2 * x - f->a2 * y;
  return y;
}
