"""The float32 law / period over whole closed-loop runs, against float64 (issue 16 goal: the paper scenario's
|dx1| after t_p <= 1e-4 deg). heli_f32_sim (harness/period_f32/heli_f32_host.h) runs both precisions
against the same double plant; its float64 runs are checked to be the simulators they stand for."""

from __future__ import annotations

import io
import subprocess

import numpy as np
import pytest
from heli_ptc.models import scenario, signals
from heli_ptc.tools import harness

from heli_ptc import ROOT

PAPER = ROOT / "scenarios" / "paper.json"
RIG = ROOT / "scenarios" / "rig.json"
DX1_GOAL_DEG = 1e-4


@pytest.fixture(scope="module")
def bdir():
    return harness.build("equiv", targets=("heli_sim", "heli_f32_sim"))


def _csv(text: str) -> np.ndarray:
    return np.genfromtxt(io.StringIO(text), delimiter=",", names=True)


def _f32sim(bdir, scen, mode: str, precision: str) -> np.ndarray:
    r = subprocess.run([str(bdir / "heli_f32_sim"), str(scen), "--mode", mode, "--precision", precision,
                        "--decimate", "1" if mode == "rig" else "10"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    return _csv(r.stdout)


def _heli_sim(bdir, scen, *extra: str) -> np.ndarray:
    r = subprocess.run([str(bdir / "heli_sim"), str(scen), *extra], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    return _csv(r.stdout)


@pytest.fixture(scope="module")
def paper_runs(bdir):
    return {p: _f32sim(bdir, PAPER, "continuous", p) for p in ("float32", "float64")}


@pytest.fixture(scope="module", params=["filter", "kalman"])
def rig_scen(request, tmp_path_factory):
    """scenarios/rig.json with rig.estimator = filter (as shipped) or kalman (the float period's estimator)."""
    if request.param == "filter":
        return RIG
    import json

    d = json.loads(RIG.read_text())
    d["rig"]["estimator"] = "kalman"
    p = tmp_path_factory.mktemp("rig_kalman") / "rig_kalman.json"
    p.write_text(json.dumps(d))
    return p


@pytest.fixture(scope="module")
def rig_runs(bdir, rig_scen):
    return {p: _f32sim(bdir, rig_scen, "rig", p) for p in ("float32", "float64")}


def test_float64_driver_is_the_continuous_simulator(bdir, paper_runs):
    """The float64 run of heli_f32_sim is heli_sim's continuous RK4 but for the regime of the one step that
    straddles t_s (heli_f32_host.h): measured 1.6e-8 deg, bound 1e-6 deg (1 % of the dx1 goal)."""
    b, h = paper_runs["float64"], _heli_sim(bdir, PAPER, "--decimate", "10")
    assert np.array_equal(b["t"], h["t"])
    d = float(np.degrees(max(np.abs(b[k] - h[k]).max() for k in ("theta", "psi"))))
    assert d < 1e-6, d


def test_paper_float32_law_vs_float64(paper_runs, record_property):
    a, b = paper_runs["float32"], paper_runs["float64"]
    tp = scenario.load_vectors(PAPER).pc[signals.PC.index("tp")]
    after = a["t"] >= tp
    dx1 = float(np.degrees(np.abs(a["theta"] - b["theta"])[after].max()))
    dx3 = float(np.degrees(np.abs(a["psi"] - b["psi"])[after].max()))
    dv = {k: float(np.abs(a[k] - b[k]).max()) for k in ("V_p", "V_y")}
    record_property("paper_float32", {"dx1_deg": dx1, "dx3_deg": dx3, "dV": dv})
    print(f"\npaper, continuous RK4, float32 law vs float64: max |dx1| {dx1:.3g} deg, |dx3| {dx3:.3g} deg after "
          f"t_p = {tp:g} s; max |dV| {dv}")
    assert dx1 > 1e-9, "no difference at all: is the float32 law running?"
    assert dx1 <= DX1_GOAL_DEG, f"|dx1| after t_p = {dx1:.3g} deg > {DX1_GOAL_DEG:g} deg (|dx3| {dx3:.3g}, dV {dv})"


def test_float64_period_is_the_rig_realistic_simulator(bdir, rig_scen, rig_runs):
    """The float64 rig run of heli_f32_sim is heli_sim --mode rig bit for bit (the rig's own period code),
    with either estimator."""
    b, h = rig_runs["float64"][::10], _heli_sim(bdir, rig_scen, "--mode", "rig", "--decimate", "10")
    for k in ("t", "theta", "psi", "V_p", "V_y", "rho1", "phi1_1"):
        assert np.array_equal(b[k], h[k]), k


def test_rig_float32_period_vs_float64(rig_scen, rig_runs, record_property):
    """The whole period in float32 on the rig-realistic run: no safe stop, the same tracking. Pointwise the
    runs part once an encoder count flips (the quantised loop then follows another, equally valid,
    trajectory: a 1e-7 relative change of one gain in double does the same, docs/float32.md)."""
    a, b = rig_runs["float32"], rig_runs["float64"]
    assert len(a) == len(b) and a["t"][-1] == b["t"][-1]  # ran to the end (a safe stop exits nonzero)
    v = scenario.load_vectors(RIG)
    R = signals.REFP
    tp = v.pc[signals.PC.index("tp")]

    def rms_e1(run: np.ndarray) -> float:
        m = run["t"] >= tp
        zd1 = v.refp[R.index("amp_p")] * np.sin(2 * np.pi * v.refp[R.index("freq_p")] * run["t"][m]) \
            + v.refp[R.index("off_p")]
        return float(np.degrees(np.sqrt(np.mean((run["theta"][m] - zd1) ** 2))))

    e32, e64 = rms_e1(a), rms_e1(b)
    dth = float(np.degrees(np.abs(a["theta"] - b["theta"]).max()))
    dv = float(np.abs(a["V_p"] - b["V_p"]).max())
    record_property("rig_float32", {"rms_e1_deg": [e32, e64], "max_dtheta_deg": dth, "max_dVp": dv})
    print(f"\nrig run ({rig_scen.name}), float32 period vs float64: RMS e1 after t_p {e32:.4f} vs {e64:.4f} deg; "
          f"max |dtheta| {dth:.3g} deg, max |dV_p| {dv:.3g} V")
    assert abs(e32 - e64) <= 0.01 * e64, (e32, e64)


def test_float32_kalman_allowance_as_the_double_rig(bdir, tmp_path):
    """The float period's innovation stop has the double rig's model-error allowance: with the true plant's
    K at 0.8x (t_s = 9 s) both precisions run to the end; with estimator.innov_model_error = 0 (the fixed
    bound) both stop, on the innovation, in the same period."""
    import json

    d = json.loads(RIG.read_text())
    d["rig"]["estimator"], d["timing"]["ts"] = "kalman", 9.0
    pset = scenario.load_vectors(RIG)
    d["true_plant"] = {k: 0.8 * float(pset.pp[signals.PP.index(k)]) for k in ("K_pp", "K_py", "K_yp", "K_yy")}
    runs = {}
    for rho in (None, 0.0):
        if rho is not None:
            d.setdefault("estimator", {})["innov_model_error"] = rho
        p = tmp_path / f"k08_{rho}.json"
        p.write_text(json.dumps(d))
        for prec in ("float32", "float64"):
            runs[rho, prec] = subprocess.run([str(bdir / "heli_f32_sim"), str(p), "--mode", "rig", "--precision", prec,
                                              "--decimate", "100"], capture_output=True, text=True)
    for prec in ("float32", "float64"):
        assert runs[None, prec].returncode == 0, (prec, runs[None, prec].stderr)
        stopped = runs[0.0, prec]
        assert stopped.returncode == 1 and "innovation" in stopped.stderr, (prec, stopped.stderr)
    at = {prec: runs[0.0, prec].stderr.split("t = ")[1].split(" s")[0] for prec in ("float32", "float64")}
    assert at["float32"] == at["float64"], at


def test_a_delayed_rig_is_refused_not_run_without_its_delay(bdir, tmp_path):
    """rig.delay_samples = 1 (the rig writes the volts one period late): heli_f32_sim's rig runs (both precisions)
    and the float period's configuration (--dump-config, what the target gets) refuse it with the key's name."""
    import json

    d = json.loads(RIG.read_text())
    d["rig"]["delay_samples"] = 1
    p = tmp_path / "rig_delay.json"
    p.write_text(json.dumps(d))
    for args in (["--mode", "rig", "--precision", "float32"], ["--mode", "rig", "--precision", "float64"],
                 ["--dump-config", str(tmp_path / "cfg.bin")]):
        r = subprocess.run([str(bdir / "heli_f32_sim"), str(p), *args], capture_output=True, text=True)
        assert r.returncode != 0 and "rig.delay_samples = 1" in r.stderr, (args, r.returncode, r.stderr)
        assert len(r.stdout.strip().splitlines()) <= 1, args  # at most the CSV header: no period was run
    assert not (tmp_path / "cfg.bin").exists()
