/* Simulated rig: generated plant + amplifier + encoders (heli_plant_model.h). */
#include "heli_plant_model.h"

#include <math.h>
#include <string.h>

#include "heli_params.h"
#include "heli_api.h"

int heli_plant_model_init(heli_plant_model *m, const double z0[HELI_NZ], const double pp[HELI_NPP],
                          double period, int substeps, const heli_encoder_cfg *enc) {
  int i;
  if (!(isfinite(period) && period > 0.0) || substeps < 1 || substeps > 10000) return -1;
  for (i = 0; i < HELI_NZ; ++i)
    if (!isfinite(z0[i])) return -1;
  memcpy(m->z, z0, sizeof m->z);
  memcpy(m->pp, pp, sizeof m->pp);
  m->period = period;
  m->substeps = substeps;
  m->k = 0;
  m->motor[0] = m->motor[1] = 0.0;
  m->enc = *enc;
  m->failed = 0;
  return 0;
}

void heli_plant_model_set_dac(heli_plant_model *m, const double dac[2]) {
  /* the amplifier: motor volts = DAC volts * cable gain */
  m->motor[0] = isfinite(dac[0]) ? dac[0] * HELI_RIG_CABLE_GAIN_P : 0.0;
  m->motor[1] = isfinite(dac[1]) ? dac[1] * HELI_RIG_CABLE_GAIN_Y : 0.0;
}

int heli_plant_model_advance_to(heli_plant_model *m, long k, long max_adv) {
  heli_plant_rk4_in in;
  heli_plant_rk4_out o;
  long n;
  int s;
  if (k <= m->k) return 0;
  n = k - m->k;
  if (n > max_adv) n = max_adv;
  in.dt = m->period / (double)m->substeps;
  in.v[HELI_V_V_P] = m->motor[HELI_AXIS_PITCH]; /* the model's V layout, from the motor channels */
  in.v[HELI_V_V_Y] = m->motor[HELI_AXIS_YAW];
  memcpy(in.pp, m->pp, sizeof in.pp);
  memcpy(in.z, m->z, sizeof in.z);
  for (; n > 0; --n) {
    for (s = 0; s < m->substeps; ++s) {
      if (heli_plant_rk4_eval(&in, &o) != 0 || heli_plant_rk4_out_nonfinite(&o) >= 0) {
        m->failed = 1;
        return -1;
      }
      memcpy(in.z, o.z_next, sizeof in.z);
    }
    memcpy(m->z, in.z, sizeof m->z);
    m->k++;
  }
  return 0;
}

void heli_plant_model_counts(const heli_plant_model *m, int32_t counts[2]) {
  counts[0] = heli_rad_to_counts(&m->enc, HELI_AXIS_PITCH, m->z[HELI_Z_THETA]);
  counts[1] = heli_rad_to_counts(&m->enc, HELI_AXIS_YAW, m->z[HELI_Z_PSI]);
}
