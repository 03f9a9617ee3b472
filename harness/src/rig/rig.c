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

/* ---------------------------------------------------------------- log ring */

/* extra columns after HELI_CSV_HEADER */
#define RIG_EXTRA_HEADER ",row_kind,count_p,count_y,dac_p,dac_y,wake_latency_s,exec_s,overruns,read_s,ctrl_s"
#define RIG_NEXTRA 10
#define RIG_NCOL (HELI_NCSV + RIG_NEXTRA)
#define RIG_RING 8192 /* rows; power of two */
#define RIG_WRITER_PERIOD_NS 50000000L /* the writer drains every 50 ms */

_Static_assert((RIG_RING & (RIG_RING - 1)) == 0, "ring size must be a power of two");
_Static_assert(HELI_NCSV == 36, "log row layout assumes the 36 CSV columns of heli_layout.h");

enum { ROW_CONTROL = 0, ROW_SAFE_STOP = 1 };

static double ring[RIG_RING][RIG_NCOL]; /* static: no allocation in the loop */
static atomic_long ring_head;            /* next row to write (loop thread) */
static atomic_long ring_tail;            /* next row to drain (writer thread) */
static atomic_int writer_done;
static long ring_dropped;
static FILE *log_file;
static char log_buf[1 << 16];            /* stdio buffer, static */
static long log_rows_written;
static atomic_int log_errno; /* SAFETY: nonzero once a log write failed (the loop then stops) */

static int ring_push(const double *row) {
  long h = atomic_load_explicit(&ring_head, memory_order_relaxed);
  long t = atomic_load_explicit(&ring_tail, memory_order_acquire);
  if (h - t >= RIG_RING) {
    ring_dropped++; /* never block the loop */
    return -1;
  }
  memcpy(ring[h & (RIG_RING - 1)], row, sizeof ring[0]);
  atomic_store_explicit(&ring_head, h + 1, memory_order_release);
  return 0;
}

static void ring_drain(void) {
  long t = atomic_load_explicit(&ring_tail, memory_order_relaxed);
  long h = atomic_load_explicit(&ring_head, memory_order_acquire);
  for (; t < h; ++t) {
    const double *r = ring[t & (RIG_RING - 1)];
    int j;
    if (log_file && !atomic_load(&log_errno)) {
      for (j = 0; j < RIG_NCOL; ++j) fprintf(log_file, j ? ",%.17g" : "%.17g", r[j]);
      fputc('\n', log_file);
      if (ferror(log_file)) atomic_store(&log_errno, errno ? errno : EIO);
      else log_rows_written++;
    }
    atomic_store_explicit(&ring_tail, t + 1, memory_order_release);
  }
  /* SAFETY: a failed write (ENOSPC, EFBIG, EIO) is reported to the loop, which
   * makes a safe stop: the rig is never run without its log. */
  if (log_file && !atomic_load(&log_errno) && (fflush(log_file) != 0 || ferror(log_file)))
    atomic_store(&log_errno, errno ? errno : EIO);
}

static void *writer_main(void *arg) {
  struct timespec d = {0, RIG_WRITER_PERIOD_NS};
  (void)arg;
  while (!atomic_load(&writer_done)) {
    ring_drain();
    nanosleep(&d, NULL);
  }
  ring_drain();
  return NULL;
}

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

/* ---------------------------------------------------------------- signals */

static volatile sig_atomic_t stop_signal = 0;
static void on_signal(int sig) { stop_signal = sig; }

void heli_rig_install_signals(void) {
  struct sigaction sa;
  memset(&sa, 0, sizeof sa);
  sa.sa_handler = on_signal; /* no SA_RESTART: sleeps return EINTR, the loop sees the flag */
  sigemptyset(&sa.sa_mask);
  sigaction(SIGINT, &sa, NULL);
  sigaction(SIGTERM, &sa, NULL);
  sigaction(SIGHUP, &sa, NULL);
}

/* ------------------------------------------------------------------- loop */

static heli_scenario sc;  /* static: large structs off the stack, no allocation */
static heli_law law;
static heli_io io;

static void fill_row(double *row, double t, const double z[HELI_NZ], const heli_law *l, int with_law) {
  int i;
  for (i = 0; i < RIG_NCOL; ++i) row[i] = NAN;
  row[0] = t;
  for (i = 0; i < HELI_NZ; ++i) row[1 + i] = z[i];
  if (!with_law) return;
  row[5] = l->r[HELI_REF_ZD1];
  row[6] = l->r[HELI_REF_ZD3];
  for (i = 0; i < HELI_NDIAG; ++i) row[7 + i] = l->diag[i];
  for (i = 0; i < HELI_NU; ++i) row[7 + HELI_NDIAG + i] = l->u[i];
  for (i = 0; i < HELI_NHU; ++i) row[9 + HELI_NDIAG + i] = l->hu[i];
  for (i = 0; i < HELI_NV; ++i) row[11 + HELI_NDIAG + i] = l->v_cmd[i];
  for (i = 0; i < HELI_NV; ++i) row[13 + HELI_NDIAG + i] = l->v[i];
  for (i = 0; i < HELI_NEST; ++i) row[15 + HELI_NDIAG + i] = l->est[i];
}

static void write_stats(const heli_rig_options *opt, const heli_rig_result *r) {
  char path[1024];
  FILE *f;
  fprintf(stderr,
          "heli_rig: timing: period %.6g s, %ld periods, wake-up latency p50 %.1f us p99 %.1f us max %.1f us, "
          "overruns %ld (longest streak %ld), read max %.1f us, controller (heli_law_step) max %.2f us mean %.2f us, "
          "period work (read..write) max %.1f us mean %.2f us\n",
          r->period, r->periods, r->lat_p50 * 1e6, r->lat_p99 * 1e6, r->lat_max * 1e6, r->overruns,
          r->overrun_streak_max, r->read_max * 1e6, r->ctrl_max * 1e6, r->ctrl_mean * 1e6, r->exec_max * 1e6,
          r->exec_mean * 1e6);
  fprintf(stderr,
          "heli_rig: io: %ld reads, %ld writes, lost %ld (longest streak %ld), late %ld, out of sequence %ld, bad %ld; "
          "log rows %ld, dropped %ld\n",
          r->io.reads, r->io.writes, r->io.lost, r->io.lost_streak_max, r->io.late, r->io.out_of_seq, r->io.bad,
          r->log_rows, r->log_dropped);
  if (!opt->log_path) return;
  snprintf(path, sizeof path, "%s.stats.json", opt->log_path);
  f = fopen(path, "w");
  if (!f) {
    fprintf(stderr, "heli_rig: cannot write %s: %s\n", path, strerror(errno));
    return;
  }
  fprintf(f,
          "{\n  \"cause\": \"%s\",\n  \"signal\": %d,\n  \"period_s\": %.17g,\n  \"periods\": %ld,\n"
          "  \"overruns\": %ld,\n  \"overrun_streak_max\": %ld,\n  \"latency_p50_s\": %.9g,\n"
          "  \"latency_p99_s\": %.9g,\n  \"latency_max_s\": %.9g,\n  \"exec_max_s\": %.9g,\n  \"exec_mean_s\": %.9g,\n"
          "  \"read_max_s\": %.9g,\n  \"ctrl_max_s\": %.9g,\n  \"ctrl_mean_s\": %.9g,\n"
          "  \"io_reads\": %ld,\n  \"io_writes\": %ld,\n  \"io_lost\": %ld,\n  \"io_lost_streak_max\": %ld,\n"
          "  \"io_late\": %ld,\n  \"io_out_of_seq\": %ld,\n  \"io_bad\": %ld,\n  \"log_rows\": %ld,\n"
          "  \"log_dropped\": %ld,\n  \"safe_stop_rc\": %d,\n  \"last_dac\": [%.17g, %.17g]\n}\n",
          heli_rig_cause_name(r->cause), r->signal, r->period, r->periods, r->overruns, r->overrun_streak_max,
          r->lat_p50, r->lat_p99, r->lat_max, r->exec_max, r->exec_mean, r->read_max, r->ctrl_max, r->ctrl_mean, r->io.reads, r->io.writes, r->io.lost,
          r->io.lost_streak_max, r->io.late, r->io.out_of_seq, r->io.bad, r->log_rows, r->log_dropped,
          r->safe_stop_rc, r->last_dac[0], r->last_dac[1]);
  fclose(f);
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

/* TEST HOOK (issue 5): HELI_RIG_INJECT_STALL="K:MS" makes every period from
 * K on sleep MS milliseconds after its write, so the loop misses its
 * deadlines in a row (the overrun-streak safe stop). Read once, before the
 * loop; -1 when unset. Never set it on the rig. */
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

int heli_rig_run(const heli_rig_options *opt, heli_rig_result *res) {
  char err[512];
  heli_io_config cfg;
  static heli_rig_sensor sens; /* encoders, velocity filters, limits, jump state (heli_rig_step.h) */
  const heli_io_ops *ops;
  pthread_t writer;
  int writer_started = 0, rc, cause = -1, io_was_opened = 0;
  double T, run_time, row[RIG_NCOL], z[HELI_NZ] = {0.0, 0.0, 0.0, 0.0};
  double exec_sum = 0.0, ctrl_sum = 0.0;
  long k = 0, streak = 0, n_lat = 0, stall_k = -1, stall_ms = 0;
  long long T_ns;
  struct timespec t0, deadline, now, wake;

  memset(res, 0, sizeof *res);
  atomic_store(&ring_head, 0);
  atomic_store(&ring_tail, 0);
  atomic_store(&writer_done, 0);
  ring_dropped = 0;
  log_rows_written = 0;
  atomic_store(&log_errno, 0);
  memset(lat_hist, 0, sizeof lat_hist);

  /* ---- configuration (nothing is driven yet: errors exit 2) ---- */
  if (heli_scenario_load(opt->config, &sc, err, sizeof err) != 0) {
    fprintf(stderr, "heli_rig: %s\n", err);
    snprintf(res->msg, sizeof res->msg, "%s", err);
    return HELI_RIG_EXIT_USAGE;
  }
  rc = heli_law_init(&law, &sc, err, sizeof err);
  if (rc != HELI_LAW_OK) {
    fprintf(stderr, "heli_rig: %s: control law: %s\n", opt->config, err);
    return HELI_RIG_EXIT_USAGE;
  }
  T = 1.0 / sc.rig.sample_rate_hz;
  T_ns = (long long)llround(T * 1e9);
  if (T_ns < 1000) {
    fprintf(stderr, "heli_rig: rig.sample_rate_hz too high\n");
    return HELI_RIG_EXIT_USAGE;
  }
  if (heli_rig_sensor_init(&sens, &sc, T, err, sizeof err) != 0) {
    fprintf(stderr, "heli_rig: %s: %s\n", opt->config, err);
    return HELI_RIG_EXIT_USAGE;
  }
  run_time = opt->run_time >= 0.0 ? opt->run_time : sc.rig.run_time_s;
  if (parse_stall_hook(&stall_k, &stall_ms) != 0) {
    fprintf(stderr, "heli_rig: HELI_RIG_INJECT_STALL: expected K:MS (period >= 0, 1..10000 ms)\n");
    return HELI_RIG_EXIT_USAGE;
  }
  ops = heli_io_backend(opt->backend >= 0 ? opt->backend : sc.rig.backend);
  if (!ops) {
    fprintf(stderr,
            "heli_rig: the quanser backend is not compiled in (configure with -DQUANSER_SDK_DIR=<dir with hil.h>)\n");
    return HELI_RIG_EXIT_USAGE;
  }
  res->period = T;

  memset(&cfg, 0, sizeof cfg);
  cfg.sc = &sc;
  cfg.period = T;
  cfg.udp_host = "127.0.0.1";
  cfg.udp_port = opt->udp_port >= 0 ? opt->udp_port : sc.rig.udp_port;
  cfg.udp_timeout_s = sc.rig.udp_timeout_s;
  cfg.udp_max_lost = sc.rig.udp_max_lost;
  cfg.sim_substeps = HELI_IO_SIM_SUBSTEPS;
  cfg.card_type = opt->card_type;
  cfg.card_id = opt->card_id;
  cfg.stop = &stop_signal; /* the udp HELLO retries give up on a stop signal */

  if (opt->log_path) {
    log_file = fopen(opt->log_path, "w");
    if (!log_file) {
      fprintf(stderr, "heli_rig: cannot open log %s: %s\n", opt->log_path, strerror(errno));
      return HELI_RIG_EXIT_USAGE;
    }
    setvbuf(log_file, log_buf, _IOFBF, sizeof log_buf);
    fprintf(log_file, "%s%s\n", HELI_CSV_HEADER, RIG_EXTRA_HEADER);
    /* SAFETY: a log that cannot be written (e.g. /dev/full) stops us before any motor is driven */
    if (fflush(log_file) != 0 || ferror(log_file)) {
      fprintf(stderr, "heli_rig: cannot write log %s: %s (nothing was started)\n", opt->log_path, strerror(errno));
      fclose(log_file);
      log_file = NULL;
      return HELI_RIG_EXIT_USAGE;
    }
  }

  /* ---- start-up: pre-fault static buffers, threads, locking, priorities ---- */
  memset(ring, 0, sizeof ring);
  heli_rig_install_signals(); /* again: harmless if rig_main already did */
  {
    /* The writer thread blocks the stop signals, so that they reach the loop's thread. */
    sigset_t all, old_mask;
    sigemptyset(&all);
    sigaddset(&all, SIGINT);
    sigaddset(&all, SIGTERM);
    sigaddset(&all, SIGHUP);
    pthread_sigmask(SIG_BLOCK, &all, &old_mask);
    if (pthread_create(&writer, NULL, writer_main, NULL) == 0) writer_started = 1;
    pthread_sigmask(SIG_SETMASK, &old_mask, NULL);
  }
  if (!writer_started && log_file) { /* SAFETY: the rig is never run without its log */
    fprintf(stderr, "heli_rig: cannot start the log writer thread (nothing was started)\n");
    fclose(log_file);
    log_file = NULL;
    return HELI_RIG_EXIT_USAGE;
  }
  if (!opt->no_realtime) realtime_setup(sc.rig.lock_memory, sc.rig.realtime);
  if (stop_signal) { /* SAFETY: a signal during start-up: do not open the backend at all */
    cause = HELI_RIG_END_SIGNAL;
    goto safe_stop;
  }

  rc = heli_io_open(&io, ops, &cfg);
  if (rc != HELI_IO_OK && stop_signal) { /* interrupted while opening: report the signal */
    cause = HELI_RIG_END_SIGNAL;
    goto safe_stop;
  }
  if (rc != HELI_IO_OK) {
    cause = HELI_RIG_FAULT_OPEN;
    snprintf(res->msg, sizeof res->msg, "backend %s: %s", ops->name, io.msg);
    goto safe_stop;
  }
  rc = heli_io_start(&io, &cfg); /* udp: the run's HELLO; quanser: watchdog and clock */
  if (rc != HELI_IO_OK) {
    cause = stop_signal ? HELI_RIG_END_SIGNAL : HELI_RIG_FAULT_OPEN;
    snprintf(res->msg, sizeof res->msg, "backend %s: start: %s", ops->name, io.msg);
    goto safe_stop;
  }
  fprintf(stderr, "heli_rig: backend %s, %.6g Hz, run time %.6g s\n", ops->name, 1.0 / T, run_time);

  /* ---- the loop ---- */
  clock_gettime(CLOCK_MONOTONIC, &t0);
  for (k = 0;;) {
    int32_t counts[2];
    double t = (double)k * T, lat, exec, t_read, t_ctrl = 0.0;
    long k_next;
    struct timespec end, after_read, c0, c1;

    /* SAFETY: run time, then signals, at the top of every period */
    if (t >= run_time - 0.5 * T) {
      cause = HELI_RIG_END_RUN_TIME;
      snprintf(res->msg, sizeof res->msg, "run time %.6g s reached", run_time);
      break;
    }
    if (stop_signal) {
      cause = HELI_RIG_END_SIGNAL;
      break;
    }
    if (atomic_load(&log_errno)) { /* SAFETY: the writer thread could not write the log */
      cause = HELI_RIG_FAULT_LOG;
      snprintf(res->msg, sizeof res->msg, "log %s: write failed at t = %.6g s: %s (rig stopped safely)",
               opt->log_path ? opt->log_path : "?", t, strerror(atomic_load(&log_errno)));
      break;
    }
    deadline = ts_add(t0, T_ns * k);
    if (!ops->paced) {
      int s;
      do {
        s = clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &deadline, NULL);
      } while (s == EINTR && !stop_signal);
      if (stop_signal) {
        cause = HELI_RIG_END_SIGNAL;
        break;
      }
    }
    clock_gettime(CLOCK_MONOTONIC, &wake);
    rc = heli_io_read(&io, k, counts); /* paced backends block here until sample k */
    clock_gettime(CLOCK_MONOTONIC, &after_read);
    if (ops->paced) {
      if (k == 0) {
        t0 = after_read; /* the board's clock defines the deadlines */
        deadline = t0;
      }
      wake = after_read; /* woken by the sample */
    }
    lat = ts_s(&wake) - ts_s(&deadline);
    t_read = ts_s(&after_read) - ts_s(&wake);
    if (rc != HELI_IO_OK) { /* SAFETY: I/O error, timeout, lost packets */
      cause = HELI_RIG_FAULT_IO;
      snprintf(res->msg, sizeof res->msg, "read at t = %.6g s: %s", t, io.msg);
      break;
    }
    /* One period through the shared step (heli_rig_step.h, also used by heli_sim --mode rig). */
    cause = heli_rig_check_jump(&sens, t, k, counts, res->msg, sizeof res->msg); /* SAFETY */
    if (cause != 0) {
      z[HELI_Z_THETA] = heli_counts_to_rad(&sens.enc, HELI_AXIS_PITCH, counts[0]);
      z[HELI_Z_PSI] = heli_counts_to_rad(&sens.enc, HELI_AXIS_YAW, counts[1]);
      break;
    }
    heli_rig_sense(&sens, k, counts, z);
    if (opt->inject_nan >= 0 && k == opt->inject_nan) z[HELI_Z_THETA] = NAN; /* TEST HOOK (--inject-nan) */
    cause = heli_rig_check(&sens, t, k, z, res->msg, sizeof res->msg); /* SAFETY: finite, angle and rate limits */
    if (cause != 0) break;
    clock_gettime(CLOCK_MONOTONIC, &c0);
    cause = heli_rig_control(&law, t, z, res->msg, sizeof res->msg); /* SAFETY: nothing written on an error */
    clock_gettime(CLOCK_MONOTONIC, &c1);
    t_ctrl = ts_s(&c1) - ts_s(&c0);
    if (cause != 0) break;
    cause = heli_rig_write(&io, t, law.v, res->msg, sizeof res->msg); /* SAFETY: clip, cable gain, DAC clip */
    if (cause != 0) break;
    cause = -1;

    if (stall_k >= 0 && k >= stall_k) { /* TEST HOOK (HELI_RIG_INJECT_STALL): miss deadlines on purpose */
      struct timespec d;
      d.tv_sec = (time_t)(stall_ms / 1000);
      d.tv_nsec = (stall_ms % 1000) * 1000000L;
      nanosleep(&d, NULL);
    }

    /* timing of this period; skip missed deadlines (cyclictest style) */
    clock_gettime(CLOCK_MONOTONIC, &end);
    exec = ts_s(&end) - ts_s(&wake);
    k_next = k + 1;
    if (!ops->paced) {
      double since = ts_s(&end) - ts_s(&t0);
      long kk = (long)floor(since / T) + 1;
      if (kk > k_next) k_next = kk;
    }
    if (k_next > k + 1 || ts_s(&end) > ts_s(&deadline) + T) {
      res->overruns += k_next > k + 1 ? k_next - (k + 1) : 1;
      /* SAFETY: every missed deadline counts, so one long stall (e.g. the process stopped for a
       * while) is as much a fault as many short ones: the law cannot run open-loop that long */
      streak += k_next > k + 1 ? k_next - (k + 1) : 1;
      if (streak > res->overrun_streak_max) res->overrun_streak_max = streak;
    } else {
      streak = 0;
    }
    fill_row(row, t, z, &law, 1); /* before integrating: the row holds the estimates the law used */
    heli_law_integrate(&law, T * (double)(k_next - k));
    row[HELI_NCSV + 0] = ROW_CONTROL;
    row[HELI_NCSV + 1] = counts[0];
    row[HELI_NCSV + 2] = counts[1];
    row[HELI_NCSV + 3] = io.last_dac[0];
    row[HELI_NCSV + 4] = io.last_dac[1];
    row[HELI_NCSV + 5] = lat;
    row[HELI_NCSV + 6] = exec;
    row[HELI_NCSV + 7] = (double)res->overruns;
    row[HELI_NCSV + 8] = t_read;
    row[HELI_NCSV + 9] = t_ctrl;
    ring_push(row);
    if (t_read > res->read_max) res->read_max = t_read;
    if (t_ctrl > res->ctrl_max) res->ctrl_max = t_ctrl;
    ctrl_sum += t_ctrl;

    hist_add(lat);
    n_lat++;
    if (lat > res->lat_max) res->lat_max = lat;
    if (exec > res->exec_max) res->exec_max = exec;
    exec_sum += exec;
    res->periods++;
    if (streak > sc.rig.max_overrun_streak) { /* SAFETY: the loop cannot keep its period */
      cause = HELI_RIG_FAULT_OVERRUN;
      snprintf(res->msg, sizeof res->msg, "%ld missed deadlines in a row (rig.max_overrun_streak = %d)", streak,
               sc.rig.max_overrun_streak);
      break;
    }
    k = k_next;
  }

safe_stop:
  /* ---- the ONE exit path. SAFETY: 0 V is the last write ---- */
  io_was_opened = io.opened;
  res->safe_stop_rc = heli_io_safe_stop(&io);
  res->last_dac[0] = io.last_dac[0];
  res->last_dac[1] = io.last_dac[1];
  clock_gettime(CLOCK_MONOTONIC, &now);
  fill_row(row, (double)k * T, z, &law, 0);
  /* V_p, V_y: what was written -- 0 V, or NaN when the 0 V write failed (dac_* then keep the last values) */
  row[13 + HELI_NDIAG + HELI_V_V_P] = res->safe_stop_rc == HELI_IO_OK ? 0.0 : NAN;
  row[13 + HELI_NDIAG + HELI_V_V_Y] = res->safe_stop_rc == HELI_IO_OK ? 0.0 : NAN;
  row[HELI_NCSV + 0] = ROW_SAFE_STOP;
  row[HELI_NCSV + 3] = io.last_dac[0];
  row[HELI_NCSV + 4] = io.last_dac[1];
  row[HELI_NCSV + 7] = (double)res->overruns;
  while (ring_push(row) != 0 && writer_started) { /* outside the loop: wait for room */
    struct timespec d = {0, 1000000L};
    ring_dropped--; /* not dropped: retried */
    nanosleep(&d, NULL);
  }
  heli_io_close(&io);
  res->io = io.stats;

  if (cause == HELI_RIG_END_SIGNAL) {
    res->signal = (int)stop_signal;
    snprintf(res->msg, sizeof res->msg, "stopped by signal %d", res->signal);
  }
  if (res->safe_stop_rc != HELI_IO_OK) { /* SAFETY: the stop itself failed: that is the cause now */
    size_t used = strlen(res->msg);
    if (used < sizeof res->msg)
      snprintf(res->msg + used, sizeof res->msg - used, "; then the 0 V write failed: %s", io.msg);
    cause = HELI_RIG_FAULT_IO;
  }
  res->cause = cause;

  atomic_store(&writer_done, 1);
  if (writer_started) pthread_join(writer, NULL);
  else ring_drain();
  if (log_file) {
    if (fclose(log_file) != 0 && !atomic_load(&log_errno)) atomic_store(&log_errno, errno ? errno : EIO);
    log_file = NULL;
  }
  if (atomic_load(&log_errno)) { /* SAFETY: say so: the log on disk is incomplete */
    fprintf(stderr, "heli_rig: LOG INCOMPLETE: writing %s failed: %s (%ld rows written)\n",
            opt->log_path ? opt->log_path : "?", strerror(atomic_load(&log_errno)), log_rows_written);
    if (cause == HELI_RIG_END_RUN_TIME) { /* the run itself ended well, its record did not */
      cause = HELI_RIG_FAULT_LOG;
      snprintf(res->msg, sizeof res->msg, "run time reached, but the log %s is incomplete: %s", opt->log_path,
               strerror(atomic_load(&log_errno)));
      res->cause = cause;
    }
  }
  res->log_rows = log_rows_written;
  res->log_dropped = ring_dropped;
  res->lat_p50 = hist_quantile(n_lat, 0.50);
  res->lat_p99 = hist_quantile(n_lat, 0.99);
  res->exec_mean = res->periods ? exec_sum / (double)res->periods : 0.0;
  res->ctrl_mean = res->periods ? ctrl_sum / (double)res->periods : 0.0;

  fprintf(stderr, "heli_rig: safe stop (%s): %s: %s\n",
          !io_was_opened ? "nothing was driven"
          : res->safe_stop_rc == HELI_IO_OK ? "0 V written"
                                            : "THE 0 V WRITE FAILED; the hardware watchdog is left to expire to 0 V",
          heli_rig_cause_name(cause), res->msg);
  write_stats(opt, res);
  if (res->safe_stop_rc != HELI_IO_OK) return HELI_RIG_EXIT_FAULT; /* SAFETY: never report success then */
  if (cause == HELI_RIG_END_RUN_TIME) return HELI_RIG_EXIT_OK;
  if (cause == HELI_RIG_END_SIGNAL) return HELI_RIG_EXIT_SIGNAL_BASE + res->signal;
  return HELI_RIG_EXIT_FAULT;
}
