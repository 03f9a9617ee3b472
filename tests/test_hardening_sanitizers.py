"""ASan + UBSan, valgrind memcheck, and no heap allocation in the rig loop (issue 5).

* ``build/harness-asan``: the whole harness and the generated C with
  ``-DHELI_SANITIZE=ON`` (harness/cmake/hardening.cmake:
  ``-fsanitize=address,undefined -fno-sanitize-recover=all
  -fno-omit-frame-pointer``). Any report aborts the program; the tests also
  look for report text. Runs: heli_sim (paper, continuous and sampled),
  heli_test_scenario, heli_law_edges, heli_rig (sim backend, and udp with an
  ASan plant server), and the bad-file corpus.
* valgrind memcheck on heli_rig (sim and udp) and heli_plant_server: zero
  errors, zero leaks (``--error-exitcode``, ``--errors-for-leak-kinds=all``).
  heli_sim under valgrind is covered by tests/test_sim.py.
* No allocation in the loop: ``heli_alloc_probe`` (LD_PRELOAD) counts every
  malloc/calloc/realloc/free of the process. A 0.5 s and a 2 s run (1500 more
  periods, ~30 more log-writer drains) make exactly the same number of calls:
  no period and no drain allocates. (The method is the count comparison, not
  a marker: the counts are whole-process.)
"""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import pytest
import test_rig as tr
from heli_ptc.tools import harness

pytestmark = pytest.mark.slow  # a long file: started first (tests/conftest.py)

ROOT = Path(__file__).resolve().parent.parent
PAPER = ROOT / "scenarios" / "paper.json"
BAD = sorted((ROOT / "fuzz" / "corpus" / "scenario").glob("bad_*.json"))
SAN_ENV = {"ASAN_OPTIONS": "detect_leaks=1:abort_on_error=0:exitcode=99:strict_string_checks=1",
           "UBSAN_OPTIONS": "print_stacktrace=1:halt_on_error=1:exitcode=98"}
REPORT_WORDS = ("AddressSanitizer", "LeakSanitizer", "runtime error:", "UndefinedBehaviorSanitizer")


@pytest.fixture(scope="module")
def asan() -> Path:
    """The sanitizer build of everything (rig configuration with the test hooks), in build/harness-asan."""
    bdir = ROOT / "build" / "harness-asan"
    r = subprocess.run(["cmake", "-S", str(ROOT / "harness"), "-B", str(bdir), *harness.CMAKE_ARGS["rig-test"],
                        "-DHELI_SANITIZE=ON"], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    return harness.build("rig-test", build_dir=bdir)


@pytest.fixture(scope="module")
def rigbin() -> Path:
    """The plain rig build (valgrind and the allocation probe)."""
    return harness.build("rig", targets=(*tr.TARGETS, "heli_alloc_probe"))


@pytest.fixture(scope="module")
def scenario(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The rig test scenario: ts = 0.5 s, 1 s, generous overrun budget (sanitizers/valgrind are slow)."""
    return tr.write_scenario(tmp_path_factory.mktemp("san") / "rig.json", run_time_s=1.0, lock_memory=False,
                             realtime=False, max_overrun_streak=100000, udp_timeout_ms=200.0)


def run_san(cmd: list[str | Path], want_rc: int | tuple[int, ...] = 0, timeout: float = 120) -> str:
    """Run a sanitizer-built program; assert its exit code and no sanitizer report. Returns stderr."""
    r = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, timeout=timeout,
                       env={**os.environ, **SAN_ENV})
    for w in REPORT_WORDS:
        assert w not in r.stderr, r.stderr[-4000:]
    want = want_rc if isinstance(want_rc, tuple) else (want_rc,)
    assert r.returncode in want, (cmd, r.returncode, r.stderr[-3000:])
    return r.stderr


def test_sanitized_sim_and_reader(asan: Path, tmp_path: Path) -> None:
    run_san([asan / "heli_sim", PAPER, "-o", tmp_path / "a.csv", "--t-end", "2"])
    run_san([asan / "heli_sim", PAPER, "-o", tmp_path / "b.csv", "--t-end", "1", "--mode", "sampled"])
    run_san([asan / "heli_test_scenario", PAPER])
    run_san([asan / "heli_law_edges", PAPER])


def test_sanitized_bad_files(asan: Path) -> None:
    assert len(BAD) >= 8
    for f in BAD:
        run_san([asan / "heli_sim", f, "--dump-vectors"], want_rc=2)
        run_san([asan / "heli_rig", f, "--no-realtime"], want_rc=2)


@pytest.mark.realtime
def test_sanitized_rig_sim_and_udp(asan: Path, scenario: Path, tmp_path: Path) -> None:
    run_san([asan / "heli_rig", scenario, "--log", tmp_path / "s.csv", "--no-realtime"])
    run_san([asan / "heli_rig", scenario, "--log", tmp_path / "n.csv", "--no-realtime", "--inject-nan", "300"],
            want_rc=1)
    srv, port = tr.start_server(asan, scenario, "--once", "--fault-jump-at", "700")
    try:
        run_san([asan / "heli_rig", scenario, "--backend", "udp", "--udp-port", str(port), "--log",
                 tmp_path / "u.csv", "--no-realtime"], want_rc=1)  # ends on the injected jump
        _, err = srv.communicate(timeout=30)
    finally:
        if srv.poll() is None:
            srv.kill()
            srv.wait()
    assert srv.returncode == 0 and not any(w in err for w in REPORT_WORDS), err[-3000:]
    assert tr.read_stats(tmp_path / "u.csv")["cause"] == "encoder_jump"


VALGRIND = ["valgrind", "-q", "--error-exitcode=99", "--leak-check=full", "--show-leak-kinds=all",
            "--errors-for-leak-kinds=all"]


@pytest.mark.skipif(shutil.which("valgrind") is None, reason="valgrind not installed (tools/bootstrap.sh)")
@pytest.mark.realtime
def test_valgrind_rig_and_plant_server(rigbin: Path, scenario: Path, tmp_path: Path) -> None:
    """memcheck: no invalid access, no leak ('definitely/indirectly lost: 0') in the rig and the server."""
    r = subprocess.run([*VALGRIND, str(rigbin / "heli_rig"), str(scenario), "--log", str(tmp_path / "v.csv"),
                        "--no-realtime", "--run-time", "0.5"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-4000:]
    assert "definitely lost" not in r.stderr and "Invalid" not in r.stderr
    srv = subprocess.Popen([*VALGRIND, str(rigbin / "heli_plant_server"), str(scenario), "--port", "0", "--once",
                            "--watchdog-periods", "100000"],  # valgrind slows the rig far below 1 kHz
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = srv.stdout.readline()
        port = int(line.rsplit(":", 1)[1])
        r = subprocess.run([*VALGRIND, str(rigbin / "heli_rig"), str(scenario), "--backend", "udp", "--udp-port",
                            str(port), "--log", str(tmp_path / "vu.csv"), "--no-realtime", "--run-time", "0.3"],
                           capture_output=True, text=True, timeout=300)
        _, err = srv.communicate(timeout=120)
    finally:
        if srv.poll() is None:
            srv.kill()
            srv.wait()
    assert r.returncode == 0, r.stderr[-4000:]
    assert srv.returncode == 0, err[-4000:]


def _alloc_counts(rigbin: Path, scenario: Path, log: Path, run_time: float) -> dict[str, int]:
    out = log.with_suffix(".alloc")
    r = tr.run([str(rigbin / "heli_rig"), str(scenario), "--log", str(log), "--no-realtime", "--run-time",
                str(run_time)], env={"LD_PRELOAD": str(rigbin / "libheli_alloc_probe.so"),
                                     "HELI_ALLOC_PROBE_OUT": str(out)})
    assert r.returncode == 0, r.stderr
    words = out.read_text().split()
    counts = {words[i]: int(words[i + 1]) for i in range(0, len(words), 2)}
    assert counts["malloc"] > 0, "the probe did not count anything (LD_PRELOAD not applied?)"
    return counts


@pytest.mark.realtime
def test_no_heap_allocation_per_period(rigbin: Path, scenario: Path, tmp_path: Path) -> None:
    short = _alloc_counts(rigbin, scenario, tmp_path / "short.csv", 0.5)
    long = _alloc_counts(rigbin, scenario, tmp_path / "long.csv", 2.0)
    print(f"\n[alloc probe] 0.5 s: {short}; 2 s: {long}")
    assert tr.read_stats(tmp_path / "long.csv")["periods"] > tr.read_stats(tmp_path / "short.csv")["periods"] + 1000
    assert short == long
