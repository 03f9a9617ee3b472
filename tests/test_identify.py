"""Identification from rig-realistic logs (issue 15, item 2): tools/identify.py and ``heli identify``.

The logs come from ``heli_sim --mode rig`` (quantised encoders, the rig's velocity filter, checks and
DAC path, the 1 kHz loop) on scenarios/identify.json, 60 s, with a plant that differs from the built-in
``quanser`` set by known amounts (J_p +10 %, B_p -15 %, B_y +20 %, K_yp x1.3); the identification only
knows the scenario without those overrides (its held K_pp, K_yy are the set's, which the plant keeps).

Tolerances (stated, not fitted to a run):

* the issue's goal: 2 % for the inertias (J_p + m l^2, J_y, and J_p), m g l, and, held to the same
  2 %, m l^2, m_h and l_cm; 10 % for the dampings and cross-couplings (B_p, B_y, K_py, K_yp);
* the data must support the goal, not meet it by luck: the reported standard error is at most a quarter
  of the tolerance;
* the standard errors must be honest: the error is within 4 standard errors, plus 0.05 % of the value
  for the small closed-loop bias of quantisation and noise that a standard error does not describe.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from heli_ptc.models import params
from heli_ptc.models import scenario as S
from heli_ptc.tools import harness
from heli_ptc.tools import identify as ident

ROOT = Path(__file__).resolve().parent.parent
SCENARIO = ROOT / "scenarios" / "identify.json"
BASE = params.plant_values("quanser")
#: The simulated rig's plant: the set with these overrides.
DIFF = {"J_p": BASE["J_p"] * 1.10, "B_p": BASE["B_p"] * 0.85, "B_y": BASE["B_y"] * 1.20, "K_yp": BASE["K_yp"] * 1.3}
TOL = {"Jt_p": 0.02, "J_y": 0.02, "J_p": 0.02, "mgl": 0.02, "ml2": 0.02, "m_h": 0.02, "l_cm": 0.02,
       "B_p": 0.10, "B_y": 0.10, "K_py": 0.10, "K_yp": 0.10}
SE_FRACTION = 0.25
N_SE, BIAS_FLOOR = 4.0, 5e-4


@pytest.fixture(scope="module")
def sim() -> Path:
    """heli_sim of the equiv build."""
    return harness.build("equiv", targets=("heli_sim",)) / "heli_sim"


def truth(plant: dict[str, float]) -> dict[str, float]:
    """The plant's parameters and the combinations the motion sees."""
    t = dict(plant)
    t["Jt_p"] = t["J_p"] + t["m_h"] * t["l_cm"] ** 2
    t["mgl"] = t["m_h"] * t["g"] * t["l_cm"]
    t["ml2"] = t["m_h"] * t["l_cm"] ** 2
    return t


def scenario(tmp: Path, name: str, plant: dict | None = None, reference: dict | None = None) -> Path:
    """scenarios/identify.json with plant keys and reference keys replaced."""
    d = json.loads(SCENARIO.read_text())
    d["plant"].update(plant or {})
    d["reference"].update(reference or {})
    p = tmp / f"{name}.json"
    p.write_text(json.dumps(d))
    return p


def simulate(sim: Path, tmp: Path, name: str, noise: float = 0.0, plant: dict | None = None,
             reference: dict | None = None, t_end: float = 60.0) -> Path:
    """A rig-realistic log of the scenario with the plant overrides."""
    scen = scenario(tmp, name, plant, reference)
    log = tmp / f"{name}.csv"
    cmd = [str(sim), str(scen), "--mode", "rig", "--decimate", "1", "--t-end", str(t_end), "-o", str(log)]
    if noise:
        cmd += ["--noise-counts", str(noise)]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    return log


def check_recovery(res: ident.Result, true: dict[str, float], label: str) -> list[str]:
    """Every tolerance of the module docstring; returns the report lines (printed with -s)."""
    lines, bad = [], []
    for name, tol in TOL.items():
        v, se, t = res.values[name], res.stderr[name], true[name]
        err = (v - t) / t
        lines.append(f"{label}: {name:5s} error {100 * err:+7.3f} %  se {100 * se / abs(t):6.3f} %  "
                     f"(tol {100 * tol:g} %)")
        if abs(err) > tol:
            bad.append(f"{name}: error {100 * err:+.3f} % beyond the goal {100 * tol:g} %")
        if se > SE_FRACTION * tol * abs(t):
            bad.append(f"{name}: standard error {100 * se / abs(t):.3f} % does not support the goal {100 * tol:g} %")
        if abs(v - t) > N_SE * se + BIAS_FLOOR * abs(t):
            bad.append(f"{name}: error {100 * err:+.3f} % beyond {N_SE:g} standard errors ({100 * se / abs(t):.3f} %)")
    print("\n".join(lines))
    assert not bad, f"{label}:\n" + "\n".join(bad)
    return lines


@pytest.fixture(scope="module")
def logs(sim: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    tmp = tmp_path_factory.mktemp("identify")
    return {"quantised": simulate(sim, tmp, "quantised", 0.0, DIFF),
            "noise": simulate(sim, tmp, "noise", 0.5, DIFF)}


@pytest.mark.parametrize("case", ["quantised", "noise"])
def test_recovers_a_different_plant(logs: dict[str, Path], case: str) -> None:
    res = ident.run(logs[case], SCENARIO)
    true = truth(BASE | DIFF)
    assert res.info["yaw_inertia"] == "lagrangian"
    assert res.info["ml2_resolved"]
    assert res.values["K_pp"] == BASE["K_pp"] and res.stderr["K_pp"] == 0.0  # held
    assert res.values["K_yy"] == BASE["K_yy"] and res.stderr["K_yy"] == 0.0
    check_recovery(res, true, case)
    # the identified plant differs from the set where the rig does, by about the known amounts
    assert res.values["B_y"] / BASE["B_y"] == pytest.approx(1.20, abs=0.12)
    assert res.values["K_yp"] / BASE["K_yp"] == pytest.approx(1.3, abs=0.13)


def test_seed_yaw_model(sim: Path, tmp_path: Path) -> None:
    """(5.10) as printed (yaw inertia J_y alone): the linear yaw regression."""
    seed = {"yaw_inertia": "seed"}
    log = simulate(sim, tmp_path, "seed", 0.0, DIFF | seed)
    res = ident.run(log, scenario(tmp_path, "seed-nominal", seed))
    assert res.info["yaw_inertia"] == "seed"
    check_recovery(res, truth(BASE | DIFF), "seed yaw")


def test_other_hold_and_skipped_periods(logs: dict[str, Path], tmp_path: Path) -> None:
    """m g l held (a static balance) instead of K_pp; and a log with heli_rig's skipped periods."""
    vec = S.load_vectors(SCENARIO)
    log = ident.read_rig_log(logs["noise"], vec.values)
    plant = {n: float(v) for n, v in zip(params.PLANT_PARAM_NAMES, vec.pp, strict=False)}
    res = ident.identify(log, plant, ["mgl"], yaw_inertia="lagrangian")
    true = truth(BASE | DIFF)
    assert res.stderr["mgl"] == 0.0 and res.values["mgl"] == pytest.approx(true["mgl"], rel=1e-12)
    for name in ("K_pp", "Jt_p", "K_py"):
        assert res.values[name] == pytest.approx(true[name], rel=TOL.get(name, 0.02)), name
    # the quantised log with 1-5 rows dropped every 97 (as heli_rig's missed deadlines on this loaded machine:
    # the volts stay held, no row is logged)
    log = ident.read_rig_log(logs["quantised"], vec.values)
    rng = np.random.default_rng(3)
    keep = np.ones(len(log.t), dtype=bool)
    for start in range(50, len(log.t) - 10, 97):
        keep[start:start + int(rng.integers(1, 6))] = False
    gappy = ident.Log(log.t[keep], log.theta[keep], log.psi[keep], log.v_p[keep], log.v_y[keep], "gappy")
    res2 = ident.identify(gappy, plant, yaw_inertia="lagrangian")
    assert res2.info["samples_filled"] == int(np.sum(~keep))
    check_recovery(res2, true, "skipped periods")


def test_rejects_a_log_without_excitation(sim: Path, tmp_path: Path) -> None:
    log = simulate(sim, tmp_path, "constant", 0.5, reference={"pitch_amp_deg": 0.0, "yaw_amp_deg": 0.0},
                   t_end=20.0)
    with pytest.raises(ident.IdentifyError, match="not enough excitation"):
        ident.run(log, SCENARIO)
    r = subprocess.run([sys.executable, "-m", "heli_ptc.tools.heli", "identify", str(log)], cwd=ROOT,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    err = r.stderr.strip().splitlines()
    assert len(err) == 1 and "not enough excitation" in err[0] and "condition number" in err[0], r.stderr


def test_cli_writes_parameter_file_and_figure(logs: dict[str, Path], tmp_path: Path) -> None:
    out, fig = tmp_path / "params.json", tmp_path / "fit.png"
    r = subprocess.run([sys.executable, "-m", "heli_ptc.tools.heli", "identify", str(logs["quantised"]),
                        "--scenario", str(SCENARIO), "-o", str(out), "--plot", str(fig)],
                       cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert '"plant": {"parameter_set": "quanser"' in r.stdout
    doc = json.loads(out.read_text())
    for name in params.PLANT_PARAM_NAMES:
        entry = doc["parameters"][name]
        assert set(entry) >= {"value", "unit", "source", "std_error"}
        assert entry["unit"] == params.PARAMETER_SETS["quanser"][name].unit
    assert "identified from quantised.csv" in doc["parameters"]["B_p"]["source"]
    assert doc["parameters"]["K_pp"]["source"].startswith("held")
    # the plant section pastes into a scenario as plant.<name> overrides
    ov = {f"plant.{k}": v for k, v in doc["identification"]["plant"].items()}
    vec = S.load_vectors(SCENARIO, ov)
    assert vec.values["plant.B_y"] == pytest.approx(BASE["B_y"] * 1.20, rel=0.10)
    assert fig.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # bad input: an unknown held name is exit 2 with one line
    r = subprocess.run([sys.executable, "-m", "heli_ptc.tools.heli", "identify", str(logs["quantised"]),
                        "--hold", "bogus"], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
