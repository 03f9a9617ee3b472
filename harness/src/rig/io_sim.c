/* sim backend: the generated plant in-process (heli_plant_model.h). */
#include <stdio.h>

#include "heli_io.h"
#include "heli_plant_model.h"

static heli_plant_model sim_plant; /* static: no allocation */

static int sim_open(heli_io *io, const heli_io_config *cfg) {
  const heli_scenario *sc = cfg->sc;
  heli_encoder_cfg enc;
  if (heli_encoder_cfg_init(&enc, sc->rig.enc_counts_p, sc->rig.enc_sign_p, sc->rig.theta_rest,
                            sc->rig.enc_counts_y, sc->rig.enc_sign_y) != 0) {
    snprintf(io->msg, sizeof io->msg, "sim: unusable encoder configuration (rig.enc_*)");
    return HELI_IO_ERR_CONFIG;
  }
  if (heli_plant_model_init(&sim_plant, sc->x0, sc->pp_true, cfg->period, cfg->sim_substeps, &enc) != 0) {
    snprintf(io->msg, sizeof io->msg, "sim: unusable plant configuration");
    return HELI_IO_ERR_CONFIG;
  }
  io->ctx = &sim_plant;
  return HELI_IO_OK;
}

static int sim_read(heli_io *io, long k, int32_t counts[2]) {
  heli_plant_model *m = (heli_plant_model *)io->ctx;
  if (heli_plant_model_advance_to(m, k, HELI_PKT_MAX_ADVANCE) != 0) {
    snprintf(io->msg, sizeof io->msg, "sim: plant integration failed at sample %ld", k);
    return HELI_IO_ERR_READ;
  }
  heli_plant_model_counts(m, counts);
  return HELI_IO_OK;
}

static int sim_write(heli_io *io, const double dac[2]) {
  heli_plant_model_set_dac((heli_plant_model *)io->ctx, dac);
  return HELI_IO_OK;
}

static int sim_safe_stop(heli_io *io) {
  static const double zero[2] = {0.0, 0.0};
  heli_plant_model_set_dac((heli_plant_model *)io->ctx, zero); /* SAFETY: 0 V */
  return HELI_IO_OK;
}

static void sim_close(heli_io *io) { io->ctx = NULL; }

const heli_io_ops heli_io_sim_ops = {"sim", 0, sim_open, sim_read, sim_write, sim_safe_stop, sim_close, NULL};
