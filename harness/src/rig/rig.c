/* The real-time rig loop: see heli_rig.h. */
#define _POSIX_C_SOURCE 200809L
#include "heli_rig.h"
#include "heli_rig_step.h"

#include <errno.h>
#include <math.h>
#include <pthread.h>
#include <sched.h>
#include <signal.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <time.h>

#include "heli_law.h"
#include "heli_layout.h"
#include "heli_params.h"
#include "heli_scenario.h"
#include "heli_sensing.h"
#include "rig_internal.h"

/* ----------------------------------------------------------- timing stats */

#define LAT_BINS 20000 /* 1 us bins up to 20 ms; the last bin collects the rest */
static long lat_hist[LAT_BINS]; /* static: no allocation */

static void hist_add(double s) {
  long b = (long)(s * 1e6);
  if (b < 0) b = 0;
  if (b >= LAT_BINS) b = LAT_BINS - 1;
  lat_hist[b]++;
}

static double hist_quantile(long n, double q) {
  long want = (long)ceil(q * (double)n), acc = 0;
  int b;
  if (n <= 0) return 0.0;
  if (want < 1) want = 1;
  for (b = 0; b < LAT_BINS; ++b) {
    acc += lat_hist[b];
    if (acc >= want) return (double)(b + 1) * 1e-6; /* upper edge of the bin */
  }
  return (double)LAT_BINS * 1e-6;
}

static double ts_s(const struct timespec *t) { return (double)t->tv_sec + 1e-9 * (double)t->tv_nsec; }

static struct timespec ts_add(struct timespec t, long long ns) {
  t.tv_sec += (time_t)(ns / 1000000000LL);
  t.tv_nsec += (long)(ns % 1000000000LL);
  while (t.tv_nsec >= 1000000000L) {
    t.tv_nsec -= 1000000000L;
    t.tv_sec++;
  }
  return t;
}

const char *heli_rig_phase_name(int phase) {
  switch (phase) {
    case HELI_RIG_PHASE_CONFIG: return "config";
    case HELI_RIG_PHASE_LOG: return "log_open";
    case HELI_RIG_PHASE_BACKEND_OPEN: return "backend_open";
    case HELI_RIG_PHASE_GAIN_CHECK: return "gain_check";
    case HELI_RIG_PHASE_REALTIME: return "realtime_setup";
    case HELI_RIG_PHASE_BACKEND_START: return "backend_start";
    case HELI_RIG_PHASE_LOOP: return "loop";
    default: return "unknown";
  }
}

/* ------------------------------------------------------------- run state */

#define RIG_GO (-1) /* a start-up step passed: go on */

typedef struct {
  const heli_rig_options *opt;
  heli_rig_result *res;
  const heli_io_ops *ops;
  heli_io_config cfg;
  int backend;
  double T, run_time;
  long long T_ns;
  long k, streak, n_lat;
#ifdef HELI_TEST_HOOKS
  long stall_k, stall_ms; /* TEST ONLY: HELI_RIG_INJECT_STALL; stall_k < 0: off */
  long nan_k;             /* TEST ONLY: --inject-nan, the period still to hit; < 0: off or done */
#endif
  double z[HELI_NZ], exec_sum, ctrl_sum, est_sum;
  struct timespec t0;
} rig_state;

static heli_scenario sc;  /* static: large structs off the stack, no allocation */
static heli_law law;
static heli_io io;
static heli_rig_sensor sens; /* encoders, velocity filters, limits, jump state (heli_rig_step.h) */
static rig_state R;
static double rig_held[HELI_NV]; /* rig.delay_samples = 1: the law's volts of the period before (0 V first) */

/* A log row: the CSV columns (generated heli_csv_fill) then the rig's extra columns; NaN where unknown. */
static void fill_row(double *row, double t, const double z[HELI_NZ], const heli_law *l, int with_law) {
  double x[HELI_NX];
  int i;
  for (i = 0; i < RIG_NCOL; ++i) row[i] = NAN;
  if (!with_law) {
    heli_csv_fill_state(row, t, z);
    return;
  }
  memcpy(x, z, HELI_NZ * sizeof(double));
  memcpy(x + HELI_NZ, l->in.est, sizeof l->in.est);
  heli_csv_fill(row, t, x, &l->ref, &l->out);
}

static void realtime_setup(int lock_memory, int realtime) {
  if (lock_memory) {
    if (mlockall(MCL_CURRENT | MCL_FUTURE) != 0)
      fprintf(stderr, "heli_rig: mlockall not permitted (%s): continuing with unlocked memory\n", strerror(errno));
    else
      fprintf(stderr, "heli_rig: memory locked (mlockall)\n");
  }
  if (realtime) {
    struct sched_param sp;
    int rc;
    memset(&sp, 0, sizeof sp);
    sp.sched_priority = 80;
    rc = pthread_setschedparam(pthread_self(), SCHED_FIFO, &sp);
    if (rc != 0)
      fprintf(stderr, "heli_rig: SCHED_FIFO not permitted (%s): continuing with normal scheduling\n", strerror(rc));
    else
      fprintf(stderr, "heli_rig: SCHED_FIFO priority %d\n", sp.sched_priority);
  }
}

#ifdef HELI_TEST_HOOKS
/* ---- TEST ONLY: the test hooks, compiled only with the compile definition HELI_TEST_HOOKS (CMake
 * -DHELI_TEST_HOOKS=ON, tools/harness.py's "rig-test" build). The rig build does not have them: there
 * the environment variable is not read and --inject-nan is not an option. ---- */

/* TEST HOOK (issue 5): HELI_RIG_INJECT_STALL="K:MS" makes every period from
 * K on sleep MS milliseconds after its write, so the loop misses its
 * deadlines in a row (the overrun-streak safe stop). Read once, before the
 * loop; -1 when unset. */
static int parse_stall_hook(long *k, long *ms) {
  const char *s = getenv("HELI_RIG_INJECT_STALL");
  char *end;
  *k = -1;
  *ms = 0;
  if (!s || !*s) return 0;
  *k = strtol(s, &end, 10);
  if (*end != ':' || *k < 0) return -1;
  *ms = strtol(end + 1, &end, 10);
  if (*end || *ms <= 0 || *ms > 10000) return -1;
  fprintf(stderr, "heli_rig: TEST HOOK HELI_RIG_INJECT_STALL: every period from %ld on sleeps %ld ms\n", *k, *ms);
  return 0;
}

/* TEST HOOK (--inject-nan K): the pitch reading of the first period at or after K becomes NaN, once.
 * "At or after": an overrun skips periods (rig_next_period), so the loop may never run period K itself. */
static void nan_hook(rig_state *s) {
  if (s->nan_k >= 0 && s->k >= s->nan_k) {
    fprintf(stderr, "heli_rig: TEST HOOK --inject-nan %ld: theta of period %ld is NaN\n", s->opt->inject_nan, s->k);
    s->z[HELI_Z_THETA] = NAN;
    s->nan_k = -1;
  }
}

/* TEST HOOK (HELI_RIG_INJECT_STALL): miss deadlines on purpose */
static void stall_hook(const rig_state *s) {
  if (s->stall_k >= 0 && s->k >= s->stall_k) {
    struct timespec d;
    d.tv_sec = (time_t)(s->stall_ms / 1000);
    d.tv_nsec = (s->stall_ms % 1000) * 1000000L;
    nanosleep(&d, NULL);
  }
}
#endif /* HELI_TEST_HOOKS */

/* ---------------------------------------------------------- configuration */

/* Copy a message, cut to fit (res->msg is 512 bytes; paths may be longer). */
static void set_msg(char *dst, size_t n, const char *src) {
  size_t len = strlen(src);
  if (len >= n) len = n - 1;
  memcpy(dst, src, len);
  dst[len] = '\0';
}

static void fill_io_config(rig_state *s) {
  memset(&s->cfg, 0, sizeof s->cfg);
  s->cfg.sc = &sc;
  s->cfg.period = s->T;
  s->cfg.udp_host = "127.0.0.1";
  s->cfg.udp_port = s->opt->udp_port >= 0 ? s->opt->udp_port : sc.rig.udp_port;
  s->cfg.udp_timeout_s = sc.rig.udp_timeout_s;
  s->cfg.udp_max_lost = sc.rig.udp_max_lost;
  s->cfg.sim_substeps = HELI_IO_SIM_SUBSTEPS;
  s->cfg.card_type = s->opt->card_type;
  s->cfg.card_id = s->opt->card_id;
  s->cfg.stop = heli_rig_stop_flag();
}

/* Nothing is opened yet: errors exit 2. Returns 0 or HELI_RIG_EXIT_USAGE. */
static int rig_configure(rig_state *s) {
  char err[512];
  const heli_rig_options *opt = s->opt;
  if (heli_scenario_load(opt->config, &sc, err, sizeof err) != 0) {
    fprintf(stderr, "heli_rig: %s\n", err);
    set_msg(s->res->msg, sizeof s->res->msg, err);
    return HELI_RIG_EXIT_USAGE;
  }
  if (heli_law_init(&law, &sc, err, sizeof err) != HELI_LAW_OK) {
    fprintf(stderr, "heli_rig: %s: control law: %s\n", opt->config, err);
    return HELI_RIG_EXIT_USAGE;
  }
  s->T = 1.0 / sc.rig.sample_rate_hz;
  s->T_ns = (long long)llround(s->T * 1e9);
  if (s->T_ns < 1000) {
    fprintf(stderr, "heli_rig: rig.sample_rate_hz too high\n");
    return HELI_RIG_EXIT_USAGE;
  }
  if (heli_rig_sensor_init(&sens, &sc, s->T, err, sizeof err) != 0) {
    fprintf(stderr, "heli_rig: %s: %s\n", opt->config, err);
    return HELI_RIG_EXIT_USAGE;
  }
  s->run_time = opt->run_time >= 0.0 ? opt->run_time : sc.rig.run_time_s;
#ifdef HELI_TEST_HOOKS /* TEST ONLY */
  if (parse_stall_hook(&s->stall_k, &s->stall_ms) != 0) {
    fprintf(stderr, "heli_rig: HELI_RIG_INJECT_STALL: expected K:MS (period >= 0, 1..10000 ms)\n");
    return HELI_RIG_EXIT_USAGE;
  }
  s->nan_k = opt->inject_nan;
#endif
  s->backend = opt->backend >= 0 ? opt->backend : sc.rig.backend;
  s->ops = heli_io_backend(s->backend);
  if (!s->ops) {
    fprintf(stderr,
            "heli_rig: the quanser backend is not compiled in (configure with -DQUANSER_SDK_DIR=<dir with hil.h>)\n");
    return HELI_RIG_EXIT_USAGE;
  }
  s->res->period = s->T;
  s->res->estimator = sc.rig.estimator;
  fill_io_config(s);
  return 0;
}

/* ---------------------------------------------------------------- start-up */

/* SAFETY: fail fast, before the (long) gain check: the log must be writable. */
static int rig_open_log(rig_state *s) {
  char err[1400];
  s->res->phase = HELI_RIG_PHASE_LOG;
  if (!s->opt->log_path) return 0;
  if (rig_log_open(s->opt->log_path, err, sizeof err) != 0) {
    fprintf(stderr, "heli_rig: %s\n", err);
    set_msg(s->res->msg, sizeof s->res->msg, err);
    return HELI_RIG_EXIT_USAGE;
  }
  return 0;
}

/* SAFETY: fail fast, before the gain check: the backend must be there. */
static int rig_open_backend(rig_state *s) {
  int rc;
  s->res->phase = HELI_RIG_PHASE_BACKEND_OPEN;
  if (heli_rig_stop_signal()) return HELI_RIG_END_SIGNAL; /* a signal during start-up: open nothing */
  fprintf(stderr, "heli_rig: opening backend %s\n", s->ops->name);
  rc = heli_io_open(&io, s->ops, &s->cfg);
  if (rc != HELI_IO_OK && heli_rig_stop_signal()) return HELI_RIG_END_SIGNAL; /* interrupted while opening */
  if (rc != HELI_IO_OK) {
    snprintf(s->res->msg, sizeof s->res->msg, "backend %s: %s", s->ops->name, io.msg);
    return HELI_RIG_FAULT_OPEN;
  }
  fprintf(stderr, "heli_rig: backend %s opened (nothing driven yet)\n", s->ops->name);
  return RIG_GO;
}

typedef struct {
  const heli_rig_gate *gate;
  int backend;
  double T, run_time;
  int rc;
  atomic_int done;
} gate_job;

static gate_job job; /* static: an abandoned check may still be reading it when heli_rig_run returns */

static void *gate_main(void *arg) {
  gate_job *j = (gate_job *)arg;
  j->rc = j->gate->check(j->gate->ctx, &sc, j->backend, j->T, j->run_time);
  atomic_store(&j->done, 1);
  return NULL;
}

/* SAFETY: the gain check, in its own thread: a stop signal ends the wait at
 * once (the check is abandoned; it only computes, and ends with the process). */
static int rig_gain_check(rig_state *s) {
  const heli_rig_gate *g = s->opt->gate;
  pthread_t t;
  s->res->phase = HELI_RIG_PHASE_GAIN_CHECK;
  if (heli_rig_stop_signal()) return HELI_RIG_END_SIGNAL;
  if (!g || !g->check) return RIG_GO;
  job.gate = g;
  job.backend = s->backend;
  job.T = s->T;
  job.run_time = s->run_time;
  atomic_store(&job.done, 0);
  if (heli_rig_thread_create(&t, gate_main, &job) != 0) {
    gate_main(&job); /* no thread: check here (a stop signal then waits for its end) */
  } else {
    while (!atomic_load(&job.done) && !heli_rig_stop_signal()) {
      struct timespec d = {0, 2000000L}; /* 2 ms; a signal cuts it short */
      nanosleep(&d, NULL);
    }
    if (!atomic_load(&job.done)) {
      pthread_detach(t);
      return HELI_RIG_END_SIGNAL;
    }
    pthread_join(t, NULL);
  }
  s->res->gate_completed = 1;
  if (heli_rig_stop_signal()) return HELI_RIG_END_SIGNAL;
  if (job.rc != 0) {
    snprintf(s->res->msg, sizeof s->res->msg, "%s", job.rc > 0 ? "the start-up gain check refused the configuration"
                                                               : "the start-up gain check failed");
    return HELI_RIG_REFUSED;
  }
  return RIG_GO;
}

static int rig_arm(rig_state *s) {
  int rc;
  s->res->phase = HELI_RIG_PHASE_REALTIME;
  if (!s->opt->no_realtime) realtime_setup(sc.rig.lock_memory, sc.rig.realtime);
  s->res->phase = HELI_RIG_PHASE_BACKEND_START;
  if (heli_rig_stop_signal()) return HELI_RIG_END_SIGNAL;
  rc = heli_io_start(&io, &s->cfg);
  if (rc != HELI_IO_OK && heli_rig_stop_signal()) return HELI_RIG_END_SIGNAL;
  if (rc != HELI_IO_OK) {
    snprintf(s->res->msg, sizeof s->res->msg, "backend %s: start: %s", s->ops->name, io.msg);
    return HELI_RIG_FAULT_OPEN;
  }
  fprintf(stderr, "heli_rig: backend %s, %.6g Hz, run time %.6g s\n", s->ops->name, 1.0 / s->T, s->run_time);
  if (sc.rig.delay_samples)
    fprintf(stderr, "heli_rig: rig.delay_samples = %d: the volts computed at period k are written at period k+1\n",
            sc.rig.delay_samples);
  return RIG_GO;
}

/* Everything before the loop. Returns RIG_GO, a cause, or -HELI_RIG_EXIT_USAGE. */
static int rig_startup(rig_state *s) {
  int cause;
  if (rig_open_log(s) != 0) return -HELI_RIG_EXIT_USAGE;
  if (rig_log_start_writer() != 0 && rig_log_is_open()) { /* SAFETY: the rig is never run without its log */
    fprintf(stderr, "heli_rig: cannot start the log writer thread (nothing was started)\n");
    rig_log_finish();
    rig_log_discard(s->opt->log_path);
    return -HELI_RIG_EXIT_USAGE;
  }
  if ((cause = rig_open_backend(s)) != RIG_GO) return cause;
  if ((cause = rig_gain_check(s)) != RIG_GO) return cause;
  return rig_arm(s);
}

/* ------------------------------------------------------------------- loop */

/* SAFETY: run time, signals, log health at the top of every period; then the sleep.
 * RIG_GO, or the cause (HELI_RIG_END_RUN_TIME is 0). */
static int rig_period_gate(rig_state *s, double t, struct timespec *deadline) {
  if (t >= s->run_time - 0.5 * s->T) {
    snprintf(s->res->msg, sizeof s->res->msg, "run time %.6g s reached", s->run_time);
    return HELI_RIG_END_RUN_TIME;
  }
  if (heli_rig_stop_signal()) return HELI_RIG_END_SIGNAL;
  if (rig_log_errno()) { /* SAFETY: the writer thread could not write the log */
    snprintf(s->res->msg, sizeof s->res->msg, "log %s: write failed at t = %.6g s: %s (rig stopped safely)",
             s->opt->log_path ? s->opt->log_path : "?", t, strerror(rig_log_errno()));
    return HELI_RIG_FAULT_LOG;
  }
  *deadline = ts_add(s->t0, s->T_ns * s->k);
  if (!s->ops->paced) {
    int e;
    do {
      e = clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, deadline, NULL);
    } while (e == EINTR && !heli_rig_stop_signal());
    if (heli_rig_stop_signal()) return HELI_RIG_END_SIGNAL;
  }
  return RIG_GO;
}

/* Read and the shared period step (heli_rig_step.h, also used by heli_sim --mode rig). */
static int rig_control(rig_state *s, double t, int32_t counts[2], double *t_ctrl, double *t_est) {
  struct timespec c0, c1, e0, e1;
  int cause = heli_rig_check_jump(&sens, t, s->k, counts, s->res->msg, sizeof s->res->msg); /* SAFETY */
  if (cause != 0) {
    s->z[HELI_Z_THETA] = heli_counts_to_rad(&sens.enc, HELI_AXIS_PITCH, counts[0]);
    s->z[HELI_Z_PSI] = heli_counts_to_rad(&sens.enc, HELI_AXIS_YAW, counts[1]);
    return cause;
  }
  clock_gettime(CLOCK_MONOTONIC, &e0);
  heli_rig_sense(&sens, s->k, counts, s->z);
  clock_gettime(CLOCK_MONOTONIC, &e1);
  *t_est = ts_s(&e1) - ts_s(&e0);
#ifdef HELI_TEST_HOOKS
  nan_hook(s); /* TEST ONLY (--inject-nan) */
#endif
  cause = heli_rig_check(&sens, t, s->k, s->z, s->res->msg, sizeof s->res->msg); /* SAFETY: finite, limits */
  if (cause != 0) return cause;
  clock_gettime(CLOCK_MONOTONIC, &c0);
  cause = heli_rig_control(&law, t, s->z, s->res->msg, sizeof s->res->msg); /* SAFETY: nothing written on an error */
  clock_gettime(CLOCK_MONOTONIC, &c1);
  *t_ctrl = ts_s(&c1) - ts_s(&c0);
  if (cause != 0) return cause;
  /* SAFETY: clip, cable gain, DAC clip; rig.delay_samples = 1: the volts the law computed in the period before
   * (0 V first), written only after this period's checks passed (as heli_sim --mode rig --delay 1) */
  cause = heli_rig_write(&io, t, sc.rig.delay_samples ? rig_held : law.out.v, s->res->msg, sizeof s->res->msg);
  if (cause != 0) return cause;
  memcpy(rig_held, law.out.v, sizeof rig_held);
  clock_gettime(CLOCK_MONOTONIC, &e0);
  cause = heli_rig_written(&sens, &io, t, s->res->msg, sizeof s->res->msg); /* the estimator's prediction */
  clock_gettime(CLOCK_MONOTONIC, &e1);
  *t_est += ts_s(&e1) - ts_s(&e0);
  return cause;
}

/* The next period after this one (missed deadlines skipped, cyclictest style), and the overrun streak. */
static long rig_next_period(rig_state *s, const struct timespec *end, const struct timespec *deadline) {
  heli_rig_result *res = s->res;
  long k_next = s->k + 1;
  if (!s->ops->paced) {
    long kk = (long)floor((ts_s(end) - ts_s(&s->t0)) / s->T) + 1;
    if (kk > k_next) k_next = kk;
  }
  if (k_next > s->k + 1 || ts_s(end) > ts_s(deadline) + s->T) {
    long missed = k_next > s->k + 1 ? k_next - (s->k + 1) : 1;
    res->overruns += missed;
    /* SAFETY: every missed deadline counts, so one long stall (e.g. the process stopped for a
     * while) is as much a fault as many short ones: the law cannot run open-loop that long */
    s->streak += missed;
    if (s->streak > res->overrun_streak_max) res->overrun_streak_max = s->streak;
  } else {
    s->streak = 0;
  }
  return k_next;
}

static void rig_record(rig_state *s, double t, const int32_t counts[2], const double tm[5]) {
  /* tm: wake-up latency, exec, read, ctrl, estimator (s) */
  double row[RIG_NCOL];
  heli_rig_result *res = s->res;
  fill_row(row, t, s->z, &law, 1); /* before integrating: the row holds the estimates the law used */
  row[HELI_NCSV + 0] = RIG_ROW_CONTROL;
  row[HELI_NCSV + 1] = counts[0];
  row[HELI_NCSV + 2] = counts[1];
  row[HELI_NCSV + 3] = io.last_dac[0];
  row[HELI_NCSV + 4] = io.last_dac[1];
  row[HELI_NCSV + 5] = tm[0];
  row[HELI_NCSV + 6] = tm[1];
  row[HELI_NCSV + 7] = (double)res->overruns;
  row[HELI_NCSV + 8] = tm[2];
  row[HELI_NCSV + 9] = tm[3];
  rig_log_push(row);
  if (tm[2] > res->read_max) res->read_max = tm[2];
  if (tm[3] > res->ctrl_max) res->ctrl_max = tm[3];
  s->ctrl_sum += tm[3];
  if (tm[4] > res->est_max) res->est_max = tm[4];
  s->est_sum += tm[4];
  hist_add(tm[0]);
  s->n_lat++;
  if (tm[0] > res->lat_max) res->lat_max = tm[0];
  if (tm[1] > res->exec_max) res->exec_max = tm[1];
  s->exec_sum += tm[1];
  res->periods++;
}

/* One period: RIG_GO to go on, or the cause. */
static int rig_period(rig_state *s) {
  int32_t counts[2];
  double t = (double)s->k * s->T, tm[5] = {0.0, 0.0, 0.0, 0.0, 0.0};
  struct timespec deadline, wake, after_read, end;
  long k_next;
  int cause = rig_period_gate(s, t, &deadline), rc;
  if (cause != RIG_GO) return cause;
  clock_gettime(CLOCK_MONOTONIC, &wake);
  rc = heli_io_read(&io, s->k, counts); /* paced backends block here until sample k */
  clock_gettime(CLOCK_MONOTONIC, &after_read);
  if (s->ops->paced) {
    if (s->k == 0) s->t0 = deadline = after_read; /* the board's clock defines the deadlines */
    wake = after_read;                           /* woken by the sample */
  }
  tm[0] = ts_s(&wake) - ts_s(&deadline);
  tm[2] = ts_s(&after_read) - ts_s(&wake);
  if (rc != HELI_IO_OK) { /* SAFETY: I/O error, timeout, lost packets, protocol error */
    snprintf(s->res->msg, sizeof s->res->msg, "read at t = %.6g s: %s", t, io.msg);
    return HELI_RIG_FAULT_IO;
  }
  cause = rig_control(s, t, counts, &tm[3], &tm[4]);
  if (cause != 0) return cause;
#ifdef HELI_TEST_HOOKS
  stall_hook(s); /* TEST ONLY (HELI_RIG_INJECT_STALL) */
#endif
  clock_gettime(CLOCK_MONOTONIC, &end);
  tm[1] = ts_s(&end) - ts_s(&wake);
  k_next = rig_next_period(s, &end, &deadline);
  rig_record(s, t, counts, tm);
  heli_law_integrate(&law, s->T * (double)(k_next - s->k));
  if (s->streak > sc.rig.max_overrun_streak) { /* SAFETY: the loop cannot keep its period */
    snprintf(s->res->msg, sizeof s->res->msg, "%ld missed deadlines in a row (rig.max_overrun_streak = %d)",
             s->streak, sc.rig.max_overrun_streak);
    return HELI_RIG_FAULT_OVERRUN;
  }
  s->k = k_next;
  return RIG_GO;
}

static int rig_loop(rig_state *s) {
  int cause = RIG_GO;
  s->res->phase = HELI_RIG_PHASE_LOOP;
  memset(rig_held, 0, sizeof rig_held); /* rig.delay_samples = 1: 0 V is written first */
  clock_gettime(CLOCK_MONOTONIC, &s->t0);
  for (s->k = 0; cause == RIG_GO;) cause = rig_period(s);
  return cause;
}

/* ---------------------------------------------------------- the exit path */

/* SAFETY: 0 V is the last write; logged as the last row; then the backend is closed. */
static void rig_zero_and_close(rig_state *s) {
  double row[RIG_NCOL];
  heli_rig_result *res = s->res;
  res->safe_stop_rc = heli_io_safe_stop(&io);
  res->last_dac[0] = io.last_dac[0];
  res->last_dac[1] = io.last_dac[1];
  fill_row(row, (double)s->k * s->T, s->z, &law, 0);
  /* V_p, V_y: what was written -- 0 V, or NaN when the 0 V write failed (dac_* then keep the last values) */
  row[HELI_CSV_COL_V_P] = res->safe_stop_rc == HELI_IO_OK ? 0.0 : NAN;
  row[HELI_CSV_COL_V_Y] = res->safe_stop_rc == HELI_IO_OK ? 0.0 : NAN;
  row[HELI_NCSV + 0] = RIG_ROW_SAFE_STOP;
  row[HELI_NCSV + 3] = io.last_dac[0];
  row[HELI_NCSV + 4] = io.last_dac[1];
  row[HELI_NCSV + 7] = (double)res->overruns;
  rig_log_push_final(row);
  heli_io_close(&io);
  res->io = io.stats;
}

/* The cause after the stop: the signal named, a failed 0 V write or an incomplete log take over. */
static int rig_final_cause(rig_state *s, int cause) {
  heli_rig_result *res = s->res;
  const char *log_path = s->opt->log_path ? s->opt->log_path : "?";
  if (cause == HELI_RIG_END_SIGNAL) {
    char name[32];
    res->signal = heli_rig_stop_signal();
    snprintf(res->msg, sizeof res->msg, "stopped by signal %d (%s)%s%s", res->signal,
             heli_rig_signal_name(res->signal, name, sizeof name),
             res->phase == HELI_RIG_PHASE_LOOP ? "" : " during start-up: ",
             res->phase == HELI_RIG_PHASE_LOOP ? "" : heli_rig_phase_name(res->phase));
  }
  if (res->safe_stop_rc != HELI_IO_OK) { /* SAFETY: the stop itself failed: that is the cause now */
    size_t used = strlen(res->msg);
    if (used < sizeof res->msg)
      snprintf(res->msg + used, sizeof res->msg - used, "; then the 0 V write failed: %s", io.msg);
    cause = HELI_RIG_FAULT_IO;
  }
  if (rig_log_errno() && cause == HELI_RIG_END_RUN_TIME) { /* the run itself ended well, its record did not */
    cause = HELI_RIG_FAULT_LOG;
    snprintf(res->msg, sizeof res->msg, "run time reached, but the log %s is incomplete: %s", log_path,
             strerror(rig_log_errno()));
  }
  return cause;
}

static int rig_exit_code(const heli_rig_result *res) {
  if (res->safe_stop_rc != HELI_IO_OK) return HELI_RIG_EXIT_FAULT; /* SAFETY: never report success then */
  if (res->cause == HELI_RIG_REFUSED) return HELI_RIG_EXIT_USAGE;
  if (res->cause == HELI_RIG_END_RUN_TIME) return HELI_RIG_EXIT_OK;
  if (res->cause == HELI_RIG_END_SIGNAL) return HELI_RIG_EXIT_SIGNAL_BASE + res->signal;
  return HELI_RIG_EXIT_FAULT;
}

static void rig_say_stop(const heli_rig_result *res, int was_opened) {
  const char *what = !was_opened                       ? "nothing was driven"
                     : res->safe_stop_rc != HELI_IO_OK ? "THE 0 V WRITE FAILED; the hardware watchdog is left to "
                                                         "expire to 0 V"
                     : res->cause == HELI_RIG_REFUSED  ? "0 V written, no period run"
                                                       : "0 V written";
  fprintf(stderr, "heli_rig: safe stop (%s): %s: %s\n", what, heli_rig_cause_name(res->cause), res->msg);
}

/* The ONE exit path of every run that got past the configuration. */
static int rig_finish(rig_state *s, int cause) {
  heli_rig_result *res = s->res;
  int was_opened = io.opened, log_err;
  rig_zero_and_close(s);
  rig_log_finish();
  log_err = rig_log_errno();
  res->cause = rig_final_cause(s, cause);
  res->log_rows = rig_log_rows();
  res->log_dropped = rig_log_dropped();
  res->lat_p50 = hist_quantile(s->n_lat, 0.50);
  res->lat_p99 = hist_quantile(s->n_lat, 0.99);
  res->exec_mean = res->periods ? s->exec_sum / (double)res->periods : 0.0;
  res->ctrl_mean = res->periods ? s->ctrl_sum / (double)res->periods : 0.0;
  res->est_mean = res->periods ? s->est_sum / (double)res->periods : 0.0;
  res->exit_code = rig_exit_code(res);
  /* The record first, the messages after: a stderr nobody reads cannot change the outcome. */
  if (res->exit_code == HELI_RIG_EXIT_USAGE) rig_log_discard(s->opt->log_path); /* refused: nothing started */
  else rig_stats_write(s->opt, res, log_err);
  rig_say_stop(res, was_opened);
  if (log_err) /* SAFETY: say so: the log on disk is incomplete */
    fprintf(stderr, "heli_rig: LOG INCOMPLETE: writing %s failed: %s (%ld whole rows written)\n",
            s->opt->log_path ? s->opt->log_path : "?", strerror(log_err), res->log_rows);
  rig_stats_print(res);
  return res->exit_code;
}

int heli_rig_run(const heli_rig_options *opt, heli_rig_result *res) {
  int rc;
  memset(res, 0, sizeof *res);
  memset(&R, 0, sizeof R);
  memset(&io, 0, sizeof io);
  memset(lat_hist, 0, sizeof lat_hist);
  R.opt = opt;
  R.res = res;
  rig_log_reset();
  heli_rig_install_signals(); /* again: harmless if rig_main already did */
  res->phase = HELI_RIG_PHASE_CONFIG;
  if ((rc = rig_configure(&R)) != 0) return rc;
  rc = rig_startup(&R);
  if (rc == -HELI_RIG_EXIT_USAGE) return HELI_RIG_EXIT_USAGE;
  if (rc == RIG_GO) rc = rig_loop(&R);
  return rig_finish(&R, rc);
}
