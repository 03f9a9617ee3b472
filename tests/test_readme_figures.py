"""The README's speed figures come from BENCHMARKS.md: a figure that drifts from it fails here.

Each figure the README quotes from the benchmarks is followed (no space) by a
marker naming where in BENCHMARKS.md it comes from; rendered Markdown hides it::

    2.46x<!-- bench: "| heli_ctrl_step, `-O2`:" /\\| ([0-9.]+)x \\|/ -->
    3,927<!-- bench: "### paper" > "rodas5p counts:" /(\\d+) steps/ -->

The quoted strings pick one line of BENCHMARKS.md: the only line holding all
of them, or, after ``"SCOPE" >``, the first line holding them below the only
line holding SCOPE. The regular expression must match that line exactly once;
its first group is the benchmark's number. The README's number must equal it
rounded (half up) to the decimals the README writes, and may not carry more
decimals than BENCHMARKS.md. A figure in the README's Speed paragraph that is
not from BENCHMARKS.md says so: ``20<!-- not in BENCHMARKS.md: ... -->``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from decimal import ROUND_HALF_UP, Decimal

import pytest

from heli_ptc import ROOT

README = ROOT / "README.md"
BENCHMARKS = ROOT / "BENCHMARKS.md"

NUMBER = r"\d[\d,]*(?:\.\d+)?"
MARKER = re.compile(rf"(?P<num>{NUMBER})(?P<unit> ?[A-Za-z%]+)?<!-- bench: (?P<sel>.*?) /(?P<re>.*?)/ -->")
SELECTOR = re.compile(r'^(?:"(?P<scope>[^"]+)"\s*>\s*)?(?P<parts>(?:"[^"]+"\s*)+)$')
#: A ratio (``2.4x``) or a time per call (``105 ns``) in the Speed paragraph.
SPEED_FIGURE = re.compile(rf"(?<![\w.]){NUMBER}(?:x\b| ns\b)")


@dataclass(frozen=True)
class Figure:
    """One marked figure of the README."""

    number: str
    selector: str
    regex: str
    line: int


def marked_figures(readme: str) -> list[Figure]:
    figs = []
    for m in MARKER.finditer(readme):
        figs.append(Figure(m["num"], m["sel"], m["re"], readme.count("\n", 0, m.start()) + 1))
    return figs


def bench_line(bench: str, selector: str) -> str:
    m = SELECTOR.match(selector.strip())
    if m is None:
        raise ValueError(f"bad selector {selector!r}")
    parts = re.findall(r'"([^"]+)"', m["parts"])
    lines = bench.splitlines()
    if m["scope"]:
        starts = [i for i, ln in enumerate(lines) if m["scope"] in ln]
        if len(starts) != 1:
            raise ValueError(f"scope {m['scope']!r} is on {len(starts)} lines of BENCHMARKS.md (want 1)")
        hits = [ln for ln in lines[starts[0] + 1:] if all(p in ln for p in parts)][:1]
    else:
        hits = [ln for ln in lines if all(p in ln for p in parts)]
    if len(hits) != 1:
        raise ValueError(f"{selector} selects {len(hits)} lines of BENCHMARKS.md (want 1)")
    return hits[0]


def decimals(s: str) -> int:
    return len(s.split(".")[1]) if "." in s else 0


def check(readme: str, bench: str) -> list[str]:
    """Every marked figure that does not match BENCHMARKS.md, as a message."""
    problems = []
    for f in marked_figures(readme):
        where = f"README.md:{f.line}: {f.number}"
        try:
            line = bench_line(bench, f.selector)
        except ValueError as e:
            problems.append(f"{where}: {e}")
            continue
        found = re.findall(f.regex, line)
        if len(found) != 1:
            problems.append(f"{where}: /{f.regex}/ matches {len(found)} times in {line.strip()!r} (want 1)")
            continue
        b = (found[0][0] if isinstance(found[0], tuple) else found[0]).replace(",", "")
        r = f.number.replace(",", "")
        if decimals(r) > decimals(b):
            problems.append(f"{where}: more decimals than BENCHMARKS.md's {b}")
        elif Decimal(b).quantize(Decimal(1).scaleb(-decimals(r)), rounding=ROUND_HALF_UP) != Decimal(r):
            problems.append(f"{where}: BENCHMARKS.md says {b} ({line.strip()[:100]})")
    return problems


def speed_paragraph(readme: str) -> str:
    m = re.search(r"^- \*\*Speed\*\*.*?(?=^- \*\*|^## )", readme, re.M | re.S)
    assert m is not None, "README.md has no '- **Speed**' paragraph"
    return m.group(0)


def unmarked_speed_figures(readme: str) -> list[str]:
    para = speed_paragraph(readme)
    bad = []
    for m in SPEED_FIGURE.finditer(para):
        # the marker follows the number directly, or after its unit word
        num_end = m.start() + len(re.match(NUMBER, m.group(0)).group(0))
        if not re.match(r"(?: ?[A-Za-z%]+)?<!-- (?:bench:|not in BENCHMARKS\.md)", para[num_end:]):
            bad.append(m.group(0))
    return bad


@pytest.fixture(scope="module")
def texts() -> tuple[str, str]:
    return README.read_text(encoding="utf-8"), BENCHMARKS.read_text(encoding="utf-8")


def test_readme_figures_match_benchmarks(texts: tuple[str, str]) -> None:
    readme, bench = texts
    assert len(marked_figures(readme)) >= 10
    assert check(readme, bench) == []


def test_every_speed_figure_of_the_readme_is_marked(texts: tuple[str, str]) -> None:
    readme, _ = texts
    assert SPEED_FIGURE.search(speed_paragraph(readme))
    assert unmarked_speed_figures(readme) == []


def test_the_check_catches_a_drifted_figure(texts: tuple[str, str]) -> None:
    readme, bench = texts
    f = marked_figures(readme)[0]
    bumped = str(Decimal(f.number.replace(",", "")) + Decimal(1).scaleb(-decimals(f.number)))
    drifted = readme.replace(f"{f.number}", bumped, 1) if readme.count(f.number) == 1 else None
    if drifted is None:   # the first figure's digits occur elsewhere too: change it at its marker
        marker = f"<!-- bench: {f.selector} /{f.regex}/ -->"
        i = readme.index(marker)
        j = readme.rindex(f.number, 0, i)
        drifted = readme[:j] + bumped + readme[j + len(f.number):]
    problems = check(drifted, bench)
    assert len(problems) == 1 and "BENCHMARKS.md says" in problems[0]
    assert check(readme, bench.replace(bench_line(bench, f.selector), "")) != []   # the row disappeared
    assert unmarked_speed_figures(readme.replace("<!-- bench:", "<!-- ", 1)) != []
