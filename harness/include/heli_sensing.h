/*
 * Sensing of the rig: encoder counts -> radians, the velocity estimate
 * (Quanser's second-order derivative filter), and the inverse (radians ->
 * quantised counts) for simulated encoders.
 *
 * Shared by the rig loop (harness/src/rig/rig.c), the in-process and UDP
 * plant backends and any rig-realistic simulator: one implementation of the
 * sensor model for all of them. Pure functions, no allocation, no globals.
 *
 * Angles: pitch theta = count * sign_p * 2 pi / counts_p + theta_rest,
 *         yaw   psi   = count * sign_y * 2 pi / counts_y.
 * (docs/rig-facts.md: pitch -2 pi/4096 rad/count, yaw +2 pi/8192; pitch is
 * zeroed with the nose resting down at theta_rest.)
 *
 * Quantisation of the inverse (simulated encoder): ROUND to the nearest
 * count, count = floor(x + 1/2) with x = (angle - offset) / (sign * 2 pi/N).
 * Why round rather than floor: a real 4X quadrature counter switches at the
 * line edges, so its reading depends on the direction of travel (it behaves
 * like floor in one direction and ceil in the other); no single static map is
 * exact. Round gives an unbiased error of at most half a count in both
 * directions (0.044 deg pitch, 0.022 deg yaw) and maps every angle that
 * the forward map produces back to its own count (round-trip exact).
 *
 * Velocity filter: H(s) = wc^2 s / (s^2 + 2 zeta wc s + wc^2), discretised
 * with the bilinear (Tustin) transform at the sample period T, no pre-warp.
 * Why Tustin: (1) it maps the stable s-plane onto the unit disc for every
 * wc*T, so no choice of scenario values can make the filter unstable; (2) the
 * discrete filter keeps H(0) = 0 exactly and the exact ramp gain (a ramp of
 * slope a gives a in steady state), so it is an unbiased differentiator;
 * (3) closed-form coefficients, no matrix exponential with separate
 * under/over/critically-damped cases (an exact-ZOH discretisation would need
 * those, and it assumes a staircase input, whereas the angle is continuous).
 * At wc T = 2 pi 20 / 1000 = 0.126 the frequency warping at wc is 0.13 %.
 * Realisation: transposed direct form II biquad,
 *   y = b0 x + s1;  s1 <- b1 x - a1 y + s2;  s2 <- b2 x - a2 y,
 * with K = 2/T, a0 = K^2 + 2 zeta wc K + wc^2,
 *   b0 = wc^2 K / a0, b1 = 0, b2 = -b0,
 *   a1 = 2 (wc^2 - K^2) / a0, a2 = (K^2 - 2 zeta wc K + wc^2) / a0.
 * Initialisation at rest: heli_velfilt_reset(f, x0) sets the states to the
 * steady state of a constant input x0 with zero output (s1 = s2 = b2 x0), so
 * the first output is exactly 0 when the rig starts at rest: no start-up
 * transient (a zero state would see a step of x0 and output a huge spike).
 */
#ifndef HELI_SENSING_H
#define HELI_SENSING_H

#include <stdint.h>

enum { HELI_AXIS_PITCH = 0, HELI_AXIS_YAW = 1, HELI_NAXES = 2 };

typedef struct {
  double counts_per_rev[HELI_NAXES]; /* counts/rev (4X quadrature) */
  double sign[HELI_NAXES];           /* +1 / -1 */
  double offset[HELI_NAXES];         /* rad at count 0: pitch theta_rest, yaw 0 */
} heli_encoder_cfg;

/* Configure from rig values; returns 0, or -1 if a value is unusable
 * (counts <= 0, |sign| != 1, non-finite). */
int heli_encoder_cfg_init(heli_encoder_cfg *cfg, double counts_p, double sign_p, double theta_rest,
                          double counts_y, double sign_y);

/* rad per count of an axis (signed). */
double heli_encoder_gain(const heli_encoder_cfg *cfg, int axis);

/* counts -> rad. */
double heli_counts_to_rad(const heli_encoder_cfg *cfg, int axis, int32_t count);

/* rad -> quantised counts (round to nearest, see above); saturates to the
 * int32 range (a real counter would wrap; the rig never gets there). */
int32_t heli_rad_to_counts(const heli_encoder_cfg *cfg, int axis, double angle);

typedef struct {
  double b0, b2, a1, a2; /* coefficients (b1 = 0) */
  double s1, s2;         /* states of the transposed direct form II */
} heli_velfilt;

/* Tustin discretisation at period T (s) of wc^2 s/(s^2 + 2 zeta wc s + wc^2).
 * Returns 0, or -1 if T, wc or zeta are not finite and positive. */
int heli_velfilt_init(heli_velfilt *f, double wc, double zeta, double T);

/* Start at rest at input value x0: the next output for input x0 is 0. */
void heli_velfilt_reset(heli_velfilt *f, double x0);

/* One sample: input x (rad), returns the velocity estimate (rad/s). */
double heli_velfilt_step(heli_velfilt *f, double x);

#endif /* HELI_SENSING_H */
