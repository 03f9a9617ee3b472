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
directory. Either way :data:`ROOT` is the directory that holds ``models/``,
``generated/``, ``harness/`` and ``scenarios/``.

Where things are written. In a writable checkout (:data:`CHECKOUT` and
``ROOT`` writable) builds go to ``build/`` and outputs to ``out/`` of the
repository, as they always have. An installed package never writes into its
own directory: builds go to a per-user cache (:func:`build_dir`), outputs to
``out/`` under the current directory (:func:`out_dir`), and regenerating
``generated/`` is refused (:func:`require_checkout`).
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

__version__ = "0.1.0"
"""The distribution's version (pyproject.toml reads it from here)."""

_HERE = Path(__file__).resolve().parent

CHECKOUT: bool = not (_HERE / "models").is_dir() and (_HERE.parent / "models" / "__init__.py").is_file()
"""True in a repository checkout, False in an installed wheel."""

if CHECKOUT:
    # Repository checkout: the packages are siblings of heli_ptc/; modules written
    # in heli_ptc/ itself (the public API) are found second.
    __path__ = [str(_HERE.parent), str(_HERE)]

ROOT: Path = Path(__path__[0]).resolve()
"""The directory holding models/, codegen/, tools/, generated/, harness/ and scenarios/."""

CACHE_ENV = "HELI_PTC_CACHE_DIR"
"""Environment variable naming the per-user cache of an installed package (see :func:`build_dir`)."""


class NotACheckoutError(RuntimeError):
    """An operation that writes into the package's own directory was asked of an installed package."""


def _writable_checkout() -> bool:
    return CHECKOUT and os.access(ROOT, os.W_OK)


def cache_root() -> Path:
    """The per-user cache directory of an installed package.

    Returns
    -------
    Path
        ``$HELI_PTC_CACHE_DIR`` when set, else ``$XDG_CACHE_HOME/heli-ptc``
        (``~/.cache/heli-ptc`` when ``XDG_CACHE_HOME`` is unset or not an
        absolute path, as the XDG base directory specification says).
    """
    override = os.environ.get(CACHE_ENV)
    if override:
        return Path(override).expanduser().resolve()
    xdg = os.environ.get("XDG_CACHE_HOME", "")
    base = Path(xdg) if os.path.isabs(xdg) else Path.home() / ".cache"
    return base / "heli-ptc"


def install_key() -> str:
    """Name of this installation's directory in the cache.

    Returns
    -------
    str
        ``<version>-<hash>``: 12 hex digits of the SHA-256 of ``generated/``'s
        input hash (``manifest.json``) and of :data:`ROOT` (a CMake build
        directory belongs to one source directory, so two environments with the
        same wheel get two build directories).
    """
    try:
        gen = json.loads((ROOT / "generated" / "manifest.json").read_text(encoding="utf-8")).get("input_hash", "")
    except (OSError, ValueError):
        gen = ""
    digest = hashlib.sha256(f"{gen}\0{ROOT}".encode()).hexdigest()[:12]
    return f"{__version__}-{digest}"


def build_dir(*parts: str) -> Path:
    """Where the C builds go (the harness, the ctypes library).

    Parameters
    ----------
    *parts : str
        Sub-directory below the build directory, e.g. ``"harness-equiv"``.

    Returns
    -------
    Path
        ``ROOT/build/<parts>`` in a writable checkout (as always); otherwise
        ``cache_root()/<install_key()>/<parts>`` (not created here).
    """
    base = ROOT / "build" if _writable_checkout() else cache_root() / install_key()
    return base.joinpath(*parts)


def out_dir() -> Path:
    """Where outputs (trajectories, reports) go by default.

    Returns
    -------
    Path
        ``ROOT/out`` in a writable checkout (as always); otherwise ``out``
        under the current directory.
    """
    return ROOT / "out" if _writable_checkout() else Path.cwd() / "out"


def require_checkout(what: str, why: str) -> None:
    """Refuse an operation that only a checkout of the repository can carry out.

    Parameters
    ----------
    what : str
        The operation, for the message (e.g. ``"generate"``).
    why : str
        Why it needs a checkout, for the message.

    Raises
    ------
    NotACheckoutError
        When heli-ptc runs from an installed package (:data:`CHECKOUT` false).
    """
    if not CHECKOUT:
        raise NotACheckoutError(f"{what}: refused in an installed heli-ptc ({ROOT}): {why}")


#: The public Python API (heli_ptc/api.py), re-exported lazily: ``import heli_ptc`` stays cheap
#: (no NumPy, CasADi or compiler until a name below is first used).
_API_NAMES: tuple[str, ...] = (
    "Scenario", "ScenarioError", "SimulationError", "SimulationResult", "Outputs", "CompiledFunction",
    "LimitResult", "simulate", "law", "plant_rhs", "closed_loop_rhs", "compiled", "limit", "reference",
)

__all__ = ["CACHE_ENV", "CHECKOUT", "ROOT", "NotACheckoutError", "build_dir", "cache_root", "install_key",
           "out_dir", "require_checkout", "__version__", *_API_NAMES]


def __getattr__(name: str) -> object:
    """Names of :mod:`heli_ptc.api`, imported on first use (PEP 562)."""
    if name in _API_NAMES:
        from heli_ptc import api

        return getattr(api, name)
    raise AttributeError(f"module 'heli_ptc' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted({*globals(), *_API_NAMES})
