"""Where float32 breaks down (issue 16, docs/float32.md "Limits"): measured, with the numbers printed (-s)
and each finding asserted, so that a change in the generated float32 code that moves one shows here.

1. psi near its limit: the gain psi(t_s) = t_p / (t_p - t_s) the float law applies, with t_p, t_s, t given
   as floats, against the intended one (the double values);
2. large t in sin(2 pi f t): the reference of the rig scenario at t = k T with k T formed in float (as
   heli_period_f32 does), against the double reference at k T;
3. the tanh saturation: h_dot = (1 - tanh^2(sigma/q)) d sigma/dt once tanhf rounds to 1;
4. the estimates' forward-Euler sum est += T est_dot in float: the smallest increment that still counts.
"""

from __future__ import annotations

import ctypes
import ctypes.util

import mpmath
import numpy as np
import pytest
from heli_ptc.models import scenario, signals
from test_pointwise import N_POINTS, make_points

from heli_ptc import ROOT

PC, D = signals.PC, signals.DIAG


@pytest.fixture(scope="module")
def f32lib():
    from heli_ptc.codegen.loader_f32 import Float32Lib

    return Float32Lib()


def _ctrl_inputs(n: int) -> list[np.ndarray]:
    return [a[:n].copy() for a in make_points("heli_ctrl_step", N_POINTS)]


def test_psi_near_its_limit(f32lib):
    """The frozen gain psi(t_s) = t_p/(t_p - t_s) (psi_kind tp_over, m = 1): relative error against the
    intended gain when t_p - t_s shrinks. t_p = 10 s; psi is evaluated at t = t_s (frozen from there)."""
    gaps = 10.0 ** -np.arange(1, 7)
    inp = _ctrl_inputs(len(gaps))
    tp = 10.0
    pc = inp[4]
    pc[:, PC.index("tp")] = tp
    pc[:, PC.index("ts")] = tp - gaps
    pc[:, PC.index("psi_kind")] = signals.PSI_KINDS.index("tp_over")
    pc[:, PC.index("psi_m")] = 1.0
    inp[0][:, 0] = tp - gaps
    diag = f32lib("heli_ctrl_step", inp)[5]
    psi32 = diag[:, D.index("psi_t")].astype(np.float64)
    intended = tp / gaps
    rel = np.abs(psi32 / intended - 1)
    print("\npsi(t_s) in float32 vs intended, t_p = 10 s:")
    for g, p, e in zip(gaps, psi32, rel, strict=True):
        print(f"  t_p - t_s = {g:.0e} s: psi {p:.7g} (intended {tp / g:.7g}), relative error {e:.2e}")
    # float's spacing at 10 s is 9.5e-7 s: the gap itself is only known to +-4.8e-7 s
    assert rel[gaps >= 1e-3].max() < 1e-3, rel
    assert rel[gaps <= 1e-5].max() > 1e-2, rel  # the breakdown: a wrong gain by more than 1 %


def test_reference_phase_at_large_t(f32lib, clib):
    """The rig scenario's reference at t = k T, k T formed in float (heli_period_f32_step), vs double."""
    v = scenario.load_vectors(ROOT / "scenarios" / "rig.json")
    T = 1.0 / 1000.0
    rows = []
    for t0 in (10.0, 100.0, 1000.0, 3600.0, 36000.0):
        k = np.arange(round(t0 / T), round(t0 / T) + 2000)
        t32 = k.astype(np.float32) * np.float32(T)  # exact integer k below 2^24, then one float product
        r32 = f32lib("heli_reference", [t32.astype(np.float64)[:, None], np.tile(v.refp, (len(k), 1))])[0]
        (r64,) = clib.heli_reference(k * T, v.refp)
        e = np.degrees(np.abs(r32.astype(np.float64) - r64))
        dt = np.abs(t32.astype(np.float64) - k * T).max()
        rows.append((t0, dt, e[:, 0].max(), e[:, 1].max()))
    print("\nreference (15 deg, 0.05 Hz) at t = k T in float32 vs double:")
    for t0, dt, e0, e1 in rows:
        print(f"  t ~ {t0:7g} s: |t error| <= {dt:.2e} s, |zd1 error| <= {e0:.2e} deg, |zd1_dot error| <= {e1:.2e} "
              "deg/s")
    err = {t0: e0 for t0, _, e0, _ in rows}
    assert err[10.0] < 1e-5 and err[100.0] < 1e-4, err
    assert err[36000.0] > 1e-3, err  # the breakdown: milli-degree reference errors after 10 hours


def test_tanh_saturation():
    """h1_dot = (1 - tanh^2(sigma1/q1)) d sigma1/dt as the float law forms it, 1 - casadi_sq(tanhf(x)): once
    tanhf(x) rounds to 1 the factor is 0 (exact: 4 exp(-2|x|)); the absolute error stays below 2 ulp_f32(1) times
    |d sigma1/dt|, which is the floor the pointwise metric gives h1_dot (tests/test_pointwise.py)."""
    libm = ctypes.CDLL(ctypes.util.find_library("m"))
    libm.tanhf.restype = ctypes.c_float
    libm.tanhf.argtypes = (ctypes.c_float,)
    libm.tanh.restype = ctypes.c_double
    libm.tanh.argtypes = (ctypes.c_double,)
    x = np.linspace(0.0, 25.0, 2501)
    with mpmath.workdps(40):
        exact = np.array([float(1 - mpmath.tanh(mpmath.mpf(float(np.float32(xi)))) ** 2) for xi in x])
    t32 = np.array([libm.tanhf(float(xi)) for xi in x], dtype=np.float32)
    fac32 = (np.float32(1.0) - t32 * t32).astype(np.float64)
    t64 = np.array([libm.tanh(float(np.float32(xi))) for xi in x])
    fac64 = 1.0 - t64 * t64
    rel32 = np.abs(fac32 - exact) / exact
    zero32, zero64 = float(x[np.argmax(fac32 == 0.0)]), float(x[np.argmax(fac64 == 0.0)])
    worst_abs = float(np.max(np.abs(fac32 - exact)))
    x_worst = float(x[np.argmax(np.abs(fac32 - exact))])
    print(f"\n1 - tanh^2(x) in float32 (glibc tanhf): relative error > 1 % from x = "
          f"{float(x[np.argmax(rel32 > 0.01)]):.2f}, > 50 % from x = {float(x[np.argmax(rel32 > 0.5)]):.2f}, "
          f"exactly 0 from x = {zero32:.2f} (double: from x = {zero64:.2f}); largest absolute error "
          f"{worst_abs:.2e} at x = {x_worst:.2f} (ulp_f32(1) = {np.spacing(np.float32(1)):.2e})")
    assert 8.5 < zero32 < 9.5 < 18.0 < zero64
    assert worst_abs < 2 * np.spacing(np.float32(1))


def test_estimate_sum_smallest_increment():
    """est += T est_dot in float: an increment below half a float spacing of est is lost entirely."""
    T = np.float32(1e-3)
    print("\nsmallest |est_dot| that still moves est (T = 1 ms): ulp_f32(est) / (2 T)")
    for est in (0.01, 0.1, 1.0, 10.0, 100.0):
        lost = np.spacing(np.float32(est)) / 2 / T
        e = np.float32(est)
        assert e + T * np.float32(0.9 * lost) == e and e + T * np.float32(1.1 * lost) != e
        print(f"  |est| = {est:6g}: |est_dot| < {lost:.2e} /s is lost")
    # a constant est_dot just above the threshold at est = 1 accumulates with a bias (round to nearest)
    d = np.float32(3.5e-5)
    x32, n = np.float32(1.0), 30000
    for _ in range(n):
        x32 = np.float32(x32 + T * d)
    exact = 1.0 + n * float(T) * float(d)
    rel = abs(float(x32) - exact) / (exact - 1.0)
    print(f"  est = 1, est_dot = 3.5e-5 /s for 30 s: float sum {float(x32):.9f}, exact {exact:.9f} "
          f"(the increment is off by {rel:.0%})")
    assert rel > 0.1
