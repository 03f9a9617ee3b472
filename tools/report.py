"""The run report: the chapter's Figures 5.3-5.9 redrawn, headline numbers, readings.

:func:`write_report` turns one trajectory file (Parquet or CSV, read by
:func:`heli_ptc.tools.outputs.read`: C simulator, rig log or Python reference;
columns :data:`models.signals.CSV_COLUMNS`) into
``<out_dir>/report.md`` with PNG figures beside it. Every number of the
headline table is computed by :func:`summary` from the trajectory's rows alone,
so a test can recompute and compare them. The figures draw at most
:data:`heli_ptc.tools.outputs.FIGURE_ROWS` rows (the default decimation of the
command line writes about that many).

Definitions used in the table (stated in the report too):

* "at t_p": the first CSV row with t >= t_p; "after t_p": all rows with t >= t_p.
* "clip active": ``|V_cmd_p| > V_max_p`` or ``|V_cmd_y| > V_max_y`` (the amplifier
  limit is exceeded by the command and the hardware clip acts).
* "constraint saturated": ``|hu_p|/q_p > 0.99``, ``|hu_y|/q_y > 0.99``,
  ``|h1|/q1 > 0.99`` or ``|h2|/q2 > 0.99``.
* fractions of time are fractions of CSV rows (the rows are equally spaced).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from heli_ptc.models import signals
from heli_ptc.models.scenario import PARAMETER_FILE, Vectors

SAT_LEVEL = 0.99
"""``|h|/q`` above which a tanh constraint counts as saturated."""

COL: dict[str, int] = {c: i for i, c in enumerate(signals.CSV_COLUMNS)}


def _pc(vec: Vectors, name: str) -> float:
    return float(vec.pc[signals.PC.index(name)])


def _pp(vec: Vectors, name: str) -> float:
    return float(vec.pp[signals.PP.index(name)])


def summary(rows: np.ndarray, vec: Vectors) -> dict[str, float]:
    """Headline numbers of a run, from its CSV rows alone.

    Parameters
    ----------
    rows : ndarray, shape (N, len(CSV_COLUMNS))
        Trajectory rows.
    vec : Vectors
        The scenario (t_p, bounds q, amplifier limits).

    Returns
    -------
    dict of str to float
        Keys: ``x1_at_tp``, ``x3_at_tp`` (rad), ``x1_max_after_tp``,
        ``x3_max_after_tp`` (rad), ``u_p_peak``, ``u_y_peak`` (N m),
        ``V_cmd_p_peak``, ``V_cmd_y_peak``, ``V_p_peak``, ``V_y_peak`` (V),
        ``clip_fraction``, ``sat_fraction`` (1), ``h1_peak``, ``h2_peak``
        (rad/s), ``q1``, ``q2``, ``V_max_p``, ``V_max_y``, ``tp``,
        ``t_end`` and per estimate ``<name>_min`` / ``<name>_max``;
        ``all_finite`` is 1.0 when every value in ``rows`` is finite.
    """
    c = COL
    t = rows[:, c["t"]]
    tp = _pc(vec, "tp")
    after = t >= tp
    s: dict[str, float] = {"tp": tp, "t_end": float(t[-1]) if t.size else math.nan}
    if after.any():
        k = int(np.argmax(after))
        s["x1_at_tp"] = abs(float(rows[k, c["x1"]]))
        s["x3_at_tp"] = abs(float(rows[k, c["x3"]]))
        s["x1_max_after_tp"] = float(np.max(np.abs(rows[after, c["x1"]])))
        s["x3_max_after_tp"] = float(np.max(np.abs(rows[after, c["x3"]])))
    else:
        for key in ("x1_at_tp", "x3_at_tp", "x1_max_after_tp", "x3_max_after_tp"):
            s[key] = math.nan
    for name in ("u_p", "u_y", "V_cmd_p", "V_cmd_y", "V_p", "V_y", "h1", "h2"):
        s[f"{name}_peak"] = float(np.max(np.abs(rows[:, c[name]])))
    vmp, vmy = _pp(vec, "V_max_p"), _pp(vec, "V_max_y")
    q1, q2, qp, qy = (_pc(vec, n) for n in ("q1", "q2", "qp", "qy"))
    s.update(V_max_p=vmp, V_max_y=vmy, q1=q1, q2=q2, qp=qp, qy=qy)
    clip = (np.abs(rows[:, c["V_cmd_p"]]) > vmp) | (np.abs(rows[:, c["V_cmd_y"]]) > vmy)
    sat = ((np.abs(rows[:, c["hu_p"]]) / qp > SAT_LEVEL) | (np.abs(rows[:, c["hu_y"]]) / qy > SAT_LEVEL)
           | (np.abs(rows[:, c["h1"]]) / q1 > SAT_LEVEL) | (np.abs(rows[:, c["h2"]]) / q2 > SAT_LEVEL))
    s["clip_fraction"] = float(np.mean(clip))
    s["sat_fraction"] = float(np.mean(sat))
    for name in signals.EST.names:
        s[f"{name}_min"] = float(np.min(rows[:, c[name]]))
        s[f"{name}_max"] = float(np.max(rows[:, c[name]]))
    s["all_finite"] = 1.0 if np.all(np.isfinite(rows)) else 0.0
    return s


def warnings_for(s: dict[str, float]) -> list[str]:
    """Plain-language warnings for a run summary.

    Parameters
    ----------
    s : dict
        Output of :func:`summary`.

    Returns
    -------
    list of str
        Lines starting with ``WARNING:`` (empty when nothing is wrong).
    """
    w = []
    if s["clip_fraction"] > 0.0:
        w.append(
            f"WARNING: this run violates the amplifier limits: the commanded voltages reach "
            f"|V_cmd_p| = {s['V_cmd_p_peak']:.2f} V (limit {s['V_max_p']:g} V) and "
            f"|V_cmd_y| = {s['V_cmd_y_peak']:.2f} V (limit {s['V_max_y']:g} V); the clip is active "
            f"{100 * s['clip_fraction']:.2f} % of the time. The chapter's law alone does not keep "
            "the voltages feasible here; the plant saw clipped voltages.")
    if s["all_finite"] != 1.0:
        w.append("WARNING: the trajectory contains non-finite values (the simulation diverged).")
    if not (s["x1_max_after_tp"] < math.radians(1.0) and s["x3_max_after_tp"] < math.radians(1.0)):
        w.append(f"WARNING: tracking after t_p is worse than 1 deg (max |x1| = "
                 f"{math.degrees(s['x1_max_after_tp']):.3g} deg, max |x3| = "
                 f"{math.degrees(s['x3_max_after_tp']):.3g} deg).")
    return w


@dataclass(frozen=True)
class Reading:
    """One place where the chapter is silent or inconsistent, and the choice made.

    Parameters
    ----------
    where : str
        What the chapter leaves open or gets wrong.
    key : str
        Scenario key (dotted path) holding the choice, or ``""``.
    default : str
        The product's default reading.
    why : str
        Reason.
    alternative : str
        How to select the other reading (CLI flag).
    """

    where: str
    key: str
    default: str
    why: str
    alternative: str


READINGS: tuple[Reading, ...] = (
    Reading("Table 5.1 thrust-torque constants K_pp, K_yy, K_py", "plant.parameter_set", "quanser",
            "Table 5.1 shifts three K by one row (det K < 0, about 35 V to hover); Quanser's setup script "
            "gives the assignment used", "`--params seed-table`"),
    Reading("units of z1(0) = -20, z3(0) = 12 and the reference amplitudes", "", "degrees (converted to SI)",
            "read as radians the run needs over 100 V", "edit the `_deg` keys of the scenario"),
    Reading("units of the bounds q1 = 10, q2 = 8 of h_1(sigma_1), h_2(sigma_2)", "bounds.q1", "10",
            "rad/s, like the SI model (the angles are read as degrees); 10 deg/s = 0.17 rad/s would saturate "
            "the virtual control and make it a different law", "`--set bounds.q1=0.1745 --set bounds.q2=0.1396`"),
    Reading("psi(t, t_p) (\"Remark 2.12\" is not in the chapter)", "timing.psi_kind", "tp_over",
            "t_p/(t_p - t), psi(0) = 1, satisfies Definition 5.3",
            "`--psi-kind inverse` or `--psi-kind power --psi-m 2`"),
    Reading("law after t_p (reference [112], Remark 1, not given)", "timing.ts", "9.9",
            "psi held at psi(t_s), psi_dot = 0 from t_s: a fixed-gain backstepping law", "`--ts 9.5`"),
    Reading("input path of (5.11): u_p, u_y are torques yet h_p, h_y use the voltage limits 24, 15",
            "input_path", "torque",
            "V = K^-1 [h_p(u_p), h_y(u_y)], then the hardware clip +-24/+-15 V (the tanh bound on torque "
            "cannot enforce the amplifier limit)", "`--input-path tanh_volts` or `--input-path u_volts`"),
    Reading("a1*, a2* (not stated)", "gains.a1", "1", "satisfies a* >= 1/h* for h* = 1",
            "`--set gains.a1=2 --set gains.a2=2`"),
    Reading("Phi_hat(0) (not stated)", "estimates.phi0", "zero",
            "nominal values command 37.5 V (measured, paper scenario)",
            "`--phi0 nominal`"),
    Reading("rho_hat(0) (not stated)", "estimates.rho0", "nominal",
            "nominal 1/b = (J_p + m l^2, J_y); rho_hat(0) = 1 commands over 90 V", "`--rho0-given 1,1`"),
    Reading("\"Xi = 0.1\" (a scalar printed for a matrix gain)", "gains.xi1", "0.1 I", "read as 0.1 times identity",
            "`--set 'gains.xi1=[[0.2,0,0],[0,0.1,0],[0,0,0.1]]'`"),
    Reading("yaw inertia of (5.10)", "plant.yaw_inertia", "seed",
            "J_y as in (5.10) for controller and plant; the Lagrangian gives J_y + m l^2 cos^2 theta",
            "`--set plant.yaw_inertia=\"lagrangian\"` (plant only)"),
    Reading("Figure 5.9 \"required control inputs\" (torques u, labelled as voltages in the text)", "",
            "u_p, u_y plotted in N m; motor voltages V_p, V_y in their own figure with the limits",
            "the chapter conflates u and V", "—"),
    Reading("B_p, B_y units (\"N/V\" in Table 5.1); \"(7.5)\" for (5.10); z_d2 for z_d3 in Assumption 6 / (5.31)",
            "", "N m s/rad; (5.10); z_d3", "typographical", "—"),
)


def _value_str(vec: Vectors, key: str) -> str:
    if not key or key not in vec.values:
        return ""
    v = vec.values[key]
    if isinstance(v, tuple) and v and isinstance(v[0], tuple):
        a = np.array(v)
        if np.array_equal(a, a[0, 0] * np.eye(a.shape[0])):
            return f"{a[0, 0]:g} I"
        return str([list(r) for r in v])
    return f"{v:g}" if isinstance(v, float) else str(v)


def _fmt(x: float, unit: str = "", digits: int = 4) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "n/a"
    return f"{x:.{digits}g}" + (f" {unit}" if unit else "")


def _figures(rows: np.ndarray, vec: Vectors, out_dir: Path, max_points: int | None = None) -> list[tuple[str, str]]:
    import matplotlib
    from heli_ptc.tools.outputs import FIGURE_ROWS

    max_points = FIGURE_ROWS if max_points is None else max_points

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    c = COL
    step = max(1, rows.shape[0] // max_points)
    r = rows[::step]
    if rows.shape[0] and (rows.shape[0] - 1) % step:
        r = np.vstack([r, rows[-1:]])
    t = r[:, c["t"]]
    tp = _pc(vec, "tp")
    ts = _pc(vec, "ts")
    deg = np.degrees
    figs: list[tuple[str, str]] = []

    def mark(ax: Any) -> None:
        ax.axvline(tp, color="k", ls="--", lw=0.8, label=f"t_p = {tp:g} s")
        if ts < tp:
            ax.axvline(ts, color="0.5", ls=":", lw=0.8, label=f"t_s = {ts:g} s")

    def save(fig: Any, name: str, title: str) -> None:
        fig.suptitle(title)
        fig.tight_layout()
        fig.savefig(out_dir / name, dpi=90)
        plt.close(fig)
        figs.append((name, title))

    # 5.3 / 5.4: tracking
    for fname, title, col, ref, lab in (
        ("fig5_3_pitch_tracking.png", f"Figure 5.3: Desired pitch angle tracking with t_p = {tp:g}s",
         "theta", "theta_ref", "pitch"),
        ("fig5_4_yaw_tracking.png", f"Figure 5.4: Desired yaw angle tracking with t_p = {tp:g}s",
         "psi", "psi_ref", "yaw"),
    ):
        fig, ax = plt.subplots(figsize=(7, 3.6))
        ax.plot(t, deg(r[:, c[ref]]), "r--", label=f"desired {lab} (z_d)")
        ax.plot(t, deg(r[:, c[col]]), "b", label=f"{lab} angle")
        mark(ax)
        ax.set_xlabel("t (s)")
        ax.set_ylabel(f"{lab} angle (deg)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
        save(fig, fname, title)

    # 5.5 / 5.6: errors, linear and log
    for fname, title, col in (
        ("fig5_5_pitch_error.png", "Figure 5.5: Pitch angle tracking error x1(t)", "x1"),
        ("fig5_6_yaw_error.png", "Figure 5.6: Yaw angle tracking error x3(t)", "x3"),
    ):
        fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 5.4), sharex=True)
        e = deg(r[:, c[col]])
        a1.plot(t, e, "b")
        mark(a1)
        a1.set_ylabel(f"{col} (deg)")
        a1.grid(True, alpha=0.3)
        a1.legend(fontsize=8)
        a2.semilogy(t, np.maximum(np.abs(e), 1e-16), "b")
        mark(a2)
        a2.set_ylabel(f"|{col}| (deg), log")
        a2.set_xlabel("t (s)")
        a2.grid(True, which="both", alpha=0.3)
        save(fig, fname, title)

    # 5.7 / 5.8: estimates
    for fname, title, names in (
        ("fig5_7_phi1_hat.png", "Figure 5.7: Estimate of Φ̂1", ("phi1_0", "phi1_1", "phi1_2")),
        ("fig5_8_phi2_hat.png", "Figure 5.8: Estimate of Φ̂2", ("phi2_0", "phi2_1")),
        ("fig_rho_hat.png", "Estimates ρ̂1, ρ̂2 (not plotted in the chapter)", ("rho1", "rho2")),
    ):
        fig, ax = plt.subplots(figsize=(7, 3.6))
        for n in names:
            ax.plot(t, r[:, c[n]], label=f"{n} ({signals.EST.entries[signals.EST.index(n)].unit})")
        mark(ax)
        ax.set_xlabel("t (s)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
        save(fig, fname, title)

    # 5.9: u (torques) and the real motor voltages with the amplifier limits
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 5.4), sharex=True)
    for ax, n, q in ((a1, "u_p", "qp"), (a2, "u_y", "qy")):
        ax.plot(t, r[:, c[n]], "b", label=f"{n}")
        ax.plot(t, r[:, c["hu_" + n[-1]]], "g--", lw=0.8, label=f"h({n})")
        qv = _pc(vec, q)
        ax.axhline(qv, color="0.6", lw=0.6, label=f"±{q} = {qv:g} N m")
        ax.axhline(-qv, color="0.6", lw=0.6)
        mark(ax)
        ax.set_ylabel(f"{n} (N m)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    a2.set_xlabel("t (s)")
    save(fig, "fig5_9_control_inputs.png", "Figure 5.9: Required control inputs u_p(t) and u_y(t)")

    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 5.4), sharex=True)
    for ax, n, lim in ((a1, "p", "V_max_p"), (a2, "y", "V_max_y")):
        vm = _pp(vec, lim)
        ax.plot(t, r[:, c[f"V_cmd_{n}"]], color="orange", lw=0.8, label=f"V_cmd_{n} (commanded)")
        ax.plot(t, r[:, c[f"V_{n}"]], "b", label=f"V_{n} (after the clip)")
        ax.axhline(vm, color="r", lw=0.8, label=f"±{vm:g} V")
        ax.axhline(-vm, color="r", lw=0.8)
        mark(ax)
        ax.set_ylabel(f"V_{n} (V)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    a2.set_xlabel("t (s)")
    save(fig, "fig_motor_voltages.png", "Motor voltages V_p, V_y and the amplifier limits")
    return figs


def write_report(csv_path: str | Path, vec: Vectors, out_dir: str | Path,
                 extras: dict[str, Any] | None = None, rows: np.ndarray | None = None) -> Path:
    """Write ``report.md`` and its figures for one run.

    Parameters
    ----------
    csv_path : str or Path
        Trajectory file, ``.parquet`` or ``.csv`` (CSV_COLUMNS first; extra columns are ignored).
    vec : Vectors
        The scenario the run used (after overrides).
    out_dir : str or Path
        Directory to write ``report.md`` and the PNGs into (created).
    extras : dict, optional
        Optional facts measured elsewhere, each shown when present:
        ``title`` (str), ``scenario`` (str, path), ``overrides`` (list of str),
        ``source`` (str, what produced the CSV), ``sim_wall_s`` (float),
        ``symbolic_max_diff`` (float, max ``|C - CasADi|`` over the CSV),
        ``symbolic_rows`` (int), ``stiff`` (dict: ``max_diff`` per state
        name or float, ``times`` list, ``accuracy`` float, ``rtol``),
        ``rig`` (dict of timing statistics, or str), ``rig_note`` (str),
        ``psi_limits`` (list of ``heli_sim --limit`` dicts), ``psi_limits_note`` (str),
        ``rig_realistic`` (list of dicts of :func:`tools.heli.rig_realistic_runs`),
        ``rig_realistic_ts`` (float),
        ``checks`` (list of (name, passed, detail)), ``summary_rows_note`` (str, which rows
        ``rows`` are).
    rows : ndarray, shape (N, len(CSV_COLUMNS)), optional
        The rows of the headline numbers and figures when the file holds fewer (the command line streams
        every ``sim.decimate``-th step from heli_sim and keeps the figures' resolution in the file);
        default: the file's rows.

    Returns
    -------
    Path
        The ``report.md`` written.
    """
    from heli_ptc.tools.outputs import read

    extras = dict(extras or {})
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    file_rows, _extra, meta = read(csv_path)
    rows = file_rows if rows is None else np.asarray(rows, dtype=float)
    if rows.shape[0] < 2:
        raise ValueError(f"{csv_path}: fewer than two rows")
    s = summary(rows, vec)
    warns = warnings_for(s)
    figs = _figures(rows, vec, out)
    d = math.degrees
    L: list[str] = []
    L.append(f"# {extras.get('title', 'Run report')}")
    L.append("")
    L.append(f"- scenario: `{extras.get('scenario', '?')}` — {vec.values.get('name', '')}")
    if extras.get("overrides"):
        L.append("- overrides: " + ", ".join(f"`{o}`" for o in extras["overrides"]))
    L.append(f"- trajectory: `{Path(csv_path).name}` ({rows.shape[0]} rows, t = {rows[0, 0]:g} .. "
             f"{rows[-1, 0]:g} s), produced by {extras.get('source', 'unknown')}"
             + (f" ({file_rows.shape[0]} rows in the file, every {meta['decimate']}-th step)"
                if meta.get("decimate") else "")
             + (f"; scenario sha256 `{meta['scenario_sha256'][:12]}`" if meta.get("scenario_sha256") else "")
             + (f", generated/ input hash `{meta['manifest_input_hash'][:12]}`"
                if meta.get("manifest_input_hash") else ""))
    L.append(f"- parameter set `{vec.values.get('plant.parameter_set')}`, input path "
             f"`{vec.values.get('input_path')}`, psi `{vec.values.get('timing.psi_kind')}`, "
             f"t_p = {s['tp']:g} s, t_s = {_pc(vec, 'ts'):g} s, dt = {vec.dt:g} s, "
             f"mode `{vec.values.get('sim.mode', 'continuous')}`")
    if (pf := vec.values.get(PARAMETER_FILE)) is not None:
        L.append(f"- parameter file `{pf.path}` ({pf.name or 'no name'}; plant.<name> overrides on top): "
                 + "; ".join(f"{n} = {p.value:.6g} {p.unit} ({p.source})" for n, p in pf.values.items()))
    L.append("")
    if warns:
        L += [w + "\n" for w in warns]
    else:
        L.append("No warnings: voltages within the amplifier limits, trajectory finite, tracking within 1 deg "
                 "after t_p.")
        L.append("")
    checks = extras.get("checks") or []
    if checks:
        L += ["## Checks", "", "| check | result | detail |", "|---|---|---|"]
        for name, ok, detail in checks:
            cell = str(detail).replace("|", "\\|").replace("\n", " ")
            L.append(f"| {name} | {'PASS' if ok else 'FAIL'} | {cell} |")
        L.append("")

    L += ["## Headline numbers", "",
          "Computed from the trajectory rows alone (`tools.report.summary`"
          + (f"; rows: {extras['summary_rows_note']}" if extras.get("summary_rows_note") else "")
          + "). \"At t_p\" is the first row with "
          "t >= t_p; \"after t_p\" all rows with t >= t_p. *Clip active*: |V_cmd_p| > V_max_p or "
          "|V_cmd_y| > V_max_y. *Constraint saturated*: |hu_p|/q_p, |hu_y|/q_y, |h1|/q1 or |h2|/q2 "
          f"above {SAT_LEVEL}. Fractions of time are fractions of (equally spaced) rows.", "",
          "| quantity | value |", "|---|---|"]
    T = L.append
    T(f"| \\|x1\\| at t_p | {_fmt(d(s['x1_at_tp']), 'deg')} ({_fmt(s['x1_at_tp'], 'rad')}) |")
    T(f"| \\|x3\\| at t_p | {_fmt(d(s['x3_at_tp']), 'deg')} ({_fmt(s['x3_at_tp'], 'rad')}) |")
    T(f"| max \\|x1\\| after t_p | {_fmt(d(s['x1_max_after_tp']), 'deg')} |")
    T(f"| max \\|x3\\| after t_p | {_fmt(d(s['x3_max_after_tp']), 'deg')} |")
    T(f"| peak \\|u_p\\|, \\|u_y\\| | {_fmt(s['u_p_peak'], 'N m')}, {_fmt(s['u_y_peak'], 'N m')} |")
    T(f"| peak \\|V_cmd_p\\|, \\|V_cmd_y\\| (commanded) | {_fmt(s['V_cmd_p_peak'], 'V')} (limit "
      f"{s['V_max_p']:g}), {_fmt(s['V_cmd_y_peak'], 'V')} (limit {s['V_max_y']:g}) |")
    T(f"| peak \\|V_p\\|, \\|V_y\\| (after the clip) | {_fmt(s['V_p_peak'], 'V')}, {_fmt(s['V_y_peak'], 'V')} |")
    T(f"| time with the clip active | {100 * s['clip_fraction']:.3f} % |")
    T(f"| time with a constraint saturated | {100 * s['sat_fraction']:.3f} % |")
    T(f"| peak \\|h1\\| vs q1 | {_fmt(s['h1_peak'], 'rad/s')} vs {s['q1']:g} rad/s |")
    T(f"| peak \\|h2\\| vs q2 | {_fmt(s['h2_peak'], 'rad/s')} vs {s['q2']:g} rad/s |")
    for e in signals.EST.entries:
        T(f"| range of {e.name} | [{_fmt(s[e.name + '_min'])}, {_fmt(s[e.name + '_max'])}] {e.unit} |")
    if "symbolic_max_diff" in extras:
        T(f"| symbolic (CasADi RK4) vs C, max \\|diff\\| over {extras.get('symbolic_rows', rows.shape[0])} "
          f"rows, all columns | {extras['symbolic_max_diff']:.3g} (0 expected in the equivalence build) |")
    st = extras.get("stiff")
    if st:
        T(f"| C vs stiff reference (Radau, rtol {st.get('rtol', 0):g}), max \\|diff\\| of the state at "
          f"t = {', '.join(f'{x:g}' for x in st.get('times', []))} s | {st['max_diff']:.3g} "
          f"(stiff solver's own accuracy about {st.get('accuracy', math.nan):.2g}) |")
        if st.get("note"):
            T(f"| note on the stiff comparison | {st['note']} |")
    if "sim_wall_s" in extras:
        sim_t = float(rows[-1, 0] - rows[0, 0])
        wall = float(extras["sim_wall_s"])
        T(f"| simulator wall time | {wall:.3f} s for {sim_t:g} s simulated "
          f"(real-time factor {sim_t / wall if wall > 0 else math.inf:.1f}x) |")
    L.append("")

    rig = extras.get("rig")
    if rig:
        L += ["## Rig loop timing", ""]
        if extras.get("rig_note"):
            L += [extras["rig_note"], ""]
        if isinstance(rig, dict):
            L += ["| statistic | value |", "|---|---|"]
            L += [f"| {k} | {str(v).replace('|', chr(92) + '|')} |" for k, v in rig.items()]
        else:
            L += ["```", str(rig).rstrip(), "```"]
        L.append("")

    L += rig_capacity_section(extras, vec, out)

    for sec in extras.get("sections") or []:  # further studies, each a Markdown section
        L += [sec.rstrip(), ""]

    L += ["## Figures", ""]
    for name, title in figs:
        L += [f"### {title}", "", f"![{title}]({name})", ""]
    L.append("Angles in degrees; tracking errors in linear and log scale; dashed line t_p, dotted t_s.")
    L.append("")

    L += ["## Readings we had to choose", "",
          "Where the chapter is silent or inconsistent (see README and docs/rig-facts.md), this run used:", "",
          "| where | scenario key | default | this run | why | alternative |", "|---|---|---|---|---|---|"]
    for rd in READINGS:
        this = _value_str(vec, rd.key)
        mark_ = "" if not this or this == rd.default else " **(non-default)**"
        key = f"`{rd.key}`" if rd.key else "—"
        L.append(f"| {rd.where} | {key} | {rd.default} | {this or rd.default}{mark_} | {rd.why} | "
                 f"{rd.alternative} |")
    L.append("")
    path = out / "report.md"
    path.write_text("\n".join(L), encoding="utf-8")
    return path


#: Columns of the psi-limit table: the ``heli_sim --limit --sensing`` values, in order, and their headings.
LIMIT_COLUMNS: tuple[tuple[str, str], ...] = (("ideal", "ideal sensing"), ("filter", "velocity filter"),
                                             ("kalman", "Kalman estimator"))


def _none_carried(r: dict[str, Any] | None) -> bool:
    return bool(r) and r["ts_max"] == 0.0 and r.get("ts_unstable", 1.0) == 0.0


def rig_capacity_figure(rr: list[dict[str, Any]], vec: Vectors, out_dir: Path) -> tuple[str, str] | None:
    """Pitch error vs time on a log scale, continuous vs rig-realistic, per estimator (issue 12 item 5).

    Parameters
    ----------
    rr : list of dict
        Rows of :func:`heli_ptc.tools.heli.rig_realistic_runs` with a ``trace`` (max ``|x1|`` per bin).
    vec : Vectors
        The scenario (t_p).
    out_dir : Path
        Where to write ``fig_rig_capacity_pitch_error.png``.

    Returns
    -------
    (name, title) or None
        None when no row has a trace.
    """
    runs = [r for r in rr if r.get("rc", 1) == 0 and r.get("trace") and r["trace"][0]]
    if not runs:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from heli_ptc.tools.heli import rr_label

    fig, ax = plt.subplots(figsize=(9, 4.5))
    for r in runs:
        t, e = (np.asarray(x, dtype=float) for x in r["trace"])
        ls = "-" if r["mode"] == "continuous" else ("--" if r.get("noise_counts", 0) > 0 else "-")
        ax.semilogy(t, np.maximum(e, 1e-8), ls=ls, lw=0.9, label=rr_label(r))
    ax.axvline(_pc(vec, "tp"), color="k", ls="--", lw=0.8, label="t_p")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("max |x1| per 50 ms (deg)")
    ax.grid(True, which="both", lw=0.3)
    ax.legend(fontsize=7, ncol=2)
    name, title = "fig_rig_capacity_pitch_error.png", "Pitch tracking error, continuous vs rig-realistic, per estimator"
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(out_dir / name, dpi=90)
    plt.close(fig)
    return name, title


def rig_capacity_section(extras: dict, vec: Vectors, out_dir: Path | None = None) -> list[str]:
    """What the rig can carry, per estimator: the psi-limit table and continuous vs rig-realistic tracking.

    Parameters
    ----------
    extras : dict
        ``psi_limits``, ``psi_limits_note``, ``rig_realistic``, ``rig_realistic_ts``
        (see :func:`write_report`); missing keys leave their table out.
    vec : Vectors
        The scenario (its configured t_s, for the ratio column).
    out_dir : Path, optional
        Where to write the pitch-error figure (:func:`rig_capacity_figure`); None: no figure.

    Returns
    -------
    list of str
        Markdown lines (empty when there is nothing to show).
    """
    L: list[str] = []
    lim = extras.get("psi_limits") or []
    rr = extras.get("rig_realistic") or []
    if not lim and not rr:
        return L
    L += ["## What the rig can carry, per estimator", ""]
    if lim:
        ts_cfg = _pc(vec, "ts")
        tp = _pc(vec, "tp")
        psi_cfg = tp / (tp - ts_cfg) if int(_pc(vec, "psi_kind")) == 0 else math.nan
        own = str(vec.values["rig.estimator"])
        own_delay = int(vec.values["rig.delay_samples"])
        # (sensing, delay, heading): the columns without delay, then those with a one-sample delay
        present = [(k, d, h + (", delay 1" if d else "")) for d in (0, 1) for k, h in LIMIT_COLUMNS
                   if any(r["sensing"] == k and r.get("delay_samples", 0) == d for r in lim)]
        delay_note = (" Columns \"delay 1\": with a one-sample computation delay (`rig.delay_samples = 1`, "
                      "`heli_sim --delay 1`: the volts computed at t_k are written at t_{k+1}, the plant and the "
                      "estimator's prediction hold the volts of t_{k-1}; models/sampled.py `step_delayed`, "
                      "`step_kalman_delayed`)." if any(d for _, d, _ in present) else "")
        L += ["Latest freeze time t_s (largest held psi) whose sampled loop is carried: perturbations decay "
              "(largest Lyapunov exponent of the fast part < 0) and the amplifier clip is active on under 1 % of "
              "the samples from t_s + 0.5 s on. Ideal sensing: the exact state at the samples (the sample period "
              "alone); velocity filter: encoder angles and the 20 Hz Tustin filter's rates (`rig.estimator = "
              "\"filter\"`); Kalman estimator: the law on the estimator's posterior, its prediction driven by the "
              "written volts (`rig.estimator = \"kalman\"`, `estimator.*`; models/sampled.py `step_kalman`). "
              + (extras.get("psi_limits_note") or "") + "." + delay_note + " heli_rig and heli_sim --mode rig "
              "refuse a timing.ts beyond the column of their `rig.estimator` and `rig.delay_samples` at their rate "
              f"(this scenario: {own}" + (", delay 1" if own_delay else "") + "; `--allow-unsafe-gain` "
              "overrides).", "",
              "| rate (Hz) | " + " | ".join(f"{h}: t_s max (s) | psi max" for _, _, h in present)
              + f" | configured psi ({psi_cfg:.4g}) / {own}" + (", delay 1" if own_delay else "") + " limit |",
              "|---|" + "---|---|" * len(present) + "---|"]
        by = {(r["sensing"], float(r["rate_hz"]), r.get("delay_samples", 0)): r for r in lim}
        for rate in sorted({float(r["rate_hz"]) for r in lim}):
            cells = []
            for k, d, _ in present:
                r = by.get((k, rate, d))
                cells += (["none (not even t_s = 0)", "-"] if _none_carried(r) else
                          [format(r["ts_max"], ".3f") if r else "-", format(r["psi_max"], ".4g") if r else "-"])
            f = by.get((own, rate, own_delay))
            ratio = (f"{psi_cfg / f['psi_max']:.3g}" if f and math.isfinite(psi_cfg) and not _none_carried(f)
                     else "-")
            L.append(f"| {rate:g} | " + " | ".join(cells) + f" | {ratio} |")
        L.append("")
    if rr:
        L += ["Continuous (controller in every RK4 stage, exact state) vs rig-realistic (`heli_sim --mode rig`: "
              "the rig's encoders rounded to counts, its estimator, checks and volts write path, clip, cable gain "
              "and DAC), each estimator at the t_s the rig would run it with (held psi 0.8 x that estimator's "
              "limit at the rig's rate, never later than the scenario's t_s; the continuous run at the same t_s; "
              "\"delay 1\": with a one-sample computation delay, at 0.8 x the delayed limit). "
              "Errors: max |angle - reference| of the true plant state from t_p on; volts: what reaches the "
              "motors; clip: law command beyond the amplifier limit; dV: median |V_p| change per sample after "
              "t_s + 0.5 s; noise: seeded Gaussian encoder noise (counts, `--noise-counts`).", "",
              "| run | t_s (s) | noise (counts) | max pitch error (deg) | max yaw error (deg) | peak V_p, V_y (V) | "
              "clip | dV median (V) | wall (s) |", "|---|---|---|---|---|---|---|---|---|"]
        from heli_ptc.tools.heli import rr_label

        for r in rr:
            name = rr_label(r).split(",")[0]
            head = f"| {name} | {r.get('ts', math.nan):.3f} | {r.get('noise_counts', 0.0):g} |"
            if r.get("rc", 0) != 0:
                L.append(f"{head} exit {r['rc']} | | | | | |")
                continue
            dv = "-" if not math.isfinite(r.get("dV_median", math.nan)) else f"{r['dV_median']:.3g}"
            L.append(f"{head} {r['e_theta_deg']:.3g} | {r['e_psi_deg']:.3g} | "
                     f"{r['V_p_peak']:.3g}, {r['V_y_peak']:.3g} | {100 * r['clip_fraction']:.2f} % | {dv} | "
                     f"{r['wall_s']:.2f} |")
        L.append("")
        fig = rig_capacity_figure(rr, vec, out_dir) if out_dir is not None else None
        if fig is not None:
            L += [f"![{fig[1]}]({fig[0]})", ""]
    return L
