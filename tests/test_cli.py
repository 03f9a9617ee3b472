"""The command line: --help, exit codes, the frozen drift stop, and the whole demo."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
COMMANDS = ("generate", "check", "build", "sim", "report", "rig", "demo", "bench", "identify")


def heli(*args: str, cwd: Path | None = None, root: Path = ROOT, timeout: float = 300):
    env = dict(os.environ, PYTHONPATH=str(root), MPLBACKEND="Agg")
    return subprocess.run([sys.executable, "-m", "heli_ptc.tools.heli", *args], cwd=cwd or root, env=env,
                          capture_output=True, text=True, timeout=timeout)


@pytest.mark.parametrize("cmd", COMMANDS)
def test_every_subcommand_has_help(cmd, tmp_path):
    r = heli(cmd, "--help", cwd=tmp_path)   # from outside the checkout
    assert r.returncode == 0, r.stderr
    assert "usage:" in r.stdout


@pytest.mark.parametrize("args, message", [
    ((), "required"),                                           # no subcommand
    (("fly",), "invalid choice"),
    (("sim", "no/such/scenario.json"), "no such file"),
    (("sim", "--set", "foo.bar=1"), "foo.bar: unknown key"),
    (("sim", "--set", "gains.gamma1"), "expected key=value"),
    (("sim", "--rho0-given", "1"), "--rho0-given"),
    (("sim", "--ts", "12"), "timing.ts"),                       # ts >= tp
    (("sim", "--params", "bogus"), "invalid choice"),
    (("report", "--csv", "missing.csv"), "no such file"),
    (("bench", "--bogus"), "unrecognized arguments"),
])
def test_bad_input_exits_2(args, message, tmp_path):
    r = heli(*args, cwd=tmp_path)
    assert r.returncode == 2, (r.stdout, r.stderr)
    assert message in r.stderr


def test_scenario_path_relative_to_cwd(tmp_path):
    scen = tmp_path / "s.json"
    scen.write_text((ROOT / "scenarios" / "paper.json").read_text())
    out = tmp_path / "o"
    r = heli("sim", "s.json", "--reference", "--t-end", "0.01", "--out", "o", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "Python reference" in r.stdout          # labelled: not the C simulator
    assert (out / "reference.csv").exists()
    r = heli("report", "s.json", "--t-end", "0.01", "--out", "o", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert (out / "report.md").exists()


def test_demo_frozen_stops_on_drift_before_simulating(tmp_path):
    copy = tmp_path / "repo"
    copy.mkdir()
    for d in ("heli_ptc", "models", "codegen", "tools", "scenarios", "generated", "harness"):
        shutil.copytree(ROOT / d, copy / d, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / "pyproject.toml", copy / "pyproject.toml")
    params = copy / "models" / "params.py"
    text = params.read_text()
    new, n = re.subn(r"Param\(0\.800,", "Param(0.801,", text, count=1)
    if n == 0:  # fall back to any B_p literal
        new, n = re.subn(r"0\.8\b", "0.81", text, count=1)
    assert n == 1, "could not find a coefficient to edit in models/params.py"
    params.write_text(new)
    r = heli("demo", "--frozen", cwd=copy, root=copy)
    assert r.returncode == 1, (r.stdout, r.stderr)
    assert "generated/ does NOT match models/" in r.stderr
    assert "models/params.py" in r.stderr                # the copy's sources were checked
    assert "make generate" in r.stderr                    # the command to fix it
    assert "stopped before building or simulating" in r.stdout
    assert "[2/6]" not in r.stdout
    assert not (copy / "out").exists() and not (copy / "build").exists()
    assert not list(copy.rglob("*.csv"))
    # and nothing was regenerated
    for f in (ROOT / "generated").iterdir():
        if f.is_file():
            assert (copy / "generated" / f.name).read_bytes() == f.read_bytes()


@pytest.mark.slow
@pytest.mark.skipif(not (ROOT / "tools" / "harness.py").exists(), reason="C harness not present")
@pytest.mark.realtime
def test_whole_demo(tmp_path):
    out = tmp_path / "demo"
    r = heli("demo", "--frozen", "--out", str(out), "--rig-time", "2", timeout=600)
    print(r.stdout[-4000:])
    assert "demo summary" in r.stdout
    assert re.search(r"PASS\s+C == CasADi \(bit-identical\).*max \|diff\| = 0\b", r.stdout)
    assert re.search(r"PASS\s+C vs stiff reference", r.stdout)
    assert (out / "sim.csv").exists() and (out / "report.md").exists()
    text = (out / "report.md").read_text(encoding="utf-8")
    assert "Figure 5.9: Required control inputs" in text and "## Rig loop timing" in text
    assert "WARNING" not in text
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
