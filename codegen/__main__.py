"""Command line: ``python -m heli_ptc.codegen {generate,check,schema}``.

Exit codes: 0 success, 1 check found drift, 2 bad input or usage.
"""

from __future__ import annotations

import argparse
import sys
import time
import traceback
from pathlib import Path

from heli_ptc import ROOT


def _gen():  # noqa: ANN202 -- the module, imported late so that an error in models/ is a message too
    from heli_ptc.codegen import generate

    return generate


def _generate(args: argparse.Namespace) -> int:
    t0 = time.perf_counter()
    gen = _gen()
    opts = gen.load_options()
    files, manifest = gen.render(opts)
    gen.write(files, manifest, gen.GENERATED)
    n = len(files) + 1
    print(f"codegen: wrote {n} files to generated/ ({manifest['input_hash'][:19]}...) "
          f"in {time.perf_counter() - t0:.2f} s")
    return 0


def _check(args: argparse.Namespace) -> int:
    gen = _gen()
    problems = gen.check(gen.GENERATED)
    if problems:
        print("codegen check: generated/ does NOT match models/:", file=sys.stderr)
        for p in problems:
            print(f"  - {p}", file=sys.stderr)
        print(f"codegen check: to fix, run: {gen.FIX_COMMAND}", file=sys.stderr)
        return 1
    print("codegen check: generated/ matches models/")
    return 0


README_BEGIN = "<!-- schema:begin -->"
README_END = "<!-- schema:end -->"


def schema_table() -> str:
    """The scenario keys as a Markdown table.

    Returns
    -------
    str
        The table, one line per key of :data:`models.scenario.SCHEMA`.
    """
    from heli_ptc.models.scenario import SCHEMA

    lines = ["| key | type | unit | default | range / choices | meaning |", "|---|---|---|---|---|---|"]
    for k in SCHEMA:
        if k.kind == "enum":
            rng = ", ".join(f"`{c}`" for c in k.choices)
        elif k.kind in ("number", "integer", "vector", "matrix"):
            lb = "(" if k.lo_open else "["
            rng = f"{lb}{k.lo:g}, {k.hi:g}]"
        else:
            rng = ""
        kind = k.kind + (f"[{k.n}]" if k.kind == "vector" else f"[{k.n}x{k.n}]" if k.kind == "matrix" else "")
        default = "**required**" if k.default is None else f"`{k.default}`"
        lines.append(f"| `{k.path}` | {kind} | {k.unit} | {default} | {rng} | {k.doc} |")
    return "\n".join(lines) + "\n"


def readme_with_schema(text: str) -> str:
    """README text with the schema table between the markers replaced.

    Parameters
    ----------
    text : str
        README text containing :data:`README_BEGIN` and :data:`README_END`.

    Returns
    -------
    str
        The updated text.
    """
    i, j = text.index(README_BEGIN) + len(README_BEGIN), text.index(README_END)
    return text[:i] + "\n" + schema_table() + text[j:]


def _schema(args: argparse.Namespace) -> int:
    if args.update_readme:
        p = ROOT / "README.md"
        p.write_text(readme_with_schema(p.read_text(encoding="utf-8")), encoding="utf-8")
        print(f"codegen: updated the scenario table in {p.name}")
        return 0
    sys.stdout.write(schema_table())
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point.

    Parameters
    ----------
    argv : list of str, optional
        Arguments (default: ``sys.argv[1:]``).

    Returns
    -------
    int
        Exit code.
    """
    ap = argparse.ArgumentParser(prog="python -m heli_ptc.codegen",
                                 description="Generate C from models/ into generated/, or check for drift.")
    sub = ap.add_subparsers(dest="cmd", required=True)
    sub.add_parser("generate", help="regenerate generated/ from models/").set_defaults(fn=_generate)
    sub.add_parser("check", help="fail (exit 1) if generated/ does not match models/").set_defaults(fn=_check)
    sp = sub.add_parser("schema", help="print the scenario keys as a Markdown table")
    sp.add_argument("--update-readme", action="store_true", help="write the table into README.md")
    sp.set_defaults(fn=_schema)
    ap.add_argument("--debug", action="store_true", help="show the Python traceback of a model error")
    args = ap.parse_args(argv)
    try:
        return int(args.fn(args))
    except Exception as e:  # noqa: BLE001 -- every failure of the models becomes one line (exit 2)
        if args.debug:
            raise
        print(f"codegen: error: {model_error_message(e)}", file=sys.stderr)
        print("codegen: nothing was written to generated/ (--debug shows the traceback)", file=sys.stderr)
        return 2


def model_error_message(e: BaseException) -> str:
    """One line for an error raised while building the models: where under models/ and what.

    Parameters
    ----------
    e : BaseException
        The exception.

    Returns
    -------
    str
        ``models/<file>.py:<line>: <what>`` for an error raised in model code
        (the innermost frame under models/ or codegen/), else the message.
    """
    what = str(e.args[0]) if isinstance(e, KeyError) and e.args else str(e)
    if type(e).__name__ in ("ModelError", "ScenarioError", "GenerateError", "NotACheckoutError"):
        return what
    frames = []
    for fr in traceback.extract_tb(e.__traceback__):
        try:
            rel = Path(fr.filename).resolve().relative_to(ROOT).as_posix()
        except ValueError:
            continue
        if rel.startswith("models/"):
            frames.append(f"{rel}:{fr.lineno}: ")
    # the model file that used the name, not the layout helper that looked it up
    callers = [f for f in frames if not f.startswith(("models/signals.py", "models/backend.py"))]
    where = (callers or frames or [""])[-1]
    hint = ""
    if isinstance(e, KeyError) and what.startswith("PP: no slot named"):
        hint = " (a plant parameter: add a PlantParam row and its value in every set of models/params.py)"
    elif isinstance(e, KeyError) and "no slot named" in what:
        hint = " (add the slot to models/signals.py, or fix the name)"
    elif isinstance(e, NameError | AttributeError):
        hint = " (a name the model uses is not defined)"
    return f"{where}{type(e).__name__}: {what}{hint}"


if __name__ == "__main__":
    sys.exit(main())
