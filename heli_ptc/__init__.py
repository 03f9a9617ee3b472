"""heli-ptc: the symbolic-to-C toolchain for the chapter's adaptive prescribed-time helicopter controller.

The import packages are :mod:`heli_ptc.models` (the mathematics),
:mod:`heli_ptc.codegen` (models -> generated C) and :mod:`heli_ptc.tools`
(build, simulate, report, rig). Nothing generic lands at the top of
``sys.path``.

Layout. In the repository the packages keep their top-level directories
(``models/``, ``codegen/``, ``tools/`` next to ``generated/``, ``harness/``,
``scenarios/``); this file then points the package's ``__path__`` at the
repository root (and at ``heli_ptc/`` for the modules that live there). In an
installed wheel the same directories sit inside the ``heli_ptc`` package
directory. Either way :data:`ROOT` is the directory that
holds ``models/``, ``generated/``, ``harness/`` and ``scenarios/``.
"""

from __future__ import annotations

from pathlib import Path

_HERE = Path(__file__).resolve().parent

if not (_HERE / "models").is_dir() and (_HERE.parent / "models" / "__init__.py").is_file():
    # Repository checkout: the packages are siblings of heli_ptc/; modules written
    # in heli_ptc/ itself (the public API) are found second.
    __path__ = [str(_HERE.parent), str(_HERE)]

ROOT: Path = Path(__path__[0]).resolve()
"""The directory holding models/, codegen/, tools/, generated/, harness/ and scenarios/."""

#: The public Python API (heli_ptc/api.py), re-exported lazily: ``import heli_ptc`` stays cheap
#: (no NumPy, CasADi or compiler until a name below is first used).
_API_NAMES: tuple[str, ...] = (
    "Scenario", "ScenarioError", "SimulationError", "SimulationResult", "Outputs", "CompiledFunction",
    "LimitResult", "simulate", "law", "plant_rhs", "closed_loop_rhs", "compiled", "limit", "reference",
)

__all__ = ["ROOT", *_API_NAMES]


def __getattr__(name: str) -> object:
    """Names of :mod:`heli_ptc.api`, imported on first use (PEP 562)."""
    if name in _API_NAMES:
        from heli_ptc import api

        return getattr(api, name)
    raise AttributeError(f"module 'heli_ptc' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted({*globals(), *_API_NAMES})
