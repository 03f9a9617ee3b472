"""The start-up gain check is bounded (issue 11): a configuration whose check would run for hours is refused
within the stated budget (heli_limit.h: 2e7 sampled steps; 120 s of wall time as a backstop, or less on request),
like an uncarried gain: --allow-unsafe-gain overrides it, with a WARNING."""

from __future__ import annotations

import json
import subprocess
import time
from pathlib import Path

import pytest
from heli_ptc.tools import harness

ROOT = Path(__file__).resolve().parent.parent
PAPER = ROOT / "scenarios" / "paper.json"


@pytest.fixture(scope="module")
def bindir() -> Path:
    return harness.build("equiv")


def _scenario(tmp_path: Path, **timing: float) -> Path:
    d = json.loads(PAPER.read_text())
    d["timing"].update(timing)
    p = tmp_path / "s.json"
    p.write_text(json.dumps(d))
    return p


def test_huge_tp_check_is_refused_within_its_budget(bindir: Path, tmp_path: Path) -> None:
    """tp = 1e6 s, ts just below: the configured run alone would be 1e9 samples (hours); refused in ~2 s."""
    p = _scenario(tmp_path, tp=1e6, ts=999990.0)
    t0 = time.monotonic()
    r = subprocess.run([str(bindir / "heli_sim"), str(p), "--mode", "rig", "--gain-check-seconds", "2", "-o",
                        str(tmp_path / "x.csv")], capture_output=True, text=True, timeout=120)
    took = time.monotonic() - t0
    assert r.returncode == 2, r.stderr
    assert "exceeded its budget" in r.stderr and "timing.ts = 999990" in r.stderr
    assert not (tmp_path / "x.csv").exists() or (tmp_path / "x.csv").stat().st_size == 0
    assert took < 60, took  # the stated bound is 2 s of checking; generous for a loaded CI machine


def test_limit_search_is_bounded_too(bindir: Path, tmp_path: Path) -> None:
    p = _scenario(tmp_path, tp=1e6, ts=9.9)
    r = subprocess.run([str(bindir / "heli_sim"), str(p), "--limit", "--gain-check-seconds", "1"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 1 and "exceeded its budget" in r.stderr, r.stderr


def test_budget_option_is_validated(bindir: Path) -> None:
    for bad in ("0", "-1", "121", "nan", "x"):
        r = subprocess.run([str(bindir / "heli_sim"), str(PAPER), "--limit", "--gain-check-seconds", bad],
                           capture_output=True, text=True, timeout=60)
        assert r.returncode == 2 and "--gain-check-seconds" in r.stderr, (bad, r.stderr)


def test_a_budget_refusal_is_overridden_like_an_uncarried_gain(bindir: Path, tmp_path: Path) -> None:
    p = _scenario(tmp_path, tp=1e6, ts=999990.0)
    r = subprocess.run([str(bindir / "heli_sim"), str(p), "--mode", "rig", "--gain-check-seconds", "1",
                        "--allow-unsafe-gain", "--t-end", "0.5", "-o", str(tmp_path / "x.csv")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "WARNING: unsafe gain override" in r.stderr and "exceeded its budget" in r.stderr


def _strict(text: str) -> dict:
    def no_constants(name: str) -> None:
        raise AssertionError(f"bare {name} in a C program's JSON")
    return json.loads(text, parse_constant=no_constants)


def test_every_json_heli_sim_prints_is_strict_json(bindir: Path, tmp_path: Path) -> None:
    """--limit, --limit-at and --dump-vectors print through cJSON (heli_json_out.h): a non-finite number
    is null (issue 10 item 8: `"ts_unstable": inf.0` crashed the demo's reader)."""
    tv = tmp_path / "tv.json"
    d = json.loads(PAPER.read_text())
    d["input_path"] = "tanh_volts"
    tv.write_text(json.dumps(d))
    for args in (["--limit", "--rate", "250"], ["--limit-at", "9.95"], ["--dump-vectors"]):
        for sc in (PAPER, tv):
            r = subprocess.run([str(bindir / "heli_sim"), str(sc), *args], capture_output=True, text=True, timeout=300)
            assert r.returncode == 0, r.stderr
            _strict(r.stdout)
