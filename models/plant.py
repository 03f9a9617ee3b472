"""The helicopter plant: equations (5.9)-(5.10) and the control-oriented form (5.11).

State z = [theta, theta_dot, psi, psi_dot] (:data:`models.signals.Z`), input
the motor voltages V = [V_p, V_y]; parameters PP (:data:`models.signals.PP`).
The amplifier saturates V to +-V_max_p, +-V_max_y before it reaches the motors
(part of the physical plant). Note: the letter psi is the yaw angle here; the
prescribed-time function is ``psi_t`` everywhere in code.
"""

from __future__ import annotations

from heli_ptc.models import signals
from heli_ptc.models.backend import Backend, Expr


def _pp(pp: Expr, *names: str) -> list[Expr]:
    """Entries of the plant parameter vector by name (layout of signals.PP)."""
    return signals.PP.pick(pp, *names)


def _z(z: Expr, *names: str) -> list[Expr]:
    """Entries of the plant state by name (layout of signals.Z)."""
    return signals.Z.pick(z, *names)


def clip(b: Backend, v: Expr, lim: Expr) -> Expr:
    """Saturate ``v`` to [-lim, lim] (SAFETY: the amplifier limit).

    Written with comparisons, not fmin/fmax: C99's fmin/fmax return the other
    argument when one is NaN, so fmin(fmax(NaN, -lim), lim) would turn a NaN
    command into -lim volts silently. The comparisons propagate a NaN (both are
    false), which the C wrapper then refuses (heli_law_step).

    Parameters
    ----------
    b : Backend
        Symbolic backend.
    v, lim : Expr
        Scalar value and positive limit.

    Returns
    -------
    Expr
        lim if v > lim, -lim if v < -lim, else v (NaN stays NaN).
    """
    return b.if_else(b.lt(lim, v), lim, b.if_else(b.lt(v, -lim), -lim, v))


def clip_mode(b: Backend, v: Expr, lim: Expr) -> Expr:
    """The branch :func:`clip` takes: +1 (v > lim), -1 (v < -lim), 0 (passes).

    The same comparisons as :func:`clip` (so ``clip(v) == clip_in_mode(v, clip_mode(v))``
    for every finite v; a NaN passes, as in :func:`clip`).

    Parameters
    ----------
    b : Backend
        Symbolic backend.
    v, lim : Expr
        Scalar value and positive limit.

    Returns
    -------
    Expr
        1, -1 or 0.
    """
    return b.if_else(b.lt(lim, v), 1.0, b.if_else(b.lt(v, -lim), -1.0, 0.0))


def clip_in_mode(b: Backend, v: Expr, lim: Expr, mode: Expr) -> Expr:
    """One branch of :func:`clip`, chosen by ``mode`` instead of by ``v`` (SAFETY: the amplifier limit).

    For the variable-step integrator (harness/src/simulate.c): inside a step the
    branch is frozen, so the right-hand side is smooth there; the driver keeps
    the branch equal to :func:`clip_mode` by locating every change of branch
    (:func:`clip_margin` crossing zero) and restarting there. It is the exact
    clip wherever the mode is the clip's own, never a smoothed one.

    Parameters
    ----------
    b : Backend
        Symbolic backend.
    v, lim : Expr
        Scalar value and positive limit.
    mode : Expr
        1 (saturated high: lim), -1 (saturated low: -lim) or 0 (v passes).

    Returns
    -------
    Expr
        ``v`` if mode is 0, else ``mode * lim``.
    """
    return b.if_else(b.eq(mode, 0), v, mode * lim)


def clip_margin(b: Backend, v: Expr, lim: Expr, mode: Expr) -> Expr:
    """How far ``v`` is inside the branch ``mode`` of :func:`clip` (>= 0 while the branch is the clip's own).

    ``lim - |v|`` for mode 0, ``v - lim`` for mode 1, ``-lim - v`` for mode -1
    (volts): continuous in v, zero on the switching surface ``|v| = lim``.

    Parameters
    ----------
    b : Backend
        Symbolic backend.
    v, lim : Expr
        Scalar value and positive limit.
    mode : Expr
        1, -1 or 0 (:func:`clip_in_mode`).

    Returns
    -------
    Expr
        The margin (same unit as v).
    """
    return b.if_else(b.eq(mode, 0), lim - b.if_else(b.lt(v, 0.0), -v, v), mode * v - lim)


def amplifier(b: Backend, v: Expr, pp: Expr, mode: Expr | None = None) -> list[Expr]:
    """The hardware clip of both motor voltages.

    Parameters
    ----------
    b : Backend
        Symbolic backend.
    v : Expr
        Commanded voltages, shape (2,).
    pp : Expr
        Plant parameters PP, shape (14,).
    mode : Expr, optional
        Shape (2,): the clip's branch per channel, frozen (:func:`clip_in_mode`);
        default: the exact clip (:func:`clip`).

    Returns
    -------
    list of Expr
        Applied voltages, shape (2,).
    """
    vmp, vmy = _pp(pp, "V_max_p", "V_max_y")
    if mode is None:
        return [clip(b, v[0], vmp), clip(b, v[1], vmy)]
    return [clip_in_mode(b, v[0], vmp, mode[0]), clip_in_mode(b, v[1], vmy, mode[1])]


def amplifier_mode(b: Backend, v: Expr, pp: Expr, mode: Expr) -> tuple[list[Expr], list[Expr]]:
    """Margins (:func:`clip_margin`) of both channels in ``mode``, and the clip's own branches (:func:`clip_mode`).

    Parameters
    ----------
    b : Backend
        Symbolic backend.
    v : Expr
        Commanded voltages, shape (2,).
    pp : Expr
        Plant parameters PP, shape (14,) (the amplifier limits).
    mode : Expr
        Branches, shape (2,).

    Returns
    -------
    margin, own : list of Expr
        Shapes (2,) and (2,).
    """
    lims = _pp(pp, "V_max_p", "V_max_y")
    return ([clip_margin(b, v[k], lims[k], mode[k]) for k in range(2)],
            [clip_mode(b, v[k], lims[k]) for k in range(2)])


def torques(v: Expr, pp: Expr) -> list[Expr]:
    """Generalised torques (5.14)-(5.15): [K_pp V_p + K_py V_y, K_yp V_p + K_yy V_y].

    Parameters
    ----------
    v : Expr
        Applied voltages, shape (2,).
    pp : Expr
        Plant parameters PP.

    Returns
    -------
    list of Expr
        Torques (N m), shape (2,).
    """
    kpp, kpy, kyp, kyy = _pp(pp, "K_pp", "K_py", "K_yp", "K_yy")
    return [kpp * v[0] + kpy * v[1], kyp * v[0] + kyy * v[1]]


def k_inverse(v: Expr, pp: Expr) -> list[Expr]:
    """V = K^-1 tau, the inverse of :func:`torques`.

    Parameters
    ----------
    v : Expr
        Torques (N m), shape (2,).
    pp : Expr
        Plant parameters PP.

    Returns
    -------
    list of Expr
        Voltages (V), shape (2,).
    """
    kpp, kpy, kyp, kyy = _pp(pp, "K_pp", "K_py", "K_yp", "K_yy")
    det = kpp * kyy - kpy * kyp
    return [(kyy * v[0] - kpy * v[1]) / det, (kpp * v[1] - kyp * v[0]) / det]


def rhs(b: Backend, z: Expr, v_cmd: Expr, pp: Expr, mode: Expr | None = None) -> list[Expr]:
    """Plant right-hand side (5.9)-(5.10), driven by the commanded voltages.

    Parameters
    ----------
    b : Backend
        Symbolic backend.
    z : Expr
        State Z, shape (4,).
    v_cmd : Expr
        Commanded motor voltages, shape (2,); clipped by :func:`amplifier`.
    pp : Expr
        Plant parameters PP, shape (14,). ``yaw_inertia`` = 0 uses J_y as in
        (5.10); 1 uses J_y + m l^2 cos^2(theta) (Lagrangian of the rig).
    mode : Expr, optional
        Shape (2,): the amplifier's branch frozen per channel (:func:`amplifier`); default the exact clip.

    Returns
    -------
    list of Expr
        dz/dt, shape (4,).
    """
    jp, jy, bp, by, m, lc, g, yaw_model = _pp(
        pp, "J_p", "J_y", "B_p", "B_y", "m_h", "l_cm", "g", "yaw_inertia")
    v = amplifier(b, v_cmd, pp, mode)
    tau = torques(v, pp)
    th, thd, psd = _z(z, "theta", "theta_dot", "psi_dot")
    s, c = b.sin(th), b.cos(th)
    ml2 = m * lc * lc
    jt = jp + ml2
    thdd = (-bp * thd - ml2 * psd * psd * s * c - m * g * lc * c + tau[0]) / jt
    jy_eff = b.if_else(b.eq(yaw_model, 0), jy, jy + ml2 * c * c)
    psdd = (2 * ml2 * psd * s * c * thd - by * psd + tau[1]) / jy_eff
    return signals.Z.pack({"theta": thd, "theta_dot": thdd, "psi": psd, "psi_dot": psdd})


def theta1(b: Backend, z: Expr) -> list[Expr]:
    """Regressor Theta_1(z) of (5.11), shape (3,)."""
    th, thd, psd = _z(z, "theta", "theta_dot", "psi_dot")
    s, c = b.sin(th), b.cos(th)
    return [-thd, -c, -psd * psd * c * s]


def theta2(b: Backend, z: Expr) -> list[Expr]:
    """Regressor Theta_2(z) of (5.11), shape (2,)."""
    th, thd, psd = _z(z, "theta", "theta_dot", "psi_dot")
    s, c = b.sin(th), b.cos(th)
    return [-psd, thd * psd * c * s]


def true_parameters(pp: Expr) -> tuple[list[Expr], list[Expr], Expr, Expr]:
    """Phi_1, Phi_2, b_p, b_y of (5.11) from the physical parameters.

    Parameters
    ----------
    pp : Expr
        Plant parameters PP.

    Returns
    -------
    phi1 : list of Expr
        Shape (3,).
    phi2 : list of Expr
        Shape (2,).
    b_p, b_y : Expr
        Input gains.
    """
    jp, jy, bp, by, m, lc, g = _pp(pp, "J_p", "J_y", "B_p", "B_y", "m_h", "l_cm", "g")
    ml2 = m * lc * lc
    jt = jp + ml2
    return [bp / jt, m * g * lc / jt, ml2 / jt], [by / jy, 2 * ml2 / jy], 1 / jt, 1 / jy


def rhs_control_oriented(b: Backend, z: Expr, tau: Expr, pp: Expr) -> list[Expr]:
    """Control-oriented form (5.11) driven by torques tau = K V.

    Parameters
    ----------
    b : Backend
        Symbolic backend.
    z : Expr
        State Z, shape (4,).
    tau : Expr
        Torques [K_pp V_p + K_py V_y, K_yp V_p + K_yy V_y], shape (2,).
    pp : Expr
        Plant parameters PP (``yaw_inertia`` must be 0: (5.11) assumes (5.10)).

    Returns
    -------
    list of Expr
        dz/dt, shape (4,).
    """
    phi1, phi2, bp, by = true_parameters(pp)
    t1, t2 = theta1(b, z), theta2(b, z)
    thd, psd = _z(z, "theta_dot", "psi_dot")
    z2d = sum(t1[i] * phi1[i] for i in range(3)) + bp * tau[0]
    z4d = sum(t2[i] * phi2[i] for i in range(2)) + by * tau[1]
    return signals.Z.pack({"theta": thd, "theta_dot": z2d, "psi": psd, "psi_dot": z4d})


def nominal_estimates(pp: Expr) -> list[Expr]:
    """The estimates' nominal values: Phi_1, Phi_2 and rho = 1/b of (5.11) for the plant ``pp``.

    Used for ``estimates.phi0 = "nominal"`` and ``estimates.rho0 = "nominal"``
    (models/scenario.py), in Python and, generated, in C.

    Parameters
    ----------
    pp : Expr
        Plant parameters PP.

    Returns
    -------
    list of Expr
        Values in the layout of :data:`models.signals.EST`: Phi1 (3), Phi2 (2),
        rho1 = J_p + m l^2, rho2 = J_y.
    """
    phi1, phi2, _, _ = true_parameters(pp)
    jp, jy, m, lc = _pp(pp, "J_p", "J_y", "m_h", "l_cm")
    return signals.EST.pack({"phi1_0": phi1[0], "phi1_1": phi1[1], "phi1_2": phi1[2], "phi2_0": phi2[0],
                             "phi2_1": phi2[1], "rho1": jp + m * lc * lc, "rho2": jy})
