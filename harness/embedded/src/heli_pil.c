/*
 * The processor-in-the-loop program: the same C on the Cortex-M4F target
 * (under QEMU, target/) and on the host (src/pil_port_host.c). The host test
 * (tests/test_embedded_qemu.py) writes test vectors to a file, runs both
 * builds on it and compares their output files bit for bit or in ulps.
 *
 *   heli_pil law IN OUT      each record of IN: heli_reference's inputs, then
 *                            heli_ctrl_step's (its r is replaced by the reference's
 *                            output); each record of OUT: status, heli_reference's
 *                            outputs, heli_ctrl_step's (the ports of codegen/exports.py
 *                            in order: the generated structs whole);
 *                            prints "law points=.. stack_bytes=.." (target: the
 *                            deepest stack of one law evaluation, painted stack)
 *   heli_pil law IN OUT TRACE   the builds with the libm hook (HELI_PIL_LIBM_TRACE
 *                            on the target, HELI_PIL_LIBM_REPLAY on the host,
 *                            pil_libm_hook.h): the libm calls' trace is written /
 *                            replayed; prints also "libm calls=.. mismatches=.."
 *   heli_pil loop CFG IN OUT (float32) the rig period (harness/period_f32): CFG holds
 *                            heli_period_f32_config's bytes (heli_f32_sim --dump-config); each record
 *                            of IN: int32 k, pitch counts, yaw counts; each record
 *                            of OUT: status, v, z, est after heli_period_f32_step;
 *                            prints "loop periods=.. stack_bytes=.."; with the
 *                            libm hook a fifth argument TRACE, as for law
 *   heli_pil bench IN N      the law on IN's first record N times and 0 times:
 *                            prints "bench n=N ticks_n=.. ticks_0=.. unit=.."
 *   heli_pil calib N         a loop of N iterations of 2 instructions (target
 *                            only): prints "calib n=N ticks=.." (ticks per
 *                            instruction under qemu -icount)
 *
 * Files are raw little-endian arrays of the build's real type (HELI_PIL_REAL:
 * double, or float for the float32 law), after a header of int32: magic
 * 'HPIL', sizeof(real), the number of fields and their sizes in reals, for the
 * input then for the output (the host checks them against codegen/exports.py).
 * Console lines are integers only (no printf: newlib's would pull in malloc).
 *
 * Test program only: not part of the rig's control path.
 */
#include <stdint.h>
#include <string.h>

#include "heli_layout.h"
#include "pil_port.h"
#ifdef HELI_PIL_F32
#include "heli_api_f32.h"
#include "heli_period_f32.h"
typedef heli_reference_f32_in pil_ref_in;
typedef heli_reference_f32_out pil_ref_out;
typedef heli_ctrl_step_f32_in pil_ctrl_in;
typedef heli_ctrl_step_f32_out pil_ctrl_out;
#define pil_ref_eval heli_reference_f32_eval
#define pil_ctrl_eval heli_ctrl_step_f32_eval
#else
#include "heli_api.h"
typedef heli_reference_in pil_ref_in;
typedef heli_reference_out pil_ref_out;
typedef heli_ctrl_step_in pil_ctrl_in;
typedef heli_ctrl_step_out pil_ctrl_out;
#define pil_ref_eval heli_reference_eval
#define pil_ctrl_eval heli_ctrl_step_eval
#endif
#if defined(HELI_PIL_LIBM_TRACE) || defined(HELI_PIL_LIBM_REPLAY)
#define HELI_PIL_LIBM 1
#include "pil_libm.h"
#endif

#ifndef HELI_PIL_REAL
#define HELI_PIL_REAL double
#endif
typedef HELI_PIL_REAL pil_real;

/* the build's real type is the generated boundary's (a mismatch stops the build) */
typedef char pil_real_is_the_api_real[sizeof(((pil_ctrl_in *)0)->t) == sizeof(pil_real) ? 1 : -1];

int heli_pil_main(int argc, char **argv);

#define PIL_MAGIC 0x4C495048 /* "HPIL" little-endian */
#ifdef HELI_PIL_LIBM_TRACE
#define HELI_PIL_LIBM_TRACE_WRITES 1
#else
#define HELI_PIL_LIBM_TRACE_WRITES 0
#endif

/* ---- console numbers -------------------------------------------------------- */

static char *fmt_u32(char *p, uint32_t v) {
  char tmp[10];
  int n = 0;
  do {
    tmp[n++] = (char)('0' + v % 10u);
    v /= 10u;
  } while (v != 0u);
  while (n > 0) *p++ = tmp[--n];
  *p = '\0';
  return p;
}

static char *put(char *p, const char *s) {
  while (*s != '\0') *p++ = *s++;
  *p = '\0';
  return p;
}

static uint32_t parse_u32(const char *s, int *ok) {
  uint32_t v = 0u;
  *ok = (*s != '\0');
  for (; *s != '\0'; ++s) {
    if (*s < '0' || *s > '9' || v > 429496728u) {
      *ok = 0;
      return 0u;
    }
    v = v * 10u + (uint32_t)(*s - '0');
  }
  return v;
}

/* ---- the law's record layout -------------------------------------------------- */

typedef struct {
  pil_ref_in ref_in;
  pil_ref_out ref;
  pil_ctrl_in in;
  pil_ctrl_out out;
  pil_real status;
} pil_law;

/* A field of a record: n reals at p (an array, a scalar, or a whole generated struct). */
typedef struct {
  void *p;
  int32_t n;
} pil_field;

#define PIL_NELEM(a) ((int32_t)(sizeof(a) / sizeof((a)[0])))
#define PIL_FIELD(a) {(a), PIL_NELEM(a)}
#define PIL_SCALAR(x) {&(x), 1}
#define PIL_STRUCT(x) {&(x), (int32_t)(sizeof(x) / sizeof(pil_real))}

/* The generated structs are their ports' reals in order (codegen/api.py): records carry them whole, so
 * the port layout has one home (the host reads it from codegen/exports.py and checks the sizes). */
#define PIL_ALL_REALS(T) typedef char pil_reals_only_##T[sizeof(T) % sizeof(pil_real) == 0 ? 1 : -1]
PIL_ALL_REALS(pil_ref_in);
PIL_ALL_REALS(pil_ref_out);
PIL_ALL_REALS(pil_ctrl_in);
PIL_ALL_REALS(pil_ctrl_out);

/* record in: heli_reference's inputs, heli_ctrl_step's inputs (its r is overwritten by the reference);
 * record out: status, heli_reference's outputs, heli_ctrl_step's outputs */
enum { PIL_LAW_NIN = 2, PIL_LAW_NOUT = 3 };

static void law_fields(pil_law *l, pil_field in[PIL_LAW_NIN], pil_field out[PIL_LAW_NOUT]) {
  const pil_field fi[PIL_LAW_NIN] = {PIL_STRUCT(l->ref_in), PIL_STRUCT(l->in)};
  const pil_field fo[PIL_LAW_NOUT] = {PIL_SCALAR(l->status), PIL_STRUCT(l->ref), PIL_STRUCT(l->out)};
  memcpy(in, fi, sizeof fi);
  memcpy(out, fo, sizeof fo);
}

/* The law at one point: reference at t, then the control law (as harness/src/law.c heli_law_step). */
static void law_eval(pil_law *l) {
  int rc = pil_ref_eval(&l->ref_in, &l->ref);
  memcpy(l->in.r, l->ref.r, sizeof l->in.r);
  rc = rc != 0 ? rc : pil_ctrl_eval(&l->in, &l->out);
  l->status = (pil_real)rc;
}

#define PIL_MAX_FIELDS 16

static int write_header(int h, const pil_field *in, int nin, const pil_field *out, int nout) {
  int32_t hdr[2 + 1 + PIL_MAX_FIELDS + 1 + PIL_MAX_FIELDS];
  int k = 0, i;
  hdr[k++] = PIL_MAGIC;
  hdr[k++] = (int32_t)sizeof(pil_real);
  hdr[k++] = nin;
  for (i = 0; i < nin; ++i) hdr[k++] = in[i].n;
  hdr[k++] = nout;
  for (i = 0; i < nout; ++i) hdr[k++] = out[i].n;
  return pil_write(h, hdr, (size_t)k * sizeof hdr[0]) == (size_t)k * sizeof hdr[0] ? 0 : -1;
}

static int read_record(int h, pil_field *f, int n) {
  int i;
  for (i = 0; i < n; ++i) {
    size_t bytes = (size_t)f[i].n * sizeof(pil_real);
    if (pil_read(h, f[i].p, bytes) != bytes) return i == 0 ? 1 : -1; /* 1: clean end of file */
  }
  return 0;
}

static int write_record(int h, const pil_field *f, int n) {
  int i;
  for (i = 0; i < n; ++i) {
    size_t bytes = (size_t)f[i].n * sizeof(pil_real);
    if (pil_write(h, f[i].p, bytes) != bytes) return -1;
  }
  return 0;
}

/* Copy s to p, at most up to end - 1 (then NUL); returns the new end of the text. */
static char *put_at_most(char *p, const char *end, const char *s) {
  while (*s != '\0' && p + 1 < end) *p++ = *s++;
  *p = '\0';
  return p;
}

static int fail(const char *what, const char *arg) {
  char line[200];
  const char *end = line + sizeof line;
  char *p = put_at_most(line, end, "heli_pil: ");
  p = put_at_most(p, end, what);
  if (arg) put_at_most(put_at_most(p, end, ": "), end, arg);
  pil_puts(line);
  return 1;
}

#ifdef HELI_PIL_LIBM
/* "libm calls=.. mismatches=.." and "libm functions=1:sin/1,2:cos/1,..." (the trace's ids) */
static void print_libm_summary(void) {
  char line[200];
  const char *end = line + sizeof line;
  char *p = fmt_u32(put(line, "libm calls="), pil_libm_calls());
  const char *name;
  int id;
  (void)fmt_u32(put(p, " mismatches="), pil_libm_mismatches());
  pil_puts(line);
  p = put_at_most(line, end, "libm functions=");
  for (id = 1; (name = pil_libm_function(id)) != 0; ++id) {
    char num[12];
    if (id > 1) p = put_at_most(p, end, ",");
    (void)fmt_u32(num, (uint32_t)id);
    p = put_at_most(put_at_most(put_at_most(p, end, num), end, ":"), end, name);
  }
  pil_puts(line);
}
#endif

/* ---- the files of a command ------------------------------------------------------ */

typedef struct {
  int hin, hout, htr; /* input, output, libm trace (-1: none) */
} pil_files;

/* Open IN and OUT (its header written) and, in the builds with the libm hook, TRACE (attached to the
 * hook). Returns 0, or the failure with every file opened closed again (rc of fail). */
static int files_open(pil_files *f, const char *in_name, const char *out_name, const char *trace_name,
                      const pil_field *in, int nin, const pil_field *out, int nout) {
  int rc = 0;
  f->htr = -1;
  f->hout = -1;
  f->hin = pil_open(in_name, 0);
  if (f->hin < 0) return fail("cannot open the input", in_name);
  f->hout = pil_open(out_name, 1);
  if (f->hout < 0) {
    (void)pil_close(f->hin);
    return fail("cannot open the output", out_name);
  }
  if (write_header(f->hout, in, nin, out, nout) != 0) rc = fail("cannot write", out_name);
#ifdef HELI_PIL_LIBM
  f->htr = pil_open(trace_name, HELI_PIL_LIBM_TRACE_WRITES);
  if (f->htr < 0) rc = fail("cannot open the libm trace", trace_name);
  pil_libm_attach(f->htr);
#else
  (void)trace_name;
#endif
  return rc;
}

/* Close the files, print "<what>=N stack_bytes=S" (and the libm summary). Returns rc, or a failure to
 * close OUT when rc was 0. */
static int files_close(pil_files *f, int rc, const char *out_name, const char *what, uint32_t n, size_t stack) {
  char line[120], *p;
  if (pil_close(f->hout) != 0 && rc == 0) rc = fail("cannot close", out_name);
  (void)pil_close(f->hin);
  if (f->htr >= 0) (void)pil_close(f->htr);
  p = fmt_u32(put(line, what), n);
  (void)fmt_u32(put(p, " stack_bytes="), (uint32_t)stack);
  pil_puts(line);
#ifdef HELI_PIL_LIBM
  print_libm_summary();
#endif
  return rc;
}

/* ---- commands ------------------------------------------------------------------- */

static int cmd_law(const char *in_name, const char *out_name, const char *trace_name) {
  static pil_law law; /* static: the stack measurement sees only the law's own frames */
  pil_field fin[PIL_LAW_NIN], fout[PIL_LAW_NOUT];
  pil_files f;
  int rc;
  uint32_t n = 0;
  size_t stack = 0;
  uintptr_t sp;
  law_fields(&law, fin, fout);
  rc = files_open(&f, in_name, out_name, trace_name, fin, PIL_LAW_NIN, fout, PIL_LAW_NOUT);
  if (f.hin < 0 || f.hout < 0) return rc;
  sp = pil_sp();
  while (rc == 0) {
    size_t used;
    int r = read_record(f.hin, fin, PIL_LAW_NIN);
    if (r == 1) break;
    if (r < 0) {
      rc = fail("truncated record in", in_name);
      break;
    }
    pil_stack_paint();
    law_eval(&law);
    used = pil_stack_used_below(sp);
    if (used > stack) stack = used;
    if (write_record(f.hout, fout, PIL_LAW_NOUT) != 0) rc = fail("cannot write", out_name);
#ifdef HELI_PIL_LIBM
    if (pil_libm_flush() != 0) rc = fail("cannot write the libm trace", trace_name);
#endif
    ++n;
  }
  return files_close(&f, rc, out_name, "law points=", n, stack);
}

#ifdef HELI_PIL_F32
/* ---- the period (harness/period_f32): a sequence of encoder readings ------------ */

enum { PIL_CFG_N = 1, PIL_LOOP_NOUT = 4 };

/* CFG is heli_period_f32_config's bytes as the host wrote them (heli_f32_sim --dump-config, from
 * heli_f32_config_from_scenario: the configuration has one home, that C). Every member is a 4-byte float
 * or int32_t, so the struct has no padding and the same layout on the host (x86-64) and the target (Arm
 * EABI), both little-endian; its size in 4-byte words goes into the output header for the host to check. */
PIL_ALL_REALS(heli_period_f32_config);

static void cfg_fields(heli_period_f32_config *c, pil_field f[PIL_CFG_N]) {
  const pil_field fc[PIL_CFG_N] = {{c, (int32_t)(sizeof *c / sizeof(pil_real))}};
  memcpy(f, fc, sizeof fc);
}

static int cmd_loop(const char *cfg_name, const char *in_name, const char *out_name, const char *trace_name) {
  static heli_period_f32 per; /* static: the stack measurement sees only the period's own frames */
  static heli_period_f32_config cfg;
  static pil_real status, v[HELI_NV];
  pil_field fc[PIL_CFG_N], fo[PIL_LOOP_NOUT];
  pil_files f;
  int h, rc, ok;
  int32_t rec[3]; /* k, pitch counts, yaw counts */
  uint32_t n = 0;
  size_t stack = 0;
  uintptr_t sp;
  cfg_fields(&cfg, fc);
  h = pil_open(cfg_name, 0);
  if (h < 0) return fail("cannot open the configuration", cfg_name);
  ok = read_record(h, fc, PIL_CFG_N) == 0;
  (void)pil_close(h);
  if (!ok) return fail("truncated configuration", cfg_name);
  if (heli_period_f32_init(&per, &cfg) != HELI_PERIOD_F32_OK)
    return fail("heli_period_f32_init refused the configuration", per.bad ? per.bad : "layout");
  heli_period_f32_reset(&per);
  {
    const pil_field fl[PIL_LOOP_NOUT] = {PIL_SCALAR(status), PIL_FIELD(v), PIL_FIELD(per.z), PIL_FIELD(per.in.est)};
    memcpy(fo, fl, sizeof fl);
  }
  rc = files_open(&f, in_name, out_name, trace_name, fc, PIL_CFG_N, fo, PIL_LOOP_NOUT);
  if (f.hin < 0 || f.hout < 0) return rc;
  sp = pil_sp();
  while (rc == 0) {
    size_t used, got = pil_read(f.hin, rec, sizeof rec);
    if (got == 0u) break;
    if (got != sizeof rec) {
      rc = fail("truncated record in", in_name);
      break;
    }
    pil_stack_paint();
    status = (pil_real)heli_period_f32_step(&per, (long)rec[0], &rec[1], v);
    used = pil_stack_used_below(sp);
    if (used > stack) stack = used;
    if (write_record(f.hout, fo, PIL_LOOP_NOUT) != 0) rc = fail("cannot write", out_name);
#ifdef HELI_PIL_LIBM
    if (pil_libm_flush() != 0) rc = fail("cannot write the libm trace", trace_name);
#endif
    ++n;
  }
  return files_close(&f, rc, out_name, "loop periods=", n, stack);
}
#endif

/* N evaluations of the law on one record; the same loop runs with 0 to take out its overhead. */
static uint32_t bench_run(pil_law *l, uint32_t n) {
  uint32_t i, t0 = pil_ticks();
  for (i = 0; i < n; ++i) law_eval(l);
  return pil_ticks() - t0;
}

static int cmd_bench(const char *in_name, const char *count) {
  static pil_law law;
  pil_field fin[PIL_LAW_NIN], fout[PIL_LAW_NOUT];
  int ok, h;
  uint32_t n = parse_u32(count, &ok), tn, t0;
  char line[160], *p;
  if (!ok || n == 0u) return fail("bench: N must be a positive integer, got", count);
  law_fields(&law, fin, fout);
  h = pil_open(in_name, 0);
  if (h < 0) return fail("cannot open the input", in_name);
  ok = read_record(h, fin, PIL_LAW_NIN) == 0;
  (void)pil_close(h);
  if (!ok) return fail("no record in", in_name);
  t0 = bench_run(&law, 0u);
  tn = bench_run(&law, n);
  p = fmt_u32(put(line, "bench n="), n);
  p = fmt_u32(put(p, " ticks_n="), tn);
  p = fmt_u32(put(p, " ticks_0="), t0);
  (void)put(put(p, " unit="), pil_tick_unit());
  pil_puts(line);
  return 0;
}

#if defined(__arm__)
static int cmd_calib(const char *count) {
  int ok;
  uint32_t n = parse_u32(count, &ok), t0, t1;
  char line[120], *p;
  if (!ok || n == 0u) return fail("calib: N must be a positive integer, got", count);
  t0 = pil_ticks();
  __asm__ volatile("1: subs %0, %0, #1\n\tbne 1b" : "+r"(n) : : "cc");
  t1 = pil_ticks();
  n = parse_u32(count, &ok);
  p = fmt_u32(put(line, "calib n="), n);
  p = fmt_u32(put(p, " ticks="), t1 - t0);
  (void)put(put(p, " unit="), pil_tick_unit());
  pil_puts(line);
  return 0;
}
#else
static int cmd_calib(const char *count) {
  (void)count;
  return fail("calib: target only", 0);
}
#endif

int heli_pil_main(int argc, char **argv) {
#ifdef HELI_PIL_LIBM
  if (argc == 5 && strcmp(argv[1], "law") == 0) return cmd_law(argv[2], argv[3], argv[4]);
#else
  if (argc == 4 && strcmp(argv[1], "law") == 0) return cmd_law(argv[2], argv[3], 0);
#endif
  if (argc == 4 && strcmp(argv[1], "bench") == 0) return cmd_bench(argv[2], argv[3]);
#if defined(HELI_PIL_F32) && defined(HELI_PIL_LIBM)
  if (argc == 6 && strcmp(argv[1], "loop") == 0) return cmd_loop(argv[2], argv[3], argv[4], argv[5]);
#elif defined(HELI_PIL_F32)
  if (argc == 5 && strcmp(argv[1], "loop") == 0) return cmd_loop(argv[2], argv[3], argv[4], 0);
#endif
  if (argc == 3 && strcmp(argv[1], "calib") == 0) return cmd_calib(argv[2]);
#ifdef HELI_PIL_LIBM
  pil_puts("usage: heli_pil law IN OUT TRACE | loop CFG IN OUT TRACE | bench IN N | calib N");
#else
  pil_puts("usage: heli_pil law IN OUT | loop CFG IN OUT | bench IN N | calib N");
#endif
  return 2;
}
