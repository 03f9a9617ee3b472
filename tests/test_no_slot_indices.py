"""No hand-written C and no Python outside generated/ names a vector slot by position (issue 10).

Every slot of every model vector (models/signals.py, models/scenario.py KV) is reached by name: HELI_<VEC>_<SLOT>
macros and heli_api.h fields in C, ``Vector.index``/``pick``/``pack`` in Python. A positional index (``pp[11]``,
``x[4:11]``, ``z[0]``) silently reads the wrong slot after a model edit; this test greps for them.
"""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

#: Names the C uses for model vectors (ports of the exports and their usual local names).
C_NAMES = r"(?:pp|pc|x0|refp|est|est_dot|diag|kv|z|zm|ztrue|x|xn|s|sn|s_next|x_next|z_next|fc|hu|u|v_cmd)"
C_POSITIONAL = re.compile(r"(?<![\w])(?:->|\.)?" + C_NAMES + r"\[\s*[0-9]+\s*\]"
                          r"|(?:out\.|\bl->|law->)v\[\s*[0-9]+\s*\]")  # the law's volts (not a reader value's v[0])
#: In Python the same names also hold batches of points ((n, size) arrays, ``pc[0]`` = the first point), so
#: what is flagged is what only a slot index can be: an integer >= 1 or a slice with a nonzero bound, in
#: the last (or only) position: ``pp[11]``, ``pp[11:13]``, ``x[0:4]``, ``x[:, 4:11]``.
PY_NAMES = r"(?:pp|pc|x0|refp|est|est_dot|diag|kv|x|z|xs|zz)"
_SLOT = r"(?:[1-9][0-9]*|[0-9]*\s*:\s*(?:[2-9]|[1-9][0-9]+)|[1-9][0-9]*\s*:\s*[0-9]*)"  # not [:1], the first point
PY_POSITIONAL = re.compile(r"(?<![\w\"'])(?:\.)?" + PY_NAMES + r"\[(?:[^\]\[]*,\s*)?" + _SLOT + r"\s*\]")
C_DECL = re.compile(r"\b(?:char|unsigned|double|int|long|int32_t|float)\s+\*?\w+\[")


def _files(patterns: tuple[str, ...]) -> list[Path]:
    out: list[Path] = []
    for p in patterns:
        out += [f for f in ROOT.glob(p) if "generated" not in f.parts]
    return sorted(out)


def _hits(files: list[Path], pat: re.Pattern[str], skip: re.Pattern[str] | None = None) -> list[str]:
    hits = []
    for f in files:
        for n, line in enumerate(f.read_text(errors="replace").splitlines(), 1):
            code = re.sub(r'"(?:[^"\\\\]|\\\\.)*"', '""', line.split("//")[0])  # not inside string literals
            if skip is not None and skip.search(code):
                continue
            for m in pat.finditer(code):
                hits.append(f"{f.relative_to(ROOT)}:{n}: {m.group(0)}  <- {line.strip()[:100]}")
    return hits


def test_hand_written_c_names_slots_by_macro() -> None:
    files = _files(("harness/src/**/*.c", "harness/src/*.c", "harness/include/*.h", "harness/tests/**/*.c",
                    "bench/*.c", "fuzz/*.c"))
    assert files
    # a one-character string cursor (s[0] of a char *) is text, not a model vector
    hits = [h for h in _hits(files, C_POSITIONAL, C_DECL) if "src/json_reader.c" not in h
            and not re.search(r"scenario\.c:\d+: s\[0\]", h)]
    assert not hits, "positional slot indices in hand-written C:\n" + "\n".join(hits)


def test_python_names_slots_by_name() -> None:
    files = _files(("tests/*.py", "tools/*.py", "models/*.py", "codegen/*.py"))
    files = [f for f in files if f.name != Path(__file__).name]
    hits = _hits(files, PY_POSITIONAL)
    assert not hits, "positional slot indices in Python:\n" + "\n".join(hits)


def test_the_patterns_catch_what_the_issue_found() -> None:
    """The greps above flag the positional indices issue 10 found (so that they can fail), not point indices."""
    for bad in ("vmax_p, vmax_y = paper_vec.pp[11], paper_vec.pp[12]", "pp[:11] = values", "pp[11:13] = [24.0, 15.0]",
                "z, est = x[0:4], x[4:11]", "rows[k, 4:]", "x[:, 4:11]", "est[:, 5]"):
        assert PY_POSITIONAL.search(bad.replace("rows", "x")), bad
    for ok in ("pc[0]", "refp[:1]", "pp[signals.PP.index('g')]", "x[:nz]", "'pp[14]'"):
        assert not PY_POSITIONAL.search(re.sub(r"'[^']*'", "''", ok)), ok
    for bad in ("out->pp[11] = 24.0;", "law->diag[3]", "z[0] = NAN;", "s.x0[4] = 1.0;", "law->out.v[0]", "l->v[1]"):
        assert C_POSITIONAL.search(bad), bad
    assert not C_POSITIONAL.search("law->out.v[HELI_V_V_P]")
