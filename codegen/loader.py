"""Compile the generated C and call it from Python through ctypes.

Used by the tests (generated C vs the CasADi evaluator and SymPy) and by the
tools that compare the C simulator with the symbolic reference. The shared
library is built from ``generated/`` alone with the strict equivalence flags
and cached under ``build/pyext/`` by a hash of the sources and flags.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import tempfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from codegen.exports import EXPORTS, Export

ROOT = Path(__file__).resolve().parent.parent
GENERATED = ROOT / "generated"
CACHE = ROOT / "build" / "pyext"

#: The strict equivalence build of the issue: C99, all warnings as errors,
#: no contraction of multiply-adds (keeps bit equality with the evaluator).
#: CasADi's templates leave work arguments unused, hence -Wno-unused-parameter.
EQUIVALENCE_FLAGS: tuple[str, ...] = (
    "-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", "-Wno-unused-parameter",
    "-O2", "-ffp-contract=off", "-fPIC", "-shared",
)


class BuildError(RuntimeError):
    """The generated C did not compile; the message has the compiler output."""


def build_shared(gen_dir: Path = GENERATED, flags: Sequence[str] = EQUIVALENCE_FLAGS,
                 cc: str | None = None) -> Path:
    """Compile every ``.c`` of ``gen_dir`` into one shared library (cached).

    Parameters
    ----------
    gen_dir : Path
        Directory with the generated sources.
    flags : sequence of str
        Compiler flags.
    cc : str, optional
        Compiler (default ``$CC`` or ``cc``).

    Returns
    -------
    Path
        The shared library.

    Raises
    ------
    BuildError
        If compilation fails.
    """
    cc = cc or os.environ.get("CC", "cc")
    sources = sorted(gen_dir.glob("*.c"))
    if not sources:
        raise BuildError(f"no generated C in {gen_dir}; run: make generate")
    h = hashlib.sha256()
    for p in sorted(gen_dir.glob("*.[ch]")):
        h.update(p.name.encode() + b"\0" + p.read_bytes())
    h.update(" ".join([cc, *flags]).encode())
    out = CACHE / f"libheli_{h.hexdigest()[:16]}.so"
    if out.exists():
        return out
    CACHE.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=CACHE) as td:
        tmp = Path(td) / out.name
        cmd = [cc, *flags, "-I", str(gen_dir), *map(str, sources), "-o", str(tmp), "-lm"]
        r = subprocess.run(cmd, capture_output=True, text=True)
        if r.returncode != 0:
            raise BuildError(f"compiling generated C failed:\n{' '.join(cmd)}\n{r.stderr}")
        shutil.move(str(tmp), out)
    return out


class CFunction:
    """One generated function, callable with NumPy arrays.

    Parameters
    ----------
    lib : ctypes.CDLL
        The loaded library.
    export : Export
        Its layout.
    """

    def __init__(self, lib: ctypes.CDLL, export: Export) -> None:
        self.export = export
        self._f = getattr(lib, export.name)
        self._f.restype = ctypes.c_int
        work = getattr(lib, f"{export.name}_work")
        sz = [ctypes.c_longlong() for _ in range(4)]
        if work(*[ctypes.byref(s) for s in sz]) != 0:
            raise BuildError(f"{export.name}_work failed")
        n_arg, n_res, n_iw, n_w = (max(int(s.value), 1) for s in sz)
        self._in = [np.zeros(p.size) for p in export.inputs]
        self._out = [np.zeros(p.size) for p in export.outputs]
        self._arg = (ctypes.POINTER(ctypes.c_double) * n_arg)()
        self._res = (ctypes.POINTER(ctypes.c_double) * n_res)()
        for i, a in enumerate(self._in):
            self._arg[i] = a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
        for i, a in enumerate(self._out):
            self._res[i] = a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
        self._iw = (ctypes.c_longlong * n_iw)()
        self._w = (ctypes.c_double * n_w)()

    def __call__(self, *args: float | Sequence[float] | np.ndarray) -> tuple[np.ndarray, ...]:
        """Evaluate at one point.

        Parameters
        ----------
        *args : float or array_like
            The inputs in the export's order, each of its port's size.

        Returns
        -------
        tuple of ndarray
            The outputs in the export's order (fresh copies), each of shape
            (port size,).
        """
        if len(args) != len(self._in):
            raise TypeError(f"{self.export.name}: expected {len(self._in)} inputs, got {len(args)}")
        for buf, a, p in zip(self._in, args, self.export.inputs, strict=True):
            v = np.asarray(a, dtype=float).ravel()
            if v.size != p.size:
                raise ValueError(f"{self.export.name}: input {p.name} needs {p.size} values, got {v.size}")
            buf[:] = v
        rc = self._f(self._arg, self._res, self._iw, self._w, 0)
        if rc != 0:
            raise RuntimeError(f"{self.export.name} returned {rc}")
        return tuple(o.copy() for o in self._out)


class GeneratedLib:
    """All generated functions of a compiled ``generated/``.

    Parameters
    ----------
    gen_dir : Path
        Directory with the generated sources.
    flags : sequence of str
        Compiler flags (default: the strict equivalence build).

    Examples
    --------
    >>> lib = GeneratedLib()                                   # doctest: +SKIP
    >>> (r,) = lib.heli_reference(1.0, refp)                   # doctest: +SKIP
    """

    def __init__(self, gen_dir: Path = GENERATED, flags: Sequence[str] = EQUIVALENCE_FLAGS) -> None:
        self.path = build_shared(gen_dir, flags)
        self._lib = ctypes.CDLL(str(self.path))
        self.functions = {e.name: CFunction(self._lib, e) for e in EXPORTS}

    def __getattr__(self, name: str) -> CFunction:
        try:
            return self.__dict__["functions"][name]
        except KeyError:
            raise AttributeError(name) from None
