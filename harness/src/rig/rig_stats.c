/* heli_rig's statistics: <log>.stats.json through cJSON, and the summary lines on stderr. */
#define _POSIX_C_SOURCE 200809L
#include <stdio.h>
#include <string.h>

#include "heli_json_out.h"
#include "rig_internal.h"

static void add_timing(cJSON *o, const heli_rig_result *r) {
  heli_json_add_number(o, "period_s", r->period);
  heli_json_add_int(o, "periods", r->periods);
  heli_json_add_int(o, "overruns", r->overruns);
  heli_json_add_int(o, "overrun_streak_max", r->overrun_streak_max);
  heli_json_add_number(o, "latency_p50_s", r->lat_p50);
  heli_json_add_number(o, "latency_p99_s", r->lat_p99);
  heli_json_add_number(o, "latency_max_s", r->lat_max);
  heli_json_add_number(o, "exec_max_s", r->exec_max);
  heli_json_add_number(o, "exec_mean_s", r->exec_mean);
  heli_json_add_number(o, "read_max_s", r->read_max);
  heli_json_add_number(o, "ctrl_max_s", r->ctrl_max);
  heli_json_add_number(o, "ctrl_mean_s", r->ctrl_mean);
  heli_json_add_string(o, "estimator", r->estimator == HELI_ESTIMATOR_KALMAN ? "kalman" : "filter");
  heli_json_add_number(o, "est_max_s", r->est_max);
  heli_json_add_number(o, "est_mean_s", r->est_mean);
}

static void add_io(cJSON *o, const heli_rig_result *r) {
  heli_json_add_int(o, "io_reads", r->io.reads);
  heli_json_add_int(o, "io_writes", r->io.writes);
  heli_json_add_int(o, "io_lost", r->io.lost);
  heli_json_add_int(o, "io_lost_streak_max", r->io.lost_streak_max);
  heli_json_add_int(o, "io_late", r->io.late);
  heli_json_add_int(o, "io_out_of_seq", r->io.out_of_seq);
  heli_json_add_int(o, "io_bad", r->io.bad);
  heli_json_add_int(o, "log_rows", r->log_rows);
  heli_json_add_int(o, "log_dropped", r->log_dropped);
}

static cJSON *stats_object(const heli_rig_options *opt, const heli_rig_result *r, int log_errno) {
  char name[32];
  cJSON *o = cJSON_CreateObject();
  if (!o) return NULL;
  heli_json_add_string(o, "cause", heli_rig_cause_name(r->cause));
  heli_json_add_int(o, "signal", r->signal);
  heli_json_add_string(o, "signal_name", r->signal ? heli_rig_signal_name(r->signal, name, sizeof name) : NULL);
  heli_json_add_string(o, "message", r->msg);
  heli_json_add_string(o, "phase", heli_rig_phase_name(r->phase));
  heli_json_add_int(o, "exit_code", r->exit_code);
  add_timing(o, r);
  add_io(o, r);
  heli_json_add_string(o, "log", opt->log_path);
  heli_json_add_string(o, "log_error", log_errno ? strerror(log_errno) : NULL);
  heli_json_add_int(o, "safe_stop_rc", r->safe_stop_rc);
  heli_json_add_numbers(o, "last_dac", r->last_dac, 2);
  if (opt->gate && opt->gate->stats) opt->gate->stats(opt->gate->ctx, o, r->gate_completed);
  return o;
}

int rig_stats_write(const heli_rig_options *opt, const heli_rig_result *r, int log_errno) {
  char path[4096], err[4400];
  cJSON *o;
  int rc;
  if (!opt->log_path) return 0;
  if (snprintf(path, sizeof path, "%s.stats.json", opt->log_path) >= (int)sizeof path) {
    fprintf(stderr, "heli_rig: log path too long for its .stats.json\n");
    return -1;
  }
  o = stats_object(opt, r, log_errno);
  if (!o) {
    fprintf(stderr, "heli_rig: cannot write %s: out of memory\n", path);
    return -1;
  }
  rc = heli_json_write_file(path, o, err, sizeof err);
  cJSON_Delete(o);
  if (rc != 0) fprintf(stderr, "heli_rig: %s\n", err);
  return rc;
}

void rig_stats_print(const heli_rig_result *r) {
  fprintf(stderr,
          "heli_rig: timing: period %.6g s, %ld periods, wake-up latency p50 %.1f us p99 %.1f us max %.1f us, "
          "overruns %ld (longest streak %ld), read max %.1f us, controller (heli_law_step) max %.2f us mean %.2f us, "
          "period work (read..write) max %.1f us mean %.2f us, estimator (%s) max %.2f us mean %.2f us\n",
          r->period, r->periods, r->lat_p50 * 1e6, r->lat_p99 * 1e6, r->lat_max * 1e6, r->overruns,
          r->overrun_streak_max, r->read_max * 1e6, r->ctrl_max * 1e6, r->ctrl_mean * 1e6, r->exec_max * 1e6,
          r->exec_mean * 1e6, r->estimator == HELI_ESTIMATOR_KALMAN ? "kalman: correct + predict" : "filter",
          r->est_max * 1e6, r->est_mean * 1e6);
  fprintf(stderr,
          "heli_rig: io: %ld reads, %ld writes, lost %ld (longest streak %ld), late %ld, out of sequence %ld, bad %ld; "
          "log rows %ld, dropped %ld\n",
          r->io.reads, r->io.writes, r->io.lost, r->io.lost_streak_max, r->io.late, r->io.out_of_seq, r->io.bad,
          r->log_rows, r->log_dropped);
}
