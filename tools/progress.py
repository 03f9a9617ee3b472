"""Progress bars for the command line (tqdm on standard error), off when not a TTY or with ``--quiet``.

Every bar goes to standard error, so standard output (results, ``--json``)
stays clean; when standard error is not a terminal (logs, CI, tests) or
``--quiet`` was given, :func:`bar` returns a bar that draws nothing.
"""

from __future__ import annotations

import sys
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

_QUIET = False


def set_quiet(quiet: bool) -> None:
    """Disable (``True``) or re-enable every progress bar of this process.

    Parameters
    ----------
    quiet : bool
        ``--quiet`` of the command line.
    """
    global _QUIET
    _QUIET = bool(quiet)


def enabled() -> bool:
    """Whether bars are drawn: standard error is a terminal and ``--quiet`` was not given.

    Returns
    -------
    bool
        True when bars are drawn.
    """
    return not _QUIET and sys.stderr.isatty()


@contextmanager
def bar(total: float, desc: str, unit: str = "it") -> Iterator[Any]:
    """A tqdm bar on standard error (a no-op bar when disabled).

    Parameters
    ----------
    total : float
        The amount at completion (e.g. simulated seconds, runs).
    desc : str
        Label.
    unit : str
        Unit of ``total``.

    Yields
    ------
    tqdm.tqdm
        Call ``.update(n)`` or set ``.n`` and ``.refresh()``; see :func:`advance_to`.
    """
    from tqdm import tqdm

    b = tqdm(total=total, desc=desc, unit=unit, file=sys.stderr, disable=not enabled(), leave=False,
             dynamic_ncols=True, bar_format="{l_bar}{bar}| {n:.3g}/{total:.3g} {unit} [{elapsed}<{remaining}]")
    try:
        yield b
    finally:
        b.close()


def advance_to(b: Any, value: float) -> None:
    """Move a bar to ``value`` (monotone; e.g. the last simulated time).

    Parameters
    ----------
    b : tqdm.tqdm
        A bar of :func:`bar`.
    value : float
        New position (values below the current one are ignored).
    """
    if value > b.n:
        b.update(min(value, b.total) - b.n)


@contextmanager
def ticking(desc: str, interval_s: float = 0.5) -> Iterator[None]:
    """An elapsed-time bar for a step whose progress cannot be measured (a library call).

    Parameters
    ----------
    desc : str
        Label.
    interval_s : float
        Redraw interval (s).

    Yields
    ------
    None
        While the step runs; a background thread redraws the elapsed time.
    """
    if not enabled():
        yield
        return
    import threading

    from tqdm import tqdm

    b = tqdm(total=None, desc=desc, file=sys.stderr, leave=False, bar_format="{desc}: {elapsed} elapsed")
    stop = threading.Event()

    def tick() -> None:
        while not stop.wait(interval_s):
            b.refresh()

    th = threading.Thread(target=tick, daemon=True)
    th.start()
    try:
        yield
    finally:
        stop.set()
        th.join()
        b.close()
