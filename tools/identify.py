"""Identify the plant's parameters from a rig log by linear least squares on (5.9)-(5.10).

The log is a ``heli_rig`` log or a ``heli_sim --mode rig`` trajectory: the columns
of :data:`models.signals.CSV_COLUMNS` followed by ``count_p``, ``count_y``,
``dac_p``, ``dac_y`` (and, in a ``heli_rig`` log, ``row_kind``). Only what the
rig measures is used: the encoder counts and the DAC volts.

Measurements
    theta = count_p sign_p 2 pi / counts_p + theta_rest, psi = count_y sign_y 2 pi / counts_y
    (the scenario's ``rig.enc_*`` and ``rig.theta_rest_deg``, as ``harness/src/rig/sensing.c``);
    motor volts V = dac x cable gain (:data:`models.params.RIG`), the volts the
    amplifier applied (already clipped), held from the row's time to the next row's.

Derivatives (zero phase)
    Savitzky-Golay (:func:`scipy.signal.savgol_coeffs`), polynomial order 3,
    window ``window_s`` (default 0.401 s, 401 samples at 1 kHz; odd), centred:
    the acceleration from the order-2 filter h2. h2 annihilates constants and ramps, so it
    factors exactly as h2 = K * D2 with D2 = [1, -2, 1] / T^2 the second
    difference: D2 theta at t_k is the triangle-weighted mean of the true
    acceleration over [t_(k-1), t_(k+1)], which for the held volts is exactly
    the input (V_(k-1) + V_k) / 2. Every other column of the regression is
    passed through the same K (*parallel filtering*), so both sides of the
    equation see one zero-phase low-pass and the SG filter's pass-band droop
    cancels instead of biasing the fit. The rate columns of the dampings are
    central differences (what D2 sees), smoothed by K. About one window is
    trimmed at each end of every uniformly sampled segment (``heli_rig``'s
    skipped periods are filled first when short, :func:`fill_gaps`; longer gaps
    split the log). The 0.401 s window was chosen by measurement: at 0.101 s
    the controller's reaction to encoder noise (volts chattering near 20 Hz)
    biases J_t by 1.6 % with 0.5-count noise; at 0.801 s nothing changes.

Regression (each axis divided by its inertia)
    pitch, J_t = J_p + m l^2:
    theta_ddot = B_p/J_t (-theta_dot) + mgl/J_t (-cos theta) + ml2/J_t (-psi_dot^2 sin cos)
    + K_pp/J_t V_p + K_py/J_t V_y;
    yaw, (5.10) (``plant.yaw_inertia`` ``seed``):
    psi_ddot = B_y/J_y (-psi_dot) + ml2/J_y (2 psi_dot theta_dot sin cos) + K_yp/J_y V_p + K_yy/J_y V_y;
    yaw, Lagrangian (``lagrangian``, J_y + m l^2 cos^2 theta): the same columns each divided by
    1 + r cos^2 theta, r = ml2 / J_y, fitted by variable projection (linear in the rest for a fixed r,
    a bounded scalar search over r), so that the measured acceleration never enters a regressor.
    The angles and rates inside the nonlinear columns come from a shorter SG window
    (:data:`STATE_WINDOW_S`, 0.051 s): a long one biases cos theta and the products.

Scale
    Motion alone fixes each axis's coefficients, i.e. its parameters up to a
    common factor. One parameter per axis is held at a known value: by default
    K_pp and K_yy from the scenario's parameter set (``--hold``; a value may be
    given, e.g. ``--hold mgl=2.53`` from a static balance). The others follow.

Errors
    Standard errors of the coefficients by a heteroscedasticity- and
    autocorrelation-consistent (Newey-West, Bartlett weights, lag = 2 windows)
    covariance, since smoothing makes the residuals coloured; of the physical
    parameters by the delta method (the two axes are fitted separately; their
    errors are taken as independent).

Derived
    ml2 is seen by both axes; the two estimates are combined by inverse
    variance. With g held: l_cm = g ml2 / mgl, m_h = mgl / (g l_cm),
    J_p = J_t - ml2. When ml2 is not resolved (relative standard error above
    :data:`ML2_RESOLVED`), l_cm is held at the set's value instead and m_h, J_p
    follow from mgl and J_t (what the dynamics depend on stays identified).
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from heli_ptc.models import params, signals
from scipy.signal import savgol_coeffs

SG_ORDER = 3
"""Savitzky-Golay polynomial order."""
SG_WINDOW_S = 0.401
"""Default Savitzky-Golay window (s); rounded to an odd number of samples."""
STATE_WINDOW_S = 0.051
"""Savitzky-Golay window (s) of the angles and rates inside the nonlinear columns (cos, products)."""
DECIMATE = 5
"""Rows of the filtered regression kept (every n-th): the columns are smooth over a window."""
COND_MAX = 1.0e3
"""Largest condition number (columns scaled to unit RMS) of an axis's regressor accepted (measured: 45-55
pitch, 200-390 yaw on scenarios/identify.json; a constant reference with 0.5-count noise: 5e3 pitch, 1.6e7 yaw)."""
RANK_TOL = 1.0e-9
"""Relative singular value below which a regressor column counts as dependent."""
ML2_RESOLVED = 0.10
"""Largest relative standard error of ml2 with which l_cm, m_h and J_p are derived from it."""
MAX_GAP = 20
"""Longest run of skipped periods (samples) filled in a log; longer gaps split it."""
SKIP_S = 1.0
"""Default seconds skipped at the start of the log (start-up, the body leaving its rest)."""

#: Per axis: the inertia's name, the coefficient names (one per regressor column) in order.
PITCH = ("Jt_p", ("B_p", "mgl", "ml2", "K_pp", "K_py"))
YAW = ("J_y", ("B_y", "ml2", "K_yp", "K_yy"))

#: Units of every identified quantity (PLANT_PARAMS plus the combinations the motion sees).
UNITS: dict[str, str] = {p.name: p.unit for p in params.PLANT_PARAMS} | {
    "Jt_p": "kg m^2", "mgl": "N m", "ml2": "kg m^2"}
DOCS: dict[str, str] = {p.name: p.doc for p in params.PLANT_PARAMS} | {
    "Jt_p": "pitch inertia J_p + m_h l_cm^2 (rho1)", "mgl": "gravity torque m_h g l_cm",
    "ml2": "m_h l_cm^2 (centrifugal and Coriolis terms)"}
HOLDABLE = {"pitch": (PITCH[0],) + PITCH[1], "yaw": (YAW[0],) + YAW[1]}
DEFAULT_HOLD = ("K_pp", "K_yy")


class IdentifyError(ValueError):
    """The log cannot be identified from (bad input, or too little excitation); a one-line message."""


@dataclass
class Log:
    """What the rig measured, in SI units.

    Attributes
    ----------
    t : ndarray, shape (N,)
        Sample times (s).
    theta, psi : ndarray, shape (N,)
        Encoder angles (rad).
    v_p, v_y : ndarray, shape (N,)
        Motor volts applied from t_k to t_(k+1) (V).
    source : str
        The log's name.
    """

    t: np.ndarray
    theta: np.ndarray
    psi: np.ndarray
    v_p: np.ndarray
    v_y: np.ndarray
    source: str


@dataclass
class AxisFit:
    """One axis's least-squares fit.

    Attributes
    ----------
    names : tuple of str
        Coefficient names, shape (k,); coefficient j is ``names[j] / inertia``.
    beta : ndarray, shape (k,)
        Coefficients.
    cov : ndarray, shape (k, k)
        Their covariance (Newey-West).
    cond : float
        Condition number of the column-scaled regressor.
    rank : int
        Numerical rank of the regressor.
    accel, pred : ndarray, shape (M,)
        Filtered measured and predicted acceleration (rad/s^2).
    t : ndarray, shape (M,)
        Their times (s).
    """

    names: tuple[str, ...]
    beta: np.ndarray
    cov: np.ndarray
    cond: float
    rank: int
    accel: np.ndarray
    pred: np.ndarray
    t: np.ndarray


@dataclass
class Result:
    """Identified parameters.

    Attributes
    ----------
    values, stderr : dict of str to float
        Value and standard error by name (PLANT_PARAMS names and Jt_p, mgl, ml2).
    sources : dict of str to str
        How each value was obtained.
    fits : dict of str to AxisFit
        ``"pitch"``, ``"yaw"``.
    info : dict
        Method settings and diagnostics (window, holds, condition numbers, ...).
    """

    values: dict[str, float]
    stderr: dict[str, float]
    sources: dict[str, str]
    fits: dict[str, AxisFit]
    info: dict[str, Any] = field(default_factory=dict)


# ------------------------------------------------------------------ the log --

def read_rig_log(path: str | Path, rig: dict[str, Any]) -> Log:
    """Read a rig log (``heli_rig`` or ``heli_sim --mode rig``) into measured angles and volts.

    Parameters
    ----------
    path : str or Path
        The CSV.
    rig : dict
        Scenario values (:func:`models.scenario.load_vectors` ``.values``): ``rig.enc_counts_p``,
        ``rig.enc_counts_y``, ``rig.enc_sign_p``, ``rig.enc_sign_y``, ``rig.theta_rest_deg``.

    Returns
    -------
    Log
        Rows of the control loop only (``row_kind`` 0 when present), finite.

    Raises
    ------
    IdentifyError
        Unreadable file, missing columns, too few rows.
    """
    from heli_ptc.tools.reference import CsvError, read_log

    try:
        rows, extra = read_log(path)
    except CsvError as e:
        raise IdentifyError(str(e)) from None
    need = ("count_p", "count_y", "dac_p", "dac_y")
    missing = [c for c in need if c not in extra]
    if missing:
        raise IdentifyError(f"{path}: not a rig log: no column {', '.join(missing)} "
                            "(heli_rig --log or heli_sim --mode rig)")
    t = rows[:, signals.CSV_COLUMNS.index("t")]
    keep = np.isfinite(t)
    for c in need:
        keep &= np.isfinite(extra[c])
    if "row_kind" in extra:
        keep &= extra["row_kind"] == 0
    g_p, g_y = params.RIG["cable_gain_p"].value, params.RIG["cable_gain_y"].value
    theta = (extra["count_p"] * rig["rig.enc_sign_p"] * 2.0 * math.pi / rig["rig.enc_counts_p"]
             + math.radians(rig["rig.theta_rest_deg"]))
    psi = extra["count_y"] * rig["rig.enc_sign_y"] * 2.0 * math.pi / rig["rig.enc_counts_y"]
    return Log(t[keep], theta[keep], psi[keep], extra["dac_p"][keep] * g_p, extra["dac_y"][keep] * g_y,
               Path(path).name)


def fill_gaps(log: Log, max_gap: int = MAX_GAP) -> tuple[Log, int]:
    """Put a log with skipped periods back on its uniform grid.

    A ``heli_rig`` period whose deadline was missed is skipped: no row, the volts written last stay on
    the motors. Short gaps are filled: the volts by that hold (exact), the angles by a cubic spline
    through the measured samples (its error over a few ms of smooth motion is far below a count).
    Longer gaps are left: :func:`segments` splits the log there.

    Parameters
    ----------
    log : Log
        As read, N rows, times on a grid k T (up to 1 % of T).
    max_gap : int
        Longest run of missing samples filled.

    Returns
    -------
    log : Log
        On the grid (rows of long gaps absent).
    filled : int
        Samples filled.
    """
    from scipy.interpolate import CubicSpline

    if len(log.t) < 3:
        return log, 0
    period = float(np.median(np.diff(log.t)))
    kf = (log.t - log.t[0]) / period
    k = np.round(kf).astype(np.int64)
    if not period > 0 or np.any(np.abs(kf - k) > 0.01) or np.any(np.diff(k) < 1):
        return log, 0  # not on a grid: segments() splits wherever the step differs
    step = np.diff(k)
    if np.all(step == 1):
        return log, 0
    full = np.arange(k[-1] + 1)
    present = np.zeros(len(full), dtype=bool)
    present[k] = True
    # a missing sample is filled when its gap is at most max_gap long
    gap_of = np.zeros(len(full), dtype=np.int64)
    for a, d in zip(k[:-1], step, strict=True):
        if d > 1:
            gap_of[a + 1:a + d] = d - 1
    keep = present | ((gap_of > 0) & (gap_of <= max_gap))
    held = np.searchsorted(k, full, side="right") - 1  # the last row at or before each sample
    t_full = log.t[0] + full * period
    ang = {name: CubicSpline(log.t, getattr(log, name))(t_full) for name in ("theta", "psi")}
    for name in ang:
        ang[name][k] = getattr(log, name)  # measured samples exactly as measured
    out = Log(t_full[keep], ang["theta"][keep], ang["psi"][keep], log.v_p[held][keep], log.v_y[held][keep],
              log.source)
    return out, int(np.sum(keep & ~present))


def segments(t: np.ndarray) -> tuple[float, list[tuple[int, int]]]:
    """The sample period and the uniformly sampled runs of a log.

    Parameters
    ----------
    t : ndarray, shape (N,)
        Sample times.

    Returns
    -------
    period : float
        The median step (s).
    runs : list of (start, stop)
        Half-open index ranges without a gap (a step off the period by more than 1 %).
    """
    if len(t) < 3:
        raise IdentifyError(f"log has {len(t)} rows: nothing to identify")
    dt = np.diff(t)
    period = float(np.median(dt))
    if not period > 0:
        raise IdentifyError("log times do not increase")
    cut = np.flatnonzero(np.abs(dt - period) > 0.01 * period) + 1
    edges = [0, *cut.tolist(), len(t)]
    return period, [(a, b) for a, b in zip(edges[:-1], edges[1:], strict=True) if b > a]


# --------------------------------------------------------------- regression --

def _window(window_s: float, period: float) -> int:
    n = int(round(window_s / period))
    n += 1 - n % 2
    if n < SG_ORDER + 3:
        raise IdentifyError(f"Savitzky-Golay window {window_s:g} s is {n} samples at {1 / period:g} Hz; "
                            f"need at least {SG_ORDER + 3}")
    return n


def sg_filters(n: int, period: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The Savitzky-Golay filters and the parallel filter K (h2 = K * D2).

    Parameters
    ----------
    n : int
        Window (odd, samples).
    period : float
        Sample period T (s).

    Returns
    -------
    h0, h1, h2 : ndarray, shape (n,)
        Smoothing, first and second derivative (convolution order).
    k : ndarray, shape (n - 2,)
        The parallel filter; sum 1.
    """
    h0, h1, h2 = (savgol_coeffs(n, SG_ORDER, deriv=d, delta=period, use="conv") for d in range(3))
    # h2 = K * D2 with D2 = (1 - z)^2 / T^2: K is T^2 times the double running sum of h2, whose last two
    # values vanish (h2 annihilates constants and ramps)
    acc = np.cumsum(np.cumsum(h2)) * period**2
    k, rest = acc[:-2], acc[-2:]
    if np.max(np.abs(rest)) > 1e-8 * np.max(np.abs(k)):
        raise AssertionError("SG second-derivative filter does not factor through the second difference")
    return h0, h1, h2, k


def _conv(sig: np.ndarray, h: np.ndarray) -> np.ndarray:
    return np.convolve(sig, h, mode="valid")


@dataclass
class Columns:
    """The regression's columns before the parallel filter, per uniformly sampled segment.

    Attributes
    ----------
    point : list of dict of str to ndarray
        Per segment: point values at the SG centres, shape (m_i,): ``pitch.<name>`` per :data:`PITCH`
        coefficient, ``yaw.<name>`` per :data:`YAW` coefficient (``yaw.ml2`` is the Coriolis column
        2 psi_dot theta_dot sin cos) and ``cos2`` (cos^2 theta).
    accel : dict of str to ndarray, shape (M,)
        ``pitch``, ``yaw``: h2 of the raw angle, aligned with the filtered columns, decimated.
    t : ndarray, shape (M,)
        Times of the filtered rows (s).
    k : ndarray, shape (n - 2,)
        The parallel filter.
    window : int
        SG window (samples).
    """

    point: list[dict[str, np.ndarray]]
    accel: dict[str, np.ndarray]
    t: np.ndarray
    k: np.ndarray
    window: int

    def filtered(self, key: str, weight: str | None = None, power: float = 1.0,
                 r: float = 0.0) -> np.ndarray:
        """K applied to a column (optionally divided by (1 + r cos^2)^power), decimated.

        Parameters
        ----------
        key : str
            Column name (``pitch.B_p``, ``yaw.K_yy``, ...).
        weight : str, optional
            Multiply by this column first (``"cos2"``).
        power : float
            Exponent of the divisor.
        r : float
            The ratio ml2 / J_y of the Lagrangian yaw inertia (0: no divisor).

        Returns
        -------
        ndarray, shape (M,)
            The filtered column.
        """
        parts = []
        for seg in self.point:
            col = seg[key] if weight is None else seg[key] * seg[weight]
            if r:
                col = col / (1.0 + r * seg["cos2"]) ** power
            parts.append(_conv(col, self.k))
        return np.concatenate(parts)[::DECIMATE]


def regression_columns(log: Log, window_s: float = SG_WINDOW_S, skip_s: float = SKIP_S) -> Columns:
    """The regression columns of both axes (point values per segment) and the filtered accelerations.

    Parameters
    ----------
    log : Log
        Measured angles and volts, N rows.
    window_s : float
        Savitzky-Golay window (s).
    skip_s : float
        Seconds skipped at the start.

    Returns
    -------
    Columns
        See :class:`Columns`.
    """
    period, runs = segments(log.t)
    n = _window(window_s, period)
    _, _, h2, k = sg_filters(n, period)
    half = (n - 1) // 2
    # the states inside the nonlinear columns: a shorter SG window (less smoothing bias), padded to n
    ns = min(_window(STATE_WINDOW_S, period), n)
    pad = np.zeros((n - ns) // 2)
    h0, h1 = (np.concatenate([pad, h, pad]) for h in sg_filters(ns, period)[:2])
    point: list[dict[str, np.ndarray]] = []
    acc: dict[str, list[np.ndarray]] = {"pitch": [], "yaw": []}
    times: list[np.ndarray] = []
    for a, b in runs:
        t = log.t[a:b]
        first = int(np.searchsorted(t, log.t[0] + skip_s))
        if b - a - first < 2 * n:
            continue
        sl = slice(a + first, b)
        th_raw, ps_raw = log.theta[sl], log.psi[sl]
        big = len(th_raw)
        # point values at the centres of the SG windows (raw samples half .. big-1-half), m of them
        th, thd, psd = _conv(th_raw, h0), _conv(th_raw, h1), _conv(ps_raw, h1)
        m = len(th)
        sn, cs = np.sin(th), np.cos(th)

        def centred(sig: np.ndarray, shift: int, big: int = big) -> np.ndarray:
            return sig[half + shift:big - half + shift]

        # what D2 sees: the held volts over [t_(k-1), t_(k+1)] and the central-difference rates
        vp = 0.5 * (centred(log.v_p[sl], -1) + centred(log.v_p[sl], 0))
        vy = 0.5 * (centred(log.v_y[sl], -1) + centred(log.v_y[sl], 0))
        thd_c = (centred(th_raw, 1) - centred(th_raw, -1)) / (2 * period)
        psd_c = (centred(ps_raw, 1) - centred(ps_raw, -1)) / (2 * period)
        point.append({
            "pitch.B_p": -thd_c, "pitch.mgl": -cs, "pitch.ml2": -psd * psd * sn * cs,
            "pitch.K_pp": vp, "pitch.K_py": vy,
            "yaw.B_y": -psd_c, "yaw.ml2": 2.0 * psd * thd * sn * cs, "yaw.K_yp": vp, "yaw.K_yy": vy,
            "cos2": cs * cs,
        })
        # K's valid output j is centred on column j + half - 1 = raw sample j + 2 half - 1; h2's valid
        # output j on raw sample j + half: drop half - 1 values of h2's output at each end
        trim = half - 1
        for axis, raw in (("pitch", th_raw), ("yaw", ps_raw)):
            h = _conv(raw, h2)
            acc[axis].append(h[trim:len(h) - trim])
        tc = t[first + half:first + half + m]
        times.append(_conv(tc, np.full(len(k), 1.0 / len(k))))
    if not point:
        raise IdentifyError(f"{log.source}: no uniformly sampled run of {2 * n} samples (twice the SG window) "
                            f"after skipping {skip_s:g} s")
    return Columns(point, {ax: np.concatenate(v)[::DECIMATE] for ax, v in acc.items()},
                   np.concatenate(times)[::DECIMATE], k, n)


def newey_west(a: np.ndarray, e: np.ndarray, lag: int) -> np.ndarray:
    """Newey-West covariance of least-squares coefficients.

    Parameters
    ----------
    a : ndarray, shape (M, k)
        Regressor.
    e : ndarray, shape (M,)
        Residuals.
    lag : int
        Bartlett lag L.

    Returns
    -------
    ndarray, shape (k, k)
        (A'A)^-1 S (A'A)^-1, ``S = sum over |l| <= L of (1 - |l|/(L+1)) Gamma_l``.
    """
    g = a * e[:, None]
    s = g.T @ g
    for ell in range(1, lag + 1):
        w = 1.0 - ell / (lag + 1.0)
        gam = g[ell:].T @ g[:-ell]
        s += w * (gam + gam.T)
    inv = np.linalg.inv(a.T @ a)
    return inv @ s @ inv


def _excitation(a: np.ndarray, names: Sequence[str], axis: str) -> tuple[float, int]:
    """Condition number and rank of a column-scaled regressor; refuse a poorly excited one.

    Parameters
    ----------
    a : ndarray, shape (M, k)
        Regressor (or Jacobian).
    names : sequence of str
        Column names, k of them.
    axis : str
        For messages.

    Returns
    -------
    cond : float
        Condition number after scaling each column to unit RMS.
    rank : int
        Numerical rank.

    Raises
    ------
    IdentifyError
        A zero column, rank < k or a condition number above :data:`COND_MAX`.
    """
    scale = np.sqrt(np.mean(a * a, axis=0))
    if not np.all(scale > 0):
        dead = [n for n, sc in zip(names, scale, strict=True) if not sc > 0]
        raise IdentifyError(f"not enough excitation: {axis} regressor column {', '.join(dead)} is zero")
    sv = np.linalg.svd(a / scale, compute_uv=False)
    rank = int(np.sum(sv > RANK_TOL * sv[0]))
    cond = float(sv[0] / sv[-1]) if sv[-1] > 0 else math.inf
    if rank < len(names) or cond > COND_MAX:
        raise IdentifyError(f"not enough excitation: {axis} regressor condition number {cond:.3g} "
                            f"(rank {rank} of {len(names)}; accepted up to {COND_MAX:.0e}); "
                            "use an exciting reference such as scenarios/identify.json")
    return cond, rank


def fit_linear(cols: Columns, axis: str, names: Sequence[str], lag: int) -> AxisFit:
    """Least squares of one axis: K h2 angle = sum_j beta_j K col_j.

    Parameters
    ----------
    cols : Columns
        The regression.
    axis : str
        ``"pitch"`` or ``"yaw"``.
    names : sequence of str
        Coefficient names, k of them.
    lag : int
        Newey-West lag (filtered rows).

    Returns
    -------
    AxisFit
        The fit.
    """
    a = np.column_stack([cols.filtered(f"{axis}.{n}") for n in names])
    y = cols.accel[axis]
    cond, rank = _excitation(a, names, axis)
    beta, *_ = np.linalg.lstsq(a, y, rcond=None)
    pred = a @ beta
    return AxisFit(tuple(names), beta, newey_west(a, y - pred, lag), cond, rank, y, pred, cols.t)


def fit_yaw_lagrangian(cols: Columns, lag: int) -> AxisFit:
    """Yaw with the Lagrangian inertia J_y + ml2 cos^2 theta, by variable projection.

    psi_ddot = [ -B_y psi_dot + 2 ml2 psi_dot theta_dot sin cos + K_yp V_p + K_yy V_y ] / (J_y (1 + r cos^2)),
    r = ml2 / J_y: for a fixed r the coefficients (B_y, K_yp, K_yy) / J_y are linear (each column divided
    by 1 + r cos^2 before K); r minimises the residual (bounded scalar search), the measured acceleration
    stays on the left (no errors in the regressor). Covariance: Newey-West on the full Jacobian.

    Parameters
    ----------
    cols : Columns
        The regression.
    lag : int
        Newey-West lag.

    Returns
    -------
    AxisFit
        Coefficients in the layout of :data:`YAW` (``ml2`` entry = r).
    """
    from scipy.optimize import minimize_scalar

    names = YAW[1]
    lin = [n for n in names if n != "ml2"]
    y = cols.accel["yaw"]

    def solve(r: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        a = np.column_stack([cols.filtered(f"yaw.{n}", r=r) for n in lin])
        cor = cols.filtered("yaw.ml2", r=r)
        beta, *_ = np.linalg.lstsq(a, y - r * cor, rcond=None)
        return beta, a, a @ beta + r * cor

    def cost(r: float) -> float:
        return float(np.sum((y - solve(r)[2]) ** 2))

    # ml2 / J_y: between 0 and 20 (the set's value is about 1.1)
    opt = minimize_scalar(cost, bounds=(0.0, 20.0), method="bounded", options={"xatol": 1e-7})
    r = float(opt.x)
    beta_lin, a, pred = solve(r)
    # d pred / d r = K[cor / (1 + r c2)] - sum_j b_j K[col_j c2 / (1 + r c2)^2] - r K[cor c2 / (1 + r c2)^2]
    d_r = cols.filtered("yaw.ml2", r=r) - r * cols.filtered("yaw.ml2", "cos2", 2.0, r)
    for j, n in enumerate(lin):
        d_r = d_r - beta_lin[j] * cols.filtered(f"yaw.{n}", "cos2", 2.0, r)
    jac = {n: a[:, j] for j, n in enumerate(lin)} | {"ml2": d_r}
    jm = np.column_stack([jac[n] for n in names])
    cond, rank = _excitation(jm, names, "yaw")
    beta = np.array([r if n == "ml2" else beta_lin[lin.index(n)] for n in names])
    return AxisFit(tuple(names), beta, newey_west(jm, y - pred, lag), cond, rank, y, pred, cols.t)


# ---------------------------------------------------------------- physics --

def _physical(fit: AxisFit, inertia: str, hold: str, value: float) -> tuple[dict[str, float], np.ndarray]:
    """Physical parameters of an axis from its coefficients with one held, and their covariance.

    Returns
    -------
    values : dict of str to float
        ``inertia`` and every coefficient name, k + 1 of them (order: inertia, names).
    cov : ndarray, shape (k + 1, k + 1)
        Delta-method covariance in that order.
    """
    b = fit.beta
    k = len(b)
    grad_j = np.zeros(k)
    if hold == inertia:
        jt = value
    else:
        h = fit.names.index(hold)
        if b[h] == 0:
            raise IdentifyError(f"the held {hold} has a zero coefficient: cannot fix the scale")
        jt = value / b[h]
        grad_j[h] = -value / b[h] ** 2
    jac = np.zeros((k + 1, k))
    jac[0] = grad_j
    for j in range(k):
        jac[1 + j] = b[j] * grad_j
        jac[1 + j, j] += jt
    vals = {inertia: jt} | {n: jt * b[j] for j, n in enumerate(fit.names)}
    return vals, jac @ fit.cov @ jac.T


def hold_values(holds: Sequence[str], plant: dict[str, float]) -> dict[str, dict[str, tuple[str, float]]]:
    """Parse ``--hold`` items: ``NAME`` (value from the set) or ``NAME=VALUE``; one per axis.

    Parameters
    ----------
    holds : sequence of str
        Items; an axis without one takes its default (:data:`DEFAULT_HOLD`).
    plant : dict of str to float
        The scenario's plant values (PLANT_PARAMS names).

    Returns
    -------
    dict
        ``{"pitch": (name, value), "yaw": (name, value)}`` under key ``"hold"`` and each item's origin
        under ``"origin"``.
    """
    combo = {"Jt_p": plant["J_p"] + plant["m_h"] * plant["l_cm"] ** 2,
             "mgl": plant["m_h"] * plant["g"] * plant["l_cm"], "ml2": plant["m_h"] * plant["l_cm"] ** 2}
    known = plant | combo
    chosen: dict[str, tuple[str, float]] = {}
    origin: dict[str, tuple[str, float]] = {}
    for item in holds:
        name, _, val = item.partition("=")
        name = name.strip()
        axes = [ax for ax, names in HOLDABLE.items() if name in names]
        if not axes:
            raise IdentifyError(f"--hold {item}: {name!r} is not a coefficient of either axis "
                                f"(pitch: {', '.join(HOLDABLE['pitch'])}; yaw: {', '.join(HOLDABLE['yaw'])})")
        if len(axes) > 1:
            raise IdentifyError(f"--hold {item}: {name} is seen by both axes; hold one coefficient of each")
        ax = axes[0]
        if ax in chosen:
            raise IdentifyError(f"--hold {item}: the {ax} axis already holds {chosen[ax][0]} (one per axis)")
        try:
            v = float(val) if val else float(known[name])
        except ValueError:
            raise IdentifyError(f"--hold {item}: {val!r} is not a number") from None
        if not math.isfinite(v) or v == 0:
            raise IdentifyError(f"--hold {item}: the held value must be finite and nonzero")
        chosen[ax] = (name, v)
        origin[ax] = ("given", v) if val else ("set", v)
    for default in DEFAULT_HOLD:
        ax = next(a for a, names in HOLDABLE.items() if default in names)
        if ax not in chosen:
            chosen[ax] = (default, float(known[default]))
            origin[ax] = ("set", float(known[default]))
    return {"hold": chosen, "origin": origin}


def identify(log: Log, plant: dict[str, float], holds: Sequence[str] = (), window_s: float = SG_WINDOW_S,
             skip_s: float = SKIP_S, yaw_inertia: str = "seed", set_name: str = "the set") -> Result:
    """Identify the plant's parameters from a log.

    Parameters
    ----------
    log : Log
        Measured angles and volts.
    plant : dict of str to float
        The scenario's plant values: the held parameters, g, and l_cm when ml2 is not resolved.
    holds : sequence of str
        ``--hold`` items (see :func:`hold_values`).
    window_s, skip_s : float
        Savitzky-Golay window and seconds skipped (s).
    yaw_inertia : str
        ``"seed"`` or ``"lagrangian"``.
    set_name : str
        The parameter set's name, for the sources.

    Returns
    -------
    Result
        Values, standard errors and sources of Jt_p, mgl, ml2 and every PLANT_PARAMS name.
    """
    hv = hold_values(holds, plant)
    if yaw_inertia not in signals.YAW_INERTIA_MODELS:
        raise IdentifyError(f"yaw inertia {yaw_inertia!r}: expected one of {', '.join(signals.YAW_INERTIA_MODELS)}")
    log, filled = fill_gaps(log)
    cols = regression_columns(log, window_s, skip_s)
    lag = max(1, 2 * cols.window // DECIMATE)
    yaw_fit = fit_yaw_lagrangian(cols, lag) if yaw_inertia == "lagrangian" else fit_linear(cols, "yaw", YAW[1], lag)
    fits = {"pitch": fit_linear(cols, "pitch", PITCH[1], lag), "yaw": yaw_fit}
    per_axis: dict[str, tuple[dict[str, float], np.ndarray]] = {}
    for ax, (inertia, _) in (("pitch", PITCH), ("yaw", YAW)):
        name, val = hv["hold"][ax]
        per_axis[ax] = _physical(fits[ax], inertia, name, val)
    values: dict[str, float] = {}
    stderr: dict[str, float] = {}
    sources: dict[str, str] = {}
    src = f"identified from {log.source}"
    for ax, (vals, cov) in per_axis.items():
        hold_name = hv["hold"][ax][0]
        origin = hv["origin"][ax][0]
        for i, (n, v) in enumerate(vals.items()):
            if n == "ml2":
                continue
            values[n] = v
            stderr[n] = 0.0 if n == hold_name else float(math.sqrt(max(cov[i, i], 0.0)))
            if n == hold_name:
                sources[n] = f"held ({'given on the command line' if origin == 'given' else set_name})"
            else:
                sources[n] = f"{src} ({ax} axis, least squares on (5.9)-(5.10), {hold_name} held)"
    # ml2: both axes see it; inverse-variance combination
    est = []
    for ax, (vals, cov) in per_axis.items():
        i = list(vals).index("ml2")
        est.append((ax, vals["ml2"], math.sqrt(max(cov[i, i], 0.0))))
    w = [1.0 / se**2 if se > 0 else 0.0 for _, _, se in est]
    ml2 = sum(wi * v for wi, (_, v, _) in zip(w, est, strict=True)) / sum(w)
    ml2_se = 1.0 / math.sqrt(sum(w))
    values["ml2"], stderr["ml2"] = ml2, ml2_se
    sources["ml2"] = (f"{src} (inverse-variance mean of pitch {est[0][1]:.5g} +- {est[0][2]:.2g} "
                      f"and yaw {est[1][1]:.5g} +- {est[1][2]:.2g})")
    # derived physical parameters (g held)
    g = plant["g"]
    values["g"], stderr["g"], sources["g"] = g, 0.0, f"held ({set_name})"
    mgl, mgl_se = values["mgl"], stderr["mgl"]
    jt, jt_se = values["Jt_p"], stderr["Jt_p"]
    resolved = ml2 > 0 and ml2_se <= ML2_RESOLVED * ml2
    if resolved:
        lcm = g * ml2 / mgl
        lcm_se = lcm * math.hypot(ml2_se / ml2, mgl_se / mgl)
        mh = mgl**2 / (g * g * ml2)
        mh_se = mh * math.hypot(2 * mgl_se / mgl, ml2_se / ml2)
        jp = jt - ml2
        # J_t and ml2 of the pitch fit are correlated; the combined ml2 mostly is not: take them independent
        jp_se = math.hypot(jt_se, ml2_se)
        how = f"{src} (derived: l_cm = g ml2 / mgl, m_h = mgl^2 / (g^2 ml2), J_p = Jt_p - ml2)"
        values |= {"l_cm": lcm, "m_h": mh, "J_p": jp}
        stderr |= {"l_cm": lcm_se, "m_h": mh_se, "J_p": jp_se}
        sources |= {"l_cm": how, "m_h": how, "J_p": how}
    else:
        lcm = plant["l_cm"]
        mh = mgl / (g * lcm)
        ml2_used = mh * lcm**2
        values |= {"l_cm": lcm, "m_h": mh, "J_p": jt - ml2_used}
        stderr |= {"l_cm": 0.0, "m_h": mgl_se / (g * lcm), "J_p": math.hypot(jt_se, mgl_se * lcm / g)}
        how = (f"{src} (ml2 not resolved, relative standard error {ml2_se / abs(ml2):.2g} > {ML2_RESOLVED:g}: "
               "l_cm held, m_h = mgl / (g l_cm), J_p = Jt_p - m_h l_cm^2)")
        sources |= {"l_cm": f"held ({set_name}; ml2 not resolved)", "m_h": how, "J_p": how}
    period, _ = segments(log.t)
    info = {
        "log": log.source, "rows": int(len(log.t)), "sample_rate_hz": 1.0 / period,
        "savgol": {"window_s": window_s, "window_samples": _window(window_s, period), "order": SG_ORDER,
                   "parallel_filter": "K with h2 = K * D2 applied to every column", "decimate": DECIMATE},
        "skip_s": skip_s, "yaw_inertia": yaw_inertia,
        "hold": {ax: {"name": n, "value": v, "from": hv["origin"][ax][0]} for ax, (n, v) in hv["hold"].items()},
        "condition_number": {ax: f.cond for ax, f in fits.items()},
        "rms_residual_rad_s2": {ax: float(np.sqrt(np.mean((f.accel - f.pred) ** 2))) for ax, f in fits.items()},
        "rms_accel_rad_s2": {ax: float(np.sqrt(np.mean(f.accel**2))) for ax, f in fits.items()},
        "ml2_resolved": bool(resolved), "samples_filled": filled, "newey_west_lag": lag,
        "rows_fitted": int(len(fits["pitch"].t)),
    }
    return Result(values, stderr, sources, fits, info)


# ---------------------------------------------------------------- outputs --

def overrides(res: Result, set_name: str) -> dict[str, Any]:
    """The ``plant`` section of a scenario with the identified values as ``plant.<name>`` overrides.

    Parameters
    ----------
    res : Result
        Identification result.
    set_name : str
        ``plant.parameter_set`` the overrides apply to.

    Returns
    -------
    dict
        ``{"parameter_set": set_name, <name>: value, ...}`` over PLANT_PARAMS, 6 significant digits.
    """
    return {"parameter_set": set_name} | {n: float(f"{res.values[n]:.6g}") for n in params.PLANT_PARAM_NAMES}


def parameter_file(res: Result, set_name: str, yaw_inertia: str) -> dict[str, Any]:
    """The parameter file (format :data:`models.params.PARAMETER_FILE_FORMAT`, the one a scenario names).

    ``parameters`` holds value, unit, source, standard error and meaning of every PLANT_PARAMS name
    (what both scenario readers read, ``plant.parameter_file``); ``identification`` what the fit
    measured besides (Jt_p, mgl, ml2, the method, the same values as ``plant.<name>`` overrides),
    which the readers do not read.

    Parameters
    ----------
    res : Result
        Identification result.
    set_name, yaw_inertia : str
        The scenario's ``plant.parameter_set`` and ``plant.yaw_inertia``.

    Returns
    -------
    dict
        JSON-ready.
    """
    def entry(n: str) -> dict[str, Any]:
        return {"value": res.values[n], "unit": UNITS[n], "std_error": res.stderr[n], "doc": DOCS[n],
                "source": res.sources[n]}

    return {
        "format": params.PARAMETER_FILE_FORMAT,
        "name": f"identified from {res.info['log']}",
        "parameters": {n: entry(n) for n in params.PLANT_PARAM_NAMES},
        "identification": {
            "derived": {n: entry(n) for n in ("Jt_p", "mgl", "ml2")},
            "plant": overrides(res, set_name) | {"yaw_inertia": yaw_inertia},
            "method": res.info,
        },
    }


def plot(res: Result, path: str | Path) -> None:
    """Measured vs predicted accelerations of both axes (PNG).

    Parameters
    ----------
    res : Result
        Identification result.
    path : str or Path
        The PNG file.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(12, 6.5), gridspec_kw={"width_ratios": [3, 1]})
    for row, (ax_name, sym) in enumerate((("pitch", "theta"), ("yaw", "psi"))):
        f = res.fits[ax_name]
        ax = axes[row][0]
        ax.plot(f.t, f.accel, lw=0.8, label=f"measured (SG, parallel-filtered) d2{sym}/dt2")
        ax.plot(f.t, f.pred, lw=0.8, ls="--", label="predicted, identified model")
        ax.plot(f.t, f.accel - f.pred, lw=0.6, color="0.5", label="residual")
        ax.set_ylabel(f"{ax_name} accel (rad/s^2)")
        ax.set_title(f"{ax_name}: condition number {f.cond:.3g}, rms residual "
                     f"{res.info['rms_residual_rad_s2'][ax_name]:.3g} of {res.info['rms_accel_rad_s2'][ax_name]:.3g}",
                     fontsize=9)
        ax.legend(fontsize=7, loc="upper right")
        sc = axes[row][1]
        sc.plot(f.accel, f.pred, ",", alpha=0.5)
        lo, hi = float(np.min(f.accel)), float(np.max(f.accel))
        sc.plot([lo, hi], [lo, hi], "k-", lw=0.6)
        sc.set_xlabel("measured")
        sc.set_ylabel("predicted")
    axes[1][0].set_xlabel("t (s)")
    fig.suptitle(f"identification from {res.info['log']}", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def summary(res: Result, truth: dict[str, float] | None = None) -> str:
    """A table of the identified values with standard errors (and errors against ``truth`` if given).

    Parameters
    ----------
    res : Result
        Identification result.
    truth : dict of str to float, optional
        Values to compare with.

    Returns
    -------
    str
        Lines of text.
    """
    lines = [f"condition number: pitch {res.info['condition_number']['pitch']:.3g}, "
             f"yaw {res.info['condition_number']['yaw']:.3g}"]
    for n in ("Jt_p", "mgl", "ml2", "B_p", "K_pp", "K_py", "J_y", "B_y", "K_yp", "K_yy", "J_p", "m_h", "l_cm"):
        v, se = res.values[n], res.stderr[n]
        rel = f"{100 * se / abs(v):6.2f} %" if v else "   -"
        line = f"  {n:5s} = {v:11.6g} {UNITS[n]:10s} se {se:9.3g} ({rel})"
        if truth is not None and n in truth:
            line += f"  true {truth[n]:.6g}: error {100 * (v - truth[n]) / truth[n]:+7.2f} %"
        if se == 0.0:
            line += "  [held]"
        lines.append(line)
    return "\n".join(lines)


def run(log_path: str | Path, scenario: str | Path, holds: Sequence[str] = (), out: str | Path | None = None,
        figure: str | Path | None = None, window_s: float = SG_WINDOW_S, skip_s: float = SKIP_S) -> Result:
    """Identify from a log with a scenario's encoder configuration and parameter set; write the outputs.

    Parameters
    ----------
    log_path : str or Path
        The rig log.
    scenario : str or Path
        Scenario: ``rig.enc_*``, ``rig.theta_rest_deg``, ``plant.yaw_inertia`` and the held values.
    holds : sequence of str
        ``--hold`` items.
    out : str or Path, optional
        Parameter file (JSON) to write.
    figure : str or Path, optional
        PNG to write.
    window_s, skip_s : float
        Savitzky-Golay window and seconds skipped (s).

    Returns
    -------
    Result
        The identification.
    """
    from heli_ptc.models import scenario as S

    try:
        vec = S.load_vectors(scenario)
    except S.ScenarioError as e:
        raise IdentifyError(f"{scenario}: {e}") from None
    plant = {n: float(vec.pp[signals.PP.index(n)]) for n in params.PLANT_PARAM_NAMES}
    set_name = str(vec.values["plant.parameter_set"])
    yaw = str(vec.values["plant.yaw_inertia"])
    log = read_rig_log(log_path, vec.values)
    res = identify(log, plant, holds, window_s, skip_s, yaw, f"parameter set {set_name!r}")
    res.info["parameter_set"] = set_name
    if out is not None:
        Path(out).write_text(json.dumps(parameter_file(res, set_name, yaw), indent=1) + "\n")
    if figure is not None:
        plot(res, figure)
    return res
