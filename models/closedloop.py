"""The continuous-time closed loop (as in the chapter) and its RK4 step.

Closed-loop state X = [z (4), estimates (7)] (:data:`models.signals.X`).
The controller is evaluated inside every RK4 stage, so the RK4 step
integrates the continuous-time loop of the chapter, not a sampled one.

Two plant-parameter vectors (both of layout :data:`models.signals.PP`): ``pp``
is the controller's model of the plant (K^-1 of the input path, the amplifier
limits it clips to) and ``pp_true`` the plant that is integrated. A scenario
gives them the same values unless it names ``true_plant.*`` (robustness runs:
the controller keeps its nominal model, the plant differs).
"""

from __future__ import annotations

from heli_ptc.models import plant, signals
from heli_ptc.models.backend import Backend, Expr
from heli_ptc.models.controller import controller
from heli_ptc.models.reference import reference


def rhs(b: Backend, t: Expr, x: Expr, refp: Expr, pc: Expr, pp: Expr, pp_true: Expr,
        t_regime: Expr | None = None, mode: Expr | None = None) -> list[Expr]:
    """dX/dt of the closed loop.

    Parameters
    ----------
    b : Backend
        Symbolic backend.
    t : Expr
        Time (s), scalar.
    x : Expr
        Closed-loop state X, shape (11,).
    refp, pc : Expr
        Reference (6,) and controller (30,) parameters.
    pp : Expr
        The controller's model of the plant, PP (14,).
    pp_true : Expr
        The integrated plant's parameters, PP (14,) (= ``pp`` when the model is exact).
    t_regime : Expr, optional
        Start of the integrator step: decides the side of the freeze time t_s
        for every stage of the step (:func:`models.timing.psi_frozen`).
    mode : Expr, optional
        Shape (2,): the amplifier clip's branch per channel, frozen
        (:func:`models.plant.clip_in_mode`; the variable-step integrator);
        default the exact clip.

    Returns
    -------
    list of Expr
        dX/dt, shape (11,).
    """
    r = reference(b, t, refp)
    z, est = split_x(x)
    c = controller(b, t, z, r, est, pc, pp, t_regime)
    return list(plant.rhs(b, z, c["v_cmd"], pp_true, mode)) + list(c["est_dot"])


def clip_margins(b: Backend, t: Expr, x: Expr, refp: Expr, pc: Expr, pp: Expr, pp_true: Expr, mode: Expr,
                 t_regime: Expr | None = None) -> tuple[list[Expr], list[Expr]]:
    """The switching functions of the plant's amplifier clip along the closed loop.

    The commanded voltages of the controller (its model ``pp``) against the
    limits of the integrated plant (``pp_true``, whose amplifier clips):
    :func:`models.plant.amplifier_mode`.

    Parameters
    ----------
    b : Backend
        Symbolic backend.
    t : Expr
        Time (s), scalar.
    x : Expr
        Closed-loop state X, shape (11,).
    refp, pc, pp, pp_true : Expr
        As :func:`rhs`.
    mode : Expr
        The clip's branch per channel, shape (2,).
    t_regime : Expr, optional
        As :func:`rhs`.

    Returns
    -------
    margin, own : list of Expr
        Shape (2,) each: :func:`models.plant.clip_margin` of each channel in
        ``mode`` (V; >= 0 while the branch is the clip's own) and the clip's own
        branch at (t, x) (:func:`models.plant.clip_mode`).
    """
    r = reference(b, t, refp)
    z, est = split_x(x)
    c = controller(b, t, z, r, est, pc, pp, t_regime)
    return plant.amplifier_mode(b, c["v_cmd"], pp_true, mode)


def split_x(x: Expr) -> tuple[list[Expr], list[Expr]]:
    """The plant state z and the estimates of a closed-loop state X (layout :data:`models.signals.X`).

    Parameters
    ----------
    x : Expr
        Closed-loop state X, shape (NZ + NEST,).

    Returns
    -------
    z, est : list of Expr
        Shapes (NZ,) and (NEST,).
    """
    xs = signals.X.unpack(x)
    return xs[:signals.Z.size], xs[signals.Z.size:]


def rk4(f: object, t: Expr, dt: Expr, x: Expr) -> list[Expr]:
    """One classical RK4 step of ``dx/dt = f(t, x)``.

    Parameters
    ----------
    f : callable
        ``f(t, x) -> list`` of the same length as ``x``.
    t, dt : Expr
        Time and step (s).
    x : Expr
        State, shape (n,).

    Returns
    -------
    list of Expr
        State at t + dt, shape (n,).
    """
    n = x.numel() if hasattr(x, "numel") else len(x)
    xs = [x[i] for i in range(n)]
    k1 = f(t, xs)
    k2 = f(t + dt / 2, [xs[i] + dt / 2 * k1[i] for i in range(n)])
    k3 = f(t + dt / 2, [xs[i] + dt / 2 * k2[i] for i in range(n)])
    k4 = f(t + dt, [xs[i] + dt * k3[i] for i in range(n)])
    return [xs[i] + dt / 6 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]) for i in range(n)]
