"""The estimator in the rig's C (harness/src/estimator.c through rig_step.c): its gain equals Python's
bit for bit, a whole rig-realistic run equals CasADi iterating the same steps bit for bit, and the
innovation safe stop fires on encoder faults (with 0 V written last) but not on a healthy run.
"""

from __future__ import annotations

import json
import re
import subprocess
from pathlib import Path

import numpy as np
import pytest
from heli_ptc.models import estimator, signals
from heli_ptc.tools import harness

ROOT = Path(__file__).resolve().parent.parent
RIG = ROOT / "scenarios" / "rig.json"
EXIT_OK, EXIT_RUNTIME = 0, 1
XH, YM = signals.XH, signals.YM


@pytest.fixture(scope="module")
def sim() -> Path:
    return harness.build("equiv", targets=("heli_sim",)) / "heli_sim"


@pytest.fixture(scope="module")
def hooks_sim() -> Path:
    """heli_sim of the test build with the test hooks (``rig-test``: --fault-encoder)."""
    return harness.build("rig-test", targets=("heli_sim",)) / "heli_sim"


def kalman(tmp: Path, name: str = "k.json", **dotted: object) -> Path:
    """scenarios/rig.json with rig.estimator = kalman and dotted overrides."""
    d = json.loads(RIG.read_text())
    d["rig"]["estimator"] = "kalman"
    for key, val in dotted.items():
        sec, _, k = key.partition("__")
        d.setdefault(sec, {})[k] = val
    p = tmp / name
    p.write_text(json.dumps(d))
    return p


def run(cmd: list[object], timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([str(c) for c in cmd], capture_output=True, text=True, timeout=timeout)


def test_gain_iteration_cap_is_mirrored_in_c() -> None:
    h = (ROOT / "harness" / "include" / "heli_estimator.h").read_text()
    m = re.search(r"#define HELI_KF_GAIN_MAX_ITER (\d+)L", h)
    assert m and int(m.group(1)) == estimator.GAIN_MAX_ITER


@pytest.mark.parametrize("rate,qa,qd", [(1000.0, 1e-6, 1e-4), (250.0, 1e-8, 1e-6), (5000.0, 1e-6, 1e-2)])
def test_c_gain_equals_python_bit_for_bit(sim, cfuncs, tmp_path, rate, qa, qd) -> None:
    """heli_kf_gain (C, at start-up) and models.estimator.steady_gain (CasADi): the same L, same steps."""
    p = kalman(tmp_path, rig__sample_rate_hz=rate, estimator__q_acc=qa, estimator__q_dist=qd)
    r = run([sim, p, "--dump-estimator-gain"])
    assert r.returncode == EXIT_OK, r.stderr
    c = json.loads(r.stdout)
    v = json.loads(run([sim, p, "--dump-vectors"]).stdout)
    ad, qdisc, rr = (np.array(o).ravel() for o in cfuncs["heli_kf_setup"](
        v["pp"], 1.0 / rate, qa, qd, v["rig"]["enc_counts_p"], v["rig"]["enc_counts_y"]))
    gain, _p, iters = estimator.steady_gain(lambda *a: cfuncs["heli_kf_riccati"](*a), ad, qdisc, rr)
    assert c["iterations"] == iters
    assert np.array_equal(np.asarray(c["l"]).view(np.uint64), gain.view(np.uint64))


def test_run_equals_casadi_bit_for_bit(sim, cfuncs, tmp_path) -> None:
    """heli_sim --mode rig with the estimator: every period's estimate equals CasADi replaying the
    same steps (correct on the encoder angles, substeps predictions with the volts written)."""
    p = kalman(tmp_path, sim__t_end=2.0, estimator__substeps=3)
    out = tmp_path / "r.csv"
    r = run([sim, p, "--mode", "rig", "--decimate", "1", "--noise-counts", "0.5", "-o", out])
    assert r.returncode == EXIT_OK, r.stderr
    d = np.genfromtxt(out, delimiter=",", names=True)
    v = json.loads(run([sim, p, "--dump-vectors"]).stdout)
    g = json.loads(run([sim, p, "--dump-estimator-gain"]).stdout)
    rg = v["rig"]
    gp = rg["enc_sign_p"] * 6.283185307179586 / rg["enc_counts_p"]
    gy = rg["enc_sign_y"] * 6.283185307179586 / rg["enc_counts_y"]
    y = np.column_stack([d["count_p"] * gp + rg["theta_rest"], d["count_y"] * gy + 0.0])
    correct, predict = cfuncs["heli_kf_correct"], cfuncs["heli_kf_predict"]
    T = 1.0 / rg["sample_rate_hz"]
    h = T / 3
    x = np.zeros(XH.size)
    x[XH.index("theta")], x[XH.index("psi")] = y[0]
    meas = [f"{n}_meas" for n in signals.Z.names]
    for k in range(len(d) - 1):  # the last row is not written (k = n)
        xpost = np.array(correct(x, y[k], g["l"])[0]).ravel()
        got = np.array([d[c][k] for c in meas])
        want = np.array(signals.XH.pick(xpost, *signals.Z.names))
        assert np.array_equal(got.view(np.uint64), want.view(np.uint64)), (k, got, want)
        x = xpost
        for _ in range(3):
            x = np.array(predict(h, x, [d["motor_p"][k], d["motor_y"][k]], v["pp"])).ravel()


def _stop(r: subprocess.CompletedProcess) -> tuple[str, list[float]]:
    m = re.search(r"safe stop \(([a-z_]+)\).*last write: dac (\S+) / (\S+) V", r.stderr)
    assert m, r.stderr
    return m.group(1), [float(m.group(2)), float(m.group(3))]


def test_healthy_run_never_trips_the_innovation_stop(sim, tmp_path) -> None:
    """0.5-count noise, the default bound (4 counts, 20 periods): runs to its end. Measured on this run:
    the largest innovation 3.2 counts, no two periods in a row above 3 counts."""
    r = run([sim, kalman(tmp_path), "--mode", "rig", "--noise-counts", "0.5", "-o", tmp_path / "ok.csv"])
    assert r.returncode == EXIT_OK, r.stderr


@pytest.mark.parametrize("fault,by", [("jump:5:8", 5.2), ("stuck:5", 10.0), ("sign:0", 0.5)])
def test_encoder_fault_stops_on_the_innovation(hooks_sim, tmp_path, fault, by) -> None:
    """An 8-count pitch encoder jump (within the jump check's 8.55 counts at 1 kHz), a stuck pitch
    encoder, a pitch encoder counting the wrong way: the innovation stop, 0 V written last. ``by``:
    the stop must come before this time (measured 5.03 s, 6.84 s, 0.077 s)."""
    out = tmp_path / "f.csv"
    r = run([hooks_sim, kalman(tmp_path), "--mode", "rig", "--noise-counts", "0.5", "--fault-encoder", fault,
             "--decimate", "1", "-o", out])
    assert r.returncode == EXIT_RUNTIME, r.stderr
    cause, dac = _stop(r)
    assert cause == "estimator_innovation"
    assert dac == [0.0, 0.0]
    d = np.genfromtxt(out, delimiter=",", names=True)
    assert d["t"][-1] < by
    m = re.search(r"innovation at t = (\S+) s", r.stderr)
    assert m and float(m.group(1)) < by
