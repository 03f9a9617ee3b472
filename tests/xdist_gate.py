"""Real-time sections of the suite run alone when pytest-xdist runs tests in parallel.

``heli_rig`` checks its deadlines in wall-clock time (``rig.max_overrun_streak``
missed 1 ms periods in a row are a safe stop). On CI's two cores a second
pytest worker compiling or simulating next to it can starve the loop thread for
10 ms and turn a correct run into an ``overrun`` stop. So every test holds a
*shared* lock while it runs, and a test marked ``@pytest.mark.realtime`` (or a
block inside ``with realtime():``) holds it *exclusively*: no other test runs
at the same time. The lock is fair (a turnstile lock taken before the gate), so
a waiting real-time section is not starved by a stream of short tests.

Without pytest-xdist (``PYTEST_XDIST_WORKER`` unset) nothing is locked.

``make test`` runs the marked tests in a second pytest run of their own, after the parallel one
(``-m "not realtime"``): there the gate serves the ``with realtime():`` blocks only, and no worker idles
while the other drains its current test before each marked one (measured on a cold CI run: 350 s of
idle worker time, 156 s of it the whole demo held alone, no longer marked). The marker and the gate
still apply to any other pytest-xdist run.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
from collections.abc import Iterator
from pathlib import Path
from typing import IO

ROOT = Path(__file__).resolve().parent.parent
LOCK_DIR = ROOT / "build" / "pytest-locks"

_held: dict[str, IO[str] | int] = {}


def parallel() -> bool:
    """True when this process is a pytest-xdist worker."""
    return "PYTEST_XDIST_WORKER" in os.environ


def _open(name: str) -> IO[str]:
    LOCK_DIR.mkdir(parents=True, exist_ok=True)
    return open(LOCK_DIR / name, "a")


def acquire(exclusive: bool) -> None:
    """Take the gate (shared or exclusive) through the turnstile; no-op outside xdist."""
    if not parallel():
        return
    turnstile = _open("turnstile.lock")
    gate = _open("gate.lock")
    try:
        fcntl.flock(turnstile, fcntl.LOCK_EX)
        fcntl.flock(gate, fcntl.LOCK_EX if exclusive else fcntl.LOCK_SH)
    finally:
        fcntl.flock(turnstile, fcntl.LOCK_UN)
        turnstile.close()
    _held["gate"] = gate
    _held["mode"] = int(exclusive)


def release() -> None:
    """Release the gate if this process holds it."""
    gate = _held.pop("gate", None)
    _held.pop("mode", None)
    if gate is not None:
        fcntl.flock(gate, fcntl.LOCK_UN)
        gate.close()


@contextlib.contextmanager
def realtime() -> Iterator[None]:
    """Run the block with no other test running (wall-clock deadlines inside)."""
    if not parallel() or _held.get("mode") == 1:
        yield
        return
    had = "gate" in _held
    release()
    acquire(exclusive=True)
    try:
        yield
    finally:
        release()
        if had:
            acquire(exclusive=False)
