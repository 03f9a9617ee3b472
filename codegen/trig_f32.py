"""sin and cos of the float32 variant: ``generated/heli_trig_f32.c`` / ``.h`` (``heli_sin_f32``, ``heli_cos_f32``).

Why not libm's ``sinf``/``cosf``. On the Cortex-M4F target (single-precision FPU only) newlib 3.3 uses
fdlibm's float functions, whose argument reduction for ``|x|`` > 2^7 pi/2 is Payne-Hanek
(``__kernel_rem_pio2f``: a 416 B stack frame, 1.7 KiB of code and a 792 B table). The law reaches it
through the reference ``sin(2 pi f t)`` for t > 201 / (2 pi f) (640 s at the rig's 0.05 Hz), which put the
law over the issue-16 footprint goals (.text <= 8 KiB, stack <= 512 B; docs/embedded.md). The functions
generated here are the same arithmetic on the host and on the target (no libm at all: host and target
results are bit-identical without replaying a libm), small, and have a bounded stack.

The mathematics, every constant derived here at generation (mpmath, 60 digits) and written as the float
nearest to it (:func:`codegen.float32.float_literal`):

1. **Domain** ``|x| <= MAX_ARG = 2^18`` rad (``2 pi f t`` for 5.8 h at f = 2 Hz, 232 h at the rig's 0.05 Hz;
   beyond where float32 time itself loses the period index, 4.7 h at 1 kHz: docs/float32.md). Outside it, and for inf
   and NaN, the result is NaN (``NAN``): the float32 period's non-finite check then stops the rig with
   0 V; a wrong number is never returned.
2. **Reduction** (Cody-Waite): ``k = (int)(|x| 2/pi + 1/2)``, ``r = |x| - k (C1 + ... + C6)``
   evaluated term by term, where C1..C5 are pi/2 and its successive remainders rounded to
   :data:`PART_BITS` significant bits and C6 the float nearest the rest. With ``k < 2^18`` every product
   ``k C1``..``k C5`` is exact (18 + 6 = 24 bits) and the leading subtractions (C1..C3) cancel exactly;
   the last two exact parts are subtracted with 2Sum (the rounding error of each subtraction kept and
   added back with ``k C6``), so r is rounded once: the error of r is :func:`reduction_error_bound`
   (1e-14 rad at ``|x|`` = 2^18) plus about one rounding relative to ``|r|``, also next to the zeros
   (a plain ``r - k C5`` with C5 the rest rounded ``k C5`` by 6e-13 rad: up to 20.5 ulps there).
   ``|r|`` <= pi/4 up to the rounding of ``|x|`` 2/pi.
3. **Kernels** on ``|r| <= R_MAX`` (pi/4 and a margin for that rounding): the Taylor polynomials of sin to
   degree 9 and of cos to degree 10, in Horner form on r^2 (their truncation errors at R_MAX,
   :func:`kernel_truncation_bounds`, are below 0.1 float ulp of the result).
4. **Quadrant** ``k mod 4`` selects +-sin r / +-cos r; sin is odd, cos even; sin x = x for ``|x|`` < 2^-12
   (exactly the rounded value there, and -0 for -0).

Accuracy is measured, not assumed: tests/test_trig_f32.py compares both functions with mpmath in float
ulps over the whole domain (and the law's float32 outputs stay checked against the 50-digit reference by
tests/test_float32_pointwise.py). The float64 law keeps libm's ``sin``/``cos``.
"""

from __future__ import annotations

import math

import mpmath
from heli_ptc.codegen.float32 import OWN_FUNCTIONS as FUNCTIONS
from heli_ptc.codegen.float32 import OWN_HEADER, float_literal

#: The file stem (the C names and the header are codegen/float32.py's, which maps CasADi's calls to them).
STEM = OWN_HEADER.removesuffix(".h")
#: log2 of the domain bound: ``|x|`` <= 2^MAX_ARG_LOG2.
MAX_ARG_LOG2 = 18
MAX_ARG = float(2 ** MAX_ARG_LOG2)
#: Significant bits of the exact parts C1..C4 of pi/2 (k C_i exact needs bits(k) + PART_BITS <= 24).
PART_BITS = 24 - MAX_ARG_LOG2
N_EXACT_PARTS = 5
#: Taylor degrees of the kernels.
SIN_DEGREE, COS_DEGREE = 9, 10

mpmath.mp.dps = 60


def _round_bits(x: mpmath.mpf, bits: int) -> mpmath.mpf:
    """``x`` rounded to nearest with ``bits`` significant bits."""
    if x == 0:
        return mpmath.mpf(0)
    e = int(mpmath.floor(mpmath.log(abs(x), 2))) + 1 - bits
    return mpmath.nint(x / mpmath.mpf(2) ** e) * mpmath.mpf(2) ** e


def pio2_parts() -> list[float]:
    """pi/2 as C1 + ... + C5 (PART_BITS significant bits each) + C6 (the nearest float of the rest).

    Returns
    -------
    list of float
        The N_EXACT_PARTS + 1 parts, each exactly a float32 value.
    """
    rest = mpmath.pi / 2
    parts: list[float] = []
    for _ in range(N_EXACT_PARTS):
        c = _round_bits(rest, PART_BITS)
        parts.append(float(c))
        rest -= c
    parts.append(float(_round_bits(rest, 24)))
    return parts


def reduction_error_bound(ax: float = MAX_ARG) -> float:
    """Bound of the absolute error of the reduced argument r at ``|x|`` = ``ax``.

    Besides the final rounding of r (one float rounding of ``|r|``; the 2Sum errors are added back):
    k times the representation error of C1 + ... + C6, plus the rounding of ``k C6``. The subtractions
    of the exact parts are exact or their errors kept (2Sum).

    Parameters
    ----------
    ax : float
        ``|x|``, at most :data:`MAX_ARG`.

    Returns
    -------
    float
        The bound in rad.
    """
    parts = pio2_parts()
    k = math.floor(ax * 2 / math.pi + 0.5) + 1
    rep = abs(mpmath.pi / 2 - sum(mpmath.mpf(c) for c in parts))
    return float(k * rep) + 2.0 ** -24 * k * abs(parts[-1])


#: The kernels' argument bound: pi/4 plus the excess that k can have from the float rounding of
#: ``|x| 2/pi + 1/2`` (the constant, the product and the sum: at most 3 roundings of 2^-24 relative).
R_MAX = math.pi / 4 + math.pi / 2 * 3 * 2.0 ** -24 * (MAX_ARG * 2 / math.pi + 1)


def kernel_truncation_bounds() -> tuple[float, float]:
    """Relative truncation errors of the Taylor kernels at ``|r|`` = :data:`R_MAX` (next term / function value).

    Returns
    -------
    (float, float)
        sin, cos.
    """
    r = mpmath.mpf(R_MAX)
    s = r ** (SIN_DEGREE + 2) / mpmath.factorial(SIN_DEGREE + 2) / mpmath.sin(r)
    c = r ** (COS_DEGREE + 2) / mpmath.factorial(COS_DEGREE + 2) / mpmath.cos(r)
    return float(s), float(c)


def _coef(n: int) -> str:
    """(-1)^(n//2) / n!, the Taylor coefficient of r^n of sin (n odd) or cos (n even), as a float literal."""
    return float_literal(repr(float((-1) ** (n // 2) / mpmath.factorial(n))))


def header(banner: str) -> str:
    """Text of ``heli_trig_f32.h``.

    Parameters
    ----------
    banner : str
        The generated-file banner.

    Returns
    -------
    str
        The header.
    """
    return f"""{banner}#ifndef HELI_TRIG_F32_H
#define HELI_TRIG_F32_H
/* sin and cos in float for the float32 variant (codegen/trig_f32.py: domain, reduction, kernels, accuracy).
 * Valid for |x| <= HELI_TRIG_F32_MAX_ARG rad; outside it, and for inf and NaN, the result is NaN. */
#define HELI_TRIG_F32_MAX_ARG {float_literal(repr(MAX_ARG))}

#ifdef __cplusplus
extern "C" {{
#endif

float {FUNCTIONS["sin"]}(float x);
float {FUNCTIONS["cos"]}(float x);

#ifdef __cplusplus
}}
#endif
#endif /* HELI_TRIG_F32_H */
"""


def source(banner: str) -> str:
    """Text of ``heli_trig_f32.c``.

    Parameters
    ----------
    banner : str
        The generated-file banner.

    Returns
    -------
    str
        The source.
    """
    c = [float_literal(repr(x)) for x in pio2_parts()]
    two_over_pi = float_literal(repr(float(2 / mpmath.pi)))
    sin_terms = [_coef(n) for n in range(3, SIN_DEGREE + 1, 2)]   # r^3 .. r^9
    cos_terms = [_coef(n) for n in range(4, COS_DEGREE + 1, 2)]   # r^4 .. r^10
    eb = reduction_error_bound()
    ts, tc = kernel_truncation_bounds()

    def horner(terms: list[str]) -> str:
        expr = terms[-1]
        for t in reversed(terms[:-1]):
            expr = f"({t} + (r2 * {expr}))"
        return expr

    n_plain = len(c) - 3  # C2 .. C(n-3) plain (exact); the last two exact parts with 2Sum; the rest
    subs = "\n".join(f"    r = r - (kf * HELI_TRIG_F32_C{i + 1});" for i in range(1, n_plain))
    two_sum = f"""
    {{
        /* r - k C{n_plain + 1} - k C{n_plain + 2} - k C{n_plain + 3}, rounded once: the errors of the two
         * subtractions (2Sum, exact in round-to-nearest) added back with k C{n_plain + 3} */
        const float p1 = kf * HELI_TRIG_F32_C{n_plain + 1};
        const float p2 = kf * HELI_TRIG_F32_C{n_plain + 2};
        const float s1 = r - p1;
        const float b1 = s1 - r;
        const float e1 = (r - (s1 - b1)) + ((-p1) - b1);
        const float s2 = s1 - p2;
        const float b2 = s2 - s1;
        const float e2 = (s1 - (s2 - b2)) + ((-p2) - b2);
        r = s2 + ((e1 + e2) - (kf * HELI_TRIG_F32_C{n_plain + 3}));
    }}"""
    parts = "\n".join(f"#define HELI_TRIG_F32_C{i + 1} {v}" for i, v in enumerate(c))
    return f"""{banner}#include "{STEM}.h"

#include <math.h>
#include <stdint.h>

/* pi/2 = C1 + ... + C{len(c)}: C1..C{len(c) - 1} have {PART_BITS} significant bits (k * Ci is exact for
 * k < 2^{MAX_ARG_LOG2}), C{len(c)} is the float nearest the rest. Error of the reduced argument r:
 * <= {eb:.1e} rad at |x| = 2^{MAX_ARG_LOG2} plus one rounding relative to |r|. */
{parts}
#define HELI_TRIG_F32_TWO_OVER_PI {two_over_pi}
/* below 2^-12, |sin x - x| / |x| <= x^2 / 6 < 2^-24 / 6: x itself is sin x rounded to float */
#define HELI_TRIG_F32_SIN_TINY {float_literal(repr(2.0 ** -12))}

/* |x| - k pi/2 for 0 <= ax <= HELI_TRIG_F32_MAX_ARG, and k mod 4. */
static float heli_trig_f32_reduce(float ax, uint32_t *quadrant)
{{
    const float y = (ax * HELI_TRIG_F32_TWO_OVER_PI) + 0.5f;
    const int32_t k = (int32_t)y;  /* 0 <= y < 2^{MAX_ARG_LOG2}: in range */
    const float kf = (float)k;
    float r = ax - (kf * HELI_TRIG_F32_C1);
{subs}{two_sum}
    *quadrant = ((uint32_t)k) & 3u;
    return r;
}}

/* Taylor polynomial of sin to degree {SIN_DEGREE} (relative truncation error <= {ts:.1e} for |r| <= {R_MAX:.4f}). */
static float heli_trig_f32_sin_kernel(float r)
{{
    const float r2 = r * r;
    return r + ((r * r2) * {horner(sin_terms)});
}}

/* Taylor polynomial of cos to degree {COS_DEGREE} (relative truncation error <= {tc:.1e} for |r| <= {R_MAX:.4f}). */
static float heli_trig_f32_cos_kernel(float r)
{{
    const float r2 = r * r;
    return (1.0f - (0.5f * r2)) + ((r2 * r2) * {horner(cos_terms)});
}}

float {FUNCTIONS["sin"]}(float x)
{{
    const float ax = (x < 0.0f) ? -x : x;
    uint32_t q = 0u;
    float s;
    float r;
    if (!(ax <= HELI_TRIG_F32_MAX_ARG)) {{  /* outside the domain, inf, NaN */
        return NAN;
    }}
    if (ax < HELI_TRIG_F32_SIN_TINY) {{  /* x is sin(x) rounded (also -0 for -0) */
        return x;
    }}
    r = heli_trig_f32_reduce(ax, &q);
    if (q == 0u) {{
        s = heli_trig_f32_sin_kernel(r);
    }} else if (q == 1u) {{
        s = heli_trig_f32_cos_kernel(r);
    }} else if (q == 2u) {{
        s = -heli_trig_f32_sin_kernel(r);
    }} else {{
        s = -heli_trig_f32_cos_kernel(r);
    }}
    return (x < 0.0f) ? -s : s;
}}

float {FUNCTIONS["cos"]}(float x)
{{
    const float ax = (x < 0.0f) ? -x : x;
    uint32_t q = 0u;
    float c;
    float r;
    if (!(ax <= HELI_TRIG_F32_MAX_ARG)) {{  /* outside the domain, inf, NaN */
        return NAN;
    }}
    r = heli_trig_f32_reduce(ax, &q);
    if (q == 0u) {{
        c = heli_trig_f32_cos_kernel(r);
    }} else if (q == 1u) {{
        c = -heli_trig_f32_sin_kernel(r);
    }} else if (q == 2u) {{
        c = -heli_trig_f32_cos_kernel(r);
    }} else {{
        c = heli_trig_f32_sin_kernel(r);
    }}
    return c;
}}
"""


def files(banner: str) -> dict[str, str]:
    """The two generated files by name.

    Parameters
    ----------
    banner : str
        The generated-file banner (precision float32).

    Returns
    -------
    dict of str to str
        ``heli_trig_f32.h`` and ``heli_trig_f32.c``.
    """
    return {f"{STEM}.h": header(banner), f"{STEM}.c": source(banner)}
