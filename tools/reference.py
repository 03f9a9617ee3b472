"""Symbolic references for the C simulator: CasADi RK4, a stiff solver, diagnostics.

Three references, all built from the CasADi Functions of :mod:`heli_ptc.codegen.exports`
(the same expressions the generated C comes from):

* :func:`casadi_trajectory` iterates ``heli_cl_rk4`` inside CasADi
  (``mapaccum`` over chunks). With the equivalence build of the harness
  (``-O2 -ffp-contract=off``) it is expected to equal the C simulator bit for
  bit: both compute ``t_k = k * dt`` (never by repeated addition) and evaluate
  the same expression graph in the same order.
* :func:`stiff_trajectory` integrates ``heli_cl_rhs`` with an independent
  implicit method (SciPy's Radau, Jacobian from CasADi) at tight tolerances,
  restarting at the freeze time t_s (psi_dot jumps there) and at every switch
  of an amplifier clip's branch (the right-hand side has a kink there; between
  switches the branch is frozen, as in the C simulator).
* :func:`diagnostics` evaluates ``heli_reference`` and ``heli_ctrl_step`` at
  every row of a trajectory to produce the columns of the C CSV.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from pathlib import Path

import casadi as ca
import numpy as np
from heli_ptc.models import signals
from heli_ptc.models.scenario import Vectors

CSV_COLUMNS: tuple[str, ...] = signals.CSV_COLUMNS
COL: dict[str, int] = {c: i for i, c in enumerate(CSV_COLUMNS)}


@cache
def function(name: str) -> ca.Function:
    """The CasADi Function of an export, built with the codegen options (cached).

    Parameters
    ----------
    name : str
        Export name, e.g. ``"heli_cl_rk4"``.

    Returns
    -------
    casadi.Function
        The function the generated C was produced from.

    """
    from heli_ptc.codegen.exports import build, by_name
    from heli_ptc.codegen.generate import load_options

    return build(by_name(name), load_options()["casadi_options"])


def n_steps_of(vec: Vectors) -> int:
    """Number of RK4 steps of a scenario, ``round(t_end / dt)``.

    Parameters
    ----------
    vec : Vectors
        The scenario.

    Returns
    -------
    int
        Steps N; the trajectory has N + 1 rows, t_k = k dt.

    """
    return int(round(vec.t_end / vec.dt))


@cache
def _accumulator(chunk: int) -> ca.Function:
    f = function("heli_cl_rk4")
    x = ca.MX.sym("x", signals.X.size)
    t = ca.MX.sym("t")
    dt = ca.MX.sym("dt")
    refp = ca.MX.sym("refp", signals.REFP.size)
    pc = ca.MX.sym("pc", signals.PC.size)
    pp = ca.MX.sym("pp", signals.PP.size)
    pp_true = ca.MX.sym("pp_true", signals.PP.size)
    # x first: mapaccum feeds output 0 back into input 0; the inner call is the
    # unmodified SX function, so every step is evaluated exactly as by itself.
    step = ca.Function("heli_cl_rk4_xfirst", [x, t, dt, refp, pc, pp, pp_true], [f(t, dt, x, refp, pc, pp, pp_true)])
    return step.mapaccum("heli_cl_rk4_acc", chunk)


def casadi_trajectory(vec: Vectors, n_steps: int | None = None, chunk: int = 2000) -> np.ndarray:
    """Iterate the CasADi RK4 step of the continuous closed loop.

    Parameters
    ----------
    vec : Vectors
        Scenario vectors (``x0``, ``dt``, ``refp``, ``pc``, ``pp``).
    n_steps : int, optional
        Number of steps N (default :func:`n_steps_of`).
    chunk : int
        Steps per ``mapaccum`` call (memory/speed trade-off only; the result
        does not depend on it).

    Returns
    -------
    ndarray, shape (N + 1, 11)
        X(t_k) for k = 0..N, t_k = k * dt; row 0 is ``x0``.

    """
    n = n_steps_of(vec) if n_steps is None else int(n_steps)
    out = np.empty((n + 1, signals.X.size))
    out[0] = vec.x0
    x = np.asarray(vec.x0, dtype=float)
    k = 0
    while k < n:
        m = min(chunk, n - k)
        acc = _accumulator(m)
        tk = np.arange(k, k + m, dtype=float) * vec.dt  # t_k = k*dt, as the C simulator
        xs = np.array(acc(x, tk[None, :], vec.dt, vec.refp, vec.pc, vec.pp, vec.pp_true))
        out[k + 1:k + m + 1] = xs.T
        x = xs[:, -1]
        k += m
    return out


@dataclass
class StiffResult:
    """A stiff-solver trajectory.

    Attributes
    ----------
    t : ndarray, shape (M,)
        Requested times.
    x : ndarray, shape (M, 11)
        X(t).
    n_restarts : int
        Segments the integration was split into (t_s, clip crossings).
    nfev : int
        Right-hand side evaluations.
    rtol, atol : float
        Tolerances used.

    """

    t: np.ndarray
    x: np.ndarray
    n_restarts: int
    nfev: int
    rtol: float
    atol: float


@cache
def _stiff_funcs() -> tuple[ca.Function, ca.Function, ca.Function, ca.Function]:
    """heli_cl_rhs and, with the clip's branch frozen (heli_cl_clip): dX/dt with its Jacobian, the margins, V_cmd."""
    rhs = function("heli_cl_rhs")
    clip = function("heli_cl_clip")
    t = ca.SX.sym("t")
    x = ca.SX.sym("x", signals.X.size)
    mode = ca.SX.sym("mode", signals.V.size)
    refp = ca.SX.sym("refp", signals.REFP.size)
    pc = ca.SX.sym("pc", signals.PC.size)
    pp = ca.SX.sym("pp", signals.PP.size)
    pp_true = ca.SX.sym("pp_true", signals.PP.size)
    f, margin, _own = clip(t, x, mode, refp, pc, pp, pp_true)
    args = [t, x, mode, refp, pc, pp, pp_true]
    fj = ca.Function("heli_cl_clip_f_jac", args, [f, ca.jacobian(f, x)])
    g = ca.Function("heli_cl_clip_margin", args, [margin])
    ref = function("heli_reference")
    ctrl = function("heli_ctrl_step")
    v_cmd = ca.Function("heli_v_cmd", [t, x, refp, pc, pp],
                        [ctrl(t, x[:signals.Z.size], ref(t, refp), x[signals.Z.size:], pc, pp)[2]])
    return rhs, fj, g, v_cmd


def stiff_trajectory(vec: Vectors, t_eval: np.ndarray, rtol: float = 1e-10, atol: float = 1e-12,
                     max_restarts: int = 2000) -> StiffResult:
    """High-accuracy stiff integration of the continuous closed loop ``heli_cl_rhs``.

    SciPy's Radau IIA (order 5) with the exact Jacobian from CasADi. The
    integration is restarted at t_s (psi_dot jumps to 0 there) and at every
    switch of the amplifier clip's branch, the same treatment as the C
    simulator's (harness/include/heli_simulate.h; the integrator is
    independent): between switches each channel's branch is frozen
    (``heli_cl_clip``: passing, or held at +-V_max), so the right-hand side is
    smooth on every segment; the switches are SciPy's located events (a
    margin of the current branch falling through zero, ``heli_cl_clip``), the
    crossing channel then enters its neighbouring branch (a passing one the
    side of sign(V_cmd)) and every other channel the clip's own. The branch at
    the start and after t_s is the clip's own. After ``max_restarts`` switches
    (a chattering clip) the remaining kinks are left to the step-size control
    on the exact clip (``heli_cl_rhs``).

    Parameters
    ----------
    vec : Vectors
        Scenario vectors.
    t_eval : ndarray, shape (M,)
        Increasing output times in [0, t_end].
    rtol, atol : float
        Relative and absolute tolerances.
    max_restarts : int
        Cap on clip switches.

    Returns
    -------
    StiffResult
        X at ``t_eval`` and solver statistics (``n_restarts``: located clip switches).

    """
    from scipy.integrate import solve_ivp

    rhs, fj, g, v_cmd = _stiff_funcs()
    args = (vec.refp, vec.pc, vec.pp, vec.pp_true)
    t_eval = np.asarray(t_eval, dtype=float)
    ts = float(vec.pc[signals.PC.index("ts")])
    t_end = float(max(t_eval[-1], 0.0))
    out = np.full((t_eval.size, signals.X.size), np.nan)

    # On a segment that ends at t_s, Radau's last stage sits on t_s itself, where
    # the law has already switched (psi_dot = 0 for t >= t_s): evaluate the
    # left-hand law there by taking t one ulp below t_s.
    t_cap = [np.inf]
    mode = np.zeros(signals.V.size)
    frozen = [True]

    def f(t: float, x: np.ndarray) -> np.ndarray:
        if not frozen[0]:
            return np.array(rhs(min(t, t_cap[0]), x, *args)).ravel()
        return np.array(fj(min(t, t_cap[0]), x, mode, *args)[0]).ravel()

    def jf(t: float, x: np.ndarray) -> np.ndarray:
        m = mode if frozen[0] else own(t, x)
        return np.array(fj(min(t, t_cap[0]), x, m, *args)[1])

    def own(t: float, x: np.ndarray) -> np.ndarray:
        _f, _m, o = function("heli_cl_clip")(t, x, mode, *args)
        return np.array(o).ravel()

    def event(i: int) -> object:
        def ev(t: float, x: np.ndarray) -> float:
            return float(g(min(t, t_cap[0]), x, mode, *args)[i])
        ev.terminal = True  # type: ignore[attr-defined]
        ev.direction = -1  # type: ignore[attr-defined]
        return ev

    events = [event(k) for k in range(signals.V.size)]
    breaks = sorted({0.0, t_end} | ({ts} if 0.0 < ts < t_end else set()))
    x = np.asarray(vec.x0, dtype=float)
    mask0 = t_eval <= 0.0
    out[mask0] = x
    restarts = 0
    nfev = 0
    for a, b in zip(breaks[:-1], breaks[1:], strict=True):
        t0 = a
        t_cap[0] = float(np.nextafter(ts, -np.inf)) if b == ts else np.inf
        mode[:] = own(a, x)
        while t0 < b:
            sel = (t_eval > t0) & (t_eval <= b)
            frozen[0] = restarts < max_restarts
            sol = solve_ivp(f, (t0, b), x, method="Radau", jac=jf, rtol=rtol, atol=atol,
                            dense_output=True, events=events if frozen[0] else None)
            if not sol.success:
                raise RuntimeError(f"stiff reference failed at t = {sol.t[-1]:.6g}: {sol.message}")
            nfev += int(sol.nfev)
            t1 = float(sol.t[-1])
            done = sel & (t_eval <= t1)
            if done.any():
                out[done] = sol.sol(t_eval[done]).T
            x = sol.y[:, -1].copy()
            if t1 < b:  # stopped at a switch of the clip's branch
                restarts += 1
                hit = [k for k in range(signals.V.size) if sol.t_events[k].size]
                now = own(t1, x)
                v = np.array(v_cmd(t1, x, vec.refp, vec.pc, vec.pp)).ravel()
                for k in range(signals.V.size):
                    if k in hit:
                        mode[k] = 0.0 if mode[k] != 0.0 else float(np.sign(v[k]))
                    else:
                        mode[k] = now[k]
                t0 = t1
            else:
                t0 = b
    return StiffResult(t_eval, out, restarts, nfev, rtol, atol)


@cache
def _diag_map(n: int) -> ca.Function:
    ref = function("heli_reference")
    ctrl = function("heli_ctrl_step")
    t = ca.SX.sym("t")
    x = ca.SX.sym("x", signals.X.size)
    refp = ca.SX.sym("refp", signals.REFP.size)
    pc = ca.SX.sym("pc", signals.PC.size)
    pp = ca.SX.sym("pp", signals.PP.size)
    r = ref(t, refp)
    nz = signals.Z.size
    u, hu, v_cmd, v, _est_dot, diag = ctrl(t, x[:nz], r, x[nz:], pc, pp)
    row = ca.vertcat(*signals.csv_row({"t": t, "x": x, "r": r, "u": u, "hu": hu, "v_cmd": v_cmd, "v": v,
                                       "diag": diag}))
    one = ca.Function("heli_csv_row", [t, x, refp, pc, pp], [row])
    return one.map(n)


def diagnostics(vec: Vectors, t: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Build the trajectory CSV rows from times and closed-loop states.

    Parameters
    ----------
    vec : Vectors
        Scenario vectors.
    t : ndarray, shape (N,)
        Times (s).
    x : ndarray, shape (N, 11)
        X(t) at those times.

    Returns
    -------
    ndarray, shape (N, len(CSV_COLUMNS))
        Columns in :data:`models.signals.CSV_COLUMNS` order: the reference,
        controller and voltages evaluated at (t_k, X(t_k)).

    """
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    n = t.size
    if n == 0:
        return np.zeros((0, len(CSV_COLUMNS)))
    m = _diag_map(n)
    rows = np.array(m(t[None, :], x.T, vec.refp, vec.pc, vec.pp))
    return rows.T


def rows_for_steps(n_steps: int, decimate: int) -> np.ndarray:
    """Step indices the C simulator writes to its CSV: every ``decimate``-th, and the last.

    Parameters
    ----------
    n_steps : int
        Steps N.
    decimate : int
        Write every n-th step.

    Returns
    -------
    ndarray of int, shape (M,)
        Step indices k (0 and N included).

    """
    k = np.arange(0, n_steps + 1, max(int(decimate), 1))
    if k[-1] != n_steps:
        k = np.append(k, n_steps)
    return k


def write_csv(path: str | Path, rows: np.ndarray) -> Path:
    """Write trajectory rows with the CSV_COLUMNS header, ``%.17g`` (round-trip exact).

    Parameters
    ----------
    path : str or Path
        Output file.
    rows : ndarray, shape (N, len(CSV_COLUMNS))
        The rows.

    Returns
    -------
    Path
        The file written.

    """
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    rows = np.asarray(rows, dtype=float)
    if rows.ndim != 2 or rows.shape[1] != len(CSV_COLUMNS):
        raise ValueError(f"expected (N, {len(CSV_COLUMNS)}) rows, got {rows.shape}")
    with p.open("w", encoding="ascii") as fh:
        fh.write(",".join(CSV_COLUMNS) + "\n")
        for r in rows:
            fh.write(",".join(f"{v:.17g}" for v in r) + "\n")
    return p


class CsvError(ValueError):
    """A trajectory CSV is malformed; the message names file and line."""


def read_csv(path: str | Path) -> np.ndarray:
    """Read a trajectory CSV in the CSV_COLUMNS layout.

    Parameters
    ----------
    path : str or Path
        The file (header line = CSV_COLUMNS).

    Returns
    -------
    ndarray, shape (N, len(CSV_COLUMNS))
        The rows.

    Raises
    ------
    CsvError
        Missing file, wrong header, ragged or non-numeric rows.

    """
    rows, extra = read_log(path)
    if extra:
        raise CsvError(f"{Path(path)}: header does not match CSV_COLUMNS (extra columns: {', '.join(extra)[:120]})")
    return rows


def read_log(path: str | Path) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Read a CSV whose first columns are CSV_COLUMNS, followed by extra columns (the rig log).

    Parameters
    ----------
    path : str or Path
        The file.

    Returns
    -------
    rows : ndarray, shape (N, len(CSV_COLUMNS))
        The CSV_COLUMNS part.
    extra : dict of str to ndarray, shape (N,)
        Every further column by name (e.g. ``row_kind`` of ``heli_rig``).

    Raises
    ------
    CsvError
        Missing file, header not starting with CSV_COLUMNS, malformed rows.
    """
    p = Path(path)
    n = len(CSV_COLUMNS)
    try:
        with p.open(encoding="ascii") as fh:
            header = fh.readline().strip().split(",")
            if tuple(header[:n]) != CSV_COLUMNS:
                raise CsvError(f"{p}: header does not start with CSV_COLUMNS: {','.join(header)[:120]!r}")
            data = np.loadtxt(fh, delimiter=",", ndmin=2)
    except OSError as e:
        raise CsvError(f"{p}: cannot read: {e.strerror}") from None
    except ValueError as e:
        raise CsvError(f"{p}: malformed rows: {e}") from None
    if data.size == 0:
        data = np.zeros((0, len(header)))
    if data.shape[1] != len(header):
        raise CsvError(f"{p}: {data.shape[1]} columns, header has {len(header)}")
    return data[:, :n], {name: data[:, n + i] for i, name in enumerate(header[n:])}


def reference_rows(vec: Vectors, decimate: int = 1, n_steps: int | None = None) -> np.ndarray:
    """The CasADi RK4 trajectory as CSV rows, decimated as the C simulator writes them.

    Parameters
    ----------
    vec : Vectors
        Scenario vectors.
    decimate : int
        Every n-th step (plus the last).
    n_steps : int, optional
        Steps N (default :func:`n_steps_of`).

    Returns
    -------
    ndarray, shape (M, len(CSV_COLUMNS))
        Rows at t_k = k dt for k in :func:`rows_for_steps`.

    """
    n = n_steps_of(vec) if n_steps is None else int(n_steps)
    xs = casadi_trajectory(vec, n)
    k = rows_for_steps(n, decimate)
    return diagnostics(vec, k.astype(float) * vec.dt, xs[k])


def psi_held(vec: Vectors, ts: float) -> float:
    """psi(t_s), the value at which the scenario's psi family is held from t_s on.

    Evaluates the generated ``heli_psi`` (models/timing.py), the function the
    C limit tool and the law use.

    Parameters
    ----------
    vec : Vectors
        Scenario vectors.
    ts : float
        Freeze time (s), 0 <= ts < t_p.

    Returns
    -------
    float
        psi(t_s).
    """
    pc = vec.pc.copy()
    pc[signals.PC.index("ts")] = ts
    return float(function("heli_psi")(ts, pc)[0])


def ts_for_psi(vec: Vectors, psi: float) -> float:
    """The freeze time at which psi is held at ``psi`` (inverse of :func:`psi_held`, by bisection).

    Parameters
    ----------
    vec : Vectors
        Scenario vectors (t_p and the psi family).
    psi : float
        Target held psi.

    Returns
    -------
    float
        t_s in [0, t_p) with psi(t_s) = psi to 1e-12 s; 0 when psi <= psi(0).
    """
    lo, hi = 0.0, float(vec.pc[signals.PC.index("tp")])
    if psi <= psi_held(vec, 0.0):
        return 0.0
    while hi - lo > 1e-12 * max(1.0, hi):
        mid = 0.5 * (lo + hi)
        if psi_held(vec, mid) < psi:
            lo = mid
        else:
            hi = mid
    return lo
