"""Bounded libFuzzer runs of the two outside-input parsers, and the regressions (issue 5).

``heli_scenario_parse`` (every scenario file) and ``heli_packet_decode``
(every UDP datagram) are fuzzed with ``-fsanitize=fuzzer,address,undefined``
(clang from Debian: ``clang``, ``libclang-rt-14-dev``), from the seed corpus
``fuzz/corpus/<target>/`` (copied: the run's finds go to a temporary
directory). Each target runs for ``-max_total_time=15`` s (and at most
``-runs=2000000``); the test prints the executions. Every input in
``fuzz/regressions/<target>/`` (crashes found so far, minimised) is replayed
and must pass. The longer documented run is in fuzz/README.md.
"""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
TARGETS = ("fuzz_scenario", "fuzz_packet")
FUZZ_SECONDS = 15

pytestmark = [pytest.mark.skipif(shutil.which("clang") is None,
                                 reason="clang not installed (tools/bootstrap.sh installs clang libclang-rt-14-dev)"),
              pytest.mark.slow]  # a long file: started first (tests/conftest.py)


@pytest.fixture(scope="module")
def fuzzdir() -> Path:
    """build/fuzz: CC=clang, -DHELI_FUZZ=ON, only the fuzz targets built."""
    bdir = ROOT / "build" / "fuzz"
    r = subprocess.run(["cmake", "-S", str(ROOT / "harness"), "-B", str(bdir), "-DHELI_BUILD=rig", "-DHELI_FUZZ=ON",
                        "-DCMAKE_C_COMPILER=clang"], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    r = subprocess.run(["cmake", "--build", str(bdir), "-j", "2", "--target", *TARGETS], capture_output=True,
                       text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    return bdir


@pytest.mark.parametrize("target", TARGETS)
def test_bounded_fuzz_run(fuzzdir: Path, tmp_path: Path, target: str) -> None:
    name = target.removeprefix("fuzz_")
    corpus = tmp_path / "corpus"
    shutil.copytree(ROOT / "fuzz" / "corpus" / name, corpus)
    n_seeds = len(list(corpus.iterdir()))
    r = subprocess.run([str(fuzzdir / target), f"-max_total_time={FUZZ_SECONDS}", "-runs=2000000", "-seed=1",
                        "-print_final_stats=1", f"-artifact_prefix={tmp_path}/", "-max_len=8192", str(corpus)],
                       capture_output=True, text=True, timeout=FUZZ_SECONDS + 120, cwd=tmp_path)
    crashes = sorted(p.name for p in tmp_path.glob("crash-*")) + sorted(p.name for p in tmp_path.glob("leak-*"))
    assert r.returncode == 0 and not crashes, f"{target} found {crashes}:\n{r.stderr[-4000:]}"
    m = re.search(r"stat::number_of_executed_units:\s*(\d+)", r.stderr)
    assert m, r.stderr[-2000:]
    execs = int(m.group(1))
    cov = re.findall(r"cov: (\d+)", r.stderr)
    print(f"\n[{target}] {execs} executions in <= {FUZZ_SECONDS} s, coverage {cov[-1] if cov else '?'} edges, "
          f"corpus {n_seeds} -> {len(list(corpus.iterdir()))} inputs, no crash")
    assert execs > 1000


@pytest.mark.parametrize("target", TARGETS)
def test_regressions_replay(fuzzdir: Path, target: str) -> None:
    """Every past finding (fuzz/regressions/<target>/) and every seed runs clean."""
    name = target.removeprefix("fuzz_")
    files = sorted((ROOT / "fuzz" / "regressions" / name).glob("*")) + sorted(
        (ROOT / "fuzz" / "corpus" / name).glob("*"))
    files = [f for f in files if f.is_file() and f.name != "README"]
    r = subprocess.run([str(fuzzdir / target), *map(str, files)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-4000:]
