/*
 * TEST DOUBLE of the Quanser HIL API (hil.h in this folder).
 *
 * Records every call, in order, one line each, to the file named by the
 * environment variable HIL_DOUBLE_LOG (stderr if unset):
 *     <function> [arguments]
 * e.g. "hil_write_analog 0 1 2.5 -1.2". The log is flushed at every call.
 *
 * Plays a simulated rig (heli_plant_model.h: the generated plant, default
 * parameters, starting at rest with the nose down: theta = HELI_RIG_THETA_REST,
 * counts 0): hil_write_analog holds DAC volts, hil_task_read_encoder paces
 * itself on CLOCK_MONOTONIC at the task's rate (blocks until the next sample
 * like the board's hardware clock), advances the plant one sample and
 * returns the quantised counts.
 *
 * Fault injection: HIL_DOUBLE_FAIL="<function>:<n>" makes the n-th call
 * (1-based) of <function> return error -1 (HIL_DOUBLE_ERR), and every later
 * call of it as well. HIL_DOUBLE_EXPIRE=<n>: the n-th hil_watchdog_reload
 * returns 0 (expired).
 */
#define _POSIX_C_SOURCE 200809L
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "heli_layout.h"
#include "heli_default_scenario.h"
#include "heli_params.h"
#include "heli_plant_model.h"
#include "hil.h"
#include "quanser_messages.h"

#define HIL_DOUBLE_ERR (-1)

struct tag_card { int open; };
struct tag_task { double rate; int started; long n; struct timespec t0; };

static struct tag_card the_card;
static struct tag_task the_task;
static FILE *logf_;
static heli_plant_model plant;
static int plant_ready;

static FILE *dlog(void) {
  if (!logf_) {
    const char *p = getenv("HIL_DOUBLE_LOG");
    logf_ = p ? fopen(p, "w") : NULL;
    if (!logf_) logf_ = stderr;
  }
  return logf_;
}

/* count calls per function; return nonzero if this call must fail */
static int should_fail(const char *fn) {
  static char name[64];
  static long at = -1, seen = 0;
  static int parsed = 0;
  if (!parsed) {
    const char *s = getenv("HIL_DOUBLE_FAIL");
    const char *c = s ? strchr(s, ':') : NULL;
    parsed = 1;
    if (c && (size_t)(c - s) < sizeof name) {
      memcpy(name, s, (size_t)(c - s));
      name[c - s] = '\0';
      at = strtol(c + 1, NULL, 10);
    }
  }
  if (at < 0 || strcmp(fn, name) != 0) return 0;
  return ++seen >= at;
}

static t_error ret(const char *fn) {
  if (should_fail(fn)) {
    fprintf(dlog(), "%s -> ERROR %d\n", fn, HIL_DOUBLE_ERR);
    fflush(dlog());
    return HIL_DOUBLE_ERR;
  }
  return 0;
}

static void logline(const char *fn, const char *fmt, ...);
#include <stdarg.h>
static void logline(const char *fn, const char *fmt, ...) {
  va_list ap;
  fputs(fn, dlog());
  if (fmt && *fmt) {
    fputc(' ', dlog());
    va_start(ap, fmt);
    vfprintf(dlog(), fmt, ap);
    va_end(ap);
  }
  fputc('\n', dlog());
  fflush(dlog());
}

t_error hil_open(const char *card_type, const char *card_identifier, t_card *card) {
  logline("hil_open", "%s %s", card_type, card_identifier);
  if (ret("hil_open")) return HIL_DOUBLE_ERR;
  the_card.open = 1;
  *card = &the_card;
  return 0;
}

static struct timespec last_reload; /* when the loop last reloaded the watchdog */

t_error hil_close(t_card card) {
  /* logs the time since the last watchdog reload: the watchdog must have expired by then
   * when the 0 V write failed (the backend leaves it to expire) */
  struct timespec now;
  clock_gettime(CLOCK_MONOTONIC, &now);
  logline("hil_close", "%.6f", (double)(now.tv_sec - last_reload.tv_sec) +
                                   1e-9 * (double)(now.tv_nsec - last_reload.tv_nsec));
  if (card != &the_card || !card->open) return HIL_DOUBLE_ERR;
  card->open = 0;
  return ret("hil_close");
}

t_error hil_set_encoder_quadrature_mode(t_card card, const t_uint32 channels[], t_uint32 num_channels,
                                        const t_encoder_quadrature_mode mode[]) {
  (void)card;
  logline("hil_set_encoder_quadrature_mode", "%u %u %d %d", num_channels > 0 ? channels[0] : 99u,
          num_channels > 1 ? channels[1] : 99u, (int)mode[0], num_channels > 1 ? (int)mode[1] : -1);
  return ret("hil_set_encoder_quadrature_mode");
}

t_error hil_set_encoder_counts(t_card card, const t_uint32 channels[], t_uint32 num_channels, const t_int32 buffer[]) {
  heli_encoder_cfg enc;
  double z0[HELI_NZ] = {HELI_RIG_THETA_REST, 0.0, 0.0, 0.0};
  (void)card;
  (void)channels;
  logline("hil_set_encoder_counts", "%u %d %d", num_channels, (int)buffer[0], num_channels > 1 ? (int)buffer[1] : 0);
  heli_encoder_cfg_init(&enc, HELI_RIG_ENC_COUNTS_P, HELI_RIG_ENC_SIGN_P, HELI_RIG_THETA_REST, HELI_RIG_ENC_COUNTS_Y,
                        HELI_RIG_ENC_SIGN_Y);
  /* the plant at rest where the counts are zeroed; period set at task start */
  plant_ready = heli_plant_model_init(&plant, z0, heli_default_pp, 1e-3, 10, &enc) == 0;
  return ret("hil_set_encoder_counts");
}

t_error hil_set_analog_output_ranges(t_card card, const t_uint32 channels[], t_uint32 num_channels,
                                     const t_double minimums[], const t_double maximums[]) {
  (void)card;
  (void)channels;
  logline("hil_set_analog_output_ranges", "%u %g %g %g %g", num_channels, minimums[0], maximums[0],
          num_channels > 1 ? minimums[1] : 0.0, num_channels > 1 ? maximums[1] : 0.0);
  return ret("hil_set_analog_output_ranges");
}

t_error hil_write_analog(t_card card, const t_uint32 channels[], t_uint32 num_channels, const t_double buffer[]) {
  (void)card;
  logline("hil_write_analog", "%u %u %.17g %.17g", channels[0], num_channels > 1 ? channels[1] : 99u, buffer[0],
          num_channels > 1 ? buffer[1] : 0.0);
  if (ret("hil_write_analog")) return HIL_DOUBLE_ERR;
  if (plant_ready && num_channels == 2) heli_plant_model_set_dac(&plant, buffer);
  return 0;
}

t_error hil_read_encoder(t_card card, const t_uint32 channels[], t_uint32 num_channels, t_int32 buffer[]) {
  int32_t c[2] = {0, 0};
  t_uint32 i;
  (void)card;
  (void)channels;
  logline("hil_read_encoder", "%u", num_channels);
  if (plant_ready) heli_plant_model_counts(&plant, c);
  for (i = 0; i < num_channels && i < 2; ++i) buffer[i] = c[i];
  return ret("hil_read_encoder");
}

t_error hil_task_create_encoder_reader(t_card card, t_uint32 samples_in_buffer, const t_uint32 channels[],
                                       t_uint32 num_channels, t_task *task) {
  (void)card;
  logline("hil_task_create_encoder_reader", "%u %u %u %u", samples_in_buffer, num_channels, channels[0],
          num_channels > 1 ? channels[1] : 99u);
  if (ret("hil_task_create_encoder_reader")) return HIL_DOUBLE_ERR;
  memset(&the_task, 0, sizeof the_task);
  *task = &the_task;
  return 0;
}

t_error hil_task_start(t_task task, t_clock clock, t_double frequency, t_uint32 num_samples) {
  logline("hil_task_start", "%d %.17g %u", (int)clock, frequency, num_samples);
  if (ret("hil_task_start")) return HIL_DOUBLE_ERR;
  task->rate = frequency;
  task->started = 1;
  task->n = 0;
  clock_gettime(CLOCK_MONOTONIC, &task->t0);
  if (plant_ready) plant.period = 1.0 / frequency;
  return 0;
}

t_error hil_task_read_encoder(t_task task, t_uint32 num_samples, t_int32 buffer[]) {
  struct timespec due;
  long long ns;
  int32_t c[2] = {0, 0};
  logline("hil_task_read_encoder", "%u", num_samples);
  if (ret("hil_task_read_encoder")) return HIL_DOUBLE_ERR;
  if (!task->started) return HIL_DOUBLE_ERR;
  /* block until sample n is due (paced like the board's hardware clock) */
  ns = (long long)((double)task->n * 1e9 / task->rate);
  due = task->t0;
  due.tv_sec += (time_t)(ns / 1000000000LL);
  due.tv_nsec += (long)(ns % 1000000000LL);
  if (due.tv_nsec >= 1000000000L) {
    due.tv_nsec -= 1000000000L;
    due.tv_sec++;
  }
  while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &due, NULL) != 0) {
  }
  if (plant_ready) {
    heli_plant_model_advance_to(&plant, task->n, 100000L);
    heli_plant_model_counts(&plant, c);
  }
  task->n++;
  buffer[0] = c[0];
  buffer[1] = c[1];
  return (t_error)num_samples;
}

t_error hil_task_stop(t_task task) {
  logline("hil_task_stop", "");
  task->started = 0;
  return ret("hil_task_stop");
}

t_error hil_task_delete(t_task task) {
  (void)task;
  logline("hil_task_delete", "");
  return ret("hil_task_delete");
}

t_error hil_watchdog_set_analog_expiration_state(t_card card, const t_uint channels[], t_uint num_channels,
                                                 const t_double voltages[]) {
  (void)card;
  logline("hil_watchdog_set_analog_expiration_state", "%u %u %u %.17g %.17g", num_channels, channels[0],
          num_channels > 1 ? channels[1] : 99u, voltages[0], num_channels > 1 ? voltages[1] : 0.0);
  return ret("hil_watchdog_set_analog_expiration_state");
}

t_error hil_watchdog_start(t_card card, t_double timeout) {
  (void)card;
  logline("hil_watchdog_start", "%.17g", timeout);
  return ret("hil_watchdog_start");
}

t_error hil_watchdog_reload(t_card card) {
  static long n = 0;
  const char *e = getenv("HIL_DOUBLE_EXPIRE");
  (void)card;
  logline("hil_watchdog_reload", "");
  clock_gettime(CLOCK_MONOTONIC, &last_reload);
  if (ret("hil_watchdog_reload")) return HIL_DOUBLE_ERR;
  ++n;
  if (e && n >= strtol(e, NULL, 10)) return 0; /* expired */
  return 1;
}

t_error hil_watchdog_stop(t_card card) {
  (void)card;
  logline("hil_watchdog_stop", "");
  return ret("hil_watchdog_stop");
}

t_error hil_watchdog_clear(t_card card) {
  (void)card;
  logline("hil_watchdog_clear", "");
  return ret("hil_watchdog_clear");
}

t_int msg_get_error_message(const char *locale, t_error error_code, char *buffer, size_t buffer_size) {
  (void)locale;
  if (buffer && buffer_size) snprintf(buffer, buffer_size, "test double error %d", (int)error_code);
  return 0;
}
