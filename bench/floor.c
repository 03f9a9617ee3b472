/*
 * Benchmark-only floor kernels: one evaluation's transcendental calls and
 * divisions, nothing else. tools/bench.py counts the calls (sin, cos, sincos,
 * tanh, pow) and the division instructions in the *compiled* generated object
 * of each function (objdump, same flags as this file) and passes them as
 * -DFLOOR_<K>_N{SC,S,C,T,P,D}; the arguments are the ones the generated code
 * passed at the same input points (bench_record).
 *
 * Defeating dead-code elimination: every result is stored through `out`, a
 * pointer parameter of an externally visible function in its own translation
 * unit (no LTO), exactly as the generated function stores into res[]. Nothing
 * is chained artificially: the calls are independent, so this is a lower
 * bound (libm throughput), which is what a floor should be.
 *
 * Layout of `a` (one evaluation):
 *   sincos args [NSC], sin args [NS], cos args [NC], tanh args [NT],
 *   pow (x, y) pairs [NP], division (num, den) pairs [ND].
 */
#define _GNU_SOURCE
#include <math.h>

#include "bench.h"

#define FLOOR_STRIDE(K) (K##_NSC + K##_NS + K##_NC + K##_NT + 2 * K##_NP + 2 * K##_ND)

#define DEFINE_FLOOR(name, K)                                              \
  const int name##_stride = FLOOR_STRIDE(K);                               \
  void name(const double *a, double *out) {                                \
    int i;                                                                 \
    _Pragma("GCC unroll 64") for (i = 0; i < K##_NSC; ++i) {               \
      sincos(a[i], &out[2 * i], &out[2 * i + 1]);                          \
    }                                                                      \
    a += K##_NSC;                                                          \
    out += 2 * K##_NSC;                                                    \
    _Pragma("GCC unroll 64") for (i = 0; i < K##_NS; ++i) out[i] = sin(a[i]); \
    a += K##_NS;                                                           \
    out += K##_NS;                                                         \
    _Pragma("GCC unroll 64") for (i = 0; i < K##_NC; ++i) out[i] = cos(a[i]); \
    a += K##_NC;                                                           \
    out += K##_NC;                                                         \
    _Pragma("GCC unroll 64") for (i = 0; i < K##_NT; ++i) out[i] = tanh(a[i]); \
    a += K##_NT;                                                           \
    out += K##_NT;                                                         \
    _Pragma("GCC unroll 64") for (i = 0; i < K##_NP; ++i) out[i] = pow(a[2 * i], a[2 * i + 1]); \
    a += 2 * K##_NP;                                                       \
    out += K##_NP;                                                         \
    _Pragma("GCC unroll 64") for (i = 0; i < K##_ND; ++i) out[i] = a[2 * i] / a[2 * i + 1]; \
  }

#ifndef FLOOR_REF_NSC
#error "floor.c needs -DFLOOR_REF_NSC=... etc. (built by tools/bench.py)"
#endif

DEFINE_FLOOR(floor_ref, FLOOR_REF)
DEFINE_FLOOR(floor_ctrl, FLOOR_CTRL)
DEFINE_FLOOR(floor_rk4, FLOOR_RK4)
