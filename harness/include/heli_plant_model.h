/*
 * A simulated rig: the generated plant (heli_plant_rk4, volts held over each
 * sample period, sub-stepped), the amplifier (DAC volts * cable gain; the
 * generated plant clips to the amplifier limits itself) and the encoders
 * (heli_sensing.h quantisation). Used by the sim backend, heli_plant_server
 * and the Quanser test double. No allocation.
 */
#ifndef HELI_PLANT_MODEL_H
#define HELI_PLANT_MODEL_H

#include <stdint.h>

#include "heli_layout.h"
#include "heli_sensing.h"

typedef struct {
  double z[HELI_NZ];      /* plant state (SI) */
  double pp[HELI_NPP];    /* plant parameters */
  double period;          /* s */
  int substeps;
  long k;                 /* sample index of z (t = k * period) */
  double motor[2];        /* held motor volts (amplifier output) */
  heli_encoder_cfg enc;
  int failed;             /* the generated step returned nonzero or went non-finite */
} heli_plant_model;

/* Returns 0, or -1 on unusable values. */
int heli_plant_model_init(heli_plant_model *m, const double z0[HELI_NZ], const double pp[HELI_NPP],
                          double period, int substeps, const heli_encoder_cfg *enc);

/* Hold DAC volts: motor = dac * cable gain (UPM amplifiers). Non-finite -> 0. */
void heli_plant_model_set_dac(heli_plant_model *m, const double dac[2]);

/* Advance to sample k (no-op if k <= m->k; at most max_adv periods). */
int heli_plant_model_advance_to(heli_plant_model *m, long k, long max_adv);

/* Quantised encoder counts of the current state. */
void heli_plant_model_counts(const heli_plant_model *m, int32_t counts[2]);

#endif /* HELI_PLANT_MODEL_H */
