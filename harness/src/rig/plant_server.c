/*
 * heli_plant_server: the simulated rig behind a UDP socket on 127.0.0.1, for
 * the rig loop's udp backend (packet format: harness/include/heli_io.h).
 *
 *   heli_plant_server CONFIG [--port P] [--once] [--drop-every N]
 *
 * CONFIG is a scenario file (plant parameters, initial state, rig.enc_*).
 * --port P      UDP port (default rig.udp_port; 0 = any free port).
 * --once        exit after the first run (BYE), exit code 0.
 * --drop-every N  test hook: do not answer every N-th SAMPLE (lost replies).
 * Fault hooks (issue 5; TEST HOOKS, never for the rig), K is a sample index:
 * --fault-jump-at K[:DC]   from sample K on, the pitch count reads DC counts
 *                          more (default 200 = 17.6 deg: more than the rig
 *                          can move in one period; the loop must stop).
 * --stop-answering-at K    no reply to SAMPLE k >= K (an I/O timeout); VOLTS
 *                          and BYE are still received and recorded.
 * --die-at K               the server kills itself (SIGKILL) on SAMPLE K: a
 *                          plant process that dies at a known period.
 * At every BYE and at exit it prints the last DAC volts it received
 * ("last DAC volts P Y"): the backend's record of the final write.
 * Prints "heli_plant_server: listening on 127.0.0.1:PORT" on stdout when ready.
 * SIGINT/SIGTERM: exit 0.
 */
#define _POSIX_C_SOURCE 200809L
#include <arpa/inet.h>
#include <errno.h>
#include <stdint.h>
#include <netinet/in.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <unistd.h>

#include "heli_io.h"
#include "heli_plant_model.h"
#include "heli_scenario.h"

static volatile sig_atomic_t stop_flag = 0;
static void on_signal(int sig) {
  (void)sig;
  stop_flag = 1;
}

static heli_scenario sc;
static heli_plant_model plant;

static void usage(void) {
  fprintf(stderr, "usage: heli_plant_server CONFIG [--port P] [--once] [--drop-every N]\n"
                  "       [--fault-jump-at K[:DC]] [--stop-answering-at K] [--die-at K]   (test hooks)\n");
}

int main(int argc, char **argv) {
  char err[512];
  const char *cfg = NULL;
  long port = -1, drop_every = 0, jump_at = -1, jump_counts = 200, mute_at = -1, die_at = -1;
  int once = 0, i, fd, running = 0;
  long samples = 0, volts_pkts = 0, bad = 0, dropped = 0;
  double last_dac[2] = {0.0, 0.0};
  struct sockaddr_in a;
  socklen_t alen = sizeof a;
  heli_encoder_cfg enc;
  struct sigaction sa;

  for (i = 1; i < argc; ++i) {
    if (!strcmp(argv[i], "--port") && i + 1 < argc) {
      char *end;
      port = strtol(argv[++i], &end, 10);
      if (*end || port < 0 || port > 65535) {
        fprintf(stderr, "heli_plant_server: bad --port '%s'\n", argv[i]);
        return 2;
      }
    } else if (!strcmp(argv[i], "--once")) {
      once = 1;
    } else if (!strcmp(argv[i], "--drop-every") && i + 1 < argc) {
      char *end;
      drop_every = strtol(argv[++i], &end, 10);
      if (*end || drop_every < 0) {
        fprintf(stderr, "heli_plant_server: bad --drop-every '%s'\n", argv[i]);
        return 2;
      }
    } else if (!strcmp(argv[i], "--fault-jump-at") && i + 1 < argc) {
      char *end;
      jump_at = strtol(argv[++i], &end, 10);
      if (*end == ':') jump_counts = strtol(end + 1, &end, 10);
      if (*end || jump_at < 0) {
        fprintf(stderr, "heli_plant_server: bad --fault-jump-at '%s' (K[:DC])\n", argv[i]);
        return 2;
      }
    } else if ((!strcmp(argv[i], "--stop-answering-at") || !strcmp(argv[i], "--die-at")) && i + 1 < argc) {
      char *end;
      long v = strtol(argv[i + 1], &end, 10);
      if (*end || v < 0) {
        fprintf(stderr, "heli_plant_server: bad %s '%s'\n", argv[i], argv[i + 1]);
        return 2;
      }
      if (!strcmp(argv[i], "--die-at")) die_at = v;
      else mute_at = v;
      ++i;
    } else if (argv[i][0] == '-' || cfg) {
      usage();
      return 2;
    } else {
      cfg = argv[i];
    }
  }
  if (!cfg) {
    usage();
    return 2;
  }
  if (heli_scenario_load(cfg, &sc, err, sizeof err) != 0) {
    fprintf(stderr, "heli_plant_server: %s\n", err);
    return 2;
  }
  if (heli_encoder_cfg_init(&enc, sc.rig.enc_counts_p, sc.rig.enc_sign_p, sc.rig.theta_rest, sc.rig.enc_counts_y,
                            sc.rig.enc_sign_y) != 0) {
    fprintf(stderr, "heli_plant_server: rig.enc_*: unusable encoder configuration (sign must be +1 or -1)\n");
    return 2;
  }
  if (port < 0) port = sc.rig.udp_port;

  memset(&sa, 0, sizeof sa);
  sa.sa_handler = on_signal; /* no SA_RESTART: recv returns EINTR */
  sigaction(SIGINT, &sa, NULL);
  sigaction(SIGTERM, &sa, NULL);

  fd = socket(AF_INET, SOCK_DGRAM, 0);
  memset(&a, 0, sizeof a);
  a.sin_family = AF_INET;
  a.sin_port = htons((uint16_t)port);
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK); /* loopback only */
  if (fd < 0 || bind(fd, (struct sockaddr *)&a, sizeof a) != 0 ||
      getsockname(fd, (struct sockaddr *)&a, &alen) != 0) {
    fprintf(stderr, "heli_plant_server: bind 127.0.0.1:%ld: %s\n", port, strerror(errno));
    return 1;
  }
  printf("heli_plant_server: listening on 127.0.0.1:%u\n", (unsigned)ntohs(a.sin_port));
  fflush(stdout);

  while (!stop_flag) {
    unsigned char buf[64], out[HELI_PKT_SIZE];
    struct sockaddr_in from;
    socklen_t flen = sizeof from;
    heli_packet p, r;
    ssize_t n = recvfrom(fd, buf, sizeof buf, 0, (struct sockaddr *)&from, &flen);
    int rc;
    if (n < 0) {
      if (errno == EINTR) continue;
      fprintf(stderr, "heli_plant_server: recvfrom: %s\n", strerror(errno));
      return 1;
    }
    rc = heli_packet_decode(buf, (size_t)n, &p);
    if (rc != HELI_PKT_OK) {
      bad++;
      continue;
    }
    memset(&r, 0, sizeof r);
    r.type = HELI_PKT_COUNTS;
    r.seq = p.seq;
    switch (p.type) {
      case HELI_PKT_HELLO:
        if (heli_plant_model_init(&plant, sc.x0, sc.pp, p.u.hello.period, (int)p.u.hello.substeps, &enc) != 0) {
          bad++;
          continue;
        }
        running = 1;
        samples = volts_pkts = dropped = 0;
        last_dac[0] = last_dac[1] = 0.0;
        break;
      case HELI_PKT_SAMPLE:
        if (!running) {
          bad++;
          continue;
        }
        samples++;
        if (die_at >= 0 && p.u.sample.k >= die_at) { /* TEST HOOK: a plant process that dies */
          fprintf(stderr, "heli_plant_server: TEST HOOK --die-at: killing myself at sample %ld\n",
                  (long)p.u.sample.k);
          raise(SIGKILL);
        }
        if (mute_at >= 0 && p.u.sample.k >= mute_at) { /* TEST HOOK: stops answering (I/O timeout) */
          dropped++;
          continue;
        }
        if (drop_every > 0 && samples % drop_every == 0) {
          dropped++;
          continue;
        }
        if (heli_plant_model_advance_to(&plant, (long)p.u.sample.k, HELI_PKT_MAX_ADVANCE) != 0) {
          fprintf(stderr, "heli_plant_server: plant integration failed at sample %ld\n", plant.k);
          continue; /* no reply: the client counts it lost and stops */
        }
        break;
      case HELI_PKT_VOLTS:
        if (running) heli_plant_model_set_dac(&plant, p.u.volts.dac);
        last_dac[0] = p.u.volts.dac[0];
        last_dac[1] = p.u.volts.dac[1];
        volts_pkts++;
        continue;
      case HELI_PKT_BYE:
        fprintf(stderr,
                "heli_plant_server: run ended: %ld samples (%ld dropped), %ld volts packets, %ld bad, "
                "last DAC volts %g %g\n",
                samples, dropped, volts_pkts, bad, last_dac[0], last_dac[1]);
        running = 0;
        if (once) stop_flag = 1;
        continue;
      default: bad++; continue;
    }
    heli_plant_model_counts(&plant, r.u.counts.count);
    if (jump_at >= 0 && plant.k >= jump_at) { /* TEST HOOK: encoder jump, saturated to the int32 range */
      long long c = (long long)r.u.counts.count[0] + jump_counts;
      if (c > INT32_MAX) c = INT32_MAX;
      if (c < INT32_MIN) c = INT32_MIN;
      r.u.counts.count[0] = (int32_t)c;
    }
    r.u.counts.k = plant.k;
    heli_packet_encode(&r, out);
    if (sendto(fd, out, sizeof out, 0, (struct sockaddr *)&from, flen) < 0)
      fprintf(stderr, "heli_plant_server: sendto: %s\n", strerror(errno));
  }
  fprintf(stderr, "heli_plant_server: exit: last DAC volts %g %g (%ld volts packets)\n", last_dac[0], last_dac[1],
          volts_pkts);
  close(fd);
  return 0;
}
