"""The single-precision rig period (harness/period_f32/heli_period_f32.h): its SAFETY refusals leave 0 V and
name the cause, and its first period equals the double rig period's to float accuracy
(harness/period_f32/test_period_f32.c, one line per check)."""

from __future__ import annotations

import subprocess

import pytest
from heli_ptc.tools import harness

from heli_ptc import ROOT


@pytest.fixture(scope="module")
def program():
    return harness.build("equiv", targets=("heli_test_period_f32",)) / "heli_test_period_f32"


def test_period_f32_safety_and_first_period(program):
    r = subprocess.run([str(program), str(ROOT / "scenarios" / "rig.json")], capture_output=True, text=True)
    print(r.stdout)
    assert r.returncode == 0, r.stdout + r.stderr
    lines = r.stdout.splitlines()
    assert not [ln for ln in lines if ln.startswith("FAIL")], r.stdout
    assert sum(ln.startswith("ok ") for ln in lines) >= 17 and "SAFETY: an encoder jump" in r.stdout


def test_period_f32_kalman_safety_and_first_periods(program, tmp_path):
    """rig.estimator = kalman: the estimator's configuration refusals, 20 periods against the double estimator
    (volts to 1e-4 relative), the innovation stop of a slipping encoder with 0 V, the measured-angle limit."""
    import json

    d = json.loads((ROOT / "scenarios" / "rig.json").read_text())
    d["rig"]["estimator"] = "kalman"
    scen = tmp_path / "rig_kalman.json"
    scen.write_text(json.dumps(d))
    r = subprocess.run([str(program), str(scen)], capture_output=True, text=True)
    print(r.stdout)
    assert r.returncode == 0, r.stdout + r.stderr
    lines = r.stdout.splitlines()
    assert not [ln for ln in lines if ln.startswith("FAIL")], r.stdout
    assert sum(ln.startswith("ok ") for ln in lines) >= 25, r.stdout
    assert "SAFETY kalman: a slipping encoder stops on the innovation" in r.stdout


def test_period_f32_program_reports_bad_usage(program, tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text('{"schema": "heli-scenario/1"}')
    r = subprocess.run([str(program), str(bad)], capture_output=True, text=True)
    assert r.returncode == 2 and "plant" in r.stderr, r.stderr
