"""The C closed-loop simulator heli_sim (harness/src/sim_main.c).

* Continuous mode equals the symbolic reference bit for bit: the CasADi RK4
  step iterated inside CasADi (tools/reference.py, mapaccum, t_k = k*dt) over
  the full 30 s paper scenario, every step; every CSV column also equals the
  CasADi evaluation of reference + law at the written rows.
* Against an independent stiff integration (Radau, rtol 1e-10, atol 1e-12,
  restarted at t_s): RK4 at dt = 1e-4 agrees to about 8-9 digits.
* The paper scenario tracks by t_p within the constraints and voltage limits.
* Sampled mode (ZOH at 1 kHz) carries t_s = 9.0; at t_s = 9.9 the voltages
  chatter from clip to clip while the angles still look fine (README, Findings).
* Exit codes and messages: non-finite state (1), bad usage/input (2).
* Build integrity: a hand-edited generated file, or a generated/ whose layout
  disagrees with the harness, fails to build or is refused at start-up.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from heli_ptc.models import scenario, signals
from heli_ptc.tools import harness
from heli_ptc.tools import reference as R

ROOT = Path(__file__).resolve().parent.parent
PAPER = ROOT / "scenarios" / "paper.json"
C = R.COL
X_COLS = [C[n] for n in signals.X.names]
EST_NAMES = tuple(signals.EST.names)


@pytest.fixture(scope="module")
def bindir() -> Path:
    return harness.build("equiv")


@pytest.fixture(scope="module")
def hooks_bindir() -> Path:
    """The test build with the test hooks (``rig-test``: --fault-nan-at)."""
    return harness.build("rig-test", targets=("heli_sim",))


def _sim(bindir: Path, *args: str | Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([str(bindir / "heli_sim"), *map(str, args)], capture_output=True, text=True)


def _scenario(tmp: Path, name: str, **changes: Any) -> Path:
    d = json.loads(PAPER.read_text())
    for key, val in changes.items():
        sect, leaf = key.split("__")
        d.setdefault(sect, {})[leaf] = val
    p = tmp / f"{name}.json"
    p.write_text(json.dumps(d))
    return p


@pytest.fixture(scope="module")
def paper_run(bindir: Path, tmp_path_factory: pytest.TempPathFactory) -> np.ndarray:
    """The full 30 s paper scenario, every step (300,001 rows)."""
    out = tmp_path_factory.mktemp("sim") / "paper.csv"
    r = _sim(bindir, PAPER, "-o", out, "--decimate", "1")
    assert r.returncode == 0, r.stderr
    return R.read_csv(out)


@pytest.fixture(scope="module")
def paper_vec() -> scenario.Vectors:
    return scenario.load_vectors(PAPER)


def test_continuous_bit_identical_to_casadi(paper_run: np.ndarray, paper_vec: scenario.Vectors) -> None:
    n = R.n_steps_of(paper_vec)
    assert paper_run.shape == (n + 1, len(R.CSV_COLUMNS))
    t = np.arange(n + 1, dtype=float) * paper_vec.dt
    assert np.array_equal(paper_run[:, C["t"]], t)
    xs = R.casadi_trajectory(paper_vec)
    c_x = paper_run[:, X_COLS]
    assert np.array_equal(c_x.view(np.uint64), xs.view(np.uint64)), \
        f"max |C - CasADi| = {np.abs(c_x - xs).max():g}"
    # every column (reference, diagnostics, u, h(u), voltages) at a subset of rows
    k = np.arange(0, n + 1, 997)
    rows = R.diagnostics(paper_vec, t[k], xs[k])
    assert np.array_equal(rows.view(np.uint64), paper_run[k].view(np.uint64))


def test_decimation_writes_every_nth_row_and_the_last(bindir: Path, paper_run: np.ndarray, tmp_path: Path) -> None:
    out = tmp_path / "d.csv"
    r = _sim(bindir, PAPER, "-o", out, "--decimate", "7", "--t-end", "0.25")
    assert r.returncode == 0, r.stderr
    header = out.read_text().split("\n", 1)[0]
    assert tuple(header.split(",")) == R.CSV_COLUMNS
    d = R.read_csv(out)
    k = R.rows_for_steps(2500, 7)
    assert k[-1] == 2500 and (k[-1] - k[-2]) < 7
    assert np.array_equal(d, paper_run[k])


def test_against_stiff_reference(paper_run: np.ndarray, paper_vec: scenario.Vectors, bindir: Path,
                                 tmp_path: Path) -> None:
    """RK4 at dt = 1e-4 vs Radau at rtol 1e-10, within the error both methods state for themselves.

    The bound per slot and report time t_k = k dt is 4 (e_RK4 + e_Radau) plus the round-off of k steps
    (k ulps of the slot's range):
    e_RK4 = |x_dt - x_2dt| / 15, Richardson's estimate of RK4's global error from a second C run at
    twice the step (fourth order: the error at 2 dt is 16 times the one at dt); e_Radau = rtol |x| + atol,
    the accuracy the solver is asked for. The factor 4 covers the asymptotic nature of the first and the
    local nature of the second. (Measured on the paper scenario: 6.7e-13 rad in the angles.)
    """
    k = np.arange(0, R.n_steps_of(paper_vec) + 1, 2500)
    t = k * paper_vec.dt
    ref = R.stiff_trajectory(paper_vec, t, rtol=1e-10, atol=1e-12)
    assert ref.rtol == 1e-10 and ref.atol == 1e-12
    raw = json.loads(Path(PAPER).read_text())
    raw["sim"]["dt"] = 2 * paper_vec.dt
    p2 = tmp_path / "paper_2dt.json"
    p2.write_text(json.dumps(raw))
    out2 = tmp_path / "paper_2dt.csv"
    r = _sim(bindir, p2, "-o", out2, "--decimate", "1250")
    assert r.returncode == 0, r.stderr
    x2 = R.read_csv(out2)[:, X_COLS]
    x = paper_run[k][:, X_COLS]
    assert x2.shape == x.shape and np.all(np.isfinite(ref.x))
    e_rk4 = np.abs(x - x2) / 15.0
    e_rad = 1e-10 * np.abs(ref.x) + 1e-12
    scale = np.maximum(np.abs(ref.x).max(axis=0), 1e-3)
    d = np.abs(x - ref.x)
    bound = 4.0 * (e_rk4 + e_rad) + (np.maximum(k, 1) * np.finfo(float).eps)[:, None] * scale
    worst = np.unravel_index(np.argmax(d / bound), d.shape)
    print(f"\nC RK4 vs Radau: max angle error {d[:, [0, 2]].max():.3g} rad; worst ratio to the stated bound "
          f"{(d / bound).max():.3g} at t = {t[worst[0]]:g} s, {signals.X.names[worst[1]]}")
    assert np.all(d <= bound), (t[worst[0]], signals.X.names[worst[1]], d[worst], bound[worst])


def test_paper_scenario_tracks_within_constraints(paper_run: np.ndarray, paper_vec: scenario.Vectors) -> None:
    c = paper_run
    t = c[:, C["t"]]
    pc = paper_vec.pc
    tp = pc[scenario.signals.PC.index("tp")]
    i = int(np.flatnonzero(t == tp)[0])
    # measured: x1(tp) = -3.2e-4 deg, x3(tp) = 2.4e-5 deg
    assert abs(np.degrees(c[i, C["x1"]])) < 1e-3
    assert abs(np.degrees(c[i, C["x3"]])) < 1e-4
    late = t >= tp
    assert np.degrees(np.abs(c[late, C["x1"]]).max()) < 1e-3
    assert np.degrees(np.abs(c[late, C["x3"]]).max()) < 1e-4
    q1, q2 = pc[scenario.signals.PC.index("q1")], pc[scenario.signals.PC.index("q2")]
    assert np.abs(c[:, C["h1"]]).max() < q1 and np.abs(c[:, C["h2"]]).max() < q2
    vmax_p, vmax_y = signals.PP.pick(paper_vec.pp, "V_max_p", "V_max_y")
    assert np.abs(c[:, C["V_p"]]).max() <= vmax_p and np.abs(c[:, C["V_y"]]).max() <= vmax_y
    # measured: |V_p| <= 16.1 V, |V_y| <= 11.8 V: the paper scenario never clips
    assert np.array_equal(c[:, C["V_p"]], c[:, C["V_cmd_p"]])
    est = c[:, [C[n] for n in EST_NAMES]]
    assert np.all(np.isfinite(est))
    # measured: |Phi_hat| < 0.33, rho1 in [0.086, 0.594], rho2 in [0.0432, 0.0596]
    e = {n: est[:, i] for i, n in enumerate(EST_NAMES)}
    assert max(np.abs(e[n]).max() for n in ("phi1_0", "phi1_1", "phi1_2", "phi2_0", "phi2_1")) < 1.0
    assert e["rho1"].min() > 0.0 and e["rho1"].max() < 1.0
    assert e["rho2"].min() > 0.0 and e["rho2"].max() < 0.1


def _sampled(bindir: Path, tmp: Path, ts: float) -> np.ndarray:
    p = _scenario(tmp, f"sampled_{ts}", timing__ts=ts, sim__mode="sampled")
    out = tmp / f"sampled_{ts}.csv"
    r = _sim(bindir, p, "-o", out, "--decimate", "1")
    assert r.returncode == 0, r.stderr
    return R.read_csv(out)


def _chatter(c: np.ndarray, t_from: float) -> tuple[float, int]:
    t = c[:, C["t"]]
    dv = np.abs(np.diff(c[:, C["V_p"]]))[t[1:] >= t_from]
    clipped = (np.abs(c[:, C["V_p"]]) >= 24.0 - 1e-9) | (np.abs(c[:, C["V_y"]]) >= 15.0 - 1e-9)
    return float(dv.max()), int(clipped.sum())


def test_sampled_1khz_carries_ts_9(bindir: Path, tmp_path: Path) -> None:
    """ZOH at 1 kHz, t_s = 9.0: measured x1(tp) = -0.032 deg, |dV_p| per sample < 2.2e-4 V after t_s, no clip."""
    c = _sampled(bindir, tmp_path, 9.0)
    t = c[:, C["t"]]
    assert c.shape[0] == 30001 and np.array_equal(t, np.arange(30001) * 1e-3)
    i = int(np.flatnonzero(t == 10.0)[0])
    assert abs(np.degrees(c[i, C["x1"]])) < 0.05 and abs(np.degrees(c[i, C["x3"]])) < 0.01
    assert np.degrees(np.abs(c[t >= 10.0, C["x1"]]).max()) < 0.05
    dv, clipped = _chatter(c, 9.5)
    assert dv < 0.01 and clipped == 0
    assert np.all(np.isfinite(c))


def test_sampled_1khz_chatters_at_ts_9_9(bindir: Path, tmp_path: Path) -> None:
    """t_s = 9.9 at 1 kHz: the angles look fine but V_p jumps clip to clip (48 V) every sample.

    Measured: |x1| after t_p < 0.0083 deg, yet about 20,000 of 30,001 samples
    clip and V_p swings by 48 V between samples. Chatter starts between
    t_s = 9.3 (clean) and 9.5 (clipping) with ideal sensors.
    """
    c = _sampled(bindir, tmp_path, 9.9)
    t = c[:, C["t"]]
    assert np.degrees(np.abs(c[t >= 10.0, C["x1"]]).max()) < 0.05  # tracking plots hide it ...
    dv, clipped = _chatter(c, 10.4)
    assert dv > 40.0 and clipped > 10000  # ... the voltages do not


def test_sampled_needs_integer_substeps(bindir: Path, tmp_path: Path) -> None:
    p = _scenario(tmp_path, "bad_dt", sim__dt=1.5e-4, sim__mode="sampled")
    out = tmp_path / "never.csv"
    r = _sim(bindir, p, "-o", out)
    assert r.returncode == 2
    assert "rig.sample_rate_hz" in r.stderr and "integer multiple of sim.dt" in r.stderr
    assert not out.exists()


@pytest.mark.parametrize("mode", ["continuous", "sampled"])
def test_nonfinite_state_exits_1_naming_t_and_slot(hooks_bindir: Path, tmp_path: Path, mode: str) -> None:
    out = tmp_path / "nan.csv"
    r = _sim(hooks_bindir, PAPER, "-o", out, "--mode", mode, "--t-end", "2", "--fault-nan-at", "1.5")
    assert r.returncode == 1
    assert re.search(r"non-finite at t = 1\.5\d* s: X\[0\] \(theta\) = nan", r.stderr), r.stderr
    d = R.read_csv(out)  # rows up to the failure were written
    assert d[-1, 0] < 1.5 and np.all(np.isfinite(d))


def test_cli_usage(bindir: Path, tmp_path: Path) -> None:
    r = _sim(bindir, "--help")
    assert r.returncode == 0 and "usage: heli_sim" in r.stdout
    for args in ([], ["--bogus", PAPER], [PAPER, PAPER], [PAPER, "--decimate", "0"], [PAPER, "--decimate", "x"],
                 [PAPER, "--t-end", "-1"], [PAPER, "--t-end", "nan"], [PAPER, "--mode", "fast"], [PAPER, "-o"],
                 [tmp_path / "missing.json"], [PAPER, "-o", tmp_path / "no" / "dir" / "x.csv"]):
        r = _sim(bindir, *args)
        assert r.returncode == 2, (args, r.stderr)
        assert r.stderr.strip(), args


def test_stdout_output_and_t_end_override(bindir: Path, paper_run: np.ndarray, tmp_path: Path) -> None:
    r = _sim(bindir, PAPER, "--t-end", "0.003", "--decimate", "1")
    assert r.returncode == 0
    lines = r.stdout.strip().split("\n")
    assert len(lines) == 1 + 31
    row = np.array([float(v) for v in lines[-1].split(",")])
    assert np.array_equal(row, paper_run[30])


def test_rig_build_matches_closely(bindir: Path, paper_run: np.ndarray, tmp_path: Path) -> None:
    rig = harness.build("rig")
    out = tmp_path / "rig.csv"
    r = subprocess.run([str(rig / "heli_sim"), str(PAPER), "-o", str(out), "--t-end", "12", "--decimate", "1000"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    d = R.read_csv(out)
    ref = paper_run[::1000][: d.shape[0]]
    assert np.allclose(d, ref, rtol=1e-9, atol=1e-12)


# ---- build integrity ------------------------------------------------------------


def _gen_copy(tmp: Path) -> Path:
    g = tmp / "generated"
    shutil.copytree(ROOT / "generated", g)
    return g


def _rehash(g: Path, name: str) -> None:
    import hashlib

    m = json.loads((g / "manifest.json").read_text())
    m["outputs"][name] = hashlib.sha256((g / name).read_bytes()).hexdigest()
    (g / "manifest.json").write_text(json.dumps(m, indent=2, sort_keys=True) + "\n")


def _build_copy(tmp: Path, g: Path) -> tuple[Path | None, str]:
    try:
        return harness.build("equiv", build_dir=tmp / "build", generated_dir=g, targets=["heli_sim"]), ""
    except harness.HarnessBuildError as e:
        return None, str(e)


def test_hand_edited_generated_file_fails_configure(tmp_path: Path) -> None:
    g = _gen_copy(tmp_path)
    p = g / "heli_cl.c"
    p.write_text(p.read_text().replace("casadi_real a0", "casadi_real  a0", 1) + "\n/* edited */\n")
    bdir, err = _build_copy(tmp_path, g)
    assert bdir is None
    assert "generated/heli_cl.c does not match manifest.json; run make generate" in err


def test_truncated_generated_file_fails_configure(tmp_path: Path) -> None:
    g = _gen_copy(tmp_path)
    p = g / "heli_layout.h"
    p.write_bytes(p.read_bytes()[:-100])
    bdir, err = _build_copy(tmp_path, g)
    assert bdir is None and "generated/heli_layout.h does not match manifest.json" in err


def test_port_size_disagreeing_with_the_scenario_fails_to_compile(tmp_path: Path) -> None:
    """The law's pc port resized alone in heli_api.h (manifest updated): the static layout ties stop the build."""
    g = _gen_copy(tmp_path)
    p = g / "heli_api.h"
    text = p.read_text()
    i = text.index("} heli_ctrl_step_in;")
    j = text.rindex("double pc[HELI_NPC];", 0, i)
    p.write_text(text[:j] + "double pc[31];" + text[j + len("double pc[HELI_NPC];"):])
    _rehash(g, "heli_api.h")
    bdir, err = _build_copy(tmp_path, g)
    assert bdir is None
    assert "static_assert" in err and "scenario_pc_is_the_law_port" in err


def test_layout_disagreeing_with_generated_code_is_refused(tmp_path: Path) -> None:
    """heli_layout.h says 31 controller parameters, the generated C takes 30: refused at start-up."""
    g = _gen_copy(tmp_path)
    p = g / "heli_layout.h"
    p.write_text(p.read_text().replace("#define HELI_NPC 30\n", "#define HELI_NPC 31\n"))
    _rehash(g, "heli_layout.h")
    bdir, err = _build_copy(tmp_path, g)
    assert bdir is not None, err
    r = _sim(bdir, PAPER, "-o", tmp_path / "x.csv")
    assert r.returncode == 2
    assert "layout mismatch: heli_ctrl_step input 4 is 'pc' 30x1 in the generated C, heli_api.h says 'pc' [31]" \
        in r.stderr, r.stderr


def test_editing_a_generated_file_after_configure_fails_the_next_build(tmp_path: Path) -> None:
    """CMAKE_CONFIGURE_DEPENDS: a plain `cmake --build` re-runs the manifest check (configured, not built yet:
    the check runs before anything compiles)."""
    g = _gen_copy(tmp_path)
    bdir = tmp_path / "build"
    r = subprocess.run(["cmake", "-S", str(harness.HARNESS), "-B", str(bdir), *harness.CMAKE_ARGS["equiv"],
                        f"-DHELI_GENERATED_DIR={g.resolve()}"], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    with (g / "heli_plant.c").open("a") as fh:
        fh.write("/* edited by hand */\n")
    r = subprocess.run(["cmake", "--build", str(bdir), "--target", "heli_sim"], capture_output=True, text=True)
    assert r.returncode != 0
    assert "generated/heli_plant.c does not match manifest.json; run make generate" in r.stdout + r.stderr


@pytest.mark.skipif(shutil.which("valgrind") is None, reason="valgrind not installed")
def test_valgrind_clean_on_runs_and_bad_files(bindir: Path, tmp_path: Path) -> None:
    """No invalid access or leak in the reader (good and bad files) and a short run of both modes."""
    bad = tmp_path / "bad.json"
    bad.write_text('{"schema": "heli-scenario/1", "gains": {"xi1": [[1, 2], [3]]}, "x": [1, {"y": null}]')
    trunc = tmp_path / "trunc.json"
    trunc.write_text(PAPER.read_text()[:300])
    runs = [([PAPER, "-o", tmp_path / "a.csv", "--t-end", "0.02"], 0),
            ([PAPER, "-o", tmp_path / "b.csv", "--t-end", "0.02", "--mode", "sampled"], 0),
            ([bad, "--dump-vectors"], 2), ([trunc], 2), ([tmp_path / "missing.json"], 2)]
    for args, rc in runs:
        r = subprocess.run(["valgrind", "-q", "--error-exitcode=99", "--leak-check=full", "--errors-for-leak-kinds=all",
                            str(bindir / "heli_sim"), *map(str, args)], capture_output=True, text=True)
        assert r.returncode == rc, (args, r.stderr[-2000:])
