"""h_dot: (a) the generated h1_dot, h2_dot equal central differences of the generated h1, h2
along a simulated closed-loop trajectory; (b) the model's symbolic h_dot equals an
independent SymPy derivation with functions of t, for every psi_kind, before and after t_s.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import sympy as sp
from heli_ptc.models import params, signals

D, PC = signals.DIAG, signals.PC
I_H = (D.index("h1"), D.index("h2"))
I_HD = (D.index("h1_dot"), D.index("h2_dot"))


def _trajectory(clib, paper, kind, t0, n, dt, offset):
    """Simulate n RK4 steps from a state near the reference at t0; h and h_dot at each step."""
    pc = paper.pc.copy()
    pc[PC.index("psi_kind")] = kind
    pc[PC.index("psi_m")] = 2.0
    r0 = clib.heli_reference(t0, paper.refp)[0]
    x = paper.x0.copy()
    X, REF = signals.X, signals.REF
    x[X.index("theta")] = r0[REF.index("zd1")] + offset[0]
    x[X.index("theta_dot")] = r0[REF.index("zd1_dot")]
    x[X.index("psi")] = r0[REF.index("zd3")] + offset[1]
    x[X.index("psi_dot")] = r0[REF.index("zd3_dot")]
    h, hd = np.empty((n, 2)), np.empty((n, 2))
    t = t0
    for k in range(n):
        r = clib.heli_reference(t, paper.refp)[0]
        nz = signals.Z.size
        diag = clib.heli_ctrl_step(t, x[:nz], r, x[nz:], pc, paper.pp)[5]
        h[k], hd[k] = diag[list(I_H)], diag[list(I_HD)]
        x = clib.heli_cl_rk4(t, dt, x, paper.refp, pc, paper.pp, paper.pp_true)[0]
        t = t0 + (k + 1) * dt
    return h, hd


@pytest.mark.parametrize("kind", [0, 1, 2])
@pytest.mark.parametrize("t0", [0.5, 9.0, 9.9, 12.0])
def test_generated_hdot_equals_finite_difference_of_h(clib, paper, kind, t0):
    """Tolerance: |FD - h_dot| <= 1e-6 max|h_dot| + 1e-6 (central difference O(dt^2 d3h/dt3)
    plus the state rounding 8 eps gamma psi |z| / dt, which dominates only for kind 2 held
    at psi = 1e4: there the check is at 1e-3 relative, elsewhere ~1e-6).
    dt = 1e-4 / (gamma psi), at most 1e-5: the loop time scale shrinks like 1/psi
    (psi = 1e4 for kind 2, m = 2, at t_s). Windows near t_s (where
    psi_dot jumps to 0, so h_dot jumps) start exactly at t_s: all differences on one side."""
    ts = paper.pc[PC.index("ts")]
    # start near the reference so that sigma = -gamma psi x is inside the unsaturated range of tanh
    pc_psi = {0: 10 / (10 - min(t0, ts)), 1: 1 / (10 - min(t0, ts)), 2: (10 / (10 - min(t0, ts))) ** 2}[kind]
    dt, n = min(1e-5, 1e-4 / (7.0 * pc_psi)), 400
    off = 0.3 * np.array([10.0, 8.0]) / (7.0 * pc_psi)
    h, hd = _trajectory(clib, paper, kind, t0, n, dt, off)
    fd = (h[2:] - h[:-2]) / (2 * dt)
    ref = hd[1:-1]
    assert np.all(np.isfinite(fd)) and np.all(np.isfinite(ref))
    assert np.abs(ref).max() > 1e-3  # non-trivial: h really moves
    # state rounding (ulp of |z| <= 2 rad) is amplified by d h/d z = gamma psi and divided by dt
    roundoff = 8 * np.finfo(float).eps * 7.0 * pc_psi * 2.0 / dt
    tol = 1e-6 * np.abs(ref).max(axis=0) + 1e-6 + roundoff
    err = np.abs(fd - ref)
    print(f"\nkind {kind} t0 {t0}: max |FD - h_dot| = {err.max(axis=0)}, max |h_dot| = {np.abs(ref).max(axis=0)}")
    assert np.all(err <= tol)


# --- (b) independent SymPy derivation -------------------------------------------------------------

def _independent_hdot(kind):
    """h1_dot, h2_dot by sp.diff of h(z(t), zd(t), psi_t(t)) with sympy Functions of t.

    Returns a numeric function (t, z, refp, pc_dict, after_ts) -> (h1_dot, h2_dot).
    """
    t = sp.Symbol("t", real=True)
    A, f, off, gam, q, tp, ts, m = sp.symbols("A f off gamma q tp ts m", real=True)
    zf = sp.Function("z")(t)
    # the model's reference literally uses the double 2*math.pi; take the same constant
    zd = A * sp.sin(sp.Float(2 * math.pi) * f * t) + off
    psi_live = (tp / (tp - t), 1 / (tp - t), (tp / (tp - t)) ** m)[kind]
    psi_held = psi_live.subs(t, ts)
    out = {}
    for name, psi in (("live", psi_live), ("held", psi_held)):
        h = q * sp.tanh(-gam * psi * (zf - zd) / q)
        hdot = sp.diff(h, t)
        zpos, zvel = sp.symbols("zpos zvel", real=True)
        hdot = hdot.subs(sp.Derivative(zf, t), zvel).subs(zf, zpos)
        out[name] = sp.lambdify((t, zpos, zvel, A, f, off, gam, q, tp, ts, m), hdot, "mpmath")
    return out


@pytest.mark.parametrize("kind", [0, 1, 2])
def test_symbolic_hdot_equals_independent_derivation(clib, kind):
    import mpmath
    from heli_ptc.tools.mpref import MpReference

    ref = MpReference()
    ind = _independent_hdot(kind)
    rng = np.random.default_rng(100 + kind)
    checked = {"live": 0, "held": 0}
    for _ in range(60):
        pc = np.zeros(PC.size)
        for g in ("gamma1", "gamma2", "gamma3", "gamma4", "a1", "a2", "ups1", "ups2"):
            pc[PC.index(g)] = rng.uniform(0.5, 10.0)
        for i in range(3):
            pc[PC.index(f"xi1_{i}{i}")] = 0.1
        for i in range(2):
            pc[PC.index(f"xi2_{i}{i}")] = 0.1
        for qn in ("q1", "qp", "q2", "qy"):
            pc[PC.index(qn)] = rng.uniform(1.0, 20.0)
        tp = rng.uniform(2.0, 15.0)
        ts = tp * rng.uniform(0.5, 0.99)
        m = rng.uniform(1.0, 3.0)
        pc[PC.index("tp")], pc[PC.index("ts")], pc[PC.index("psi_kind")], pc[PC.index("psi_m")] = tp, ts, kind, m
        t = ts * rng.uniform(0.0, 1.0) if rng.random() < 0.5 else ts + rng.uniform(0.0, 2 * tp)
        refp = rng.uniform([-1, 0, -0.5, -3, 0, -1], [1, 2, 0.5, 3, 2, 1])
        psi = {0: tp / (tp - min(t, ts)), 1: 1 / (tp - min(t, ts)), 2: (tp / (tp - min(t, ts))) ** m}[kind]
        r = clib.heli_reference(t, refp)[0]
        # errors of the size where tanh is not saturated
        zd1, zd3 = signals.REF.pick(r, "zd1", "zd3")
        z = np.array(signals.Z.pack({"theta": zd1 + rng.normal() / psi, "theta_dot": rng.uniform(-3, 3),
                                     "psi": zd3 + rng.normal() / psi, "psi_dot": rng.uniform(-3, 3)}))
        phi_names = ("phi1_0", "phi1_1", "phi1_2", "phi2_0", "phi2_1")
        est = np.array(signals.EST.pack({**dict(zip(phi_names, rng.uniform(-5, 5, 5), strict=True)),
                                         "rho1": 0.05, "rho2": 0.04}))
        pp = np.array(signals.PP.pack({**params.plant_values("quanser"), "V_max_p": 24.0, "V_max_y": 15.0,
                                       "yaw_inertia": 0.0}))
        with mpmath.workdps(50):
            mpv = [[mpmath.mpf(float(v)) for v in np.ravel(a)] for a in (t, z, est, pc, pp, refp)]
            r_mp = ref.function("heli_reference")([mpv[0], mpv[5]])[0]  # the exact reference, 50 digits
            diag_mp = ref.function("heli_ctrl_step")([mpv[0], mpv[1], r_mp, mpv[2], mpv[3], mpv[4]])[5]
        diag_c = clib.heli_ctrl_step(t, z, r, est, pc, pp)[5]
        which = "live" if t < ts else "held"
        checked[which] += 1
        with mpmath.workdps(50):
            axes = ((("theta", "theta_dot"), ("amp_p", "freq_p", "off_p"), "gamma1", "q1"),
                    (("psi", "psi_dot"), ("amp_y", "freq_y", "off_y"), "gamma3", "q2"))
            for axis, (zn, rn, g, q) in enumerate(axes):
                mp = lambda x: mpmath.mpf(float(x))  # noqa: E731
                zp, zv = signals.Z.pick(z, *zn)
                amp, freq, off = signals.REFP.pick(refp, *rn)
                exp = ind[which](mp(t), mp(zp), mp(zv), mp(amp), mp(freq), mp(off), mp(pc[PC.index(g)]),
                                 mp(pc[PC.index(q)]), mp(tp), mp(ts), mp(m))
                model = diag_mp[I_HD[axis]]
                scale = max(abs(exp), mpmath.mpf(1e-3))
                # both at 50 digits with the same inputs: agreement to 1e-40 relative
                assert abs(model - exp) <= mpmath.mpf(10) ** -40 * scale, (kind, which, axis, model, exp)
                # the C gets the double reference r (phase 2 pi f t rounded at t up to ~45 s): 1e-10
                assert abs(diag_c[I_HD[axis]] - float(exp)) <= 1e-10 * float(scale)
    assert checked["live"] > 10 and checked["held"] > 10
