"""Compile the generated C and call it from Python through ctypes.

Used by the tests (generated C vs the CasADi evaluator and SymPy). The shared
library is built from ``generated/`` alone with the strict equivalence flags
and cached under ``build/pyext/`` by a hash of the sources and flags (in an
installed package: under its per-user cache, :func:`heli_ptc.build_dir`).

A :class:`CFunction` checks every argument (real numbers, the port's shape,
finite unless ``allow_nonfinite=True``), evaluates at one point or at n points
in one call, and is safe to share between threads (every call has buffers of its own).

Examples
--------
>>> lib = GeneratedLib()                               # doctest: +SKIP
>>> (r,) = lib.heli_reference(1.0, refp)              # doctest: +SKIP
>>> r.shape                                           # doctest: +SKIP
(6,)
>>> (r,) = lib.heli_reference(np.linspace(0, 10, 1001), refp)  # doctest: +SKIP
>>> r.shape                                           # doctest: +SKIP
(1001, 6)
"""

from __future__ import annotations

import ctypes
import hashlib
import json
import os
import re
import shutil
import subprocess
import tempfile
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
from heli_ptc.codegen.api import FLOAT32
from heli_ptc.codegen.exports import EXPORTS, Export
from numpy.typing import ArrayLike

from heli_ptc import ROOT, build_dir

GENERATED = ROOT / "generated"
CACHE = build_dir("pyext")
#: The float32 variant's sources in generated/ (codegen/loader_f32.py builds them, not this module).
FLOAT32_SOURCES = f"*{FLOAT32.suffix}.c"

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
                 cc: str | None = None, pattern: str = "*.c", exclude: str | None = None) -> Path:
    """Compile every ``.c`` of ``gen_dir`` into one shared library (cached).

    Parameters
    ----------
    gen_dir : Path
        Directory with the generated sources.
    flags : sequence of str
        Compiler flags; a source's own options (:func:`compile_options`) follow them.
    cc : str, optional
        Compiler (default ``$CC`` or ``cc``).
    pattern : str, optional
        The sources: ``gen_dir``'s files matching it (default every ``.c``).
    exclude : str, optional
        Minus those matching this (default none).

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
    sources = sorted(p for p in gen_dir.glob(pattern) if exclude is None or not p.match(exclude))
    if not sources:
        raise BuildError(f"no generated C in {gen_dir}; run: make generate")
    h = hashlib.sha256()
    for p in sorted(gen_dir.glob("*.[ch]")):
        h.update(p.name.encode() + b"\0" + p.read_bytes())
    h.update(" ".join([cc, *flags, *(p.name for p in sources)]).encode())
    extra = compile_options(gen_dir)
    h.update(json.dumps(extra, sort_keys=True).encode())
    out = CACHE / f"libheli_{h.hexdigest()[:16]}.so"
    if out.exists():
        return out
    CACHE.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=CACHE) as td:
        tmp = Path(td) / out.name
        # one compiler process per source, as many at a time as there are CPUs (the same flags; -shared only
        # at the link), then one link: the result is the library one compiler call would have made
        cflags = [f for f in flags if f != "-shared"]
        commands = [[cc, *cflags, *extra.get(p.name, ())] for p in sources]
        objects = _object_paths(gen_dir, sources, commands)
        compiles = [[*c, "-I", str(gen_dir), "-c", str(p), "-o", str(Path(td) / o.name)]
                    for c, p, o in zip(commands, sources, objects, strict=True) if not o.exists()]
        with ThreadPoolExecutor(max_workers=os.cpu_count() or 2) as pool:
            for cmd, r in zip(compiles, pool.map(_compile, compiles), strict=True):
                if r.returncode != 0:
                    raise BuildError(f"compiling generated C failed:\n{' '.join(cmd)}\n{r.stderr}")
        objects[0].parent.mkdir(parents=True, exist_ok=True)
        for c in compiles:
            os.replace(c[-1], objects[0].parent / Path(c[-1]).name)
        cmd = [cc, *flags, *map(str, objects), "-o", str(tmp), "-lm"]
        r = _compile(cmd)
        if r.returncode != 0:
            raise BuildError(f"linking generated C failed:\n{' '.join(cmd)}\n{r.stderr}")
        shutil.move(str(tmp), out)
    return out


def compile_options(gen_dir: Path) -> dict[str, tuple[str, ...]]:
    """The per-file compiler options of ``gen_dir`` (its manifest.json's ``compile_options``).

    Appended to a build's own flags, as harness/CMakeLists.txt does (codegen/exports.py
    ``COMPILE_OPTIONS``: the one list).

    Parameters
    ----------
    gen_dir : Path
        A generated directory; without a manifest.json (a test's hand-made directory) there are none.

    Returns
    -------
    dict of str to tuple of str
        Options by file name (``heli_sampled.c`` ...).
    """
    path = gen_dir / "manifest.json"
    if not path.is_file():
        return {}
    opts = json.loads(path.read_text()).get("compile_options", {})
    return {name: tuple(v) for name, v in opts.items()}


def _object_paths(gen_dir: Path, sources: Sequence[Path], commands: Sequence[Sequence[str]]) -> list[Path]:
    """Where each source's object is cached.

    Each object is named by a hash of its compile command, the source's own bytes and the bytes of every header of
    ``gen_dir`` it includes, directly or through other headers: a model edit recompiles only the sources whose text
    or headers changed.

    Parameters
    ----------
    gen_dir : Path
        The generated sources' directory (the only one searched for headers).
    sources : sequence of Path
        The ``.c`` files, n of them.
    commands : sequence of sequences of str
        Compiler and flags, one per source.

    Returns
    -------
    list of Path
        n object paths under ``CACHE/obj`` (they may not exist yet).
    """
    include = re.compile(rb'^\s*#\s*include\s*"([^"]+)"', re.M)

    def headers(text: bytes, seen: set[str]) -> set[str]:
        for name in (m.decode() for m in include.findall(text)):
            if name not in seen and (gen_dir / name).is_file():
                seen.add(name)
                headers((gen_dir / name).read_bytes(), seen)
        return seen

    out = []
    for p, command in zip(sources, commands, strict=True):
        text = p.read_bytes()
        h = hashlib.sha256("\0".join(command).encode() + b"\0" + p.name.encode() + b"\0" + text)
        for name in sorted(headers(text, set())):
            h.update(b"\0" + name.encode() + b"\0" + (gen_dir / name).read_bytes())
        out.append(CACHE / "obj" / f"{p.stem}_{h.hexdigest()[:16]}.o")
    return out


def _compile(cmd: list[str]) -> subprocess.CompletedProcess[str]:
    """Run one compiler command, output captured."""
    return subprocess.run(cmd, capture_output=True, text=True)


#: dtype kinds accepted as real numbers: floating point, signed and unsigned integers.
_REAL_KINDS = frozenset("fiu")
_PTR = ctypes.sizeof(ctypes.c_void_p)
_DBL = ctypes.sizeof(ctypes.c_double)


def _what(x: object, v: np.ndarray) -> str:
    """Short description of a rejected argument, for error messages."""
    if isinstance(x, np.ndarray):
        return f"an array of dtype {v.dtype}"
    if v.ndim == 0:
        r = repr(x)
        return f"{type(x).__name__} {r if len(r) <= 40 else r[:37] + '...'}"
    return f"a {type(x).__name__} converting to dtype {v.dtype}"


class CFunction:
    """One generated function, callable with NumPy arrays, at one point or many.

    Calls are thread-safe: every call evaluates in buffers of its own (inputs,
    outputs, the argument and result pointer tables and any work arrays), so
    one object may be shared by several threads; ctypes releases the GIL while
    the C runs.

    Arguments are checked before any C runs:

    * **type**: real numbers only, i.e. Python ``float``/``int`` or NumPy
      floating/integer arrays and scalars (converted to double). Rejected with
      ``TypeError``: ``None``, strings and bytes, ``complex``, object arrays
      (e.g. mixed lists, ``Decimal``, mpmath numbers), and ``bool``: a flag in a
      port of doubles is far more often a mask or a swapped argument than a
      meant 0/1, so pass ``0``/``1`` (e.g. ``sensing``) explicitly.
    * **shape**: a scalar port (size 1: ``t``, ``dt``, ``period``,
      ``sensing``) takes a scalar, shape ``()`` or ``(1,)``; a vector port of
      size ``k`` takes shape ``(k,)``. Nothing is flattened or transposed: a
      ``(2, 2)`` array for a 4-vector, or a column ``(4, 1)``, is a
      ``ValueError``.
    * **finiteness**: every input value must be finite (after conversion to
      double), since every port (time, step, states, reference, estimates,
      parameters, filter coefficients, enums) enters the law or the plant
      arithmetically and a NaN or inf there is a caller's bug, not a state
      of the rig. ``allow_nonfinite=True`` lifts this check for the tests
      that probe how NaN/inf propagate through the generated C. Values are
      not checked against their domain (``rho_hat > 0``, ``sensing`` in
      {0, 1}, ``ts < tp``, ...): that is the C wrapper's job
      (``heli_law_init``/``heli_law_step``), and the tests probe the law
      outside it on purpose.

    Violations raise ``TypeError`` (wrong kind of value) or ``ValueError``
    (wrong shape, non-finite), both naming the function and the argument,
    e.g. ``heli_ctrl_step: argument 'z' must have shape (4,) for one point or
    (n, 4) for n points, got (2, 2)``. Outputs are not checked: a non-finite
    output of finite inputs (overflow inside the model) is returned as is.

    **Many points** (vectorised): give a vector port shape ``(n, k)`` or a
    scalar port shape ``(n,)`` or ``(n, 1)``, and every output comes back
    with shape ``(n, size)``. Arguments given as one point are used at every
    point (e.g. fixed ``pc`` and ``pp`` with ``n`` states); every batched
    argument must have the same ``n`` (``n = 0`` is allowed). Point ``i`` of
    the result is bit for bit the single-point call with row ``i`` of each
    batched argument: the same C function runs on the same doubles. Arrays
    of any memory layout (e.g. Fortran order, ``a.T`` of a ``(k, n)`` array,
    strided views) are accepted and copied to C order when needed. A row
    ``(1, k)`` is one point *as a batch*: its outputs have shape ``(1, size)``.

    Parameters
    ----------
    lib : ctypes.CDLL
        The loaded library.
    export : Export
        Its layout.

    Attributes
    ----------
    export : Export
        The layout: ``export.inputs``, ``export.outputs`` (name, size).
    name : str
        The C symbol.
    """

    def __init__(self, lib: ctypes.CDLL, export: Export) -> None:
        self.export = export
        self.name = export.name
        f = getattr(lib, export.name)
        f.restype = ctypes.c_int
        # arg, res, iw, w as plain addresses: a call passes Python ints, no ctypes objects
        f.argtypes = (ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int)
        self._f = f
        work = getattr(lib, f"{export.name}_work")
        sz = [ctypes.c_longlong() for _ in range(4)]
        if work(*[ctypes.byref(s) for s in sz]) != 0:
            raise BuildError(f"{export.name}_work failed")
        n_arg, n_res, n_iw, n_w = (int(s.value) for s in sz)
        n_in, n_out = len(export.inputs), len(export.outputs)
        if n_arg < n_in or n_res < n_out or min(n_iw, n_w) < 0:
            raise BuildError(f"{export.name}_work: sizes {n_arg, n_res, n_iw, n_w} do not fit "
                             f"{n_in} inputs and {n_out} outputs")
        # entries n_in.. of arg and n_out.. of res are the callee's scratch (CasADi
        # writes them before use); they stay NULL here
        self._n_arg, self._n_res = n_arg, n_res
        self._iw_type = ctypes.c_longlong * n_iw if n_iw else None
        self._w_type = ctypes.c_double * n_w if n_w else None
        self._ports = export.inputs
        # one point: a buffer of doubles [inputs | outputs], spans (offset, size) in doubles.
        # Everything set here is read-only after __init__: calls share no mutable state.
        spans, off = [], 0
        for p in (*export.inputs, *export.outputs):
            spans.append((off, p.size))
            off += p.size
        self._in_span = tuple(spans[:n_in])
        self._out_span = tuple(spans[n_in:])
        self._buf_type = ctypes.c_double * off
        self._tab_type = ctypes.c_void_p * (n_arg + n_res)
        self._in_slice = tuple(slice(o, o + k) for o, k in self._in_span)
        self._in_shape = tuple((k,) for _, k in self._in_span)
        self._in_bytes = tuple(o * _DBL for o, _ in self._in_span)
        self._out_bytes = tuple(o * _DBL for o, _ in self._out_span)

    def __repr__(self) -> str:
        def sig(ports: tuple) -> str:
            return ", ".join(p.name if p.size == 1 else f"{p.name}[{p.size}]" for p in ports)

        return f"<CFunction {self.name}({sig(self.export.inputs)}) -> ({sig(self.export.outputs)})>"

    # ------------------------------------------------------------------ checks

    def _real(self, i: int, x: object) -> np.ndarray:
        """``x`` as an array of a real dtype (not yet double), or TypeError."""
        p = self._ports[i]
        try:
            v = np.asarray(x)
        except (ValueError, TypeError) as e:  # ragged lists, objects refusing conversion
            raise ValueError(f"{self.name}: argument '{p.name}' is not an array of numbers: {e}") from None
        if v.dtype.kind not in _REAL_KINDS:
            raise TypeError(f"{self.name}: argument '{p.name}' must be real numbers (float or int), "
                            f"got {_what(x, v)}")
        return v

    def _points(self, i: int, v: np.ndarray) -> int | None:
        """Number of points of argument ``i`` (None: one point), or ValueError on a bad shape."""
        s = v.shape
        k = self._ports[i].size
        if k == 1:
            if s == () or s == (1,):
                return None
            if len(s) == 1 or (len(s) == 2 and s[1] == 1):
                return s[0]
            want = "must be a scalar (shape () or (1,)) for one point or have shape (n,) for n points"
        else:
            if s == (k,):
                return None
            if len(s) == 2 and s[1] == k:
                return s[0]
            want = f"must have shape ({k},) for one point or (n, {k}) for n points"
        raise ValueError(f"{self.name}: argument '{self._ports[i].name}' {want}, got {s}")

    def _nonfinite(self, args: Sequence[ArrayLike]) -> ValueError:
        """The error for the first non-finite input value (as a double)."""
        for p, x in zip(self._ports, args, strict=True):
            with np.errstate(all="ignore"):  # a longdouble beyond the double range becomes inf here
                v = np.asarray(x, dtype=np.float64)
            bad = ~np.isfinite(v)
            if bad.any():
                idx = tuple(int(j) for j in np.argwhere(bad)[0])
                where = f" at index {idx[0] if len(idx) == 1 else idx}" if idx else ""
                return ValueError(f"{self.name}: argument '{p.name}' must be finite, got {float(v[idx])!r}{where} "
                                  "(allow_nonfinite=True evaluates anyway)")
        raise AssertionError("no non-finite value found")  # pragma: no cover

    # ------------------------------------------------------------------- calls

    def _work(self) -> tuple[ctypes.Array | None, ctypes.Array | None]:
        """Fresh iw and w work arrays of this call (None, passed as NULL, where the size is 0)."""
        return (self._iw_type() if self._iw_type else None, self._w_type() if self._w_type else None)

    def __call__(self, *args: ArrayLike, allow_nonfinite: bool = False) -> tuple[np.ndarray, ...]:
        """Evaluate at one point, or at n points.

        Parameters
        ----------
        *args : float or array_like
            The inputs in the export's order (``export.inputs``). One point:
            scalar ports a real scalar (or shape ``(1,)``), vector ports of
            size ``k`` shape ``(k,)``. n points: any of them with a leading
            axis of n, i.e. ``(n,)`` or ``(n, 1)`` for scalar ports and
            ``(n, k)`` for vector ports; the others are held at every point.
        allow_nonfinite : bool, optional
            Accept NaN and inf in the inputs (default False: ValueError).

        Returns
        -------
        tuple of ndarray
            The outputs in the export's order, each of shape ``(size,)`` for
            one point or ``(n, size)`` for n points, float64. They belong to
            this call alone (one point: views into the call's own buffer).

        Raises
        ------
        TypeError
            Wrong number of arguments, or an argument that is not real
            numbers (None, str, bytes, bool, complex, object).
        ValueError
            A shape that fits neither one point nor n points, batched
            arguments with different n, or a non-finite input.
        RuntimeError
            The generated function returned non-zero.
        """
        ports = self._ports
        if len(args) != len(ports):
            raise TypeError(f"{self.name}: expected {len(ports)} arguments "
                            f"({', '.join(p.name for p in ports)}), got {len(args)}")
        # one point, checked and copied into this call's buffer [inputs | outputs] in one pass;
        # anything else (n points, or an argument to reject) goes to _many, which checks from scratch
        buf = self._buf_type()
        a = np.frombuffer(buf)
        for x, (o, k), sl, shape in zip(args, self._in_span, self._in_slice, self._in_shape, strict=True):
            if type(x) is float and k == 1:
                a[o] = x
                continue
            try:
                v = x if type(x) is np.ndarray else np.asarray(x)
            except (ValueError, TypeError):
                return self._many(args, allow_nonfinite)  # which names the argument that does not convert
            s = v.shape
            if v.dtype.kind in _REAL_KINDS and (s == shape or (k == 1 and s == ())):
                a[sl] = v
            else:
                return self._many(args, allow_nonfinite)
        # the outputs part of the buffer is still zero (ctypes zero-fills)
        if not allow_nonfinite and not np.isfinite(a).all():
            raise self._nonfinite(args)
        base = ctypes.addressof(buf)
        tab = self._tab_type()
        n_arg = self._n_arg
        tab[:len(ports)] = [base + o for o in self._in_bytes]
        tab[n_arg:n_arg + len(self._out_bytes)] = [base + o for o in self._out_bytes]
        t = ctypes.addressof(tab)
        iw, w = self._work()
        rc = self._f(t, t + n_arg * _PTR, iw, w, 0)
        if rc != 0:
            raise RuntimeError(f"{self.name} returned {rc}")
        return tuple(a[o:o + k] for o, k in self._out_span)

    def _many(self, args: Sequence[ArrayLike], allow_nonfinite: bool) -> tuple[np.ndarray, ...]:
        """Evaluate at n points: one pointer table row per point, built with NumPy, one C call each."""
        ports = self._ports
        vals = [self._real(i, x) for i, x in enumerate(args)]
        npts = [self._points(i, v) for i, v in enumerate(vals)]
        batched = [(p.name, m) for p, m in zip(ports, npts, strict=True) if m is not None]
        first, n = batched[0]  # not empty: __call__ comes here only for a shape other than one point
        for name, m in batched[1:]:
            if m != n:
                raise ValueError(f"{self.name}: argument '{name}' has {m} points but argument '{first}' has {n}")
        data = [np.ascontiguousarray(v, dtype=np.float64) for v in vals]
        if not allow_nonfinite and not all(np.isfinite(d).all() for d in data):
            raise self._nonfinite(vals)
        n_arg = self._n_arg
        outs = [np.empty((n, p.size)) for p in self.export.outputs]
        tab = np.zeros((n, n_arg + self._n_res), dtype=np.uintp)
        idx = np.arange(n, dtype=np.uintp)
        for j, (d, m, p) in enumerate(zip(data, npts, ports, strict=True)):
            addr = d.ctypes.data
            tab[:, j] = addr if m is None else addr + idx * np.uintp(p.size * _DBL)
        for j, o in enumerate(outs):
            tab[:, n_arg + j] = o.ctypes.data + idx * np.uintp(o.shape[1] * _DBL)
        iw_a, w_a = self._work()  # one set for the whole call: the points run one after the other
        f = self._f
        row = tab.shape[1] * _PTR
        res = n_arg * _PTR
        t0 = tab.ctypes.data
        for t in range(t0, t0 + n * row, row):
            rc = f(t, t + res, iw_a, w_a, 0)
            if rc != 0:
                raise RuntimeError(f"{self.name} returned {rc} at point {(t - t0) // row}")
        return tuple(outs)


class GeneratedLib:
    """All generated functions of a compiled ``generated/``.

    Parameters
    ----------
    gen_dir : Path
        Directory with the generated sources.
    flags : sequence of str
        Compiler flags (default: the strict equivalence build).

    Attributes
    ----------
    path : Path
        The shared library.
    functions : dict of str to CFunction
        Every export by name; also reachable as attributes. Each
        :class:`CFunction` may be called from several threads at once.

    Examples
    --------
    >>> lib = GeneratedLib()                                   # doctest: +SKIP
    >>> (r,) = lib.heli_reference(1.0, refp)                   # doctest: +SKIP
    >>> u, hu, v_cmd, v, est_dot, diag = lib.heli_ctrl_step(t, z, r, est, pc, pp)  # doctest: +SKIP
    >>> # n points: t (n,), z (n, 4), r (n, 6), est (n, 7); pc, pp held -> u (n, 2), ...
    """

    def __init__(self, gen_dir: Path = GENERATED, flags: Sequence[str] = EQUIVALENCE_FLAGS) -> None:
        self.path = build_shared(gen_dir, flags, exclude=FLOAT32_SOURCES)
        self._lib = ctypes.CDLL(str(self.path))
        self.functions = {e.name: CFunction(self._lib, e) for e in EXPORTS}

    def __getattr__(self, name: str) -> CFunction:
        try:
            return self.__dict__["functions"][name]
        except KeyError:
            raise AttributeError(name) from None
