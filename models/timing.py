"""The prescribed-time adjustment function psi(t, t_p) and what happens after t_p.

The chapter defines psi "in Remark 2.12", which it does not contain; any
function of Definition 5.3 qualifies. Three are offered, selected at run time
by ``psi_kind`` (see :data:`models.signals.PSI_KINDS`):

0. ``tp_over``: psi = t_p/(t_p - t), psi(0) = 1 (default)
1. ``inverse``: psi = 1/(t_p - t)
2. ``power``:   psi = (t_p/(t_p - t))^m (Song, Wang, Holloway, Krstic 2017)

The law that the chapter hands over to after t_p (its reference [112],
Remark 1) is not given. The product holds psi at its value at a freeze time
t_s < t_p, with psi_dot = 0 from t_s on, which turns the law into a
fixed-gain backstepping law that is valid for all t >= 0. With t_s < t_p
(enforced by every input reader) no division by zero can happen at any t.
The derivative is obtained by symbolic differentiation of the chosen family.
"""

from __future__ import annotations

from heli_ptc.models.backend import Backend, Expr


def psi_family(b: Backend, tau: Expr, tp: Expr, kind: Expr, m: Expr) -> Expr:
    """psi(tau, t_p) of the family selected by ``kind`` (no freeze).

    Parameters
    ----------
    b : Backend
        Symbolic backend.
    tau : Expr
        Time argument (s), scalar; must be < tp.
    tp : Expr
        Prescribed time t_p (s), scalar.
    kind : Expr
        0, 1 or 2, see module docstring.
    m : Expr
        Exponent of kind 2.

    Returns
    -------
    Expr
        Scalar psi.
    """
    f0 = tp / (tp - tau)
    f1 = 1 / (tp - tau)
    f2 = b.pow(tp / (tp - tau), m)
    return b.if_else(b.eq(kind, 0), f0, b.if_else(b.eq(kind, 1), f1, f2))


def psi_frozen(
    b: Backend, t: Expr, tp: Expr, ts: Expr, kind: Expr, m: Expr, t_regime: Expr | None = None
) -> tuple[Expr, Expr]:
    """psi(t) held from the freeze time t_s on, and its time derivative.

    Parameters
    ----------
    b : Backend
        Symbolic backend.
    t : Expr
        Time (s), scalar, t >= 0.
    tp, ts : Expr
        Prescribed time and freeze time (s), ts < tp.
    kind, m : Expr
        Family selector and exponent, see :func:`psi_family`.
    t_regime : Expr, optional
        The time whose side of t_s decides the regime (default ``t``). A
        fixed-step integrator passes the start of its step, so that all stages
        of a step use the same branch of this piecewise law: the step that
        ends at t_s integrates the live psi up to t_s (its stages may look a
        little past t_s; the argument is capped halfway between t_s and t_p so
        it never reaches t_p), and the next step starts frozen -- what a
        solver with a breakpoint at t_s does. Without it, the RK4 step ending
        at t_s mixes both branches and loses its order there.

    Returns
    -------
    psi : Expr
        psi(min(t, ts)) (with ``t_regime``: psi(t) while t_regime < ts).
    psi_dot : Expr
        d psi/dt for t < ts (by symbolic differentiation), 0 for t >= ts.
    """
    tau = b.scalar("tau")
    f = psi_family(b, tau, tp, kind, m)
    df = b.diff(f, tau)
    if t_regime is None:
        live = b.lt(t, ts)
        tau_live = t
    else:
        live = b.lt(t_regime, ts)
        cap = ts + 0.5 * (tp - ts)
        tau_live = b.if_else(b.lt(t, cap), t, cap)
    tau_t = b.if_else(live, tau_live, ts)  # a NaN t gives psi(ts); heli_law_step refuses a NaN t
    psi = b.subs(f, [(tau, tau_t)])
    psi_dot = b.if_else(live, b.subs(df, [(tau, tau_t)]), 0)
    return psi, psi_dot
