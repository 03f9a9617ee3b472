"""Exit codes of every subcommand of ``python -m heli_ptc.tools.heli``, ``--help`` epilogs, ``--json``, size guard.

Each exit code documented in :mod:`heli_ptc.tools.exit_codes` is provoked once with a cheap input, in process
(``heli.main``) where that is enough and as a subprocess where the code comes from another process (heli_rig,
a model error in a copy of the checkout, a signal). Provoked elsewhere, with their own budget: ``demo`` 0 (the
``--quick`` run below; the whole demo in tests/test_cli.py), ``identify`` 0 (tests/test_identify.py), ``bench``
0 (tests/test_bench.py runs the benchmark runner it delegates to).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from heli_ptc.tools import exit_codes, heli, outputs

ROOT = Path(__file__).resolve().parent.parent
COMMANDS = ("generate", "check", "build", "sim", "report", "rig", "demo", "bench", "identify", "sweep")
PAPER = ROOT / "scenarios" / "paper.json"


def run_heli(*args: str, cwd: Path | None = None, root: Path = ROOT, timeout: float = 120,
             **kw) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(root), MPLBACKEND="Agg")
    return subprocess.run([sys.executable, "-m", "heli_ptc.tools.heli", *args], cwd=cwd or root, env=env,
                          capture_output=True, text=True, timeout=timeout, **kw)


def documented(cmd: str) -> set[str]:
    return {c for c, _ in exit_codes.codes(cmd)}


@pytest.fixture(scope="module")
def big_scenario(tmp_path_factory) -> Path:
    p = tmp_path_factory.mktemp("big") / "big.json"
    raw = json.loads(PAPER.read_text())
    raw["sim"].update(t_end=3600.0, dt=1e-6)
    p.write_text(json.dumps(raw))
    return p


@pytest.mark.parametrize("cmd", COMMANDS)
def test_help_exits_0_and_lists_exit_codes(cmd, capsys):
    assert heli.main([cmd, "--help"]) == 0
    out = capsys.readouterr().out
    assert "exit codes:" in out
    for code, meaning in exit_codes.codes(cmd):
        assert re.search(rf"^\s+{re.escape(code)}\s+{re.escape(meaning[:30])}", out, re.M), (code, out)


def test_exit_code_table_is_the_c_programs_table():
    """heli rig's codes are read from the C header that defines them (heli_exit.h), not copied."""
    from heli_ptc.tools import exit_codes

    rows = {r.status: r.meaning for r in exit_codes.table() if r.program == "heli_rig"}
    assert {v: why for v, why in exit_codes.rig_codes().values()} == rows
    assert documented("rig") >= {"0", "1", "2", "128+N"}


def test_harness_module_help():
    r = subprocess.run([sys.executable, "-m", "heli_ptc.tools.harness", "--help"], capture_output=True, text=True,
                       env=dict(os.environ, PYTHONPATH=str(ROOT)), timeout=60)
    assert r.returncode == 0, r.stderr
    assert "usage" in r.stdout.lower()


# ---------------------------------------------------------------- size guard --

@pytest.mark.parametrize("cmd", ["sim", "demo"])
def test_size_guard_refuses_instantly(cmd, big_scenario, capsys):
    t0 = time.perf_counter()
    args = [cmd, str(big_scenario)] + (["--decimate", "1"] if cmd == "sim" else ["--full-resolution"])
    assert heli.main(args) == 2
    assert time.perf_counter() - t0 < 5.0          # refused before anything runs
    err = capsys.readouterr().err
    assert "refusing: this run would write about" in err
    assert "--max-output-mb" in err and "sim.t_end" in err and "sim.dt" in err
    assert "TB" in err or "GB" in err


def test_size_guard_default_decimation_of_sim_is_the_scenarios(big_scenario, capsys):
    """`heli sim` writes every sim.decimate-th step by default: 3.6e8 rows here, refused."""
    assert heli.main(["sim", str(big_scenario)]) == 2
    assert "360000001 rows" in capsys.readouterr().err


def test_size_estimate_is_an_upper_bound(tmp_path):
    """The estimate is >= the bytes Parquet and CSV really take (it is what the guard compares)."""
    import numpy as np

    rng = np.random.default_rng(0)
    rows = rng.standard_normal((2001, len(outputs.signals.CSV_COLUMNS))) * 1e-7
    for fmt in outputs.FORMATS:
        p = outputs.write(tmp_path / f"t{outputs.SUFFIX[fmt]}", rows)
        est = outputs.estimate("t", 2.0, 1e-3, 1, fmt)
        assert est.rows == 2001
        assert est.nbytes >= p.stat().st_size, (fmt, est.nbytes, p.stat().st_size)


def test_stream_keeps_every_nth_row_and_the_last_as_float64(tmp_path):
    """Streaming a CSV: every n-th row and the last; a column of zeros in the first block stays float64."""
    import io

    import numpy as np

    n = 100_001
    t = np.arange(n) * 1e-3
    lines = [f"{x:.17g},0\n" for x in t[:-1]] + [f"{t[-1]:.17g},0.5\n"]
    src = io.BufferedReader(io.BytesIO(("t,a\n" + "".join(lines)).encode()))
    st = outputs.stream_csv(src, tmp_path / "s.parquet", {"decimate": 7}, keep_every=7, keep_rows=True)
    assert st.rows.shape == (n, 2) and st.written == len(range(0, n, 7)) + 1
    import pyarrow.parquet as pq

    tab = pq.read_table(tmp_path / "s.parquet")
    assert [str(f.type) for f in tab.schema] == ["double", "double"]
    got = tab.column("t").to_numpy()
    assert np.array_equal(got[:-1], t[::7]) and got[-1] == t[-1] and tab.column("a").to_numpy()[-1] == 0.5


# --------------------------------------------------------- sim, report, json --

@pytest.fixture(scope="module")
def small_sim(tmp_path_factory):
    out = tmp_path_factory.mktemp("sim")
    with pytest.MonkeyPatch.context() as mp:
        cap: list[str] = []
        mp.setattr(heli, "emit_json", lambda doc: cap.append(json.dumps(heli._jsonable(doc))))
        rc = heli.main(["sim", str(PAPER), "--t-end", "0.05", "--out", str(out), "--json"])
    return out, rc, cap


def test_sim_0_json_and_parquet_metadata(small_sim):
    out, rc, cap = small_sim
    assert rc == 0
    doc = json.loads(cap[0])
    assert doc["format"] == "parquet" and doc["rows"] == 51 and doc["decimate"] == 10
    rows, _, meta = outputs.read(out / "sim.parquet")
    assert rows.shape == (51, len(outputs.signals.CSV_COLUMNS))
    units = json.loads(meta["units"])
    assert units["t"] == "s" and units["theta"] == "rad" and units["V_cmd_p"] == "V" and units["u_p"] == "N m"
    assert meta["scenario_sha256"] == outputs.sha256_of(out / "scenario.json")
    man = json.loads((ROOT / "generated" / "manifest.json").read_text())
    assert meta["manifest_input_hash"] == man["input_hash"]


def test_json_stdout_is_only_the_document(capsys, tmp_path):
    assert heli.main(["sim", str(PAPER), "--reference", "--t-end", "0.002", "--json", "--out", str(tmp_path)]) == 0
    cap = capsys.readouterr()
    doc = json.loads(cap.out)                         # nothing else on standard output
    assert doc["source"] == "reference" and doc["rows"] == 3
    assert "will write about" in cap.err and "Python reference" in cap.err


def test_sim_csv_equals_parquet(small_sim, tmp_path):
    out, _, _ = small_sim
    assert heli.main(["sim", str(PAPER), "--t-end", "0.05", "--format", "csv", "--out", str(tmp_path)]) == 0
    import numpy as np

    a, _, _ = outputs.read(out / "sim.parquet")
    b, _, _ = outputs.read(tmp_path / "sim.csv")
    assert np.array_equal(a, b)                       # bit for bit: both from heli_sim's %.17g rows


def test_report_0_and_2(small_sim, capsys, monkeypatch):
    from heli_ptc.tools import report

    monkeypatch.setattr(report, "_figures", lambda *a, **k: [])  # figures: tests/test_report.py
    out, _, _ = small_sim
    assert heli.main(["report", str(PAPER), "--t-end", "0.05", "--out", str(out), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert Path(doc["report"]).name == "report.md" and doc["trajectory"].endswith("sim.parquet")
    assert heli.main(["report", str(PAPER), "--trajectory", str(out / "missing.parquet")]) == 2
    assert "no such file" in capsys.readouterr().err


def test_sim_1_write_error_keeps_nothing_silent(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    assert heli.main(["sim", str(PAPER), "--t-end", "0.01", "-o", str(blocker / "x.parquet")]) == 1
    assert "cannot write" in capsys.readouterr().err


def test_sim_2_bad_input(capsys):
    assert heli.main(["sim", str(PAPER), "--set", "foo.bar=1"]) == 2
    assert "foo.bar: unknown key" in capsys.readouterr().err
    assert heli.main(["sim", "--decimate", "0"]) == 2


def test_interrupt_is_130(monkeypatch, capsys):
    def boom(args):
        raise KeyboardInterrupt

    monkeypatch.setattr(heli, "cmd_sim", boom)
    assert heli.main(["sim", str(PAPER)]) == 130
    assert "interrupted" in capsys.readouterr().err


@pytest.mark.parametrize("cmd", COMMANDS)
def test_every_subcommand_documents_and_returns_130_on_ctrl_c(cmd, monkeypatch, capsys):
    """Ctrl-C inside any subcommand's work is exit 130 (128 + SIGINT), as its --help says."""
    ap = heli.make_parser()
    sub = next(a for a in ap._actions if isinstance(a, argparse._SubParsersAction))
    parser = sub.choices[cmd]

    def boom(args):
        raise KeyboardInterrupt

    monkeypatch.setattr(heli, "make_parser", lambda: ap)
    parser.set_defaults(fn=boom)
    argv = {"report": [str(PAPER)], "identify": ["log.csv"], "sweep": ["spec.json"]}.get(cmd, [])
    assert heli.main([cmd, *argv]) == 130
    assert "interrupted" in capsys.readouterr().err
    assert ("130", "interrupted (Ctrl-C)") in exit_codes.codes(cmd) or cmd == "rig"


def test_heli_sim_mode_rig_runs_the_rigs_period_code(tmp_path):
    """heli sim --mode rig: heli_sim's rig-realistic mode (the rig's own period code), its columns in the file."""
    import pyarrow.parquet as pq

    out = tmp_path / "o"
    assert heli.main(["sim", str(ROOT / "scenarios" / "rig.json"), "--mode", "rig", "--t-end", "0.2",
                      "--out", str(out), "-q"]) == 0
    names = pq.read_table(out / "sim.parquet").column_names
    assert {"theta_meas", "count_p", "dac_p", "motor_p"} <= set(names)


def test_heli_sim_mode_rig_refusal_is_2_with_the_reason(tmp_path, capsys):
    """The paper's t_s = 9 s at the rig's 1 kHz: heli_sim's gain check refuses (exit 2), the reason printed."""
    assert heli.main(["sim", str(PAPER), "--mode", "rig", "--t-end", "0.2", "--out", str(tmp_path), "-q"]) == 2
    assert "refusing" in capsys.readouterr().err


# ------------------------------------------------------ generate, check, demo --

@pytest.fixture(scope="module")
def copy(tmp_path_factory):
    """A copy of the checkout's sources (models/ edited by the tests below, in order)."""
    c = tmp_path_factory.mktemp("repo")
    for d in ("heli_ptc", "models", "codegen", "tools", "scenarios", "generated", "harness"):
        shutil.copytree(ROOT / d, c / d, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / "pyproject.toml", c / "pyproject.toml")
    return c


def test_check_0_json(capsys):
    assert heli.main(["check", "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == {"ok": True, "problems": [], "fix": ""}


def test_check_1_and_demo_frozen_1_on_drift(copy):
    params = copy / "models" / "params.py"
    text = params.read_text()
    new, n = re.subn(r"Param\(0\.800,", "Param(0.801,", text, count=1)
    assert n == 1
    params.write_text(new)
    r = run_heli("check", "--json", cwd=copy, root=copy)
    assert r.returncode == 1, r.stderr
    doc = json.loads(r.stdout)
    assert not doc["ok"] and doc["problems"] and "make generate" in doc["fix"]
    r = run_heli("demo", "--frozen", "--json", cwd=copy, root=copy)
    assert r.returncode == 1, r.stderr
    doc = json.loads(r.stdout)
    assert doc["result"] == "FAIL" and doc["failed"][0]["name"] == "codegen up to date"
    assert "generated/ does NOT match models/" in r.stderr
    assert not (copy / "out").exists() and not (copy / "build").exists()
    params.write_text(text)


def test_model_error_is_one_line_and_2(copy):
    plant = copy / "models" / "plant.py"
    text = plant.read_text()
    m = re.search(r'_pp\(pp, "([A-Za-z_]+)"', text)
    assert m, "no _pp(pp, ...) use in models/plant.py to break"
    plant.write_text(text.replace(m.group(0), '_pp(pp, "F_nope"', 1))
    try:
        for cmd in ("generate",):
            r = run_heli(cmd, cwd=copy, root=copy)
            assert r.returncode == 2, (cmd, r.stderr)
            assert "Traceback" not in r.stderr
            assert re.search(r"models/plant\.py:\d+: KeyError: .*F_nope", r.stderr), r.stderr
    finally:
        plant.write_text(text)
    assert not list((copy / "generated").glob("*.tmp"))


# ------------------------------------------------------------- build, others --

def test_build_0_1_2(monkeypatch, tmp_path, capsys):
    assert heli.main(["build", "--config", "equiv"]) == 0
    assert heli.main(["build", "--config", "nope"]) == 2
    monkeypatch.setenv("PATH", str(tmp_path))        # no cmake on PATH: the build step fails
    assert heli.main(["build", "--config", "equiv"]) == 1
    assert "cmake not found" in capsys.readouterr().err


@pytest.mark.parametrize("args", [("identify", "no/such/log.csv"), ("bench", "--bogus"), ("generate", "--bogus"),
                                  ("check", "--bogus"), ("demo", "--rho0-given", "1")])
def test_usage_2(args, capsys):
    assert heli.main(list(args)) == 2


# --------------------------------------------------------------------- rig --

def test_rig_returns_heli_rigs_codes(tmp_path, capsys):
    """0 a run, 1 a fault (a pitch limit the start violates), 2 the gain check refusing (reason printed)."""
    base = ["rig", str(PAPER), "--run-time", "0.3", "--out", str(tmp_path)]
    # (the exit codes are tested, not the deadlines: missed ones are not a stop on a loaded CI core)
    assert heli.main(base + ["--ts", "0.7", "--json", "--set", "rig.max_overrun_streak=100000"]) == 0
    assert json.loads(capsys.readouterr().out)["exit_code"] == 0
    assert heli.main(base + ["--ts", "0.7", "--set", "rig.theta_limit_deg=5"]) == 1
    capsys.readouterr()
    assert heli.main(base) == 2                       # t_s = 9.9 s: beyond what 1 kHz carries
    assert re.search(r"heli rig: heli_rig exited 2: heli_rig: refusing: ", capsys.readouterr().err)


def _heli_rig_pids(pgid: int) -> list[int]:
    pids = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                stat = (d / "stat").read_text()
            except OSError:
                continue
            fields = stat.rsplit(")", 1)[1].split()
            if "(heli_rig)" in stat and int(fields[2]) == pgid:
                pids.append(int(d.name))
    return pids


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc")
def test_rig_signal_128_plus_n(tmp_path):
    """Ctrl-C reaches heli_rig too: heli rig waits for its safe stop and returns its 128 + SIGINT."""
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    p = subprocess.Popen([sys.executable, "-m", "heli_ptc.tools.heli", "rig", str(PAPER), "--ts", "0.7",
                          "--run-time", "30", "--out", str(tmp_path),
                          "--set", "rig.max_overrun_streak=100000"], cwd=ROOT, env=env, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, start_new_session=True)
    t0 = time.perf_counter()
    while not _heli_rig_pids(p.pid) and time.perf_counter() - t0 < 60 and p.poll() is None:
        time.sleep(0.1)
    assert _heli_rig_pids(p.pid), "heli_rig did not start"
    time.sleep(1.0)                                   # past its start-up checks: the loop runs
    os.killpg(p.pid, signal.SIGINT)                   # Ctrl-C: the whole process group
    out, err = p.communicate(timeout=60)
    assert p.returncode == 128 + signal.SIGINT, out + err
    assert "heli_rig stopped (its safe stop ran before it exited)" in out, out + err


# -------------------------------------------------------------- demo --quick --

def test_demo_quick_0_report_json_small(tmp_path):
    out = tmp_path / "q"
    r = run_heli("demo", "--quick", "--json", "--out", str(out), timeout=300)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    doc = json.loads(r.stdout)
    assert doc["result"] == "PASS" and doc["quick"] and doc["skipped"]
    assert {c["name"] for c in doc["checks"]} >= {"C == CasADi (bit-identical)", "C vs stiff reference",
                                                   "rig loop", "rig-realistic runs (heli_sim --mode rig)"}
    assert sorted(r["sensing"] for r in doc["psi_limits"] if r["delay_samples"] == 0) == ["filter", "ideal",
                                                                                           "kalman"]  # rig's rate
    # and each estimator with a one-sample delay (rig.delay_samples = 1)
    assert sorted(r["sensing"] for r in doc["psi_limits"] if r["delay_samples"] == 1) == ["filter", "kalman"]
    # what the rig can carry, per estimator (issue 12): each estimator's rig-realistic run at its own t_s
    rr = [r for r in doc["rig_realistic"] if r["mode"] == "rig"]
    assert {r["estimator"] for r in rr} == {"filter", "kalman"} and all(r["rc"] == 0 for r in rr)
    assert "## What the rig can carry, per estimator" in (out / "report.md").read_text(encoding="utf-8")
    assert (out / "fig_rig_capacity_pitch_error.png").exists()
    text = (out / "report.md").read_text(encoding="utf-8")
    assert "(--quick)" in text and "Skipped by --quick" in text
    assert (out / "sim.parquet").exists() and not list(out.glob("*.csv"))[1:]   # rig.csv only
    size = sum(f.stat().st_size for f in out.iterdir())
    assert size < 30e6, size
    assert "demo summary" in r.stderr and "SKIP  Lyapunov" in r.stderr
