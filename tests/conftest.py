"""Shared fixtures: the repository root, the compiled generated C, the CasADi functions."""

from __future__ import annotations

from pathlib import Path

import pytest
import xdist_gate

ROOT = Path(__file__).resolve().parent.parent


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item: pytest.Item, nextitem: pytest.Item | None):
    """Under pytest-xdist, hold the suite's gate for the whole test (fixtures included): see tests/xdist_gate.py."""
    xdist_gate.acquire(exclusive=item.get_closest_marker("realtime") is not None)
    try:
        yield
    finally:
        xdist_gate.release()


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """The files that hold a ``slow`` test first (a stable sort: every other order kept).

    ``make test`` distributes whole files (``--dist loadfile --no-loadscope-reorder``): a long file handed out last
    would run alone at the end while the other worker idles, so the long ones start first."""
    slow = {item.path for item in items if item.get_closest_marker("slow") is not None}
    items.sort(key=lambda item: item.path not in slow)


@pytest.fixture(scope="session")
def root() -> Path:
    return ROOT


@pytest.fixture(scope="session")
def clib():
    """The generated C compiled with the strict equivalence flags, loaded via ctypes."""
    from heli_ptc.codegen.loader import GeneratedLib

    return GeneratedLib()


@pytest.fixture(scope="session")
def cfuncs():
    """The CasADi Functions of every export, built from models/ with the codegen options."""
    from heli_ptc.codegen.exports import EXPORTS, build
    from heli_ptc.codegen.generate import load_options

    opts = load_options()
    return {e.name: build(e, opts["casadi_options"]) for e in EXPORTS}


@pytest.fixture(scope="session")
def paper():
    """The paper scenario as numeric vectors."""
    from heli_ptc.models import scenario

    return scenario.load_vectors(ROOT / "scenarios" / "paper.json")
