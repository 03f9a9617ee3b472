"""Compile the single-precision generated C (``generated/*_f32.c``) and call it from Python through ctypes.

The shared library is built with the strict single-precision flags
(:data:`FLOAT32_FLAGS`: the equivalence build plus ``-Wdouble-promotion
-Wfloat-conversion``, warnings as errors), so building it is also the check
that the rewrite of :mod:`codegen.float32` leaves no promotion to double.

Examples
--------
>>> lib = Float32Lib()                                     # doctest: +SKIP
>>> (r,) = lib("heli_reference", [t, refp])                # doctest: +SKIP
>>> r.dtype, r.shape                                       # t (n, 1), refp (n, 6) float32
(dtype('float32'), (n, 6))
"""

from __future__ import annotations

import ctypes
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from heli_ptc.codegen.api import FLOAT32
from heli_ptc.codegen.exports import by_name
from heli_ptc.codegen.loader import EQUIVALENCE_FLAGS, FLOAT32_SOURCES, GENERATED, BuildError, build_shared

#: The equivalence build plus the two warnings that report any promotion to double (as errors).
FLOAT32_FLAGS: tuple[str, ...] = (*EQUIVALENCE_FLAGS, "-Wdouble-promotion", "-Wfloat-conversion")

_PTR = ctypes.sizeof(ctypes.c_void_p)
_FLT = ctypes.sizeof(ctypes.c_float)


class Float32Lib:
    """The float32 exports of a compiled ``generated/`` (names as in :data:`codegen.exports.PERIOD_EXPORTS`).

    Parameters
    ----------
    gen_dir : Path
        The generated directory (its ``*_f32.c`` files are compiled).
    flags : sequence of str
        Compiler flags (default :data:`FLOAT32_FLAGS`).

    Raises
    ------
    BuildError
        The C did not compile with ``flags`` (e.g. an implicit promotion to double).
    """

    def __init__(self, gen_dir: Path = GENERATED, flags: Sequence[str] = FLOAT32_FLAGS) -> None:
        self.path = build_shared(gen_dir, flags, pattern=FLOAT32_SOURCES)
        self._lib = ctypes.CDLL(str(self.path))
        self.names = tuple(e.name for e in FLOAT32.exports)

    def __call__(self, name: str, inputs: Sequence[np.ndarray]) -> list[np.ndarray]:
        """Evaluate export ``name``'s float32 variant at n points.

        Parameters
        ----------
        name : str
            The export (double name, e.g. ``"heli_ctrl_step"``; the C symbol has the suffix ``_f32``).
        inputs : sequence of ndarray
            One array per input port, shape (n, port size), any real dtype: rounded to float32.

        Returns
        -------
        list of ndarray
            One float32 array per output port, shape (n, port size).

        Raises
        ------
        KeyError
            ``name`` has no float32 variant.
        ValueError
            Wrong number of inputs or a shape that is not (n, port size).
        RuntimeError
            The generated function returned non-zero.
        """
        if name not in self.names:
            raise KeyError(f"{name}: no float32 variant (codegen.exports.PERIOD_EXPORTS: {', '.join(self.names)})")
        e = by_name(name)
        if len(inputs) != len(e.inputs):
            raise ValueError(f"{name}: expected {len(e.inputs)} inputs, got {len(inputs)}")
        n = np.asarray(inputs[0]).shape[0]
        data = []
        for p, x in zip(e.inputs, inputs, strict=True):
            a = np.ascontiguousarray(np.asarray(x, dtype=np.float64).reshape(n, -1), dtype=np.float32)
            if a.shape != (n, p.size):
                raise ValueError(f"{name}: input '{p.name}' must have shape ({n}, {p.size}), got {a.shape}")
            data.append(a)
        outs = [np.zeros((n, p.size), dtype=np.float32) for p in e.outputs]
        f = getattr(self._lib, FLOAT32.cname(e))
        f.restype = ctypes.c_int
        f.argtypes = (ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int)
        work = getattr(self._lib, f"{FLOAT32.cname(e)}_work")
        sz = [ctypes.c_longlong() for _ in range(4)]
        if work(*[ctypes.byref(s) for s in sz]) != 0:
            raise BuildError(f"{name}_f32_work failed")
        n_arg, n_res, n_iw, n_w = (int(s.value) for s in sz)
        iw = (ctypes.c_longlong * max(n_iw, 1))()
        w = (ctypes.c_float * max(n_w, 1))()
        tab = np.zeros((n, n_arg + n_res), dtype=np.uintp)
        idx = np.arange(n, dtype=np.uintp)
        for j, a in enumerate(data):
            tab[:, j] = a.ctypes.data + idx * np.uintp(a.shape[1] * _FLT)
        for j, o in enumerate(outs):
            tab[:, n_arg + j] = o.ctypes.data + idx * np.uintp(o.shape[1] * _FLT)
        row = tab.shape[1] * _PTR
        t0 = tab.ctypes.data
        for i in range(n):
            t = t0 + i * row
            rc = f(t, t + n_arg * _PTR, iw, w, 0)
            if rc != 0:
                raise RuntimeError(f"{name}_f32 returned {rc} at point {i}")
        return outs
