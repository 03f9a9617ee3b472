"""The control law at the edges of its domain, and its pointwise invariants (issue 5).

* ``heli_law_edges`` (harness/tests/law_edges/law_edges.c) drives the C
  wrapper (heli_law_init / heli_law_step) through t at, just before and long
  after t_p for freeze times from 0 to just below t_p, psi not frozen,
  states at and far beyond the rig limits, tiny bounds, huge gains, zero,
  negative, tiny and huge estimates, NaN anywhere: each case gives finite
  voltages within the amplifier limits, or a named error with 0 V left.
* Property tests (Hypothesis, seeded) on the generated heli_ctrl_step via
  codegen.loader.GeneratedLib: |h_i| < q_i, |h_p(u_p)| < q_p, |h_y(u_y)| < q_y,
  |V| within +-24/+-15 V, and the estimate derivatives exactly (5.25)-(5.28)
  recomputed in NumPy from the outputs (diag).

Rounding: q tanh(x/q) equals q exactly in double once |x/q| > ~19.06
(tanh rounds to 1), so the strict bound |h| < q is asserted where
|x/q| < 18 and |h| <= q everywhere.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
from heli_ptc.models import signals
from heli_ptc.models.scenario import load_vectors
from heli_ptc.tools import harness
from hypothesis import given, settings
from hypothesis import strategies as st

ROOT = Path(__file__).resolve().parent.parent
PAPER = ROOT / "scenarios" / "paper.json"
LINE = re.compile(r"CASE (\S+) init=(-?\d+) step=(-?\d+) v=(\S+),(\S+) finite=(\d) msg=(.*)")


@pytest.fixture(scope="module")
def edges() -> dict[str, tuple[int, int, float, float, str]]:
    """Run heli_law_edges on the paper scenario; case name -> (init rc, step rc, V_p, V_y, message)."""
    bdir = harness.build("rig", targets=("heli_law_edges",))
    r = harness._run([str(bdir / "heli_law_edges"), str(PAPER)])
    assert r.returncode == 0, r.stderr
    out = {}
    for ln in r.stdout.splitlines():
        m = LINE.match(ln)
        assert m, ln
        out[m[1]] = (int(m[2]), int(m[3]), float(m[4]), float(m[5]), m[7])
    assert len(out) >= 60
    return out


def test_every_edge_case_is_finite_or_a_named_error(edges: dict) -> None:
    for name, (irc, src, vp, vy, msg) in edges.items():
        assert math.isfinite(vp) and math.isfinite(vy), name
        if irc == 0 and src == 0:
            assert abs(vp) <= 24.0 and abs(vy) <= 15.0, name
        else:
            assert (vp, vy) == (0.0, 0.0), name  # SAFETY: 0 V left when refused
            assert msg, f"{name}: error without a message"


def test_time_edges_are_computed(edges: dict) -> None:
    """At, just before and long after t_p, for every freeze time below t_p: a finite law."""
    cases = {k: v for k, v in edges.items() if k.startswith("time_")}
    assert len(cases) >= 40
    assert all(v[0] == 0 and v[1] == 0 for v in cases.values())


def test_refusals_are_named(edges: dict) -> None:
    for name in ("unfrozen_ts_eq_tp", "unfrozen_ts_gt_tp", "negative_ts"):
        assert edges[name][0] == 4 and "timing.ts" in edges[name][4]
    for name in ("rho0_zero", "rho0_negative"):
        assert edges[name][0] == 4 and "rho_hat(0) must be > 0" in edges[name][4]
    assert edges["nan_gain"][0] == 4 and "non-finite" in edges["nan_gain"][4]
    for name in ("nan_state", "inf_state", "nan_time", "nan_estimate"):
        assert edges[name][1] == 1 and "non-finite input" in edges[name][4]
    for name in ("extreme_state", "all_est_huge"):  # overflow inside the law
        assert edges[name][1] == 2 and "non-finite" in edges[name][4]


def test_non_positive_rho_hat_during_a_run_is_refused(edges: dict) -> None:
    """rho_hat <= 0 reached during a run: heli_law_step refuses with a named error and 0 V.

    heli_law_init refuses rho_hat(0) <= 0; an estimate that drifts to 0 or
    below later would give no input (rho = 0) or the opposite input (rho < 0).
    """
    for name in ("rho_hat_zero_in_step", "rho_hat_negative_in_step", "rho_hat_huge_negative_in_step",
                 "all_est_zero", "all_est_negative", "all_est_huge_negative"):
        irc, src, vp, vy, msg = edges[name]
        assert (irc, src, vp, vy) == (0, 5, 0.0, 0.0), name
        assert "rho_hat <= 0" in msg, name
    # a tiny positive estimate is still a valid (weak) law
    assert edges["rho_hat_tiny_in_step"][1] == 0


# ------------------------------------------------------------ property tests

PC, DIAG = signals.PC, signals.DIAG
SETTINGS = settings(max_examples=150, deadline=None, derandomize=True)


@pytest.fixture(scope="module")
def base():
    """Paper scenario vectors (ts = 0.5)."""
    return load_vectors(PAPER, {"timing.ts": 0.5})


def _theta(z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    th, thd, psd = signals.Z.pick(z, "theta", "theta_dot", "psi_dot")
    s, c = math.sin(th), math.cos(th)
    return np.array([-thd, -c, -psd ** 2 * c * s]), np.array([-psd, thd * psd * c * s])


finite = st.floats(allow_nan=False, allow_infinity=False, width=64)


@SETTINGS
@given(t=st.floats(0.0, 30.0), zin=st.lists(st.floats(-3.0, 3.0), min_size=4, max_size=4),
       zw=st.floats(-50.0, 50.0), est_scale=st.floats(-3.0, 3.0),
       rho=st.lists(st.floats(1e-3, 1.0), min_size=2, max_size=2),
       gains=st.lists(st.floats(0.1, 100.0), min_size=4, max_size=4),
       q=st.lists(st.floats(0.01, 50.0), min_size=4, max_size=4), ts=st.floats(0.0, 0.999))
def test_pointwise_invariants(clib, base, t: float, zin: list[float], zw: float, est_scale: float,
                              rho: list[float], gains: list[float], q: list[float], ts: float) -> None:
    pc = base.pc.copy()
    for i, n in enumerate(("gamma1", "gamma2", "gamma3", "gamma4")):
        pc[PC.index(n)] = gains[i]
    for i, n in enumerate(("q1", "qp", "q2", "qy")):
        pc[PC.index(n)] = q[i]
    pc[PC.index("ts")] = ts * pc[PC.index("tp")]
    th, thd, ps, psd = zin
    zz = np.array(signals.Z.pack({"theta": th, "theta_dot": thd * zw, "psi": ps, "psi_dot": psd * zw}))
    phi = signals.X.pick(base.x0, "phi1_0", "phi1_1", "phi1_2", "phi2_0", "phi2_1")
    est = np.array(signals.EST.pack({**{n: p * est_scale + est_scale for n, p in
                                        zip(("phi1_0", "phi1_1", "phi1_2", "phi2_0", "phi2_1"), phi, strict=True)},
                                     "rho1": rho[0], "rho2": rho[1]}))
    (r,) = clib.heli_reference(t, base.refp)
    u, hu, v_cmd, v, est_dot, diag = clib.heli_ctrl_step(t, zz, r, est, pc, base.pp)
    d = dict(zip(DIAG.names, diag, strict=True))
    for h, s_, qq in ((d["h1"], d["sigma1"], q[0]), (d["h2"], d["sigma2"], q[2]),
                      (hu[0], u[0], q[1]), (hu[1], u[1], q[3])):
        if not math.isfinite(s_):
            continue
        assert abs(h) <= qq
        if abs(s_ / qq) < 18.0:
            assert abs(h) < qq
    assert abs(v[0]) <= 24.0 and abs(v[1]) <= 15.0
    # (5.25)-(5.28) recomputed independently
    t1, t2 = _theta(zz)
    xi1 = pc[[PC.index(f"xi1_{i}{j}") for i in range(3) for j in range(3)]].reshape(3, 3)
    xi2 = pc[[PC.index(f"xi2_{i}{j}") for i in range(2) for j in range(2)]].reshape(2, 2)
    want = np.concatenate([xi1 @ t1 * d["x2"], xi2 @ t2 * d["x4"],
                           [-pc[PC.index("ups1")] * d["ubar_p"] * d["x2"],
                            -pc[PC.index("ups2")] * d["ubar_y"] * d["x4"]]])
    np.testing.assert_allclose(est_dot, want, rtol=1e-12, atol=1e-12 * (1 + np.abs(want).max()))
    # u = rho_hat * u_bar (5.23)-(5.24)
    np.testing.assert_allclose(u, [rho[0] * d["ubar_p"], rho[1] * d["ubar_y"]], rtol=1e-14, atol=0)
