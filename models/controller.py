"""The chapter's controller (5.16)-(5.28), written once for every backend.

Coordinates (5.16)-(5.19), virtual controls (5.20)-(5.21) bounded by
h_i(sigma) = q_i tanh(sigma/q_i) (5.5), control laws (5.23)-(5.24), adaptive
laws (5.25)-(5.28), and the input path of (5.11).

h_dot_i is the total time derivative of h_i(sigma_i(psi(t), z, z_d(t))),
obtained by the backend's symbolic differentiation with respect to the three
time-varying quantities it depends on, each multiplied by its known rate:
psi -> psi_dot (from :mod:`heli_ptc.models.timing`), z1 -> z2 (measured; this is
dx1/dt = z2 - dz_d1), z_d1 -> dz_d1 (from the reference). Nothing is typed by
hand.

The chapter is followed literally where it is unusual: a1* multiplies both x1
and Theta_1^T Phi1_hat in u_bar_p (likewise a2*).
"""

from __future__ import annotations

from heli_ptc.models import plant, signals
from heli_ptc.models.backend import Backend, Expr
from heli_ptc.models.timing import psi_frozen


def bound(b: Backend, sigma: Expr, q: Expr) -> Expr:
    """Constraint function (5.5): h(sigma) = q tanh(sigma/q), in (-q, q)."""
    return q * b.tanh(sigma / q)


def total_derivative(b: Backend, expr: Expr, chain: list[tuple[Expr, Expr, Expr]]) -> Expr:
    """d/dt of ``expr`` by the chain rule over time-varying symbols.

    Parameters
    ----------
    b : Backend
        Symbolic backend.
    expr : Expr
        Scalar expression of the placeholder symbols in ``chain``.
    chain : list of (symbol, value, rate)
        Each placeholder symbol, the expression it stands for, and its time
        derivative.

    Returns
    -------
    Expr
        sum_k d expr/d symbol_k * rate_k, with the placeholders substituted.
    """
    d = 0
    for sym, _, rate in chain:
        d = d + b.diff(expr, sym) * rate
    return b.subs(d, [(s, v) for s, v, _ in chain])


def _virtual(
    b: Backend, gamma: Expr, q: Expr, psi: Expr, psi_dot: Expr,
    z_pos: Expr, z_vel: Expr, zd: Expr, zd_dot: Expr, tag: str,
) -> tuple[Expr, Expr, Expr, Expr]:
    """Error, virtual control, its bound and the bound's time derivative.

    Returns
    -------
    x, sigma, h, h_dot : Expr
        x = z_pos - zd; sigma = -gamma psi x; h = q tanh(sigma/q); dh/dt.
    """
    ps, zs, ds = b.scalar(f"psi_{tag}"), b.scalar(f"z_{tag}"), b.scalar(f"zd_{tag}")
    h_of = bound(b, -gamma * ps * (zs - ds), q)
    h_dot = total_derivative(b, h_of, [(ps, psi, psi_dot), (zs, z_pos, z_vel), (ds, zd, zd_dot)])
    x = z_pos - zd
    sigma = -gamma * psi * x
    return x, sigma, bound(b, sigma, q), h_dot


def controller(
    b: Backend, t: Expr, z: Expr, r: Expr, est: Expr, pc: Expr, pp: Expr, t_regime: Expr | None = None
) -> dict[str, list[Expr]]:
    """One evaluation of the control law.

    Parameters
    ----------
    b : Backend
        Symbolic backend.
    t : Expr
        Time (s), scalar.
    z : Expr
        Measured state Z, shape (4,).
    r : Expr
        Reference REF, shape (6,).
    est : Expr
        Estimates EST, shape (7,).
    pc : Expr
        Controller parameters PC, shape (30,).
    pp : Expr
        Plant parameters PP, shape (14,) (K for the input path, V limits).
    t_regime : Expr, optional
        Passed to :func:`models.timing.psi_frozen` (integrators only).

    Returns
    -------
    dict of str to list of Expr
        ``u`` (2), ``hu`` (2), ``v_cmd`` (2, before the clip), ``v`` (2,
        clipped), ``est_dot`` (7), ``diag`` (14, layout
        :data:`models.signals.DIAG`).
    """
    def p(name: str) -> Expr:
        return pc[signals.PC.index(name)]

    g1, g2, g3, g4, a1, a2 = (p(n) for n in ("gamma1", "gamma2", "gamma3", "gamma4", "a1", "a2"))
    xi1 = [[p(f"xi1_{i}{j}") for j in range(3)] for i in range(3)]
    xi2 = [[p(f"xi2_{i}{j}") for j in range(2)] for i in range(2)]
    ups1, ups2, q1, qp, q2, qy = (p(n) for n in ("ups1", "ups2", "q1", "qp", "q2", "qy"))
    tp, ts, kind, m, path = (p(n) for n in ("tp", "ts", "psi_kind", "psi_m", "input_path"))

    psi, psi_dot = psi_frozen(b, t, tp, ts, kind, m, t_regime)

    th, thd, ps, psd = signals.Z.pick(z, "theta", "theta_dot", "psi", "psi_dot")
    zd1, zd1_dot, zd1_ddot, zd3, zd3_dot, zd3_ddot = signals.REF.unpack(r)
    x1, s1, h1, h1_dot = _virtual(b, g1, q1, psi, psi_dot, th, thd, zd1, zd1_dot, "p")
    x3, s2, h2, h2_dot = _virtual(b, g3, q2, psi, psi_dot, ps, psd, zd3, zd3_dot, "y")
    x2 = thd - h1 - zd1_dot
    x4 = psd - h2 - zd3_dot

    t1, t2 = plant.theta1(b, z), plant.theta2(b, z)
    ph1 = signals.EST.pick(est, "phi1_0", "phi1_1", "phi1_2")
    ph2 = signals.EST.pick(est, "phi2_0", "phi2_1")
    rho1, rho2 = signals.EST.pick(est, "rho1", "rho2")
    t1phi = sum(t1[i] * ph1[i] for i in range(3))
    t2phi = sum(t2[i] * ph2[i] for i in range(2))

    ubar_p = -a1 * x1 - a1 * t1phi - g2 * psi * x2 + h1_dot + zd1_ddot
    ubar_y = -a2 * x3 - a2 * t2phi - g4 * psi * x4 + h2_dot + zd3_ddot
    u = [rho1 * ubar_p, rho2 * ubar_y]
    hu = [bound(b, u[0], qp), bound(b, u[1], qy)]

    v_torque = plant.k_inverse(hu, pp)
    v_raw = plant.k_inverse(u, pp)
    v_tanh = [bound(b, v_raw[0], qp), bound(b, v_raw[1], qy)]
    v_cmd = [
        b.if_else(b.eq(path, 0), v_torque[k], b.if_else(b.eq(path, 1), v_tanh[k], hu[k]))
        for k in range(2)
    ]
    v = plant.amplifier(b, v_cmd, pp)

    d_phi1 = [sum(xi1[i][j] * t1[j] for j in range(3)) * x2 for i in range(3)]
    d_phi2 = [sum(xi2[i][j] * t2[j] for j in range(2)) * x4 for i in range(2)]
    est_dot = signals.EST.pack({
        "phi1_0": d_phi1[0], "phi1_1": d_phi1[1], "phi1_2": d_phi1[2],
        "phi2_0": d_phi2[0], "phi2_1": d_phi2[1],
        "rho1": -ups1 * ubar_p * x2, "rho2": -ups2 * ubar_y * x4})

    diag = signals.DIAG.pack({
        "x1": x1, "x2": x2, "x3": x3, "x4": x4, "sigma1": s1, "sigma2": s2, "h1": h1, "h2": h2,
        "h1_dot": h1_dot, "h2_dot": h2_dot, "psi_t": psi, "psi_t_dot": psi_dot,
        "ubar_p": ubar_p, "ubar_y": ubar_y})
    return {"u": u, "hu": hu, "v_cmd": v_cmd, "v": v, "est_dot": est_dot, "diag": diag}
