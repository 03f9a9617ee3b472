/*
 * The real-time rig loop (cyclictest style): everything allocated and locked
 * before the loop, absolute deadlines on CLOCK_MONOTONIC, missed periods
 * counted and skipped, a preallocated log ring drained by a low-priority
 * writer thread, ONE exit path that makes the motors safe.
 *
 * Each period k (t = k T):
 *   [sleep to t0 + k T unless the backend is paced]
 *   read encoders -> radians -> velocity filter -> z
 *   checks (SAFETY): finite, |theta| <= theta_limit, |psi| <= psi_limit,
 *                    |rates| <= rate_limit
 *   heli_law_step(t, z) -> law.v (clipped) -> clip again (SAFETY) -> write
 *   heli_law_integrate(T * periods until the next sample)
 *   log row -> ring
 * Exit (any cause): write 0 V (the last write), log that write as a row
 * (row_kind 1), stop the backend, flush the log, print the cause and the
 * timing statistics.
 */
#ifndef HELI_RIG_H
#define HELI_RIG_H

#include "heli_io.h"

/* Why the loop ended. */
enum {
  HELI_RIG_END_RUN_TIME = 0,  /* normal: rig.run_time_s reached (exit 0) */
  HELI_RIG_END_SIGNAL = 1,    /* SIGINT / SIGTERM / SIGHUP (exit 128 + signal) */
  HELI_RIG_FAULT_NONFINITE = 2, /* a reading or the law's output is NaN/Inf */
  HELI_RIG_FAULT_ANGLE = 3,   /* |theta| or |psi| beyond rig.*_limit_deg */
  HELI_RIG_FAULT_RATE = 4,    /* a rate beyond rig.rate_limit_deg_s */
  HELI_RIG_FAULT_IO = 5,      /* backend read/write error, timeout, lost packets */
  HELI_RIG_FAULT_OVERRUN = 6, /* more than rig.max_overrun_streak missed deadlines in a row */
  HELI_RIG_FAULT_LAW = 7,     /* heli_law_step returned an error */
  HELI_RIG_FAULT_OPEN = 8,    /* the backend could not be opened (no motor was driven) */
  HELI_RIG_FAULT_JUMP = 9,    /* an encoder moved farther in one period than the rig physically can */
  HELI_RIG_FAULT_LOG = 10     /* the log file could not be written (disk full, I/O error) */
};

/* Process exit codes of heli_rig. */
#define HELI_RIG_EXIT_OK 0       /* run time reached, safe stop done */
#define HELI_RIG_EXIT_FAULT 1    /* a fault ended the run, safe stop done */
#define HELI_RIG_EXIT_USAGE 2    /* bad command line or configuration, nothing started */
#define HELI_RIG_EXIT_SIGNAL_BASE 128 /* + signal number: stopped by a signal, safe stop done */

typedef struct {
  const char *config;    /* scenario JSON */
  const char *log_path;  /* CSV log (NULL: none); statistics go to <log_path>.stats.json */
  double run_time;       /* s; < 0: rig.run_time_s */
  int backend;           /* HELI_BACKEND_*; < 0: rig.backend */
  int udp_port;          /* < 0: rig.udp_port */
  long inject_nan;       /* TEST HOOK: period at which theta reads NaN; < 0: off */
  int no_realtime;       /* 1: skip mlockall and SCHED_FIFO whatever the scenario says */
  const char *card_type; /* quanser */
  const char *card_id;
} heli_rig_options;

typedef struct {
  int cause;                /* HELI_RIG_END_* / HELI_RIG_FAULT_* */
  int signal;               /* the signal number for HELI_RIG_END_SIGNAL */
  char msg[512];            /* human-readable cause */
  long periods;             /* control periods executed */
  long overruns;            /* missed periods (skipped) */
  long overrun_streak_max;
  double period;            /* s */
  double lat_p50, lat_p99, lat_max; /* s: wake-up latency after the deadline */
  double exec_max, exec_mean;       /* s: read..write of one period */
  double read_max;                  /* s: the backend's read (UDP round trip; paced: not counted) */
  double ctrl_max, ctrl_mean;       /* s: heli_law_step alone */
  long log_rows, log_dropped;
  heli_io_stats io;
  int safe_stop_rc;         /* return of the final 0 V write */
  double last_dac[2];       /* DAC volts of the last write (0 after a safe stop) */
} heli_rig_result;

const char *heli_rig_cause_name(int cause);

/* SAFETY: SIGINT/SIGTERM/SIGHUP set a flag that the loop turns into a safe stop.
 * Call first thing in main (before the start-up checks) so that a signal that
 * arrives during start-up is not lost: the loop then stops at its first period,
 * writing 0 V. heli_rig_run installs them too. */
void heli_rig_install_signals(void);

/* Run the loop. Returns the process exit code (HELI_RIG_EXIT_*); res gets
 * the details. Prints the cause and the statistics on stderr. */
int heli_rig_run(const heli_rig_options *opt, heli_rig_result *res);

#endif /* HELI_RIG_H */
