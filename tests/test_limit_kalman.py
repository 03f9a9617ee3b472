"""The limit analysis with the Kalman estimator (issue 12 item 2): heli_sampled_kf_step / _kf_jac.

The C limit tool (``heli_sim --limit --sensing kalman``, harness/src/limit.c) against its Python
oracle (tests/sampling_oracle.py on the CasADi functions of the same map, the gain by
models/estimator.py ``steady_gain``), and against the rig-realistic simulator (``heli_sim --mode
rig``: the rig's own period code, encoders, clip, DAC): a t_s just inside the limit runs clean and is
accepted by the gain check without ``--allow-unsafe-gain`` (0.95x the carried psi); one at 1.2x the
carried psi is refused (exit 2, naming the Kalman limit) and, with the override, pins the volts at the clip sample after
sample. Horizon 15 s (``sim.t_end``) to keep the runs short: the limit over the paper's 30 s is
psi 16.55 (t_s 9.396 s), over 15 s psi 17.2 (t_s 9.42 s).

Tolerances as tests/test_limit.py (the same algorithm): ``carried`` and the clip fraction agree
exactly, the Lyapunov exponents within ``LYAP_TOL``.
"""

from __future__ import annotations

import json
import math
import subprocess
from pathlib import Path

import numpy as np
import pytest
import sampling_oracle as sampling
from heli_ptc.models import scenario
from heli_ptc.tools import harness, reference

ROOT = Path(__file__).resolve().parent.parent
PAPER = ROOT / "scenarios" / "paper.json"
LYAP_TOL = 0.05  # 1/s, as tests/test_limit.py
T_END = 15.0
EXIT_OK, EXIT_USAGE = 0, 2


@pytest.fixture(scope="module")
def sim() -> Path:
    """heli_sim of the equiv build."""
    return harness.build("equiv", targets=("heli_sim",)) / "heli_sim"


def kalman_scenario(path: Path, ts: float, t_end: float = T_END) -> Path:
    """The paper scenario with rig.estimator = kalman, freeze time ts, end time t_end, written to path."""
    sc = json.loads(PAPER.read_text())
    sc.setdefault("rig", {})["estimator"] = "kalman"
    sc["timing"]["ts"] = ts
    sc["sim"]["t_end"] = t_end
    path.write_text(json.dumps(sc))
    return path


@pytest.fixture(scope="module")
def kal(tmp_path_factory) -> Path:
    return kalman_scenario(tmp_path_factory.mktemp("kal") / "kalman.json", 9.0)


@pytest.fixture(scope="module")
def limit(sim: Path, kal: Path) -> dict:
    """The C limit at 1 kHz with the Kalman estimator (--sensing defaults to rig.estimator)."""
    r = subprocess.run([str(sim), str(kal), "--limit"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    lim = json.loads(r.stdout)
    print(f"\nC limit 1 kHz kalman: ts_max {lim['ts_max']:.4f} s (psi {lim['psi_max']:.4g}), not carried from "
          f"{lim['ts_unstable']:.4f} s, {lim['runs']} runs, {lim['cpu_s']:.2f} s CPU")
    return lim


def test_kalman_limit_is_reported_and_far_above_the_filter(sim: Path, kal: Path, limit: dict) -> None:
    """The tool names the estimator; the Kalman loop carries psi >= 10 (issue 12's goal), the filter's < 2."""
    assert limit["sensing"] == "kalman"
    assert 0.0 < limit["ts_max"] < limit["ts_unstable"] and limit["ts_unstable"] - limit["ts_max"] <= 0.01 + 1e-12
    assert limit["psi_max"] >= 10.0
    r = subprocess.run([str(sim), str(kal), "--limit", "--sensing", "filter"], capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr
    filt = json.loads(r.stdout)
    assert filt["sensing"] == "filter" and filt["psi_max"] < 2.0


def test_c_and_python_agree_at_the_bracket(sim: Path, kal: Path, limit: dict) -> None:
    """At ts_max and ts_unstable: carried agrees, clip fraction exact, Lyapunov exponents within LYAP_TOL."""
    vec = scenario.load_vectors(kal)
    for ts, want in ((limit["ts_max"], True), (limit["ts_unstable"], False)):
        r = subprocess.run([str(sim), str(kal), "--limit-at", repr(ts)], capture_output=True, text=True,
                           timeout=120)
        assert r.returncode == 0, r.stderr
        c = json.loads(r.stdout)
        vv = sampling.with_ts(vec, ts)
        run = sampling.simulate(vv, 1e-3, t_end=max(vec.t_end, ts + 5.0), sensing="kalman")
        ok, clip = sampling.carried(vv, run), sampling.chatter(vv, run).clip_fraction
        print(f"  ts {ts:.4f}: C carried {c['carried']} lyap {c['lyapunov']:+.6f} clip {c['clip_fraction']:.4f} | "
              f"Py carried {ok} lyap {run.lyapunov:+.6f} clip {clip:.4f}")
        assert c["sensing"] == "kalman" and c["carried"] is want and ok is want
        assert c["clip_fraction"] == pytest.approx(clip, abs=1e-12)
        assert math.isfinite(run.lyapunov) and abs(c["lyapunov"] - run.lyapunov) <= LYAP_TOL


def rig_run(sim: Path, scen: Path, out: Path, *extra: str) -> tuple[subprocess.CompletedProcess, np.ndarray | None]:
    r = subprocess.run([str(sim), str(scen), "--mode", "rig", "--decimate", "1", "-o", str(out), *extra],
                       capture_output=True, text=True, timeout=300)
    return r, (np.genfromtxt(out, delimiter=",", names=True) if r.returncode == 0 else None)


def after_ts(d: np.ndarray, ts: float) -> tuple[float, float]:
    """(clip fraction, median |dV_p| per sample) from t_s + 0.5 s on (the limit tool's window)."""
    m = d["t"] > ts + 0.5
    clip = float(np.mean((np.abs(d["V_cmd_p"][m]) > 24.0) | (np.abs(d["V_cmd_y"][m]) > 15.0)))
    return clip, float(np.median(np.abs(np.diff(d["motor_p"][m]))))


def test_rig_realistic_agrees_with_the_limit(sim: Path, limit: dict, tmp_path: Path) -> None:
    """Just inside (0.95x the carried psi): accepted, clean volts; 1.2x: refused, with the override it chatters.

    (At ts_max itself the loop is at its stability margin: median |dV| 0.97 V, measured, where the oracle's
    chatter threshold is 1 V; the margin of 5 % in psi keeps this test off that edge.)
    """
    vec = scenario.load_vectors(kalman_scenario(tmp_path / "probe.json", 9.0))
    ts_in = reference.ts_for_psi(vec, 0.95 * limit["psi_max"])
    ts_out = reference.ts_for_psi(vec, 1.2 * limit["psi_max"])
    inside = kalman_scenario(tmp_path / "inside.json", ts_in)
    r, d = rig_run(sim, inside, tmp_path / "in.csv")
    assert r.returncode == EXIT_OK, r.stderr
    assert "carried at 1000 Hz with the Kalman estimator" in r.stderr
    clip_in, dv_in = after_ts(d, ts_in)
    outside = kalman_scenario(tmp_path / "outside.json", ts_out)
    r_ref, _ = rig_run(sim, outside, tmp_path / "refused.csv")
    assert r_ref.returncode == EXIT_USAGE, r_ref.stderr
    assert "refusing:" in r_ref.stderr and "with the Kalman estimator carries at most psi" in r_ref.stderr
    r, d = rig_run(sim, outside, tmp_path / "out.csv", "--allow-unsafe-gain")
    assert r.returncode == EXIT_OK, r.stderr
    clip_out, dv_out = after_ts(d, ts_out)
    print(f"\nrig-realistic kalman: t_s {ts_in:.4f} (inside): clip {clip_in:.4f}, median |dV| {dv_in:.3f} V; "
          f"t_s {ts_out:.4f} (psi x1.2): clip {clip_out:.4f}, median |dV| {dv_out:.3f} V")
    assert clip_in == 0.0 and dv_in < 0.5
    assert clip_out > 0.1 and dv_out > 5.0


@pytest.mark.realtime
def test_heli_rig_checks_the_kalman_loop(tmp_path: Path) -> None:
    """heli_rig with rig.estimator = kalman: t_s = 9 s is accepted by its gain check (no override), the stats
    name the estimator and its step time; t_s at psi 20 (beyond the Kalman limit, 17.2) is refused (exit 2)."""
    rig = harness.build("rig", targets=("heli_rig",)) / "heli_rig"

    def tolerant(p: Path) -> Path:  # this test is about the gain check: a loaded CI machine may miss deadlines
        sc = json.loads(p.read_text())
        sc["rig"]["max_overrun_streak"] = 1000
        p.write_text(json.dumps(sc))
        return p

    log = tmp_path / "k.csv"
    ok = tolerant(kalman_scenario(tmp_path / "ok.json", 9.0))
    r = subprocess.run([str(rig), str(ok), "--run-time", "0.5", "--no-realtime", "--backend", "sim", "--log", str(log)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == EXIT_OK, r.stderr
    assert "gain check: timing.ts = 9 s holds psi = 10: carried at 1000 Hz with the Kalman estimator" in r.stderr
    st = json.loads(Path(str(log) + ".stats.json").read_text())
    assert st["unsafe_gain_override"] is False and st["gain_check"]["sensing"] == "kalman"
    assert st["estimator"] == "kalman" and 0.0 < st["est_mean_s"] <= st["est_max_s"]
    bad = tolerant(kalman_scenario(tmp_path / "bad.json", 9.5))
    r = subprocess.run([str(rig), str(bad), "--run-time", "0.5", "--no-realtime", "--backend", "sim"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == EXIT_USAGE, r.stderr
    assert ("refusing: timing.ts = 9.5 s holds psi = 20, but 1000 Hz with the Kalman estimator carries at most"
            in r.stderr)


def test_python_api_limit_is_the_tool_s(kal: Path, limit: dict) -> None:
    """heli_ptc.api.limit(sensing="kalman") (libheli_simulate.so, in-process) gives the tool's bracket."""
    from heli_ptc import api

    lim = api.limit(api.Scenario.load(kal), sensing="kalman")
    assert lim.sensing == "kalman"
    assert (lim.ts_max, lim.psi_max, lim.ts_unstable) == (limit["ts_max"], limit["psi_max"], limit["ts_unstable"])


def test_the_limit_follows_the_plant(sim: Path, kal: Path, limit: dict, tmp_path: Path) -> None:
    """true_plant.* (the plant 20 % weaker in K than the model the law and the estimator keep) lowers what
    1 kHz carries with the estimator: measured psi 17.2 -> 14.9 (15 s horizon)."""
    vec = scenario.load_vectors(kal)
    from heli_ptc.models import signals

    sc = json.loads(kal.read_text())
    sc["true_plant"] = {n: 0.8 * float(vec.pp[signals.PP.index(n)]) for n in ("K_pp", "K_py", "K_yp", "K_yy")}
    weak = tmp_path / "weak.json"
    weak.write_text(json.dumps(sc))
    r = subprocess.run([str(sim), str(weak), "--limit"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    lim = json.loads(r.stdout)
    assert 10.0 < lim["psi_max"] < 0.95 * limit["psi_max"], (lim, limit)


# ---- a one-sample computation delay (rig.delay_samples = 1, heli_sim --delay 1) --------------------------------
# The delayed maps (models/sampled.py step_delayed / step_kalman_delayed, heli_sampled_kf_delay_step / _jac): the
# plant and the estimator's prediction hold the volts computed one sample before. Measured over the 15 s horizon
# at 1 kHz with the Kalman estimator: psi 17.23 (t_s 9.420 s) without the delay, 8.43 (t_s 8.814 s) with it.

def keyed_scenario(path: Path, ts: float, delay: int) -> Path:
    """kalman_scenario with rig.delay_samples = delay."""
    kalman_scenario(path, ts)
    sc = json.loads(path.read_text())
    sc["rig"]["delay_samples"] = delay
    path.write_text(json.dumps(sc))
    return path


@pytest.fixture(scope="module")
def limit_delay(sim: Path, kal: Path) -> dict:
    """The C limit at 1 kHz with the Kalman estimator and --delay 1."""
    r = subprocess.run([str(sim), str(kal), "--limit", "--delay", "1"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    lim = json.loads(r.stdout)
    print(f"\nC limit 1 kHz kalman, delay 1: ts_max {lim['ts_max']:.4f} s (psi {lim['psi_max']:.4g}), not carried "
          f"from {lim['ts_unstable']:.4f} s, {lim['runs']} runs, {lim['cpu_s']:.2f} s CPU")
    return lim


def test_the_delay_lowers_the_kalman_limit(sim: Path, limit: dict, limit_delay: dict, tmp_path: Path) -> None:
    """The delayed map carries less than the undelayed one (17.23 -> 8.43, measured); the key gives what --delay
    gives, and --delay 0 wins over the key rig.delay_samples = 1."""
    assert limit["delay_samples"] == 0 and limit_delay["delay_samples"] == 1
    assert limit_delay["sensing"] == "kalman"
    assert limit_delay["ts_unstable"] - limit_delay["ts_max"] <= 0.01 + 1e-12
    assert 2.0 < limit_delay["psi_max"] < 0.6 * limit["psi_max"], (limit_delay, limit)
    keyed = keyed_scenario(tmp_path / "keyed.json", 9.0, 1)
    r = subprocess.run([str(sim), str(keyed), "--limit"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    by_key = json.loads(r.stdout)
    assert by_key["delay_samples"] == 1 and "delay 1 sample" in r.stderr
    assert (by_key["ts_max"], by_key["ts_unstable"]) == (limit_delay["ts_max"], limit_delay["ts_unstable"])
    r = subprocess.run([str(sim), str(keyed), "--limit-at", repr(limit["ts_max"]), "--delay", "0"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    run = json.loads(r.stdout)
    assert run["delay_samples"] == 0 and run["carried"] is True  # the undelayed limit, carried only without delay


def test_c_and_python_agree_on_the_delayed_map(sim: Path, kal: Path, limit_delay: dict) -> None:
    """At the delayed bracket: carried agrees (True at ts_max, False at ts_unstable), clip fraction exact,
    Lyapunov exponents within LYAP_TOL (tests/sampling_oracle.py on the CasADi functions of the delayed map)."""
    vec = scenario.load_vectors(kal)
    for ts, want in ((limit_delay["ts_max"], True), (limit_delay["ts_unstable"], False)):
        r = subprocess.run([str(sim), str(kal), "--limit-at", repr(ts), "--delay", "1"], capture_output=True,
                           text=True, timeout=120)
        assert r.returncode == 0, r.stderr
        c = json.loads(r.stdout)
        vv = sampling.with_ts(vec, ts)
        run = sampling.simulate(vv, 1e-3, t_end=max(vec.t_end, ts + 5.0), sensing="kalman", delay=1)
        ok, clip = sampling.carried(vv, run), sampling.chatter(vv, run).clip_fraction
        print(f"  delay 1, ts {ts:.4f}: C carried {c['carried']} lyap {c['lyapunov']:+.6f} clip "
              f"{c['clip_fraction']:.4f} | Py carried {ok} lyap {run.lyapunov:+.6f} clip {clip:.4f}")
        assert c["delay_samples"] == 1 and c["carried"] is want and ok is want
        assert c["clip_fraction"] == pytest.approx(clip, abs=1e-12)
        assert math.isfinite(run.lyapunov) and abs(c["lyapunov"] - run.lyapunov) <= LYAP_TOL


def test_rig_realistic_agrees_with_the_delayed_limit(sim: Path, limit_delay: dict, tmp_path: Path) -> None:
    """heli_sim --mode rig --delay 1: 0.95x the delayed limit's psi is accepted and runs clean (measured: clip 0,
    median |dV| 0.15 V); 1.2x is refused naming the delay, and with the override chatters (clip 27 %, median
    |dV| 8.6 V). The volts the law computed at t_k are the ones written at t_{k+1} (0 V first)."""
    vec = scenario.load_vectors(kalman_scenario(tmp_path / "probe.json", 9.0))
    ts_in = reference.ts_for_psi(vec, 0.95 * limit_delay["psi_max"])
    ts_out = reference.ts_for_psi(vec, 1.2 * limit_delay["psi_max"])
    inside = kalman_scenario(tmp_path / "inside.json", ts_in)
    r, d = rig_run(sim, inside, tmp_path / "in.csv", "--delay", "1")
    assert r.returncode == EXIT_OK, r.stderr
    assert "carried at 1000 Hz with the Kalman estimator and a one-sample delay" in r.stderr
    clip_in, dv_in = after_ts(d, ts_in)
    # the delay itself: the motor volts of row k are the law's (clipped) volts of row k - 1, 0 V at k = 0 (the
    # last row, t_end, writes nothing: it keeps the row before's)
    assert d["motor_p"][0] == 0.0 and d["motor_y"][0] == 0.0
    assert np.allclose(d["motor_p"][1:-1], d["V_p"][:-2], atol=0.02) and not np.allclose(
        d["motor_p"][1:-1], d["V_p"][1:-1], atol=0.02)
    outside = kalman_scenario(tmp_path / "outside.json", ts_out)
    r_ref, _ = rig_run(sim, outside, tmp_path / "refused.csv", "--delay", "1")
    assert r_ref.returncode == EXIT_USAGE, r_ref.stderr
    assert "refusing:" in r_ref.stderr and "with the Kalman estimator and a one-sample delay" in r_ref.stderr
    r, d = rig_run(sim, outside, tmp_path / "out.csv", "--delay", "1", "--allow-unsafe-gain")
    assert r.returncode == EXIT_OK, r.stderr
    clip_out, dv_out = after_ts(d, ts_out)
    print(f"\nrig-realistic kalman, delay 1: t_s {ts_in:.4f} (inside): clip {clip_in:.4f}, median |dV| {dv_in:.3f} V; "
          f"t_s {ts_out:.4f} (psi x1.2): clip {clip_out:.4f}, median |dV| {dv_out:.3f} V")
    assert clip_in == 0.0 and dv_in < 0.5
    assert clip_out > 0.1 and dv_out > 5.0


def test_kalman_at_9_s_with_the_delay_is_refused(sim: Path, kal: Path, tmp_path: Path) -> None:
    """t_s = 9 s (psi 10) with the estimator is carried without delay (above) but not with a one-sample delay:
    heli_sim --mode rig refuses it (exit 2) whether the delay comes from --delay 1 or from rig.delay_samples."""
    for scen, extra in ((kal, ("--delay", "1")), (keyed_scenario(tmp_path / "keyed.json", 9.0, 1), ())):
        r, _ = rig_run(sim, scen, tmp_path / "refused.csv", *extra)
        assert r.returncode == EXIT_USAGE, r.stderr
        assert ("refusing: timing.ts = 9 s holds psi = 10, but 1000 Hz with the Kalman estimator and a one-sample "
                "delay (rig.delay_samples = 1) carries at most psi = 8.4") in r.stderr


def test_heli_rig_checks_and_writes_with_the_delay(tmp_path: Path) -> None:
    """heli_rig with rig.delay_samples = 1: t_s = 9 s is refused by its gain check (exit 2, naming the delay);
    at t_s = 8 s (psi 5, inside the delayed limit) it runs, the stats name the delay, and what it writes at
    period k (dac x cable gain) is the law's volts of period k - 1 (0 V first)."""
    rig = harness.build("rig", targets=("heli_rig",)) / "heli_rig"
    bad = keyed_scenario(tmp_path / "bad.json", 9.0, 1)
    r = subprocess.run([str(rig), str(bad), "--run-time", "0.2", "--no-realtime", "--backend", "sim"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == EXIT_USAGE, r.stderr
    assert "refusing:" in r.stderr and "and a one-sample delay (rig.delay_samples = 1)" in r.stderr
    ok = keyed_scenario(tmp_path / "ok.json", 8.0, 1)
    sc = json.loads(ok.read_text())
    sc["rig"]["max_overrun_streak"] = 100000  # about the write order, not deadlines: a loaded machine may miss some
    ok.write_text(json.dumps(sc))
    log = tmp_path / "d.csv"
    r = subprocess.run([str(rig), str(ok), "--run-time", "0.2", "--no-realtime", "--backend", "sim", "--log", str(log)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == EXIT_OK, r.stderr
    assert "rig.delay_samples = 1" in r.stderr
    st = json.loads(Path(str(log) + ".stats.json").read_text())
    assert st["gain_check"]["delay_samples"] == 1 and st["gain_check"]["carried"] is True
    d = np.genfromtxt(log, delimiter=",", names=True)
    ctrl = d[d["row_kind"] == 0]  # the control rows (RIG_ROW_CONTROL; the last row is the safe stop's)
    from heli_ptc.models import params

    volts = ctrl["dac_p"] * params.RIG["cable_gain_p"].value
    assert volts[0] == 0.0
    assert np.allclose(volts[1:], ctrl["V_p"][:-1], atol=0.02) and not np.allclose(volts[1:], ctrl["V_p"][1:],
                                                                                     atol=0.02)


def test_sampled_mode_holds_the_volts_of_the_sample_before(sim: Path, tmp_path: Path) -> None:
    """heli_sim --mode sampled --delay 1: over [0, T] the plant holds 0 V, over [T, 2T] the law's volts of t_0
    (the generated plant RK4 step, CasADi == C bit for bit, iterated as heli_sim does)."""
    from heli_ptc.codegen.exports import build, by_name
    from heli_ptc.codegen.generate import load_options
    from heli_ptc.models import signals

    out = tmp_path / "s.csv"
    r = subprocess.run([str(sim), str(PAPER), "--mode", "sampled", "--delay", "1", "--t-end", "0.003", "--decimate",
                        "1", "-o", str(out)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    d = np.genfromtxt(out, delimiter=",", names=True)
    vec = scenario.load_vectors(PAPER)
    rk4 = build(by_name("heli_plant_rk4"), load_options()["casadi_options"])
    m = round(1.0 / vec.values["rig.sample_rate_hz"] / vec.dt)
    z = np.array(signals.X.pick(vec.x0, *signals.Z.names))
    for row, v in ((1, [0.0, 0.0]), (2, [d["V_p"][0], d["V_y"][0]])):
        for _ in range(m):
            z = np.array(rk4(vec.dt, z, v, vec.pp_true)).ravel()
        got = np.array([d[n][row] for n in signals.Z.names])
        assert np.array_equal(got, z), (row, got, z)
    assert abs(d["V_p"][0]) > 1.0  # the law's first volts are not 0 V: the first row tells the delay apart
