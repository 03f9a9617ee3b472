"""The float32 variant's sin and cos (generated/heli_trig_f32.c from codegen/trig_f32.py) against mpmath.

Measured in float ulps of the exact value at the float input, over the whole domain |x| <= 2^18 (uniform,
log-uniform from 1e-6, and the floats nearest to k pi/2, where the reduction cancels most), plus the
domain's edges and what lies outside it (NaN, never a wrong number), and the worst floats of an exhaustive
sweep (docs/float32.md: at most 1.58 ulps over every float of [2^-12, 2^18]); the bound asserted is 3 ulps
(newlib's sinf/cosf, which these replace on the target, are within 1 ulp of glibc's).
"""

from __future__ import annotations

import ctypes

import mpmath
import numpy as np
import pytest
from heli_ptc.codegen import trig_f32
from heli_ptc.codegen.loader import build_shared
from heli_ptc.codegen.loader_f32 import FLOAT32_FLAGS

#: Asserted accuracy in float ulps of the exact result.
ULP_BOUND = 3.0
N = 4000


@pytest.fixture(scope="module")
def trig():
    lib = ctypes.CDLL(str(build_shared(flags=FLOAT32_FLAGS, pattern=f"{trig_f32.STEM}.c")))
    fns = {}
    for py, c in trig_f32.FUNCTIONS.items():
        f = getattr(lib, c)
        f.restype, f.argtypes = ctypes.c_float, [ctypes.c_float]
        fns[py] = f
    return fns


def _ulps(f, g, xs: np.ndarray) -> np.ndarray:
    """|f(x) - g(x)| in float ulps of the exact value g(x), x rounded to float first (n,)."""
    mpmath.mp.dps = 40
    out = np.empty(len(xs))
    for i, x in enumerate(xs.astype(np.float32)):
        exact = g(mpmath.mpf(float(x)))
        out[i] = abs(float(mpmath.mpf(f(float(x))) - exact)) / float(np.spacing(np.float32(abs(float(exact)))))
    return out


def _points(rng: np.random.Generator) -> dict[str, np.ndarray]:
    m = trig_f32.MAX_ARG
    k = rng.integers(1, int(m * 2 / np.pi), N)
    return {"uniform |x| <= 2^18": rng.uniform(-m, m, N),
            "uniform |x| <= 201": rng.uniform(-201.0, 201.0, N),
            "log-uniform 1e-6 .. 2^18": np.exp(rng.uniform(np.log(1e-6), np.log(m), N)) * rng.choice([-1, 1], N),
            "nearest k pi/2": (k * np.pi / 2).astype(np.float32).astype(np.float64)}


@pytest.mark.parametrize("fn", ["sin", "cos"])
def test_within_3_ulps_over_the_domain(trig, fn, record_property):
    rng = np.random.default_rng(20261215)
    worst = {}
    for label, xs in _points(rng).items():
        e = _ulps(trig[fn], getattr(mpmath, fn), xs)
        worst[label] = round(float(e.max()), 3)
        assert e.max() <= ULP_BOUND, (fn, label, xs[np.argmax(e)], e.max())
    record_property(f"{fn}_ulps", worst)


#: The worst floats of an exhaustive sweep of [2^-12, 2^18] (both signs, against glibc's double sin/cos)
#: with the reduction before its 2Sum tail: floats within 1e-7 rad of a multiple of pi/2 at large k, where
#: the rounding of k C5 (6e-13 rad) was 4 to 20.5 ulps of the result (x, function).
WORST_BEFORE_2SUM = [(105032.867, "sin"), (210065.734, "sin"), (52516.4336, "cos"), (153072.531, "cos"),
                     (249151.859, "cos"), (231244.781, "cos"), (252423.828, "sin"), (96079.3281, "sin")]


@pytest.mark.parametrize("x, fn", WORST_BEFORE_2SUM)
def test_within_3_ulps_next_to_the_zeros_at_large_k(trig, x, fn):
    e = _ulps(trig[fn], getattr(mpmath, fn), np.array([x, -x]))
    assert e.max() <= ULP_BOUND, (fn, x, e)


def test_special_values_and_outside_the_domain_are_nan_or_exact(trig):
    s, c = trig["sin"], trig["cos"]
    assert s(0.0) == 0.0 and c(0.0) == 1.0
    assert np.signbit(np.float32(s(-0.0)))  # sin is odd: sin(-0) = -0
    m = trig_f32.MAX_ARG
    assert np.isfinite(s(m)) and np.isfinite(c(-m))  # the edge is inside
    for x in (np.nextafter(np.float32(m), np.float32(np.inf)), -2.0 * m, 1e30, np.inf, -np.inf, np.nan):
        assert np.isnan(s(float(x))) and np.isnan(c(float(x))), x


def test_constants_are_what_the_reduction_needs():
    """C1..C4 have PART_BITS significant bits (k C_i exact for k < 2^MAX_ARG_LOG2); the parts sum to pi/2."""
    parts = trig_f32.pio2_parts()
    for c in parts[:-1]:
        man = abs(c) / 2.0 ** np.floor(np.log2(abs(c)))
        assert (man * 2 ** (trig_f32.PART_BITS - 1)).is_integer(), c
    for c in parts:
        assert float(np.float32(c)) == c
    mpmath.mp.dps = 40
    assert abs(sum(mpmath.mpf(c) for c in parts) - mpmath.pi / 2) < 2.0 ** -24 * abs(parts[-1])  # 48+ bits
    assert trig_f32.MAX_ARG_LOG2 + trig_f32.PART_BITS <= 24
    assert int(trig_f32.MAX_ARG * 2 / np.pi + 1) < 2 ** trig_f32.MAX_ARG_LOG2
