"""Smoke test of the benchmark runner: it runs and writes a table with every row.

Never asserts a timing (machines are shared and noisy); the numbers of a
``--quick`` run are not meaningful.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

ROWS = (
    "| heli_ctrl_step, `-O2`:",
    "| heli_ctrl_step, `-O3 -march=native`:",
    "| heli_ctrl_step, `-O2 -ffp-contract=off`:",
    "| heli_reference + heli_ctrl_step, `-O2`:",
    "| heli_ctrl_step, `-O2` | hand-written C",
    "| heli_cl_rk4 step, `-O2`:",
    "| heli_sim (equiv),",
    "| heli_sim real-time factor",
    "| pure stepping",
    "| heli_sim (equiv) | SciPy Radau",
    "| `python -m heli_ptc.codegen generate`",
    "| `python -m heli_ptc.codegen check`",
    "| harness rebuild after regeneration",
    "| heli_rig, 1 kHz",
    "| code size of the generated controller",
    "| stack use",
)


@pytest.mark.skipif(shutil.which("cmake") is None or shutil.which("objdump") is None,
                    reason="needs cmake and binutils")
def test_bench_quick_writes_every_row(tmp_path: Path) -> None:
    """``python -m heli_ptc.tools.bench --quick`` exits 0 and its report has every row and a verdict.

    Not a real-time test (it runs beside the others): nothing here asserts a timing, and a rig row that overran on
    a loaded machine is reported as such, not as a failure of the run."""
    out = tmp_path / "BENCH.md"
    r = subprocess.run([sys.executable, "-m", "heli_ptc.tools.bench", "--quick", "--out", str(out)],
                       cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    text = out.read_text()
    assert "Rerun: `" in text and "Machine: " in text
    for row in ROWS:
        assert row in text, f"missing row {row!r}"
    summary = text.split("## Summary", 1)[1].split("##", 1)[0]
    for line in summary.strip().splitlines()[2:]:
        assert line.count("|") == 6, line
    assert "Hand-written law vs generated" in text


def test_bench_sim_refuses_an_unknown_scenario(capsys: pytest.CaptureFixture[str]) -> None:
    """``python -m heli_ptc.tools.bench_sim --scenario X``: an unknown X is named, exit 2, nothing run."""
    from heli_ptc.tools import bench_sim

    assert bench_sim.main(["--scenario", "no-such-scenario"]) == 2
    err = capsys.readouterr().err
    assert "--scenario" in err and "'no-such-scenario'" in err and "'paper'" in err
