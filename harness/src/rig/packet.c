/* UDP packet encoder/decoder (format in heli_io.h). Pure: no I/O, no state,
 * explicit little-endian byte order, safe on any input (fuzz target). */
#include <math.h>
#include <string.h>

#include "heli_io.h"
#include "heli_layout.h"

static void put_u16(unsigned char *b, uint16_t v) {
  b[0] = (unsigned char)(v & 0xFFu);
  b[1] = (unsigned char)(v >> 8);
}
static void put_u32(unsigned char *b, uint32_t v) {
  int i;
  for (i = 0; i < 4; ++i) b[i] = (unsigned char)((v >> (8 * i)) & 0xFFu);
}
static void put_u64(unsigned char *b, uint64_t v) {
  int i;
  for (i = 0; i < 8; ++i) b[i] = (unsigned char)((v >> (8 * i)) & 0xFFu);
}
static void put_f64(unsigned char *b, double d) {
  uint64_t v;
  memcpy(&v, &d, sizeof v);
  put_u64(b, v);
}
static uint16_t get_u16(const unsigned char *b) { return (uint16_t)(b[0] | (b[1] << 8)); }
static uint32_t get_u32(const unsigned char *b) {
  uint32_t v = 0;
  int i;
  for (i = 3; i >= 0; --i) v = (v << 8) | b[i];
  return v;
}
static uint64_t get_u64(const unsigned char *b) {
  uint64_t v = 0;
  int i;
  for (i = 7; i >= 0; --i) v = (v << 8) | b[i];
  return v;
}
static double get_f64(const unsigned char *b) {
  uint64_t v = get_u64(b);
  double d;
  memcpy(&d, &v, sizeof d);
  return d;
}
static int32_t get_i32(const unsigned char *b) {
  uint32_t u = get_u32(b);
  int32_t v;
  memcpy(&v, &u, sizeof v);
  return v;
}
static int64_t get_i64(const unsigned char *b) {
  uint64_t u = get_u64(b);
  int64_t v;
  memcpy(&v, &u, sizeof v);
  return v;
}
static uint32_t u32_of_i32(int32_t v) {
  uint32_t u;
  memcpy(&u, &v, sizeof u);
  return u;
}
static uint64_t u64_of_i64(int64_t v) {
  uint64_t u;
  memcpy(&u, &v, sizeof u);
  return u;
}

size_t heli_packet_encode(const heli_packet *p, unsigned char buf[HELI_PKT_SIZE]) {
  memset(buf, 0, HELI_PKT_SIZE);
  put_u32(buf + 0, HELI_PKT_MAGIC);
  put_u16(buf + 4, (uint16_t)HELI_PKT_VERSION);
  put_u16(buf + 6, p->type);
  put_u32(buf + 8, p->seq);
  put_u32(buf + 12, (uint32_t)HELI_LAYOUT_HASH32);
  switch (p->type) {
    case HELI_PKT_HELLO:
      put_f64(buf + 16, p->u.hello.period);
      put_u32(buf + 24, p->u.hello.substeps);
      break;
    case HELI_PKT_SAMPLE: put_u64(buf + 16, u64_of_i64(p->u.sample.k)); break;
    case HELI_PKT_VOLTS:
      put_f64(buf + 16, p->u.volts.dac[0]);
      put_f64(buf + 24, p->u.volts.dac[1]);
      break;
    case HELI_PKT_COUNTS:
      put_u32(buf + 16, u32_of_i32(p->u.counts.count[0]));
      put_u32(buf + 20, u32_of_i32(p->u.counts.count[1]));
      put_u64(buf + 24, u64_of_i64(p->u.counts.k));
      break;
    default: break; /* BYE: no payload */
  }
  return HELI_PKT_SIZE;
}

int heli_packet_decode(const unsigned char *buf, size_t len, heli_packet *p) {
  if (buf == NULL || len != HELI_PKT_SIZE) return HELI_PKT_ERR_SIZE;
  if (get_u32(buf) != HELI_PKT_MAGIC) return HELI_PKT_ERR_MAGIC;
  if (get_u16(buf + 4) != HELI_PKT_VERSION) return HELI_PKT_ERR_VERSION;
  if (get_u32(buf + 12) != (uint32_t)HELI_LAYOUT_HASH32) return HELI_PKT_ERR_LAYOUT;
  memset(p, 0, sizeof *p);
  p->type = get_u16(buf + 6);
  p->seq = get_u32(buf + 8);
  switch (p->type) {
    case HELI_PKT_HELLO:
      p->u.hello.period = get_f64(buf + 16);
      p->u.hello.substeps = get_u32(buf + 24);
      if (!(isfinite(p->u.hello.period) && p->u.hello.period > 0.0 && p->u.hello.period <= 1.0))
        return HELI_PKT_ERR_VALUE;
      if (p->u.hello.substeps < 1u || p->u.hello.substeps > 10000u) return HELI_PKT_ERR_VALUE;
      return HELI_PKT_OK;
    case HELI_PKT_SAMPLE:
      p->u.sample.k = get_i64(buf + 16);
      return p->u.sample.k >= 0 ? HELI_PKT_OK : HELI_PKT_ERR_VALUE;
    case HELI_PKT_VOLTS:
      p->u.volts.dac[0] = get_f64(buf + 16);
      p->u.volts.dac[1] = get_f64(buf + 24);
      return (isfinite(p->u.volts.dac[0]) && isfinite(p->u.volts.dac[1])) ? HELI_PKT_OK : HELI_PKT_ERR_VALUE;
    case HELI_PKT_COUNTS:
      p->u.counts.count[0] = get_i32(buf + 16);
      p->u.counts.count[1] = get_i32(buf + 20);
      p->u.counts.k = get_i64(buf + 24);
      return p->u.counts.k >= 0 ? HELI_PKT_OK : HELI_PKT_ERR_VALUE;
    case HELI_PKT_BYE: return HELI_PKT_OK;
    default: return HELI_PKT_ERR_TYPE;
  }
}

const char *heli_packet_strerror(int code) {
  switch (code) {
    case HELI_PKT_OK: return "ok";
    case HELI_PKT_ERR_SIZE: return "wrong packet size";
    case HELI_PKT_ERR_MAGIC: return "bad magic";
    case HELI_PKT_ERR_VERSION: return "unsupported version";
    case HELI_PKT_ERR_LAYOUT: return "layout hash mismatch (built from different generated/)";
    case HELI_PKT_ERR_TYPE: return "unknown packet type";
    case HELI_PKT_ERR_VALUE: return "invalid payload value";
    default: return "unknown error";
  }
}
