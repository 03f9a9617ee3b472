/*
 * TEST DOUBLE of the Quanser HIL API: our own declarations of the subset the
 * rig backend uses, written from the documented signatures (the real hil.h
 * is proprietary and not shipped). Types follow the documented widths.
 * The implementation (hil_double.c) records every call to a log and plays
 * a simulated rig; see there.
 */
#ifndef HELI_TEST_DOUBLE_HIL_H
#define HELI_TEST_DOUBLE_HIL_H

#include <stddef.h>

typedef char t_boolean;
typedef unsigned int t_uint;
typedef t_uint t_uint32;
typedef signed int t_int;
typedef t_int t_int32;
typedef t_int t_error;
typedef double t_double;
typedef struct tag_card *t_card;
typedef struct tag_task *t_task;

typedef enum tag_clock { SYSTEM_CLOCK_1 = -1, HARDWARE_CLOCK_0 = 0, HARDWARE_CLOCK_1 = 1 } t_clock;

typedef enum tag_encoder_quadrature_mode {
  ENCODER_QUADRATURE_NONE = 0,
  ENCODER_QUADRATURE_1X = 1,
  ENCODER_QUADRATURE_2X = 2,
  ENCODER_QUADRATURE_4X = 4
} t_encoder_quadrature_mode;

t_error hil_open(const char *card_type, const char *card_identifier, t_card *card);
t_error hil_close(t_card card);
t_error hil_set_encoder_quadrature_mode(t_card card, const t_uint32 channels[], t_uint32 num_channels,
                                        const t_encoder_quadrature_mode mode[]);
t_error hil_set_encoder_counts(t_card card, const t_uint32 channels[], t_uint32 num_channels,
                               const t_int32 buffer[]);
t_error hil_set_analog_output_ranges(t_card card, const t_uint32 channels[], t_uint32 num_channels,
                                     const t_double minimums[], const t_double maximums[]);
t_error hil_write_analog(t_card card, const t_uint32 channels[], t_uint32 num_channels, const t_double buffer[]);
t_error hil_read_encoder(t_card card, const t_uint32 channels[], t_uint32 num_channels, t_int32 buffer[]);

t_error hil_task_create_encoder_reader(t_card card, t_uint32 samples_in_buffer, const t_uint32 channels[],
                                       t_uint32 num_channels, t_task *task);
t_error hil_task_start(t_task task, t_clock clock, t_double frequency, t_uint32 num_samples);
t_error hil_task_read_encoder(t_task task, t_uint32 num_samples, t_int32 buffer[]);
t_error hil_task_stop(t_task task);
t_error hil_task_delete(t_task task);

t_error hil_watchdog_set_analog_expiration_state(t_card card, const t_uint channels[], t_uint num_channels,
                                                 const t_double voltages[]);
t_error hil_watchdog_start(t_card card, t_double timeout);
t_error hil_watchdog_reload(t_card card);
t_error hil_watchdog_stop(t_card card);
t_error hil_watchdog_clear(t_card card);

#endif
