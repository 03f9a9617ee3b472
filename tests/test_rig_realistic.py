"""Rig-realistic simulation (``heli_sim --mode rig``), the default rig
configuration (scenarios/rig.json) and the gain check of heli_rig and
heli_sim --mode rig (refusal, override).

Bounds for scenarios/rig.json (t_s = 0.70 s, psi held at 1.075, 1 kHz, the
rig's encoders and velocity filter, Lagrangian yaw inertia), measured
2.17 / 0.185 deg (continuous) and 2.17 / 0.181 deg (rig-realistic) from
t = 10 s on: the rig-realistic tracking error stays within ``TRACK_DEG``
of the continuous one and below 2.5 deg (pitch) / 0.3 deg (yaw) after t_p;
the motor volts written stay within +-24 / +-15 V, the DAC volts within
+-10 V, the law's command beyond the clip on under 1 % of the samples.
"""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import numpy as np
import pytest
from heli_ptc.tools import harness

ROOT = Path(__file__).resolve().parent.parent
RIG = ROOT / "scenarios" / "rig.json"
PAPER = ROOT / "scenarios" / "paper.json"
TRACK_DEG = 0.1
EXIT_OK, EXIT_USAGE = 0, 2


@pytest.fixture(scope="module")
def sim() -> Path:
    """heli_sim of the equiv build."""
    return harness.build("equiv", targets=("heli_sim",)) / "heli_sim"


@pytest.fixture(scope="module")
def rig() -> Path:
    """heli_rig of the rig build."""
    return harness.build("rig", targets=("heli_rig",)) / "heli_rig"


def run(cmd: list[str], timeout: float = 120) -> subprocess.CompletedProcess:
    """Run a program, capture its output."""
    return subprocess.run([str(c) for c in cmd], capture_output=True, text=True, timeout=timeout)


def read_csv(path: Path) -> np.ndarray:
    """A CSV with a header row as a structured array."""
    return np.genfromtxt(path, delimiter=",", names=True)


def errors(d: np.ndarray, t_from: float) -> tuple[float, float]:
    """Max |theta - ref| and |psi - ref| (deg) of the TRUE plant state from t_from on."""
    m = d["t"] >= t_from
    return (float(np.degrees(np.max(np.abs(d["theta"][m] - d["theta_ref"][m])))),
            float(np.degrees(np.max(np.abs(d["psi"][m] - d["psi_ref"][m])))))


def test_rig_json_is_the_rig_configuration() -> None:
    """rig.json: the paper scenario with rig values, t_s carried with margin, documented in its name."""
    sc = json.loads(RIG.read_text())
    paper = json.loads(PAPER.read_text())
    assert sc["plant"]["yaw_inertia"] == "lagrangian"
    assert sc["rig"]["sample_rate_hz"] == 1000.0 and sc["rig"]["enc_counts_p"] == 4096.0
    for k in ("reference", "gains", "bounds", "initial", "estimates", "input_path"):
        assert sc[k] == paper[k]
    assert sc["timing"]["ts"] == 0.7 and "0.80 x" in sc["name"]


def test_rig_realistic_tracks_like_continuous(sim: Path, tmp_path: Path) -> None:
    """rig mode of rig.json tracks within TRACK_DEG of continuous, volts within the limits."""
    cont, rigc = tmp_path / "cont.csv", tmp_path / "rig.csv"
    r = run([sim, RIG, "--mode", "continuous", "-o", cont])
    assert r.returncode == EXIT_OK, r.stderr
    r = run([sim, RIG, "--mode", "rig", "--decimate", "1", "-o", rigc])
    assert r.returncode == EXIT_OK, r.stderr
    assert "carried at 1000 Hz with the velocity filter" in r.stderr
    dc, dr = read_csv(cont), read_csv(rigc)
    ec, er = errors(dc, 10.0), errors(dr, 10.0)
    print(f"\nfrom t = 10 s: continuous {ec[0]:.3f} / {ec[1]:.3f} deg, rig-realistic {er[0]:.3f} / {er[1]:.3f} deg")
    assert er[0] < 2.5 and er[1] < 0.3
    assert abs(er[0] - ec[0]) < TRACK_DEG and abs(er[1] - ec[1]) < TRACK_DEG
    assert np.max(np.abs(dr["motor_p"])) <= 24.0 and np.max(np.abs(dr["motor_y"])) <= 15.0
    assert np.max(np.abs(dr["dac_p"])) <= 10.0 and np.max(np.abs(dr["dac_y"])) <= 10.0
    clipped = (np.abs(dr["V_cmd_p"]) > 24.0) | (np.abs(dr["V_cmd_y"]) > 15.0)
    assert np.mean(clipped) < 0.01
    # the rig's own code path: radians from the counts, DAC = clipped volts / cable gain
    gp = -2 * np.pi / 4096
    np.testing.assert_allclose(dr["theta_meas"], dr["count_p"] * gp + np.radians(-40.5), rtol=0, atol=1e-12)
    assert np.max(np.abs(dr["theta_meas"] - dr["theta"])) <= abs(gp) / 2 + 1e-12  # rounded to the nearest count
    np.testing.assert_allclose(dr["dac_p"][:-1], np.clip(dr["V_p"][:-1], -24, 24) / 5.0, rtol=0, atol=1e-12)
    assert dr["psi_t"][-1] == pytest.approx(10.0 / 9.3, rel=1e-12)


def test_noise_and_delay(sim: Path, tmp_path: Path) -> None:
    """--noise-counts is seeded (same seed, same run); --delay 1 writes the previous period's volts.

    1 count of noise: the rig's encoder-jump check (rig.rate_limit_deg_s per period
    plus 4 counts, 8.6 counts on pitch at 1 kHz) stays quiet; Gaussian noise of
    2 counts trips it within seconds, as it would on the rig (test below).
    """
    a, b, c, dl = (tmp_path / f"{n}.csv" for n in "abcd")
    base = [sim, RIG, "--mode", "rig", "--t-end", "3", "--decimate", "1"]
    for out, extra in ((a, ["--seed", "7"]), (b, ["--seed", "7"]), (c, ["--seed", "8"])):
        r = run([*base, "--noise-counts", "1", *extra, "-o", out])
        assert r.returncode == EXIT_OK, r.stderr
        assert "encoder noise 1 counts" in r.stderr
    assert a.read_bytes() == b.read_bytes() and a.read_bytes() != c.read_bytes()
    da = read_csv(a)
    q = np.round((da["theta"] - np.radians(-40.5)) / (-2 * np.pi / 4096))
    assert 0.6 < np.std(da["count_p"] - q) < 1.5  # about 1 count of noise
    r = run([*base, "--delay", "1", "-o", dl])
    assert r.returncode == EXIT_OK, r.stderr
    dd = read_csv(dl)
    assert dd["dac_p"][0] == 0.0  # nothing computed before period 0
    np.testing.assert_allclose(dd["dac_p"][1:-1], np.clip(dd["V_p"][:-2], -24, 24) / 5.0, rtol=0, atol=1e-12)


def test_noisy_encoders_trip_the_jump_check_as_on_the_rig(sim: Path, tmp_path: Path) -> None:
    """heli_sim --mode rig runs the rig's encoder-jump check: 3 counts of noise trip it (safe stop, exit 1)."""
    out = tmp_path / "n.csv"
    r = run([sim, RIG, "--mode", "rig", "--t-end", "10", "--decimate", "1", "--noise-counts", "3", "--seed", "1",
             "-o", out])
    assert r.returncode == 1, r.stderr
    assert "encoder jump" in r.stderr


def test_refusal_and_override_heli_sim(sim: Path, tmp_path: Path) -> None:
    """heli_sim --mode rig refuses t_s = 9.9 at 1 kHz (exit 2, no output) naming the limit; the override runs."""
    out = tmp_path / "x.csv"
    r = run([sim, PAPER, "--mode", "rig", "-o", out])
    print("\n" + r.stderr)
    assert r.returncode == EXIT_USAGE
    assert ("refusing: timing.ts = 9.9 s holds psi = 100, but 1000 Hz with the velocity filter carries at most "
            "psi = 1.3") in r.stderr
    assert "(t_s <= 2.56" in r.stderr and "--allow-unsafe-gain overrides" in r.stderr
    assert not out.exists()
    r = run([sim, PAPER, "--mode", "rig", "--t-end", "1", "--allow-unsafe-gain", "-o", out])
    assert r.returncode == EXIT_OK, r.stderr
    assert "WARNING: unsafe gain override (--allow-unsafe-gain)" in r.stderr and "carries at most psi" in r.stderr
    assert out.exists()
    r = run([sim, RIG, "--allow-unsafe-gain"])
    assert r.returncode == EXIT_USAGE and "need --mode rig" in r.stderr


def _tolerant(src: Path, dst: Path) -> Path:
    """A copy of a scenario whose overrun budget tolerates a loaded CI machine (this test is about the gain)."""
    sc = json.loads(src.read_text())
    sc.setdefault("rig", {})["max_overrun_streak"] = 1000
    dst.write_text(json.dumps(sc))
    return dst


@pytest.mark.realtime
def test_refusal_and_override_heli_rig(rig: Path, tmp_path: Path) -> None:
    """heli_rig refuses before driving anything; accepts rig.json; the override is logged in the stats."""
    log = tmp_path / "r.csv"
    paper, rigj = _tolerant(PAPER, tmp_path / "paper.json"), _tolerant(RIG, tmp_path / "rig.json")
    r = run([rig, PAPER, "--run-time", "30", "--no-realtime", "--log", log])
    print("\n" + r.stderr)
    assert r.returncode == EXIT_USAGE
    assert "heli_rig: refusing: timing.ts = 9.9 s holds psi = 100, but 1000 Hz with the velocity filter" in r.stderr
    assert "carries at most psi = 1.3" in r.stderr and "--allow-unsafe-gain overrides" in r.stderr
    # the log and the backend are opened first (they fail fast, the check can take seconds); on the refusal the
    # backend is closed at 0 V before any period ran and the log heli_rig created is removed: nothing started
    assert not log.exists() and not Path(str(log) + ".stats.json").exists()
    assert "safe stop (0 V written, no period run): refused" in r.stderr and "backend sim, 1000 Hz" not in r.stderr
    r = run([rig, paper, "--run-time", "0.5", "--no-realtime", "--log", log, "--allow-unsafe-gain"])
    assert r.returncode == EXIT_OK, r.stderr
    assert "WARNING: unsafe gain override" in r.stderr
    st = json.loads(Path(str(log) + ".stats.json").read_text())
    assert st["unsafe_gain_override"] is True
    g = st["gain_check"]
    assert g["carried"] is False and g["ts"] == 9.9 and g["psi"] == pytest.approx(100.0)
    assert 1.0 < g["psi_max"] < 2.0 and g["ts_max"] < 9.9
    r = run([rig, rigj, "--run-time", "1", "--no-realtime", "--log", log])
    assert r.returncode == EXIT_OK, r.stderr
    assert "gain check: timing.ts = 0.7 s holds psi = 1.075: carried" in r.stderr
    st = json.loads(Path(str(log) + ".stats.json").read_text())
    assert st["unsafe_gain_override"] is False and st["gain_check"]["carried"] is True
