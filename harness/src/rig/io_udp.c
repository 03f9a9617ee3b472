/* udp backend: the plant in heli_plant_server over loopback (format: heli_io.h).
 *
 * open:  socket connect()ed to the server (the kernel drops datagrams from
 *        any other sender), then a probe: HELLO -> COUNTS (k = 0) -> BYE. The
 *        server answered and runs the same generated code; it is released
 *        again (heli_rig's gain check runs next and may take seconds).
 * start: the run's HELLO -> COUNTS (k = 0): the server binds the run to us and
 *        arms its watchdog; the loop's first SAMPLE follows at once.
 * SAFETY: every COUNTS must carry the requested sample index k. */
#define _POSIX_C_SOURCE 200809L
#include <arpa/inet.h>
#include <errno.h>
#include <netinet/in.h>
#include <poll.h>
#include <stdio.h>
#include <string.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>

#include "heli_io.h"

typedef struct {
  int fd;
  uint32_t seq;
  int timeout_ms_total; /* budget of one read, ms (rounded up) */
  double timeout_s;
  int max_lost;
  long lost_streak;
  int32_t last_counts[2];
  int have_counts;
  const volatile sig_atomic_t *stop; /* start-up waits give up when set */
} udp_ctx;

static udp_ctx udp; /* static: no allocation */

static double mono_s(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* 0 on success, else the errno of the failed send (EIO for a short write). */
static int send_pkt(heli_io *io, const heli_packet *p) {
  unsigned char buf[HELI_PKT_SIZE];
  ssize_t n;
  int err;
  heli_packet_encode(p, buf);
  n = send(udp.fd, buf, sizeof buf, 0);
  if (n == (ssize_t)sizeof buf) return 0;
  err = n < 0 ? errno : EIO;
  snprintf(io->msg, sizeof io->msg, "udp: send: %s", strerror(err));
  return err;
}

/* Check one decoded reply against the request (seq, k). 1: it is the reply,
 * 0: another packet (counted), -1: the reply, but a protocol violation. */
static int match_reply(heli_io *io, const heli_packet *p, uint32_t seq, long want_k) {
  int d;
  if (p->type != HELI_PKT_COUNTS) {
    io->stats.out_of_seq++;
    return 0;
  }
  d = (int)(int32_t)(p->seq - seq);
  if (d < 0) {
    io->stats.late++;
    return 0;
  }
  if (d > 0) {
    io->stats.out_of_seq++;
    return 0;
  }
  if (p->u.counts.k != (int64_t)want_k) { /* SAFETY: not the sample we asked for */
    io->stats.bad++;
    snprintf(io->msg, sizeof io->msg,
             "udp: protocol error: the reply to sample %ld carries sample index %lld (a plant server that "
             "skipped samples, restarted, or is not the plant of this run)",
             want_k, (long long)p->u.counts.k);
    return -1;
  }
  return 1;
}

static int stopping(int interruptible) { return interruptible && udp.stop && *udp.stop; }

/* Wait for COUNTS with sequence seq and sample index want_k until the
 * timeout. 1: got it, 0: lost (timeout or refused), -1: socket or protocol
 * error, -2: interruptible and a stop signal arrived. Other packets are counted. */
static int await_counts(heli_io *io, uint32_t seq, long want_k, int32_t counts[2], int interruptible) {
  double deadline = mono_s() + udp.timeout_s;
  for (;;) {
    unsigned char buf[64];
    struct pollfd pfd;
    heli_packet p;
    ssize_t n;
    int ms, rc;
    double left = deadline - mono_s();
    if (stopping(interruptible)) return -2;
    if (left <= 0.0) return 0;
    ms = (int)(left * 1000.0) + 1;
    pfd.fd = udp.fd;
    pfd.events = POLLIN;
    pfd.revents = 0;
    rc = poll(&pfd, 1, ms);
    if (rc < 0) {
      if (errno == EINTR) continue; /* signal: in the loop, the flag is checked after the read */
      snprintf(io->msg, sizeof io->msg, "udp: poll: %s", strerror(errno));
      return -1;
    }
    if (rc == 0) return 0;
    n = recv(udp.fd, buf, sizeof buf, 0);
    if (n < 0) {
      if (errno == EINTR || errno == EAGAIN) continue;
      if (errno == ECONNREFUSED) return 0; /* peer gone: counted as lost */
      snprintf(io->msg, sizeof io->msg, "udp: recv: %s", strerror(errno));
      return -1;
    }
    if (heli_packet_decode(buf, (size_t)n, &p) != HELI_PKT_OK) {
      io->stats.bad++;
      continue;
    }
    rc = match_reply(io, &p, seq, want_k);
    if (rc == 0) continue;
    if (rc < 0) return -1;
    counts[0] = p.u.counts.count[0];
    counts[1] = p.u.counts.count[1];
    return 1;
  }
}

static void send_simple(heli_io *io, int type) {
  heli_packet p;
  memset(&p, 0, sizeof p);
  p.type = (uint16_t)type;
  p.seq = udp.seq;
  (void)send_pkt(io, &p);
}

/* HELLO handshake: a few attempts with a longer (start-up) timeout, given up
 * on a stop signal. HELI_IO_OK, or HELI_IO_ERR_OPEN with io->msg. */
static int hello(heli_io *io, const heli_io_config *cfg) {
  heli_packet p;
  int32_t c[2];
  int rc = 0, attempt;
  for (attempt = 0; attempt < 20 && !stopping(1); ++attempt) {
    double saved = udp.timeout_s;
    memset(&p, 0, sizeof p);
    p.type = HELI_PKT_HELLO;
    p.seq = udp.seq;
    p.u.hello.period = cfg->period;
    p.u.hello.substeps = (uint32_t)cfg->sim_substeps;
    rc = send_pkt(io, &p);
    if (rc != 0 && rc != ECONNREFUSED) return HELI_IO_ERR_OPEN;
    udp.timeout_s = 0.1;
    rc = await_counts(io, udp.seq, 0, c, 1);
    udp.timeout_s = saved;
    udp.seq++;
    if (rc == 1) {
      udp.last_counts[0] = c[0];
      udp.last_counts[1] = c[1];
      udp.have_counts = 1;
      return HELI_IO_OK;
    }
    if (rc == -1) return HELI_IO_ERR_OPEN; /* io->msg names it */
  }
  if (stopping(1)) snprintf(io->msg, sizeof io->msg, "udp: HELLO interrupted by a stop signal");
  else
    snprintf(io->msg, sizeof io->msg,
             "udp: no plant server answered on 127.0.0.1:%d (none running, busy with another client, or it "
             "refused the HELLO: see its output)", cfg->udp_port);
  return HELI_IO_ERR_OPEN;
}

static int udp_open(heli_io *io, const heli_io_config *cfg) {
  struct sockaddr_in a;
  int rc;
  memset(&udp, 0, sizeof udp);
  udp.fd = -1;
  if (cfg->udp_port < 1 || cfg->udp_port > 65535 || !(cfg->udp_timeout_s > 0.0) || cfg->udp_max_lost < 1) {
    snprintf(io->msg, sizeof io->msg, "udp: bad configuration (port %d, timeout %g s, max_lost %d)",
             cfg->udp_port, cfg->udp_timeout_s, cfg->udp_max_lost);
    return HELI_IO_ERR_CONFIG;
  }
  memset(&a, 0, sizeof a);
  a.sin_family = AF_INET;
  a.sin_port = htons((uint16_t)cfg->udp_port);
  /* loopback only, by design */
  if (inet_pton(AF_INET, cfg->udp_host ? cfg->udp_host : "127.0.0.1", &a.sin_addr) != 1 ||
      (ntohl(a.sin_addr.s_addr) >> 24) != 127u) {
    snprintf(io->msg, sizeof io->msg, "udp: host must be a loopback address (127.x.x.x)");
    return HELI_IO_ERR_CONFIG;
  }
  udp.fd = socket(AF_INET, SOCK_DGRAM, 0);
  if (udp.fd < 0 || connect(udp.fd, (struct sockaddr *)&a, sizeof a) != 0) {
    snprintf(io->msg, sizeof io->msg, "udp: socket/connect: %s", strerror(errno));
    if (udp.fd >= 0) close(udp.fd);
    udp.fd = -1;
    return HELI_IO_ERR_OPEN;
  }
  udp.timeout_s = cfg->udp_timeout_s;
  udp.max_lost = cfg->udp_max_lost;
  udp.stop = cfg->stop;
  io->ctx = &udp;
  rc = hello(io, cfg); /* the probe: the server is there and runs our generated code */
  if (rc == HELI_IO_OK) {
    send_simple(io, HELI_PKT_BYE); /* release it until start */
    return HELI_IO_OK;
  }
  close(udp.fd);
  udp.fd = -1;
  return rc;
}

/* The run's HELLO (server bound to us, watchdog armed); on failure 0 V and close. */
static int udp_start(heli_io *io, const heli_io_config *cfg) {
  int rc = hello(io, cfg);
  if (rc == HELI_IO_OK) return HELI_IO_OK;
  if (udp.fd >= 0) close(udp.fd); /* nothing was written yet: the server holds 0 V since the HELLO */
  udp.fd = -1;
  io->ctx = NULL;
  return rc;
}

static int udp_read(heli_io *io, long k, int32_t counts[2]) {
  heli_packet p;
  int rc;
  memset(&p, 0, sizeof p);
  p.type = HELI_PKT_SAMPLE;
  p.seq = udp.seq;
  p.u.sample.k = k;
  rc = send_pkt(io, &p);
  if (rc != 0) {
    if (rc != ECONNREFUSED) return HELI_IO_ERR_READ;
    rc = 0; /* ECONNREFUSED from an earlier datagram: peer gone, count as lost */
  } else {
    rc = await_counts(io, udp.seq, k, counts, 0);
    if (rc < 0) return HELI_IO_ERR_READ;
  }
  udp.seq++;
  if (rc == 1) {
    udp.lost_streak = 0;
    udp.last_counts[0] = counts[0];
    udp.last_counts[1] = counts[1];
    return HELI_IO_OK;
  }
  /* lost: hold the previous counts */
  io->stats.lost++;
  udp.lost_streak++;
  if (udp.lost_streak > io->stats.lost_streak_max) io->stats.lost_streak_max = udp.lost_streak;
  counts[0] = udp.last_counts[0];
  counts[1] = udp.last_counts[1];
  if (udp.lost_streak >= udp.max_lost) {
    /* SAFETY: the plant is not answering: stop */
    snprintf(io->msg, sizeof io->msg, "udp: %ld replies lost in a row (rig.udp_max_lost = %d)", udp.lost_streak,
             udp.max_lost);
    return HELI_IO_ERR_LOST;
  }
  return HELI_IO_OK;
}

static int udp_write(heli_io *io, const double dac[2]) {
  heli_packet p;
  int rc;
  memset(&p, 0, sizeof p);
  p.type = HELI_PKT_VOLTS;
  p.seq = udp.seq;
  p.u.volts.dac[0] = dac[0];
  p.u.volts.dac[1] = dac[1];
  rc = send_pkt(io, &p);
  if (rc == 0 || rc == ECONNREFUSED) return HELI_IO_OK; /* refused: peer gone, the next read counts it lost */
  return HELI_IO_ERR_WRITE;
}

static int udp_safe_stop(heli_io *io) {
  static const double zero[2] = {0.0, 0.0};
  /* SAFETY: 0 V, sent twice: a pending ECONNREFUSED swallows a send */
  int rc = udp_write(io, zero);
  int rc2 = udp_write(io, zero);
  if (rc == HELI_IO_OK) rc = rc2;
  send_simple(io, HELI_PKT_BYE);
  return rc;
}

static void udp_close(heli_io *io) {
  if (udp.fd >= 0) close(udp.fd);
  udp.fd = -1;
  io->ctx = NULL;
}

const heli_io_ops heli_io_udp_ops = {"udp", 0, udp_open, udp_read, udp_write, udp_safe_stop, udp_close, udp_start};
