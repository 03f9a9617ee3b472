/*
 * The rig loop's I/O interface: one vtable, three backends.
 *
 *   sim      the plant in-process: generated heli_plant_rk4, sub-stepped
 *            HELI_IO_SIM_SUBSTEPS times per sample period, from the
 *            scenario's initial state; encoder quantisation of heli_sensing.h.
 *            Not paced: the loop sleeps to its own deadlines. Default.
 *   udp      the plant in another process (heli_plant_server) over loopback
 *            UDP, packet format below. Not paced.
 *   quanser  Quanser HIL C API (hil.h, proprietary, not shipped): only built
 *            with -DQUANSER_SDK_DIR=...; tested against the test double in
 *            harness/tests/quanser_double. PACED: read_encoders blocks on the
 *            board's hardware clock (hil_task_read_encoder), the loop does not
 *            sleep. NOT RUN ON HARDWARE.
 *
 * Calls, in this order: open -> [start] -> { read_encoders(k) -> write_dac }*
 * -> safe_stop -> close. open reaches the device without driving it (the
 * fail-fast start-up check; heli_rig runs its gain check between open and
 * start); start (optional, NULL: nothing to do) arms it right before the
 * loop. Every function returns HELI_IO_OK (0) or a negative HELI_IO_ERR_*
 * code and leaves a description in io->msg.
 *
 * Units: read_encoders gives raw counts (encoder 0 = pitch, 1 = yaw);
 * heli_io_write_volts takes MOTOR volts (channel 0 = pitch motor, 1 = yaw
 * motor). SAFETY: it clips them again to +-HELI_RIG_V_MAX_P/Y, divides by the
 * cable gain HELI_RIG_CABLE_GAIN_P/Y and clips the DAC volts to
 * +-HELI_RIG_DAC_MAX; a non-finite value becomes 0 V. Backends only ever
 * see DAC volts (heli_io_motor_to_dac) and the plant side multiplies by the
 * cable gain again (the amplifier).
 *
 * ---------------------------------------------------------------------------
 * UDP packet format, version 1 (all fields little-endian, fixed 32 bytes):
 *
 *   offset size  field
 *     0     4    magic    0x494C4548 (the bytes 'H' 'E' 'L' 'I')
 *     4     2    version  1 (HELI_PKT_VERSION)
 *     6     2    type     HELI_PKT_*
 *     8     4    seq      uint32 sequence number (client: 0, 1, 2, ...; a
 *                         reply carries the seq of its request)
 *    12     4    layout   HELI_LAYOUT_HASH32 of the generated code (both
 *                         ends must be built from the same generated/)
 *    16    16    payload  by type:
 *       HELLO  (client->server): f64 period T (s), u32 substeps, u32 0.
 *              Server resets its plant to the scenario's initial state,
 *              sample index 0, held volts 0; replies COUNTS for sample 0.
 *              The run is bound to the HELLO's sender (address and port):
 *              until BYE or the server's watchdog, packets from any other
 *              sender are ignored and counted. The server refuses (no reply)
 *              a period outside [HELI_SRV_MIN_PERIOD, 1] s or more than
 *              HELI_SRV_MAX_SUBSTEPS substeps.
 *       SAMPLE (client->server): i64 sample index k, 8 bytes 0. Server
 *              advances its plant (volts held) to t = k T and replies
 *              COUNTS. (k never goes back; one request advances at most
 *              HELI_SRV_MAX_STEPS / substeps periods: a bounded cost. A
 *              COUNTS whose k is not the requested one is a protocol error.)
 *       VOLTS  (client->server): f64 dac_p, f64 dac_y (DAC volts; the server
 *              multiplies by the cable gain, i.e. models the amplifier).
 *              No reply (fire and forget, like a DAC write).
 *       BYE    (client->server): end of run; server writes its summary and
 *              waits for the next HELLO. No reply.
 *   The server's watchdog: no valid VOLTS from the run's peer for N periods
 *   (heli_plant_server --watchdog-periods N, default 10, at least 10 ms)
 *   zeroes the held volts and ends the run (the peer's later packets get no
 *   reply: the client sees lost replies and stops).
 *       COUNTS (server->client): i32 count_p, i32 count_y, i64 sample index.
 *
 * A read is SAMPLE(k) then waiting up to rig.udp_timeout_ms for COUNTS with
 * the same seq and, SAFETY, the requested k (a matching seq with another k,
 * or a HELLO reply with k != 0, fails the read/open: the server is not
 * the plant of this run or skipped samples). The socket is connect()ed, so
 * the kernel drops datagrams from any other sender. Counted by the client:
 * lost (no matching reply in time, or
 * the peer refused: ECONNREFUSED), late (a reply with an older seq), out of
 * sequence (a reply with a newer seq or an unexpected type), bad (fails to
 * decode: size, magic, version, layout, type, non-finite volts). On a lost
 * reply the previous counts are held; rig.udp_max_lost lost in a row ->
 * HELI_IO_ERR_LOST (the loop makes a safe stop).
 * ---------------------------------------------------------------------------
 */
#ifndef HELI_IO_H
#define HELI_IO_H

#include <signal.h> /* sig_atomic_t */
#include <stddef.h>
#include <stdint.h>

#include "heli_scenario.h"

enum {
  HELI_IO_OK = 0,
  HELI_IO_ERR_CONFIG = -1,   /* unusable configuration */
  HELI_IO_ERR_OPEN = -2,     /* device / socket / server could not be opened */
  HELI_IO_ERR_READ = -3,     /* encoder read failed */
  HELI_IO_ERR_WRITE = -4,    /* analog write failed */
  HELI_IO_ERR_TIMEOUT = -5,  /* no reading in time */
  HELI_IO_ERR_LOST = -6,     /* too many lost packets in a row */
  HELI_IO_ERR_WATCHDOG = -7, /* hardware watchdog expired or failed */
  HELI_IO_ERR_UNSUPPORTED = -8 /* backend not compiled in */
};

#define HELI_IO_SIM_SUBSTEPS 10
#define HELI_IO_MSG_LEN 256

typedef struct {
  const heli_scenario *sc; /* plant parameters, initial state, rig.* */
  double period;           /* s, 1 / rig.sample_rate_hz */
  const char *udp_host;    /* "127.0.0.1" (loopback only) */
  int udp_port;
  double udp_timeout_s;
  int udp_max_lost;
  int sim_substeps;        /* sub-steps of heli_plant_rk4 per period */
  const char *card_type;   /* quanser: e.g. "q8_usb" */
  const char *card_id;     /* quanser: e.g. "0" */
  /* heli_rig's stop flag (NULL: none): start-up waits (the udp HELLO
   * retries) give up when it is set, so a stop signal is not held up. */
  const volatile sig_atomic_t *stop;
} heli_io_config;

/* Counters every backend keeps (zero where not applicable). */
typedef struct {
  long reads, writes;
  long lost, late, out_of_seq, bad, lost_streak_max;
  long hw_overflows;
} heli_io_stats;

typedef struct heli_io heli_io;

typedef struct {
  const char *name;
  int paced; /* 1: read_encoders blocks until the next sample (no loop sleep) */
  int (*open)(heli_io *io, const heli_io_config *cfg);
  int (*read_encoders)(heli_io *io, long k, int32_t counts[2]);
  int (*write_dac)(heli_io *io, const double dac[2]);
  int (*safe_stop)(heli_io *io); /* writes 0 V (DAC) on every motor channel */
  void (*close)(heli_io *io);
  int (*start)(heli_io *io, const heli_io_config *cfg); /* NULL: nothing to arm. On an error the
                                                          * backend has written 0 V and closed itself */
} heli_io_ops;

struct heli_io {
  const heli_io_ops *ops;
  void *ctx;                /* backend state (static storage of the backend) */
  char msg[HELI_IO_MSG_LEN];
  heli_io_stats stats;
  double last_dac[2];       /* DAC volts of the last write attempt */
  double last_motor[2];     /* motor volts of the last write attempt (dac * gain) */
  int opened;
};

/* The backends (NULL when not compiled in). */
extern const heli_io_ops heli_io_sim_ops;
extern const heli_io_ops heli_io_udp_ops;
const heli_io_ops *heli_io_quanser_ops(void);

/* Pick the ops of a HELI_BACKEND_*; NULL if unknown or not compiled in. */
const heli_io_ops *heli_io_backend(int backend);

/* SAFETY: motor volts -> DAC volts: non-finite -> 0, clip to +-V_MAX,
 * divide by the cable gain, clip to +-DAC_MAX. Pure. */
void heli_io_motor_to_dac(const double motor[2], double dac[2]);

/* Thin wrappers that keep io->last_* and io->stats.reads/writes. */
int heli_io_open(heli_io *io, const heli_io_ops *ops, const heli_io_config *cfg);
int heli_io_start(heli_io *io, const heli_io_config *cfg); /* on an error: io is closed (opened = 0) */
int heli_io_read(heli_io *io, long k, int32_t counts[2]);
int heli_io_write_volts(heli_io *io, const double motor[2]);
int heli_io_safe_stop(heli_io *io);
void heli_io_close(heli_io *io);

/* ---- UDP packets (harness/src/rig/packet.c: pure, no I/O) ---- */
#define HELI_PKT_MAGIC 0x494C4548u
#define HELI_PKT_VERSION 1u
#define HELI_PKT_SIZE 32
#define HELI_PKT_MAX_ADVANCE 100000L /* sim backend: periods one read may advance */
/* heli_plant_server's bounds on one request (SAFETY: one packet cannot hold
 * the server up for long): HELLO period in [HELI_SRV_MIN_PERIOD, 1] s, at
 * most HELI_SRV_MAX_SUBSTEPS substeps; a SAMPLE advances at most
 * HELI_SRV_MAX_STEPS plant sub-steps (harness/README-rig.md: the measured cost). */
#define HELI_SRV_MIN_PERIOD 1e-6
#define HELI_SRV_MAX_SUBSTEPS 1000u
#define HELI_SRV_MAX_STEPS 200000L
enum { HELI_PKT_HELLO = 1, HELI_PKT_SAMPLE = 2, HELI_PKT_VOLTS = 3, HELI_PKT_BYE = 4, HELI_PKT_COUNTS = 5 };
enum {
  HELI_PKT_OK = 0,
  HELI_PKT_ERR_SIZE = -1,
  HELI_PKT_ERR_MAGIC = -2,
  HELI_PKT_ERR_VERSION = -3,
  HELI_PKT_ERR_LAYOUT = -4,
  HELI_PKT_ERR_TYPE = -5,
  HELI_PKT_ERR_VALUE = -6
};

typedef struct {
  uint16_t type;
  uint32_t seq;
  union {
    struct { double period; uint32_t substeps; } hello;
    struct { int64_t k; } sample;
    struct { double dac[2]; } volts;
    struct { int32_t count[2]; int64_t k; } counts;
  } u;
} heli_packet;

/* Encode into buf[HELI_PKT_SIZE]; returns HELI_PKT_SIZE. */
size_t heli_packet_encode(const heli_packet *p, unsigned char buf[HELI_PKT_SIZE]);

/* Decode len bytes; any input (any length, any bytes) is safe. Returns
 * HELI_PKT_OK or a HELI_PKT_ERR_* code (then *p is unspecified). Values are
 * checked: finite volts, finite positive period, 1..10000 substeps, k >= 0. */
int heli_packet_decode(const unsigned char *buf, size_t len, heli_packet *p);

const char *heli_packet_strerror(int code);

#endif /* HELI_IO_H */
