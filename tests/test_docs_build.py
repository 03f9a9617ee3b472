"""The API reference: ``make docs`` (Sphinx + numpydoc, ``-W --keep-going``) builds without a warning.

Runs the Makefile's own target (its bootstrap prerequisite skipped with
``make -o bootstrap``: the suite already runs inside the environment) into a
temporary directory, then checks that every importable module of the packages
is in the reference (the pages list none by hand; ``docs/conf.py`` finds them).
"""

from __future__ import annotations

import importlib.util
import pkgutil
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from heli_ptc import ROOT

PACKAGES = ("heli_ptc.models", "heli_ptc.codegen", "heli_ptc.tools")


def _expected_modules() -> set[str]:
    names = {"heli_ptc"}
    for pkg in PACKAGES:
        spec = importlib.util.find_spec(pkg)
        names |= {f"{pkg}.{m.name}" for m in pkgutil.iter_modules(spec.submodule_search_locations)
                  if m.name != "__main__"}
    names |= {f"heli_ptc.{m.name}" for m in pkgutil.iter_modules([str(ROOT / "heli_ptc")]) if m.name != "__main__"}
    return names


@pytest.fixture(scope="module")
def built(tmp_path_factory: pytest.TempPathFactory) -> tuple[subprocess.CompletedProcess[str], Path]:
    if shutil.which("make") is None:
        pytest.fail("make is not installed (README: apt-get install -y make)")
    out = tmp_path_factory.mktemp("docs")
    r = subprocess.run(["make", "-o", "bootstrap", "docs", f"BUILD={out}", f"PY={sys.executable}"], cwd=ROOT,
                       capture_output=True, text=True, timeout=600)
    return r, out / "docs"


def test_make_docs_builds_without_warnings(built: tuple[subprocess.CompletedProcess[str], Path]) -> None:
    r, html = built
    assert r.returncode == 0, r.stdout[-4000:] + r.stderr[-4000:]
    assert not re.search(r"WARNING|ERROR", r.stderr), r.stderr[-4000:]
    assert (html / "index.html").is_file()


def test_every_module_is_in_the_reference(built: tuple[subprocess.CompletedProcess[str], Path]) -> None:
    r, html = built
    assert r.returncode == 0, r.stderr[-4000:]
    index = (html / "py-modindex.html").read_text(encoding="utf-8")
    documented = set(re.findall(r'<code class="xref">([\w.]+)</code>', index))
    want = _expected_modules()
    assert {"heli_ptc.models.controller", "heli_ptc.codegen.loader", "heli_ptc.tools.heli"} <= want
    assert sorted(want - documented) == []
