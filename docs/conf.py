"""Sphinx configuration of the API reference (``make docs``; checked by tests/test_docs_build.py).

The reference is built from the docstrings (numpydoc) of the modules that
import: :mod:`heli_ptc` and every module of :mod:`heli_ptc.models`,
:mod:`heli_ptc.codegen`, :mod:`heli_ptc.tools` and of ``heli_ptc/`` itself
(such as the Python API), found at build time by the ``heli-automodules``
directive below, so a new module is documented without editing these pages.
"""

from __future__ import annotations

import importlib
import importlib.util
import inspect
import pkgutil
import sys
from pathlib import Path

from docutils import nodes
from docutils.statemachine import StringList
from sphinx.application import Sphinx
from sphinx.util.docutils import SphinxDirective
from sphinx.util.nodes import nested_parse_with_titles

# Document the checkout these pages belong to (not whatever heli_ptc is installed).
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import heli_ptc  # noqa: E402

project = "heli-ptc"
author = "heli-ptc maintainers"
release = version = heli_ptc.__version__
copyright = "heli-ptc maintainers"  # noqa: A001 -- Sphinx's name

extensions = ["sphinx.ext.autodoc", "numpydoc"]
exclude_patterns = ["*.md"]          # the Markdown notes in docs/ are read on their own, not part of the reference
html_theme = "alabaster"             # ships with Sphinx: no theme dependency
templates_path: list[str] = []

autodoc_member_order = "bysource"
autodoc_default_options = {"members": True, "show-inheritance": True}
autodoc_typehints = "none"           # the numpydoc sections carry the types (with shapes)
numpydoc_show_class_members = False  # autodoc lists the members; numpydoc's autosummary tables would need stubs
numpydoc_class_members_toctree = False


def module_names(package: str) -> list[str]:
    """The importable modules of a package, sorted (``__main__`` excluded).

    Parameters
    ----------
    package : str
        ``heli_ptc`` (its own directory only: in a checkout its ``__path__``
        also holds the repository root) or a sub-package.

    Returns
    -------
    list of str
        Dotted module names.
    """
    pkg = importlib.import_module(package)
    paths = [str(Path(pkg.__file__).parent)] if package == "heli_ptc" else list(pkg.__path__)
    names = [f"{package}.{m.name}" for m in pkgutil.iter_modules(paths) if m.name != "__main__"]
    return sorted(n for n in names if importlib.util.find_spec(n) is not None)


class AutoModules(SphinxDirective):
    """``.. heli-automodules:: PACKAGE``: one section with ``automodule`` per module of PACKAGE."""

    required_arguments = 1

    def run(self) -> list[nodes.Node]:
        """Expand into the sections.

        Returns
        -------
        list of docutils.nodes.Node
            The parsed sections.
        """
        lines: list[str] = []
        for name in module_names(self.arguments[0]):
            lines += [f"``{name}``", "-" * (len(name) + 4), "", f".. automodule:: {name}", ""]
        node = nodes.section()
        nested_parse_with_titles(self.state, StringList(lines, source=self.get_source_info()[0]), node)
        return node.children


def skip_foreign(app: Sphinx, what: str, name: str, obj: object, skip: bool, options: object) -> bool | None:
    """Skip functions and classes of other libraries bound to a name of ours (``sin = staticmethod(sp.sin)``).

    Their docstrings are the other library's, not part of this reference.

    Parameters
    ----------
    app : sphinx.application.Sphinx
        The application.
    what : str
        Kind of the parent object.
    name : str
        Member name.
    obj : object
        The member.
    skip : bool
        Autodoc's own decision.
    options : object
        The directive's options.

    Returns
    -------
    bool or None
        True to skip; None leaves the decision to autodoc.
    """
    if (inspect.isroutine(obj) or inspect.isclass(obj)) and not str(getattr(obj, "__module__", "")).startswith(
            "heli_ptc"):
        return True
    return None


def setup(app: Sphinx) -> dict[str, bool]:
    """Register the directive.

    Parameters
    ----------
    app : sphinx.application.Sphinx
        The application.

    Returns
    -------
    dict
        Extension metadata.
    """
    app.add_directive("heli-automodules", AutoModules)
    app.connect("autodoc-skip-member", skip_foreign)
    return {"parallel_read_safe": True}
