"""The suite's real-time gate (tests/xdist_gate.py): an exclusive section never overlaps another test."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent

HOLD = """
import sys, time
sys.path.insert(0, {here!r})
import xdist_gate
xdist_gate.LOCK_DIR = __import__("pathlib").Path({lock!r})
mode = sys.argv[1]
if mode == "rt":
    xdist_gate.acquire(exclusive=False)  # as the test protocol does, then the block inside the test
    with xdist_gate.realtime():
        t0 = time.time(); time.sleep(0.4); t1 = time.time()
else:
    xdist_gate.acquire(exclusive=False)
    t0 = time.time(); time.sleep(0.4); t1 = time.time()
xdist_gate.release()
print(t0, t1)
"""


def _spawn(mode: str, lock: Path) -> subprocess.Popen[str]:
    env = dict(os.environ, PYTEST_XDIST_WORKER="gw-test")
    return subprocess.Popen([sys.executable, "-c", HOLD.format(here=str(HERE), lock=str(lock)), mode],
                            env=env, stdout=subprocess.PIPE, text=True)


def test_exclusive_section_does_not_overlap_shared_ones(tmp_path: Path) -> None:
    shared = [_spawn("sh", tmp_path) for _ in range(2)]
    time.sleep(0.1)
    rt = _spawn("rt", tmp_path)
    spans = [tuple(map(float, p.communicate(timeout=30)[0].split())) for p in (*shared, rt)]
    (a0, a1), (b0, b1), (r0, r1) = spans
    assert a0 < b1 and b0 < a1, "two shared holders run at the same time"
    for s0, s1 in ((a0, a1), (b0, b1)):
        assert r1 <= s0 or r0 >= s1, f"the exclusive section overlapped a shared one: {spans}"


def test_outside_xdist_nothing_is_locked(tmp_path: Path, monkeypatch) -> None:
    import xdist_gate

    monkeypatch.delenv("PYTEST_XDIST_WORKER", raising=False)
    monkeypatch.setattr(xdist_gate, "LOCK_DIR", tmp_path / "locks")
    with xdist_gate.realtime():
        pass
    assert not (tmp_path / "locks").exists()
