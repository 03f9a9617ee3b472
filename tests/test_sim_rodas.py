"""heli_sim's variable-step integrator (sim.integrator = "rodas5p", harness/src/simulate.c) and the
in-process simulator tools/sim_api.py.

* The whole run against a tighter independent reference (SciPy Radau, rtol 1e-11, atol 1e-13, restarted at
  t_s, tools/reference.stiff_trajectory) over 0..12 s of the paper scenario (t_s = 9.9, t_p = 10), by time
  window: before t_s, around t_s, after t_p. The error is asserted within ERR_FACTOR x rtol.
* sim.integrator selects it from the scenario (both readers), --integrator from the command line; rk4 stays
  the default (its bit-exact checks are tests/test_sim.py).
* simulate() equals heli_sim's CSV bit for bit for both integrators; its inputs are validated.
* No heap allocation in the run: equal allocation counts for a 2 s and a 12 s run (LD_PRELOAD probe).
"""

from __future__ import annotations

import json
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from heli_ptc.models import scenario, signals
from heli_ptc.tools import harness, sim_api
from heli_ptc.tools import reference as R

ROOT = Path(__file__).resolve().parent.parent
PAPER = ROOT / "scenarios" / "paper.json"
X_COLS = [R.COL[n] for n in signals.X.names]
RTOL, ATOL = 1e-8, 1e-10
#: Asserted bound on the max-norm state error, as a multiple of rtol (measured at rtol 1e-8 on 0..12 s:
#: 1.4e-9 before t_s, 5e-10 around t_s, 1e-9 after t_p, i.e. 0.14 rtol; on 0..30 s 1.4e-9).
ERR_FACTOR = 1.0
T_END = 12.0
WINDOWS = {"before t_s (t < 9.85)": (0.0, 9.85), "around t_s (9.85 <= t < 10)": (9.85, 10.0),
           "after t_p (t >= 10)": (10.0, np.inf)}


@pytest.fixture(scope="module")
def bindir() -> Path:
    return harness.build("equiv")


def _scenario(tmp: Path, name: str, sim: dict[str, Any]) -> Path:
    d = json.loads(PAPER.read_text())
    d["sim"].update(sim)
    p = tmp / f"{name}.json"
    p.write_text(json.dumps(d))
    return p


def _sim(bindir: Path, *args: str | Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([str(bindir / "heli_sim"), *map(str, args)], capture_output=True, text=True)


@pytest.fixture(scope="module")
def rodas_run(bindir: Path, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, np.ndarray, str]:
    tmp = tmp_path_factory.mktemp("rodas")
    sc = _scenario(tmp, "rodas", {"integrator": "rodas5p", "rtol": RTOL, "atol": ATOL, "t_end": T_END})
    out = tmp / "rodas.csv"
    r = _sim(bindir, sc, "-o", out, "--stats")
    assert r.returncode == 0, r.stderr
    return sc, R.read_csv(out), r.stderr


def test_rodas_against_radau_by_window(rodas_run: tuple[Path, np.ndarray, str]) -> None:
    sc, rows, stats = rodas_run
    vec = scenario.load_vectors(sc)
    t = rows[:, R.COL["t"]]
    assert t[-1] == T_END and np.array_equal(t, np.arange(0, 120001, 10) * 1e-4)  # rows at k dt, k % decimate == 0
    pick = slice(None, None, 10)  # every 10 ms, plus the rows around t_s
    sel = np.union1d(np.arange(t.size)[pick], np.flatnonzero((t > 9.8) & (t < 10.1)))
    ref = R.stiff_trajectory(vec, t[sel], rtol=1e-11, atol=1e-13)
    err = np.abs(rows[sel][:, X_COLS] - ref.x).max(axis=1)
    by_window = {name: float(err[(t[sel] >= a) & (t[sel] < b)].max()) for name, (a, b) in WINDOWS.items()}
    print(f"\nrodas5p rtol {RTOL:g} atol {ATOL:g} vs Radau 1e-11: {by_window}; {stats.strip()}")
    for name, e in by_window.items():
        assert e <= ERR_FACTOR * RTOL, (name, e)


def test_rodas_counts_reported(rodas_run: tuple[Path, np.ndarray, str]) -> None:
    stats = rodas_run[2]
    steps = int(stats.split("steps ")[1].split(",")[0])
    assert "rodas5p" in stats and 500 < steps < 20000, stats  # RK4 takes 120000 here


def test_tolerance_is_honoured(bindir: Path, tmp_path: Path) -> None:
    """Tighter tolerances give smaller differences to a very tight run (rtol 1e-12): the control works."""
    runs = {}
    for rtol in (1e-6, 1e-8, 1e-12):
        sc = _scenario(tmp_path, f"r{rtol:g}", {"integrator": "rodas5p", "rtol": rtol, "atol": rtol * 1e-2,
                                                "t_end": 3.0})
        r = _sim(bindir, sc, "-o", tmp_path / f"r{rtol:g}.csv")
        assert r.returncode == 0, r.stderr
        runs[rtol] = R.read_csv(tmp_path / f"r{rtol:g}.csv")[:, X_COLS]
    e6 = np.abs(runs[1e-6] - runs[1e-12]).max()
    e8 = np.abs(runs[1e-8] - runs[1e-12]).max()
    assert e8 < e6 / 10 and e8 <= RTOL, (e6, e8)


def test_integrator_flag_and_key_agree(bindir: Path, tmp_path: Path) -> None:
    by_key = _scenario(tmp_path, "key", {"integrator": "rodas5p", "t_end": 2.0})
    plain = _scenario(tmp_path, "plain", {"t_end": 2.0})
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    assert _sim(bindir, by_key, "-o", a).returncode == 0
    assert _sim(bindir, plain, "-o", b, "--integrator", "rodas5p").returncode == 0
    assert a.read_bytes() == b.read_bytes()
    r = _sim(bindir, plain, "--integrator", "euler")
    assert r.returncode == 2 and "--integrator: expected rk4 or rodas5p" in r.stderr


def test_readers_agree_on_the_keys(tmp_path: Path) -> None:
    sc = _scenario(tmp_path, "k", {"integrator": "rodas5p", "rtol": 3e-7, "atol": 2e-9})
    v = scenario.load(sc)
    assert (v["sim.integrator"], v["sim.rtol"], v["sim.atol"]) == ("rodas5p", 3e-7, 2e-9)
    with pytest.raises(scenario.ScenarioError, match="sim.integrator: expected one of rk4, rodas5p"):
        scenario.load(_scenario(tmp_path, "bad", {"integrator": "rk5"}))


@pytest.mark.parametrize("integrator,t_end", [("rk4", 1.0), ("rodas5p", 12.0)])
def test_simulate_equals_heli_sim_bit_for_bit(bindir: Path, tmp_path: Path, integrator: str, t_end: float) -> None:
    sc = _scenario(tmp_path, integrator, {"integrator": integrator, "t_end": t_end, "rtol": RTOL, "atol": ATOL})
    out = tmp_path / f"{integrator}.csv"
    r = _sim(bindir, sc, "-o", out)
    assert r.returncode == 0, r.stderr
    rows = R.read_csv(out)
    res = sim_api.simulate(scenario.load_vectors(sc))
    assert res.t.view(np.uint64).tolist() == rows[:, R.COL["t"]].view(np.uint64).tolist()
    assert np.array_equal(res.x.view(np.uint64), rows[:, X_COLS].view(np.uint64))
    assert res.stats["steps"] > 0


def test_simulate_perturbed_initial_state() -> None:
    v = scenario.load_vectors(PAPER)
    x0 = v.x0.copy()
    x0[signals.X.index("theta")] += 0.01
    a = sim_api.simulate(v, "rodas5p", t_end=2.0, rtol=1e-8, atol=1e-10)
    b = sim_api.simulate(v, "rodas5p", x0=x0, t_end=2.0, rtol=1e-8, atol=1e-10)
    assert a.x[0, signals.X.index("theta")] + 0.01 == b.x[0, signals.X.index("theta")]
    assert not np.array_equal(a.x[-1], b.x[-1])


def test_simulate_validates_inputs() -> None:
    v = scenario.load_vectors(PAPER)
    with pytest.raises(ValueError, match="integrator: expected one of rk4, rodas5p"):
        sim_api.simulate(v, "euler")
    with pytest.raises(ValueError, match=r"x0: expected shape \(11,\)"):
        sim_api.simulate(v, "rk4", x0=np.zeros(3))
    with pytest.raises(ValueError, match="x0: not finite"):
        sim_api.simulate(v, "rk4", x0=np.full(signals.X.size, np.nan))
    with pytest.raises(ValueError, match="decimate must be >= 1"):
        sim_api.simulate(v, "rk4", decimate=0)
    with pytest.raises(ValueError, match="rodas5p needs rtol, atol > 0"):
        sim_api.simulate(v, "rodas5p", rtol=-1.0)


def test_no_heap_allocation_in_the_run(tmp_path: Path) -> None:
    rigbin = harness.build("rig", targets=("heli_sim", "heli_alloc_probe"))
    counts = []
    for t_end in (2.0, 12.0):
        sc = _scenario(tmp_path, f"a{t_end:g}", {"integrator": "rodas5p", "t_end": t_end})
        out = tmp_path / f"a{t_end:g}.alloc"
        r = subprocess.run([str(rigbin / "heli_sim"), str(sc), "-o", str(tmp_path / "a.csv"), "--decimate", "100"],
                           capture_output=True, text=True,
                           env={"LD_PRELOAD": str(rigbin / "libheli_alloc_probe.so"), "HELI_ALLOC_PROBE_OUT": str(out)})
        assert r.returncode == 0, r.stderr
        words = out.read_text().split()
        counts.append({words[i]: int(words[i + 1]) for i in range(0, len(words), 2)})
    assert counts[0]["malloc"] > 0 and counts[0] == counts[1], counts
