"""The command line: --help, bad input, paths relative to the cwd, and the whole demo (its out/ under 30 MB).

The frozen drift stop and every exit code of every subcommand: tests/test_cli_exit_codes.py.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
COMMANDS = ("generate", "check", "build", "sim", "report", "rig", "demo", "bench", "identify", "sweep")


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
    (("report", "--trajectory", "missing.parquet"), "no such file"),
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
    assert (out / "reference.parquet").exists()
    r = heli("report", "s.json", "--t-end", "0.01", "--out", "o", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert (out / "report.md").exists()


@pytest.mark.slow
@pytest.mark.skipif(not (ROOT / "tools" / "harness.py").exists(), reason="C harness not present")
def test_whole_demo(tmp_path):
    # Not a real-time test (it runs beside the others): `make demo` is what a user runs on a development
    # machine, and its rig step allows 0.25 s of missed deadlines in a row for that (tools/heli.py, step 5).
    # Held alone, the whole demo (80-150 s, of which the rig loop is 2.5 s) left the other worker idle.
    out = tmp_path / "demo"
    r = heli("demo", "--frozen", "--out", str(out), "--rig-time", "2", timeout=600)
    print(r.stdout[-4000:])
    assert "demo summary" in r.stdout
    assert re.search(r"PASS\s+C == CasADi \(bit-identical\).*max \|diff\| = 0\b", r.stdout)
    assert re.search(r"PASS\s+C vs stiff reference", r.stdout)
    assert (out / "sim.parquet").exists() and (out / "report.md").exists()
    size = sum(f.stat().st_size for f in out.iterdir())
    assert size < 30e6, f"the demo's out/ holds {size / 1e6:.1f} MB"
    text = (out / "report.md").read_text(encoding="utf-8")
    assert "Figure 5.9: Required control inputs" in text and "## Rig loop timing" in text
    assert "WARNING" not in text
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
