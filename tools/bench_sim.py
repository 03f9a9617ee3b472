"""Benchmarks of the variable-step simulator (issue 13), called by :mod:`heli_ptc.tools.bench`.

For each scenario (the paper's; a faster reference: 0.5 Hz, larger amplitudes; t_p = 3 s): a truth
trajectory (SciPy Radau at rtol 1e-12, atol 1e-14, tools/reference.stiff_trajectory) on the 10 ms output
grid, then for each simulator the loosest tolerance of a sweep whose max-norm state error on that grid is
<= :data:`TARGET`, and its wall time, measured interleaved (one repetition of every subject in turn; medians):

* heli_sim rodas5p (whole process: start-up, scenario parse, 10 ms CSV rows) and the same run in-process
  through tools/sim_api.simulate;
* CasADi ``integrator('cvodes')`` on heli_cl_rhs, split at t_s, outputs on the same grid, with and without
  a JIT-compiled right-hand side (construction not timed; the baseline of ../shared/baselines/cvodes_paper.py,
  reproduced here);
* heli_sim RK4 at the scenario's dt (1e-4), its error stated;
* SciPy Radau (CasADi rhs and Jacobian from Python), in the interleaved timing when a tolerance of its sweep
  reaches the target (else its one sweep run, at a larger error, says so).

Also: 1,000 paper runs with perturbed initial states through simulate() vs heli_sim's own run time.
"""

from __future__ import annotations

import json
import statistics
import subprocess
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from heli_ptc.models import scenario, signals

from heli_ptc import ROOT

PAPER = ROOT / "scenarios" / "paper.json"
TARGET = 1e-8
GRID_DECIMATE = 100  # rows every 100 dt = 10 ms
_FAST = {"reference": {"pitch_freq_hz": 0.5, "yaw_freq_hz": 0.5, "pitch_amp_deg": 30.0, "yaw_amp_deg": 60.0}}
#: name -> (scenario changes, horizon in s, truth by Radau (True) or RODAS5P at rtol 1e-12 (False)).
#: The fast reference saturates both amplifiers (located clip switches); from about 10.6 s on its yaw
#: estimate rho2 winds up under the clip (51 at t_s, 1e4 at 30 s) and the loop chatters across the
#: limit on a 1e-8 s scale (eigenvalues -2.6e7 1/s passing, +2.6e5 1/s clipped, measured): Radau's
#: located switches take hours there, so the 30 s run's truth is RODAS5P at 1e-12, and the part Radau
#: can check (0..10.5 s: 18 switches, 27 s of Radau) is a scenario of its own.
SCENARIOS: dict[str, tuple[dict[str, dict[str, Any]], float, bool]] = {
    "paper": ({}, 30.0, True),
    "fast: 0.5 Hz, pitch 30 deg, yaw 60 deg": (_FAST, 30.0, False),
    "fast, 0..10.5 s (before the windup)": (_FAST, 10.5, True),
    "t_p = 3 s, t_s = 2.9 s": ({"timing": {"tp": 3.0, "ts": 2.9}}, 30.0, False),
}
RODAS_RTOLS = (1e-6, 3e-7, 1e-7, 5e-8, 2e-8, 1e-8, 3e-9, 1e-9, 3e-10, 1e-10, 3e-11, 1e-11)
CVODES_RTOLS = (1e-7, 3e-8, 1e-8, 3e-9, 1e-9, 3e-10, 1e-10, 3e-11, 1e-11)
RADAU_RTOLS = (1e-7, 3e-8, 1e-8, 3e-9, 1e-9)


def _scenario_file(tmp: Path, name: str, changes: dict[str, dict[str, Any]], t_end: float) -> Path:
    d = json.loads(PAPER.read_text())
    for sect, kv in changes.items():
        d[sect].update(kv)
    d["sim"]["t_end"] = t_end
    p = tmp / f"bench_{abs(hash(name)) % 10**8}.json"
    p.write_text(json.dumps(d))
    return p


def _wall(cmd: list[str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True)
    return time.perf_counter() - t0


class _Cvodes:
    """CasADi cvodes on heli_cl_rhs, split at t_s, outputs on a grid."""

    def __init__(self, vec: scenario.Vectors, grid: np.ndarray, rtol: float, jit: bool) -> None:
        import casadi as ca
        from heli_ptc.codegen.exports import build, by_name
        f = build(by_name("heli_cl_rhs"), {"cse": True})
        t = ca.SX.sym("t")
        x = ca.SX.sym("x", signals.X.size)
        dae = {"t": t, "x": x, "ode": f(t, x, vec.refp, vec.pc, vec.pp, vec.pp_true)}
        ts = float(vec.pc[signals.PC.index("ts")])
        opt: dict[str, Any] = {"reltol": rtol, "abstol": rtol * 1e-2, "max_num_steps": 10**7}
        if jit:
            opt.update({"jit": True, "compiler": "shell", "jit_options": {"flags": ["-O2"]}})
        g1 = [float(s) for s in grid if 0.0 < s < ts] + [ts]
        g2 = [float(s) for s in grid if s > ts]
        self.n1 = sum(1 for s in grid if 0.0 < s <= ts)
        self.i1 = ca.integrator("I1", "cvodes", dae, 0.0, g1, opt)
        self.i2 = ca.integrator("I2", "cvodes", dae, ts, g2, opt)
        self.x0 = vec.x0

    def __call__(self) -> np.ndarray:
        xa = np.array(self.i1(x0=self.x0)["xf"])
        xb = np.array(self.i2(x0=xa[:, -1])["xf"])
        return np.vstack([self.x0[None, :], xa.T[:self.n1], xb.T])

    def stats(self) -> dict[str, float]:
        s = [self.i1.stats(), self.i2.stats()]
        return {k: float(sum(q.get(k, 0) for q in s)) for k in ("nsteps", "nfevals", "nlinsetups", "netfails")}


def _pick(sweep: list[tuple[float, float]]) -> float | None:
    """The loosest tolerance whose error is <= TARGET."""
    ok = [tol for tol, err in sweep if err <= TARGET]
    return max(ok) if ok else None


def one_scenario(name: str, changes: dict[str, dict[str, Any]], t_end: float, sim: Path, tmp: Path, reps: int,
                 log: Callable[[str], None], radau_truth: bool = True) -> dict[str, Any]:
    """Measure every simulator on one scenario (see the module docstring)."""
    from heli_ptc.tools import reference as R
    from heli_ptc.tools import sim_api
    from scipy.integrate import solve_ivp  # noqa: F401  (the Radau reference needs SciPy)

    path = _scenario_file(tmp, name, changes, t_end)
    vec = scenario.load_vectors(path)
    n = int(round(vec.t_end / vec.dt))
    grid = np.arange(0, n + 1, GRID_DECIMATE) * vec.dt
    t0 = time.perf_counter()
    if radau_truth:
        log(f"{name}: Radau truth (rtol 1e-12)")
        truth = R.stiff_trajectory(vec, grid, rtol=1e-12, atol=1e-14).x
    else:  # Radau would take minutes to hours here (SCENARIOS): RODAS5P at rtol 1e-12 instead
        log(f"{name}: rodas5p truth (rtol 1e-12)")
        truth = sim_api.simulate(vec, "rodas5p", decimate=GRID_DECIMATE, rtol=1e-12, atol=1e-14).x
    t_truth = time.perf_counter() - t0

    def err(x: np.ndarray) -> float:
        return float(np.max(np.abs(np.asarray(x) - truth)))

    ts = float(vec.pc[signals.PC.index("ts")])
    tp = float(vec.pc[signals.PC.index("tp")])
    windows = {"t < t_s - 0.05": grid < ts - 0.05, "around t_s": (grid >= ts - 0.05) & (grid < tp),
               "t >= t_p": grid >= tp}
    out: dict[str, Any] = {"name": name, "t_end": t_end, "t_truth": t_truth,
                           "truth": "Radau rtol 1e-12" if radau_truth else "RODAS5P rtol 1e-12"}
    # rodas5p sweep (in-process: the same arithmetic as heli_sim, bit for bit)
    sweep = []
    for rtol in RODAS_RTOLS:
        r = sim_api.simulate(vec, "rodas5p", decimate=GRID_DECIMATE, rtol=rtol, atol=rtol * 1e-2)
        sweep.append((rtol, err(r.x)))
    out["rodas_sweep"] = sweep
    rtol = _pick(sweep) or min(RODAS_RTOLS)
    rod = sim_api.simulate(vec, "rodas5p", decimate=GRID_DECIMATE, rtol=rtol, atol=rtol * 1e-2)
    e_rows = np.abs(rod.x - truth).max(axis=1)
    out.update(rodas_rtol=rtol, rodas_err=err(rod.x), rodas_stats=rod.stats,
               rodas_windows={k: float(e_rows[m].max()) if m.any() else float("nan") for k, m in windows.items()})
    rpath = path.with_name(path.stem + "_rodas.json")
    d = json.loads(path.read_text())
    d["sim"].update(integrator="rodas5p", rtol=rtol, atol=rtol * 1e-2)
    rpath.write_text(json.dumps(d))
    # the clip: fraction of rows whose commanded voltage exceeds the amplifier limit
    rows = R.diagnostics(vec, grid, rod.x)
    vmax = [float(vec.pp[signals.PP.index(k)]) for k in ("V_max_p", "V_max_y")]
    clip = np.mean((np.abs(rows[:, R.COL["V_cmd_p"]]) > vmax[0]) | (np.abs(rows[:, R.COL["V_cmd_y"]]) > vmax[1]))
    out["clip_fraction"] = float(clip)
    # cvodes sweeps (with and without jit)
    log(f"{name}: cvodes sweeps")
    for jit in (False, True):
        sw = []
        for tol in CVODES_RTOLS:
            c = _Cvodes(vec, grid, tol, jit)
            sw.append((tol, err(c())))
            if sw[-1][1] <= TARGET:
                break
        tol = _pick(sw)
        out[f"cvodes{'_jit' if jit else ''}"] = {"sweep": sw, "rtol": tol}
    # Radau sweep
    log(f"{name}: Radau sweep")
    rsw = []
    for tol in RADAU_RTOLS if radau_truth else ():
        t0 = time.perf_counter()
        e = err(R.stiff_trajectory(vec, grid, rtol=tol, atol=tol * 1e-2).x)
        rsw.append((tol, e, time.perf_counter() - t0))
        if e <= TARGET:
            break
    out["radau"] = ({"sweep": rsw, "rtol": rsw[-1][0], "wall": rsw[-1][2], "err": rsw[-1][1]} if rsw else None)
    # RK4 error on the same grid
    rk = sim_api.simulate(vec, "rk4", decimate=GRID_DECIMATE)
    out["rk4_err"] = err(rk.x)
    # interleaved timing
    log(f"{name}: timing")
    subj: dict[str, Callable[[], object]] = {
        "heli_sim rodas5p": lambda: _wall([str(sim), str(rpath), "-o", str(tmp / "r.csv"), "--decimate",
                                           str(GRID_DECIMATE)]),
        "simulate() rodas5p": lambda: sim_api.simulate(vec, "rodas5p", decimate=GRID_DECIMATE, rtol=rtol,
                                                       atol=rtol * 1e-2),
        "heli_sim rk4": lambda: _wall([str(sim), str(path), "-o", str(tmp / "k.csv"), "--decimate",
                                       str(GRID_DECIMATE)]),
        # like for like with simulate() rodas5p: the fixed-step RK4 in-process, the same grid
        "simulate() rk4": lambda: sim_api.simulate(vec, "rk4", decimate=GRID_DECIMATE),
    }
    ra = out["radau"]
    if ra is not None and ra["err"] <= TARGET:  # Radau at its matched tolerance: interleaved like the others
        subj["SciPy Radau"] = lambda: R.stiff_trajectory(vec, grid, rtol=ra["rtol"], atol=ra["rtol"] * 1e-2)
    cv = {}
    for jit in (False, True):
        key = f"cvodes{'_jit' if jit else ''}"
        if out[key]["rtol"] is not None:
            cv[key] = _Cvodes(vec, grid, out[key]["rtol"], jit)
            cv[key]()
            subj[f"CasADi cvodes{' + jit' if jit else ''}"] = cv[key]
            out[key]["stats"] = cv[key].stats()
    times: dict[str, list[float]] = {k: [] for k in subj}
    for _ in range(reps):
        for k, fn in subj.items():
            t0 = time.perf_counter()
            v = fn()
            w = time.perf_counter() - t0
            times[k].append(v if isinstance(v, float) else w)
    out["times"] = {k: statistics.median(v) for k, v in times.items()}
    out["ratios"] = {k: statistics.median([a / b for a, b in zip(times[k], times["heli_sim rodas5p"], strict=True)])
                     for k in times}
    out["ratios_inproc"] = {k: statistics.median([a / b for a, b in zip(times[k], times["simulate() rodas5p"],
                                                                       strict=True)]) for k in times}
    return out


def many_runs(sim: Path, tmp: Path, n: int, log: Callable[[str], None]) -> dict[str, float]:
    """``n`` paper runs with perturbed initial states through simulate(), vs heli_sim's own run time."""
    from heli_ptc.tools import sim_api

    vec = scenario.load_vectors(PAPER)
    rtol = 5e-8
    d = json.loads(PAPER.read_text())
    d["sim"].update(integrator="rodas5p", rtol=rtol, atol=rtol * 1e-2)
    p = tmp / "many.json"
    p.write_text(json.dumps(d))
    rng = np.random.default_rng(13)
    log(f"{n} perturbed paper runs through simulate()")
    t0 = time.perf_counter()
    for _ in range(n):
        x0 = vec.x0.copy()
        for s in ("theta", "psi"):
            x0[signals.X.index(s)] += rng.normal(0.0, 0.02)
        sim_api.simulate(vec, "rodas5p", x0=x0, decimate=1000, rtol=rtol, atol=rtol * 1e-2)
    per = (time.perf_counter() - t0) / n
    c = statistics.median(_wall([str(sim), str(p), "-o", str(tmp / "m.csv"), "--decimate", "1000"])
                          for _ in range(21))
    return {"n": n, "per_run": per, "heli_sim": c, "ratio": per / c}


def run(sim: Path, tmp: Path, quick: bool, log: Callable[[str], None]) -> dict[str, Any]:
    """All integrator benchmarks (quick: the paper scenario over 12 s, few repetitions)."""
    res: dict[str, Any] = {"target": TARGET, "scenarios": []}
    items = list(SCENARIOS.items())[:1] if quick else list(SCENARIOS.items())
    from heli_ptc.tools.sim_api import SimulationError

    for name, (ch, t_end, radau_truth) in items:
        try:
            res["scenarios"].append(one_scenario(name, ch, 12.0 if quick else t_end, sim, tmp, 3 if quick else 7,
                                                 log, radau_truth=radau_truth))
        except SimulationError as e:  # reported, not hidden
            log(f"{name}: FAILED: {e}")
            res["scenarios"].append({"name": name, "failed": str(e)})
    res["many"] = many_runs(sim, tmp, 20 if quick else 1000, log)
    return res


def summary_rows(res: dict[str, Any], verdict: Callable[[float, float, bool], str]) -> list[str]:
    """Rows of the report's summary table: the issue's goals, per scenario."""
    L = []
    for s in res["scenarios"]:
        if "failed" in s:
            L.append(f"| simulate() rodas5p, {s['name']} | — | failed: {s['failed']} | runs | missed |")
            continue
        r, t = s["ratios_inproc"], s["times"]
        rel = "<=" if s["rodas_err"] <= res["target"] else "> (no rtol of the sweep reached)"
        what = f"simulate() rodas5p, {s['name']}, error {s['rodas_err']:.1e} {rel} {res['target']:g}"
        for label, goal in (("CasADi cvodes + jit", 3.0), ("heli_sim rk4", 20.0)):
            if label in r:
                L.append(f"| {what}: {t['simulate() rodas5p'] * 1e3:.1f} ms | {label} {t[label] * 1e3:.1f} ms | "
                         f"{r[label]:.2f}x faster | >= {goal:g}x | {verdict(r[label], goal, False)} |")
            else:
                L.append(f"| {what} | {label}: no tolerance reached the error | — | >= {goal:g}x | not measured |")
        if s["radau"] is not None:
            if "SciPy Radau" in r:  # interleaved, median of per-repetition ratios
                rr, label = r["SciPy Radau"], f"SciPy Radau {t['SciPy Radau']:.2f} s"
            else:  # one run, and Radau did not reach the target: a comparison at unequal error
                rr = s["radau"]["wall"] / t["simulate() rodas5p"]
                label = f"SciPy Radau {s['radau']['wall']:.2f} s (one run, its error {s['radau']['err']:.1e})"
            L.append(f"| {what} | {label} | {rr:.0f}x faster | >= 100x | {verdict(rr, 100.0, False)} |")
        if "simulate() rk4" in r:  # both in-process: the comparison without process start-up and CSV rows
            rk = r["simulate() rk4"]
            L.append(f"| {what}: {t['simulate() rodas5p'] * 1e3:.1f} ms | simulate() rk4 (in-process, like for "
                     f"like) {t['simulate() rk4'] * 1e3:.1f} ms | {rk:.2f}x faster | >= 20x "
                     f"| {verdict(rk, 20.0, False)} |")
        rh = s["ratios"]["heli_sim rk4"]
        L.append(f"| heli_sim rodas5p process, {s['name']}: {t['heli_sim rodas5p'] * 1e3:.1f} ms | heli_sim rk4 "
                 f"{t['heli_sim rk4'] * 1e3:.1f} ms | {rh:.1f}x faster | >= 20x | {verdict(rh, 20.0, False)} |")
    m = res["many"]
    L.append(f"| simulate(), {m['n']} perturbed paper runs: {m['per_run'] * 1e3:.2f} ms per run | heli_sim "
             f"process {m['heli_sim'] * 1e3:.2f} ms | {m['ratio']:.2f}x | <= 1.2x | {verdict(m['ratio'], 1.2, True)} |")
    return L


def render(res: dict[str, Any]) -> list[str]:
    """Markdown lines of the integrator section."""
    tgt = res["target"]
    L = ["## Variable-step simulator (issue 13)", "",
         f"Accuracy matched: each simulator at the loosest tolerance of its sweep whose max-norm state error on "
         f"the 10 ms output grid, against the scenario's truth (SciPy Radau at rtol 1e-12/atol 1e-14 unless "
         f"stated), is <= {tgt:g} (atol = rtol x "
         f"1e-2 everywhere). Times interleaved, medians; heli_sim = the whole process (start-up, parse, 10 ms "
         f"CSV rows); simulate() and CasADi cvodes = in-process calls (construction not timed). Ratios: "
         f"median of per-repetition ratios.", ""]
    for s in res["scenarios"]:
        if "failed" in s:
            L += [f"### {s['name']}", "", f"rodas5p FAILED: {s['failed']}.", ""]
            continue
        st = s["rodas_stats"]
        t = s["times"]
        L += [f"### {s['name']} ({s['t_end']:g} s; amplifier clip active at {100 * s['clip_fraction']:.1f}% of "
              f"rows)", "",
              "| simulator | tolerance | error | wall | heli_sim rodas5p faster by | simulate() faster by |",
              "|---|---|---|---|---|---|",
              f"| heli_sim rodas5p | rtol {s['rodas_rtol']:g} | {s['rodas_err']:.1e} | "
              f"{t['heli_sim rodas5p'] * 1e3:.1f} ms | 1 | {s['ratios_inproc']['heli_sim rodas5p']:.2f}x |",
              f"| simulate() rodas5p | same | same | {t['simulate() rodas5p'] * 1e3:.1f} ms | "
              f"{s['ratios']['simulate() rodas5p']:.2f}x | 1 |"]
        for key, label in (("cvodes", "CasADi cvodes"), ("cvodes_jit", "CasADi cvodes + jit")):
            c = s[key]
            if c["rtol"] is None:
                L.append(f"| {label} | none of {', '.join(f'{a:g}' for a, _ in c['sweep'])} reached {tgt:g} "
                         f"(best {min(e for _, e in c['sweep']):.1e}) | | | | |")
                continue
            e = dict(c["sweep"])[c["rtol"]]
            L.append(f"| {label} | reltol {c['rtol']:g} | {e:.1e} | {t[label] * 1e3:.1f} ms | "
                     f"{s['ratios'][label]:.2f}x | {s['ratios_inproc'][label]:.2f}x |")
        L.append(f"| heli_sim rk4, dt 1e-4 | fixed | {s['rk4_err']:.1e} | {t['heli_sim rk4'] * 1e3:.1f} ms | "
                 f"{s['ratios']['heli_sim rk4']:.1f}x | {s['ratios_inproc']['heli_sim rk4']:.1f}x |")
        if "simulate() rk4" in t:
            L.append(f"| simulate() rk4, dt 1e-4 | fixed | same | {t['simulate() rk4'] * 1e3:.1f} ms | "
                     f"{s['ratios']['simulate() rk4']:.1f}x | {s['ratios_inproc']['simulate() rk4']:.1f}x |")
        ra = s["radau"]
        if ra is not None:
            if "SciPy Radau" in t:
                L.append(f"| SciPy Radau | rtol {ra['rtol']:g} | {ra['err']:.1e} | {t['SciPy Radau'] * 1e3:.0f} ms | "
                         f"{s['ratios']['SciPy Radau']:.0f}x | {s['ratios_inproc']['SciPy Radau']:.0f}x |")
            else:
                L.append(f"| SciPy Radau | rtol {ra['rtol']:g} | {ra['err']:.1e} | {ra['wall'] * 1e3:.0f} ms (one run) "
                         f"| {ra['wall'] / t['heli_sim rodas5p']:.0f}x | {ra['wall'] / t['simulate() rodas5p']:.0f}x |")
        L += ["", f"- rodas5p counts: {st['steps']} steps, {st['rejected']} rejected (+{st['failed']} failed), "
              f"{st['rhs_evals']} rhs evaluations, {st['jac_evals']} Jacobians, {st['lu']} LU factorisations; "
              f"h in [{st['h_min']:.2g}, {st['h_max']:.2g}] s; smallest pivot ratio {st['min_pivot']:.2g}; "
              f"{st['events']} located switches of the amplifier clip ({st['clip_evals']} margin evaluations, "
              f"largest margin past the surface {st['max_overshoot']:.1e} V).",
              "- rodas5p error by window: " + ", ".join(f"{k}: {v:.1e}" for k, v in s["rodas_windows"].items())
              + "; sweep (rtol, error): " + ", ".join(f"({a:g}, {e:.1e})" for a, e in s["rodas_sweep"]) + "."]
        for key in ("cvodes", "cvodes_jit"):
            c = s[key]
            if "stats" in c:
                cs = c["stats"]
                L.append(f"- {key}: {cs['nsteps']:.0f} steps, {cs['nfevals']:.0f} rhs evaluations, "
                         f"{cs['nlinsetups']:.0f} linear-solver setups, {cs['netfails']:.0f} error-test failures; "
                         "sweep: " + ", ".join(f"({a:g}, {e:.1e})" for a, e in c["sweep"]) + ".")
        if ra is not None:
            L.append("- Radau sweep (rtol, error, s): " + ", ".join(f"({a:g}, {e:.1e}, {w:.2f})"
                                                                  for a, e, w in ra["sweep"]) + ".")
        L.append(f"- Errors against {s['truth']} (that run took {s['t_truth']:.0f} s).")
        L.append("")
    m = res.get("many")  # absent in a run of chosen scenarios only (main)
    if m is None:
        return L
    L += [f"- {m['n']} paper runs (rtol 5e-8) with perturbed initial angles (sigma 0.02 rad) through "
          f"simulate(): {m['per_run'] * 1e3:.2f} ms per run; heli_sim's own run (process) "
          f"{m['heli_sim'] * 1e3:.2f} ms: ratio {m['ratio']:.2f} (goal <= 1.2).", ""]
    return L


def main(argv: list[str] | None = None) -> int:
    """Chosen scenarios of this section alone (the measurement behind a change; ``make bench`` stays the source).

    ``python -m heli_ptc.tools.bench_sim [--scenario NAME ...] [--reps N]``: NAME a key of :data:`SCENARIOS`
    or its first word (``paper``, ``fast``, ``t_p``); prints the section's lines for those scenarios (the
    perturbed-runs line only without ``--scenario``).

    Parameters
    ----------
    argv : list of str, optional
        Arguments (default ``sys.argv[1:]``).

    Returns
    -------
    int
        0, or 2 for an unknown scenario name.
    """
    import argparse
    import sys
    import tempfile

    from heli_ptc.tools import harness

    ap = argparse.ArgumentParser(prog="python -m heli_ptc.tools.bench_sim", description=main.__doc__)
    ap.add_argument("--scenario", action="append", default=[], help="a key of SCENARIOS or its first word")
    ap.add_argument("--reps", type=int, default=7, help="interleaved repetitions (default 7, as make bench)")
    a = ap.parse_args(argv)
    if a.reps < 1:
        ap.error(f"--reps: expected >= 1, got {a.reps}")
    chosen = []
    for want in a.scenario:
        hit = [k for k in SCENARIOS if k == want or k.split()[0].rstrip(",:") == want]
        if not hit:
            print(f"--scenario: {want!r} is none of {', '.join(repr(k) for k in SCENARIOS)}", file=sys.stderr)
            return 2
        chosen += [k for k in hit if k not in chosen]
    sim = harness.build("equiv") / "heli_sim"

    def log(msg: str) -> None:
        print(msg, file=sys.stderr, flush=True)

    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        if not chosen:
            res = run(sim, tmp, False, log)
        else:
            res = {"target": TARGET, "scenarios": [one_scenario(k, *SCENARIOS[k][:2], sim, tmp, a.reps, log,
                                                                radau_truth=SCENARIOS[k][2]) for k in chosen]}
    print("\n".join(render(res)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
