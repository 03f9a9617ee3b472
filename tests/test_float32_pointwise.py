"""The float32 period exports (generated/*_f32.c) against the 50-digit reference, in float ulps (issue 16 goal:
>= 99.9 % of the points within 8 float ulps).

Points: the generator of the double checks (tests/test_pointwise.py make_points, same seed), each input
rounded to float32 first; the reference (tools/mpref.py, 50 digits) is evaluated at those rounded inputs,
so the error measured is the float32 evaluation's alone (the rounding of the inputs is the caller's).

Metric (as the double checks', in float32 units): per point and output slot
``|c - exact| / ulp_f32(max(|exact|, floor))``, ulp_f32(x) = spacing of float32 at x, with
``floor = max(median over the points of |exact| in that slot, sum_i |x_i d f/d x_i|)`` (the input
condition: what a relative change of one unit in every input moves the output by; it is what makes
sin(2 pi f t) at t = 1000 t_p measurable, and outputs that cancel to near 0 measured against the size of
their terms) and, for the diag slots h1_dot, h2_dot, also |d sigma/dt| (tests/test_pointwise.py). A point
is within 8 ulps when every output slot of it is. docs/float32.md has the 10,000-point table
(HELI_F32_N_MP=10000) and the same statistics without the condition floor.
"""

from __future__ import annotations

import os

import mpmath
import numpy as np
import pytest
from heli_ptc.codegen.exports import PERIOD_EXPORTS, build, by_name
from test_pointwise import N_POINTS, _sigma_dot_floor, condition_floor, make_points

N_MP = int(os.environ.get("HELI_F32_N_MP", "1000"))
ULP_GOAL = 8.0
FRACTION_GOAL = 0.999


@pytest.fixture(scope="module")
def f32lib():
    from heli_ptc.codegen.loader_f32 import Float32Lib

    return Float32Lib()


@pytest.fixture(scope="module")
def mpref():
    from heli_ptc.tools.mpref import MpReference

    return MpReference()


def ulp_error_f32(c: np.ndarray, exact: np.ndarray, floor: np.ndarray) -> np.ndarray:
    """|c - exact| / spacing_f32(max(|exact|, floor)); c (N, m) float32, exact (N, m) mpf, floor broadcastable."""
    c64 = np.asarray(c, dtype=np.float64)
    diff = np.array([[float(abs(mpmath.mpf(float(ci)) - ei)) for ci, ei in zip(cr, er, strict=True)]
                     for cr, er in zip(c64, exact, strict=True)])
    scale = np.maximum(np.abs(exact.astype(float)), floor)
    return diff / np.spacing(scale.astype(np.float32)).astype(np.float64)


def study(name: str, f32lib, mpref, n: int) -> tuple[dict[str, np.ndarray], np.ndarray, list[np.ndarray]]:
    """Errors in float ulps by output port (n, size), the worst slot of each point (n,), and the inputs."""
    inputs = [a[:n].astype(np.float32).astype(np.float64) for a in make_points(name, N_POINTS)]
    outs = f32lib(name, inputs)
    exact = mpref.evaluate_many(name, inputs)
    cond = condition_floor(build(by_name(name), {"cse": True}), inputs)
    errs = {}
    for port, c, ex, cf in zip(by_name(name).outputs, outs, exact, cond, strict=True):
        floor = np.maximum(np.median(np.abs(ex.astype(float)), axis=0), cf)
        if name == "heli_ctrl_step" and port.name == "diag":
            floor = np.maximum(floor, _sigma_dot_floor(inputs, ex.astype(float)))
        errs[port.name] = ulp_error_f32(c, ex, floor)
    return errs, np.max(np.hstack(list(errs.values())), axis=1), inputs


@pytest.mark.parametrize("name", PERIOD_EXPORTS)
def test_float32_within_8_ulps_of_50_digits(name, f32lib, mpref, record_property):
    errs, worst, _ = study(name, f32lib, mpref, N_MP)
    table = {p: {"max": round(float(e.max()), 2), "p99.9": round(float(np.quantile(e, 0.999)), 2),
                 "within8": round(float(np.mean(np.max(e, axis=1) <= ULP_GOAL)), 5)} for p, e in errs.items()}
    frac = float(np.mean(worst <= ULP_GOAL))
    record_property("float32_ulps", table)
    print(f"\n{name} (float32, {N_MP} points): within {ULP_GOAL:g} ulps {frac:.4%}, worst {worst.max():.2f}; {table}")
    assert frac >= FRACTION_GOAL, (f"{name}: only {frac:.4%} of {N_MP} points within {ULP_GOAL:g} float ulps "
                                   f"(goal {FRACTION_GOAL:.1%}); worst {worst.max():.2f} at point "
                                   f"{int(np.argmax(worst))}; by port {table}")


def test_float32_is_really_single_precision(f32lib, clib):
    """Not a double evaluation in disguise: the float32 law differs from the double C by more than double
    rounding, and agrees with it to float accuracy."""
    name = "heli_ctrl_step"
    inputs = [a[:200].astype(np.float32).astype(np.float64) for a in make_points(name, N_POINTS)]
    u32 = f32lib(name, inputs)[0].astype(np.float64)
    u64 = clib.heli_ctrl_step(*inputs)[0]
    rel = np.abs(u32 - u64) / np.maximum(np.abs(u64), 1e-3)
    assert np.median(rel) > 1e-12, np.median(rel)
    assert np.median(rel) < 1e-5, np.median(rel)
