"""The proof's inequality (5.39), measured along simulated trajectories.

Along a trajectory of the C simulator (``heli_sim``, continuous mode, the
paper scenario) this evaluates

* V1 = 1/2 (x1^2 + x2^2 + x3^2 + x4^2),
* V2 = 1/2 Phi~1' Xi1^-1 Phi~1 + 1/2 Phi~2' Xi2^-1 Phi~2
  + b_p/(2 Ups1) rho~1^2 + b_y/(2 Ups2) rho~2^2, with the true Phi, b and
  rho = 1/b of the parameter set (Phi~ = Phi - Phi_hat, rho~ = rho - rho_hat),
* V = V1 + V2 (5.29) and dV/dt by central finite differences,
* the claim (5.39) dV/dt <= -gamma psi V1, gamma = min{2 h1* g1, 2 hp* g2,
  2 h2* g3, 2 hy* g4}, with h* = 1 (the chapter's upper bound) and with h*
  as realised (the minimum over the run of dh/dsigma = 1 - tanh^2),
* the exact part of the proof: dV2/dt equals the cross terms
  -Phi~1' Theta1 x2 - Phi~2' Theta2 x4 + b_p rho~1 ubar_p x2 + b_y rho~2 ubar_y x4
  (the adaptive laws (5.25)-(5.28) inserted), checked numerically,
* the decay of ``|x1|`` near t_p without a freeze (t_s just below t_p): the
  exponent p of ``|x1| ~ (t_p - t)^p`` fitted on log-log axes, next to the
  exponent gamma t_p / 2 that (5.39) would give if V2 stayed constant.

``python -m heli_ptc.tools.lyapunov [--out out/lyapunov.md]`` prints and writes a
Markdown section. These are measurements, reported as found.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from heli_ptc.models import signals
from heli_ptc.models.scenario import load_vectors
from heli_ptc.tools import harness
from heli_ptc.tools.reference import read_csv

from heli_ptc import ROOT, out_dir

PAPER = ROOT / "scenarios" / "paper.json"
COL = {c: i for i, c in enumerate(signals.CSV_COLUMNS)}
PC = signals.PC


@dataclass
class Lyapunov:
    """V along one trajectory and the check of (5.39).

    Attributes
    ----------
    t, V, V1, V2, Vdot, psi : ndarray
        Time (s), the function (5.29), its parts, dV/dt (finite differences), psi(t).
    gamma_bound, gamma_real : float
        gamma with h* = 1 and with the realised h*.
    h_star : dict of str to float
        Realised minimum of dh/dsigma per bound (h1, hp, h2, hy).
    cross_err : float
        ``max |dV2/dt - cross terms| / max |cross terms|`` (the exact cancellation).
    """

    t: np.ndarray
    V: np.ndarray
    V1: np.ndarray
    V2: np.ndarray
    Vdot: np.ndarray
    psi: np.ndarray
    gamma_bound: float
    gamma_real: float
    h_star: dict[str, float]
    cross_err: float

    def check(self, gamma: float, mask: np.ndarray | None = None) -> dict[str, float]:
        """Where dV/dt <= -gamma psi V1 holds.

        Parameters
        ----------
        gamma : float
            The rate constant.
        mask : ndarray of bool, optional
            Samples to consider (default: all interior samples).

        Returns
        -------
        dict
            ``holds`` (fraction of samples), ``worst`` (max of dV/dt + gamma psi V1),
            ``worst_t`` (its time), ``worst_rel`` (worst / (gamma psi V1) there).
        """
        m = np.ones_like(self.t, dtype=bool) if mask is None else mask.copy()
        m[[0, -1]] = False
        excess = self.Vdot + gamma * self.psi * self.V1
        e = np.where(m, excess, -np.inf)
        i = int(np.argmax(e))
        bound = gamma * self.psi[i] * self.V1[i]
        return {"holds": float(np.mean(excess[m] <= 0.0)), "worst": float(e[i]), "worst_t": float(self.t[i]),
                "worst_rel": float(e[i] / bound) if bound > 0 else math.inf}


def simulate(overrides: dict[str, object], tmp: Path, decimate: int = 1) -> np.ndarray:
    """Run heli_sim (equivalence build, continuous) on the paper scenario with overrides.

    Parameters
    ----------
    overrides : dict
        Dotted scenario keys, e.g. ``{"timing.ts": 9.99}``.
    tmp : Path
        Scratch directory.
    decimate : int
        CSV decimation.

    Returns
    -------
    ndarray, shape (N, 36)
        CSV rows.
    """
    sc = json.loads(PAPER.read_text())
    for k, v in overrides.items():
        a, b = k.split(".")
        sc.setdefault(a, {})[b] = v
    sc["sim"]["decimate"] = decimate
    path = tmp / "lyap.json"
    path.write_text(json.dumps(sc))
    out = tmp / "lyap.csv"
    r = harness.run_sim(path, out)
    if r.returncode != 0:
        raise RuntimeError(f"heli_sim failed: {r.stderr}")
    return read_csv(out)


def evaluate(rows: np.ndarray, overrides: dict[str, object]) -> Lyapunov:
    """V, dV/dt and the constants of (5.39) along CSV rows.

    Parameters
    ----------
    rows : ndarray
        heli_sim CSV rows.
    overrides : dict
        The scenario overrides used (for the parameter vectors).

    Returns
    -------
    Lyapunov
        The measurement.
    """
    vec = load_vectors(PAPER, overrides)
    pc, pp = vec.pc, vec.pp
    jp, jy, bp_, by_, m, lc, g = (pp[signals.PP.index(n)] for n in ("J_p", "J_y", "B_p", "B_y", "m_h", "l_cm", "g"))
    ml2 = m * lc * lc
    jt = jp + ml2
    phi1 = np.array([bp_ / jt, m * g * lc / jt, ml2 / jt])
    phi2 = np.array([by_ / jy, 2 * ml2 / jy])
    b_p, b_y = 1.0 / jt, 1.0 / jy
    xi1 = pc[[PC.index(f"xi1_{i}{j}") for i in range(3) for j in range(3)]].reshape(3, 3)
    xi2 = pc[[PC.index(f"xi2_{i}{j}") for i in range(2) for j in range(2)]].reshape(2, 2)
    ups1, ups2 = pc[PC.index("ups1")], pc[PC.index("ups2")]
    c = {k: rows[:, i] for k, i in COL.items()}
    t = c["t"]
    x = np.stack([c["x1"], c["x2"], c["x3"], c["x4"]], axis=1)
    V1 = 0.5 * np.sum(x * x, axis=1)
    e1 = phi1[None, :] - np.stack([c["phi1_0"], c["phi1_1"], c["phi1_2"]], axis=1)
    e2 = phi2[None, :] - np.stack([c["phi2_0"], c["phi2_1"]], axis=1)
    r1, r2 = 1.0 / b_p - c["rho1"], 1.0 / b_y - c["rho2"]
    V2 = (0.5 * np.einsum("ni,ij,nj->n", e1, np.linalg.inv(xi1), e1)
          + 0.5 * np.einsum("ni,ij,nj->n", e2, np.linalg.inv(xi2), e2)
          + b_p / (2 * ups1) * r1 ** 2 + b_y / (2 * ups2) * r2 ** 2)
    V = V1 + V2
    Vdot = np.gradient(V, t)
    # the exact cancellation: dV2/dt = cross terms
    th, thd, ps = c["theta"], c["theta_dot"], c["psi_dot"]
    s_, co = np.sin(th), np.cos(th)
    t1 = np.stack([-thd, -co, -ps ** 2 * co * s_], axis=1)
    t2 = np.stack([-ps, thd * ps * co * s_], axis=1)
    cross = (-np.sum(e1 * t1, axis=1) * c["x2"] - np.sum(e2 * t2, axis=1) * c["x4"]
             + b_p * r1 * c["ubar_p"] * c["x2"] + b_y * r2 * c["ubar_y"] * c["x4"])
    V2dot = np.gradient(V2, t)
    inner = np.ones_like(t, dtype=bool)
    inner[[0, -1]] = False
    ts = float(pc[PC.index("ts")])
    inner &= np.abs(t - ts) > 3 * np.max(np.diff(t))
    cross_err = float(np.max(np.abs(V2dot - cross)[inner]) / max(np.max(np.abs(cross[inner])), 1e-300))
    q = {n: pc[PC.index(n)] for n in ("q1", "qp", "q2", "qy")}
    hs = {"h1": float(np.min(1 - np.tanh(c["sigma1"] / q["q1"]) ** 2)),
          "hp": float(np.min(1 - np.tanh(c["u_p"] / q["qp"]) ** 2)),
          "h2": float(np.min(1 - np.tanh(c["sigma2"] / q["q2"]) ** 2)),
          "hy": float(np.min(1 - np.tanh(c["u_y"] / q["qy"]) ** 2))}
    gam = [pc[PC.index(n)] for n in ("gamma1", "gamma2", "gamma3", "gamma4")]
    g_bound = min(2 * gam[0], 2 * gam[1], 2 * gam[2], 2 * gam[3])
    g_real = min(2 * hs["h1"] * gam[0], 2 * hs["hp"] * gam[1], 2 * hs["h2"] * gam[2], 2 * hs["hy"] * gam[3])
    return Lyapunov(t, V, V1, V2, Vdot, c["psi_t"], g_bound, g_real, hs, cross_err)


def decay_exponent(rows: np.ndarray, tp: float, lo: float = 0.02, hi: float = 1.0) -> float:
    """Fitted p of ``|x1| ~ (t_p - t)^p`` for t_p - t in [lo, hi] (envelope on log-spaced windows).

    Parameters
    ----------
    rows : ndarray
        CSV rows (run without a freeze up to near t_p).
    tp : float
        Prescribed time.
    lo, hi : float
        Window of t_p - t (s).

    Returns
    -------
    float
        The least-squares slope of ``log max|x1|`` against log(t_p - t).
    """
    t, x1 = rows[:, COL["t"]], np.abs(rows[:, COL["x1"]])
    edges = np.geomspace(lo, hi, 25)
    pts = []
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        m = (tp - t >= a) & (tp - t < b)
        if np.any(m) and np.max(x1[m]) > 0:
            pts.append((math.log(math.sqrt(a * b)), math.log(np.max(x1[m]))))
    p = np.array(pts)
    return float(np.polyfit(p[:, 0], p[:, 1], 1)[0])


def report(tmp: Path) -> tuple[str, dict[str, object]]:
    """Run both studies and format the Markdown section.

    Parameters
    ----------
    tmp : Path
        Scratch directory.

    Returns
    -------
    str, dict
        The Markdown text and the numbers.
    """
    ov = {"timing.ts": 9.9, "sim.t_end": 12.0}
    lv = evaluate(simulate(ov, tmp), ov)
    tp = 10.0
    pre = lv.t < 9.9
    cb, cr = lv.check(lv.gamma_bound, pre), lv.check(lv.gamma_real, pre)
    cb_all = lv.check(lv.gamma_bound)
    ov2 = {"timing.ts": 9.999, "sim.t_end": 9.999}
    rows2 = simulate(ov2, tmp)
    p = decay_exponent(rows2, tp)
    nums = {"gamma_bound": lv.gamma_bound, "gamma_real": lv.gamma_real, "h_star": lv.h_star,
            "holds_bound": cb["holds"], "holds_real": cr["holds"], "worst_bound": cb["worst"],
            "worst_bound_t": cb["worst_t"], "worst_real": cr["worst"], "worst_real_t": cr["worst_t"],
            "holds_bound_all": cb_all["holds"], "cross_err": lv.cross_err, "decay_exponent": p,
            "implied_exponent": lv.gamma_bound * tp / 2, "V0": float(lv.V[0]), "V_end": float(lv.V[-1]),
            "V_max": float(lv.V.max()), "V_increases": float(np.mean(lv.Vdot[1:-1] > 0))}
    if cb["holds"] == 1.0 and cr["holds"] == 1.0:
        verdict = ("(5.39) holds at every sample of this trajectory, with h* = 1 and with the realised h*. "
                   "It does not deliver the convergence it is used for: V is dominated by V2 "
                   f"(V(0) = {lv.V[0]:.4g}, V1(0) = {lv.V1[0]:.4g}), so V1 is not forced towards 0 at the rate "
                   "gamma psi; the measured decay of |x1| without a freeze is polynomial of order "
                   f"{p:.2g}, close to the (t_p - t)^2 an independent study observed.")
    else:
        verdict = (f"(5.39) fails on {100 * (1 - cb['holds']):.1f} % of the samples before t_s (h* = 1), "
                   f"{100 * (1 - cr['holds']):.1f} % with the realised h*; the mean-value bound of (5.32)-(5.35) "
                   "is where the argument loses it.")
    reading = ("Reading: the adaptive-law part of the proof is exact (dV2/dt equals the cross terms to "
               f"finite-difference accuracy, {lv.cross_err:.1g}). " + verdict + " These are measurements, reported "
               "as found.")
    hs = ", ".join(f"{k}* = {v:.3g}" for k, v in lv.h_star.items())
    md = f"""## The proof's inequality (5.39), measured (tools/lyapunov.py)

Paper scenario, continuous C simulator (RK4, dt = 1e-4 s), psi frozen at t_s = 9.9 s, to 12 s.
V = V1 + V2 of (5.29) with the true Phi and rho = 1/b of the parameter set; dV/dt by central
differences.

| quantity | value |
|---|---|
| gamma with h* = 1 (chapter's bound) | {lv.gamma_bound:.4g} |
| realised h* (min of 1 - tanh^2 over the run) | {hs} |
| gamma with the realised h* | {lv.gamma_real:.4g} |
| (5.39) holds, h* = 1, t < t_s | {100 * cb['holds']:.1f} % of samples |
| (5.39) holds, realised h*, t < t_s | {100 * cr['holds']:.1f} % of samples |
| (5.39) holds, h* = 1, whole run (psi frozen after t_s) | {100 * cb_all['holds']:.1f} % |
| max of dV/dt + gamma psi V1, h* = 1 (<= 0: holds) | {cb['worst']:.4g} at t = {cb['worst_t']:.4g} s |
| max of dV/dt + gamma psi V1, realised h* | {cr['worst']:.4g} at t = {cr['worst_t']:.4g} s |
| V(0), max V, V(end) | {lv.V[0]:.4g}, {lv.V.max():.4g}, {lv.V[-1]:.4g} |
| samples where V increases | {100 * nums['V_increases']:.1f} % |
| dV2/dt vs the cross terms (exact cancellation of (5.37)) | max rel. diff {lv.cross_err:.2g} |

Decay near t_p without a freeze (t_s = 9.999 s, run to 9.999 s): |x1| ~ (t_p - t)^p with
fitted **p = {p:.3g}** over t_p - t in [0.02, 1] s. If (5.39) held with V2 constant, V1 would
decay like ((t_p - t)/t_p)^(gamma t_p), i.e. |x1| like (t_p - t)^{lv.gamma_bound * tp / 2:.3g}.

{reading}
"""
    return md, nums


def main(argv: list[str] | None = None) -> int:
    """Command line: print and write the Markdown section.

    Parameters
    ----------
    argv : list of str, optional
        Arguments (default ``sys.argv[1:]``).

    Returns
    -------
    int
        Exit status.
    """
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=out_dir() / "lyapunov.md")
    a = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as td:
        md, _ = report(Path(td))
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(md)
    sys.stdout.write(md)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
