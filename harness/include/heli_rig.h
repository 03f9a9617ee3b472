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
 * (row_kind 1), stop the backend, flush the log, write <log>.stats.json,
 * then print the cause and the timing statistics (a failing stderr cannot
 * change the outcome).
 *
 * Start-up, in this order (each phase is named in the stats as "phase"):
 * configuration -> log opened and its header written -> log writer thread ->
 * backend opened (udp: the server answered a HELLO; quanser: card opened,
 * 0 V written, watchdog not yet armed) -> the gain check (heli_rig_gate, in
 * its own thread: a stop signal ends the wait at once) -> mlockall/SCHED_FIFO
 * -> backend started (udp: the run's HELLO; quanser: watchdog and clock) ->
 * the loop. A stop signal at any point leads to the same safe stop.
 */
#ifndef HELI_RIG_H
#define HELI_RIG_H

#include <signal.h> /* sig_atomic_t */
#include <stddef.h>

#include "heli_exit.h"
#include "heli_io.h"

/* Why the loop ended. */
enum {
  HELI_RIG_END_RUN_TIME = 0,  /* normal: rig.run_time_s reached (exit 0) */
  HELI_RIG_END_SIGNAL = 1,    /* a stop signal (heli_rig_install_signals; exit 128 + signal) */
  HELI_RIG_FAULT_NONFINITE = 2, /* a reading or the law's output is NaN/Inf */
  HELI_RIG_FAULT_ANGLE = 3,   /* |theta| or |psi| beyond rig.*_limit_deg */
  HELI_RIG_FAULT_RATE = 4,    /* a rate beyond rig.rate_limit_deg_s */
  HELI_RIG_FAULT_IO = 5,      /* backend read/write error, timeout, lost packets */
  HELI_RIG_FAULT_OVERRUN = 6, /* more than rig.max_overrun_streak missed deadlines in a row */
  HELI_RIG_FAULT_LAW = 7,     /* heli_law_step returned an error */
  HELI_RIG_FAULT_OPEN = 8,    /* the backend could not be opened (no motor was driven) */
  HELI_RIG_FAULT_JUMP = 9,    /* an encoder moved farther in one period than the rig physically can */
  HELI_RIG_FAULT_LOG = 10,    /* the log could not be written (disk full, EFBIG, EPIPE, I/O error) */
  HELI_RIG_REFUSED = 11,      /* a start-up check refused to run (the gain check; exit 2, no period run) */
  HELI_RIG_FAULT_INNOVATION = 12 /* the estimator's innovation beyond estimator.innov_limit_counts for
                                    estimator.innov_periods periods in a row (encoder or model fault) */
};

/* Where heli_rig_run was when it stopped (stats "phase"). */
enum {
  HELI_RIG_PHASE_CONFIG = 0,
  HELI_RIG_PHASE_LOG = 1,           /* opening the log, starting its writer */
  HELI_RIG_PHASE_BACKEND_OPEN = 2,
  HELI_RIG_PHASE_GAIN_CHECK = 3,
  HELI_RIG_PHASE_REALTIME = 4,      /* mlockall, SCHED_FIFO */
  HELI_RIG_PHASE_BACKEND_START = 5,
  HELI_RIG_PHASE_LOOP = 6
};

/* Process exit codes of heli_rig (the numbers and their meanings: heli_exit.h). */
#define HELI_RIG_EXIT_OK HELI_EXIT_OK                   /* run time reached, safe stop done */
#define HELI_RIG_EXIT_FAULT HELI_EXIT_FAILURE           /* a fault ended the run, safe stop done */
#define HELI_RIG_EXIT_USAGE HELI_EXIT_USAGE             /* bad command line or configuration, nothing started */
#define HELI_RIG_EXIT_SIGNAL_BASE HELI_EXIT_SIGNAL_BASE /* + signal number: stopped by a signal */

struct cJSON;

/* SAFETY: the start-up gain check (heli_limit.h), supplied by the caller
 * (rig_main.c). heli_rig_run calls check after the fail-fast start-up checks
 * (log, backend open) and before the loop, in a thread of its own with the
 * stop signals blocked: a stop signal ends the wait at once (the abandoned
 * check ends with the process). check returns 0 to run, 1 to refuse (exit 2),
 * -1 on an error (exit 2), and prints its own messages. stats adds the check's
 * record to <log>.stats.json (completed = 0: the check did not finish). */
typedef struct {
  int (*check)(void *ctx, const heli_scenario *sc, int backend, double period, double run_time);
  void (*stats)(void *ctx, struct cJSON *root, int completed);
  void *ctx;
} heli_rig_gate;

typedef struct {
  const char *config;    /* scenario JSON */
  const char *log_path;  /* CSV log (NULL: none); statistics go to <log_path>.stats.json */
  double run_time;       /* s; < 0: rig.run_time_s */
  int backend;           /* HELI_BACKEND_*; < 0: rig.backend */
  int udp_port;          /* < 0: rig.udp_port */
#ifdef HELI_TEST_HOOKS
  long inject_nan;       /* TEST ONLY (--inject-nan): theta reads NaN at the first period >= it, once; < 0: off */
#endif
  int no_realtime;       /* 1: skip mlockall and SCHED_FIFO whatever the scenario says */
  const char *card_type; /* quanser */
  const char *card_id;
  const heli_rig_gate *gate; /* the start-up gain check; NULL: none */
} heli_rig_options;

typedef struct {
  int cause;                /* HELI_RIG_END_* / HELI_RIG_FAULT_* */
  int signal;               /* the signal number for HELI_RIG_END_SIGNAL */
  int phase;                /* HELI_RIG_PHASE_* at the stop */
  int exit_code;            /* what heli_rig_run returned */
  int gate_completed;       /* 1: the gain check ran to its end */
  char msg[512];            /* human-readable cause */
  long periods;             /* control periods executed */
  long overruns;            /* missed periods (skipped) */
  long overrun_streak_max;
  double period;            /* s */
  double lat_p50, lat_p99, lat_max; /* s: wake-up latency after the deadline */
  double exec_max, exec_mean;       /* s: read..write of one period */
  double read_max;                  /* s: the backend's read (UDP round trip; paced: not counted) */
  double ctrl_max, ctrl_mean;       /* s: heli_law_step alone */
  int estimator;            /* HELI_ESTIMATOR_* (rig.estimator) of the run */
  double est_max, est_mean;         /* s: the estimator alone: heli_rig_sense (counts -> state: the velocity
                                     * filter, or the Kalman correction) + heli_rig_written (the Kalman prediction) */
  long log_rows, log_dropped;
  heli_io_stats io;
  int safe_stop_rc;         /* return of the final 0 V write */
  double last_dac[2];       /* DAC volts of the last write (0 after a safe stop) */
} heli_rig_result;

const char *heli_rig_cause_name(int cause);

const char *heli_rig_phase_name(int phase);

/* ---- signals (rig_signals.c; the policy is in harness/README-rig.md) ----
 * SAFETY: every catchable signal whose default action ends the process
 * (SIGHUP, SIGINT, SIGQUIT, SIGTERM, SIGUSR1, SIGUSR2, SIGALRM, SIGVTALRM,
 * SIGPROF, SIGXCPU, SIGIO (= SIGPOLL), SIGPWR, SIGSTKFLT, SIGRTMIN..SIGRTMAX) sets a
 * flag (the first signal wins) that heli_rig_run turns into its safe stop;
 * SIGPIPE and SIGXFSZ are ignored (EPIPE / EFBIG are handled as log faults);
 * the stop signals are unblocked. Call first thing in main, so that a signal
 * during start-up is not lost; heli_rig_run installs them too. */
void heli_rig_install_signals(void);

/* 0, or the first stop signal received. */
int heli_rig_stop_signal(void);

/* The flag itself (for a backend's interruptible start-up waits). */
const volatile sig_atomic_t *heli_rig_stop_flag(void);

/* 1 if sig is one of the caught stop signals. */
int heli_rig_is_stop_signal(int sig);

/* Keep fds 0, 1, 2 open (on /dev/null when closed), so that a log file is
 * never opened as "stderr". */
void heli_rig_guard_std_fds(void);

/* "SIGINT", "SIGRTMIN+3", "signal 99" (into buf). */
const char *heli_rig_signal_name(int sig, char *buf, size_t len);

/* Run the loop. Returns the process exit code (HELI_RIG_EXIT_*); res gets
 * the details. Prints the cause and the statistics on stderr. */
int heli_rig_run(const heli_rig_options *opt, heli_rig_result *res);

#endif /* HELI_RIG_H */
