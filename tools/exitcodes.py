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
are read from the C header that defines them (``HELI_RIG_EXIT_*`` in
harness/include/heli_rig.h), so they have one home.

:data:`CODES` lists, per subcommand, the codes it can return and when; the
``--help`` epilog of every subcommand is :func:`epilog`.
"""

from __future__ import annotations

import re

from heli_ptc import ROOT

OK, FAILED, USAGE, INTERRUPTED = 0, 1, 2, 130

_COMMON_USAGE = "usage error or bad input (bad flag, scenario rejected, missing file, size guard, model error)"
RIG_HEADER = ROOT / "harness" / "include" / "heli_rig.h"


def rig_codes() -> dict[str, tuple[int, str]]:
    """The exit codes of ``heli_rig``, from its header.

    Returns
    -------
    dict of str to (int, str)
        ``HELI_RIG_EXIT_<NAME>`` suffix -> (value, the header's comment).

    Raises
    ------
    RuntimeError
        The header is missing or defines none.
    """
    try:
        text = RIG_HEADER.read_text(encoding="utf-8")
    except OSError as e:
        raise RuntimeError(f"{RIG_HEADER}: cannot read the heli_rig exit codes: {e.strerror}") from None
    found = {m[1]: (int(m[2]), m[3].strip())
             for m in re.finditer(r"#define\s+HELI_RIG_EXIT_(\w+)\s+(\d+)\s*/\*\s*(.*?)\s*\*/", text)}
    if not found:
        raise RuntimeError(f"{RIG_HEADER}: no HELI_RIG_EXIT_* definitions")
    return found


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
