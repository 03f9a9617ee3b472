"""``python -m heli_ptc.tools.heli``: the command line over the whole toolchain.

Subcommands: ``generate``, ``check``, ``build``, ``sim``, ``report``, ``rig``,
``demo``, ``bench``. Paths inside the checkout are resolved from the
repository root, so the tool works from any directory; scenario and CSV
paths given on the command line are taken relative to the current directory.

Exit codes: 0 success, 1 a check or a step failed, 2 usage error or bad input.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from heli_ptc import ROOT

DEFAULT_SCENARIO = ROOT / "scenarios" / "paper.json"
OUT = ROOT / "out"
RIG_RATE_HZ_DEFAULT = 1000.0
RIG_PSI_MARGIN = 0.8
"""The demo's rig run holds psi at this fraction of the largest psi the sample rate carries."""
STIFF_TIMES = (1.0, 5.0, 9.0, 10.0, 15.0, 20.0, 30.0)
"""Times at which the demo compares the C run with the stiff reference (s)."""
STIFF_TOL = 1e-6
"""Max |C - stiff| of the state (SI) the demo accepts (RK4 at 0.1 ms matches to about 8 digits)."""


class UsageError(Exception):
    """Bad input on the command line or in a scenario (exit code 2)."""


class StepFailed(Exception):
    """A step could not be carried out (exit code 1)."""


def say(msg: str) -> None:
    """Print a progress line immediately.

    Parameters
    ----------
    msg : str
        The line.
    """
    print(msg, flush=True)


# ---------------------------------------------------------------- scenarios --

def _parse_json_value(text: str) -> Any:
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text  # bare words are strings: --set plant.yaw_inertia=lagrangian


def _floats(text: str, n: int, flag: str) -> list[float]:
    try:
        vals = [float(x) for x in text.split(",")]
    except ValueError:
        raise UsageError(f"{flag}: expected {n} comma-separated numbers, got {text!r}") from None
    if len(vals) != n:
        raise UsageError(f"{flag}: expected {n} comma-separated numbers, got {text!r}")
    return vals


def overrides_from(args: argparse.Namespace) -> dict[str, Any]:
    """Scenario overrides (dotted path -> value) from the reading flags.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments (see :func:`_add_scenario_args`).

    Returns
    -------
    dict
        Value by dotted scenario path, in the order given.
    """
    o: dict[str, Any] = {}
    simple = (("params", "plant.parameter_set"), ("phi0", "estimates.phi0"), ("input_path", "input_path"),
              ("psi_kind", "timing.psi_kind"), ("psi_m", "timing.psi_m"), ("ts", "timing.ts"),
              ("tp", "timing.tp"), ("t_end", "sim.t_end"), ("dt", "sim.dt"), ("mode", "sim.mode"),
              ("yaw_inertia", "plant.yaw_inertia"))
    for attr, key in simple:
        v = getattr(args, attr, None)
        if v is not None:
            o[key] = v
    if getattr(args, "rho0_given", None):
        o["estimates.rho0"] = "given"
        o["estimates.rho"] = _floats(args.rho0_given, 2, "--rho0-given")
    for item in getattr(args, "set", None) or []:
        if "=" not in item:
            raise UsageError(f"--set: expected key=value, got {item!r}")
        k, v = item.split("=", 1)
        o[k.strip()] = _parse_json_value(v)
    return o


def resolve_input(path: str) -> Path:
    """A path from the command line, relative to the current directory.

    Parameters
    ----------
    path : str
        As typed.

    Returns
    -------
    Path
        Absolute path (must exist).
    """
    p = Path(path).expanduser()
    p = p if p.is_absolute() else Path.cwd() / p
    if not p.exists():
        raise UsageError(f"{path}: no such file")
    return p.resolve()


def _slug(overrides: dict[str, Any]) -> str:
    parts = []
    for k, v in overrides.items():
        val = json.dumps(v) if not isinstance(v, str) else v
        parts.append(f"{k.split('.')[-1]}-{val}")
    s = re.sub(r"[^A-Za-z0-9._-]+", "_", "+".join(parts))
    return s[:80].strip("_")


class Run:
    """A scenario with overrides, validated, and where its outputs go.

    Parameters
    ----------
    scenario : Path
        Scenario file.
    overrides : dict
        Dotted-path overrides.
    out_dir : Path, optional
        Output directory (default ``out/<scenario stem>[+<overrides>]``).
    """

    def __init__(self, scenario: Path, overrides: dict[str, Any], out_dir: Path | None = None) -> None:
        from heli_ptc.models import scenario as sc

        self.scenario = scenario
        self.overrides = dict(overrides)
        try:
            self.vec = sc.load_vectors(scenario, self.overrides)
        except sc.ScenarioError as e:
            raise UsageError(str(e)) from None
        name = scenario.stem + (f"+{_slug(self.overrides)}" if self.overrides else "")
        self.out = out_dir if out_dir is not None else OUT / name

    @property
    def override_strs(self) -> list[str]:
        """The overrides as ``key=json`` strings."""
        return [f"{k}={json.dumps(v)}" for k, v in self.overrides.items()]

    def scenario_for_c(self, extra: dict[str, Any] | None = None, name: str = "scenario.json") -> Path:
        """The effective scenario as a JSON file in the output directory (for the C binaries).

        Parameters
        ----------
        extra : dict, optional
            Further dotted-path overrides for this file only.
        name : str
            File name inside the output directory.

        Returns
        -------
        Path
            The file written (validated by the Python reader first).
        """
        from heli_ptc.models import scenario as sc

        raw = sc.read_json(self.scenario)
        try:
            raw = sc.anchor_parameter_file(sc.with_overrides(raw, {**self.overrides, **(extra or {})}),
                                           str(self.scenario))  # written to another directory
            sc.validate(raw)
        except sc.ScenarioError as e:
            raise UsageError(str(e)) from None
        self.out.mkdir(parents=True, exist_ok=True)
        p = self.out / name
        p.write_text(json.dumps(raw, indent=2) + "\n", encoding="utf-8")
        return p

    def rel(self, p: Path) -> str:
        """``p`` relative to the repository root when inside it."""
        return rel(p)


def rel(p: Path) -> str:
    """A path relative to the repository root when inside it.

    Parameters
    ----------
    p : Path
        Any path.

    Returns
    -------
    str
        Relative POSIX path, or ``p`` unchanged when outside the checkout.
    """
    try:
        return p.resolve().relative_to(ROOT).as_posix()
    except ValueError:
        return str(p)


# ----------------------------------------------------------------- C harness --

def harness_bin(config: str) -> Path:
    """Build (or find up to date) the C harness and return its binary directory.

    Parameters
    ----------
    config : {"equiv", "rig"}
        Build configuration.

    Returns
    -------
    Path
        Directory holding ``heli_sim`` / ``heli_rig``.

    Raises
    ------
    StepFailed
        The harness is not present yet or does not build.
    """
    try:
        from heli_ptc.tools import harness
    except ImportError as e:
        raise StepFailed(f"the C harness is not available (tools/harness.py: {e}); nothing to run the "
                         "C simulator with") from None
    try:
        return Path(harness.build(config=config))
    except Exception as e:  # noqa: BLE001 - report any build failure as a failed step
        raise StepFailed(f"building the C harness ({config}) failed: {e}") from None


def _binary(config: str, name: str) -> Path:
    b = harness_bin(config) / name
    if not b.exists():
        raise StepFailed(f"{b}: not built by tools.harness.build({config!r})")
    return b


def run_c_sim(run: Run, csv: Path, decimate: int | None = None, mode: str | None = None) -> float:
    """Run ``heli_sim`` (equivalence build) on a run's scenario.

    Parameters
    ----------
    run : Run
        The scenario and its output directory.
    csv : Path
        Output CSV.
    decimate : int, optional
        Every n-th step (default: the scenario's ``sim.decimate``).
    mode : str, optional
        ``continuous`` or ``sampled`` (default: the scenario's).

    Returns
    -------
    float
        Wall time of the simulator process (s).
    """
    exe = _binary("equiv", "heli_sim")
    scen = run.scenario_for_c()
    cmd = [str(exe), str(scen), "-o", str(csv)]
    if decimate is not None:
        cmd += ["--decimate", str(decimate)]
    if mode is not None:
        cmd += ["--mode", mode]
    t0 = time.perf_counter()
    r = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if r.returncode != 0:
        raise StepFailed(f"heli_sim exited with {r.returncode}:\n{r.stderr.strip() or r.stdout.strip()}")
    return wall


def run_c_rig(run: Run, extra: dict[str, Any], run_time: float, log: Path | None) -> tuple[int, str]:
    """Run ``heli_rig`` (rig build) on a scenario.

    Parameters
    ----------
    run : Run
        The scenario.
    extra : dict
        Further overrides for the rig configuration (e.g. ``timing.ts``).
    run_time : float
        Seconds to run.
    log : Path, optional
        CSV log.

    Returns
    -------
    returncode : int
        Exit code of ``heli_rig``.
    output : str
        Its standard output and error (timing statistics).
    """
    exe = _binary("rig", "heli_rig")
    cfg = run.scenario_for_c(extra, name="rig_scenario.json")
    cmd = [str(exe), str(cfg), "--run-time", f"{run_time:g}"]
    if log is not None:
        cmd += ["--log", str(log)]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=max(60.0, 10 * run_time))
    return r.returncode, (r.stdout + ("\n" + r.stderr if r.stderr.strip() else "")).strip()


# ----------------------------------------------------------------- commands --

def cmd_generate(args: argparse.Namespace) -> int:
    """Regenerate generated/ from models/."""
    from heli_ptc.codegen.__main__ import main as codegen_main

    return codegen_main(["generate"])


def cmd_check(args: argparse.Namespace) -> int:
    """Fail when generated/ does not match models/."""
    from heli_ptc.codegen.__main__ import main as codegen_main

    return codegen_main(["check"])


def cmd_build(args: argparse.Namespace) -> int:
    """Build the C harness."""
    for cfg in (["equiv", "rig"] if args.config == "all" else [args.config]):
        d = harness_bin(cfg)
        say(f"build: harness ({cfg}) in {rel(d)}")
    return 0


def cmd_sim(args: argparse.Namespace) -> int:
    """Simulate a scenario in the C simulator (or, labelled, the CasADi reference)."""
    run = Run(resolve_input(args.scenario), overrides_from(args), _out_arg(args))
    csv = Path(args.output).resolve() if args.output else run.out / ("reference.csv" if args.reference else "sim.csv")
    csv.parent.mkdir(parents=True, exist_ok=True)
    if args.reference:
        from heli_ptc.tools import reference as R

        say("sim: Python reference (CasADi RK4 iterated in CasADi), not the C simulator")
        t0 = time.perf_counter()
        dec = args.decimate or int(run.vec.values["sim.decimate"])
        R.write_csv(csv, R.reference_rows(run.vec, dec))
        wall = time.perf_counter() - t0
    else:
        wall = run_c_sim(run, csv, args.decimate, args.mode)
    say(f"sim: wrote {run.rel(csv)} ({run.vec.t_end:g} s simulated in {wall:.2f} s wall)")
    return 0


def cmd_report(args: argparse.Namespace) -> int:
    """Write the report of a trajectory CSV."""
    from heli_ptc.tools import report
    from heli_ptc.tools.reference import CsvError

    run = Run(resolve_input(args.scenario), overrides_from(args), _out_arg(args))
    csv = resolve_input(args.csv) if args.csv else run.out / "sim.csv"
    if not args.csv and not csv.exists() and (run.out / "reference.csv").exists():
        csv = run.out / "reference.csv"
        say(f"report: no C run in {run.rel(run.out)}; reporting the Python reference {run.rel(csv)}")
    if not csv.exists():
        raise UsageError(f"{run.rel(csv)}: no such CSV (run `python -m heli_ptc.tools.heli sim` first or pass --csv)")
    try:
        p = report.write_report(csv, run.vec, run.out, {"scenario": run.rel(run.scenario),
                                                        "overrides": run.override_strs,
                                                        "source": "the Python CasADi reference"
                                                        if csv.name == "reference.csv" else run.rel(csv)})
    except (CsvError, ValueError) as e:
        raise UsageError(str(e)) from None
    say(f"report: {run.rel(p)}")
    return 0


def c_limit(run: Run, rate_hz: float, sensing: str) -> dict[str, Any]:
    """What a sample rate carries, from the C limit tool ``heli_sim --limit``.

    The same code (harness/src/limit.c, the algorithm of
    tests/sampling_oracle.py (the test oracle)) that ``heli_rig`` runs as its gain check.

    Parameters
    ----------
    run : Run
        The scenario.
    rate_hz : float
        Sample rate (Hz).
    sensing : {"ideal", "filter"}
        Sensing model.

    Returns
    -------
    dict
        The ``--limit`` JSON (``rate_hz``, ``sensing``, ``ts_max``, ``psi_max``,
        ``ts_unstable``, ``lyapunov_at``, ``runs``, ``cpu_s``).
    """
    exe = _binary("equiv", "heli_sim")
    scen = run.scenario_for_c(name="limit_scenario.json")
    p = subprocess.run([str(exe), str(scen), "--limit", "--rate", f"{rate_hz:g}", "--sensing", sensing],
                       capture_output=True, text=True, timeout=600)
    if p.returncode != 0:
        raise StepFailed(f"heli_sim --limit --rate {rate_hz:g} --sensing {sensing} exited {p.returncode}: "
                         f"{p.stderr.strip()}")
    return json.loads(p.stdout)


def rig_ts(run: Run, rate_hz: float) -> tuple[float, str]:
    """The freeze time the rig demo uses, computed from what the sample rate carries.

    The limit is :func:`c_limit` with the rig's sensing (encoder angles through
    the 20 Hz velocity filter), the check ``heli_rig`` itself applies; psi is
    then held at :data:`RIG_PSI_MARGIN` times the largest carried psi, never
    later than the scenario's own t_s.

    Parameters
    ----------
    run : Run
        The scenario.
    rate_hz : float
        Controller sample rate.

    Returns
    -------
    ts : float
        Freeze time (s).
    why : str
        One-line justification.
    """
    from heli_ptc.tools.reference import psi_held, ts_for_psi

    vec = run.vec
    lim_d = c_limit(run, rate_hz, "filter")
    ts_cfg = float(vec.values["timing.ts"])
    psi_cfg = psi_held(vec, ts_cfg)
    psi_target = RIG_PSI_MARGIN * lim_d["psi_max"]
    if psi_target <= psi_held(vec, 0.0):
        ts_safe = 0.0
    else:
        ts_safe = float(ts_for_psi(vec, psi_target))
    ts = min(ts_cfg, ts_safe)
    head = (f"at {rate_hz:g} Hz with the rig's sensing (encoders + 20 Hz velocity filter, ZOH) the sampled loop "
            f"stays stable up to t_s = {lim_d['ts_max']:.3f} s, held psi = {lim_d['psi_max']:.3g} "
            "(heli_sim --limit, the check heli_rig applies)")
    if ts_cfg <= ts_safe:
        return ts, f"{head}; the scenario's t_s = {ts_cfg:g} s (psi = {psi_cfg:.3g}) is within the margin"
    return ts, (f"{head}; the chapter's t_s = {ts_cfg:g} s (psi = {psi_cfg:.3g}) is beyond it, so the rig run holds "
                f"psi at {RIG_PSI_MARGIN:g} x the limit: t_s = {ts:.3f} s (psi = {psi_held(vec, ts):.3g})")


#: Sample rates of the psi-limit table of the report (Hz).
LIMIT_RATES_HZ: tuple[float, ...] = (250.0, 500.0, 1000.0, 2000.0, 5000.0)
#: Rates of the continuous vs rig-realistic comparison of the report (Hz).
RIG_REALISTIC_RATES_HZ: tuple[float, ...] = (1000.0, 5000.0)


def psi_limit_table(run: Run, cache_dir: Path | None = None,
                    rates: Sequence[float] = LIMIT_RATES_HZ) -> tuple[list[dict[str, Any]], bool]:
    """The largest held psi each sample rate carries, ideal sensing and with the velocity filter.

    From the C limit tool (``heli_sim --limit``, harness/src/limit.c: the
    algorithm of tests/sampling_oracle.py (the test oracle) on the same generated map),
    two processes at a time; cached in ``cache_dir/psi_limits.json`` keyed by
    the scenario file and the ``heli_sim`` binary.

    Parameters
    ----------
    run : Run
        The scenario.
    cache_dir : Path, optional
        Where to keep the cache.
    rates : sequence of float
        Sample rates (Hz).

    Returns
    -------
    rows : list of dict
        Per (sensing, rate): the ``--limit`` JSON (``rate_hz``, ``sensing``,
        ``ts_max``, ``psi_max``, ``ts_unstable``, ``lyapunov_at``, ``runs``, ``cpu_s``).
    cached : bool
        Whether the rows came from the cache.
    """
    import hashlib
    from concurrent.futures import ThreadPoolExecutor

    exe = _binary("equiv", "heli_sim")
    scen = run.scenario_for_c(name="limit_scenario.json")
    h = hashlib.sha256(scen.read_bytes())
    h.update(exe.read_bytes())
    h.update(repr(list(rates)).encode())
    key = h.hexdigest()
    cache = cache_dir / "psi_limits.json" if cache_dir is not None else None
    if cache is not None and cache.exists():
        try:
            c = json.loads(cache.read_text())
            if c.get("key") == key:
                return list(c["rows"]), True
        except (ValueError, KeyError):
            pass
    jobs = [(sens, r) for sens in ("ideal", "filter") for r in rates]
    with ThreadPoolExecutor(max_workers=2) as ex:
        rows = list(ex.map(lambda job: c_limit(run, job[1], job[0]), jobs))
    if cache is not None:
        cache.parent.mkdir(parents=True, exist_ok=True)
        cache.write_text(json.dumps({"key": key, "rows": rows}, indent=1))
    return rows, False


def _v_max(run: Run) -> tuple[float, float]:
    """The amplifier limits (V) of the run's plant parameters."""
    from heli_ptc.models import signals

    pp = run.vec.pp
    return float(pp[signals.PP.index("V_max_p")]), float(pp[signals.PP.index("V_max_y")])


def rig_realistic_runs(run: Run, ts: float, rates: Sequence[float] = RIG_REALISTIC_RATES_HZ,
                       out: Path | None = None) -> list[dict[str, Any]]:
    """Continuous vs rig-realistic (``heli_sim --mode rig``) tracking at the same freeze time.

    Parameters
    ----------
    run : Run
        The scenario.
    ts : float
        Freeze time for every run (one the rig's sample rate carries).
    rates : sequence of float
        Sample rates of the rig-realistic runs (Hz).
    out : Path, optional
        Directory for the CSVs (default the run's output directory).

    Returns
    -------
    list of dict
        Per run: ``mode``, ``rate_hz`` (NaN for continuous), ``rc``, ``e_theta_deg`` and
        ``e_psi_deg`` (max |angle - reference| of the TRUE plant state from t_p on), ``V_p_peak``,
        ``V_y_peak`` (volts reaching the motors), ``clip_fraction`` (law command beyond the
        clip), ``dV_median`` (median |V_p| change per sample after t_s + 0.5 s), ``wall_s``, ``csv``.
    """
    import numpy as np
    from heli_ptc.tools.reference import CSV_COLUMNS, read_log

    exe = _binary("equiv", "heli_sim")
    out = out or run.out
    scen = run.scenario_for_c({"timing.ts": ts}, name="rig_realistic_scenario.json")
    tp = float(run.vec.values["timing.tp"])
    vmax = _v_max(run)
    res: list[dict[str, Any]] = []
    jobs = []
    # the runs are independent: start them all (2 cores), then read them in order
    for mode, rate in [("continuous", math.nan)] + [("rig", float(r)) for r in rates]:
        csv = out / (f"cont_ts{ts:.3f}.csv" if mode == "continuous" else f"rig_{rate:g}Hz.csv")
        cmd = [str(exe), str(scen), "--mode", mode, "-o", str(csv)]
        if mode == "rig":
            cmd += ["--rate", f"{rate:g}", "--decimate", "1"]
        jobs.append((mode, rate, csv, time.perf_counter(),
                     subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)))
    for mode, rate, csv, t0, proc in jobs:
        try:
            _, err = proc.communicate(timeout=600)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.communicate()
            raise
        wall = time.perf_counter() - t0
        p = subprocess.CompletedProcess(proc.args, proc.returncode, "", err)
        row: dict[str, Any] = {"mode": mode, "rate_hz": rate, "rc": p.returncode, "wall_s": wall, "csv": rel(csv),
                               "stderr": p.stderr.strip()}
        if p.returncode == 0:
            rows, extra = read_log(csv)
            t = rows[:, 0]
            col = {c: i for i, c in enumerate(CSV_COLUMNS)}
            m = t >= tp
            row["e_theta_deg"] = float(np.degrees(np.max(np.abs(rows[m, col["theta"]] - rows[m, col["theta_ref"]]))))
            row["e_psi_deg"] = float(np.degrees(np.max(np.abs(rows[m, col["psi"]] - rows[m, col["psi_ref"]]))))
            vp = extra["motor_p"] if "motor_p" in extra else rows[:, col["V_p"]]
            vy = extra["motor_y"] if "motor_y" in extra else rows[:, col["V_y"]]
            row["V_p_peak"], row["V_y_peak"] = float(np.max(np.abs(vp))), float(np.max(np.abs(vy)))
            row["clip_fraction"] = float(np.mean((np.abs(rows[:, col["V_cmd_p"]]) > vmax[0])
                                                 | (np.abs(rows[:, col["V_cmd_y"]]) > vmax[1])))
            k = t > ts + 0.5
            row["dV_median"] = float(np.median(np.abs(np.diff(rows[k, col["V_p"]])))) if mode == "rig" else math.nan
        res.append(row)
    return res


def cmd_rig(args: argparse.Namespace) -> int:
    """Run the rig loop against its configured backend."""
    run = Run(resolve_input(args.scenario), overrides_from(args), _out_arg(args))
    extra: dict[str, Any] = {}
    if args.safe_ts:
        ts, why = rig_ts(run, float(run.vec.values["rig.sample_rate_hz"]))
        extra["timing.ts"] = ts
        say(f"rig: {why}")
    log = Path(args.log).resolve() if args.log else None
    rc, out = run_c_rig(run, extra, args.run_time, log)
    print(out)
    return 0 if rc == 0 else 1


def cmd_identify(args: argparse.Namespace) -> int:
    """Identify the plant's parameters from a rig log (tools/identify.py); print the plant.<name> overrides."""
    from heli_ptc.tools import identify as ident

    log = resolve_input(args.log)
    scenario = resolve_input(args.scenario) if args.scenario else ROOT / "scenarios" / "identify.json"
    out = Path(args.output).resolve() if args.output else None
    fig = Path(args.plot).resolve() if args.plot else None
    try:
        res = ident.run(log, scenario, args.hold or (), out, fig, args.window, args.skip)
    except ident.IdentifyError as e:
        raise UsageError(str(e)) from None
    held = ", ".join(f"{h['name']} = {h['value']:.6g}" for h in res.info["hold"].values())
    say(f"identify: {rel(log)} with {rel(scenario)} ({res.info['yaw_inertia']} yaw inertia, "
        f"SG window {res.info['savgol']['window_s']:g} s order {res.info['savgol']['order']}, "
        f"held: {held})")
    say(ident.summary(res))
    if not res.info["ml2_resolved"]:
        say(f"identify: {res.sources['J_p']}")
    plant = ident.overrides(res, res.info["parameter_set"]) | {"yaw_inertia": res.info["yaw_inertia"]}
    say('identify: paste as the scenario\'s plant section (plant.<name> overrides): "plant": ' + json.dumps(plant))
    for what, p in (("parameter file", out), ("figure", fig)):
        if p is not None:
            say(f"identify: wrote {what} {rel(p)}")
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    """Benchmarks: delegates to ``python -m heli_ptc.tools.bench`` (issue 6) when it is present."""
    try:
        from heli_ptc.tools import bench
    except ImportError:
        print("bench: not implemented yet (issue 6). Nothing was measured; BENCHMARKS.md was not written.",
              file=sys.stderr)
        return 2
    argv = (["--quick"] if args.quick else []) + (["--out", str(_out_arg(args))] if args.out else [])
    return int(bench.main(argv))


# --------------------------------------------------------------------- demo --

class Demo:
    """The demo's steps and their checks."""

    def __init__(self, run: Run, frozen: bool) -> None:
        self.run = run
        self.frozen = frozen
        self.checks: list[tuple[str, bool, str]] = []
        self.t0 = time.perf_counter()
        self.extras: dict[str, Any] = {"scenario": run.rel(run.scenario), "overrides": run.override_strs}

    def step(self, i: int, n: int, what: str) -> float:
        """Announce a step; return its start time."""
        say(f"[{i}/{n}] {what} ... (t+{time.perf_counter() - self.t0:.1f} s)")
        return time.perf_counter()

    def check(self, name: str, ok: bool, detail: str) -> None:
        """Record a check."""
        self.checks.append((name, ok, detail))
        say(f"      {'PASS' if ok else 'FAIL'}: {name}: {detail}")


def _codegen_step(frozen: bool) -> tuple[bool, str]:
    from heli_ptc.codegen import generate as gen

    problems = gen.check(gen.GENERATED)
    if not problems:
        return True, "generated/ matches models/"
    if frozen:
        msg = ["codegen check: generated/ does NOT match models/ (--frozen: not regenerating, nothing simulated):"]
        msg += [f"  - {p}" for p in problems]
        msg.append(f"codegen check: to fix, run: {gen.FIX_COMMAND}")
        print("\n".join(msg), file=sys.stderr, flush=True)
        return False, "drift"
    opts = gen.load_options()
    files, manifest = gen.render(opts)
    changed = [n for n, txt in files.items()
               if not (gen.GENERATED / n).exists() or (gen.GENERATED / n).read_bytes() != txt.encode()]
    gen.write(files, manifest, gen.GENERATED)
    n = len(changed) + 1  # + manifest.json
    banner = "!" * 78
    say(f"{banner}\n!!! generated/ was stale: regenerated {n} files; review git diff generated/\n"
        f"!!! changed: {', '.join(sorted(changed)) or '(manifest only)'}\n{banner}")
    return True, f"generated/ was stale: regenerated {n} files (review git diff generated/)"


def cmd_demo(args: argparse.Namespace) -> int:
    """The main job: check/regenerate, build, simulate, compare, rig loop, report."""
    import numpy as np

    run = Run(resolve_input(args.scenario), overrides_from(args), _out_arg(args))
    d = Demo(run, args.frozen)
    N = 6

    t = d.step(1, N, "codegen check" + (" (--frozen)" if args.frozen else ""))
    ok, detail = _codegen_step(args.frozen)
    if not ok:
        say("demo: FAIL: generated/ is stale and --frozen was given; stopped before building or simulating.")
        return 1
    d.check("codegen up to date", True, detail)

    t = d.step(2, N, "build the C harness (equivalence build for the simulator, rig build for the loop)")
    try:
        bin_equiv = harness_bin("equiv")
        d.check("harness build (equiv)", True, f"{run.rel(bin_equiv)} in {time.perf_counter() - t:.1f} s")
    except StepFailed as e:
        d.check("harness build (equiv)", False, str(e))
        return _finish(d, None)

    t = d.step(3, N, f"C simulator heli_sim on {run.rel(run.scenario)} ({run.vec.t_end:g} s, dt {run.vec.dt:g} s)")
    csv = run.out / "sim.csv"
    run.out.mkdir(parents=True, exist_ok=True)
    try:
        wall = run_c_sim(run, csv)
        d.extras.update(sim_wall_s=wall, source="the C simulator heli_sim (equivalence build)")
        d.check("C simulation", True, f"{run.rel(csv)}, {run.vec.t_end:g} s simulated in {wall:.2f} s "
                f"(real-time factor {run.vec.t_end / wall:.0f}x, process start and CSV writing included; "
                "the simulator alone: BENCHMARKS.md)")
    except StepFailed as e:
        d.check("C simulation", False, str(e))
        return _finish(d, None)

    from heli_ptc.tools import reference as R

    rows = R.read_csv(csv)
    t = d.step(4, N, "symbolic reference: CasADi RK4 iterated in CasADi, then the stiff Radau reference")
    n = R.n_steps_of(run.vec)
    xs = R.casadi_trajectory(run.vec, n)
    k = np.round(rows[:, R.COL["t"]] / run.vec.dt).astype(int)
    if k.min() < 0 or k.max() > n:
        d.check("C vs CasADi", False, "CSV times outside the scenario's step grid")
        return _finish(d, csv)
    ref_rows = R.diagnostics(run.vec, k.astype(float) * run.vec.dt, xs[k])
    diff = np.abs(ref_rows - rows)
    maxdiff = float(np.nanmax(diff)) if diff.size else math.nan
    same = bool(np.array_equal(ref_rows, rows))
    d.extras.update(symbolic_max_diff=maxdiff, symbolic_rows=int(rows.shape[0]))
    worst = R.CSV_COLUMNS[int(np.nanargmax(diff.max(axis=0)))] if not same else ""
    d.check("C == CasADi (bit-identical)", same,
            f"{rows.shape[0]} rows x {rows.shape[1]} columns, max |diff| = {maxdiff:.3g}"
            + (f" (worst column {worst})" if worst else "") + f", {time.perf_counter() - t:.1f} s")

    t = time.perf_counter()
    te = np.array([x for x in STIFF_TIMES if x <= run.vec.t_end])
    kk = np.round(te / run.vec.dt).astype(int)
    say(f"      stiff reference (Radau, rtol 1e-10, atol 1e-12) at t = {', '.join(f'{x:g}' for x in te)} s ...")
    st = R.stiff_trajectory(run.vec, te, rtol=1e-10, atol=1e-12)
    st2 = R.stiff_trajectory(run.vec, te, rtol=1e-8, atol=1e-10)
    acc = float(np.max(np.abs(st.x - st2.x)))  # the looser run's error bounds the tight one's
    kc = np.searchsorted(k, kk)
    have = (kc < k.size) & (k[np.minimum(kc, k.size - 1)] == kk)
    xcols = [R.COL[c] for c in ("theta", "theta_dot", "psi", "psi_dot") + tuple(R.signals.EST.names)]
    c_state = rows[kc[have]][:, xcols]
    sdiff = float(np.max(np.abs(c_state - st.x[have]))) if have.any() else math.nan
    d.extras["stiff"] = {"max_diff": sdiff, "times": list(te[have]), "accuracy": acc, "rtol": 1e-10,
                         "note": f"accuracy = max |rtol 1e-10 - rtol 1e-8| (an upper bound); "
                                 f"{st.n_restarts} restarts at clip crossings, {st.nfev} rhs evaluations"}
    d.check("C vs stiff reference", bool(sdiff < STIFF_TOL),
            f"max |diff| of the state = {sdiff:.3g} (tolerance {STIFF_TOL:g}; stiff accuracy <= {acc:.2g}), "
            f"{time.perf_counter() - t:.1f} s")

    t = d.step(5, N, f"rig loop heli_rig, {args.rig_time:g} s at the scenario's sample rate against the "
                     "in-process sim backend")
    rate = float(run.vec.values["rig.sample_rate_hz"])
    try:
        _binary("rig", "heli_rig")  # fail fast, before the limit analysis
        ts, why = rig_ts(run, rate)
        say(f"      {why}")
        t = time.perf_counter()
        rig_log = run.out / "rig.csv"
        rig_log.unlink(missing_ok=True)
        # This demonstration runs on a development machine, not the rig's real-time PC: one scheduler
        # hiccup of a few tens of ms is tens of missed deadlines, which the rig's own budget
        # (rig.max_overrun_streak, default 10) rightly treats as a fault. Allow 0.25 s here, and say so.
        budget = max(int(run.vec.values["rig.max_overrun_streak"]), int(round(0.25 * rate)))
        rc, out = run_c_rig(run, {"timing.ts": ts, "rig.backend": "sim", "rig.max_overrun_streak": budget},
                            args.rig_time, rig_log)
        d.extras.update(rig=out or "(no output)", rig_note=f"Configuration: {why}. Backend `sim`, "
                        f"{args.rig_time:g} s, overrun budget {budget} missed deadlines in a row (a development "
                        "machine, not the rig's real-time PC; the rig's default is "
                        f"{int(run.vec.values['rig.max_overrun_streak'])}), log `{run.rel(rig_log)}`. "
                        "heli_rig output:")
        d.check("rig loop", rc == 0, f"heli_rig exited {rc} after {time.perf_counter() - t:.1f} s (t_s = {ts:.3f} s)")
        if rig_log.exists():
            from heli_ptc.tools import report
            from heli_ptc.tools.reference import CsvError, read_log

            try:
                lrows, lextra = read_log(rig_log)
                if "row_kind" in lextra:  # 0: a control period; other kinds (the safe-stop row) hold NaN
                    lrows = lrows[lextra["row_kind"] == 0]
                rs = report.summary(lrows, run.vec)
                d.check("rig voltages within the amplifier limits", rs["clip_fraction"] == 0.0,
                        f"rig log: peak |V_cmd_p| = {rs['V_cmd_p_peak']:.2f} V, "
                        f"|V_cmd_y| = {rs['V_cmd_y_peak']:.2f} V, "
                        f"clip active {100 * rs['clip_fraction']:.2f} % of {rs['t_end']:g} s")
            except (CsvError, ValueError, KeyError) as e:
                d.check("rig log readable", False, str(e))
    except (StepFailed, subprocess.TimeoutExpired) as e:
        d.check("rig loop", False, str(e))

    t = time.perf_counter()
    say("      what the rig can carry: psi limits (heli_sim --limit) and rig-realistic runs (heli_sim --mode rig)")
    try:
        lim_rows, lim_cached = psi_limit_table(run, run.out)
        d.extras["psi_limits"] = lim_rows
        d.extras["psi_limits_note"] = ("C limit tool `heli_sim --limit` (harness/src/limit.c, the algorithm of "
                                       "the algorithm of harness/src/limit.c), horizon max(sim.t_end, t_s + 5 s)"
                                       + (", cached" if lim_cached else ""))
        ts_rr = ts if "ts" in locals() else float(run.vec.values["timing.ts"])
        rr = rig_realistic_runs(run, ts_rr)
        d.extras["rig_realistic"] = rr
        d.extras["rig_realistic_ts"] = ts_rr
        vm = _v_max(run)
        ok = all(r["rc"] == 0 and r["V_p_peak"] <= vm[0] + 1e-9 and r["V_y_peak"] <= vm[1] + 1e-9 for r in rr)
        d.check("rig-realistic runs (heli_sim --mode rig)", ok,
                "; ".join(f"{r['mode']}{'' if r['mode'] == 'continuous' else ' ' + format(r['rate_hz'], 'g') + ' Hz'}"
                          + (f": max error after t_p {r['e_theta_deg']:.3g} / {r['e_psi_deg']:.3g} deg"
                             if r["rc"] == 0 else f": exit {r['rc']}") for r in rr)
                + f" (t_s = {ts_rr:.3f} s, {time.perf_counter() - t:.1f} s"
                + (", limits cached)" if lim_cached else ")"))
    except (StepFailed, subprocess.TimeoutExpired, OSError) as e:
        d.check("rig-realistic runs (heli_sim --mode rig)", False, str(e))

    t = time.perf_counter()
    say("      the proof's inequality (5.39) measured along the paper trajectory (tools/lyapunov.py)")
    try:
        import tempfile

        from heli_ptc.tools import lyapunov

        with tempfile.TemporaryDirectory() as td:
            md, nums = lyapunov.report(Path(td))
        d.extras.setdefault("sections", []).append(md)
        d.check("Lyapunov study (5.39) ran", True,
                f"(5.39) holds on {100 * nums['holds_bound']:.1f} % of samples before t_s; |x1| decays like "
                f"(t_p - t)^{nums['decay_exponent']:.2f} without a freeze ({time.perf_counter() - t:.1f} s)")
    except Exception as e:  # noqa: BLE001 -- a study that fails is reported as a failed check, not a crash
        d.check("Lyapunov study (5.39) ran", False, f"{type(e).__name__}: {e}")

    return _finish(d, csv)


def _finish(d: Demo, csv: Path | None) -> int:
    from heli_ptc.tools import report

    run = d.run
    path = None
    s: dict[str, float] = {}
    if csv is not None and csv.exists():
        t = d.step(6, 6, "report")
        from heli_ptc.tools.reference import read_csv

        s = report.summary(read_csv(csv), run.vec)
        ok = s["clip_fraction"] == 0.0 and s["all_finite"] == 1.0
        d.check("voltages within the amplifier limits", ok,
                f"peak |V_cmd_p| = {s['V_cmd_p_peak']:.2f} V (limit {s['V_max_p']:g}), |V_cmd_y| = "
                f"{s['V_cmd_y_peak']:.2f} V (limit {s['V_max_y']:g}), clip active {100 * s['clip_fraction']:.2f} %")
        d.extras["checks"] = d.checks
        d.extras["title"] = f"Run report: {run.scenario.stem}"
        path = report.write_report(csv, run.vec, run.out, d.extras)
        say(f"      report written in {time.perf_counter() - t:.1f} s")
    total = time.perf_counter() - d.t0
    failed = [c for c in d.checks if not c[1]]
    say("")
    say("=" * 78)
    say(f"demo summary ({total:.1f} s)")
    say(f"  scenario : {run.rel(run.scenario)}" + (f"  overrides: {' '.join(run.override_strs)}"
                                                  if run.overrides else ""))
    if s:
        dg = math.degrees
        say(f"  |x1|, |x3| at t_p = {dg(s['x1_at_tp']):.3g}, {dg(s['x3_at_tp']):.3g} deg; max after t_p "
            f"{dg(s['x1_max_after_tp']):.3g}, {dg(s['x3_max_after_tp']):.3g} deg")
        say(f"  peak |V_cmd| = {s['V_cmd_p_peak']:.2f} V / {s['V_cmd_y_peak']:.2f} V (limits {s['V_max_p']:g} / "
            f"{s['V_max_y']:g}); peak |u| = {s['u_p_peak']:.3g} / {s['u_y_peak']:.3g} N m")
        for w in report.warnings_for(s):
            say(f"  {w}")
    for name, ok, detail in d.checks:
        say(f"  {'PASS' if ok else 'FAIL'}  {name}: {detail}")
    if path is not None:
        say(f"  report   : {run.rel(path)}")
    say(f"  result   : {'FAIL (' + str(len(failed)) + ' check(s) failed)' if failed else 'PASS'}")
    say("=" * 78)
    return 1 if failed else 0


# ------------------------------------------------------------------- parser --

def _out_arg(args: argparse.Namespace) -> Path | None:
    o = getattr(args, "out", None)
    return (Path(o) if Path(o).is_absolute() else Path.cwd() / o).resolve() if o else None



def _add_scenario_args(p: argparse.ArgumentParser) -> None:
    from heli_ptc.models import params, signals

    p.add_argument("scenario", nargs="?", default=str(DEFAULT_SCENARIO),
                   help="scenario JSON (relative to the current directory; default: scenarios/paper.json)")
    g = p.add_argument_group("readings of the chapter (scenario overrides)")
    g.add_argument("--params", choices=sorted(params.PARAMETER_SETS), help="plant.parameter_set")
    g.add_argument("--phi0", choices=("zero", "nominal", "given"), help="estimates.phi0 (Phi_hat(0))")
    g.add_argument("--rho0-given", metavar="R1,R2", help="estimates.rho0 = given with rho_hat(0) = (R1, R2)")
    g.add_argument("--input-path", choices=signals.INPUT_PATHS, help="reading of the (5.11) input path")
    g.add_argument("--psi-kind", choices=signals.PSI_KINDS, help="timing.psi_kind")
    g.add_argument("--psi-m", type=float, help="timing.psi_m (exponent of psi-kind power)")
    g.add_argument("--ts", type=float, help="timing.ts, freeze time (s)")
    g.add_argument("--tp", type=float, help="timing.tp, prescribed time (s)")
    g.add_argument("--yaw-inertia", choices=signals.YAW_INERTIA_MODELS, help="plant.yaw_inertia")
    g.add_argument("--t-end", type=float, help="sim.t_end (s)")
    g.add_argument("--dt", type=float, help="sim.dt (s)")
    g.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="any scenario key by dotted path, JSON value (repeatable), e.g. --set gains.a1=2")
    p.add_argument("--out", help="output directory (default: out/<scenario>[+<overrides>] in the checkout)")


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        self.print_usage(sys.stderr)
        self.exit(2, f"{self.prog}: error: {message}\n")


def make_parser() -> argparse.ArgumentParser:
    """The argument parser.

    Returns
    -------
    argparse.ArgumentParser
        With one subparser per command.
    """
    ap = _Parser(prog="python -m heli_ptc.tools.heli",
                 description="The helicopter toolchain: codegen, C harness, simulation, references, report.")
    sub = ap.add_subparsers(dest="cmd", required=True, parser_class=_Parser)
    cmds: dict[str, tuple[Callable[[argparse.Namespace], int], str]] = {
        "generate": (cmd_generate, "regenerate generated/ from models/"),
        "check": (cmd_check, "exit 1 when generated/ does not match models/"),
        "build": (cmd_build, "build the C harness (tools.harness.build)"),
        "sim": (cmd_sim, "simulate a scenario in the C simulator heli_sim (CSV)"),
        "report": (cmd_report, "write report.md and figures from a trajectory CSV"),
        "rig": (cmd_rig, "run the rig loop heli_rig"),
        "demo": (cmd_demo, "the main job: check/regenerate, build, simulate, compare, rig loop, report"),
        "bench": (cmd_bench, "benchmarks -> BENCHMARKS.md (python -m heli_ptc.tools.bench)"),
        "identify": (cmd_identify, "identify the plant's parameters from a rig log (tools/identify.py)"),
    }
    for name, (fn, hlp) in cmds.items():
        p = sub.add_parser(name, help=hlp, description=hlp)
        p.set_defaults(fn=fn)
        if name == "build":
            p.add_argument("--config", choices=("equiv", "rig", "all"), default="all")
        if name in ("sim", "report", "rig", "demo"):
            _add_scenario_args(p)
        if name == "sim":
            p.add_argument("-o", "--output", help="CSV path (default: <out>/sim.csv)")
            p.add_argument("--decimate", type=int, help="write every n-th step")
            p.add_argument("--mode", choices=("continuous", "sampled"))
            p.add_argument("--reference", action="store_true",
                           help="use the Python CasADi reference instead of the C simulator (labelled as such)")
        if name == "report":
            p.add_argument("--csv", help="trajectory CSV (default: <out>/sim.csv)")
        if name == "rig":
            p.add_argument("--run-time", type=float, default=3.0, help="seconds (default 3)")
            p.add_argument("--log", help="CSV log path")
            p.add_argument("--safe-ts", action="store_true",
                           help="hold psi at 80%% of what the sample rate carries (heli_sim --limit)")
        if name == "bench":
            p.add_argument("--quick", action="store_true", help="few repetitions (smoke test)")
            p.add_argument("--out", help="report file (default BENCHMARKS.md)")
        if name == "identify":
            from heli_ptc.tools import identify as ident

            p.add_argument("log", help="rig log: heli_rig --log, or heli_sim --mode rig -o (CSV)")
            p.add_argument("--scenario", help="scenario of the run: encoders, rest angle, yaw inertia model, the "
                           "parameter set of the held values (default: scenarios/identify.json)")
            p.add_argument("--hold", action="append", metavar="NAME[=VALUE]",
                           help="fix one parameter per axis (the scale motion cannot see); VALUE default: the "
                           f"scenario's set (default: {' and '.join(ident.DEFAULT_HOLD)}; pitch: "
                           f"{', '.join(ident.HOLDABLE['pitch'])}; yaw: {', '.join(ident.HOLDABLE['yaw'])})")
            p.add_argument("-o", "--output", help="parameter file (JSON) to write")
            p.add_argument("--plot", help="figure (PNG) of measured vs predicted accelerations")
            p.add_argument("--window", type=float, default=ident.SG_WINDOW_S,
                           help=f"Savitzky-Golay window of the accelerations, s (default {ident.SG_WINDOW_S:g})")
            p.add_argument("--skip", type=float, default=ident.SKIP_S,
                           help=f"seconds skipped at the start of the log (default {ident.SKIP_S:g})")
        if name == "demo":
            p.add_argument("--frozen", action="store_true",
                           help="stop (exit 1) instead of regenerating when generated/ is stale")
            p.add_argument("--rig-time", type=float, default=3.0, help="seconds of rig loop (default 3)")
    from heli_ptc.tools import sweep  # heli sweep (issue 15): its subparser and command live in tools/sweep.py

    sweep.add_subparser(sub)
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point.

    Parameters
    ----------
    argv : sequence of str, optional
        Arguments (default ``sys.argv[1:]``).

    Returns
    -------
    int
        Exit code: 0 ok, 1 a check or step failed, 2 usage or bad input.
    """
    ap = make_parser()
    args = ap.parse_args(list(argv) if argv is not None else None)
    try:
        return int(args.fn(args))
    except UsageError as e:
        print(f"heli {args.cmd}: error: {e}", file=sys.stderr)
        return 2
    except StepFailed as e:
        print(f"heli {args.cmd}: FAILED: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    os.environ.setdefault("MPLBACKEND", "Agg")
    sys.exit(main())
