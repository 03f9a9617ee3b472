"""The generated C against an independent, hand-typed NumPy transcription of the chapter.

Everything else in the suite is built from ``models/`` (C, CasADi evaluator and
the 50-digit reference share that source), so a wrong sign in ``models/`` would
pass them all. This file types (5.9)-(5.10), (5.16)-(5.28) and (5.11)'s input
path again, straight from the chapter (h_dot in closed form: the derivative of
q tanh(sigma/q) is sech^2(sigma/q) d sigma/dt with d sigma/dt = -gamma (psi_dot x
+ psi (z_vel - dz_d))), and compares with the compiled generated C at random
points, every psi family, before and after t_s.
"""

from __future__ import annotations

import math

import numpy as np
from heli_ptc.models import signals
from heli_ptc.models.scenario import load_vectors

PC, PP = signals.PC, signals.PP
PHI_NAMES = ("phi1_0", "phi1_1", "phi1_2", "phi2_0", "phi2_1")


def chapter_law(t, z, r, est, pc, pp):
    P = lambda n: pc[PC.index(n)]  # noqa: E731
    tp, ts, m, kind = P("tp"), P("ts"), P("psi_m"), int(P("psi_kind"))
    fam = [lambda x: tp / (tp - x), lambda x: 1 / (tp - x), lambda x: (tp / (tp - x)) ** m][kind]
    dfam = [lambda x: tp / (tp - x) ** 2, lambda x: 1 / (tp - x) ** 2,
            lambda x: m * (tp / (tp - x)) ** (m - 1) * tp / (tp - x) ** 2][kind]
    psi = fam(min(t, ts))
    psid = dfam(t) if t < ts else 0.0
    g1, g2, g3, g4, a1, a2 = (P(n) for n in ("gamma1", "gamma2", "gamma3", "gamma4", "a1", "a2"))
    q1, qp, q2, qy = (P(n) for n in ("q1", "qp", "q2", "qy"))
    xi1 = np.array([[P(f"xi1_{i}{j}") for j in range(3)] for i in range(3)])
    xi2 = np.array([[P(f"xi2_{i}{j}") for j in range(2)] for i in range(2)])
    z = dict(zip(signals.Z.names, z, strict=True))
    r = dict(zip(signals.REF.names, r, strict=True))
    est = dict(zip(signals.EST.names, est, strict=True))
    th, thd, ps, psd = z["theta"], z["theta_dot"], z["psi"], z["psi_dot"]
    phi1 = np.array([est["phi1_0"], est["phi1_1"], est["phi1_2"]])
    phi2 = np.array([est["phi2_0"], est["phi2_1"]])
    x1, x3 = th - r["zd1"], ps - r["zd3"]                               # (5.16), (5.18)
    s1, s2 = -g1 * psi * x1, -g3 * psi * x3                             # (5.20), (5.21)
    h1, h2 = q1 * math.tanh(s1 / q1), q2 * math.tanh(s2 / q2)           # (5.5)
    h1d = (1 - math.tanh(s1 / q1) ** 2) * (-g1 * (psid * x1 + psi * (thd - r["zd1_dot"])))
    h2d = (1 - math.tanh(s2 / q2) ** 2) * (-g3 * (psid * x3 + psi * (psd - r["zd3_dot"])))
    x2, x4 = thd - h1 - r["zd1_dot"], psd - h2 - r["zd3_dot"]           # (5.17), (5.19)
    c, s = math.cos(th), math.sin(th)
    T1 = np.array([-thd, -c, -psd ** 2 * c * s])
    T2 = np.array([-psd, thd * psd * c * s])
    ubp = -a1 * x1 - a1 * T1 @ phi1 - g2 * psi * x2 + h1d + r["zd1_ddot"]   # (5.23)
    uby = -a2 * x3 - a2 * T2 @ phi2 - g4 * psi * x4 + h2d + r["zd3_ddot"]   # (5.24)
    up, uy = est["rho1"] * ubp, est["rho2"] * uby
    hp, hy = qp * math.tanh(up / qp), qy * math.tanh(uy / qy)
    K = np.array([[pp[PP.index("K_pp")], pp[PP.index("K_py")]], [pp[PP.index("K_yp")], pp[PP.index("K_yy")]]])
    V = np.linalg.solve(K, [hp, hy])                                    # (5.14)-(5.15) inverted
    lim = np.array([pp[PP.index("V_max_p")], pp[PP.index("V_max_y")]])
    d1, d2 = xi1 @ T1 * x2, xi2 @ T2 * x4                                # (5.25), (5.26)
    ed = {"phi1_0": d1[0], "phi1_1": d1[1], "phi1_2": d1[2], "phi2_0": d2[0], "phi2_1": d2[1],
          "rho1": -P("ups1") * ubp * x2, "rho2": -P("ups2") * uby * x4}    # (5.27), (5.28)
    est_dot = [ed[n] for n in signals.EST.names]
    diag = {"x1": x1, "x2": x2, "x3": x3, "x4": x4, "sigma1": s1, "sigma2": s2, "h1": h1, "h2": h2, "h1_dot": h1d,
            "h2_dot": h2d, "psi_t": psi, "psi_t_dot": psid, "ubar_p": ubp, "ubar_y": uby}
    return {"u": [up, uy], "hu": [hp, hy], "v_cmd": V, "v": np.clip(V, -lim, lim), "est_dot": est_dot,
            "diag": [diag[n] for n in signals.DIAG.names]}


def chapter_plant(z, V, pp):
    g = {n: pp[PP.index(n)] for n in ("J_p", "J_y", "B_p", "B_y", "m_h", "l_cm", "g", "K_pp", "K_py", "K_yp", "K_yy")}
    Jt = g["J_p"] + g["m_h"] * g["l_cm"] ** 2
    ml2 = g["m_h"] * g["l_cm"] ** 2
    z = dict(zip(signals.Z.names, z, strict=True))
    th, thd, psd = z["theta"], z["theta_dot"], z["psi_dot"]
    thdd = (-g["B_p"] * thd / Jt - ml2 * psd ** 2 * math.sin(th) * math.cos(th) / Jt
            - g["m_h"] * g["g"] * g["l_cm"] * math.cos(th) / Jt
            + g["K_pp"] * V[0] / Jt + g["K_py"] * V[1] / Jt)  # (5.9)
    psdd = (2 * ml2 * psd * math.sin(th) * math.cos(th) * thd / g["J_y"] - g["B_y"] * psd / g["J_y"]
            + g["K_yp"] * V[0] / g["J_y"] + g["K_yy"] * V[1] / g["J_y"])  # (5.10)
    d = {"theta": thd, "theta_dot": thdd, "psi": psd, "psi_dot": psdd}
    return [d[n] for n in signals.Z.names]


def _random_z(rng):
    lim = {"theta": 1.0, "theta_dot": 3.0, "psi": 2.0, "psi_dot": 3.0}
    return np.array(signals.Z.pack({n: rng.uniform(-lim[n], lim[n]) for n in signals.Z.names}))


def test_generated_law_equals_the_chapter_typed_independently(root, clib):
    vec = load_vectors(root / "scenarios" / "paper.json", {"timing.ts": 9.0})
    rng = np.random.default_rng(11)
    pc = vec.pc.copy()
    keys = ("u", "hu", "v_cmd", "v", "est_dot", "diag")
    worst = 0.0
    for it in range(3000):
        t = rng.uniform(0, 12)
        z = _random_z(rng)
        est = np.array(signals.EST.pack({**dict(zip(PHI_NAMES, rng.uniform(-2, 2, 5), strict=True)),
                                         "rho1": rng.uniform(0.01, 1), "rho2": rng.uniform(0.01, 1)}))
        pc[PC.index("psi_kind")] = it % 3
        pc[PC.index("psi_m")] = 1.7
        (r,) = clib.heli_reference(t, vec.refp)
        got = dict(zip(keys, clib.heli_ctrl_step(t, z, r, est, pc, vec.pp), strict=True))
        want = chapter_law(t, z, r, est, pc, vec.pp)
        for k in keys:
            w, g = np.asarray(want[k], dtype=float), got[k]
            err = float(np.max(np.abs(w - g) / (1 + np.abs(w))))
            assert err < 1e-9, (k, it, w, g)
            worst = max(worst, err)
    print(f"\nworst relative difference to the independent transcription: {worst:.2g}")


def test_generated_plant_equals_the_chapter_typed_independently(root, clib):
    vec = load_vectors(root / "scenarios" / "paper.json")
    rng = np.random.default_rng(12)
    for _ in range(500):
        z = _random_z(rng)
        V = rng.uniform([-20, -12], [20, 12])
        (d,) = clib.heli_plant_rhs(z, V, vec.pp)
        np.testing.assert_allclose(d, chapter_plant(z, V, vec.pp), rtol=1e-12, atol=1e-12)


def test_reference_equals_the_chapter(root, clib):
    vec = load_vectors(root / "scenarios" / "paper.json")
    for t in np.linspace(0, 40, 81):
        (r,) = clib.heli_reference(t, vec.refp)
        w = 2 * math.pi * 0.05
        want = [math.radians(15) * math.sin(w * t), math.radians(15) * w * math.cos(w * t),
                -math.radians(15) * w * w * math.sin(w * t), math.radians(10) * math.sin(w * t),
                math.radians(10) * w * math.cos(w * t), -math.radians(10) * w * w * math.sin(w * t)]
        np.testing.assert_allclose(r, want, rtol=1e-12, atol=1e-14)
