/*
 * quanser backend: the Quanser HIL C API (hil.h of the Quanser HIL SDK /
 * QUARC; proprietary, not shipped here). Compiled only when the build defines
 * HELI_HAVE_QUANSER (cmake -DQUANSER_SDK_DIR=...); otherwise
 * heli_io_quanser_ops() returns NULL and the rig loop says so.
 *
 * Written against the documented signatures; tested ONLY against the test
 * double harness/tests/quanser_double (call order, error paths).
 * IT HAS NOT RUN ON HARDWARE.
 *
 * Sequence:
 *   open:  hil_open(card_type, card_id)
 *          hil_set_encoder_quadrature_mode(enc 0,1: 4X)
 *          hil_set_encoder_counts(enc 0,1: 0)        pitch zero = nose resting down
 *          hil_set_analog_output_ranges(ao 0,1: +-HELI_RIG_DAC_MAX)
 *          hil_write_analog(ao 0,1: 0 V)
 *          hil_watchdog_set_analog_expiration_state(ao 0,1: 0 V)   SAFETY
 *   (heli_rig's start-up gain check runs here: the card is open, at 0 V,
 *    nothing armed, so a long check cannot expire the watchdog or overflow
 *    the task buffer)
 *   start: hil_watchdog_start(timeout)                             SAFETY
 *          hil_task_create_encoder_reader(buffer, enc 0,1)
 *          hil_task_start(task, HARDWARE_CLOCK_0, rate, -1 = run until stopped)
 *   loop:  hil_task_read_encoder(task, 1 sample)   blocks until the next sample
 *          hil_write_analog(ao 0,1: DAC volts)
 *          hil_watchdog_reload                     0 = expired -> fault
 *   safe_stop: hil_write_analog(ao 0,1: 0 V)       SAFETY: the last write
 *   close: hil_task_stop, hil_task_delete, hil_watchdog_stop, hil_watchdog_clear, hil_close
 * A failure inside open or start runs the same teardown for what was set up.
 *
 * Choices: watchdog timeout = 10 sample periods, at least 10 ms (the outputs
 * go to 0 V if the loop stalls for that long); task buffer = 1 % of a second
 * of samples, at least 2 (10 ms at 1 kHz): if the loop falls further behind,
 * hil_task_read_encoder reports a buffer overflow and the loop makes a safe
 * stop instead of controlling on stale samples.
 */
#define _POSIX_C_SOURCE 200809L
#include <stdio.h>
#include <errno.h>
#include <string.h>
#include <time.h>

#include "heli_io.h"

#ifdef HELI_HAVE_QUANSER
#include "hil.h"
#include "quanser_messages.h"

#include "heli_params.h"

typedef struct {
  t_card card;
  t_task task;
  int card_open, task_created, task_started, watchdog_started;
  int zero_failed;     /* the 0 V safe-stop write failed: let the watchdog force 0 V */
  double wd_timeout_s; /* watchdog timeout (s) */
} quanser_ctx;

static quanser_ctx qctx; /* static: no allocation */
static const t_uint32 q_enc[2] = {0, 1}; /* encoder 0 = pitch, 1 = yaw */
static const t_uint32 q_ao[2] = {0, 1};  /* analog output 0 = pitch motor, 1 = yaw motor */

static void q_msg(heli_io *io, const char *what, t_error e) {
  char m[160];
  m[0] = '\0';
  msg_get_error_message(NULL, e, m, sizeof m);
  snprintf(io->msg, sizeof io->msg, "quanser: %s failed (%d): %s", what, (int)e, m);
}

static void q_teardown(void) {
  if (qctx.task_started) hil_task_stop(qctx.task);
  if (qctx.task_created) hil_task_delete(qctx.task);
  if (qctx.watchdog_started && qctx.zero_failed) {
    /* SAFETY: the 0 V write failed, so the hardware watchdog is the only thing that
     * can bring the outputs to 0 V: stop reloading it (we do), wait past its timeout
     * so it expires to its 0 V expiration state, and do NOT stop or clear it. */
    double w = 2.0 * qctx.wd_timeout_s + 0.01;
    struct timespec until;
    clock_gettime(CLOCK_MONOTONIC, &until);
    until.tv_sec += (time_t)w;
    until.tv_nsec += (long)((w - (double)(time_t)w) * 1e9);
    if (until.tv_nsec >= 1000000000L) {
      until.tv_sec += 1;
      until.tv_nsec -= 1000000000L;
    }
    /* SAFETY: an absolute deadline, resumed after every signal: a second Ctrl-C must not cut it short */
    while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &until, NULL) == EINTR) {
    }
  } else if (qctx.watchdog_started) {
    hil_watchdog_stop(qctx.card);
    hil_watchdog_clear(qctx.card);
  }
  if (qctx.card_open) hil_close(qctx.card);
  memset(&qctx, 0, sizeof qctx);
}

static int q_fail(heli_io *io, const char *what, t_error e) {
  static const t_double zero_v[2] = {0.0, 0.0};
  q_msg(io, what, e);
  if (qctx.card_open) hil_write_analog(qctx.card, q_ao, 2, zero_v); /* SAFETY: 0 V */
  q_teardown();
  io->ctx = NULL;
  return HELI_IO_ERR_OPEN;
}

static int q_open(heli_io *io, const heli_io_config *cfg) {
  const t_encoder_quadrature_mode quad[2] = {ENCODER_QUADRATURE_4X, ENCODER_QUADRATURE_4X};
  const t_int32 zero_counts[2] = {0, 0};
  const t_double lo[2] = {-HELI_RIG_DAC_MAX, -HELI_RIG_DAC_MAX};
  const t_double hi[2] = {HELI_RIG_DAC_MAX, HELI_RIG_DAC_MAX};
  const t_double zero_v[2] = {0.0, 0.0};
  const t_uint wd_ch[2] = {0, 1};
  double wd_timeout = 10.0 * cfg->period;
  t_error e;
  if (wd_timeout < 0.01) wd_timeout = 0.01;
  memset(&qctx, 0, sizeof qctx);
  qctx.wd_timeout_s = wd_timeout; /* after the memset (review) */
  io->ctx = &qctx;

  e = hil_open(cfg->card_type ? cfg->card_type : "q8_usb", cfg->card_id ? cfg->card_id : "0", &qctx.card);
  if (e < 0) return q_fail(io, "hil_open", e);
  qctx.card_open = 1;
  if ((e = hil_set_encoder_quadrature_mode(qctx.card, q_enc, 2, quad)) < 0)
    return q_fail(io, "hil_set_encoder_quadrature_mode", e);
  if ((e = hil_set_encoder_counts(qctx.card, q_enc, 2, zero_counts)) < 0)
    return q_fail(io, "hil_set_encoder_counts", e);
  if ((e = hil_set_analog_output_ranges(qctx.card, q_ao, 2, lo, hi)) < 0)
    return q_fail(io, "hil_set_analog_output_ranges", e);
  if ((e = hil_write_analog(qctx.card, q_ao, 2, zero_v)) < 0) return q_fail(io, "hil_write_analog", e);
  /* SAFETY: the board forces 0 V when the loop stops reloading the watchdog */
  if ((e = hil_watchdog_set_analog_expiration_state(qctx.card, wd_ch, 2, zero_v)) < 0)
    return q_fail(io, "hil_watchdog_set_analog_expiration_state", e);
  return HELI_IO_OK;
}

/* Arm the watchdog and start the clock: right before the loop's first read. */
static int q_start(heli_io *io, const heli_io_config *cfg) {
  double rate = 1.0 / cfg->period;
  t_uint32 buffer = (t_uint32)(rate * 0.01);
  t_error e;
  if (buffer < 2) buffer = 2;
  if ((e = hil_watchdog_start(qctx.card, qctx.wd_timeout_s)) < 0) return q_fail(io, "hil_watchdog_start", e);
  qctx.watchdog_started = 1;
  if ((e = hil_task_create_encoder_reader(qctx.card, buffer, q_enc, 2, &qctx.task)) < 0)
    return q_fail(io, "hil_task_create_encoder_reader", e);
  qctx.task_created = 1;
  if ((e = hil_task_start(qctx.task, HARDWARE_CLOCK_0, rate, (t_uint32)-1)) < 0)
    return q_fail(io, "hil_task_start", e);
  qctx.task_started = 1;
  return HELI_IO_OK;
}

static int q_read(heli_io *io, long k, int32_t counts[2]) {
  t_int32 buf[2];
  t_error e;
  (void)k; /* paced by the board's clock */
  e = hil_task_read_encoder(qctx.task, 1, buf);
  if (e < 0) {
    q_msg(io, "hil_task_read_encoder", e);
    return HELI_IO_ERR_READ;
  }
  counts[0] = buf[0];
  counts[1] = buf[1];
  return HELI_IO_OK;
}

static int q_write(heli_io *io, const double dac[2]) {
  t_error e = hil_write_analog(qctx.card, q_ao, 2, dac);
  if (e < 0) {
    q_msg(io, "hil_write_analog", e);
    return HELI_IO_ERR_WRITE;
  }
  e = hil_watchdog_reload(qctx.card);
  if (e < 0) {
    q_msg(io, "hil_watchdog_reload", e);
    return HELI_IO_ERR_WATCHDOG;
  }
  if (e == 0) { /* SAFETY: the watchdog had expired: outputs are at 0 V, stop */
    snprintf(io->msg, sizeof io->msg, "quanser: watchdog expired (outputs forced to 0 V)");
    return HELI_IO_ERR_WATCHDOG;
  }
  return HELI_IO_OK;
}

static int q_safe_stop(heli_io *io) {
  static const t_double zero_v[2] = {0.0, 0.0};
  t_error e = 0;
  int attempt;
  for (attempt = 0; attempt < 3; ++attempt) { /* SAFETY: 0 V, the last write; retried */
    e = hil_write_analog(qctx.card, q_ao, 2, zero_v);
    if (e >= 0) return HELI_IO_OK;
    {
      struct timespec d = {0, 1000000L}; /* 1 ms: back-to-back retries of a failed transfer fail together */
      nanosleep(&d, NULL);
    }
  }
  qctx.zero_failed = 1; /* SAFETY: q_teardown leaves the watchdog to expire to 0 V */
  q_msg(io, "hil_write_analog (safe stop, 3 attempts)", e);
  return HELI_IO_ERR_WRITE;
}

static void q_close(heli_io *io) {
  q_teardown();
  io->ctx = NULL;
}

static const heli_io_ops q_ops = {"quanser", 1, q_open, q_read, q_write, q_safe_stop, q_close, q_start};

const heli_io_ops *heli_io_quanser_ops(void) { return &q_ops; }

#else

const heli_io_ops *heli_io_quanser_ops(void) { return NULL; }

#endif
