/* The libm trace (target) and replay (host) of the PIL program (pil_libm.h). Test hook only. */
#include "pil_libm.h"

#include <math.h>
#include <string.h>

#include "pil_libm_hook.h"
#include "pil_port.h"

#if !defined(HELI_PIL_LIBM_TRACE) && !defined(HELI_PIL_LIBM_REPLAY)
#error "pil_libm.c: define HELI_PIL_LIBM_TRACE or HELI_PIL_LIBM_REPLAY"
#endif

/* the real functions (the hook's macros must not apply here) */
#undef sin
#undef cos
#undef tanh
#undef pow
#undef sinf
#undef cosf
#undef tanhf
#undef powf

enum { F_SIN = 1, F_COS, F_TANH, F_POW, F_SINF, F_COSF, F_TANHF, F_POWF, F_END };

/* name/argument count of each id (printed by pil_libm_functions: the host reads the ids from it) */
static const char *const fn_names[F_END] = {"", "sin/1", "cos/1", "tanh/1", "pow/2", "sinf/1", "cosf/1", "tanhf/1",
                                            "powf/2"};

const char *pil_libm_function(int id) { return (id > 0 && id < F_END) ? fn_names[id] : 0; }

#define PIL_LIBM_BUF 64 /* entries per law evaluation (the law makes 14 calls) */

static int trace_handle = -1;
static uint32_t n_calls, n_mismatch;
static int n_buf, overflow;
#ifdef HELI_PIL_LIBM_TRACE
static double buf[PIL_LIBM_BUF][4];
#endif

void pil_libm_attach(int handle) { trace_handle = handle; }
uint32_t pil_libm_calls(void) { return n_calls; }
uint32_t pil_libm_mismatches(void) { return n_mismatch; }

int pil_libm_flush(void) {
  int rc = 0;
#ifdef HELI_PIL_LIBM_TRACE
  size_t bytes = (size_t)n_buf * sizeof buf[0];
  if (overflow || (trace_handle >= 0 && pil_write(trace_handle, buf, bytes) != bytes)) rc = -1;
#endif
  n_buf = 0;
  overflow = 0;
  return rc;
}

static double entry(int f, double a, double b, double r) {
  ++n_calls;
#ifdef HELI_PIL_LIBM_TRACE
  if (n_buf < PIL_LIBM_BUF) {
    buf[n_buf][0] = (double)f;
    buf[n_buf][1] = a;
    buf[n_buf][2] = b;
    buf[n_buf][3] = r;
    ++n_buf;
  } else {
    overflow = 1;
  }
  return r;
#else
  {
    double e[4];
    if (trace_handle < 0 || pil_read(trace_handle, e, sizeof e) != sizeof e || e[0] != (double)f ||
        memcmp(&e[1], &a, sizeof a) != 0 || memcmp(&e[2], &b, sizeof b) != 0) {
      ++n_mismatch;
      return r; /* the host's own value: the outputs will then differ and the test names the count */
    }
    return e[3];
  }
#endif
}

double heli_pil_libm_sin(double x) { return entry(F_SIN, x, 0.0, sin(x)); }
double heli_pil_libm_cos(double x) { return entry(F_COS, x, 0.0, cos(x)); }
double heli_pil_libm_tanh(double x) { return entry(F_TANH, x, 0.0, tanh(x)); }
double heli_pil_libm_pow(double x, double y) { return entry(F_POW, x, y, pow(x, y)); }
float heli_pil_libm_sinf(float x) { return (float)entry(F_SINF, (double)x, 0.0, (double)sinf(x)); }
float heli_pil_libm_cosf(float x) { return (float)entry(F_COSF, (double)x, 0.0, (double)cosf(x)); }
float heli_pil_libm_tanhf(float x) { return (float)entry(F_TANHF, (double)x, 0.0, (double)tanhf(x)); }
float heli_pil_libm_powf(float x, float y) { return (float)entry(F_POWF, (double)x, (double)y, (double)powf(x, y)); }
