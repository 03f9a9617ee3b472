/* Backend selection and the motor -> DAC conversion shared by all backends. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "heli_io.h"
#include "heli_params.h"

const heli_io_ops *heli_io_backend(int backend) {
  switch (backend) {
    case HELI_BACKEND_SIM: return &heli_io_sim_ops;
    case HELI_BACKEND_UDP: return &heli_io_udp_ops;
    case HELI_BACKEND_QUANSER: return heli_io_quanser_ops();
    default: return NULL;
  }
}

static double clip(double x, double lim) {
  /* SAFETY: non-finite -> 0 V; then symmetric saturation */
  if (!isfinite(x)) return 0.0;
  if (x > lim) return lim;
  if (x < -lim) return -lim;
  return x;
}

void heli_io_motor_to_dac(const double motor[2], double dac[2]) {
  /* SAFETY: saturate in motor volts first, then divide by the cable gain,
   * then saturate to the DAC range (docs/rig-facts.md: UPM-2405 / UPM-1503, cable gains 5 and 3). */
  dac[0] = clip(clip(motor[0], HELI_RIG_V_MAX_P) / HELI_RIG_CABLE_GAIN_P, HELI_RIG_DAC_MAX);
  dac[1] = clip(clip(motor[1], HELI_RIG_V_MAX_Y) / HELI_RIG_CABLE_GAIN_Y, HELI_RIG_DAC_MAX);
}

int heli_io_open(heli_io *io, const heli_io_ops *ops, const heli_io_config *cfg) {
  int rc;
  memset(io, 0, sizeof *io);
  io->ops = ops;
  if (!ops) {
    snprintf(io->msg, sizeof io->msg, "backend not compiled in");
    return HELI_IO_ERR_UNSUPPORTED;
  }
  rc = ops->open(io, cfg);
  if (rc == HELI_IO_OK) io->opened = 1;
  return rc;
}

int heli_io_start(heli_io *io, const heli_io_config *cfg) {
  int rc;
  if (!io->opened || !io->ops->start) return HELI_IO_OK;
  rc = io->ops->start(io, cfg);
  if (rc != HELI_IO_OK) io->opened = 0; /* the backend wrote 0 V and closed itself */
  return rc;
}

int heli_io_read(heli_io *io, long k, int32_t counts[2]) {
  int rc = io->ops->read_encoders(io, k, counts);
  if (rc == HELI_IO_OK) io->stats.reads++;
  return rc;
}

int heli_io_write_volts(heli_io *io, const double motor[2]) {
  double dac[2];
  heli_io_motor_to_dac(motor, dac);
  io->last_dac[0] = dac[0];
  io->last_dac[1] = dac[1];
  io->last_motor[0] = dac[0] * HELI_RIG_CABLE_GAIN_P;
  io->last_motor[1] = dac[1] * HELI_RIG_CABLE_GAIN_Y;
  io->stats.writes++;
  return io->ops->write_dac(io, dac);
}

int heli_io_safe_stop(heli_io *io) {
  int rc = HELI_IO_OK;
  if (io->opened) {
    io->stats.writes++;
    rc = io->ops->safe_stop(io);
  }
  if (rc == HELI_IO_OK) { /* SAFETY: record 0 V only once it was written (nothing driven if not opened) */
    io->last_dac[0] = io->last_dac[1] = 0.0;
    io->last_motor[0] = io->last_motor[1] = 0.0;
  }
  return rc;
}

void heli_io_close(heli_io *io) {
  if (io->opened) io->ops->close(io);
  io->opened = 0;
}
