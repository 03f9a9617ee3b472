/*
 * libFuzzer target: the UDP packet decoder heli_packet_decode
 * (harness/src/rig/packet.c), which reads every datagram the rig loop and the
 * plant server receive (outside input).
 *
 * Properties beyond "no sanitizer report": an accepted packet satisfies the
 * documented value checks (finite volts, period in (0, 1], 1..10000
 * substeps, k >= 0), and encode(decode(b)) decodes to the same packet.
 */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "heli_io.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

static void fail(const char *what) {
  fprintf(stderr, "fuzz_packet: %s\n", what);
  abort();
}

static int same(const heli_packet *a, const heli_packet *b) {
  if (a->type != b->type || a->seq != b->seq) return 0;
  switch (a->type) {
    case HELI_PKT_HELLO:
      return memcmp(&a->u.hello.period, &b->u.hello.period, sizeof(double)) == 0 &&
             a->u.hello.substeps == b->u.hello.substeps;
    case HELI_PKT_SAMPLE: return a->u.sample.k == b->u.sample.k;
    case HELI_PKT_VOLTS: return memcmp(a->u.volts.dac, b->u.volts.dac, sizeof a->u.volts.dac) == 0;
    case HELI_PKT_COUNTS:
      return a->u.counts.count[0] == b->u.counts.count[0] && a->u.counts.count[1] == b->u.counts.count[1] &&
             a->u.counts.k == b->u.counts.k;
    default: return 1;
  }
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
  heli_packet p, q;
  unsigned char buf[HELI_PKT_SIZE];
  unsigned char *copy = malloc(size ? size : 1); /* exact size: ASan sees overreads */
  int rc;
  if (!copy) return 0;
  if (size) memcpy(copy, data, size);
  rc = heli_packet_decode(copy, size, &p);
  if (rc != HELI_PKT_OK) {
    if (rc > 0 || heli_packet_strerror(rc) == NULL) fail("bad error code");
    free(copy);
    return 0;
  }
  if (size != HELI_PKT_SIZE) fail("accepted a packet of the wrong size");
  switch (p.type) {
    case HELI_PKT_HELLO:
      if (!(isfinite(p.u.hello.period) && p.u.hello.period > 0.0 && p.u.hello.period <= 1.0)) fail("hello period");
      if (p.u.hello.substeps < 1u || p.u.hello.substeps > 10000u) fail("hello substeps");
      break;
    case HELI_PKT_SAMPLE:
      if (p.u.sample.k < 0) fail("sample k < 0");
      break;
    case HELI_PKT_VOLTS:
      if (!isfinite(p.u.volts.dac[0]) || !isfinite(p.u.volts.dac[1])) fail("non-finite volts");
      break;
    case HELI_PKT_COUNTS:
      if (p.u.counts.k < 0) fail("counts k < 0");
      break;
    case HELI_PKT_BYE: break;
    default: fail("accepted an unknown type");
  }
  if (heli_packet_encode(&p, buf) != HELI_PKT_SIZE) fail("encode size");
  if (heli_packet_decode(buf, sizeof buf, &q) != HELI_PKT_OK) fail("re-encoded packet rejected");
  if (!same(&p, &q)) fail("decode(encode(p)) != p");
  free(copy);
  return 0;
}
