/*
 * Test hook of the PIL program (HELI_PIL_LIBM = trace or replay; never in a
 * rig build): force-included (-include) before the generated law's sources,
 * it routes the libm calls of the law through heli_pil_libm_* (pil_libm.c).
 *
 *   trace  (target): call newlib's function and record (function, arguments,
 *                    result) in call order;
 *   replay (host):   return the target's recorded result instead of glibc's,
 *                    after checking that the function and its arguments are
 *                    bit for bit the ones the target had.
 *
 * With replay, host and target execute the same operations everywhere (the
 * libm results included), so their outputs must be bit-identical: this
 * separates the arithmetic (compiler, FPU) from the libm differences.
 */
#ifndef HELI_PIL_LIBM_HOOK_H
#define HELI_PIL_LIBM_HOOK_H

#include <math.h>

double heli_pil_libm_sin(double x);
double heli_pil_libm_cos(double x);
double heli_pil_libm_tanh(double x);
double heli_pil_libm_pow(double x, double y);
float heli_pil_libm_sinf(float x);
float heli_pil_libm_cosf(float x);
float heli_pil_libm_tanhf(float x);
float heli_pil_libm_powf(float x, float y);

#define sin(x) heli_pil_libm_sin(x)
#define cos(x) heli_pil_libm_cos(x)
#define tanh(x) heli_pil_libm_tanh(x)
#define pow(x, y) heli_pil_libm_pow(x, y)
#define sinf(x) heli_pil_libm_sinf(x)
#define cosf(x) heli_pil_libm_cosf(x)
#define tanhf(x) heli_pil_libm_tanhf(x)
#define powf(x, y) heli_pil_libm_powf(x, y)

#endif /* HELI_PIL_LIBM_HOOK_H */
