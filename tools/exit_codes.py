"""The exit statuses of the heli C programs, read from their one home.

``harness/include/heli_exit.h`` defines the numbers (``HELI_EXIT_OK = 0``,
...) and, in ``HELI_EXIT_TABLE``, what each status means for each program;
the programs print their rows under ``Exit status:`` in ``--help``. This
module parses that header, so Python (tools, tests) never retypes a number.

Usage::

    from heli_ptc.tools import exit_codes
    exit_codes.numbers()["USAGE"]            # 2
    exit_codes.for_program("heli_rig")      # {0: "the run time was reached; ...", ...}
"""

from __future__ import annotations

import functools
import re
from dataclasses import dataclass
from pathlib import Path

from heli_ptc import ROOT

#: The header: the numbers and the per-program table.
HEADER = ROOT / "harness" / "include" / "heli_exit.h"

_NUMBER = re.compile(r"^\s*HELI_EXIT_([A-Z_]+)\s*=\s*(\d+)\s*,?", re.MULTILINE)
_ROW = re.compile(r'^\s*X\("([a-z_]+)",\s*HELI_EXIT_([A-Z_]+),\s*"([^"\\]*)"\)', re.MULTILINE)


@dataclass(frozen=True)
class ExitStatus:
    """One row of ``HELI_EXIT_TABLE``.

    Attributes
    ----------
    program : str
        The program's name (``"heli_sim"``).
    name : str
        The status's name without ``HELI_EXIT_`` (``"USAGE"``).
    status : int
        Its number; for ``SIGNAL_BASE`` the base: the process exits with base + N.
    meaning : str
        The one-line meaning, as ``--help`` prints it.
    """

    program: str
    name: str
    status: int
    meaning: str


@functools.lru_cache(maxsize=4)
def _read(path: Path) -> str:
    try:
        return path.read_text()
    except OSError as e:
        raise FileNotFoundError(f"path: cannot read the exit-status header {path}: {e}") from e


def numbers(path: Path = HEADER) -> dict[str, int]:
    """The exit-status numbers of ``heli_exit.h``.

    Parameters
    ----------
    path : Path
        The header (default :data:`HEADER`).

    Returns
    -------
    dict of str to int
        ``{"OK": 0, "FAILURE": 1, "USAGE": 2, "SIGNAL_BASE": 128}`` (names without ``HELI_EXIT_``).

    Raises
    ------
    ValueError
        The header defines no ``HELI_EXIT_* = N``.
    """
    found = {name: int(value) for name, value in _NUMBER.findall(_read(Path(path)))}
    if not found:
        raise ValueError(f"path: {path} defines no HELI_EXIT_* = N")
    return found


def table(path: Path = HEADER) -> tuple[ExitStatus, ...]:
    """Every row of ``HELI_EXIT_TABLE``, in the header's order.

    Parameters
    ----------
    path : Path
        The header (default :data:`HEADER`).

    Returns
    -------
    tuple of ExitStatus
        One per (program, status).

    Raises
    ------
    ValueError
        No row, or a row naming a status the header does not define.
    """
    nums = numbers(path)
    rows = []
    for program, name, meaning in _ROW.findall(_read(Path(path))):
        if name not in nums:
            raise ValueError(f"path: {path}: HELI_EXIT_TABLE row of {program} names HELI_EXIT_{name}, not defined")
        rows.append(ExitStatus(program, name, nums[name], meaning))
    if not rows:
        raise ValueError(f"path: {path} has no HELI_EXIT_TABLE rows X(\"program\", HELI_EXIT_NAME, \"meaning\")")
    return tuple(rows)


def programs(path: Path = HEADER) -> tuple[str, ...]:
    """The programs of the table, in the header's order.

    Parameters
    ----------
    path : Path
        The header (default :data:`HEADER`).

    Returns
    -------
    tuple of str
        ``("heli_sim", "heli_rig", ...)``.
    """
    return tuple(dict.fromkeys(r.program for r in table(path)))


def for_program(program: str, path: Path = HEADER) -> dict[int, str]:
    """The exit statuses of one program and their meanings.

    Parameters
    ----------
    program : str
        A program of the table (``"heli_sim"``).
    path : Path
        The header (default :data:`HEADER`).

    Returns
    -------
    dict of int to str
        Status number to meaning; the ``SIGNAL_BASE`` row is keyed by the base (128: exit 128 + N).

    Raises
    ------
    KeyError
        ``program`` is not in the table (the message lists the ones that are).
    """
    rows = {r.status: r.meaning for r in table(path) if r.program == program}
    if not rows:
        raise KeyError(f"program: {program!r} is not in {path}; known: {', '.join(programs(path))}")
    return rows
