"""The rig's model-based state estimator: a steady-state Kalman filter (KF6), written once.

State x_hat = [theta, theta_dot, psi, psi_dot, d_p, d_y] (:data:`models.signals.XH`):
the plant state and one acceleration disturbance per axis (a random walk that
absorbs model error: friction, gravity offset, inertia mismatch). Measured:
the two encoder angles y = [theta, psi] (:data:`models.signals.YM`).

Model (prediction): the nominal plant (5.9)-(5.10) (:func:`models.plant.rhs`,
which applies the amplifier clip) with d added to theta_ddot, psi_ddot,
d_dot = 0, driven by the clipped volts actually written, integrated by RK4
over the period in ``estimator.substeps`` equal sub-steps (:func:`predict_substep`
is one of them; the C and :func:`predict` loop it).

Correction: x_post = x_prior + L (y - C x_prior) with a constant gain L
(:func:`correct`), C picking the two angles.

Gain: the steady-state (filter-form) Kalman gain of the model linearised at
theta = 0, zero rates, zero volts (:func:`linearise`, by the backend's own
differentiation of :func:`model_rhs`), discretised with a zero-order hold at
the sample period T; process noise from white acceleration noise of density
``q_a`` on theta_ddot and psi_ddot and a disturbance random walk of density
``q_d`` on d_p, d_y, discretised by Van Loan's method (:func:`discretise`);
measurement noise R = diag(q_p^2/12, q_y^2/12) with q = 2 pi/counts
(uniform quantisation, :func:`measurement_noise`). The gain is the fixed
point of the Riccati iteration :func:`riccati_step`, iterated from P = 0 by
:func:`steady_gain` (Python) and ``heli_kf_gain`` (C, harness/src/estimator.c)
in the same way: both call the same generated step (bit-identical to CasADi,
tests/test_pointwise.py) and stop at the first iteration whose ``converged``
output is 1, so they give the same L bit for bit.

Innovation allowance for model error (the SAFETY stop's bound, harness/src/estimator.c): a relative
error rho of the model's input acceleration (K/J off by rho) makes the innovation follow, to first
order, rho times the innovation of the estimator's own linearised error dynamics driven by the
changes of the input acceleration B_acc V of the written volts (:func:`input_gain`,
:func:`mismatch_step`; the disturbance states absorb a constant error, so only changes of the volts
count). The stop's bound per axis is ``estimator.innov_limit_counts`` counts plus
``estimator.innov_model_error`` times the magnitude of that innovation: the detector tolerates
that much model error in the start-up and reference transients, and keeps its fixed bound in
steady tracking (where the mismatch innovation decays to zero), so an encoder jump, a stuck or a
wrong-signed encoder still stop it.

Convergence criterion: ``delta = max_ij |P'_ij - P_ij| / sqrt(P'_ii P'_jj)``
(the change of the prior covariance in units of the standard deviations,
scale-free) at most :data:`GAIN_TOL`; at most :data:`GAIN_MAX_ITER`
iterations, else the gain is refused. From P = 0 the iteration increases
monotonically to the stabilising solution; with a contraction rate rho of
the iteration the remaining relative error is about GAIN_TOL rho/(1 - rho).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

from heli_ptc.models import closedloop, plant, signals
from heli_ptc.models.backend import Backend, Expr

#: Stop the Riccati iteration when the covariance changes by at most this (in standard deviations).
GAIN_TOL = 1e-12
#: Refuse the gain if the Riccati iteration has not converged after this many steps.
GAIN_MAX_ITER = 2_000_000
#: Van Loan matrix exponential: exp(M) = (Taylor_{VANLOAN_TERMS}(M / 2^s))^(2^s), s = VANLOAN_SQUARINGS.
#: Valid (truncation below 1e-17 relative) while ``|A| T <= 4``: ``|A| <= 10.3`` 1/s for both parameter sets
#: of models/params.py and T <= 0.1 s (rig.sample_rate_hz >= 10) give ``|A| T <= 1.03``. Few squarings,
#: because each one doubles the relative rounding error of the result.
VANLOAN_SQUARINGS = 3
VANLOAN_TERMS = 14
#: Largest ``estimator.substeps`` (the sampled map masks sub-steps beyond the configured number).
MAX_SUBSTEPS = 4

NX = signals.XH.size
#: The measured slots of XH, in YM order.
MEASURED: tuple[tuple[str, str], ...] = (("theta", "theta"), ("psi", "psi"))
#: Disturbance slot of XH and the acceleration slot of Z it adds to.
DISTURBANCES: tuple[tuple[str, str], ...] = (("d_p", "theta_dot"), ("d_y", "psi_dot"))


def model_rhs(b: Backend, xh: Expr, v: Expr, pp: Expr) -> list[Expr]:
    """The estimator's model: d x_hat/dt.

    Parameters
    ----------
    b : Backend
        Symbolic backend.
    xh : Expr
        Estimator state XH, shape (6,).
    v : Expr
        Motor volts (the clipped volts written), shape (2,).
    pp : Expr
        Plant parameters PP of the model (the scenario's nominal values).

    Returns
    -------
    list of Expr
        d x_hat/dt, shape (6,): the plant rhs plus d on the accelerations, d_dot = 0.
    """
    z = signals.XH.pick(xh, *signals.Z.names)
    f = dict(zip(signals.Z.names, plant.rhs(b, z, v, pp), strict=True))
    for d_name, acc in DISTURBANCES:
        f[acc] = f[acc] + signals.XH.pick(xh, d_name)[0]
    return signals.XH.pack(f | {d_name: 0.0 for d_name, _ in DISTURBANCES})


def predict_substep(b: Backend, xh: Expr, v: Expr, pp: Expr, h: Expr) -> list[Expr]:
    """One RK4 sub-step of length h of the model with the volts held.

    Parameters
    ----------
    b : Backend
        Symbolic backend.
    xh : Expr
        XH at the start, shape (6,).
    v : Expr
        Clipped volts written for the period, shape (2,).
    pp : Expr
        Plant parameters PP.
    h : Expr
        Sub-step (s): T / ``estimator.substeps``.

    Returns
    -------
    list of Expr
        XH after h.
    """
    return list(closedloop.rk4(lambda _t, x: model_rhs(b, x, v, pp), 0, h, xh))


def predict(b: Backend, xh: Expr, v: Expr, pp: Expr, T: Expr, substeps: int) -> list[Expr]:
    """The prior of the next period: ``substeps`` sub-steps of T/substeps (as the C loops them)."""
    h = T / substeps
    x = list(xh)
    for _ in range(substeps):
        x = predict_substep(b, x, v, pp, h)
    return x


def correct(xprior: Expr, y: Expr, gain: Expr) -> tuple[list[Expr], list[Expr]]:
    """The measurement update x_post = x_prior + L (y - C x_prior).

    Parameters
    ----------
    xprior : Expr
        Prior XH, shape (6,).
    y : Expr
        Measured angles YM, shape (2,) (rad).
    gain : Expr
        L in the layout :data:`models.signals.KL`, shape (12,).

    Returns
    -------
    xpost : list of Expr
        Posterior XH.
    innov : list of Expr
        Innovation y - C x_prior (YM layout), rad.
    """
    innov = [signals.YM.pick(y, m)[0] - signals.XH.pick(xprior, s)[0] for m, s in MEASURED]
    xpost = []
    for name in signals.XH.names:
        acc = signals.XH.pick(xprior, name)[0]
        for j, (m, _) in enumerate(MEASURED):
            acc = acc + signals.KL.pick(gain, kl_slot(name, m))[0] * innov[j]
        xpost.append(acc)
    return xpost, innov


def input_gain(b: Backend, pp: Expr) -> list[Expr]:
    """B_acc = d (theta_ddot, psi_ddot) / d v of the model at the linearisation point, column-major 2x2.

    Parameters
    ----------
    b : Backend
        Symbolic backend.
    pp : Expr
        Plant parameters PP of the model.

    Returns
    -------
    list of Expr
        ``[d theta_ddot/d v_p, d psi_ddot/d v_p, d theta_ddot/d v_y, d psi_ddot/d v_y]`` (rad/s^2/V), at theta = 0,
        zero rates, zero volts (as :func:`linearise`).
    """
    x = b.sym("xlin", NX)
    u = b.sym("vlin", signals.V.size)
    xs, us = [x[i] for i in range(NX)], [u[j] for j in range(signals.V.size)]
    f = model_rhs(b, xs, us, pp)
    at = [(xs[i], 0.0) for i in range(NX)] + [(us[j], 0.0) for j in range(signals.V.size)]
    rows = [signals.XH.index(acc) for _, acc in DISTURBANCES]
    return [b.subs(b.diff(f[i], us[j]), at) for j in range(signals.V.size) for i in rows]


def mismatch_step(w: Expr, v: Expr, v_prev: Expr, ad: Expr, gain: Expr, bacc: Expr) -> list[Expr]:
    """One period of the prior error a unit relative error of the input acceleration causes (linearised).

    The true plant's extra acceleration over period k is rho B_acc V_k; it is a step of the true
    disturbance by rho B_acc (V_k - V_{k-1}) at the start of the period, so the estimator's prior
    error e (per unit rho) obeys ``e_{k+1} = A_d ((I - L C) e_k + E_d B_acc (V_k - V_{k-1}))``, E_d
    putting the two accelerations on d_p, d_y; its innovation is C e (the angles of e).

    Parameters
    ----------
    w : Expr
        e_k (XH layout), shape (6,): 0 at rest before the first write.
    v, v_prev : Expr
        Volts written at period k and at k - 1 (0 before the first), shape (2,).
    ad : Expr
        A_d (``heli_kf_setup``), 6x6 column-major.
    gain : Expr
        L (layout :data:`models.signals.KL`).
    bacc : Expr
        B_acc (:func:`input_gain`), 2x2 column-major.

    Returns
    -------
    list of Expr
        e_{k+1}, shape (6,).
    """
    post, _ = correct(w, [0.0] * signals.YM.size, gain)  # (I - L C) w: the correction with y = 0
    dv = [v[j] - v_prev[j] for j in range(signals.V.size)]
    for i, (d_name, _) in enumerate(DISTURBANCES):
        k = signals.XH.index(d_name)
        post[k] = post[k] + _sum([bacc[j * len(DISTURBANCES) + i] * dv[j] for j in range(signals.V.size)])
    adm = unflat(ad)
    return [_sum([adm[i][j] * post[j] for j in range(NX)]) for i in range(NX)]


def kl_slot(state: str, measured: str) -> str:
    """Name of the slot of :data:`models.signals.KL` holding L[state, measured]."""
    return f"{state}_by_{measured}"


def measurement_noise(counts_p: Expr, counts_y: Expr) -> list[Expr]:
    """R = [q_p^2/12, q_y^2/12] (rad^2), q = 2 pi/counts: uniform quantisation of one count."""
    qp = 2.0 * math.pi / counts_p
    qy = 2.0 * math.pi / counts_y
    return [qp * qp / 12.0, qy * qy / 12.0]


def linearise(b: Backend, pp: Expr) -> list[list[Expr]]:
    """A = d model_rhs / d x_hat at theta = 0, zero rates and volts, d = 0 (row-major, 6x6).

    By the backend's differentiation of :func:`model_rhs`; psi does not enter the model.
    """
    x = b.sym("xlin", NX)
    xs = [x[i] for i in range(NX)]
    f = model_rhs(b, xs, [0.0, 0.0], pp)
    at = [(xs[i], 0.0) for i in range(NX)]
    return [[b.subs(b.diff(f[i], xs[j]), at) if not _is_zero(f[i]) else 0.0 for j in range(NX)]
            for i in range(NX)]


def _is_zero(e: Expr) -> bool:
    return isinstance(e, int | float) and e == 0


def _mm(a: list[list[Expr]], c: list[list[Expr]]) -> list[list[Expr]]:
    n, m, p = len(a), len(c), len(c[0])
    return [[_sum([a[i][k] * c[k][j] for k in range(m)]) for j in range(p)] for i in range(n)]


def _sum(terms: list[Expr]) -> Expr:
    acc = terms[0]
    for t in terms[1:]:
        acc = acc + t
    return acc


def _tr(a: list[list[Expr]]) -> list[list[Expr]]:
    return [list(r) for r in zip(*a, strict=True)]


def expm(m: list[list[Expr]]) -> list[list[Expr]]:
    """exp(M) by a fixed scaling and squaring: Taylor of :data:`VANLOAN_TERMS` terms of M/2^s, squared s times.

    Fixed so that it is one expression (no data-dependent branching); accurate to
    double precision while the A-blocks of M have norm <= 4 (see :data:`VANLOAN_SQUARINGS`).
    """
    n = len(m)
    scale = 1.0 / float(2 ** VANLOAN_SQUARINGS)
    ms = [[m[i][j] * scale for j in range(n)] for i in range(n)]
    eye = [[1.0 if i == j else 0.0 for j in range(n)] for i in range(n)]
    # Horner: I + M (I + M/2 (I + M/3 (...)))
    acc = eye
    for k in range(VANLOAN_TERMS, 0, -1):
        prod = _mm(ms, acc)
        acc = [[eye[i][j] + prod[i][j] / float(k) for j in range(n)] for i in range(n)]
    for _ in range(VANLOAN_SQUARINGS):
        acc = _mm(acc, acc)
    return acc


def discretise(b: Backend, pp: Expr, T: Expr, qa: Expr, qd: Expr) -> tuple[list[list[Expr]], list[list[Expr]]]:
    """A_d = exp(A T) and Q_d = int_0^T exp(A s) Q_c exp(A^T s) ds (Van Loan), row-major 6x6.

    Parameters
    ----------
    b : Backend
        Symbolic backend.
    pp : Expr
        Plant parameters PP of the model.
    T : Expr
        Sample period (s).
    qa : Expr
        White acceleration noise density on theta_ddot, psi_ddot ((rad/s^2)^2/Hz).
    qd : Expr
        Random-walk density of d_p, d_y ((rad/s^3)^2/Hz).

    Returns
    -------
    Ad, Qd : list of list of Expr
    """
    a = linearise(b, pp)
    n = NX
    qc = [[0.0] * n for _ in range(n)]
    for _, acc in DISTURBANCES:
        i = signals.XH.index(acc)
        qc[i][i] = qa
    for d_name, _ in DISTURBANCES:
        i = signals.XH.index(d_name)
        qc[i][i] = qd
    m = [[0.0] * (2 * n) for _ in range(2 * n)]
    for i in range(n):
        for j in range(n):
            m[i][j] = -a[i][j] * T
            m[i][n + j] = qc[i][j] * T
            m[n + i][n + j] = a[j][i] * T
    e = expm(m)
    ad = _tr([[e[n + i][n + j] for j in range(n)] for i in range(n)])
    q = _mm(ad, [[e[i][n + j] for j in range(n)] for i in range(n)])
    qd_ = [[0.5 * (q[i][j] + q[j][i]) for j in range(n)] for i in range(n)]
    return ad, qd_


def flat(m: list[list[Expr]]) -> list[Expr]:
    """Column-major flattening of a square matrix (the layout of the 6x6 ports)."""
    n = len(m)
    return [m[i][j] for j in range(n) for i in range(n)]


def unflat(v: Sequence[Expr] | Any, n: int = NX) -> list[list[Expr]]:
    """Inverse of :func:`flat`."""
    return [[v[j * n + i] for j in range(n)] for i in range(n)]


def riccati_step(b: Backend, p: Expr, ad: Expr, qd: Expr, r: Expr) -> tuple[list[Expr], list[Expr], Expr, Expr]:
    """One step of the Riccati iteration of the prior covariance, and the gain from P.

    S = C P C^T + R, L = P C^T S^-1, P' = A_d (I - L C) P A_d^T + Q_d (symmetrised).

    Parameters
    ----------
    b : Backend
        Symbolic backend.
    p, ad, qd : Expr
        P (prior covariance), A_d, Q_d: 6x6 column-major, shape (36,).
    r : Expr
        Measurement variances [R_theta, R_psi] (rad^2).

    Returns
    -------
    p_next : list of Expr
        P' (36,), column-major.
    gain : list of Expr
        L from P (layout :data:`models.signals.KL`).
    delta : Expr
        ``max_ij |P'_ij - P_ij| / sqrt(P'_ii P'_jj)``.
    converged : Expr
        1 if delta <= :data:`GAIN_TOL`, else 0.
    """
    n = NX
    pm, adm, qdm = unflat(p), unflat(ad), unflat(qd)
    mi = [signals.XH.index(s) for _, s in MEASURED]
    s00 = pm[mi[0]][mi[0]] + r[0]
    s01 = pm[mi[0]][mi[1]]
    s10 = pm[mi[1]][mi[0]]
    s11 = pm[mi[1]][mi[1]] + r[1]
    det = s00 * s11 - s01 * s10
    sinv = [[s11 / det, -s01 / det], [-s10 / det, s00 / det]]
    pct = [[pm[i][mi[j]] for j in range(2)] for i in range(n)]  # P C^T
    lg = _mm(pct, sinv)
    cp = [[pm[mi[k]][j] for j in range(n)] for k in range(2)]  # C P
    lcp = _mm(lg, cp)
    post = [[pm[i][j] - lcp[i][j] for j in range(n)] for i in range(n)]
    q = _mm(_mm(adm, post), _tr(adm))
    pn = [[0.5 * (q[i][j] + q[j][i]) + qdm[i][j] for j in range(n)] for i in range(n)]
    # comparisons, not fmin/fmax/fabs: C99 fmax(0.0, -0.0) may return either zero (the evaluators differ)
    delta: Expr = 0.0
    for i in range(n):
        for j in range(n):
            d = pn[i][j] - pm[i][j]
            e = b.if_else(b.lt(d, 0.0), -d, d) / b.pow(pn[i][i] * pn[j][j], 0.5)
            delta = b.if_else(b.lt(delta, e), e, delta)
    gain = {kl_slot(s, m): lg[signals.XH.index(s)][j] for s in signals.XH.names for j, (m, _) in enumerate(MEASURED)}
    converged = b.if_else(b.lt(GAIN_TOL, delta), 0.0, 1.0)
    return flat(pn), signals.KL.pack(gain), delta, converged


RiccatiFn = Callable[[Any, Any, Any, Any], Sequence[Any]]


def steady_gain(riccati: RiccatiFn, ad: Any, qd: Any, r: Any) -> tuple[Any, Any, int]:
    """Iterate a numeric Riccati step from P = 0 until it reports convergence (as heli_kf_gain in C).

    Parameters
    ----------
    riccati : callable
        ``(p, ad, qd, r) -> (p_next, gain, delta, converged)``: the generated
        ``heli_kf_riccati`` (CasADi Function or the compiled C through the loader).
    ad, qd, r : array_like
        Outputs of ``heli_kf_setup``.

    Returns
    -------
    gain : ndarray, shape (12,)
        L (layout KL) of the first iteration that reports convergence.
    p : ndarray, shape (36,)
        The prior covariance it was computed from.
    iterations : int
        Steps made.

    Raises
    ------
    ValueError
        If not converged after :data:`GAIN_MAX_ITER` steps, or non-finite.
    """
    import numpy as np

    p = np.zeros(NX * NX)
    for k in range(GAIN_MAX_ITER):
        pn, gain, delta, conv = (np.asarray(o, dtype=float).ravel() for o in riccati(p, ad, qd, r))
        if not (np.all(np.isfinite(pn)) and np.all(np.isfinite(gain))):
            raise ValueError(f"estimator gain: non-finite Riccati iterate at step {k + 1}")
        if conv[0] != 0.0:
            return gain, p, k + 1
        p = pn
    raise ValueError(f"estimator gain: the Riccati iteration did not converge in {GAIN_MAX_ITER} steps "
                     f"(delta {float(delta[0]):.3g} > {GAIN_TOL:g})")
