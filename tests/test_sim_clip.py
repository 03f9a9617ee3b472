"""The amplifier clip in the variable-step simulator: the branch frozen per step, switches located.

* The branches of the clip (models/plant.py ``clip_mode``, ``clip_in_mode``, ``clip_margin``) are the
  clip itself: ``clip(v) == clip_in_mode(v, clip_mode(v))`` and the margin is >= 0 exactly in the own
  branch, on values around and on the limits.
* ``heli_cl_clip`` in the clip's own branch is ``heli_cl_rhs`` bit for bit (so the frozen-branch loop is
  the exact-clip loop wherever the branch is the clip's own).
* The fast reference (0.5 Hz, pitch 30 deg, yaw 60 deg; tools/bench_sim.py) over its first 2 s, where
  both amplifier channels switch: RODAS5P (harness/src/simulate.c) locates as many switches as the Radau
  reference (tools/reference.stiff_trajectory, SciPy's events) and agrees with it at rtol 1e-12 to the
  bound stated below.
"""

from __future__ import annotations

import json

import casadi as ca
import numpy as np
import pytest
from heli_ptc.models import plant, scenario
from heli_ptc.models.backend import CasadiBackend as B

from heli_ptc import ROOT

FAST = {"pitch_freq_hz": 0.5, "yaw_freq_hz": 0.5, "pitch_amp_deg": 30.0, "yaw_amp_deg": 60.0}
T_END = 2.0
RTOL = 1e-10
#: Max-norm state error on the 10 ms grid vs Radau at rtol 1e-12, stated (measured 2.8e-10 over 0..3 s).
BOUND = 2e-9


def test_branches_are_the_clip() -> None:
    v, lim, m = ca.SX.sym("v"), ca.SX.sym("lim"), ca.SX.sym("m")
    f = ca.Function("f", [v, lim, m], [plant.clip(B, v, lim), plant.clip_mode(B, v, lim),
                                       plant.clip_in_mode(B, v, lim, m), plant.clip_margin(B, v, lim, m)])
    lim0 = 15.0
    vs = np.concatenate([np.linspace(-40, 40, 801), [lim0, -lim0, np.nextafter(lim0, 0), np.nextafter(lim0, 99),
                                                     -np.nextafter(lim0, 0), -np.nextafter(lim0, 99), 0.0]])
    for x in vs:
        c, own = (float(q) for q in f(x, lim0, 0.0)[:2])
        assert float(f(x, lim0, own)[2]) == c, x
        for mode in (-1.0, 0.0, 1.0):
            margin = float(f(x, lim0, mode)[3])
            if mode == own:
                assert margin >= 0.0, (x, mode, margin)
            elif margin > 0.0:
                pytest.fail(f"v = {x!r}: positive margin {margin} in branch {mode}, the clip's is {own}")
    assert np.isnan(float(f(np.nan, lim0, 0.0)[0]))  # a NaN command passes, as clip() lets it


@pytest.fixture(scope="module")
def fast_vec(tmp_path_factory: pytest.TempPathFactory) -> scenario.Vectors:
    d = json.loads((ROOT / "scenarios" / "paper.json").read_text())
    d["reference"].update(FAST)
    d["sim"]["t_end"] = T_END
    p = tmp_path_factory.mktemp("clip") / "fast.json"
    p.write_text(json.dumps(d))
    return scenario.load_vectors(p)


def test_own_branch_is_the_exact_clip(fast_vec: scenario.Vectors) -> None:
    from heli_ptc.tools import reference as R
    from heli_ptc.tools import sim_api

    r = sim_api.simulate(fast_vec, "rodas5p", decimate=10, rtol=1e-8, atol=1e-10)
    clip, rhs = R.function("heli_cl_clip").map(r.t.size), R.function("heli_cl_rhs").map(r.t.size)
    a = (fast_vec.refp, fast_vec.pc, fast_vec.pp, fast_vec.pp_true)
    own = np.array(clip(r.t, r.x.T, np.zeros((2, r.t.size)), *a)[2])
    assert (own != 0).any(axis=1).all(), "both channels should clip somewhere on these rows"
    f_own = np.array(clip(r.t, r.x.T, own, *a)[0])
    assert np.array_equal(f_own.view(np.uint64), np.array(rhs(r.t, r.x.T, *a)).view(np.uint64))
    f_other = np.array(clip(r.t, r.x.T, np.where(own == 0, 1.0, 0.0), *a)[0])
    assert not np.array_equal(f_other, f_own)  # the branch input is really used


@pytest.fixture(scope="module")
def radau(fast_vec: scenario.Vectors):
    from heli_ptc.tools import reference as R

    t = np.arange(0, int(round(T_END / 1e-2)) + 1) * 1e-2
    return R.stiff_trajectory(fast_vec, t, rtol=1e-12, atol=1e-14)


def test_fast_reference_switches_located(fast_vec: scenario.Vectors, radau) -> None:
    from heli_ptc.tools import sim_api

    r = sim_api.simulate(fast_vec, "rodas5p", decimate=100, rtol=RTOL, atol=RTOL * 1e-2)
    err = float(np.max(np.abs(r.x - radau.x)))
    print(f"\nfast reference 0..{T_END:g} s: rodas5p rtol {RTOL:g} vs Radau 1e-12: {err:.2e}; {r.stats}; "
          f"Radau switches {radau.n_restarts}")
    assert radau.n_restarts >= 4  # both channels enter and leave their limits here
    assert r.stats["events"] == radau.n_restarts
    assert r.stats["max_overshoot"] < 1e-6  # volts past the surface where a branch changed
    assert err <= BOUND, err


def test_no_heap_allocation_at_switches(tmp_path) -> None:
    """The switch location and restarts allocate nothing: heli_sim's malloc count does not grow with the
    number of located switches (0.5 s: 2 switches; 2 s: 5)."""
    import subprocess

    from heli_ptc.tools import harness

    rigbin = harness.build("rig", targets=("heli_sim", "heli_alloc_probe"))
    counts = []
    for t_end in (0.5, 2.0):
        d = json.loads((ROOT / "scenarios" / "paper.json").read_text())
        d["reference"].update(FAST)
        d["sim"].update(t_end=t_end, integrator="rodas5p", rtol=RTOL, atol=RTOL * 1e-2)
        sc = tmp_path / f"f{t_end:g}.json"
        sc.write_text(json.dumps(d))
        out = tmp_path / f"f{t_end:g}.alloc"
        r = subprocess.run([str(rigbin / "heli_sim"), str(sc), "-o", str(tmp_path / "f.csv"), "--decimate", "100",
                            "--stats"], capture_output=True, text=True,
                           env={"LD_PRELOAD": str(rigbin / "libheli_alloc_probe.so"), "HELI_ALLOC_PROBE_OUT": str(out)})
        assert r.returncode == 0, r.stderr
        assert "clip switches" in r.stderr and "clip switches 0 " not in r.stderr, r.stderr
        words = out.read_text().split()
        counts.append({words[i]: int(words[i + 1]) for i in range(0, len(words), 2)})
    assert counts[0]["malloc"] > 0 and counts[0] == counts[1], counts
