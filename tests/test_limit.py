"""The sample-rate limit in C (harness/src/limit.c) against its Python oracle tests/sampling_oracle.py.

Both run the same generated map (heli_sampled_step / heli_sampled_jac), so
the trajectories are identical (equiv build); the largest Lyapunov exponent
of the tangent dynamics is not bit-identical because numpy's ``J @ d`` sums
in another order, and this tangent problem is ill-conditioned: a 1e-9
perturbation of the start vector moves the exponent by about 0.02/s with the
velocity filter (it passes close to a cancellation near t = 22 s). Ideal
sensing agrees to better than 1e-3/s (1e-15/s far from the limit).
Tolerance: |lambda_C - lambda_Py| <=
``LYAP_TOL`` = 0.05/s. ``carried`` must agree exactly, and C's bisection
bracket [ts_max, ts_unstable] must be a bracket for Python too (Python
carries ts_max and does not carry ts_unstable): the two limits agree within
the bisection tolerance (0.01 s) without running Python's own bisection.
"""

from __future__ import annotations

import json
import math
import subprocess
from pathlib import Path

import pytest
import sampling_oracle as sampling
from heli_ptc.tools import harness, reference

ROOT = Path(__file__).resolve().parent.parent
PAPER = ROOT / "scenarios" / "paper.json"
LYAP_TOL = 0.05  # 1/s


@pytest.fixture(scope="module")
def sim() -> Path:
    """heli_sim of the equiv build."""
    return harness.build("equiv", targets=("heli_sim",)) / "heli_sim"


def c_json(sim: Path, *args: str) -> dict:
    """Run heli_sim with --limit or --limit-at and parse its JSON line."""
    r = subprocess.run([str(sim), str(PAPER), *args], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


def py_run(vec, T: float, ts: float, sensing: str) -> tuple[bool, float, float]:
    """the oracle's verdict at ts with ts_limit's horizon rule: (carried, lyapunov, clip fraction)."""
    vv = sampling.with_ts(vec, ts)
    run = sampling.simulate(vv, T, t_end=max(vec.t_end, ts + 5.0), sensing=sensing)
    return sampling.carried(vv, run), run.lyapunov, sampling.chatter(vv, run).clip_fraction


CASES = [
    # (rate Hz, sensing, C ts_max expected near, offsets for extra points)
    (1000.0, "filter", 2.56),
    (1000.0, "ideal", 9.40),
    (500.0, "ideal", None),
]


@pytest.mark.parametrize("rate,sensing,near", CASES, ids=[f"{int(r)}Hz-{s}" for r, s, _ in CASES])
def test_c_and_python_agree(sim: Path, paper, rate: float, sensing: str, near: float | None) -> None:
    """carried agrees at the C bracket and around it; Lyapunov exponents within LYAP_TOL; ts_max within tol."""
    T = 1.0 / rate
    lim = c_json(sim, "--limit", "--rate", f"{rate:g}", "--sensing", sensing)
    lo, hi = lim["ts_max"], lim["ts_unstable"]
    print(f"\nC limit {rate:g} Hz {sensing}: ts_max {lo:.4f} s (psi {lim['psi_max']:.4g}), "
          f"not carried from {hi:.4f} s, {lim['runs']} runs, {lim['cpu_s']:.2f} s CPU")
    assert 0.0 < lo < hi and hi - lo <= 0.01 + 1e-12
    assert lim["psi_max"] == pytest.approx(reference.psi_held(paper, lo), rel=1e-12)
    if near is not None:  # the documented limits of tests/sampling_oracle.py (its module docstring)
        assert abs(lo - near) < 0.02
    tp = float(paper.pc[sampling.PC_TP])
    # around the limit: the bracket, and points 5 % further from it in log(tp - ts)
    pts = [lo, hi, tp - (tp - lo) * 1.05, tp - (tp - hi) / 1.05]
    for ts in pts:
        c = c_json(sim, "--limit-at", repr(ts), "--rate", f"{rate:g}", "--sensing", sensing)
        ok, lyap, clip = py_run(paper, T, ts, sensing)
        print(f"  ts {ts:.4f}: C carried {c['carried']} lyap {c['lyapunov']:+.6f} clip {c['clip_fraction']:.4f} | "
              f"Py carried {ok} lyap {lyap:+.6f} clip {clip:.4f}")
        assert c["carried"] == ok, ts
        assert c["clip_fraction"] == pytest.approx(clip, abs=1e-12)
        assert c["diverged"] is False
        assert math.isfinite(lyap)
        assert abs(c["lyapunov"] - lyap) <= LYAP_TOL


def test_limit_at_rejects_bad_freeze_time(sim: Path) -> None:
    """--limit-at beyond t_p is bad input (exit 2), not a crash."""
    r = subprocess.run([str(sim), str(PAPER), "--limit-at", "10.5"], capture_output=True, text=True, timeout=30)
    assert r.returncode == 2 and "--limit-at" in r.stderr
