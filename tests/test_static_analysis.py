"""The static check of the target code (harness/embedded/static-analysis/cppcheck.sh, docs/static-analysis.md).

cppcheck's own checks over the float32 and float64 law, the period, the target
start-up and the PIL program, and its MISRA C:2012 addon over what would be
flashed: no finding may be left without a justified suppression, and every
suppression must carry its reason and still match something (the script
fails on ``unmatchedSuppression``). A file with known defects, handed to the
script, must make it fail (the check can fail).

Skipped only when cppcheck is not installed (``tools/bootstrap.sh`` installs it).
"""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest

from heli_ptc import ROOT

HERE = ROOT / "harness" / "embedded" / "static-analysis"
SCRIPT = HERE / "cppcheck.sh"
SUPPRESSIONS = (HERE / "cppcheck-suppressions.txt", HERE / "misra-suppressions.txt")

pytestmark = pytest.mark.skipif(shutil.which("cppcheck") is None,
                                reason="cppcheck is not installed (install: tools/bootstrap.sh)")


DEFECT = ("int heli_defect(int i);\nint heli_defect(int i) {\n  int a[2];\n  a[2] = i;\n"
          "  if (i) return a[0];\n  return 0;\n}\n")


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """One run of the script over the repository's files plus a file with known defects."""
    bad = tmp_path_factory.mktemp("cppcheck") / "defect.c"
    bad.write_text(DEFECT)
    r = subprocess.run(["bash", str(SCRIPT), str(bad)], capture_output=True, text=True, timeout=600)
    findings = [ln for ln in (r.stdout + r.stderr).splitlines() if re.match(r"^[^:\s]+:-?\d+:\w+:", ln)]
    return r, bad, findings


def test_no_unjustified_finding(run):
    """Every finding outside the defect file is justified (suppressed with a reason) or fixed."""
    _, bad, findings = run
    others = [f for f in findings if not f.startswith(str(bad))]
    assert not others, "cppcheck findings without a justified suppression:\n" + "\n".join(others)


def test_the_check_fails_on_a_defect(run):
    r, bad, findings = run
    mine = [f for f in findings if f.startswith(str(bad))]
    assert r.returncode == 1, r.stdout + r.stderr
    assert any(":arrayIndexOutOfBounds:" in f for f in mine), mine  # the first run (cppcheck's own checks)
    assert any(":misra-c2012-14.4:" in f for f in mine), mine  # the second (MISRA: "if (i)")


def _entries(path: Path) -> list[tuple[int, str, bool]]:
    """(line number, suppression, has a reason) for every entry: a reason is a comment line
    above it in its paragraph (entries of one rule may share it)."""
    out = []
    reason = False
    for i, line in enumerate(path.read_text().splitlines(), 1):
        s = line.strip()
        if not s:
            reason = False
        elif s.startswith("#"):
            reason = True
        else:
            out.append((i, s, reason))
    return out


@pytest.mark.parametrize("path", SUPPRESSIONS, ids=lambda p: p.name)
def test_every_suppression_has_a_reason_and_a_file(path):
    for line, entry, reason in _entries(path):
        assert reason, f"{path.name}:{line}: {entry} has no reason (a comment above it)"
        rule, _, where = entry.partition(":")
        assert re.match(r"^[A-Za-z][\w.-]*$", rule), f"{path.name}:{line}: {entry}"
        assert where, f"{path.name}:{line}: {entry} suppresses {rule} everywhere: name the file(s)"
        # a pattern only over generated code (never edited by hand); hand-written code names its file
        if "*" in where:
            assert where.startswith("generated/"), f"{path.name}:{line}: {entry}: a pattern over hand-written code"
        else:
            assert (ROOT / where).is_file(), f"{path.name}:{line}: {where} does not exist"
