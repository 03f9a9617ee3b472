"""The model-edit drill (issue 10): five edits a user makes, each only under models/.

Each drill runs in a temporary copy of the repository (a git repository of
its own, so that ``git status`` shows what the edit and the regeneration
touched): edit the model -> ``python -m heli_ptc.codegen generate`` -> build the
harness (equivalence build) -> every export's generated C equals the CasADi
evaluator of the edited model bit for bit at seeded points -> the C
simulator equals CasADi iterating the same RK4 step bit for bit over a short
run -> a short simulation in every mode. Then git must show changes only
under models/ (the edit) and generated/ (the regeneration).

The edits (the README's model-edit guide walks through the same five):

a. a parameter value: B_p 0.800 -> 0.810;
b. a new plant parameter and term: yaw friction F_y tanh(psi_dot / w_fy);
c. a controller-side change: u_y with the Lagrangian yaw inertia J_y + m l^2 cos^2(theta);
d. a new controller diagnostic (V1 and V2 of (5.29)), a CSV column and a C field;
e. a new plant state: a first-order motor lag on each propeller (tau = 0.05 s),
   its initial value a new scenario key (models/scenario.py).
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import time
from collections.abc import Callable
from pathlib import Path

import pytest
from heli_ptc.tools.harness import CMAKE_ARGS
from xdist_gate import realtime

ROOT = Path(__file__).resolve().parent.parent
PY = sys.executable

pytestmark = pytest.mark.slow


def _sub(path: Path, old: str, new: str) -> None:
    text = path.read_text()
    assert old in text, f"{path.name}: drill anchor not found: {old[:60]!r}"
    path.write_text(text.replace(old, new, 1))


def edit_param_value(repo: Path) -> None:
    _sub(repo / "models/params.py", '"B_p": Param(0.800,', '"B_p": Param(0.810,')


def edit_yaw_friction(repo: Path) -> None:
    _sub(repo / "models/params.py", '    PlantParam("g", "m/s^2", "gravitational acceleration"),\n',
         '    PlantParam("g", "m/s^2", "gravitational acceleration"),\n'
         '    PlantParam("F_y", "N m", "yaw friction torque amplitude"),\n'
         '    PlantParam("w_fy", "rad/s", "yaw friction smoothing rate"),\n')
    p = repo / "models/params.py"
    text = p.read_text()
    text = text.replace('"g": Param(9.81, "m/s^2", "standard value used by Quanser and Table 5.1"),',
                        '"g": Param(9.81, "m/s^2", "standard value used by Quanser and Table 5.1"),\n'
                        '        "F_y": Param(0.01, "N m", "drill"),\n        "w_fy": Param(0.5, "rad/s", "drill"),')
    text = text.replace('"g": Param(9.81, "m/s^2", _SEED),',
                        '"g": Param(9.81, "m/s^2", _SEED),\n'
                        '        "F_y": Param(0.01, "N m", "drill"),\n        "w_fy": Param(0.5, "rad/s", "drill"),')
    p.write_text(text)
    _sub(repo / "models/plant.py", "    psdd = (2 * ml2 * psd * s * c * thd - by * psd + tau[1]) / jy_eff",
         '    fy, wfy = _pp(pp, "F_y", "w_fy")\n'
         "    psdd = (2 * ml2 * psd * s * c * thd - by * psd - fy * b.tanh(psd / wfy) + tau[1]) / jy_eff")


def edit_lagrangian_u_y(repo: Path) -> None:
    _sub(repo / "models/controller.py", "    u = [rho1 * ubar_p, rho2 * ubar_y]",
         '    m_h, l_cm = plant._pp(pp, "m_h", "l_cm")\n'
         "    cth = b.cos(th)\n"
         "    u = [rho1 * ubar_p, (rho2 + m_h * l_cm * l_cm * cth * cth) * ubar_y]")


def edit_lyapunov_diag(repo: Path) -> None:
    _sub(repo / "models/signals.py", '    ("ubar_y", "rad/s^2", "u_bar_y of (5.24)"),\n)',
         '    ("ubar_y", "rad/s^2", "u_bar_y of (5.24)"),\n'
         '    ("V1", "1", "V1 of (5.29): (x1^2 + x2^2)/2"),\n'
         '    ("V2", "1", "V2 of (5.29): (x3^2 + x4^2)/2"),\n)')
    _sub(repo / "models/controller.py", '        "ubar_p": ubar_p, "ubar_y": ubar_y})',
         '        "ubar_p": ubar_p, "ubar_y": ubar_y,\n'
         '        "V1": 0.5 * (x1 * x1 + x2 * x2), "V2": 0.5 * (x3 * x3 + x4 * x4)})')


def edit_motor_lag(repo: Path) -> None:
    _sub(repo / "models/signals.py", '    ("psi_dot", "rad/s", "yaw rate z4"),\n)',
         '    ("psi_dot", "rad/s", "yaw rate z4"),\n'
         '    ("v_lag_p", "V", "pitch motor voltage after the motor lag"),\n'
         '    ("v_lag_y", "V", "yaw motor voltage after the motor lag"),\n)')
    _sub(repo / "models/params.py", '    PlantParam("g", "m/s^2", "gravitational acceleration"),\n',
         '    PlantParam("g", "m/s^2", "gravitational acceleration"),\n'
         '    PlantParam("tau_m", "s", "motor lag time constant"),\n')
    p = repo / "models/params.py"
    text = p.read_text()
    text = text.replace('"g": Param(9.81, "m/s^2", "standard value used by Quanser and Table 5.1"),',
                        '"g": Param(9.81, "m/s^2", "standard value used by Quanser and Table 5.1"),\n'
                        '        "tau_m": Param(0.05, "s", "drill"),')
    text = text.replace('"g": Param(9.81, "m/s^2", _SEED),', '"g": Param(9.81, "m/s^2", _SEED),\n'
                        '        "tau_m": Param(0.05, "s", "drill"),')
    p.write_text(text)
    plant = repo / "models/plant.py"
    _sub(plant, "    v = amplifier(b, v_cmd, pp, mode)\n    tau = torques(v, pp)\n    th, thd, psd",
         "    v = amplifier(b, v_cmd, pp, mode)\n"
         '    vlp, vly, tau_m = _z(z, "v_lag_p", "v_lag_y") + _pp(pp, "tau_m")\n'
         "    tau = torques([vlp, vly], pp)\n    th, thd, psd")
    _sub(plant, '    return signals.Z.pack({"theta": thd, "theta_dot": thdd, "psi": psd, "psi_dot": psdd})',
         '    return signals.Z.pack({"theta": thd, "theta_dot": thdd, "psi": psd, "psi_dot": psdd,\n'
         '                           "v_lag_p": (v[0] - vlp) / tau_m, "v_lag_y": (v[1] - vly) / tau_m})')
    _sub(plant, '    return signals.Z.pack({"theta": thd, "theta_dot": z2d, "psi": psd, "psi_dot": z4d})',
         '    return signals.Z.pack({"theta": thd, "theta_dot": z2d, "psi": psd, "psi_dot": z4d,\n'
         '                           "v_lag_p": 0 * thd, "v_lag_y": 0 * thd})')
    _sub(repo / "models/scenario.py", '    # reference\n',
         '    Key("initial.motor_p_V", "number", "V", "pitch motor voltage after the lag at t = 0", default=0.0,\n'
         '        lo=-24.0, hi=24.0, to=("X.v_lag_p",)),\n'
         '    Key("initial.motor_y_V", "number", "V", "yaw motor voltage after the lag at t = 0", default=0.0,\n'
         '        lo=-15.0, hi=15.0, to=("X.v_lag_y",)),\n'
         '    # reference\n')


DRILLS: dict[str, Callable[[Path], None]] = {
    "a_param_value": edit_param_value,
    "b_yaw_friction": edit_yaw_friction,
    "c_lagrangian_u_y": edit_lagrangian_u_y,
    "d_lyapunov_diag": edit_lyapunov_diag,
    "e_motor_lag": edit_motor_lag,
}

#: Run inside the edited copy: generated C == CasADi pointwise, heli_sim == CasADi over a short run.
CHECK = textwrap.dedent(r'''
    import subprocess, sys
    import numpy as np
    from heli_ptc.codegen.exports import EXPORTS, build
    from heli_ptc.codegen.generate import load_options
    from heli_ptc.codegen.loader import GeneratedLib
    from heli_ptc.models import scenario, signals
    from heli_ptc.tools import reference as R
    rng = np.random.default_rng(7)
    lib = GeneratedLib()
    opts = load_options()["casadi_options"]
    vec = scenario.load_vectors("scenarios/paper.json")
    base = {"t": 3.0, "dt": 1e-4, "h": 1e-3, "period": 1e-3, "sensing": 1.0, "x": vec.x0, "z": vec.x0[:signals.Z.size],
            "est": vec.x0[signals.Z.size:], "pc": vec.pc, "pp": vec.pp, "pp_true": vec.pp_true, "refp": vec.refp,
            "v": np.array([5.0, -3.0]),
            "wc": 125.0, "zeta": 0.85, "fc": np.array([100.0, -100.0, -1.8, 0.81])}
    for e in EXPORTS:
        f = build(e, opts)
        for k in range(20):
            args = []
            for p in e.inputs:
                a = np.atleast_1d(np.asarray(base.get(p.name, np.zeros(p.size)), dtype=float)).copy()
                if a.size != p.size:
                    a = np.resize(a, p.size)
                if p.name in ("z", "x", "s", "r", "est", "v"):
                    a = a + 0.1 * rng.standard_normal(p.size)
                if p.name == "s":
                    a[:signals.X.size] = vec.x0 + 0.05 * rng.standard_normal(signals.X.size)
                if p.name == "kv":
                    a = scenario.kv_values(vec.values)
                args.append(a)
            c_out = getattr(lib, e.name)(*args)
            ca_out = f(*args)
            ca_out = [np.array(o, dtype=float).ravel() for o in (ca_out if isinstance(ca_out, (list, tuple))
                                                                  else [ca_out])]
            for co, ko in zip(c_out, ca_out):
                assert np.array_equal(np.asarray(co).ravel().view(np.uint64), ko.view(np.uint64)), (e.name, k)
    print("pointwise ok")
    sim = sys.argv[1]
    r = subprocess.run([sim, "scenarios/paper.json", "--t-end", "0.5", "--decimate", "1", "-o", "drill.csv"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    rows = R.read_csv("drill.csv")
    ref = R.casadi_trajectory(scenario.load_vectors("scenarios/paper.json", {"sim.t_end": 0.5}))
    assert rows.shape[1] == len(signals.CSV_COLUMNS)
    nx = signals.X.size
    xcols = [signals.CSV_COLUMNS.index(n) for n in signals.X.names]
    assert np.array_equal(rows[:, xcols].view(np.uint64), ref[:, :nx].view(np.uint64)), "whole run differs"
    print("whole run ok", rows.shape)
''')


def signals_csv(repo: Path) -> list[str]:
    """The CSV columns of the edited model (models/signals.py of the copy)."""
    r = _run([PY, "-c", "from heli_ptc.models import signals; print(','.join(signals.CSV_COLUMNS))"], repo)
    assert r.returncode == 0, r.stderr
    return r.stdout.strip().split(",")


def _run(cmd: list[str], cwd: Path, timeout: float = 600) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, PYTHONPATH=str(cwd))
    return subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def pristine(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A copy of the tracked files (with the working tree's content) as a git repository."""
    dst = tmp_path_factory.mktemp("pristine")
    files = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True).stdout
    for rel in filter(None, files.decode().split("\0")):
        src = ROOT / rel
        if src.is_file():
            (dst / rel).parent.mkdir(parents=True, exist_ok=True)
            (dst / rel).write_bytes(src.read_bytes())
    for c in (["git", "init", "-q"], ["git", "add", "-A"],
              ["git", "-c", "user.name=drill", "-c", "user.email=drill@localhost", "commit", "-qm", "base"]):
        subprocess.run(c, cwd=dst, check=True, capture_output=True)
    return dst


#: The equivalence build of the workspace, where heli_ptc.tools.harness.build("equiv") builds it (so a bench run in
#: the workspace finds it up to date), configured with the same cache settings.
EQUIV = Path("build") / "harness-equiv"


@pytest.fixture(scope="module")
def workspace(pristine: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One clone of the pristine copy, its equivalence harness built once (every target).

    Each drill resets the clone's sources (:func:`reset`), edits, regenerates and rebuilds *incrementally*, as a
    user editing a checkout does: CMake recompiles what the edit and the reset touched. A stale object would make
    the drill's whole-run comparison with CasADi fail, so the incremental build is checked along the way.
    """
    repo = tmp_path_factory.mktemp("workspace") / "repo"
    subprocess.run(["git", "clone", "-q", str(pristine), str(repo)], check=True, capture_output=True)
    for cmd in (_configure(repo), ["cmake", "--build", str(repo / EQUIV), "-j2"]):
        r = _run(cmd, repo)
        assert r.returncode == 0, r.stdout + r.stderr
    return repo


def _configure(repo: Path) -> list[str]:
    return ["cmake", "-S", "harness", "-B", str(repo / EQUIV), *CMAKE_ARGS["equiv"]]


def reset(repo: Path) -> None:
    """Put the workspace's sources back to the pristine commit (tracked and untracked files; build/ kept)."""
    for cmd in (["git", "checkout", "-q", "--", "."], ["git", "clean", "-fdxq", "-e", "/build"]):
        subprocess.run(cmd, cwd=repo, check=True, capture_output=True)


@pytest.mark.parametrize("name", list(DRILLS))
def test_model_edit_drill(name: str, workspace: Path) -> None:
    repo = workspace
    reset(repo)
    DRILLS[name](repo)
    t0 = time.perf_counter()
    r = _run([PY, "-m", "heli_ptc.codegen", "generate"], repo)
    t_gen = time.perf_counter() - t0
    assert r.returncode == 0, r.stderr
    build = repo / EQUIV
    r = _run(_configure(repo), repo)
    assert r.returncode == 0, r.stdout + r.stderr
    t0 = time.perf_counter()
    r = _run(["cmake", "--build", str(build), "-j2", "--target", "heli_sim"], repo)
    t_build = time.perf_counter() - t0
    assert r.returncode == 0, r.stdout + r.stderr
    r = _run([PY, "-c", CHECK, str(build / "heli_sim")], repo)
    assert r.returncode == 0, r.stdout + r.stderr
    for mode in ("continuous", "sampled"):
        r = _run([str(build / "heli_sim"), "scenarios/paper.json", "--t-end", "1", "-o", f"{mode}.csv"]
                 + (["--mode", mode]), repo)
        assert r.returncode == 0, (mode, r.stderr)
    # the rig's own period code too: rig-realistic heli_sim and a short heli_rig run (sim backend); the gain
    # check's verdict is not what the drill is about (an edited plant may carry less), so it is overridden
    r = _run([str(build / "heli_sim"), "scenarios/rig.json", "--mode", "rig", "--t-end", "0.5", "--allow-unsafe-gain",
              "-o", "rigmode.csv"], repo)
    assert r.returncode == 0, r.stderr
    r = _run(["cmake", "--build", str(build), "-j2", "--target", "heli_rig"], repo)
    assert r.returncode == 0, r.stdout + r.stderr
    with realtime():
        r = _run([str(build / "heli_rig"), "scenarios/rig.json", "--backend", "sim", "--run-time", "0.3",
                  "--no-realtime", "--allow-unsafe-gain", "--log", "riglog.csv"], repo)
    assert r.returncode == 0, r.stderr
    header = (repo / "riglog.csv").read_text().splitlines()[0].split(",")
    assert header[:len(signals_csv(repo))] == signals_csv(repo), "the rig log's columns are the model's CSV"
    changed = _run(["git", "status", "--porcelain", "--untracked-files=all"], repo).stdout.splitlines()
    paths = [ln[3:] for ln in changed if not ln[3:].startswith(("build/", "drill.csv", "continuous.csv",
                                                                   "sampled.csv", "rigmode.csv", "riglog.csv"))]
    outside = [p for p in paths if not p.startswith(("models/", "generated/"))]
    assert not outside, f"{name}: edits outside models/ and generated/: {outside}"
    assert any(p.startswith("models/") for p in paths)
    if name == "a_param_value":
        # per-file hashes: a value edit rewrites only the files whose content depends on it
        assert sorted(p for p in paths if p.startswith("generated/")) == [
            "generated/heli_default_scenario.h", "generated/heli_scenario_vectors.c", "generated/manifest.json"], paths
    print(f"{name}: generate {t_gen:.2f} s, heli_sim build {t_build:.1f} s")


def test_param_edit_recompiles_only_what_changed(workspace: Path) -> None:
    """Per-file hashes end to end: after a value edit, make generate touches only the files whose content changed
    (the rest keep their time stamps), so the incremental build compiles only what uses the value."""
    repo = workspace
    reset(repo)
    build = repo / EQUIV
    for cmd in (_configure(repo), ["cmake", "--build", str(build), "-j2"]):  # up to date with the pristine sources
        r = _run(cmd, repo)
        assert r.returncode == 0, r.stdout + r.stderr
    edit_param_value(repo)
    assert _run([PY, "-m", "heli_ptc.codegen", "generate"], repo).returncode == 0
    t0 = time.perf_counter()
    r = _run(["cmake", "--build", str(build), "-j2"], repo)
    took = time.perf_counter() - t0
    assert r.returncode == 0, r.stdout + r.stderr
    compiled = sorted({ln.rsplit("/", 1)[-1].removesuffix(".o") for ln in r.stdout.splitlines()
                       if "Building C object" in ln})
    print(f"incremental rebuild after a value edit: {took:.1f} s, compiled {compiled}")
    # the conversion that holds the value, the two test programs that include the default scenario, and
    # cli.c (every program's --version prints the manifest's input hash, which a value edit changes)
    assert set(compiled) <= {"heli_scenario_vectors.c", "test_scenario.c", "hil_double.c", "cli.c"}, compiled
    assert "heli_scenario_vectors.c" in compiled


def test_bench_reports_the_generated_code_alone_when_the_hand_written_law_no_longer_matches(
        workspace: Path) -> None:
    """Issue 10 item 6: after a controller-side edit, bench/hand_ctrl.c (a benchmark baseline, not a reference)
    computes another law: `make bench` says so and reports the generated code alone instead of failing.

    Not a real-time test: nothing here asserts a timing (a --quick run's numbers are not meaningful, and a rig row
    that overran on a loaded machine is reported as such, not as a failure of the run)."""
    repo = workspace
    reset(repo)
    edit_lagrangian_u_y(repo)
    assert _run([PY, "-m", "heli_ptc.codegen", "generate"], repo).returncode == 0
    out = repo / "B.md"
    r = _run([PY, "-m", "heli_ptc.tools.bench", "--quick", "--out", str(out)], repo, timeout=900)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "no longer matches the model" in r.stderr
    text = out.read_text()
    assert "hand-written C: no longer matches the model" in text
    assert "gen_ctrl/floor_ctrl" in text  # the generated code is still measured
