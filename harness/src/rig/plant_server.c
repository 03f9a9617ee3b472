/*
 * heli_plant_server: the simulated rig behind a UDP socket on 127.0.0.1, for
 * the rig loop's udp backend (packet format: harness/include/heli_io.h).
 *
 *   heli_plant_server [OPTION]... CONFIG   (every option: heli_plant_server --help;
 *                                          the table srv_cli_opts; exit codes: heli_exit.h)
 *
 * CONFIG is a scenario file (plant parameters, initial state, rig.enc_*).
 * --port P      UDP port (default rig.udp_port; 0 = any free port).
 * --once        exit (code 0) after the first run that took samples; a
 *               HELLO + BYE without samples (heli_rig's start-up probe) is
 *               not such a run.
 * --watchdog-periods N  SAFETY, like the Quanser card's hardware watchdog:
 *               when no valid VOLTS from the run's peer arrives for N sample
 *               periods (at least HELI_SRV_WATCHDOG_MIN_S = 10 ms; the timer
 *               starts at the HELLO), the held volts become 0 V and the run
 *               ends (later packets of that peer get no reply). Default 10,
 *               1 .. 1000000.
 * --report FILE the server's record as JSON (through cJSON; non-finite
 *               numbers as null), rewritten atomically at every run end and
 *               at exit: the last run (peer, samples, last DAC volts
 *               received, volts applied, watchdog: fired, when, after how
 *               much silence -- CLOCK_MONOTONIC seconds) and the totals
 *               (packets from other senders ignored, refused HELLOs, ...).
 * Peer binding: a run belongs to the address and port of the HELLO that
 * started it; until it ends (BYE, watchdog), packets from any other sender
 * are ignored and counted ("from other senders"), reported at every run end
 * and at exit.
 * Bounds (SAFETY: one request cannot hold the server up): a HELLO with a
 * period outside [HELI_SRV_MIN_PERIOD, 1] s or more than HELI_SRV_MAX_SUBSTEPS
 * substeps is refused (no reply, counted, printed); a SAMPLE advances the
 * plant at most HELI_SRV_MAX_STEPS sub-steps (the reply then carries the
 * sample reached, which the client rejects).
 * Test hooks (issue 5; TEST ONLY: compiled only with the compile definition HELI_TEST_HOOKS, CMake
 * -DHELI_TEST_HOOKS=ON, never in the rig build), K is a sample index:
 * --drop-every N           do not answer every N-th SAMPLE (lost replies).
 * --fault-jump-at K[:DC]   from sample K on, the pitch count reads DC counts
 *                          more (default 200 = 17.6 deg: more than the rig
 *                          can move in one period; the loop must stop).
 * --stop-answering-at K    no reply to SAMPLE k >= K (an I/O timeout); VOLTS
 *                          and BYE are still received and recorded.
 * --die-at K               the server kills itself (SIGKILL) on SAMPLE K: a
 *                          plant process that dies at a known period.
 * At every run end and at exit it prints the last DAC volts it received
 * ("last DAC volts P Y"): the backend's record of the final write.
 * Prints "heli_plant_server: listening on 127.0.0.1:PORT" on stdout when ready.
 * SIGINT/SIGTERM: exit 0. SIGPIPE is ignored (a closed stdout/stderr).
 */
#define _POSIX_C_SOURCE 200809L
#include <arpa/inet.h>
#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <netinet/in.h>
#include <poll.h>
#include <signal.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>

#include "heli_cli.h"
#include "heli_io.h"
#include "heli_json_out.h"
#include "heli_plant_model.h"
#include "heli_scenario.h"

#define HELI_SRV_WATCHDOG_MIN_S 0.010 /* the watchdog's shortest timeout, as the quanser backend's */
#define HELI_SRV_WATCHDOG_DEFAULT 10 /* periods */
#define HELI_SRV_WATCHDOG_MAX 1000000 /* periods: --watchdog-periods' bound */
#ifdef HELI_TEST_HOOKS
#define HELI_SRV_JUMP_DEFAULT 200 /* counts: --fault-jump-at's default DC (TEST ONLY) */
#endif

static volatile sig_atomic_t stop_flag = 0;
static void on_signal(int sig) {
  (void)sig;
  stop_flag = 1;
}

typedef struct {
  const char *cfg, *report;
  long port, wd_periods;
  int once;
#ifdef HELI_TEST_HOOKS
  long drop_every, jump_at, jump_counts, mute_at, die_at; /* TEST ONLY; < 0 (drop_every 0): off */
#endif
} srv_opts;

typedef struct {
  int running;                  /* a run is bound to peer */
  int have_peer;                /* peer: the run's, or the last run's */
  struct sockaddr_in peer;
  double period;
  unsigned substeps;
  long samples, volts_pkts, dropped, foreign, stale;
  double last_dac[2];           /* the last valid VOLTS received from the peer */
  double applied[2];            /* the DAC volts the plant holds */
  double wd_timeout;            /* s */
  double started_at, last_volts_at; /* CLOCK_MONOTONIC s (the watchdog runs from the later) */
  int wd_fired;
  double wd_fired_at, wd_silence;
  const char *ended_by;         /* NULL while running */
} srv_run;

typedef struct {
  long runs, bad, foreign, refused_hellos, wd_fired, stale;
} srv_totals;

static heli_scenario sc;
static heli_plant_model plant;
static heli_encoder_cfg enc;
static srv_opts O;
static srv_run run;
static srv_totals tot;
static int sock = -1;
static unsigned port_bound;

static double mono_s(void) {
  struct timespec t;
  clock_gettime(CLOCK_MONOTONIC, &t);
  return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

/* ------------------------------------------------------------ arguments */

static int parse_num(const char *opt, const char *s, long lo, long hi, long *out) {
  char *end;
  long v;
  errno = 0;
  v = strtol(s, &end, 10);
  if (errno || end == s || *end || v < lo || v > hi) {
    fprintf(stderr, "heli_plant_server: bad %s '%s' (expected %ld..%ld)\n", opt, s, lo, hi);
    return -1;
  }
  *out = v;
  return 0;
}

#ifdef HELI_TEST_HOOKS
static int parse_jump(const char *s) { /* TEST ONLY */
  char *end;
  O.jump_at = strtol(s, &end, 10);
  if (*end == ':') O.jump_counts = strtol(end + 1, &end, 10);
  if (*end || O.jump_at < 0) {
    fprintf(stderr, "heli_plant_server: bad --fault-jump-at '%s' (K[:DC])\n", s);
    return -1;
  }
  return 0;
}
#endif

/* the command line (heli_cli.h): this table is the getopt_long table and the --help text */
enum {
  OPT_PORT = 256,
  OPT_ONCE,
  OPT_WATCHDOG_PERIODS,
  OPT_REPORT,
#ifdef HELI_TEST_HOOKS /* TEST ONLY */
  OPT_DROP_EVERY,
  OPT_FAULT_JUMP_AT,
  OPT_STOP_ANSWERING_AT,
  OPT_DIE_AT,
#endif
};

static const heli_cli_option srv_cli_opts[] = {
    {"port", OPT_PORT, HELI_CLI_ARG, "P", "the UDP port on 127.0.0.1, 0..65535, 0 = any free port (default: rig.udp_port)",
     0},
    {"once", OPT_ONCE, HELI_CLI_FLAG, NULL,
     "exit (status 0) after the first run that took samples (a HELLO + BYE without samples, heli_rig's "
     "start-up probe, is not such a run)",
     0},
    {"watchdog-periods", OPT_WATCHDOG_PERIODS, HELI_CLI_ARG, "N",
     "SAFETY, like the Quanser card's watchdog: no valid VOLTS from the run's peer for N sample periods (at "
     "least " HELI_CLI_STR(HELI_SRV_WATCHDOG_MIN_S) " s) -> 0 V held and the run ends; 1.."
     HELI_CLI_STR(HELI_SRV_WATCHDOG_MAX) " (default " HELI_CLI_STR(HELI_SRV_WATCHDOG_DEFAULT) ")",
     0},
    {"report", OPT_REPORT, HELI_CLI_ARG, "FILE", "the server's record as JSON, rewritten at every run end and at exit "
     "(default: none)", 0},
#ifdef HELI_TEST_HOOKS /* TEST ONLY: compiled only with HELI_TEST_HOOKS (never the rig build) */
    {"drop-every", OPT_DROP_EVERY, HELI_CLI_ARG, "N", "do not answer every N-th SAMPLE (default 0: answer all)",
     HELI_CLI_TEST_HOOK},
    {"fault-jump-at", OPT_FAULT_JUMP_AT, HELI_CLI_ARG, "K[:DC]",
     "from sample K on, the pitch count reads DC counts more (default DC " HELI_CLI_STR(HELI_SRV_JUMP_DEFAULT) ")", HELI_CLI_TEST_HOOK},
    {"stop-answering-at", OPT_STOP_ANSWERING_AT, HELI_CLI_ARG, "K",
     "no reply to SAMPLE k >= K (an I/O timeout); VOLTS and BYE are still received", HELI_CLI_TEST_HOOK},
    {"die-at", OPT_DIE_AT, HELI_CLI_ARG, "K", "kill itself (SIGKILL) on SAMPLE K", HELI_CLI_TEST_HOOK},
#endif
};

static const heli_cli_spec srv_spec = {
    "heli_plant_server", "[OPTION]... CONFIG",
    "The simulated rig behind a UDP socket on 127.0.0.1 for heli_rig's udp backend (packets: "
    "harness/include/heli_io.h). CONFIG is a scenario file (plant parameters, initial state, rig.enc_*). "
    "Prints \"heli_plant_server: listening on 127.0.0.1:PORT\" on standard output when ready; SIGINT or "
    "SIGTERM ends it.",
    srv_cli_opts, (int)(sizeof srv_cli_opts / sizeof srv_cli_opts[0])};

/* One option (its value v) into O; 0, or -1 with the message printed. */
static int parse_option(int id, const char *v) {
  switch (id) {
    case OPT_ONCE: O.once = 1; return 0;
    case OPT_PORT: return parse_num("--port", v, 0, 65535, &O.port);
    case OPT_WATCHDOG_PERIODS: return parse_num("--watchdog-periods", v, 1, HELI_SRV_WATCHDOG_MAX, &O.wd_periods);
#ifdef HELI_TEST_HOOKS /* TEST ONLY */
    case OPT_DROP_EVERY: return parse_num("--drop-every", v, 0, 1000000000L, &O.drop_every);
    case OPT_STOP_ANSWERING_AT: return parse_num("--stop-answering-at", v, 0, 1000000000L, &O.mute_at);
    case OPT_DIE_AT: return parse_num("--die-at", v, 0, 1000000000L, &O.die_at);
    case OPT_FAULT_JUMP_AT: return parse_jump(v);
#endif
    case OPT_REPORT: O.report = v; return 0;
    default: /* an id in srv_cli_opts without a case: a programming error */
      fprintf(stderr, "heli_plant_server: internal error: option %d not handled\n", id);
      return -1;
  }
}

/* The command line into O. Returns -1 to go on, or the exit status (0 for --help). */
static int parse_args(int argc, char **argv) {
  heli_cli c;
  int id;
  memset(&O, 0, sizeof O);
  O.port = -1;
#ifdef HELI_TEST_HOOKS /* TEST ONLY */
  O.jump_at = O.mute_at = O.die_at = -1;
  O.jump_counts = HELI_SRV_JUMP_DEFAULT;
#endif
  O.wd_periods = HELI_SRV_WATCHDOG_DEFAULT;
  heli_cli_init(&c, &srv_spec, argc, argv);
  while ((id = heli_cli_next(&c)) != HELI_CLI_DONE) {
    if (id == HELI_CLI_EXIT) return c.status;
    if (id == HELI_CLI_OPERAND) {
      if (O.cfg) return heli_cli_usage_error(&c, "more than one CONFIG given ('%s', '%s')", O.cfg, c.arg);
      O.cfg = c.arg;
    } else if (parse_option(id, c.arg) != 0) {
      return HELI_EXIT_USAGE;
    }
  }
  if (!O.cfg) return heli_cli_usage_error(&c, "missing operand CONFIG");
  return -1;
}

/* --------------------------------------------------------------- report */

static cJSON *run_object(void) {
  char peer[64];
  cJSON *r = cJSON_CreateObject();
  if (!r) return NULL;
  snprintf(peer, sizeof peer, "%s:%u", inet_ntoa(run.peer.sin_addr), (unsigned)ntohs(run.peer.sin_port));
  heli_json_add_string(r, "peer", run.have_peer ? peer : NULL);
  heli_json_add_number(r, "period_s", run.period);
  heli_json_add_int(r, "substeps", (long)run.substeps);
  heli_json_add_int(r, "samples", run.samples);
  heli_json_add_int(r, "dropped", run.dropped);
  heli_json_add_int(r, "volts_packets", run.volts_pkts);
  heli_json_add_int(r, "from_other_senders", run.foreign);
  heli_json_add_int(r, "stale", run.stale);
  heli_json_add_string(r, "ended_by", run.ended_by);
  heli_json_add_numbers(r, "last_dac", run.last_dac, 2);
  heli_json_add_numbers(r, "applied_dac", run.applied, 2);
  heli_json_add_number(r, "watchdog_timeout_s", run.wd_timeout);
  cJSON_AddBoolToObject(r, "watchdog_fired", run.wd_fired);
  heli_json_add_number(r, "watchdog_fired_at_s", run.wd_fired ? run.wd_fired_at : NAN);
  heli_json_add_number(r, "watchdog_silence_s", run.wd_fired ? run.wd_silence : NAN);
  heli_json_add_number(r, "started_at_s", run.started_at);
  heli_json_add_number(r, "last_volts_at_s", run.last_volts_at);
  return r;
}

static void write_report(void) {
  char err[4400];
  cJSON *o, *r;
  if (!O.report) return;
  o = cJSON_CreateObject();
  if (!o) return;
  heli_json_add_int(o, "port", (long)port_bound);
  heli_json_add_int(o, "watchdog_periods", O.wd_periods);
  heli_json_add_number(o, "watchdog_min_s", HELI_SRV_WATCHDOG_MIN_S);
  heli_json_add_int(o, "runs", tot.runs);
  heli_json_add_int(o, "bad_packets", tot.bad);
  heli_json_add_int(o, "from_other_senders", tot.foreign);
  heli_json_add_int(o, "refused_hellos", tot.refused_hellos);
  heli_json_add_int(o, "stale_packets", tot.stale);
  heli_json_add_int(o, "watchdog_fired", tot.wd_fired);
  heli_json_add_number(o, "written_at_s", mono_s());
  r = run_object();
  if (r) cJSON_AddItemToObject(o, "last_run", r);
  else cJSON_AddNullToObject(o, "last_run");
  if (heli_json_write_file(O.report, o, err, sizeof err) != 0) fprintf(stderr, "heli_plant_server: %s\n", err);
  cJSON_Delete(o);
}

/* ------------------------------------------------------------------ runs */

static int same_peer(const struct sockaddr_in *a) {
  return run.have_peer && a->sin_addr.s_addr == run.peer.sin_addr.s_addr && a->sin_port == run.peer.sin_port;
}

static void end_run(const char *why) {
  run.running = 0;
  run.ended_by = why;
  fprintf(stderr,
          "heli_plant_server: run ended (%s): %ld samples (%ld dropped), %ld volts packets, %ld bad, "
          "%ld from other senders ignored, applied DAC volts %g %g, last DAC volts %g %g\n",
          why, run.samples, run.dropped, run.volts_pkts, tot.bad, run.foreign, run.applied[0], run.applied[1],
          run.last_dac[0], run.last_dac[1]);
  write_report();
  if (O.once && run.samples > 0) stop_flag = 1;
}

/* SAFETY: the plant-side watchdog: no valid VOLTS for its timeout -> 0 V, the run ends. */
static void watchdog_fire(double now) {
  static const double zero[2] = {0.0, 0.0};
  heli_plant_model_set_dac(&plant, zero);
  run.applied[0] = run.applied[1] = 0.0;
  run.wd_fired = 1;
  run.wd_fired_at = now;
  run.wd_silence = now - run.last_volts_at;
  tot.wd_fired++;
  fprintf(stderr,
          "heli_plant_server: WATCHDOG: no valid VOLTS for %.2f ms (timeout %.2f ms: %ld periods of %g s, at "
          "least %g ms): applied volts set to 0 V\n",
          run.wd_silence * 1e3, run.wd_timeout * 1e3, O.wd_periods, run.period, HELI_SRV_WATCHDOG_MIN_S * 1e3);
  end_run("watchdog");
}

/* ms until the watchdog is due (-1: not armed); fires it when due. */
static int watchdog_poll_ms(void) {
  double now, left;
  if (!run.running) return -1;
  now = mono_s();
  left = run.last_volts_at + run.wd_timeout - now;
  if (left <= 0.0) {
    watchdog_fire(now);
    return -1;
  }
  return (int)ceil(left * 1e3);
}

/* A HELLO within bounds starts a run bound to its sender. 0: reply, -1: no reply. */
static int on_hello(const heli_packet *p, const struct sockaddr_in *from) {
  double T = p->u.hello.period;
  unsigned n = p->u.hello.substeps;
  if (!(T >= HELI_SRV_MIN_PERIOD && T <= 1.0) || n < 1u || n > HELI_SRV_MAX_SUBSTEPS) { /* SAFETY: bounded cost */
    tot.refused_hellos++;
    fprintf(stderr, "heli_plant_server: HELLO refused: period %g s, %u substeps (allowed: %g..1 s, 1..%u)\n", T, n,
            HELI_SRV_MIN_PERIOD, HELI_SRV_MAX_SUBSTEPS);
    return -1;
  }
  if (heli_plant_model_init(&plant, sc.x0, sc.pp_true, T, (int)n, &enc) != 0) {
    tot.bad++;
    return -1;
  }
  if (run.running) end_run("hello"); /* the same peer started over */
  memset(&run, 0, sizeof run);
  run.running = run.have_peer = 1;
  run.peer = *from;
  run.period = T;
  run.substeps = n;
  run.wd_timeout = fmax((double)O.wd_periods * T, HELI_SRV_WATCHDOG_MIN_S);
  run.started_at = run.last_volts_at = mono_s(); /* the watchdog runs from the HELLO */
  tot.runs++;
  return 0;
}

/* 0: reply with the plant's counts, -1: no reply. */
static int on_sample(const heli_packet *p) {
  long k = (long)p->u.sample.k, max_adv = HELI_SRV_MAX_STEPS / (long)run.substeps;
  run.samples++;
#ifdef HELI_TEST_HOOKS /* TEST ONLY */
  if (O.die_at >= 0 && k >= O.die_at) { /* TEST HOOK: a plant process that dies */
    fprintf(stderr, "heli_plant_server: TEST HOOK --die-at: killing myself at sample %ld\n", k);
    raise(SIGKILL);
  }
  if ((O.mute_at >= 0 && k >= O.mute_at) || (O.drop_every > 0 && run.samples % O.drop_every == 0)) {
    run.dropped++; /* TEST HOOKS: stops answering (I/O timeout), lost replies */
    return -1;
  }
#endif
  if (max_adv > HELI_PKT_MAX_ADVANCE) max_adv = HELI_PKT_MAX_ADVANCE;
  if (heli_plant_model_advance_to(&plant, k, max_adv) != 0) { /* SAFETY: at most HELI_SRV_MAX_STEPS sub-steps */
    fprintf(stderr, "heli_plant_server: plant integration failed at sample %ld\n", plant.k);
    return -1; /* no reply: the client counts it lost and stops */
  }
  return 0;
}

static void count_stale(void) {
  run.stale++;
  tot.stale++;
}

static void on_volts(const heli_packet *p) {
  run.last_dac[0] = p->u.volts.dac[0];
  run.last_dac[1] = p->u.volts.dac[1];
  if (!run.running) { /* after the watchdog: recorded, not applied */
    count_stale();
    return;
  }
  heli_plant_model_set_dac(&plant, p->u.volts.dac);
  run.applied[0] = p->u.volts.dac[0];
  run.applied[1] = p->u.volts.dac[1];
  run.last_volts_at = mono_s(); /* SAFETY: the watchdog is reloaded by valid VOLTS only */
  run.volts_pkts++;
}

static void reply_counts(const heli_packet *p, const struct sockaddr_in *to) {
  unsigned char out[HELI_PKT_SIZE];
  heli_packet r;
  memset(&r, 0, sizeof r);
  r.type = HELI_PKT_COUNTS;
  r.seq = p->seq;
  heli_plant_model_counts(&plant, r.u.counts.count);
#ifdef HELI_TEST_HOOKS /* TEST ONLY */
  if (O.jump_at >= 0 && plant.k >= O.jump_at) { /* TEST HOOK: encoder jump, saturated to the int32 range */
    long long c = (long long)r.u.counts.count[0] + O.jump_counts;
    if (c > INT32_MAX) c = INT32_MAX;
    if (c < INT32_MIN) c = INT32_MIN;
    r.u.counts.count[0] = (int32_t)c;
  }
#endif
  r.u.counts.k = plant.k;
  heli_packet_encode(&r, out);
  if (sendto(sock, out, sizeof out, 0, (const struct sockaddr *)to, sizeof *to) < 0)
    fprintf(stderr, "heli_plant_server: sendto: %s\n", strerror(errno));
}

static void on_packet(const unsigned char *buf, size_t n, const struct sockaddr_in *from) {
  heli_packet p;
  int reply = -1;
  if (heli_packet_decode(buf, n, &p) != HELI_PKT_OK) {
    tot.bad++;
    return;
  }
  if (run.running && !same_peer(from)) { /* SAFETY: the run belongs to its HELLO's sender */
    run.foreign++;
    tot.foreign++;
    return;
  }
  switch (p.type) {
    case HELI_PKT_HELLO: reply = on_hello(&p, from); break;
    case HELI_PKT_SAMPLE:
      if (run.running) reply = on_sample(&p);
      else if (same_peer(from)) count_stale(); /* the run ended (watchdog): no reply */
      else tot.bad++;
      break;
    case HELI_PKT_VOLTS:
      if (same_peer(from)) on_volts(&p);
      else tot.bad++;
      break;
    case HELI_PKT_BYE:
      if (run.running) end_run("bye");
      break;
    default: tot.bad++; break;
  }
  if (reply == 0) reply_counts(&p, from);
}

/* ------------------------------------------------------------------ main */

static int setup(void) {
  char err[512];
  struct sockaddr_in a;
  socklen_t alen = sizeof a;
  if (heli_scenario_load(O.cfg, &sc, err, sizeof err) != 0) {
    fprintf(stderr, "heli_plant_server: %s\n", err);
    return HELI_EXIT_USAGE;
  }
  if (heli_encoder_cfg_init(&enc, sc.rig.enc_counts_p, sc.rig.enc_sign_p, sc.rig.theta_rest, sc.rig.enc_counts_y,
                            sc.rig.enc_sign_y) != 0) {
    fprintf(stderr, "heli_plant_server: rig.enc_*: unusable encoder configuration (sign must be +1 or -1)\n");
    return HELI_EXIT_USAGE;
  }
  if (O.port < 0) O.port = sc.rig.udp_port;
  sock = socket(AF_INET, SOCK_DGRAM, 0);
  memset(&a, 0, sizeof a);
  a.sin_family = AF_INET;
  a.sin_port = htons((uint16_t)O.port);
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK); /* loopback only */
  if (sock < 0 || bind(sock, (struct sockaddr *)&a, sizeof a) != 0 ||
      getsockname(sock, (struct sockaddr *)&a, &alen) != 0) {
    fprintf(stderr, "heli_plant_server: bind 127.0.0.1:%ld: %s\n", O.port, strerror(errno));
    return HELI_EXIT_FAILURE;
  }
  port_bound = (unsigned)ntohs(a.sin_port);
  return HELI_EXIT_OK;
}

static void install_signals(void) {
  struct sigaction sa;
  int fd;
  memset(&sa, 0, sizeof sa);
  sa.sa_handler = on_signal; /* no SA_RESTART: poll returns EINTR */
  sigaction(SIGINT, &sa, NULL);
  sigaction(SIGTERM, &sa, NULL);
  sa.sa_handler = SIG_IGN;
  sigaction(SIGPIPE, &sa, NULL);
  do { /* fds 0..2 stay taken, so that the socket never becomes "stderr" */
    fd = open("/dev/null", O_RDWR);
  } while (fd >= 0 && fd <= 2);
  if (fd > 2) close(fd);
}

static int serve(void) {
  while (!stop_flag) {
    unsigned char buf[64];
    struct sockaddr_in from;
    socklen_t flen = sizeof from;
    struct pollfd pfd;
    ssize_t n;
    int rc;
    pfd.fd = sock;
    pfd.events = POLLIN;
    pfd.revents = 0;
    rc = poll(&pfd, 1, watchdog_poll_ms());
    if (rc < 0 && errno == EINTR) continue;
    if (rc < 0) {
      fprintf(stderr, "heli_plant_server: poll: %s\n", strerror(errno));
      return HELI_EXIT_FAILURE;
    }
    (void)watchdog_poll_ms(); /* a packet after the deadline comes after the watchdog */
    if (rc == 0) continue;
    n = recvfrom(sock, buf, sizeof buf, 0, (struct sockaddr *)&from, &flen);
    if (n < 0 && (errno == EINTR || errno == EAGAIN)) continue;
    if (n < 0) {
      fprintf(stderr, "heli_plant_server: recvfrom: %s\n", strerror(errno));
      return HELI_EXIT_FAILURE;
    }
    if (flen != sizeof from || from.sin_family != AF_INET) continue;
    on_packet(buf, (size_t)n, &from);
  }
  return 0;
}

int main(int argc, char **argv) {
  int rc;
  install_signals();
  if ((rc = parse_args(argc, argv)) >= 0) return rc;
  if ((rc = setup()) != 0) return rc;
  printf("heli_plant_server: listening on 127.0.0.1:%u\n", port_bound);
  fflush(stdout);
  rc = serve();
  if (run.running) {
    run.running = 0;
    run.ended_by = "exit";
  }
  write_report();
  fprintf(stderr,
          "heli_plant_server: exit: %ld runs, %ld bad, %ld from other senders ignored, %ld refused HELLOs, "
          "watchdog fired %ld times, last DAC volts %g %g (%ld volts packets)\n",
          tot.runs, tot.bad, tot.foreign, tot.refused_hellos, tot.wd_fired, run.last_dac[0], run.last_dac[1],
          run.volts_pkts);
  close(sock);
  return rc;
}
