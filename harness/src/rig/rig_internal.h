/*
 * Private to heli_rig (rig.c, rig_log.c, rig_stats.c, rig_signals.c): the log
 * ring and its writer, the statistics file, thread creation with the stop
 * signals blocked. Needs _POSIX_C_SOURCE (sigset_t, pthread_t).
 */
#ifndef HELI_RIG_INTERNAL_H
#define HELI_RIG_INTERNAL_H

#include <pthread.h>
#include <signal.h>
#include <stddef.h>

#include "heli_layout.h"
#include "heli_rig.h"

/* ---- signals (rig_signals.c) ---- */

/* The caught stop signals. */
void heli_rig_stop_signal_set(sigset_t *set);

/* pthread_create with the stop signals blocked in the new thread (so they
 * reach, and interrupt the sleeps of, the loop's thread). */
int heli_rig_thread_create(pthread_t *t, void *(*fn)(void *), void *arg);

/* ---- the log (rig_log.c) ---- */

/* extra columns after HELI_CSV_HEADER */
#define RIG_EXTRA_HEADER ",row_kind,count_p,count_y,dac_p,dac_y,wake_latency_s,exec_s,overruns,read_s,ctrl_s"
#define RIG_NEXTRA 10
#define RIG_NCOL (HELI_NCSV + RIG_NEXTRA)

enum { RIG_ROW_CONTROL = 0, RIG_ROW_SAFE_STOP = 1 };

/* Reset the ring and the counters (before a run). */
void rig_log_reset(void);

/* Open (create or truncate) the log and write its header line. Never blocks:
 * a FIFO without a reader fails at once (ENXIO). Returns 0, or -1 with the
 * message in err (nothing is left open; a file it created is removed). */
int rig_log_open(const char *path, char *err, size_t errlen);

/* Start the writer thread (drains the ring every 50 ms); 0 or -1. */
int rig_log_start_writer(void);

/* Loop thread: copy a row into the ring; never blocks (a full ring drops the
 * row and counts it). Returns 0, or -1 when dropped. */
int rig_log_push(const double row[RIG_NCOL]);
/* SAFETY: this many rows dropped in a row (the writer stuck for the ring's 8 s and then 1 s more at
 * 1 kHz) make a log fault (ENOBUFS), and the loop stops safely; the end of a run waits at most
 * RIG_LOG_JOIN_MS for the writer, then records the log as incomplete (ETIMEDOUT). */
#define RIG_LOG_MAX_DROP_STREAK 1000
#define RIG_LOG_JOIN_MS 2000

/* After the loop: push the safe-stop row, waiting up to about 1 s for room. */
void rig_log_push_final(const double row[RIG_NCOL]);

/* SAFETY: 0, or the errno of the first failed log write (the loop stops). */
int rig_log_errno(void);

/* Stop the writer, write what is left, close the file. */
void rig_log_finish(void);

/* Remove the log file if rig_log_open created it (a refused start-up). */
void rig_log_discard(const char *path);

long rig_log_rows(void);    /* whole rows in the file */
long rig_log_dropped(void); /* rows the full ring dropped */
int rig_log_is_open(void);

/* ---- the statistics (rig_stats.c) ---- */

/* Write <log_path>.stats.json (through cJSON; non-finite numbers as null).
 * Returns 0, or -1 (message on stderr). */
int rig_stats_write(const heli_rig_options *opt, const heli_rig_result *r, int log_errno);

/* The timing and I/O lines on stderr. */
void rig_stats_print(const heli_rig_result *r);

#endif /* HELI_RIG_INTERNAL_H */
