"""The exit codes of ``python -m heli_ptc.tools.heli``, per subcommand: the one table.

Every subcommand returns

* 0 -- success (every check passed);
* 1 -- a check or a step failed (the reason is printed on standard error, and for
  ``demo`` in its summary);
* 2 -- usage error or bad input: a bad flag, a scenario the readers reject, a
  missing file, a run above the size guard (``--max-output-mb``), or an error
  in the model code under models/ (one line naming the file and line;
  ``--debug`` shows the traceback);
* 130 -- interrupted (Ctrl-C).

``heli rig`` passes the exit code of ``heli_rig`` through unchanged; those codes
are read from the C programs' exit-status table (``HELI_EXIT_TABLE`` in
harness/include/heli_exit.h, through :mod:`heli_ptc.tools.exit_codes`), so
they have one home.

:data:`CODES` lists, per subcommand, the codes it can return and when; the
``--help`` epilog of every subcommand is :func:`epilog`.
"""

from __future__ import annotations

import signal

from heli_ptc.tools import exit_codes

_N = exit_codes.numbers()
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
        lists them for heli_rig (:mod:`heli_ptc.tools.exit_codes`).
    """
    return {r.name: (r.status, r.meaning) for r in exit_codes.table() if r.program == "heli_rig"}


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
