"""The exit statuses of the heli C programs, read from their one home.

``harness/include/heli_exit.h`` defines the numbers (``HELI_EXIT_OK = 0``,
...) and, in ``HELI_EXIT_TABLE``, what each status means for each program;
the programs print their rows under ``Exit status:`` in ``--help``. This
module parses that header, so Python (tools, tests) never retypes a number.

Usage::

    from heli_ptc.tools import exit_codes
    exit_codes.numbers()["USAGE"]            # 2
    exit_codes.for_program("heli_rig")      # {0: "the run time was reached; ...", ...}

The second half of the module is the Python CLI's (``python -m heli_ptc.tools.heli``) exit codes per
subcommand, their numbers taken from the same header (section "The CLI's exit codes" below).
"""

from __future__ import annotations

import functools
import re
import signal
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


# ---- The CLI's exit codes -----------------------------------------------------------------------
# The exit codes of ``python -m heli_ptc.tools.heli``, per subcommand: the one table.
#
# Every subcommand returns
#
# * 0 -- success (every check passed);
# * 1 -- a check or a step failed (the reason is printed on standard error, and for
#   ``demo`` in its summary);
# * 2 -- usage error or bad input: a bad flag, a scenario the readers reject, a
#   missing file, a run above the size guard (``--max-output-mb``), or an error
#   in the model code under models/ (one line naming the file and line;
#   ``--debug`` shows the traceback);
# * 130 -- interrupted (Ctrl-C).
#
# ``heli rig`` passes the exit code of ``heli_rig`` through unchanged; those codes
# are read from the C programs' exit-status table (``HELI_EXIT_TABLE`` in
# harness/include/heli_exit.h, through :mod:`heli_ptc.tools.exit_codes`), so
# they have one home.
#
# :data:`CODES` lists, per subcommand, the codes it can return and when; the
# ``--help`` epilog of every subcommand is :func:`epilog`.


_N = numbers()
#: The same numbers as the C programs (harness/include/heli_exit.h); Ctrl-C is 128 + SIGINT, the shell's convention.
OK, FAILED, USAGE, INTERRUPTED = _N["OK"], _N["FAILURE"], _N["USAGE"], _N["SIGNAL_BASE"] + int(signal.SIGINT)

_COMMON_USAGE = "usage error or bad input (bad flag, scenario rejected, missing file, size guard, model error)"


def rig_codes() -> dict[str, tuple[int, str]]:
    """The exit codes of ``heli_rig``, from the C programs' one table.

    Returns
    -------
    dict of str to (int, str)
        Status name (``"OK"``, ``"FAILURE"``, ``"USAGE"``, ``"SIGNAL_BASE"``) ->
        (value, meaning), as ``HELI_EXIT_TABLE`` of harness/include/heli_exit.h
        lists them for heli_rig (:func:`table`).
    """
    return {r.name: (r.status, r.meaning) for r in table() if r.program == "heli_rig"}


def codes(cmd: str) -> list[tuple[str, str]]:
    """The exit codes of one subcommand.

    Parameters
    ----------
    cmd : str
        Subcommand name.

    Returns
    -------
    list of (str, str)
        (code, meaning), in order; a code may be a pattern such as ``128+N``.
    """
    if cmd == "rig":
        rc = rig_codes()
        out = [(str(v), f"heli_rig: {why}") for k, (v, why) in rc.items() if k != "SIGNAL_BASE"]
        out = [(c, w + ("; also heli rig's own bad input, and heli_rig refusing the configuration "
                        "(e.g. 'refusing: ... carries no held psi ...')" if c == str(USAGE) else ""))
               for c, w in out]
        if "SIGNAL_BASE" in rc:
            base, why = rc["SIGNAL_BASE"]
            out.append((f"{base}+N", f"heli_rig: {why} (Ctrl-C: {base + 2})"))
        return out
    failed = {
        "check": "generated/ does not match models/ (drift)",
        "build": "the C harness does not build",
        "sim": "the simulator failed at run time (non-finite state, write error)",
        "demo": "a check or a step failed (its reason is in the summary), or generated/ is stale with --frozen",
    }
    out = [(str(OK), "success")]
    if cmd in failed:
        out.append((str(FAILED), failed[cmd]))
    out.append((str(USAGE), _COMMON_USAGE))
    out.append((str(INTERRUPTED), "interrupted (Ctrl-C)"))
    return out


def epilog(cmd: str) -> str:
    """The ``--help`` epilog of a subcommand: its exit codes.

    Parameters
    ----------
    cmd : str
        Subcommand name.

    Returns
    -------
    str
        ``exit codes:`` followed by one line per code.
    """
    return "exit codes:\n" + "\n".join(f"  {c:>7}  {w}" for c, w in codes(cmd))
