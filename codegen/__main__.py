"""Command line: ``python -m codegen {generate,check,schema}``.

Exit codes: 0 success, 1 check found drift, 2 bad input or usage.
"""

from __future__ import annotations

import argparse
import sys
import time

from codegen import generate as gen
from models.scenario import ScenarioError


def _generate(args: argparse.Namespace) -> int:
    t0 = time.perf_counter()
    opts = gen.load_options()
    files, manifest = gen.render(opts)
    gen.write(files, manifest, gen.GENERATED)
    n = len(files) + 1
    print(f"codegen: wrote {n} files to generated/ ({manifest['input_hash'][:19]}...) "
          f"in {time.perf_counter() - t0:.2f} s")
    return 0


def _check(args: argparse.Namespace) -> int:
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
    from models.scenario import SCHEMA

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
        p = gen.ROOT / "README.md"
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
    ap = argparse.ArgumentParser(prog="python -m codegen",
                                 description="Generate C from models/ into generated/, or check for drift.")
    sub = ap.add_subparsers(dest="cmd", required=True)
    sub.add_parser("generate", help="regenerate generated/ from models/").set_defaults(fn=_generate)
    sub.add_parser("check", help="fail (exit 1) if generated/ does not match models/").set_defaults(fn=_check)
    sp = sub.add_parser("schema", help="print the scenario keys as a Markdown table")
    sp.add_argument("--update-readme", action="store_true", help="write the table into README.md")
    sp.set_defaults(fn=_schema)
    args = ap.parse_args(argv)
    try:
        return int(args.fn(args))
    except (gen.GenerateError, ScenarioError) as e:
        print(f"codegen: error: {e}", file=sys.stderr)
        print("codegen: nothing was written to generated/", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
