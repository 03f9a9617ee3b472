"""The sampled closed loop of the rig: one sample period as a discrete map.

On the rig the law runs at a sample period T: at t_k it sees the measured
state, the motor voltages are held over [t_k, t_k + T] (zero-order hold), the
plant evolves continuously (integrated here with :data:`N_SUB` RK4 sub-steps
of T/N_SUB), and the estimates are integrated by forward Euler over the
period (as ``heli_law_integrate`` in C); the law uses the model ``pp``, the plant
integrates the scenario's ``pp_true`` (= pp unless ``true_plant.*``). Sensing is selected at run time:

0. ideal: the law sees the exact state z(t_k);
1. filter: it sees the exact angles and the rates from the rig's velocity
   filter w_c^2 s/(s^2 + 2 zeta w_c s + w_c^2), Tustin-discretised at T as a
   transposed direct-form-II biquad (the realisation and coefficients of
   ``harness/src/rig/sensing.c``).

The map's state is S = [z (4), estimates (7), filter states (4: s1, s2 of
pitch, then of yaw)] (:data:`models.signals.S`). Encoder quantisation is not
part of this smooth map; the rig-realistic simulator adds it with the rig's
own sensing code.

With ``rig.estimator = "kalman"`` the rig runs the state estimator of
:mod:`heli_ptc.models.estimator` instead, and its sampled loop is a map of its
own (:func:`step_kalman`, state SK = [z (4), estimates (7), the estimator's
prior (6)], :data:`models.signals.SK`), in the order of one rig period
(harness/src/rig_step.c, heli_estimator.h): the exact angles of z(t_k)
correct the prior (constant gain L), the law runs on the posterior's plant
part, the clipped volts are held over the period on the plant (the scenario's
``pp_true``, the simulated or real plant) and drive the estimator's
prediction (its model ``pp``, ``estimator.substeps`` RK4 sub-steps), the
estimates take their Euler step. What the smooth map leaves out, besides the
encoder quantisation: the DAC's rounding of the written volts (the rig's
prediction uses the volts after the cable/DAC path).

A one-sample computation delay (``rig.delay_samples = 1``, ``heli_sim --delay 1``:
the volts the law computes at t_k are written at t_{k+1}) has maps of its own,
:func:`step_delayed` (state SD = [S, held volts]) and :func:`step_kalman_delayed`
(SKD = [SK, held volts]): the plant, and with the estimator its prediction,
hold over [t_k, t_{k+1}] the clipped volts of t_{k-1} (0 V at k = 0); the
law's clipped volts of t_k become the next held volts. The same period code
as the maps without delay (``_filter_period``, ``_kalman_period``),
with the held volts in place of the law's.
"""

from __future__ import annotations

from heli_ptc.models import closedloop, controller, plant, reference, signals
from heli_ptc.models import estimator as kf
from heli_ptc.models.backend import Backend, Expr

#: Plant RK4 sub-steps per sample period in the sampled map.
N_SUB = 10

#: Filter state slots of S per filtered angle: (angle slot of Z, rate slot it replaces, s1, s2).
FILTERED: tuple[tuple[str, str, str, str], ...] = (
    ("theta", "theta_dot", "filt_p_s1", "filt_p_s2"),
    ("psi", "psi_dot", "filt_y_s1", "filt_y_s2"),
)

#: Indices of the fast part of S (plant and filter states): what the
#: stability analysis linearises, the estimates held.
FAST: tuple[int, ...] = tuple(
    [signals.S.index(n) for n in signals.Z.names] + [signals.S.index(f[k]) for f in FILTERED for k in (2, 3)])


#: Indices of the fast part of SK (plant and estimator prior) for the Kalman loop's stability analysis.
FAST_KALMAN: tuple[int, ...] = tuple(
    [signals.SK.index(n) for n in signals.Z.names]
    + [signals.SK.index(signals.SK_PREFIX + n) for n in signals.XH.names])


#: The held volts' slots of the delayed states, by name.
_HELD_NAMES: tuple[str, ...] = tuple(signals.HELD_PREFIX + n for n in signals.V.names)

#: Indices of the fast part of SD (:data:`FAST` and the held volts) for the delayed loop's stability analysis.
FAST_DELAYED: tuple[int, ...] = tuple(
    [signals.SD.index(signals.S.names[i]) for i in FAST] + [signals.SD.index(n) for n in _HELD_NAMES])

#: Indices of the fast part of SKD (:data:`FAST_KALMAN` and the held volts).
FAST_KALMAN_DELAYED: tuple[int, ...] = tuple(
    [signals.SKD.index(signals.SK.names[i]) for i in FAST_KALMAN] + [signals.SKD.index(n) for n in _HELD_NAMES])


def velfilt_coefficients(wc: Expr, zeta: Expr, T: Expr) -> list[Expr]:
    """Tustin coefficients [b0, b2, a1, a2] of the velocity filter (b1 = 0).

    Parameters
    ----------
    wc, zeta, T : Expr or float
        Cut-off (rad/s), damping, sample period (s).

    Returns
    -------
    list
        ``[b0, b2, a1, a2]``, in the same floating-point order as
        ``heli_velfilt_init`` in C.
    """
    K = 2.0 / T
    a0 = K * K + 2.0 * zeta * wc * K + wc * wc
    b0 = wc * wc * K / a0
    return [b0, -b0, 2.0 * (wc * wc - K * K) / a0, (K * K - 2.0 * zeta * wc * K + wc * wc) / a0]


def _held(layout: signals.Vector, s: Expr) -> list[Expr]:
    """The held volts (slots ``HELD_PREFIX + V``) of a delayed state ``s`` laid out as ``layout``."""
    return layout.pick(s, *_HELD_NAMES)


def _held_next(c: dict[str, list[Expr]]) -> dict[str, Expr]:
    """The held volts of the next period: the clipped volts the law computed now."""
    return {signals.HELD_PREFIX + n: c["v"][i] for i, n in enumerate(signals.V.names)}


def _filter_period(b: Backend, layout: signals.Vector, t: Expr, T: Expr, s: Expr, refp: Expr, pc: Expr,
                   pp: Expr, pp_true: Expr, fc: Expr, sensing: Expr,
                   delayed: bool) -> tuple[dict[str, Expr], dict[str, list[Expr]]]:
    """One period with ideal or filter sensing on a state laid out as ``layout`` (S or SD).

    Returns the next state by slot name and the law's outputs. ``delayed``: the plant holds the state's held
    volts over the period and the law's clipped volts become the next held volts; otherwise the plant holds
    the law's own volts.
    """
    z = layout.pick(s, *signals.Z.names)
    est = layout.pick(s, *signals.EST.names)
    b0, b2, a1, a2 = signals.FC.unpack(fc)
    zm = list(z)
    filt_next: dict[str, Expr] = {}
    for ang_name, rate_name, s1_name, s2_name in FILTERED:
        ang, rate = signals.Z.index(ang_name), signals.Z.index(rate_name)
        s1, s2 = layout.pick(s, s1_name, s2_name)
        y = b0 * z[ang] + s1
        filt_next[s1_name] = -a1 * y + s2
        filt_next[s2_name] = b2 * z[ang] - a2 * y
        zm[rate] = b.if_else(b.eq(sensing, 0), z[rate], y)
    r = reference.reference(b, t, refp)
    c = controller.controller(b, t, zm, r, est, pc, pp)
    v = _held(layout, s) if delayed else c["v"]
    nxt = _plant_and_estimates(b, T, z, est, c, v, pp_true) | filt_next
    return (nxt | _held_next(c) if delayed else nxt), c


def _plant_and_estimates(b: Backend, T: Expr, z: list[Expr], est: list[Expr], c: dict[str, list[Expr]],
                         v: list[Expr], pp_true: Expr) -> dict[str, Expr]:
    """The plant over the period with ``v`` held (:data:`N_SUB` RK4 sub-steps), the estimates' Euler step."""
    h = T / N_SUB
    for _ in range(N_SUB):
        z = closedloop.rk4(lambda _t, zz: plant.rhs(b, zz, v, pp_true), 0, h, z)
    est_next = [est[i] + T * c["est_dot"][i] for i in range(signals.EST.size)]
    return dict(zip(signals.Z.names, z, strict=True)) | dict(zip(signals.EST.names, est_next, strict=True))


def step(b: Backend, t: Expr, T: Expr, s: Expr, refp: Expr, pc: Expr, pp: Expr, pp_true: Expr,
         fc: Expr, sensing: Expr) -> tuple[list[Expr], list[Expr]]:
    """One sample period of the sampled loop.

    Parameters
    ----------
    b : Backend
        Symbolic backend.
    t, T : Expr
        Sample instant and period (s).
    s : Expr
        State S, shape (15,).
    refp, pc, pp : Expr
        Reference (6,), controller (30,) and the law's model of the plant (14,) parameters.
    pp_true : Expr
        The plant's parameters (14,) (= pp unless the scenario says ``true_plant.*``).
    fc : Expr
        Filter coefficients [b0, b2, a1, a2], shape (4,).
    sensing : Expr
        0 ideal, 1 filter.

    Returns
    -------
    s_next : list of Expr
        S at t + T, shape (15,).
    v_cmd : list of Expr
        Voltages commanded at t (before the clip), shape (2,).
    """
    nxt, c = _filter_period(b, signals.S, t, T, s, refp, pc, pp, pp_true, fc, sensing, delayed=False)
    return signals.S.pack(nxt), list(c["v_cmd"])


def step_delayed(b: Backend, t: Expr, T: Expr, s: Expr, refp: Expr, pc: Expr, pp: Expr, pp_true: Expr,
                 fc: Expr, sensing: Expr) -> tuple[list[Expr], list[Expr]]:
    """One sample period of :func:`step` with a one-sample computation delay (``rig.delay_samples = 1``).

    The volts the law computes at t_k are written at t_{k+1}: over [t_k, t_{k+1}] the plant holds the
    clipped volts of t_{k-1} (the state's held volts; 0 V at k = 0), as ``heli_sim --mode rig --delay 1``
    (harness/src/sim_main.c) and heli_rig with ``rig.delay_samples = 1`` write them.

    Parameters
    ----------
    b : Backend
        Symbolic backend.
    t, T : Expr
        Sample instant and period (s).
    s : Expr
        State SD = [S, held volts], shape (17,).
    refp, pc, pp, pp_true, fc, sensing : Expr
        As :func:`step`.

    Returns
    -------
    s_next : list of Expr
        SD at t + T (the held volts: the law's clipped volts at t), shape (17,).
    v_cmd : list of Expr
        Voltages commanded at t (before the clip), shape (2,).
    """
    nxt, c = _filter_period(b, signals.SD, t, T, s, refp, pc, pp, pp_true, fc, sensing, delayed=True)
    return signals.SD.pack(nxt), list(c["v_cmd"])


def _kalman_period(b: Backend, layout: signals.Vector, t: Expr, T: Expr, s: Expr, refp: Expr, pc: Expr,
                   pp: Expr, pp_true: Expr, gain: Expr, substeps: Expr,
                   delayed: bool) -> tuple[dict[str, Expr], dict[str, list[Expr]]]:
    """One period with the Kalman estimator on a state laid out as ``layout`` (SK or SKD).

    The volts held over the period (the law's now, or with ``delayed`` the state's held volts) drive both
    the plant and the estimator's prediction: the rig predicts with the volts it wrote at t_k.
    """
    z = layout.pick(s, *signals.Z.names)
    est = layout.pick(s, *signals.EST.names)
    prior = layout.pick(s, *(signals.SK_PREFIX + n for n in signals.XH.names))
    y = signals.YM.pack({m: z[signals.Z.index(slot)] for m, slot in kf.MEASURED})
    post, _ = kf.correct(prior, y, gain)
    zm = signals.XH.pick(post, *signals.Z.names)
    r = reference.reference(b, t, refp)
    c = controller.controller(b, t, zm, r, est, pc, pp)
    v = _held(layout, s) if delayed else c["v"]
    nxt = _plant_and_estimates(b, T, z, est, c, v, pp_true)
    hk = T / substeps
    x = list(post)
    for i in range(kf.MAX_SUBSTEPS):
        xn = kf.predict_substep(b, x, v, pp, hk)
        x = [b.if_else(b.lt(float(i), substeps), xn[j], x[j]) for j in range(kf.NX)]
    nxt = nxt | {signals.SK_PREFIX + n: x[j] for j, n in enumerate(signals.XH.names)}
    return (nxt | _held_next(c) if delayed else nxt), c


def step_kalman(b: Backend, t: Expr, T: Expr, s: Expr, refp: Expr, pc: Expr, pp: Expr, pp_true: Expr,
                gain: Expr, substeps: Expr) -> tuple[list[Expr], list[Expr]]:
    """One sample period of the sampled loop with the Kalman estimator (the rig's period order).

    Parameters
    ----------
    b : Backend
        Symbolic backend.
    t, T : Expr
        Sample instant and period (s).
    s : Expr
        State SK = [z, estimates, estimator prior], shape (17,).
    refp, pc : Expr
        Reference (6,) and controller (30,) parameters.
    pp : Expr
        The model's plant parameters (14,): the law's and the estimator's.
    pp_true : Expr
        The plant's parameters (14,) (= pp unless the scenario says ``true_plant.*``).
    gain : Expr
        Estimator gain L (layout :data:`models.signals.KL`), shape (12,).
    substeps : Expr
        ``estimator.substeps``, 1 .. :data:`models.estimator.MAX_SUBSTEPS`: the prediction takes that many
        RK4 sub-steps of T/substeps (the sub-steps beyond it are masked).

    Returns
    -------
    s_next : list of Expr
        SK at t + T, shape (17,).
    v_cmd : list of Expr
        Voltages commanded at t (before the clip), shape (2,).
    """
    nxt, c = _kalman_period(b, signals.SK, t, T, s, refp, pc, pp, pp_true, gain, substeps, delayed=False)
    return signals.SK.pack(nxt), list(c["v_cmd"])


def step_kalman_delayed(b: Backend, t: Expr, T: Expr, s: Expr, refp: Expr, pc: Expr, pp: Expr, pp_true: Expr,
                        gain: Expr, substeps: Expr) -> tuple[list[Expr], list[Expr]]:
    """One sample period of :func:`step_kalman` with a one-sample computation delay.

    Over [t_k, t_{k+1}] the plant holds the clipped volts the law computed at t_{k-1} (0 V at k = 0), and the
    estimator's prediction over that period uses the same held volts (the rig predicts with what it wrote
    at t_k: ``heli_rig_written`` after the delayed write, harness/src/sim_main.c, harness/src/rig/rig.c).

    Parameters
    ----------
    b : Backend
        Symbolic backend.
    t, T : Expr
        Sample instant and period (s).
    s : Expr
        State SKD = [SK, held volts], shape (19,).
    refp, pc, pp, pp_true, gain, substeps : Expr
        As :func:`step_kalman`.

    Returns
    -------
    s_next : list of Expr
        SKD at t + T (the held volts: the law's clipped volts at t), shape (19,).
    v_cmd : list of Expr
        Voltages commanded at t (before the clip), shape (2,).
    """
    nxt, c = _kalman_period(b, signals.SKD, t, T, s, refp, pc, pp, pp_true, gain, substeps, delayed=True)
    return signals.SKD.pack(nxt), list(c["v_cmd"])
