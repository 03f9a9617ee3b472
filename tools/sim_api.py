"""In-process closed-loop simulation: the C simulator core as a shared library, through ctypes.

``simulate(vectors)`` runs the continuous-mode simulator of ``heli_sim``
(harness/src/simulate.c, ``heli_simulate``) inside this process and returns
NumPy arrays: no subprocess, no CSV. ``limit(scenario_json)`` is ``heli_sim --limit``
in this process (harness/src/limit_api.c). Both integrators of heli_sim are
available: ``"rk4"`` (fixed step ``sim.dt``, bit-identical to heli_sim's RK4
rows) and ``"rodas5p"`` (variable step, ``rtol``/``atol``; the rows on the
same output grid ``k * dt`` for ``k % decimate == 0`` and the last).

The library is ``libheli_simulate.so`` of the harness's equivalence build
(``tools.harness.build("equiv")``, built on first use). Its ABI (struct sizes
and vector lengths) is checked against :mod:`heli_ptc.models.signals` when it is loaded.

>>> from heli_ptc.models import scenario                                  # doctest: +SKIP
>>> v = scenario.load_vectors("scenarios/paper.json")             # doctest: +SKIP
>>> r = simulate(v, integrator="rodas5p", rtol=5e-8, atol=5e-10)  # doctest: +SKIP
>>> r.t.shape, r.x.shape, r.stats["steps"]                        # doctest: +SKIP
"""

from __future__ import annotations

import ctypes
import threading
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from heli_ptc.models import signals
from heli_ptc.models.scenario import Vectors

#: Integrator names, in the order of the C enum (heli_simulate.h HELI_INTEGRATOR_*) and of sim.integrator.
INTEGRATORS: tuple[str, ...] = ("rk4", "rodas5p")


class SimulationError(RuntimeError):
    """The C simulator failed at run time (non-finite state, step size underflow, too many steps)."""


class _Options(ctypes.Structure):
    _fields_ = [("integrator", ctypes.c_int), ("t_end", ctypes.c_double), ("dt", ctypes.c_double),
                ("decimate", ctypes.c_long), ("rtol", ctypes.c_double), ("atol", ctypes.c_double),
                ("h0", ctypes.c_double), ("h_max", ctypes.c_double), ("max_steps", ctypes.c_long)]


class _Stats(ctypes.Structure):
    _fields_ = [("steps", ctypes.c_long), ("rejected", ctypes.c_long), ("failed", ctypes.c_long),
                ("rhs_evals", ctypes.c_long), ("jac_evals", ctypes.c_long), ("lu", ctypes.c_long),
                ("h_min", ctypes.c_double), ("h_max", ctypes.c_double), ("min_pivot", ctypes.c_double),
                ("events", ctypes.c_long), ("clip_evals", ctypes.c_long), ("max_overshoot", ctypes.c_double)]


class _LimitResult(ctypes.Structure):
    _fields_ = [("T", ctypes.c_double), ("sensing", ctypes.c_int), ("ts_max", ctypes.c_double),
                ("psi_max", ctypes.c_double), ("lyapunov_at", ctypes.c_double), ("ts_unstable", ctypes.c_double),
                ("runs", ctypes.c_int)]


#: Sensing models of :func:`limit`, in the order of heli_limit.h HELI_LIMIT_SENSING_* (checked on load).
SENSINGS: tuple[str, ...] = ("ideal", "filter", "kalman")


@dataclass
class Result:
    """A simulated trajectory.

    Attributes
    ----------
    t : ndarray, shape (M,)
        Output times ``k * dt`` (s).
    x : ndarray, shape (M, 11)
        Closed-loop state X at those times (layout :data:`models.signals.X`).
    stats : dict of str to float
        Integrator counts: ``steps``, ``rejected``, ``failed``, ``rhs_evals``,
        ``jac_evals``, ``lu``, ``h_min``, ``h_max``, ``min_pivot``, ``events``
        (steps ended at a located switch of the amplifier clip), ``clip_evals``
        (margin evaluations to locate them), ``max_overshoot`` (V past the switch).
    """

    t: np.ndarray
    x: np.ndarray
    stats: dict[str, float] = field(default_factory=dict)


_LOCK = threading.Lock()
_LIB: ctypes.CDLL | None = None
_LIB_PATH: str | None = None


def library_path() -> Path:
    """Path of ``libheli_simulate.so`` (building the equivalence harness if needed).

    Returns
    -------
    Path
        The shared library.
    """
    from heli_ptc.tools import harness

    return harness.build("equiv", targets=("heli_simulate",)) / "libheli_simulate.so"


def use_library(path: str | Path) -> None:
    """Make ``simulate`` use this built ``libheli_simulate.so`` (a worker process of a sweep: no build there).

    Parameters
    ----------
    path : str or Path
        The library (its ABI is checked as on first use).
    """
    global _LIB, _LIB_PATH
    with _LOCK:
        if _LIB is None or _LIB_PATH != str(path):
            _LIB, _LIB_PATH = _load(str(path)), str(path)


def _lib() -> ctypes.CDLL:
    global _LIB, _LIB_PATH
    with _LOCK:
        if _LIB is None:
            _LIB_PATH = str(library_path())
            _LIB = _load(_LIB_PATH)
        return _LIB


def _load(path: str) -> ctypes.CDLL:
    """Load a built library and check its ABI against :mod:`heli_ptc.models.signals`."""
    lib = ctypes.CDLL(path)
    lib.heli_sim_abi.argtypes = [ctypes.c_int]
    lib.heli_sim_abi.restype = ctypes.c_long
    want = {0: ctypes.sizeof(_Options), 1: ctypes.sizeof(_Stats), 2: signals.X.size,
            3: signals.REFP.size, 4: signals.PC.size, 5: signals.PP.size, 6: 2}
    got = {k: lib.heli_sim_abi(k) for k in want}
    if got != want:
        raise RuntimeError(f"libheli_simulate.so ABI {got} differs from tools/sim_api.py {want}: "
                           "rebuild the harness (make harness) against the current generated/")
    dp = ctypes.POINTER(ctypes.c_double)
    lib.heli_sim_rows.argtypes = [ctypes.POINTER(_Options), ctypes.c_char_p, ctypes.c_size_t]
    lib.heli_sim_rows.restype = ctypes.c_long
    lib.heli_simulate.argtypes = [dp, dp, dp, dp, dp, ctypes.POINTER(_Options), dp, dp, ctypes.c_size_t,
                                  ctypes.POINTER(_Stats), ctypes.c_char_p, ctypes.c_size_t]
    lib.heli_simulate.restype = ctypes.c_int
    lib.heli_limit_abi.argtypes = [ctypes.c_int]
    lib.heli_limit_abi.restype = ctypes.c_long
    want = {0: ctypes.sizeof(_LimitResult), 1: SENSINGS.index("ideal"), 2: SENSINGS.index("filter"),
            3: SENSINGS.index("kalman")}
    got = {k: lib.heli_limit_abi(k) for k in want}
    if got != want:
        raise RuntimeError(f"libheli_simulate.so limit ABI {got} differs from tools/sim_api.py {want}: "
                           "rebuild the harness (make harness)")
    lib.heli_limit_json.argtypes = [ctypes.c_char_p, ctypes.c_int, ctypes.c_double,
                                    ctypes.POINTER(_LimitResult), ctypes.c_char_p, ctypes.c_size_t]
    lib.heli_limit_json.restype = ctypes.c_int
    return lib


def _vec(a: np.ndarray | None, size: int, name: str) -> np.ndarray:
    v = np.ascontiguousarray(np.asarray(a, dtype=np.float64))
    if v.shape != (size,):
        raise ValueError(f"{name}: expected shape ({size},), got {v.shape}")
    if not np.all(np.isfinite(v)):
        raise ValueError(f"{name}: not finite")
    return v


def _ptr(a: np.ndarray) -> ctypes._Pointer:  # type: ignore[type-arg]
    return a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))


def simulate(vectors: Vectors, integrator: str | None = None, *, x0: np.ndarray | None = None,
             t_end: float | None = None, dt: float | None = None, decimate: int | None = None,
             rtol: float | None = None, atol: float | None = None, h0: float = 0.0, h_max: float = 0.0,
             max_steps: int = 0) -> Result:
    """Simulate the continuous closed loop in C, in this process.

    Parameters
    ----------
    vectors : Vectors
        The scenario (:func:`models.scenario.load_vectors`): ``refp``, ``pc``,
        ``pp`` (the controller's model), ``pp_true`` (the plant), ``x0``, ``t_end``, ``dt``
        and, in ``values``, ``sim.decimate``, ``sim.integrator``, ``sim.rtol``, ``sim.atol`` (the defaults below).
    integrator : {"rk4", "rodas5p"}, optional
        Default: the scenario's ``sim.integrator``.
    x0 : ndarray, shape (11,), optional
        Initial state instead of ``vectors.x0`` (perturbed runs).
    t_end, dt : float, optional
        End time and output grid step (RK4: the step), s.
    decimate : int, optional
        A row every ``decimate``-th grid point, and the last.
    rtol, atol : float, optional
        RODAS5P tolerances.
    h0, h_max : float
        RODAS5P first and largest step (0: automatic, none).
    max_steps : int
        RODAS5P cap on attempted steps (0: the C default, 1e7).

    Returns
    -------
    Result
        Times, states and integrator counts.

    Raises
    ------
    ValueError
        Invalid input (the C library's message for the options).
    SimulationError
        The run failed (the C library's message).
    """
    vals = vectors.values or {}
    name = integrator if integrator is not None else vals.get("sim.integrator", "rk4")
    if name not in INTEGRATORS:
        raise ValueError(f"integrator: expected one of {', '.join(INTEGRATORS)}, got {name!r}")
    opt = _Options()
    opt.integrator = INTEGRATORS.index(name)
    opt.t_end = float(vectors.t_end if t_end is None else t_end)
    opt.dt = float(vectors.dt if dt is None else dt)
    dec = vals.get("sim.decimate", 10) if decimate is None else decimate
    if isinstance(dec, bool) or int(dec) != dec:
        raise ValueError(f"decimate: expected an integer, got {dec!r}")
    opt.decimate = int(dec)
    opt.rtol = float(vals.get("sim.rtol", 1e-8) if rtol is None else rtol)
    opt.atol = float(vals.get("sim.atol", 1e-10) if atol is None else atol)
    opt.h0, opt.h_max, opt.max_steps = float(h0), float(h_max), int(max_steps)
    refp = _vec(vectors.refp, signals.REFP.size, "refp")
    pc = _vec(vectors.pc, signals.PC.size, "pc")
    pp = _vec(vectors.pp, signals.PP.size, "pp")
    pp_true = _vec(vectors.pp if vectors.pp_true is None else vectors.pp_true, signals.PP.size, "pp_true")
    x = _vec(vectors.x0 if x0 is None else x0, signals.X.size, "x0")
    lib = _lib()
    msg = ctypes.create_string_buffer(512)
    rows = lib.heli_sim_rows(ctypes.byref(opt), msg, len(msg))
    if rows < 0:
        raise ValueError(msg.value.decode())
    t_out = np.empty(rows)
    x_out = np.empty((rows, signals.X.size))
    st = _Stats()
    rc = lib.heli_simulate(_ptr(refp), _ptr(pc), _ptr(pp), _ptr(pp_true), _ptr(x), ctypes.byref(opt), _ptr(t_out),
                           _ptr(x_out), rows, ctypes.byref(st), msg, len(msg))
    if rc == 2:
        raise ValueError(msg.value.decode())
    if rc != 0:
        raise SimulationError(msg.value.decode())
    stats = {k: getattr(st, k) for k, _ in _Stats._fields_}
    return Result(t_out, x_out, stats)


def limit(scenario_json: str, sensing: str = "filter", max_seconds: float = 0.0) -> dict[str, float | int | str]:
    """What the scenario's sample rate carries: ``heli_sim --limit`` in this process.

    Calls ``heli_limit_json`` (harness/src/limit_api.c): the scenario text read by the C reader,
    then ``heli_limit_search`` at T = 1 / ``rig.sample_rate_hz`` with the defaults of heli_limit.h,
    the computation of ``heli_sim --limit --sensing S``. Thread-safe (no static state in the C).

    Parameters
    ----------
    scenario_json : str
        The scenario as JSON text (the file's form).
    sensing : {"ideal", "filter"}
        Sensing model of the sampled loop.
    max_seconds : float
        Lower wall-time backstop of the search, s (0: the C default, 120 s).

    Returns
    -------
    dict
        ``T`` (s), ``sensing``, ``ts_max`` (s), ``psi_max``, ``lyapunov_at`` (1/s), ``ts_unstable``
        (s; inf when carried up to t_p), ``runs``.

    Raises
    ------
    ValueError
        An invalid scenario or argument (the C reader's message, starting with the key).
    SimulationError
        The search failed (budget exhausted; the C library's message).
    """
    if not isinstance(scenario_json, str):
        raise TypeError(f"scenario_json: expected str, got {type(scenario_json).__name__}")
    if sensing not in SENSINGS:
        raise ValueError(f"sensing: expected one of {', '.join(SENSINGS)}, got {sensing!r}")
    lib = _lib()
    out = _LimitResult()
    msg = ctypes.create_string_buffer(1024)
    rc = lib.heli_limit_json(scenario_json.encode(), SENSINGS.index(sensing), float(max_seconds), ctypes.byref(out),
                             msg, len(msg))
    if rc == 2:
        raise ValueError(msg.value.decode())
    if rc != 0:
        raise SimulationError(msg.value.decode())
    return {"T": out.T, "sensing": SENSINGS[out.sensing], "ts_max": out.ts_max, "psi_max": out.psi_max,
            "lyapunov_at": out.lyapunov_at, "ts_unstable": out.ts_unstable, "runs": out.runs}
