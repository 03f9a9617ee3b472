"""Rig-realistic validation of the state estimator (``heli_sim --mode rig``, rig.estimator = kalman).

The paper scenario with the rig's values (scenarios/rig.json) at 1 kHz, 0.5-count encoder noise.
The gain check analyses the configured estimator (heli_sampled_kf_step: 1 kHz with the Kalman
estimator carries t_s <= 9.396 s, psi 16.55; tests/test_limit_kalman.py), so the runs at t_s = 9 s
pass it without --allow-unsafe-gain (the check runs on the scenario's plant; --plant-scale changes
only the simulated one).

Measured (this machine, seed 1): t_s = 9.0 (psi = 10): max |x1| 0.083 deg, |x3| 0.021 deg after t_p,
peak 16.2 / 12.4 V, clip 0 %, median |dV| per sample 0.11 V. Under a 20 % K mismatch the start-up
transient (the disturbance estimates converging after the volts step from 0) gives innovations up to
22 counts for 0.5 s: the fixed bound (4 counts, 20 periods; estimator.innov_model_error = 0) stops it
at 0.08 s; the default bound adds 0.3 times the innovation the estimator's linearised error dynamics
predict for a unit input-acceleration error (18-21 counts predicted vs 19-22 measured) and runs to the end.
"""

from __future__ import annotations

import json
import re
import subprocess
from pathlib import Path

import numpy as np
import pytest
from heli_ptc.tools import harness

ROOT = Path(__file__).resolve().parent.parent
RIG = ROOT / "scenarios" / "rig.json"
EXIT_OK, EXIT_RUNTIME = 0, 1


@pytest.fixture(scope="module")
def sim() -> Path:
    return harness.build("equiv", targets=("heli_sim",)) / "heli_sim"


def scen(tmp: Path, **dotted: object) -> Path:
    d = json.loads(RIG.read_text())
    d["rig"]["estimator"] = "kalman"
    for key, val in dotted.items():
        sec, _, k = key.partition("__")
        d.setdefault(sec, {})[k] = val
    p = tmp / f"s{len(list(tmp.iterdir()))}.json"
    p.write_text(json.dumps(d))
    return p


def run(sim: Path, s: Path, out: Path, *extra: object) -> subprocess.CompletedProcess:
    cmd = [sim, s, "--mode", "rig", "--noise-counts", "0.5", "--decimate", "1", "-o", out, *extra]
    return subprocess.run([str(c) for c in cmd], capture_output=True, text=True, timeout=300)


def test_converges_from_a_wrong_initial_state(sim, tmp_path) -> None:
    """The plant starts at 30 deg/s pitch and -20 deg/s yaw; the estimator assumes rest: its rate
    errors fall below 1 deg/s within 1 s and stay there (measured: 0.57 s;
    5 deg/s at 0.38 s: the estimator's poles are at 1.4-2 Hz). The innovation bound is opened: with the
    default (4 counts, 20 periods) a start this far from rest is itself stopped, at 0.033 s."""
    out = tmp_path / "c.csv"
    r = run(sim, scen(tmp_path, initial__theta_dot_deg_s=30.0, initial__psi_dot_deg_s=-20.0, sim__t_end=3.0,
                      estimator__innov_limit_counts=1e6), out)
    assert r.returncode == EXIT_OK, r.stderr
    d = np.genfromtxt(out, delimiter=",", names=True)
    err = np.degrees(np.maximum(np.abs(d["theta_dot"] - d["theta_dot_meas"]), np.abs(d["psi_dot"] - d["psi_dot_meas"])))
    assert err[0] > 15.0  # it really started wrong
    assert np.max(err[d["t"] >= 1.0]) < 1.0


def _metrics(d: np.ndarray, tp: float) -> dict[str, float]:
    k = d["t"] >= tp
    v = np.column_stack([d["V_cmd_p"], d["V_cmd_y"]])
    return {"x1": float(np.degrees(np.max(np.abs(d["theta"][k] - d["theta_ref"][k])))),
            "x3": float(np.degrees(np.max(np.abs(d["psi"][k] - d["psi_ref"][k])))),
            "vp": float(np.max(np.abs(d["V_p"]))), "vy": float(np.max(np.abs(d["V_y"]))),
            "clip": float(np.mean((np.abs(v[:, 0]) > 24.0) | (np.abs(v[:, 1]) > 15.0)))}


def test_paper_scenario_at_ts_9_within_the_amplifiers(sim, tmp_path) -> None:
    """t_s = 9.0 s (psi = 10) at 1 kHz: volts within +-24 / +-15 V, clip < 1 %, tracking after t_p
    below 0.15 / 0.05 deg (the issue's goal 0.05 / 0.02 deg is NOT met: measured 0.083 / 0.021)."""
    out = tmp_path / "p.csv"
    r = run(sim, scen(tmp_path, timing__ts=9.0), out)
    assert r.returncode == EXIT_OK, r.stderr
    assert "carried at 1000 Hz with the Kalman estimator" in r.stderr
    m = _metrics(np.genfromtxt(out, delimiter=",", names=True), 10.0)
    assert m["vp"] <= 24.0 and m["vy"] <= 15.0 and m["clip"] < 0.01, m
    assert m["x1"] < 0.15 and m["x3"] < 0.05, m


@pytest.mark.parametrize("scale", ["J_p=1.2,J_y=0.8", "B_p=0.8,B_y=1.2", "K=0.8",
                                   "J_p=0.8,J_y=1.2,B_p=1.2,B_y=0.8,K=1.2"])
def test_mismatch_with_the_default_bound_tracks_to_0p1_deg(sim, tmp_path, scale) -> None:
    """+-20 % plant mismatch (the estimator and the law keep the scenario's values), the default
    (model-error tolerant) innovation bound: no safe stop, within 0.1 deg after t_p (measured
    0.081-0.084 / 0.018-0.026 deg)."""
    out = tmp_path / "m.csv"
    r = run(sim, scen(tmp_path, timing__ts=9.0), out, "--plant-scale", scale)
    assert r.returncode == EXIT_OK, r.stderr
    m = _metrics(np.genfromtxt(out, delimiter=",", names=True), 10.0)
    assert m["x1"] <= 0.1 and m["x3"] <= 0.1, m


def test_k_mismatch_is_tolerated_by_the_default_bound_and_trips_the_fixed_one(sim, tmp_path) -> None:
    """K 20 % low: the start-up transient's innovations reach 22 counts for 0.5 s. The default bound
    (4 counts plus estimator.innov_model_error = 0.3 times the model-error innovation, heli_estimator.h)
    runs to the end and tracks; the fixed bound alone (innov_model_error = 0) stops safely in the transient."""
    out = tmp_path / "ok.csv"
    r = run(sim, scen(tmp_path, timing__ts=9.0), out, "--plant-scale", "K=0.8")
    assert r.returncode == EXIT_OK, r.stderr
    m = _metrics(np.genfromtxt(out, delimiter=",", names=True), 10.0)
    assert m["x1"] <= 0.1 and m["x3"] <= 0.1, m
    r = run(sim, scen(tmp_path, timing__ts=9.0, estimator__innov_model_error=0.0), tmp_path / "k.csv",
            "--plant-scale", "K=0.8")
    assert r.returncode == EXIT_RUNTIME
    m = re.search(r"safe stop \(([a-z_]+)\).*last write: dac (\S+) / (\S+) V", r.stderr)
    assert m and m.group(1) == "estimator_innovation" and float(m.group(2)) == 0.0 and float(m.group(3)) == 0.0


def test_allowance_predicts_the_mismatch_innovation(sim, tmp_path) -> None:
    """The innovation stop's allowance model (models/estimator.py mismatch_step) against a run: plant K 20 %
    low, the bound opened; the measured pitch innovation (from the counts and the logged posterior) peaks
    at 19-22 counts in the start-up transient, rho = -0.2 times the allowance's innovation is within
    4 counts of it at every sample (measured residual <= 2.4 counts: the noise), and 0.3 times it is
    below 0.5 counts after 2 s (the fixed bound is back)."""
    from heli_ptc.codegen.exports import build, by_name
    from heli_ptc.models import estimator, scenario, signals

    s = scen(tmp_path, timing__ts=9.0, estimator__innov_limit_counts=1e6, sim__t_end=3.0)
    out = tmp_path / "k.csv"
    r = run(sim, s, out, "--plant-scale", "K=0.8")
    assert r.returncode == EXIT_OK, r.stderr
    d = np.genfromtxt(out, delimiter=",", names=True)
    vec = scenario.load_vectors(s)
    v = vec.values
    f = {n: build(by_name(n), {"cse": True}) for n in ("heli_kf_setup", "heli_kf_riccati", "heli_kf_input_gain",
                                                        "heli_kf_mismatch")}
    ad, qd, rr = (np.array(o).ravel() for o in f["heli_kf_setup"](
        vec.pp, 1e-3, v["estimator.q_acc"], v["estimator.q_dist"], v["rig.enc_counts_p"], v["rig.enc_counts_y"]))
    gain = estimator.steady_gain(lambda *a: f["heli_kf_riccati"](*a), ad, qd, rr)[0]
    bacc = np.array(f["heli_kf_input_gain"](vec.pp)).ravel()
    q = 2 * np.pi / v["rig.enc_counts_p"]
    l_tt = gain[signals.KL.index(estimator.kl_slot("theta", "theta"))]
    y = d["count_p"] * (q * v["rig.enc_sign_p"]) + np.radians(v["rig.theta_rest_deg"])
    measured = (y - d["theta_meas"]) / (1.0 - l_tt) / q  # innovation = (y - posterior) / (1 - L_tt), counts
    w, v_prev, pred = np.zeros(signals.XH.size), np.zeros(2), np.zeros(len(d))
    for k in range(len(d)):
        pred[k] = w[signals.XH.index("theta")] / q
        vk = np.array([d["motor_p"][k], d["motor_y"][k]])
        w = np.array(f["heli_kf_mismatch"](w, vk, v_prev, ad, gain, bacc)).ravel()
        v_prev = vk
    assert 19.0 <= np.max(np.abs(measured)) <= 23.0
    assert np.max(np.abs(measured - (-0.2) * pred)) <= 4.0
    assert np.max(np.abs(0.3 * pred[d["t"] >= 2.0])) < 0.5
