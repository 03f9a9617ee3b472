"""``python -m heli_ptc.tools.heli``: the command line over the whole toolchain.

Subcommands: ``generate``, ``check``, ``build``, ``sim``, ``report``, ``rig``,
``demo``, ``bench``, ``identify``. Paths inside the checkout are resolved from
the repository root, so the tool works from any directory; scenario and
trajectory paths given on the command line are taken relative to the current
directory.

Outputs: trajectories are Parquet files (``--format csv`` for CSV) with the
units and the scenario/manifest hashes as metadata (:mod:`heli_ptc.tools.outputs`);
before any run the bytes it will write are estimated, printed, and a run above
``--max-output-mb`` (default :data:`heli_ptc.tools.outputs.DEFAULT_MAX_OUTPUT_MB`)
is refused with exit code 2. Progress bars (standard error) appear only on a
terminal and never with ``--quiet``; ``--json`` prints the results as one JSON
document on standard output.

Exit codes (:mod:`heli_ptc.tools.exit_codes`, also in every subcommand's
``--help``): 0 success; 1 a check or a step failed; 2 usage error or bad input
(including the size guard and a model error under models/, printed as one
line: ``--debug`` shows the traceback); 130 interrupted. ``heli rig`` returns
the exit code of ``heli_rig`` unchanged (0 ok, 1 fault, 2 bad input or refused,
128+N stopped by signal N).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from heli_ptc import ROOT, out_dir

DEFAULT_SCENARIO = ROOT / "scenarios" / "paper.json"
OUT = out_dir()
"""Default output directory: out/ of a writable checkout, else out/ under the current directory."""
RIG_RATE_HZ_DEFAULT = 1000.0
RIG_PSI_MARGIN = 0.8
"""The demo's rig run holds psi at this fraction of the largest psi the sample rate carries."""
STIFF_TIMES = (1.0, 5.0, 9.0, 10.0, 15.0, 20.0, 30.0)
"""Times at which the demo compares the C run with the stiff reference (s)."""
STIFF_TOL = 1e-6
"""Max ``|C - stiff|`` of the state (SI) the demo accepts (RK4 at 0.1 ms matches to about 8 digits)."""


class UsageError(Exception):
    """Bad input on the command line or in a scenario (exit code 2)."""


class StepFailed(Exception):
    """A step could not be carried out (exit code 1)."""


_STATE: dict[str, bool] = {"json": False}


def say(msg: str) -> None:
    """Print a progress line immediately (to standard error with ``--json``, keeping standard output JSON).

    Parameters
    ----------
    msg : str
        The line.
    """
    print(msg, flush=True, file=sys.stderr if _STATE["json"] else sys.stdout)


def emit_json(doc: Any) -> None:
    """Print the result document of ``--json`` on standard output.

    Parameters
    ----------
    doc : Any
        JSON-serialisable (NumPy scalars and arrays are converted; NaN and inf become null).
    """
    print(json.dumps(_jsonable(doc), indent=1, allow_nan=False))


def _jsonable(x: Any) -> Any:
    import numpy as np

    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, Path):
        return rel(x)
    return x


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
        if attr == "mode" and v == "rig":
            continue  # heli_sim --mode rig is a way of running the scenario, not a value of sim.mode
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


# ------------------------------------------------------------ outputs, size --

SIZE_HINT = "--max-output-mb, --decimate (sim.decimate), sim.t_end or sim.dt"
"""What the size guard's message tells the user to change."""
RIG_MODE_COLUMN_FACTOR = 2
"""A ``heli_sim --mode rig`` row is counted as this many times CSV_COLUMNS: an upper bound (CSV_COLUMNS plus the
rig-log extras of harness/src/sim_main.c, fewer than CSV_COLUMNS)."""


def sim_numbers(scenario: Path, overrides: dict[str, Any]) -> dict[str, Any]:
    """The values the size estimate needs, read before the scenario is validated (so a huge run is refused first).

    Parameters
    ----------
    scenario : Path
        Scenario file.
    overrides : dict
        Dotted-path overrides.

    Returns
    -------
    dict
        ``sim.t_end``, ``sim.dt``, ``sim.decimate``, ``sim.mode``, ``rig.sample_rate_hz`` (the schema's
        default when absent; the raw value, possibly invalid, when present).

    Raises
    ------
    UsageError
        The file is not a JSON scenario or an override names no key.
    """
    from heli_ptc.models import scenario as sc

    try:
        raw = sc.with_overrides(sc.read_json(scenario), overrides)
    except sc.ScenarioError as e:
        raise UsageError(str(e)) from None
    out: dict[str, Any] = {}
    for key in ("sim.t_end", "sim.dt", "sim.decimate", "sim.mode", "rig.sample_rate_hz"):
        node: Any = raw
        for part in key.split("."):
            node = node.get(part) if isinstance(node, dict) else None
        out[key] = node if node is not None else sc.SCHEMA_BY_PATH[key].default
    return out


def _num(v: Any) -> float | None:
    return float(v) if isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) else None


def plan_trajectory(what: str, nums: dict[str, Any], fmt: str, decimate: int | str | None,
                    mode: str | None = None, rate_hz: float | None = None) -> tuple[Any, int] | None:
    """Rows, bytes and decimation of one trajectory file, before the run.

    Parameters
    ----------
    what : str
        The file (for messages).
    nums : dict
        :func:`sim_numbers`.
    fmt : str
        ``"parquet"`` or ``"csv"``.
    decimate : int or "auto" or None
        A row every n-th step (sample); ``"auto"``: :func:`outputs.figure_decimate` (what the figures
        draw, a multiple of ``sim.decimate``); None: the scenario's ``sim.decimate``.
    mode : str, optional
        ``continuous``, ``sampled`` or ``rig`` (default the scenario's ``sim.mode``).
    rate_hz : float, optional
        Sample rate of sampled/rig mode (default ``rig.sample_rate_hz``).

    Returns
    -------
    (outputs.Estimate, int) or None
        The estimate and the decimation; None when the numbers are not valid (the scenario reader then
        names the bad key).
    """
    from heli_ptc.tools import outputs

    mode = mode or nums["sim.mode"]
    t_end, dt = _num(nums["sim.t_end"]), _num(nums["sim.dt"])
    floor = _num(nums["sim.decimate"])
    rate = _num(rate_hz if rate_hz is not None else nums["rig.sample_rate_hz"])
    step = dt if mode == "continuous" else (1.0 / rate if rate else None)
    if not (t_end and step and floor and t_end > 0 and step > 0 and floor >= 1):
        return None
    n = int(round(t_end / step))
    if decimate == "auto":
        dec = outputs.figure_decimate(n, int(floor))
    elif decimate is None:
        dec = int(floor)
    else:
        dec = int(decimate)
    cols = len(outputs.signals.CSV_COLUMNS) * (RIG_MODE_COLUMN_FACTOR if mode == "rig" else 1)
    return outputs.estimate(what, t_end, step, dec, fmt, cols), dec


def size_guard(estimates: Sequence[Any], max_mb: float, label: str) -> None:
    """Print what a run will write and refuse it (exit 2) above ``--max-output-mb``.

    Parameters
    ----------
    estimates : sequence of outputs.Estimate
        Every file the run writes.
    max_mb : float
        The bound (MB).
    label : str
        Prefix of the printed line (the subcommand).

    Raises
    ------
    UsageError
        Above the bound; the message names ``--max-output-mb`` and the scenario keys to change.
    """
    from heli_ptc.tools import outputs

    try:
        total = outputs.guard(estimates, max_mb, SIZE_HINT)
    except outputs.OutputTooLarge as e:
        raise UsageError(str(e)) from None
    say(f"{label}: will write about {outputs.human_bytes(total)} of trajectories (bound {max_mb:g} MB, "
        "--max-output-mb)")


def _drain(stream: Any, sink: list[bytes]) -> Any:
    import threading

    th = threading.Thread(target=lambda: sink.append(stream.read()), daemon=True)
    th.start()
    return th


def stream_c_sim(cmd: list[str], path: Path, meta: dict[str, Any], fmt: str, t_end: float, desc: str,
                 keep_every: int = 1, keep_rows: bool = False) -> tuple[int, str, Any, float]:
    """Run a ``heli_sim`` command whose CSV goes to standard output, streaming it into ``path``.

    Parameters
    ----------
    cmd : list of str
        The command (without ``-o``: the CSV comes over a pipe).
    path : Path
        Trajectory file to write (Parquet or CSV).
    meta : dict
        Metadata for the file (:func:`outputs.write`).
    fmt : str
        ``"parquet"`` or ``"csv"``.
    t_end : float
        Simulated end time (s): the progress bar's total.
    desc : str
        The bar's label.
    keep_every : int
        Write every n-th row of the stream (and the last).
    keep_rows : bool
        Return every row of the stream, not only the written ones.

    Returns
    -------
    returncode : int
        Exit code of ``heli_sim``.
    stderr : str
        Its standard error.
    streamed : outputs.Streamed or None
        The rows (None when the stream held none).
    wall : float
        Wall time (s).
    """
    from heli_ptc.tools import outputs, progress

    t0 = time.perf_counter()
    err: list[bytes] = []
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    th = _drain(proc.stderr, err)
    st = None
    try:
        with progress.bar(t_end, desc, "s") as b:
            try:
                st = outputs.stream_csv(proc.stdout, path, meta, fmt, keep_every,
                                        on_time=lambda t: progress.advance_to(b, t), keep_rows=keep_rows)
            except outputs.TrajectoryError:
                st = None
    except BaseException:  # a write error or Ctrl-C: stop the simulator (never a rig), do not leave it blocked
        proc.kill()
        raise
    finally:
        rc = proc.wait()
        th.join()
    return rc, b"".join(err).decode(errors="replace").strip(), st, time.perf_counter() - t0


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


def run_c_sim(run: Run, path: Path, decimate: int, mode: str | None = None, fmt: str = "parquet",
              keep_every: int = 1) -> tuple[Any, float]:
    """Run ``heli_sim`` (equivalence build) on a run's scenario, streaming its rows into a trajectory file.

    Parameters
    ----------
    run : Run
        The scenario and its output directory.
    path : Path
        Trajectory file (Parquet or CSV).
    decimate : int
        A row every n-th step (sampled mode: sample), and the last.
    mode : str, optional
        ``continuous``, ``sampled`` or ``rig`` (default: the scenario's).
    fmt : str
        ``"parquet"`` or ``"csv"``.
    keep_every : int
        Write every n-th of heli_sim's rows (and the last) to ``path``; all of them are returned.

    Returns
    -------
    streamed : outputs.Streamed
        Every row heli_sim wrote (``written`` of them are in ``path``).
    wall : float
        Wall time of the simulator process, streaming included (s).

    Raises
    ------
    UsageError
        ``heli_sim`` rejected the input (its exit 2).
    StepFailed
        ``heli_sim`` failed at run time; the rows up to the failure stay in ``path``.
    """
    from heli_ptc.tools import outputs

    exe = _binary("equiv", "heli_sim")
    scen = run.scenario_for_c()
    cmd = [str(exe), str(scen), "--decimate", str(decimate)]
    if mode is not None:
        cmd += ["--mode", mode]
    meta = {"scenario_sha256": outputs.sha256_of(scen), "source": "heli_sim (equivalence build)",
            "decimate": decimate * keep_every, "dt": run.vec.dt,
            "mode": mode or run.vec.values.get("sim.mode", "continuous")}
    try:
        rc, err, st, wall = stream_c_sim(cmd, path, meta, fmt, run.vec.t_end, "heli_sim", keep_every=keep_every,
                                         keep_rows=True)
    except OSError as e:
        raise StepFailed(f"{path}: cannot write: {e.strerror or e}") from None
    if rc == 2:
        raise UsageError(f"heli_sim rejected the input: {err}")
    if rc != 0 or st is None:
        kept = f"; the rows up to the failure are in {rel(path)}" if st is not None and path.exists() else ""
        raise StepFailed(f"heli_sim exited with {rc}: {err or '(no message)'}{kept}")
    return st, wall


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
    from heli_ptc.tools import progress

    # SAFETY: never SIGKILL the rig loop before its safe stop. Ctrl-C reaches heli_rig itself (same process
    # group): wait for it to stop safely; on our own timeout send SIGINT (its safe-stop path) and wait again.
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = max(60.0, 10 * run_time)
    t0 = time.perf_counter()
    interrupted = False
    with progress.bar(run_time, "heli_rig", "s") as b:
        while True:
            try:  # the outer try: a Ctrl-C inside the timeout handler below is caught as well
                try:
                    out, err = proc.communicate(timeout=0.5)
                    break
                except subprocess.TimeoutExpired:
                    progress.advance_to(b, time.perf_counter() - t0)
                    if time.perf_counter() - t0 > deadline and proc.poll() is None:
                        proc.send_signal(signal.SIGINT)
                        deadline = math.inf
            except KeyboardInterrupt:
                interrupted = True  # heli_rig got the same SIGINT; let it finish its safe stop
    text = (out + ("\n" + err if err.strip() else "")).strip()
    if interrupted:
        say("rig: interrupted: heli_rig stopped (its safe stop ran before it exited)")
    return proc.returncode, text


# ----------------------------------------------------------------- commands --

def cmd_generate(args: argparse.Namespace) -> int:
    """Regenerate generated/ from models/."""
    from heli_ptc.codegen.__main__ import main as codegen_main

    return codegen_main((["--debug"] if args.debug else []) + ["generate"])


def cmd_check(args: argparse.Namespace) -> int:
    """Fail when generated/ does not match models/."""
    if not args.json:
        from heli_ptc.codegen.__main__ import main as codegen_main

        return codegen_main((["--debug"] if args.debug else []) + ["check"])
    from heli_ptc.codegen import generate as gen

    problems = gen.check(gen.GENERATED)
    emit_json({"ok": not problems, "problems": problems, "fix": gen.FIX_COMMAND if problems else ""})
    return 1 if problems else 0


def cmd_build(args: argparse.Namespace) -> int:
    """Build the C harness."""
    for cfg in (["equiv", "rig"] if args.config == "all" else [args.config]):
        d = harness_bin(cfg)
        say(f"build: harness ({cfg}) in {rel(d)}")
    return 0


def _decimate_arg(text: str) -> int | str:
    if text == "auto":
        return text
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer or 'auto', got {text!r}")
    return n


def cmd_sim(args: argparse.Namespace) -> int:
    """Simulate a scenario in the C simulator (or, labelled, the CasADi reference); write the trajectory."""
    from heli_ptc.tools import outputs, progress

    scenario = resolve_input(args.scenario)
    overrides = overrides_from(args)
    nums = sim_numbers(scenario, overrides)
    fmt = args.format
    if args.output:  # the file's suffix decides its format
        try:
            fmt = outputs.format_of(Path(args.output))
        except outputs.TrajectoryError as e:
            raise UsageError(str(e)) from None
    out_dir = _out_arg(args)
    stem = "reference" if args.reference else "sim"
    mode = "continuous" if args.reference else args.mode
    plan = plan_trajectory(f"{stem}{outputs.SUFFIX[fmt]}", nums, fmt, args.decimate, mode)
    if plan is not None:  # invalid numbers: the scenario reader below names the key
        say(f"sim: {plan[0].describe()}")
        size_guard([plan[0]], args.max_output_mb, "sim")
    run = Run(scenario, overrides, out_dir)
    dec = plan[1] if plan is not None else int(run.vec.values["sim.decimate"])
    path = Path(args.output).resolve() if args.output else run.out / f"{stem}{outputs.SUFFIX[fmt]}"
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise StepFailed(f"{path}: cannot write: {e.strerror or e}") from None
    t0 = time.perf_counter()
    if args.reference:
        from heli_ptc.tools import reference as R

        say("sim: Python reference (CasADi RK4 iterated in CasADi), not the C simulator")
        scen = run.scenario_for_c()
        with progress.ticking("CasADi reference"):
            rows = R.reference_rows(run.vec, dec)
        try:
            outputs.write(path, rows, meta={"scenario_sha256": outputs.sha256_of(scen), "decimate": dec,
                                            "source": "Python reference (CasADi RK4 iterated in CasADi)",
                                            "dt": run.vec.dt, "mode": "continuous"}, fmt=fmt)
        except OSError as e:
            raise StepFailed(f"{path}: cannot write: {e.strerror or e}") from None
        n_rows = rows.shape[0]
    else:
        st, _ = run_c_sim(run, path, dec, args.mode, fmt)
        n_rows = st.written
    wall = time.perf_counter() - t0
    stats = {"path": path, "format": fmt, "rows": n_rows, "columns": len(outputs.signals.CSV_COLUMNS),
             "bytes": path.stat().st_size, "decimate": dec, "t_end": run.vec.t_end, "dt": run.vec.dt,
             "wall_s": wall, "source": "reference" if args.reference else "heli_sim"}
    say(f"sim: wrote {run.rel(path)} ({n_rows} rows, {outputs.human_bytes(stats['bytes'])}; {run.vec.t_end:g} s "
        f"simulated in {wall:.2f} s wall)")
    if args.json:
        emit_json(stats)
    return 0


def _default_trajectory(out: Path) -> Path | None:
    from heli_ptc.tools import outputs

    for stem in ("sim", "reference"):
        for suf in outputs.SUFFIX.values():
            if (out / f"{stem}{suf}").exists():
                return out / f"{stem}{suf}"
    return None


def cmd_report(args: argparse.Namespace) -> int:
    """Write the report of a trajectory file (Parquet or CSV)."""
    from heli_ptc.tools import outputs, report

    run = Run(resolve_input(args.scenario), overrides_from(args), _out_arg(args))
    path = resolve_input(args.trajectory) if args.trajectory else _default_trajectory(run.out)
    if path is None:
        raise UsageError(f"{run.rel(run.out)}: no sim.parquet, sim.csv, reference.parquet or reference.csv (run "
                         "`python -m heli_ptc.tools.heli sim` first or pass --trajectory)")
    if not args.trajectory and path.stem == "reference":
        say(f"report: no C run in {run.rel(run.out)}; reporting the Python reference {run.rel(path)}")
    try:
        p = report.write_report(path, run.vec, run.out, {"scenario": run.rel(run.scenario),
                                                         "overrides": run.override_strs,
                                                         "source": "the Python CasADi reference"
                                                         if path.stem == "reference" else run.rel(path)})
    except (outputs.TrajectoryError, ValueError) as e:
        raise UsageError(str(e)) from None
    say(f"report: {run.rel(p)}")
    if args.json:
        emit_json({"report": p, "trajectory": path})
    return 0


def c_limit(run: Run, rate_hz: float, sensing: str, scen: Path | None = None,
            delay: int | None = None) -> dict[str, Any]:
    """What a sample rate carries, from the C limit tool ``heli_sim --limit``.

    The same code (harness/src/limit.c, the algorithm of
    tests/sampling_oracle.py (the test oracle)) that ``heli_rig`` runs as its gain check.

    Parameters
    ----------
    run : Run
        The scenario.
    rate_hz : float
        Sample rate (Hz).
    sensing : {"ideal", "filter", "kalman"}
        Sensing model (``kalman``: the Kalman estimator with the scenario's ``estimator.*``).
    scen : Path, optional
        The scenario file for heli_sim (default: written now; pass one when calling from several threads, so
        that no thread rewrites a file another heli_sim is reading).
    delay : {0, 1}, optional
        The computation delay analysed (``heli_sim --delay``); default: the scenario's ``rig.delay_samples``.

    Returns
    -------
    dict
        The ``--limit`` JSON (``rate_hz``, ``sensing``, ``delay_samples``, ``ts_max``, ``psi_max``,
        ``ts_unstable``, ``lyapunov_at``, ``runs``, ``cpu_s``).
    """
    exe = _binary("equiv", "heli_sim")
    scen = scen if scen is not None else run.scenario_for_c(name="limit_scenario.json")
    extra = [] if delay is None else ["--delay", str(int(delay))]
    p = subprocess.run([str(exe), str(scen), "--limit", "--rate", f"{rate_hz:g}", "--sensing", sensing, *extra],
                       capture_output=True, text=True, timeout=600)
    if p.returncode != 0:
        raise StepFailed(f"heli_sim --limit --rate {rate_hz:g} --sensing {sensing} {' '.join(extra)} exited "
                         f"{p.returncode}: {p.stderr.strip()}")
    return json.loads(p.stdout)


#: What the law sees with each ``rig.estimator`` (for messages).
ESTIMATOR_SENSING_TEXT: dict[str, str] = {
    "filter": "encoders + the 20 Hz velocity filter", "kalman": "encoders + the Kalman estimator",
    "ideal": "the exact state"}


def rig_ts(run: Run, rate_hz: float, sensing: str | None = None,
           lim_d: dict[str, Any] | None = None) -> tuple[float, str]:
    """The freeze time the rig demo uses, computed from what the sample rate carries.

    The limit is :func:`c_limit` with the rig's sensing (encoder angles through
    the estimator ``rig.estimator`` configures: the 20 Hz velocity filter or the
    Kalman estimator), the check ``heli_rig`` itself applies; psi is
    then held at :data:`RIG_PSI_MARGIN` times the largest carried psi, never
    later than the scenario's own t_s.

    Parameters
    ----------
    run : Run
        The scenario.
    rate_hz : float
        Controller sample rate.
    sensing : {"filter", "kalman", "ideal"}, optional
        Default: the scenario's ``rig.estimator``.
    lim_d : dict, optional
        The :func:`c_limit` result for this rate and sensing when already computed.

    Returns
    -------
    ts : float
        Freeze time (s).
    why : str
        One-line justification.
    """
    from heli_ptc.tools.reference import psi_held, ts_for_psi

    vec = run.vec
    sensing = sensing or str(vec.values["rig.estimator"])
    lim_d = lim_d if lim_d is not None else c_limit(run, rate_hz, sensing)
    ts_cfg = float(vec.values["timing.ts"])
    psi_cfg = psi_held(vec, ts_cfg)
    psi_target = RIG_PSI_MARGIN * lim_d["psi_max"]
    if psi_target <= psi_held(vec, 0.0):
        ts_safe = 0.0
    else:
        ts_safe = float(ts_for_psi(vec, psi_target))
    ts = min(ts_cfg, ts_safe)
    head = (f"at {rate_hz:g} Hz with the rig's sensing ({ESTIMATOR_SENSING_TEXT[sensing]}, ZOH) the sampled loop "
            f"stays stable up to t_s = {lim_d['ts_max']:.3f} s, held psi = {lim_d['psi_max']:.3g} "
            "(heli_sim --limit, the check heli_rig applies)")
    if ts_cfg <= ts_safe:
        return ts, f"{head}; the scenario's t_s = {ts_cfg:g} s (psi = {psi_cfg:.3g}) is within the margin"
    return ts, (f"{head}; the chapter's t_s = {ts_cfg:g} s (psi = {psi_cfg:.3g}) is beyond it, so the rig run holds "
                f"psi at {RIG_PSI_MARGIN:g} x the limit: t_s = {ts:.3f} s (psi = {psi_held(vec, ts):.3g})")


#: Sample rates of the psi-limit table of the report (Hz).
LIMIT_RATES_HZ: tuple[float, ...] = (250.0, 500.0, 1000.0, 2000.0, 5000.0)
#: Sensings of the psi-limit table: ideal (the sample period alone), then every ``rig.estimator`` choice.
LIMIT_SENSINGS: tuple[str, ...] = ("ideal", "filter", "kalman")
#: The ``rig.estimator`` choices the report compares, and the encoder noise (counts, seeded) of the
#: extra rig-realistic run at the rig's rate (issue 12's condition: 0.5 counts).
ESTIMATORS: tuple[str, ...] = ("filter", "kalman")
RIG_REALISTIC_NOISE_COUNTS = 0.5
#: Rates of the continuous vs rig-realistic comparison of the report (Hz).
RIG_REALISTIC_RATES_HZ: tuple[float, ...] = (1000.0, 5000.0)


def psi_limit_table(run: Run, cache_dir: Path | None = None, rates: Sequence[float] = LIMIT_RATES_HZ,
                    delay_rates: Sequence[float] = ()) -> tuple[list[dict[str, Any]], bool]:
    """The largest held psi each sample rate carries: ideal sensing, and with each estimator of the rig.

    Without a computation delay at every rate of ``rates``; with a one-sample delay (``heli_sim --delay 1``,
    ``rig.delay_samples = 1``) for each estimator at the rates of ``delay_rates``.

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
        Sample rates (Hz), no delay.
    delay_rates : sequence of float
        Sample rates (Hz) of the rows with a one-sample delay (each of :data:`ESTIMATORS`).

    Returns
    -------
    rows : list of dict
        Per (sensing, rate, delay): the ``--limit`` JSON (``rate_hz``, ``sensing``, ``delay_samples``,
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
    h.update(repr((list(rates), list(delay_rates))).encode())
    key = h.hexdigest()
    cache = cache_dir / "psi_limits.json" if cache_dir is not None else None
    if cache is not None and cache.exists():
        try:
            c = json.loads(cache.read_text())
            if c.get("key") == key:
                return list(c["rows"]), True
        except (ValueError, KeyError):
            pass
    from heli_ptc.tools import progress

    jobs = ([(sens, r, 0) for sens in LIMIT_SENSINGS for r in rates]
            + [(sens, r, 1) for sens in ESTIMATORS for r in delay_rates])
    with ThreadPoolExecutor(max_workers=2) as ex, progress.bar(len(jobs), "psi limits", "runs") as b:
        futs = [ex.submit(c_limit, run, r, sens, scen, d) for sens, r, d in jobs]
        for f in futs:
            f.add_done_callback(lambda _f: b.update(1))
        rows = [f.result() for f in futs]
    if cache is not None:
        cache.parent.mkdir(parents=True, exist_ok=True)
        cache.write_text(json.dumps({"key": key, "rows": rows}, indent=1))
    return rows, False


def _v_max(run: Run) -> tuple[float, float]:
    """The amplifier limits (V) of the run's plant parameters."""
    from heli_ptc.models import signals

    pp = run.vec.pp
    return float(pp[signals.PP.index("V_max_p")]), float(pp[signals.PP.index("V_max_y")])


#: Width (s) of the bins of the pitch-error traces of the report's log-scale figure (max ``|x1|`` per bin).
TRACE_BIN_S = 0.05


def error_trace(t: Any, err: Any, bin_s: float = TRACE_BIN_S) -> tuple[list[float], list[float]]:
    """Max ``|error|`` per bin of ``bin_s`` seconds: a small trace that keeps the peaks (for a log-scale figure).

    Parameters
    ----------
    t, err : array_like, shape (N,)
        Times (s) and errors.
    bin_s : float
        Bin width (s).

    Returns
    -------
    t_bin, e_bin : list of float
        The start of each non-empty bin and the max ``|err|`` in it.
    """
    import numpy as np

    t, err = np.asarray(t, dtype=float), np.abs(np.asarray(err, dtype=float))
    if t.size == 0:
        return [], []
    k = np.floor((t - t[0]) / bin_s).astype(np.int64)
    starts = np.flatnonzero(np.r_[True, k[1:] != k[:-1]])
    return [float(x) for x in t[starts]], [float(x) for x in np.maximum.reduceat(err, starts)]


def rr_label(r: dict[str, Any]) -> str:
    """A :func:`rig_realistic_runs` row's name: ``continuous t_s 9.245`` or ``rig kalman 1000 Hz, noise 0.5``."""
    if r["mode"] == "continuous":
        return f"continuous t_s {r['ts']:.3f}"
    return (f"rig {r['estimator']} {r['rate_hz']:g} Hz" + (" delay 1" if r.get("delay_samples", 0) else "")
            + (f", noise {r['noise_counts']:g}" if r["noise_counts"] > 0 else ""))


def rig_realistic_runs(run: Run, ts: float, rates: Sequence[float] = RIG_REALISTIC_RATES_HZ,
                       out: Path | None = None, fmt: str = "parquet", full: bool = False,
                       estimator: str | None = None, noise: tuple[float, float] | None = None,
                       delay: int = 0, continuous: bool = True) -> list[dict[str, Any]]:
    """Continuous vs rig-realistic (``heli_sim --mode rig``) tracking at the same freeze time.

    The statistics use every sample of each run (streamed from heli_sim over a pipe); the files keep
    the rows the figures need (:func:`outputs.figure_decimate`) unless ``full``.

    Parameters
    ----------
    run : Run
        The scenario.
    ts : float
        Freeze time for every run (one the rig's sample rate carries).
    rates : sequence of float
        Sample rates of the rig-realistic runs (Hz).
    out : Path, optional
        Directory for the trajectory files (default the run's output directory).
    fmt : str
        ``"parquet"`` or ``"csv"``.
    full : bool
        Write every row (continuous: every ``sim.decimate``-th step; rig: every sample).
    estimator : {"filter", "kalman"}, optional
        ``rig.estimator`` of the rig-realistic runs (default: the scenario's); the files are named
        after it when it is not the scenario's.
    noise : (float, float), optional
        ``(counts, rate_hz)``: one more rig-realistic run at that rate with seeded encoder noise of
        that many counts (``heli_sim --noise-counts``, its default seed).
    delay : {0, 1}
        The rig-realistic runs' computation delay (``heli_sim --delay``; 1: the volts computed at t_k are
        written at t_{k+1}); their files are named ``rig_[<estimator>_]delay1_...`` then.
    continuous : bool
        Whether to include the continuous run at ``ts`` (False: the rig-realistic runs only).

    Returns
    -------
    list of dict
        Per run: ``mode``, ``estimator``, ``delay_samples``, ``ts``, ``noise_counts``, ``rate_hz`` (NaN for
        continuous), ``rc``,
        ``e_theta_deg`` and
        ``e_psi_deg`` (max ``|angle - reference|`` of the TRUE plant state from t_p on), ``V_p_peak``,
        ``V_y_peak`` (volts reaching the motors), ``clip_fraction`` (law command beyond the
        clip), ``dV_median`` (median ``|V_p|`` change per sample after t_s + 0.5 s), ``wall_s``, ``csv``
        (the file), ``rows`` (streamed), ``written``, ``stderr``, ``trace`` (``(t, max |x1| (deg))`` per
        :data:`TRACE_BIN_S` bin, :func:`error_trace`).
    """
    from concurrent.futures import ThreadPoolExecutor

    import numpy as np
    from heli_ptc.models import signals
    from heli_ptc.tools import outputs

    exe = _binary("equiv", "heli_sim")
    out = out or run.out
    own = str(run.vec.values["rig.estimator"])
    estimator = estimator or own
    tag = ("" if estimator == own else f"{estimator}_") + ("delay1_" if delay else "")
    scen = run.scenario_for_c({"timing.ts": ts, "rig.estimator": estimator},
                              name=f"rig_realistic_{tag}scenario.json")
    sha = outputs.sha256_of(scen)
    tp = float(run.vec.values["timing.tp"])
    t_end = run.vec.t_end
    vmax = _v_max(run)
    col = {c: i for i, c in enumerate(signals.CSV_COLUMNS)}
    dec_c = int(run.vec.values["sim.decimate"])
    n_c = int(round(t_end / run.vec.dt))

    def one(job: tuple[str, float, float]) -> dict[str, Any]:
        mode, rate, counts = job
        suf = outputs.SUFFIX[fmt]
        noisy = f"_noise{counts:g}" if counts > 0 else ""
        path = out / (f"cont_ts{ts:.3f}{suf}" if mode == "continuous" else f"rig_{tag}{rate:g}Hz{noisy}{suf}")
        cmd = [str(exe), str(scen), "--mode", mode]
        if mode == "rig":
            cmd += ["--rate", f"{rate:g}", "--decimate", "1", "--delay", str(int(delay))]
            if counts > 0:
                cmd += ["--noise-counts", f"{counts:g}"]
            n = int(round(t_end * rate))
            keep = 1 if full else outputs.figure_decimate(n)
            dec = keep
        else:
            cmd += ["--decimate", str(dec_c)]
            keep = 1 if full else outputs.figure_decimate(n_c, dec_c) // dec_c
            dec = keep * dec_c
        meta = {"scenario_sha256": sha, "source": f"heli_sim --mode {mode}", "decimate": dec,
                "dt": run.vec.dt if mode == "continuous" else 1.0 / rate, "mode": mode}
        rc, err, st, wall = stream_c_sim(cmd, path, meta, fmt, t_end, f"{mode} {'' if mode == 'continuous' else rate}",
                                         keep_every=keep, keep_rows=True)
        row: dict[str, Any] = {"mode": mode, "estimator": estimator if mode == "rig" else "-",
                               "delay_samples": int(delay) if mode == "rig" else 0, "ts": ts,
                               "noise_counts": counts, "rate_hz": rate, "rc": rc if st is not None or rc else 1,
                               "wall_s": wall, "csv": rel(path), "stderr": err}
        if rc != 0 or st is None:
            return row
        data = st.rows
        rows = data[:, :len(signals.CSV_COLUMNS)]
        extra = {c: data[:, len(signals.CSV_COLUMNS) + i] for i, c in enumerate(st.columns[len(col):])}
        t = rows[:, 0]
        m = t >= tp
        row["rows"], row["written"] = int(rows.shape[0]), int(st.written)
        row["e_theta_deg"] = float(np.degrees(np.max(np.abs(rows[m, col["theta"]] - rows[m, col["theta_ref"]]))))
        row["e_psi_deg"] = float(np.degrees(np.max(np.abs(rows[m, col["psi"]] - rows[m, col["psi_ref"]]))))
        vp = extra["motor_p"] if "motor_p" in extra else rows[:, col["V_p"]]
        vy = extra["motor_y"] if "motor_y" in extra else rows[:, col["V_y"]]
        row["V_p_peak"], row["V_y_peak"] = float(np.max(np.abs(vp))), float(np.max(np.abs(vy)))
        row["clip_fraction"] = float(np.mean((np.abs(rows[:, col["V_cmd_p"]]) > vmax[0])
                                             | (np.abs(rows[:, col["V_cmd_y"]]) > vmax[1])))
        k = t > ts + 0.5
        row["dV_median"] = float(np.median(np.abs(np.diff(rows[k, col["V_p"]])))) if mode == "rig" else math.nan
        row["trace"] = error_trace(t, np.degrees(rows[:, col["theta"]] - rows[:, col["theta_ref"]]))
        return row

    jobs = ([("continuous", math.nan, 0.0)] * bool(continuous) + [("rig", float(r), 0.0) for r in rates]
            + ([("rig", float(noise[1]), float(noise[0]))] if noise is not None and noise[0] > 0 else []))
    with ThreadPoolExecutor(max_workers=2) as ex:  # 2 cores; each thread streams one heli_sim
        return list(ex.map(one, jobs))


def rig_realistic_estimates(nums: dict[str, Any], fmt: str, full: bool,
                            rates: Sequence[float] = RIG_REALISTIC_RATES_HZ) -> list[Any]:
    """Size estimates of the files :func:`rig_realistic_runs` writes.

    Parameters
    ----------
    nums : dict
        :func:`sim_numbers`.
    fmt : str
        Format.
    full : bool
        As in :func:`rig_realistic_runs`.
    rates : sequence of float
        Its rates.

    Returns
    -------
    list of outputs.Estimate
        One per file (those whose numbers are valid).
    """
    from heli_ptc.tools import outputs

    plans = [plan_trajectory(f"cont_ts*{outputs.SUFFIX[fmt]}", nums, fmt, None if full else "auto", "continuous")]
    for r in rates:
        p = plan_trajectory(f"rig_{r:g}Hz{outputs.SUFFIX[fmt]}", {**nums, "sim.decimate": 1}, fmt,
                            1 if full else "auto", "rig", r)
        plans.append(p)
    return [p[0] for p in plans if p is not None]


def refusal_reason(output: str) -> str:
    """The line of ``heli_rig`` (or ``heli_sim``) output that says why it refused or failed.

    Parameters
    ----------
    output : str
        Its standard output and error.

    Returns
    -------
    str
        The ``refusing: ...`` line when there is one, else the last line mentioning an error, else ``""``.
    """
    lines = [ln.strip() for ln in output.splitlines() if ln.strip()]
    for ln in lines:
        if "refusing:" in ln:
            return ln
    for ln in reversed(lines):
        if re.search(r"error|fault|fail|safe stop", ln, re.IGNORECASE):
            return ln
    return lines[-1] if lines else ""


def cmd_rig(args: argparse.Namespace) -> int:
    """Run the rig loop against its configured backend; return heli_rig's exit code."""
    from heli_ptc.tools import outputs

    scenario = resolve_input(args.scenario)
    overrides = overrides_from(args)
    run = Run(scenario, overrides, _out_arg(args))
    log = Path(args.log).resolve() if args.log else None
    if log is not None:
        rate = float(run.vec.values["rig.sample_rate_hz"])
        est = outputs.estimate(rel(log), args.run_time, 1.0 / rate, 1, "csv",
                               len(outputs.signals.CSV_COLUMNS) * RIG_MODE_COLUMN_FACTOR)
        say(f"rig: {est.describe()}")
        size_guard([est], args.max_output_mb, "rig")
    extra: dict[str, Any] = {}
    if args.safe_ts:
        ts, why = rig_ts(run, float(run.vec.values["rig.sample_rate_hz"]))
        extra["timing.ts"] = ts
        say(f"rig: {why}")
    rc, out = run_c_rig(run, extra, args.run_time, log)
    if args.json:
        emit_json({"exit_code": rc, "reason": refusal_reason(out) if rc else "", "output": out, "log": log})
    else:
        print(out)
    if rc != 0:
        print(f"heli rig: heli_rig exited {rc}: {refusal_reason(out)}", file=sys.stderr)
    return rc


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
    if args.json:
        emit_json({"values": res.values, "stderr": res.stderr, "sources": res.sources, "plant": plant,
                   "info": res.info, "parameter_file": out, "figure": fig})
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
        self.skipped: list[str] = []
        self.quick = False
        self.rows: Any = None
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


QUICK_HORIZON_AFTER_TP = 2.0
"""``demo --quick`` simulates up to t_p plus this many seconds (s), or the scenario's t_end if shorter."""
QUICK_RIG_TIME = 1.0
"""``demo --quick`` runs the rig loop this long (s)."""


def quick_overrides(nums: dict[str, Any], tp: Any) -> dict[str, Any]:
    """The scenario overrides of ``demo --quick``: the horizon cut to t_p + :data:`QUICK_HORIZON_AFTER_TP`.

    Parameters
    ----------
    nums : dict
        :func:`sim_numbers`.
    tp : Any
        The scenario's ``timing.tp`` (raw).

    Returns
    -------
    dict
        ``{"sim.t_end": ...}`` when that shortens the run, else empty.
    """
    t_end, tpv = _num(nums["sim.t_end"]), _num(tp)
    if t_end is None or tpv is None or t_end <= tpv + QUICK_HORIZON_AFTER_TP:
        return {}
    return {"sim.t_end": tpv + QUICK_HORIZON_AFTER_TP}


def _raw_value(scenario: Path, overrides: dict[str, Any], key: str) -> Any:
    from heli_ptc.models import scenario as sc

    try:
        node: Any = sc.with_overrides(sc.read_json(scenario), overrides)
    except sc.ScenarioError as e:
        raise UsageError(str(e)) from None
    for part in key.split("."):
        node = node.get(part) if isinstance(node, dict) else None
    return node if node is not None else sc.SCHEMA_BY_PATH[key].default


def cmd_demo(args: argparse.Namespace) -> int:
    """The main job: check/regenerate, build, simulate, compare, rig loop, report."""
    import numpy as np
    from heli_ptc.tools import outputs, progress

    scenario = resolve_input(args.scenario)
    overrides = overrides_from(args)
    fmt = args.format
    rig_time = args.rig_time if args.rig_time is not None else (QUICK_RIG_TIME if args.quick else 3.0)
    if args.quick:
        nums0 = sim_numbers(scenario, overrides)
        overrides = {**quick_overrides(nums0, _raw_value(scenario, overrides, "timing.tp")), **overrides}
    nums = sim_numbers(scenario, overrides)
    rates = (RIG_REALISTIC_RATES_HZ if not args.quick else
             tuple(r for r in (_num(nums["rig.sample_rate_hz"]),) if r))
    plans = [plan_trajectory(f"sim{outputs.SUFFIX[fmt]}", nums, fmt, None if args.full_resolution else "auto")]
    ests = [p[0] for p in plans if p is not None] + rig_realistic_estimates(nums, fmt, args.full_resolution, rates)
    rate0 = _num(nums["rig.sample_rate_hz"])
    if rate0:
        ests.append(outputs.estimate("rig.csv (heli_rig --log)", rig_time, 1.0 / rate0, 1, "csv",
                                     len(outputs.signals.CSV_COLUMNS) * RIG_MODE_COLUMN_FACTOR))
    for e in ests:
        say(f"demo: {e.describe()}")
    size_guard(ests, args.max_output_mb, "demo")
    run = Run(scenario, overrides, _out_arg(args))
    if args.quick:
        say(f"demo: --quick: horizon {run.vec.t_end:g} s, rig loop {rig_time:g} s, psi limits and rig-realistic "
            f"runs at {', '.join(f'{r:g}' for r in rates)} Hz only, no Lyapunov study")
    d = Demo(run, args.frozen)
    d.quick = bool(args.quick)
    N = 6

    t = d.step(1, N, "codegen check" + (" (--frozen)" if args.frozen else ""))
    ok, detail = _codegen_step(args.frozen)
    if not ok:
        say("demo: FAIL: generated/ is stale and --frozen was given; stopped before building or simulating.")
        d.check("codegen up to date", False, "generated/ does not match models/ (--frozen: not regenerated)")
        return _finish(d, None, args)
    d.check("codegen up to date", True, detail)

    t = d.step(2, N, "build the C harness (equivalence build for the simulator, rig build for the loop)")
    try:
        with progress.ticking("build"):
            bin_equiv = harness_bin("equiv")
        d.check("harness build (equiv)", True, f"{run.rel(bin_equiv)} in {time.perf_counter() - t:.1f} s")
    except StepFailed as e:
        d.check("harness build (equiv)", False, str(e))
        return _finish(d, None, args)

    t = d.step(3, N, f"C simulator heli_sim on {run.rel(run.scenario)} ({run.vec.t_end:g} s, dt {run.vec.dt:g} s)")
    dec0 = int(run.vec.values["sim.decimate"])
    dec = plans[0][1] if plans[0] is not None else dec0
    traj = run.out / f"sim{outputs.SUFFIX[fmt]}"
    run.out.mkdir(parents=True, exist_ok=True)
    try:
        # heli_sim writes every sim.decimate-th step over the pipe; the checks and the headline numbers use
        # all of those rows, the file keeps every dec-th step (the figures' resolution) unless --full-resolution
        st, wall = run_c_sim(run, traj, dec0, fmt=fmt, keep_every=dec // dec0)
        rows = st.rows
        d.rows = rows
        d.extras.update(sim_wall_s=wall, source="the C simulator heli_sim (equivalence build)",
                        summary_rows_note=f"every {dec0}-th step (sim.decimate), {rows.shape[0]} rows, streamed "
                        f"from heli_sim; the file keeps every {dec}-th step")
        d.check("C simulation", True, f"{run.rel(traj)} ({st.written} rows, every {dec} steps, "
                f"{outputs.human_bytes(traj.stat().st_size)}), {run.vec.t_end:g} s simulated in {wall:.2f} s "
                f"(real-time factor {run.vec.t_end / wall:.0f}x, process start and streaming included; "
                "the simulator alone: BENCHMARKS.md)")
    except (StepFailed, UsageError) as e:
        d.check("C simulation", False, str(e))
        return _finish(d, None, args)

    from heli_ptc.tools import reference as R

    t = d.step(4, N, "symbolic reference: CasADi RK4 iterated in CasADi, then the stiff Radau reference")
    n = R.n_steps_of(run.vec)
    with progress.ticking("CasADi reference"):
        xs = R.casadi_trajectory(run.vec, n)
    k = np.round(rows[:, R.COL["t"]] / run.vec.dt).astype(int)
    if k.min() < 0 or k.max() > n:
        d.check("C vs CasADi", False, "trajectory times outside the scenario's step grid")
        return _finish(d, traj, args)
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
    with progress.ticking("stiff reference"):
        st_ = R.stiff_trajectory(run.vec, te, rtol=1e-10, atol=1e-12)
        st2 = R.stiff_trajectory(run.vec, te, rtol=1e-8, atol=1e-10)
    acc = float(np.max(np.abs(st_.x - st2.x)))  # the looser run's error bounds the tight one's
    kc = np.searchsorted(k, kk)
    have = (kc < k.size) & (k[np.minimum(kc, k.size - 1)] == kk)
    xcols = [R.COL[c] for c in ("theta", "theta_dot", "psi", "psi_dot") + tuple(R.signals.EST.names)]
    c_state = rows[kc[have]][:, xcols]
    sdiff = float(np.max(np.abs(c_state - st_.x[have]))) if have.any() else math.nan
    d.extras["stiff"] = {"max_diff": sdiff, "times": list(te[have]), "accuracy": acc, "rtol": 1e-10,
                         "note": f"accuracy = max |rtol 1e-10 - rtol 1e-8| (an upper bound); "
                                 f"{st_.n_restarts} restarts at clip crossings, {st_.nfev} rhs evaluations"}
    d.check("C vs stiff reference", bool(sdiff < STIFF_TOL),
            f"max |diff| of the state = {sdiff:.3g} at {int(have.sum())} of {te.size} times on the output grid "
            f"(tolerance {STIFF_TOL:g}; stiff accuracy <= {acc:.2g}), {time.perf_counter() - t:.1f} s")

    t = d.step(5, N, f"rig loop heli_rig, {rig_time:g} s at the scenario's sample rate against the "
                     "in-process sim backend")
    rate = float(run.vec.values["rig.sample_rate_hz"])
    ts: float | None = None
    try:
        _binary("rig", "heli_rig")  # fail fast, before the limit analysis
        with progress.ticking("limit at the rig's rate"):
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
                            rig_time, rig_log)
        d.extras.update(rig=out or "(no output)", rig_note=f"Configuration: {why}. Backend `sim`, "
                        f"{rig_time:g} s, overrun budget {budget} missed deadlines in a row (a development "
                        "machine, not the rig's real-time PC; the rig's default is "
                        f"{int(run.vec.values['rig.max_overrun_streak'])}), log `{run.rel(rig_log)}`. "
                        "heli_rig output:")
        d.check("rig loop", rc == 0, f"heli_rig exited {rc} after {time.perf_counter() - t:.1f} s (t_s = {ts:.3f} s)"
                + (f": {refusal_reason(out)}" if rc != 0 else ""))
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
        lim_rows, lim_cached = psi_limit_table(run, run.out, rates if args.quick else LIMIT_RATES_HZ,
                                               delay_rates=(rate,))
        d.extras["psi_limits"] = lim_rows
        d.extras["psi_limits_note"] = ("C limit tool `heli_sim --limit` (harness/src/limit.c, the algorithm of "
                                       "tests/sampling_oracle.py), horizon max(sim.t_end, t_s + 5 s)"
                                       + (", cached" if lim_cached else "")
                                       + (", --quick: the rig's rate only, no noisy runs" if args.quick else ""))
        own = str(run.vec.values["rig.estimator"])
        rr = []
        for est in ESTIMATORS:  # each estimator at the t_s the rig would run it with (rig_ts's margin)
            lim_e = next((r for r in lim_rows if r["sensing"] == est and float(r["rate_hz"]) == rate
                          and r.get("delay_samples", 0) == 0), None)
            if est == own and ts is not None:
                ts_e = ts
            else:
                ts_e = rig_ts(run, rate, est, lim_e)[0]
            rr += rig_realistic_runs(run, ts_e, rates, fmt=fmt, full=args.full_resolution, estimator=est,
                                     noise=None if args.quick else (RIG_REALISTIC_NOISE_COUNTS, rate))
            # with a one-sample delay (rig.delay_samples = 1): at the t_s the delayed limit carries (rig_ts's
            # margin), the rig's rate, no continuous run (the delay is a rig-side effect); none when the delayed
            # loop carries no held psi at all
            lim_d = next((r for r in lim_rows if r["sensing"] == est and float(r["rate_hz"]) == rate
                          and r.get("delay_samples", 0) == 1), None)
            if lim_d is not None and not (lim_d["ts_max"] == 0.0 and lim_d["ts_unstable"] == 0.0):
                rr += rig_realistic_runs(run, rig_ts(run, rate, est, lim_d)[0], (rate,), fmt=fmt,
                                         full=args.full_resolution, estimator=est, delay=1, continuous=False)
        ts_rr = ts if ts is not None else float(run.vec.values["timing.ts"])
        d.extras["rig_realistic"] = rr
        d.extras["rig_realistic_ts"] = ts_rr
        vm = _v_max(run)
        ok = all(r["rc"] == 0 and r["V_p_peak"] <= vm[0] + 1e-9 and r["V_y_peak"] <= vm[1] + 1e-9 for r in rr)
        d.check("rig-realistic runs (heli_sim --mode rig)", ok,
                "; ".join(rr_label(r)
                          + (f": max error after t_p {r['e_theta_deg']:.3g} / {r['e_psi_deg']:.3g} deg"
                             if r["rc"] == 0 else f": exit {r['rc']}: {refusal_reason(r['stderr'])}") for r in rr)
                + f" (t_s per estimator: {', '.join(sorted({format(r['ts'], '.3f') for r in rr}))} s, "
                f"{time.perf_counter() - t:.1f} s"
                + (", limits cached)" if lim_cached else ")"))
    except (StepFailed, subprocess.TimeoutExpired, OSError) as e:
        d.check("rig-realistic runs (heli_sim --mode rig)", False, str(e))

    if args.quick:
        d.skipped.append("Lyapunov study (5.39): skipped (--quick)")
        d.skipped.append(f"rig-realistic runs with {RIG_REALISTIC_NOISE_COUNTS:g}-count encoder noise: "
                         "skipped (--quick)")
    else:
        t = time.perf_counter()
        say("      the proof's inequality (5.39) measured along the paper trajectory (tools/lyapunov.py)")
        try:
            import tempfile

            from heli_ptc.tools import lyapunov

            with tempfile.TemporaryDirectory() as td, progress.ticking("Lyapunov study"):
                md, nums_l = lyapunov.report(Path(td))
            d.extras.setdefault("sections", []).append(md)
            d.check("Lyapunov study (5.39) ran", True,
                    f"(5.39) holds on {100 * nums_l['holds_bound']:.1f} % of samples before t_s; |x1| decays like "
                    f"(t_p - t)^{nums_l['decay_exponent']:.2f} without a freeze ({time.perf_counter() - t:.1f} s)")
        except Exception as e:  # noqa: BLE001 -- a study that fails is reported as a failed check, not a crash
            d.check("Lyapunov study (5.39) ran", False, f"{type(e).__name__}: {e}")

    return _finish(d, traj, args)


def _finish(d: Demo, traj: Path | None, args: argparse.Namespace) -> int:
    from heli_ptc.tools import outputs, progress, report

    run = d.run
    path = None
    s: dict[str, float] = {}
    if traj is not None and traj.exists():
        t = d.step(6, 6, "report")
        try:
            rows = d.rows if d.rows is not None else outputs.read(traj)[0]
            s = report.summary(rows, run.vec)
            ok = s["clip_fraction"] == 0.0 and s["all_finite"] == 1.0
            d.check("voltages within the amplifier limits", ok,
                    f"peak |V_cmd_p| = {s['V_cmd_p_peak']:.2f} V (limit {s['V_max_p']:g}), |V_cmd_y| = "
                    f"{s['V_cmd_y_peak']:.2f} V (limit {s['V_max_y']:g}), clip active {100 * s['clip_fraction']:.2f} %")
            d.extras["checks"] = d.checks
            d.extras["title"] = f"Run report: {run.scenario.stem}" + (" (--quick)" if d.quick else "")
            if d.skipped:
                d.extras.setdefault("sections", []).append(
                    "## Skipped by --quick\n\n" + "\n".join(f"- {x}" for x in d.skipped) + "\n")
            with progress.ticking("report"):
                path = report.write_report(traj, run.vec, run.out, d.extras, rows=d.rows)
            say(f"      report written in {time.perf_counter() - t:.1f} s")
        except (outputs.TrajectoryError, ValueError) as e:
            d.check("report written", False, str(e))
    total = time.perf_counter() - d.t0
    failed = [c for c in d.checks if not c[1]]
    say("")
    say("=" * 78)
    say(f"demo summary ({total:.1f} s)" + (" --quick" if d.quick else ""))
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
    for x in d.skipped:
        say(f"  SKIP  {x}")
    if failed:
        say("  failed because:")
        for name, _, detail in failed:
            say(f"    - {name}: {detail}")
    if path is not None:
        say(f"  report   : {run.rel(path)}")
    say(f"  result   : {'FAIL (' + str(len(failed)) + ' check(s) failed)' if failed else 'PASS'}")
    say("=" * 78)
    if getattr(args, "json", False):
        emit_json({"result": "FAIL" if failed else "PASS", "quick": d.quick, "scenario": run.scenario,
                   "overrides": run.override_strs, "report": path, "trajectory": traj, "wall_s": total,
                   "checks": [{"name": n, "ok": ok, "detail": det} for n, ok, det in d.checks],
                   "failed": [{"name": n, "reason": det} for n, _, det in failed], "skipped": d.skipped,
                   "summary": s, "psi_limits": d.extras.get("psi_limits", []),
                   "rig_realistic": [{k: v for k, v in r.items() if k != "trace"}
                                     for r in d.extras.get("rig_realistic", [])]})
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


#: Subcommands that print results and take ``--json``.
JSON_COMMANDS = ("check", "sim", "report", "rig", "demo", "identify")


def _add_output_args(p: argparse.ArgumentParser, cmd: str) -> None:
    from heli_ptc.tools import outputs

    g = p.add_argument_group("outputs")
    if cmd in ("sim", "demo"):
        g.add_argument("--format", choices=outputs.FORMATS, default=outputs.FORMATS[0],
                       help="trajectory file format (default parquet: units and scenario/manifest hashes as "
                       "metadata; csv: the CSV_COLUMNS header, %%.17g)")
    g.add_argument("--max-output-mb", type=float, default=outputs.DEFAULT_MAX_OUTPUT_MB, metavar="MB",
                   help="size guard: refuse (exit 2) a run estimated to write more than MB megabytes "
                   f"(default {outputs.DEFAULT_MAX_OUTPUT_MB:g}; 'inf' disables)")


def add_common_args(p: argparse.ArgumentParser, cmd: str) -> None:
    """``--quiet``, ``--debug`` and (where results are printed) ``--json`` of a subcommand.

    Parameters
    ----------
    p : argparse.ArgumentParser
        The subcommand's parser.
    cmd : str
        Its name.
    """
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bars (they are off anyway when "
                   "standard error is not a terminal)")
    p.add_argument("--debug", action="store_true", help="show the Python traceback of a model error")
    if cmd in JSON_COMMANDS:
        p.add_argument("--json", action="store_true",
                       help="print the results as one JSON document on standard output (progress lines go to "
                       "standard error)")


def add_subcommand(sub: Any, name: str, fn: Callable[[argparse.Namespace], int], hlp: str) -> argparse.ArgumentParser:
    """Add one subcommand with the common flags and its exit codes in the ``--help`` epilog.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        From ``add_subparsers``.
    name : str
        Subcommand.
    fn : callable
        ``fn(args) -> exit code``.
    hlp : str
        One-line help.

    Returns
    -------
    argparse.ArgumentParser
        The subcommand's parser (add its own arguments).
    """
    from heli_ptc.tools import exit_codes

    p = sub.add_parser(name, help=hlp, description=hlp, epilog=exit_codes.epilog(name),
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.set_defaults(fn=fn)
    add_common_args(p, name)
    return p


def make_parser() -> argparse.ArgumentParser:
    """The argument parser.

    Returns
    -------
    argparse.ArgumentParser
        With one subparser per command (:func:`add_subcommand` adds more).
    """
    from heli_ptc.tools import outputs

    ap = _Parser(prog="python -m heli_ptc.tools.heli",
                 description="The helicopter toolchain: codegen, C harness, simulation, references, report.",
                 epilog="exit codes: 0 ok, 1 a check or step failed, 2 usage or bad input, 130 interrupted; "
                 "`heli rig` returns heli_rig's code. Each subcommand's --help lists its own.")
    sub = ap.add_subparsers(dest="cmd", required=True, parser_class=_Parser)
    cmds: dict[str, tuple[Callable[[argparse.Namespace], int], str]] = {
        "generate": (cmd_generate, "regenerate generated/ from models/"),
        "check": (cmd_check, "exit 1 when generated/ does not match models/"),
        "build": (cmd_build, "build the C harness (tools.harness.build)"),
        "sim": (cmd_sim, "simulate a scenario in the C simulator heli_sim (trajectory: Parquet or CSV)"),
        "report": (cmd_report, "write report.md and figures from a trajectory file (Parquet or CSV)"),
        "rig": (cmd_rig, "run the rig loop heli_rig (its exit code is returned)"),
        "demo": (cmd_demo, "the main job: check/regenerate, build, simulate, compare, rig loop, report"),
        "bench": (cmd_bench, "benchmarks -> BENCHMARKS.md (python -m heli_ptc.tools.bench)"),
        "identify": (cmd_identify, "identify the plant's parameters from a rig log (tools/identify.py)"),
    }
    for name, (fn, hlp) in cmds.items():
        p = add_subcommand(sub, name, fn, hlp)
        if name == "build":
            p.add_argument("--config", choices=("equiv", "rig", "all"), default="all")
        if name in ("sim", "report", "rig", "demo"):
            _add_scenario_args(p)
        if name in ("sim", "rig", "demo"):
            _add_output_args(p, name)
        if name == "sim":
            p.add_argument("-o", "--output", help="trajectory path, .parquet or .csv (default: <out>/sim.parquet, "
                           "or sim.csv with --format csv)")
            p.add_argument("--decimate", type=_decimate_arg, metavar="N|auto",
                           help="write every N-th step (and the last); auto: what the report's figures draw "
                           f"(about {outputs.FIGURE_ROWS} rows, a multiple of sim.decimate); default: sim.decimate")
            p.add_argument("--mode", choices=("continuous", "sampled", "rig"),
                           help="heli_sim --mode (default: the scenario's sim.mode); rig: the rig's own period code "
                           "on a simulated plant (encoders, filter, clip; its gain check applies)")
            p.add_argument("--reference", action="store_true",
                           help="use the Python CasADi reference instead of the C simulator (labelled as such)")
        if name == "report":
            p.add_argument("--trajectory", "--csv", dest="trajectory",
                           help="trajectory file, .parquet or .csv (default: <out>/sim.parquet, sim.csv, "
                           "reference.parquet or reference.csv, the first that exists)")
        if name == "rig":
            p.add_argument("--run-time", type=float, default=3.0, help="seconds (default 3)")
            p.add_argument("--log", help="CSV log path (heli_rig --log)")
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
            p.add_argument("--rig-time", type=float, default=None,
                           help=f"seconds of rig loop (default 3; --quick: {QUICK_RIG_TIME:g})")
            p.add_argument("--full-resolution", action="store_true",
                           help="write every sim.decimate-th step of the simulation and every sample of the "
                           "rig-realistic runs (default: the rows the figures draw; the checks use every row "
                           "either way)")
            p.add_argument("--quick", action="store_true",
                           help=f"smoke test: horizon t_p + {QUICK_HORIZON_AFTER_TP:g} s, rig loop "
                           f"{QUICK_RIG_TIME:g} s, psi limits and rig-realistic runs at the rig's sample rate only, "
                           "no Lyapunov study (5.39); still writes report.md")
    from heli_ptc.tools import sweep  # heli sweep (issue 15): its subparser and command live in tools/sweep.py

    sweep.add_subparser(sub, add_subcommand)
    return ap


def _is_model_error(e: BaseException) -> bool:
    """Whether an exception was raised in the model code under models/ (or is a model/scenario error)."""
    import traceback

    if type(e).__name__ in ("ModelError", "ScenarioError", "GenerateError"):
        return True
    for fr in traceback.extract_tb(e.__traceback__):
        try:
            if Path(fr.filename).resolve().relative_to(ROOT).as_posix().startswith("models/"):
                return True
        except ValueError:
            continue
    return False


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point.

    Parameters
    ----------
    argv : sequence of str, optional
        Arguments (default ``sys.argv[1:]``).

    Returns
    -------
    int
        Exit code (:mod:`heli_ptc.tools.exit_codes`): 0 ok, 1 a check or step failed, 2 usage or bad input
        (a model error under models/ included: one line), 130 interrupted; ``rig``: heli_rig's code.
    """
    from heli_ptc.tools import exit_codes, progress

    argv = list(argv) if argv is not None else sys.argv[1:]
    cmd = next((a for a in argv if not a.startswith("-")), "?")
    try:
        ap = make_parser()
        args = ap.parse_args(argv)
    except SystemExit as e:  # --help (0) and usage errors (2)
        return int(e.code or 0) if isinstance(e.code, int | None) else exit_codes.USAGE
    except Exception as e:  # noqa: BLE001 -- a model error while building the parser is one line, too
        if "--debug" in argv or not _is_model_error(e):
            raise
        from heli_ptc.codegen.__main__ import model_error_message

        print(f"heli {cmd}: error: {model_error_message(e)} (--debug shows the traceback)", file=sys.stderr)
        return exit_codes.USAGE
    _STATE["json"] = bool(getattr(args, "json", False))
    progress.set_quiet(args.quiet)
    try:
        return int(args.fn(args))
    except UsageError as e:
        print(f"heli {args.cmd}: error: {e}", file=sys.stderr)
        return exit_codes.USAGE
    except StepFailed as e:
        print(f"heli {args.cmd}: FAILED: {e}", file=sys.stderr)
        return exit_codes.FAILED
    except KeyboardInterrupt:
        print(f"heli {args.cmd}: interrupted", file=sys.stderr)
        return exit_codes.INTERRUPTED
    except Exception as e:  # noqa: BLE001 -- model errors become one line; anything else is a bug: traceback
        if args.debug or not _is_model_error(e):
            raise
        from heli_ptc.codegen.__main__ import model_error_message

        print(f"heli {args.cmd}: error: {model_error_message(e)} (--debug shows the traceback)", file=sys.stderr)
        return exit_codes.USAGE


if __name__ == "__main__":
    os.environ.setdefault("MPLBACKEND", "Agg")
    sys.exit(main())
