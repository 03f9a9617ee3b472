"""Benchmarks as ratios measured side by side: ``python -m heli_ptc.tools.bench [--quick] [--out FILE]``.

Every timing claim is a ratio against a baseline measured in the same run
(the machines are shared and noisy), each a median of repeated runs with
baseline and subject interleaved (ABAB):

* generated controller step vs its *floor* (a C kernel doing only the
  transcendental calls and divisions of the compiled generated function, on
  the arguments the generated code saw at the same input points) and vs the
  same law hand-written in C (``bench/hand_ctrl.c``, checked numerically
  first), in the rig (-O2), -O3 -march=native and equivalence
  (-O2 -ffp-contract=off) builds;
* the closed-loop RK4 step vs its floor;
* the simulator (``heli_sim``, paper scenario) vs CasADi's own evaluator
  iterating the same step inside one call (``mapaccum``), and vs SciPy's Radau
  on the same model at a matched accuracy;
* code generation, drift check and harness rebuild wall times; the rig loop's
  timing statistics; code size and stack use of the generated controller.

The C timing driver is ``bench/bench_main.c``; this module builds it with the
compiler directly (the same flags as the CMake builds), runs it and writes
``BENCHMARKS.md``. ``--quick`` uses few repetitions and short horizons (CI
smoke test; its numbers are not meant to be read).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from heli_ptc import ROOT, NotACheckoutError, require_checkout

BENCH = ROOT / "bench"
GENERATED = ROOT / "generated"
SCENARIO = ROOT / "scenarios" / "paper.json"
BUILD = ROOT / "build" / "bench"

STRICT = ("-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror")
#: Build configurations: name -> (optimisation flags, what they correspond to).
CONFIGS: dict[str, tuple[tuple[str, ...], str]] = {
    "rig": (("-O2",), "rig build (-O2)"),
    "native": (("-O3", "-march=native"), "rig build variant (-O3 -march=native)"),
    "equiv": (("-O2", "-ffp-contract=off"), "equivalence build (-O2 -ffp-contract=off)"),
}
GEN_STEMS = ("heli_reference", "heli_ctrl", "heli_cl")
#: Export -> (generated stem, kernel name of the recorder / floor).
KERNELS = {"heli_reference": ("heli_reference", "ref"), "heli_ctrl_step": ("heli_ctrl", "ctrl"),
           "heli_cl_rk4": ("heli_cl", "rk4")}
#: Max relative difference hand-written vs generated law before anything is timed.
CHECK_TOL = 1e-12
CALLS = ("sincos", "sin", "cos", "tanh", "pow")


@dataclass
class Mode:
    """Sizes of one run.

    Attributes
    ----------
    quick : bool
        CI smoke mode.
    reps : int
        Repetitions of every C micro-benchmark (median reported).
    calls, rk4_calls : int
        Calls per timed block (controller, RK4 step).
    t_end : float
        Simulated horizon (s) of the simulator comparisons.
    sim_reps : int
        ABAB rounds of the simulator comparisons.
    points : int
        Input points taken from the trajectory.
    """

    quick: bool
    reps: int
    calls: int
    rk4_calls: int
    t_end: float
    sim_reps: int
    points: int


QUICK = Mode(True, 3, 4000, 800, 0.5, 1, 200)
FULL = Mode(False, 31, 20000, 4000, 30.0, 3, 1000)


def _run(cmd: Sequence[str], cwd: Path | None = None, check: bool = True,
         env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    r = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, cwd=cwd, env=env)
    if check and r.returncode != 0:
        raise RuntimeError(f"command failed ({r.returncode}): {' '.join(map(str, cmd))}\n{r.stdout}\n{r.stderr}")
    return r


def _cc() -> str:
    return os.environ.get("CC", "cc")


def _timed(fn: Callable[[], object]) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


# ---------------------------------------------------------------------------
# inputs: points of the paper trajectory
# ---------------------------------------------------------------------------

def write_points(path: Path, n_points: int, csv: Path) -> None:
    """Write the driver's input points: ``n_points`` states of the paper trajectory.

    Parameters
    ----------
    path : Path
        Output text file (format in ``bench/bench.h``).
    n_points : int
        Number of points, evenly spaced over the CSV rows.
    csv : Path
        A ``heli_sim`` trajectory CSV of the paper scenario.
    """
    from heli_ptc.models import signals
    from heli_ptc.models.scenario import load_vectors
    from heli_ptc.tools.reference import COL, read_csv

    vec = load_vectors(SCENARIO)
    rows = read_csv(csv)
    idx = np.unique(np.linspace(0, rows.shape[0] - 1, n_points).round().astype(int))
    cols = [COL["t"]] + [COL[n] for n in signals.X.names]
    pts = rows[idx][:, cols]
    with path.open("w", encoding="ascii") as fh:
        fh.write(f"{len(idx)} {vec.dt:.17g}\n")
        fh.write(" ".join(f"{v:.17g}" for v in (*vec.refp, *vec.pc, *vec.pp)) + "\n")
        for p in pts:
            fh.write(" ".join(f"{v:.17g}" for v in p) + "\n")


# ---------------------------------------------------------------------------
# building the driver
# ---------------------------------------------------------------------------

def source_divisions(c_source: Path, export: str) -> int:
    """Divisions in the body of one generated function (all straight-line, all executed).

    Parameters
    ----------
    c_source : Path
        The generated ``.c``.
    export : str
        Exported symbol, e.g. ``"heli_ctrl_step"``.

    Returns
    -------
    int
        Occurrences of ``(x/y)`` in the ``casadi_fN`` the export wraps.
    """
    src = c_source.read_text()
    m = re.search(rf"int {export}\(const casadi_real\*\* arg[^{{]*\{{\s*return (casadi_f\d+)\(", src)
    if m is None:
        raise RuntimeError(f"{c_source.name}: cannot find the body of {export}")
    body = src[src.index(f"static int {m.group(1)}("):]
    body = body[:body.index("\n}\n")]
    return len(re.findall(r"\(\s*[\w.]+\s*/\s*[\w.]+\s*\)", body))


def dynamic_counts(objs: Sequence[Path], out: Path, gen_dir: Path, points: Path,
                   flags: Sequence[str]) -> dict[str, dict[str, int]]:
    """Count the libm calls of one evaluation of each kernel, as the compiled objects make them.

    Links the objects with ``bench/count.c`` and ``-Wl,--wrap=`` for sin, cos,
    sincos, tanh and pow (GCC's sin/cos fusion and path duplication are thus
    accounted for); divisions from :func:`source_divisions`.

    Parameters
    ----------
    objs : sequence of Path
        Compiled generated objects.
    out : Path
        Build directory.
    gen_dir : Path
        ``generated/``.
    points : Path
        Points file.
    flags : sequence of str
        Optimisation flags.

    Returns
    -------
    dict
        kernel (ref, ctrl, rk4) -> counts ``sincos, sin, cos, tanh, pow, div``.
    """
    o = out / "count.o"
    _compile(BENCH / "count.c", o, flags, gen_dir)
    oc = out / "count_common.o"
    _compile(BENCH / "common.c", oc, flags, gen_dir)
    exe = out / "bench_count"
    wrap = ",".join(f"--wrap={c}" for c in CALLS)
    _run([_cc(), *objs, o, oc, f"-Wl,{wrap}", "-o", exe, "-lm"])
    counts: dict[str, dict[str, int]] = {}
    for line in _run([exe, points]).stdout.splitlines():
        k, *v = line.split()
        counts[k] = dict(zip(CALLS, map(int, v), strict=True))
    for export, (stem, k) in KERNELS.items():
        counts[k]["div"] = source_divisions(gen_dir / f"{stem}.c", export)
    return counts


@dataclass
class Build:
    """A built timing driver.

    Attributes
    ----------
    name : str
        Configuration name.
    exe : Path
        ``bench_time``.
    floor : Path
        Floor arguments file.
    counts : dict
        Per kernel (ref, ctrl, rk4) the counts of :func:`dynamic_counts`.
    text_bytes : int
        ``.text`` of the generated controller object.
    stack : str
        ``-fstack-usage`` lines of the controller.
    """

    name: str
    exe: Path
    floor: Path
    counts: dict[str, dict[str, int]]
    text_bytes: int = 0
    stack: str = ""
    flags: tuple[str, ...] = field(default_factory=tuple)


def _compile(src: Path, obj: Path, flags: Sequence[str], gen_dir: Path, extra: Sequence[str] = ()) -> None:
    _run([_cc(), *STRICT, *flags, *extra, "-I", gen_dir, "-I", BENCH, "-c", src, "-o", obj])


def build_recorder(out: Path, gen_dir: Path) -> Path:
    """Build ``bench_record`` (the generated C with every libm call logged).

    Parameters
    ----------
    out : Path
        Build directory.
    gen_dir : Path
        ``generated/`` to use.

    Returns
    -------
    Path
        The executable.
    """
    out.mkdir(parents=True, exist_ok=True)
    objs = []
    for stem in GEN_STEMS:
        o = out / f"rec_{stem}.o"
        _compile(gen_dir / f"{stem}.c", o, ("-O2", "-ffp-contract=off"), gen_dir,
                 ("-Wno-unused-parameter", "-include", str(BENCH / "record.h")))
        objs.append(o)
    for s in ("record", "common"):
        o = out / f"rec_{s}.o"
        _compile(BENCH / f"{s}.c", o, ("-O2",), gen_dir)
        objs.append(o)
    exe = out / "bench_record"
    _run([_cc(), *objs, "-o", exe, "-lm"])
    return exe


def record_calls(recorder: Path, points: Path) -> dict[str, list[dict[str, list[tuple[float, float]]]]]:
    """Arguments of every transcendental call, per kernel and point.

    Parameters
    ----------
    recorder : Path
        ``bench_record``.
    points : Path
        Points file.

    Returns
    -------
    dict
        kernel -> list over points of {op: [(a, b), ...]} (op in s, c, t, p).
    """
    txt = _run([recorder, points]).stdout
    calls: dict[str, list[dict[str, list[tuple[float, float]]]]] = {}
    for line in txt.splitlines():
        k, p, op, a, b = line.split()
        lst = calls.setdefault(k, [])
        ip = int(p)
        while len(lst) <= ip:
            lst.append({"s": [], "c": [], "t": [], "p": []})
        lst[ip][op].append((float(a), float(b)))
    return calls


def floor_arguments(calls: list[dict[str, list[tuple[float, float]]]], cnt: dict[str, int],
                    xs: np.ndarray) -> np.ndarray:
    """The floor kernel's argument block of every point (layout of ``bench/floor.c``).

    Parameters
    ----------
    calls : list of dict
        Recorded calls of one kernel, per point.
    cnt : dict
        Compiled call and division counts of that kernel.
    xs : ndarray, shape (P, 11)
        States (numerators of the divisions).

    Returns
    -------
    ndarray, shape (P, stride)
        Arguments; sincos takes the sin arguments that also occur as cos
        arguments, divisions ``x_i / (1 + |tanh argument|)``.
    """
    rows = []
    for p, rec in enumerate(calls):
        s = [a for a, _ in rec["s"]]
        c = [a for a, _ in rec["c"]]
        t = [a for a, _ in rec["t"]] or [0.5]
        both = [a for a in s if a in c]
        sc = (both * cnt["sincos"])[:cnt["sincos"]] if both else s[:cnt["sincos"]]
        s_rest = [a for a in s if a not in sc] or s or [0.5]
        c_rest = [a for a in c if a not in sc] or c or [0.5]
        pw = [x for ab in rec["p"] for x in ab] or [1.5, 1.0]

        def take(seq: list[float], n: int) -> list[float]:
            return [seq[i % len(seq)] for i in range(n)]

        row = take(sc, cnt["sincos"]) + take(s_rest, cnt["sin"]) + take(c_rest, cnt["cos"])
        row += take(t, cnt["tanh"]) + take(pw, 2 * cnt["pow"])
        for i in range(cnt["div"]):
            row += [xs[p, i % xs.shape[1]] + 0.25, 1.0 + abs(t[i % len(t)])]
        rows.append(row)
    return np.asarray(rows, dtype=float)


def build_driver(name: str, flags: Sequence[str], out: Path, gen_dir: Path,
                 calls: dict[str, list[dict[str, list[tuple[float, float]]]]], points: Path) -> Build:
    """Compile the generated C, count its calls, and build ``bench_time`` for one configuration.

    Parameters
    ----------
    name : str
        Configuration name.
    flags : sequence of str
        Optimisation flags (generated C, floor, hand-written law alike).
    out : Path
        Build directory.
    gen_dir : Path
        ``generated/`` to use.
    calls : dict
        Output of :func:`record_calls`.
    points : Path
        Points file.

    Returns
    -------
    Build
        The driver and what was measured on the objects.
    """
    out.mkdir(parents=True, exist_ok=True)
    objs = []
    for stem in GEN_STEMS:
        o = out / f"{stem}.o"
        _compile(gen_dir / f"{stem}.c", o, flags, gen_dir, ("-Wno-unused-parameter", "-fstack-usage"))
        objs.append(o)
    counts = dynamic_counts(objs, out, gen_dir, points, flags)
    xs = np.loadtxt(points, skiprows=2, ndmin=2)[:, 1:]
    blocks = [floor_arguments(calls[k], counts[k], xs) for k in ("ref", "ctrl", "rk4")]
    floor_file = out / "floor_args.bin"
    with floor_file.open("wb") as fh:
        for b in blocks:
            fh.write(np.ascontiguousarray(b, dtype="<f8").tobytes())
    defs = []
    for k in ("ref", "ctrl", "rk4"):
        c = counts[k]
        for key, v in (("NSC", c["sincos"]), ("NS", c["sin"]), ("NC", c["cos"]), ("NT", c["tanh"]),
                       ("NP", c["pow"]), ("ND", c["div"])):
            defs.append(f"-DFLOOR_{k.upper()}_{key}={v}")
    for s in ("floor", "hand_ctrl", "bench_main", "common"):
        o = out / f"{s}.o"
        _compile(BENCH / f"{s}.c", o, flags, gen_dir, defs if s == "floor" else ())
        objs.append(o)
    exe = out / "bench_time"
    _run([_cc(), *objs, "-o", exe, "-lm"])
    size = _run(["size", "-A", out / "heli_ctrl.o"]).stdout
    m = re.search(r"^\.text\s+(\d+)", size, re.M)
    su = (out / "heli_ctrl.su").read_text() if (out / "heli_ctrl.su").exists() else ""
    stack = "; ".join(" ".join(ln.split("\t")[0].split(":")[-1:] + ln.split("\t")[1:]) for ln in su.splitlines()
                      if "f0" in ln or "heli_ctrl_step\t" in ln)
    return Build(name, exe, floor_file, counts, int(m.group(1)) if m else 0, stack, tuple(flags))


# ---------------------------------------------------------------------------
# measurements
# ---------------------------------------------------------------------------

@dataclass
class Micro:
    """Micro-benchmark results of one driver.

    Attributes
    ----------
    ns : dict of str to float
        Median ns/call per subject.
    ratio : dict of str to float
        Median over repetitions of subject/baseline measured in the same repetition.
    check : str
        The hand-vs-generated check line.
    check_err : float
        Max relative difference hand vs generated.
    """

    ns: dict[str, float]
    ratio: dict[str, float]
    check: str
    check_err: float


RATIOS = {"gen_ctrl/floor_ctrl": ("gen_ctrl", "floor_ctrl"), "gen_ctrl/hand_ctrl": ("gen_ctrl", "hand_ctrl"),
          "gen_refctrl/floor_refctrl": ("gen_refctrl", "floor_refctrl"),
          "gen_refctrl/hand_refctrl": ("gen_refctrl", "hand_refctrl"),
          "hand_ctrl/floor_ctrl": ("hand_ctrl", "floor_ctrl"),
          "gen_rk4/floor_rk4": ("gen_rk4", "floor_rk4")}


def run_micro(b: Build, points: Path, mode: Mode, reps: int | None = None) -> Micro:
    """Run a driver's interleaved micro-benchmarks.

    Parameters
    ----------
    b : Build
        The driver.
    points : Path
        Points file.
    mode : Mode
        Sizes.
    reps : int, optional
        Repetitions (default ``mode.reps``).

    Returns
    -------
    Micro
        Medians and same-repetition ratios.
    """
    out = _run([b.exe, points, b.floor, "--reps", reps or mode.reps, "--calls", mode.calls,
                "--rk4-calls", mode.rk4_calls]).stdout
    per: dict[int, dict[str, float]] = {}
    check = []
    err = 0.0
    for line in out.splitlines():
        f = line.split()
        if f[0] == "time":
            per.setdefault(int(f[1]), {})[f[2]] = float(f[3])
        elif f[0] == "check":
            check.append(" ".join(f[1:]))
            err = max(err, float(f[2]))
    subjects = list(next(iter(per.values())).keys())
    if not err <= CHECK_TOL:
        # the model was edited and the hand-written baseline no longer computes the same law: say so and
        # report the generated code alone (the baseline is a benchmark, not a reference)
        print(f"bench: {b.name}: the hand-written law (bench/hand_ctrl.c) no longer matches the model "
              f"({'; '.join(check)}; tolerance {CHECK_TOL:g}): reporting the generated code alone", file=sys.stderr)
        subjects = [s for s in subjects if not s.startswith("hand_")]
    ns = {s: statistics.median(r[s] for r in per.values()) for s in subjects}
    ratio = {k: statistics.median(r[a] / r[bb] for r in per.values()) for k, (a, bb) in RATIOS.items()
             if a in ns and bb in ns}
    return Micro(ns, ratio, "; ".join(check), err)


def heli_sim_run(exe: Path, t_end: float, out_csv: Path) -> float:
    """Wall time of one ``heli_sim`` run of the paper scenario (decimate 1000).

    Parameters
    ----------
    exe : Path
        ``heli_sim``.
    t_end : float
        Horizon (s).
    out_csv : Path
        CSV output.

    Returns
    -------
    float
        Seconds (process start to exit).
    """
    return _timed(lambda: _run([exe, SCENARIO, "-o", out_csv, "--decimate", "1000", "--t-end", f"{t_end:g}"]))


def casadi_mapaccum(n_steps: int) -> Callable[[], np.ndarray]:
    """A closure running ``n_steps`` of ``heli_cl_rk4`` inside one CasADi ``mapaccum`` call.

    Parameters
    ----------
    n_steps : int
        Steps.

    Returns
    -------
    callable
        Returns the final state; the Function is built before (not timed).
    """
    import casadi as ca
    from heli_ptc.models import signals
    from heli_ptc.models.scenario import load_vectors
    from heli_ptc.tools.reference import function

    vec = load_vectors(SCENARIO)
    f = function("heli_cl_rk4")
    x = ca.MX.sym("x", signals.X.size)
    t = ca.MX.sym("t")
    args = [ca.MX.sym(n, s) for n, s in (("dt", 1), ("refp", signals.REFP.size), ("pc", signals.PC.size),
                                          ("pp", signals.PP.size), ("pp_true", signals.PP.size))]
    step = ca.Function("step_xfirst", [x, t, *args], [f(t, args[0], x, *args[1:])])
    acc = step.mapaccum("acc", n_steps)
    tk = (np.arange(n_steps, dtype=float) * vec.dt)[None, :]

    def go() -> np.ndarray:
        return np.array(acc(vec.x0, tk, vec.dt, vec.refp, vec.pc, vec.pp, vec.pp_true))[:, -1]

    return go


def sim_state_at(csv: Path, t: float) -> np.ndarray:
    """The closed-loop state X of a ``heli_sim`` CSV at the row closest to ``t``."""
    from heli_ptc.models import signals
    from heli_ptc.tools.reference import COL, read_csv

    rows = read_csv(csv)
    i = int(np.argmin(np.abs(rows[:, COL["t"]] - t)))
    return rows[i, [COL[n] for n in signals.X.names]]


def radau_comparison(sim: Path, mode: Mode, csim_wall: float, tmp: Path) -> dict[str, object]:
    """SciPy Radau on the same model at a matched accuracy vs ``heli_sim``.

    The accuracy of the C simulator (RK4, dt = 1e-4) is measured against a
    tight Radau run (rtol 1e-12, atol 1e-14; quick: 1e-10) at the report
    times (every 0.1 s) as the max over times of the max-norm error of X.
    Radau is then timed at the loosest rtol in {1e-5, ..., 1e-11} (atol =
    rtol/100) whose own error against the same tight run is at most that of
    the C simulator (if none is, the tight run itself is timed, and the ratio
    understates the gap).

    Parameters
    ----------
    sim : Path
        ``heli_sim``.
    mode : Mode
        Sizes.
    csim_wall : float
        Median ``heli_sim`` wall time on this horizon (s).
    tmp : Path
        Scratch directory.

    Returns
    -------
    dict
        Errors, chosen tolerance, times, ratio.
    """
    from heli_ptc.models import signals
    from heli_ptc.models.scenario import load_vectors
    from heli_ptc.tools.reference import COL, read_csv, stiff_trajectory

    vec = load_vectors(SCENARIO)
    t_eval = np.round(np.arange(0.0, mode.t_end + 1e-9, 0.1), 10)
    csv = tmp / "radau_c.csv"
    _run([sim, SCENARIO, "-o", csv, "--decimate", "1000", "--t-end", f"{mode.t_end:g}"])
    rows = read_csv(csv)
    sel = np.isin(np.round(rows[:, COL["t"]], 10), t_eval)
    xc = rows[sel][:, [COL[n] for n in signals.X.names]]
    t0 = time.perf_counter()
    truth_rtol = 1e-10 if mode.quick else 1e-12
    truth = stiff_trajectory(vec, t_eval, rtol=truth_rtol, atol=truth_rtol * 1e-2)
    t_truth = time.perf_counter() - t0
    e_c = float(np.max(np.abs(xc - truth.x)))
    ts = float(vec.pc[signals.PC.index("ts")])
    e_t = np.max(np.abs(xc - truth.x), axis=1)
    windows = [(f"t < {ts - 0.05:g}", t_eval < ts - 0.05), (f"{ts - 0.05:g} <= t < {ts + 0.1:g}",
               (t_eval >= ts - 0.05) & (t_eval < ts + 0.1)), (f"t >= {ts + 0.1:g}", t_eval >= ts + 0.1)]
    e_windows = [(name, float(e_t[m].max())) for name, m in windows if m.any()]
    tols = (1e-6, 1e-8) if mode.quick else (1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10, 1e-11)
    tried = []
    chosen = None
    for rt in tols:
        t0 = time.perf_counter()
        r = stiff_trajectory(vec, t_eval, rtol=rt, atol=rt * 1e-2)
        dt = time.perf_counter() - t0
        e = float(np.max(np.abs(r.x - truth.x)))
        tried.append((rt, e, dt))
        if e <= e_c:
            chosen = (rt, e, dt)
            break
    matched = chosen is not None
    if chosen is None:
        chosen = (truth_rtol, 0.0, t_truth)
    return {"e_c": e_c, "tried": tried, "matched": matched, "truth_rtol": truth_rtol, "e_windows": e_windows,
            "rtol": chosen[0], "e_radau": chosen[1], "t_radau": chosen[2],
            "t_truth": t_truth, "ratio": chosen[2] / csim_wall, "n_times": int(t_eval.size)}


def parse_rig(stderr: str) -> dict[str, float]:
    """Timing statistics from ``heli_rig``'s ``timing:`` line.

    Parameters
    ----------
    stderr : str
        Its standard error.

    Returns
    -------
    dict of str to float
        p50, p99, max wake-up latency (us), overruns, controller max/mean (us),
        periods.
    """
    m = re.search(r"(\d+) periods, wake-up latency p50 ([\d.]+) us p99 ([\d.]+) us max ([\d.]+) us, "
                  r"overruns (\d+).*?controller \(heli_law_step\) max ([\d.]+) us mean ([\d.]+) us", stderr)
    if m is None:
        raise RuntimeError(f"heli_rig: no timing line in its output:\n{stderr[-2000:]}")
    keys = ("periods", "p50", "p99", "max", "overruns", "ctrl_max", "ctrl_mean")
    return dict(zip(keys, map(float, m.groups()), strict=True))


def copy_repo(dst: Path) -> Path:
    """Copy what generation and the harness need into ``dst`` (a temp copy).

    Parameters
    ----------
    dst : Path
        Target directory.

    Returns
    -------
    Path
        ``dst``.
    """
    for d in ("heli_ptc", "models", "codegen", "scenarios", "generated", "harness", "tools"):
        shutil.copytree(ROOT / d, dst / d, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    return dst


def codegen_times(repo: Path, reps: int) -> dict[str, float]:
    """Wall times of ``python -m heli_ptc.codegen generate`` and ``check`` in a repository copy.

    Parameters
    ----------
    repo : Path
        The copy (its ``generated/`` is rewritten).
    reps : int
        Repetitions (median).

    Returns
    -------
    dict of str to float
        ``generate``, ``check`` (s, whole process) and ``generate_inner`` (the
        generator's own report, without interpreter start-up and imports).
    """
    py = sys.executable
    gen, chk, inner = [], [], []
    for _ in range(reps):
        t0 = time.perf_counter()
        r = _run([py, "-m", "heli_ptc.codegen", "generate"], cwd=repo)
        gen.append(time.perf_counter() - t0)
        m = re.search(r"in ([\d.]+) s", r.stdout)
        if m:
            inner.append(float(m.group(1)))
        chk.append(_timed(lambda: _run([py, "-m", "heli_ptc.codegen", "check"], cwd=repo)))
    return {"generate": statistics.median(gen), "check": statistics.median(chk),
            "generate_inner": statistics.median(inner) if inner else float("nan")}


def harness_rebuild(repo: Path, config: str) -> float:
    """Configure and build the harness from scratch (fresh build dir) in a repository copy.

    Parameters
    ----------
    repo : Path
        The copy.
    config : str
        ``equiv`` or ``rig``.

    Returns
    -------
    float
        Seconds (configure + build, ``-j`` number of CPUs).
    """
    bdir = repo / f"build-{config}"
    shutil.rmtree(bdir, ignore_errors=True)
    t0 = time.perf_counter()
    _run(["cmake", "-S", repo / "harness", "-B", bdir, f"-DHELI_BUILD={config}"])
    _run(["cmake", "--build", bdir, "-j", str(os.cpu_count() or 2)])
    return time.perf_counter() - t0


# ---------------------------------------------------------------------------
# levers (full mode): the same measurement on modified temp copies
# ---------------------------------------------------------------------------

def _lever_copy(base: Path, name: str, edit: Callable[[Path], None]) -> Path:
    d = base / name
    copy_repo(d)
    edit(d)
    _run([sys.executable, "-m", "heli_ptc.codegen", "generate"], cwd=d)
    return d / "generated"


def _edit_options_nocse(d: Path) -> None:
    p = d / "codegen" / "options.json"
    o = json.loads(p.read_text())
    o["casadi_options"]["cse"] = False
    p.write_text(json.dumps(o))


def _edit_guard_branches(d: Path) -> None:
    """Feed the unselected branches trivial arguments (pow(1, 1), tanh(0))."""
    tm = d / "models" / "timing.py"
    s = tm.read_text()
    s = s.replace("f2 = b.pow(tp / (tp - tau), m)",
                  "on = b.eq(kind, 2)\n    f2 = b.pow(b.if_else(on, tp / (tp - tau), 1), b.if_else(on, m, 1))")
    tm.write_text(s)
    ct = d / "models" / "controller.py"
    s = ct.read_text()
    s = s.replace("v_tanh = [bound(b, v_raw[0], qp), bound(b, v_raw[1], qy)]",
                  "on = b.eq(path, 1)\n    v_tanh = [bound(b, b.if_else(on, v_raw[0], 0), qp), "
                  "bound(b, b.if_else(on, v_raw[1], 0), qy)]")
    ct.write_text(s)


def _edit_specialise(d: Path) -> None:
    """Bake psi_kind = tp_over and input_path = torque in at generation time."""
    ct = d / "models" / "controller.py"
    s = ct.read_text()
    s = s.replace('tp, ts, kind, m, path = (p(n) for n in ("tp", "ts", "psi_kind", "psi_m", "input_path"))',
                  'tp, ts, kind, m, path = (p(n) for n in ("tp", "ts", "psi_kind", "psi_m", "input_path"))\n'
                  "    kind, path = 0, 0")
    ct.write_text(s)


def _sincos_post(gen: Path) -> None:
    """Replace the separate sin/cos of theta in heli_ctrl.c by one sincos (manual post-processing)."""
    p = gen / "heli_ctrl.c"
    s = p.read_text()
    m = re.search(r"(a\d+)=cos\((a\d+)\);", s)
    m2 = re.search(r"(a\d+)=sin\(" + (m.group(2) if m else "x") + r"\);", s) if m else None
    if m and m2:
        s = s.replace(m.group(0), f"sincos({m.group(2)}, &{m2.group(1)}, &{m.group(1)});", 1)
        s = s.replace(m2.group(0), "", 1)
        s = "#define _GNU_SOURCE\n" + s
        p.write_text(s)


def levers(tmp: Path, points: Path, mode: Mode, calls: dict[str, list[dict[str, list[tuple[float, float]]]]],
           rounds: int = 3) -> list[dict[str, object]]:
    """Measure the levers on temp copies against the unmodified generated C (rig flags, ABAB).

    Parameters
    ----------
    tmp : Path
        Scratch directory.
    points : Path
        Points file.
    mode : Mode
        Sizes.
    calls : dict
        Recorded calls (only the counts of the variant's own objects matter).
    rounds : int
        Alternating rounds of baseline and variant processes.

    Returns
    -------
    list of dict
        Per lever: name, ctrl and rk4 ns (baseline, variant), the change.
    """
    flags = CONFIGS["rig"][0]
    base = build_driver("lever-base", flags, tmp / "lv-base", GENERATED, calls, points)
    variants: list[tuple[str, Path]] = []
    variants.append(("CasADi cse off (options.json cse: false)", _lever_copy(tmp, "nocse", _edit_options_nocse)))
    variants.append(("guard unselected branches: pow(1,1), tanh(0)",
                     _lever_copy(tmp, "guard", _edit_guard_branches)))
    variants.append(("specialise psi_kind=tp_over, input_path=torque at generation",
                     _lever_copy(tmp, "spec", _edit_specialise)))
    sc = tmp / "sincos"
    shutil.copytree(GENERATED, sc)
    _sincos_post(sc)
    variants.append(("sincos for theta in heli_ctrl.c (post-processed C)", sc))
    out = []
    for name, gen in variants:
        vcalls = record_calls(build_recorder(tmp / f"rec-{gen.parent.name}-{gen.name}", gen), points)
        vb = build_driver("lever", flags, tmp / f"lv-{gen.parent.name}-{gen.name}", gen, vcalls, points)
        a: list[Micro] = []
        v: list[Micro] = []
        for _ in range(rounds):
            a.append(run_micro(base, points, mode, reps=max(3, mode.reps // 4)))
            v.append(run_micro(vb, points, mode, reps=max(3, mode.reps // 4)))
        med = {k: (statistics.median(m.ns[k] for m in a), statistics.median(m.ns[k] for m in v))
               for k in ("gen_ctrl", "gen_refctrl", "gen_rk4")}
        out.append({"name": name, "ns": med, "counts": vb.counts, "check": v[-1].check})
    return out


# ---------------------------------------------------------------------------
# the report
# ---------------------------------------------------------------------------

def machine() -> dict[str, str]:
    """CPU model, cores, compiler version."""
    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    cc = _run([_cc(), "--version"], check=False).stdout.splitlines()
    return {"cpu": cpu, "cores": str(os.cpu_count()), "cc": cc[0] if cc else _cc(),
            "os": f"{platform.system()} {platform.release()}", "python": platform.python_version()}


def _or_nan(fn: Callable[[], float], log: Callable[[str], None]) -> float:
    try:
        return fn()
    except RuntimeError as e:
        log(f"FAILED: {str(e).splitlines()[0]}")
        return float("nan")


def _verdict(value: float, goal: float, le: bool) -> str:
    if value != value:
        return "FAILED (see the runner's log)"
    ok = value <= goal if le else value >= goal
    if ok:
        return "met"
    return f"missed by {value / goal:.2f}x" if le else f"missed by {goal / value:.2f}x"


def _run_snapshot(args: argparse.Namespace) -> int:
    """Re-run the benchmarks inside a ``git archive`` snapshot of ``args.rev``."""
    rev = _run(["git", "rev-parse", "--short=12", args.rev], cwd=ROOT).stdout.strip()
    with tempfile.TemporaryDirectory(prefix="heli-bench-rev-") as td:
        snap = Path(td)
        arch = subprocess.run(["git", "archive", rev, "heli_ptc", "models", "codegen", "scenarios", "generated",
                               "harness", "tools"], cwd=ROOT, capture_output=True, check=True).stdout
        subprocess.run(["tar", "-x", "-C", str(snap)], input=arch, check=True)
        shutil.copytree(BENCH, snap / "bench", dirs_exist_ok=True)
        shutil.copy2(Path(__file__), snap / "tools" / "bench.py")
        cmd = [sys.executable, "-m", "heli_ptc.tools.bench", "--out", str(Path(args.out).resolve()),
               "--label", f"git revision {rev} (snapshot; runner from the working tree)"]
        cmd += ["--quick"] if args.quick else []
        cmd += ["--no-levers"] if args.no_levers else []
        env = dict(os.environ, PYTHONPATH=str(snap))
        return subprocess.run(cmd, cwd=snap, env=env).returncode


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmarks and write the report.

    Parameters
    ----------
    argv : sequence of str, optional
        Command line (default ``sys.argv[1:]``).

    Returns
    -------
    int
        Exit status (0: ran; goals missed are reported, not failures).
    """
    ap = argparse.ArgumentParser(prog="python -m heli_ptc.tools.bench", description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="few repetitions, short horizons (CI smoke test)")
    ap.add_argument("--out", default=str(ROOT / "BENCHMARKS.md"), help="report file (default BENCHMARKS.md)")
    ap.add_argument("--no-levers", action="store_true", help="skip the lever experiments (full mode)")
    ap.add_argument("--rev", help="benchmark this git revision (a snapshot via git archive; bench/ and "
                    "tools/bench.py from the working tree) instead of the working tree")
    ap.add_argument("--label", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    try:
        require_checkout("bench", "the benchmark kernels (bench/) are not installed and BENCHMARKS.md "
                         "belongs to the repository; run the benchmarks in a checkout (make bench)")
    except NotACheckoutError as e:
        print(f"bench: error: {e}", file=sys.stderr)
        return 2
    if args.rev:
        return _run_snapshot(args)
    mode = QUICK if args.quick else FULL
    t_start = time.perf_counter()
    from heli_ptc.tools import harness

    def log(msg: str) -> None:
        print(f"bench: {msg} ({time.perf_counter() - t_start:.0f} s)", file=sys.stderr, flush=True)

    with tempfile.TemporaryDirectory(prefix="heli-bench-") as td:
        tmp = Path(td)
        log("building the harness (equiv, rig)")
        equiv_dir = harness.build("equiv")
        rig_dir = harness.build("rig")
        sim = equiv_dir / "heli_sim"
        sim_rig = rig_dir / "heli_sim"
        traj = tmp / "traj.csv"
        _run([sim, SCENARIO, "-o", traj, "--decimate", "100"])
        BUILD.mkdir(parents=True, exist_ok=True)
        points = BUILD / "points.txt"
        write_points(points, mode.points, traj)
        log("recording the generated code's libm calls")
        calls = record_calls(build_recorder(BUILD / "rec", GENERATED), points)
        builds = {n: build_driver(n, f, BUILD / n, GENERATED, calls, points) for n, (f, _) in CONFIGS.items()}
        micro: dict[str, Micro] = {}
        for n, b in builds.items():
            log(f"micro-benchmarks, {n} build")
            micro[n] = run_micro(b, points, mode)

        log("simulator vs CasADi mapaccum")
        from heli_ptc.models.scenario import load_vectors
        vec = load_vectors(SCENARIO)
        n_steps = int(round(mode.t_end / vec.dt))
        cas = casadi_mapaccum(n_steps)
        sim_w, sim_rw, cas_w, step_w = [], [], [], []
        x_cas = None
        for _ in range(mode.sim_reps):
            sim_w.append(heli_sim_run(sim, mode.t_end, tmp / "s.csv"))
            t0 = time.perf_counter()
            x_cas = cas()
            cas_w.append(time.perf_counter() - t0)
            sim_rw.append(heli_sim_run(sim_rig, mode.t_end, tmp / "sr.csv"))
            r = _run([builds["equiv"].exe, points, "--sim-steps", n_steps]).stdout.split()
            step_w.append(float(r[2]))
        x_sim = sim_state_at(tmp / "s.csv", mode.t_end)
        sim_t, cas_t = statistics.median(sim_w), statistics.median(cas_w)
        sim_rt, step_t = statistics.median(sim_rw), statistics.median(step_w)
        ratios_cas = [c / s for c, s in zip(cas_w, sim_w, strict=True)]
        cas_diff = float(np.max(np.abs(np.asarray(x_cas) - x_sim)))

        log("SciPy Radau at matched accuracy")
        radau = radau_comparison(sim, mode, sim_t, tmp)

        log("variable-step simulator (issue 13)")
        from heli_ptc.tools import bench_sim
        integ = bench_sim.run(sim, tmp, mode.quick, log)

        log("codegen and harness rebuild in a temp copy")
        repo = copy_repo(tmp / "repo")
        cg = codegen_times(repo, 1 if mode.quick else 3)
        # two from-scratch builds are the slowest part of a --quick run and not a smoke test of anything the
        # other rows do not build: quick mode leaves them out (the rows say so)
        rb_equiv = rb_rig = float("nan")
        if not mode.quick:
            rb_equiv = _or_nan(lambda: harness_rebuild(repo, "equiv"), log)
            rb_rig = _or_nan(lambda: harness_rebuild(repo, "rig"), log)

        log("rig loop")
        rig_time = 1.0 if mode.quick else 10.0
        rig_cmd = [rig_dir / "heli_rig", SCENARIO, "--run-time", f"{rig_time:g}", "--backend", "sim"]
        r = _run(rig_cmd, check=False)
        rig_note = ""
        if "refusing:" in r.stderr and "--allow-unsafe-gain" in r.stderr:
            # heli_rig refuses the paper scenario's gain at 1 kHz (a safety check); the loop's
            # timing against the simulated plant is still what is measured here.
            r = _run([*rig_cmd, "--allow-unsafe-gain"], check=False)
            rig_note = ", --allow-unsafe-gain (heli_rig refuses the paper's t_s at 1 kHz otherwise)"
        try:
            rig = parse_rig(r.stderr)
        except RuntimeError as e:
            log(f"FAILED: {str(e)[:300]}")
            rig = dict.fromkeys(("periods", "p50", "p99", "max", "overruns", "ctrl_max", "ctrl_mean"), float("nan"))
        rig_rc = r.returncode

        lev: list[dict[str, object]] = []
        if not mode.quick and not args.no_levers:
            log("levers")
            lev = levers(tmp, points, mode, calls)

    mach = machine()
    mach["what"] = args.label or "the working tree"
    report = render(mode, mach, builds, micro, {
        "sim": sim_t, "sim_rig": sim_rt, "cas": cas_t, "step": step_t, "ratio_cas": statistics.median(ratios_cas),
        "n_steps": n_steps, "cas_diff": cas_diff}, radau, cg, (rb_equiv, rb_rig), rig, rig_rc,
        f"{rig_time:g} s{rig_note}", lev, time.perf_counter() - t_start, integ)
    if not mode.quick:
        report += "\n".join(extra_sections(log))
    Path(args.out).write_text(report)
    print(report)
    log(f"wrote {args.out}")
    return 0


def extra_sections(log: Callable[[str], None]) -> list[str]:
    """The sections of the benchmark modules beside this one (full mode only).

    Each module measures in its own process-local way and returns Markdown
    lines: :mod:`heli_ptc.tools.bench_f32` (float32 law on the host),
    :mod:`heli_ptc.tools.bench_embedded` (Cortex-M4F under QEMU),
    :mod:`heli_ptc.tools.bench_sweep` (10,000-run sweeps: local pool, Dask 1 and 2 workers),
    :mod:`heli_ptc.tools.bench_estimator` (the estimator step in heli_rig's period, per estimator).

    Parameters
    ----------
    log : callable
        Progress printer.

    Returns
    -------
    list of str
        Markdown lines; a module that fails contributes one line saying so.
    """
    from heli_ptc.tools import bench_embedded, bench_estimator, bench_f32, bench_sweep

    jobs: list[tuple[str, Callable[[], list[str]]]] = [
        ("float32 law (host)", lambda: bench_f32.render(bench_f32.measure(False))),
        ("Cortex-M4F (QEMU)", bench_embedded.benchmark_lines),
        ("Monte Carlo sweeps (10,000 runs)", lambda: bench_sweep.lines(10000)),
        ("estimator step in the rig loop", bench_estimator.lines),
    ]
    lines: list[str] = ["", "## Further benchmarks", ""]
    for name, job in jobs:
        log(name)
        try:
            lines += job()
        except Exception as e:  # noqa: BLE001 -- one failed section must not lose the others
            log(f"FAILED: {name}: {e}")
            lines += [f"{name}: not measured ({type(e).__name__}: {str(e)[:200]})", ""]
    return lines


def render(mode: Mode, mach: dict[str, str], builds: dict[str, Build], micro: dict[str, Micro],
           sim: dict[str, float], radau: dict[str, object], cg: dict[str, float], rebuild: tuple[float, float],
           rig: dict[str, float], rig_rc: int, rig_time: str, lev: list[dict[str, object]],
           total: float, integ: dict[str, object] | None = None) -> str:
    """The Markdown report.

    Parameters
    ----------
    mode : Mode
        Sizes.
    mach : dict
        :func:`machine`.
    builds, micro : dict
        Drivers and their results per configuration.
    sim : dict
        Simulator timings.
    radau : dict
        :func:`radau_comparison`.
    cg : dict
        :func:`codegen_times`.
    rebuild : tuple of float
        Harness rebuild times (equiv, rig).
    rig : dict
        :func:`parse_rig`.
    rig_rc : int
        heli_rig's exit status.
    rig_time : str
        Its run time and options.
    lev : list of dict
        :func:`levers`.
    total : float
        Wall time of the whole run (s).

    Returns
    -------
    str
        The report.
    """
    L: list[str] = []
    cmd = ".venv/bin/python -m heli_ptc.tools.bench" + (" --quick" if mode.quick else "")
    cmd += " --rev HEAD" if mach.get("what", "").startswith("git") else ""
    L += ["# Benchmarks", "",
          "Written by `python -m heli_ptc.tools.bench` — do not edit by hand. Every timing claim is a ratio "
          "against a baseline measured in the same run, baseline and subject interleaved (ABAB) in "
          "one process; the value is the median over repetitions of the per-repetition ratio.", "",
          f"Rerun: `{cmd}`" + ("  — QUICK MODE: smoke-test sizes, numbers not meaningful." if mode.quick else ""),
          "",
          f"Machine: {mach['cpu']}, {mach['cores']} cores, {mach['os']}; compiler: {mach['cc']}; "
          f"Python {mach['python']}. Run took {total:.0f} s. Measured: {mach['what']}.", "",
          f"Micro-benchmarks: {mode.points} input points from the paper trajectory, {mode.calls} calls "
          f"({mode.rk4_calls} RK4 steps) per timed block, {mode.reps} repetitions, clock_gettime(CLOCK_MONOTONIC).",
          "", "## Summary", "",
          "| what | baseline (same run) | measured | goal | verdict |", "|---|---|---|---|---|"]
    for n in ("rig", "native", "equiv"):
        m = micro[n]
        flags = " ".join(builds[n].flags)
        r = m.ratio["gen_ctrl/floor_ctrl"]
        L.append(f"| heli_ctrl_step, `{flags}`: {m.ns['gen_ctrl']:.1f} ns/call | floor {m.ns['floor_ctrl']:.1f} ns "
                 f"| {r:.2f}x | <= 1.2x | {_verdict(r, 1.2, True)} |")
        r = m.ratio["gen_refctrl/floor_refctrl"]
        L.append(f"| heli_reference + heli_ctrl_step, `{flags}`: {m.ns['gen_refctrl']:.1f} ns | floor "
                 f"{m.ns['floor_refctrl']:.1f} ns | {r:.2f}x | <= 1.2x | {_verdict(r, 1.2, True)} |")
    for n in ("rig", "native", "equiv"):
        m = micro[n]
        flags = " ".join(builds[n].flags)
        if "gen_ctrl/hand_ctrl" not in m.ratio:
            L.append(f"| heli_ctrl_step, `{flags}` | hand-written C: no longer matches the model "
                     f"({m.check}) | - | <= 1.0x | not measured |")
            continue
        r = m.ratio["gen_ctrl/hand_ctrl"]
        L.append(f"| heli_ctrl_step, `{flags}` | hand-written C {m.ns['hand_ctrl']:.1f} ns | {r:.2f}x | <= 1.0x "
                 f"| {_verdict(r, 1.0, True)} |")
        r = m.ratio["gen_refctrl/hand_refctrl"]
        L.append(f"| heli_reference + heli_ctrl_step, `{flags}` | hand-written C {m.ns['hand_refctrl']:.1f} ns "
                 f"| {r:.2f}x | <= 1.0x | {_verdict(r, 1.0, True)} |")
    for n in ("rig", "native", "equiv"):
        m = micro[n]
        flags = " ".join(builds[n].flags)
        r = m.ratio["gen_rk4/floor_rk4"]
        L.append(f"| heli_cl_rk4 step, `{flags}`: {m.ns['gen_rk4']:.0f} ns/step | floor {m.ns['floor_rk4']:.0f} ns "
                 f"| {r:.2f}x | <= 1.3x | {_verdict(r, 1.3, True)} |")
    horizon = f"{sim['n_steps']} steps ({mode.t_end:g} s at dt=1e-4)"
    r = sim["ratio_cas"]
    L.append(f"| heli_sim (equiv), {horizon}, --decimate 1000: {sim['sim']:.3f} s wall | CasADi mapaccum, "
             f"one call: {sim['cas']:.2f} s | {r:.1f}x faster | >= 5x | {_verdict(r, 5.0, False)} |")
    rtf = mode.t_end / sim["sim"]
    L.append(f"| heli_sim real-time factor (equiv build) | simulated time / wall | {rtf:.0f}x | >= 200x "
             f"| {_verdict(rtf, 200.0, False)} |")
    L.append(f"| pure stepping (heli_cl_rk4 loop in bench_time, equiv) | — | {sim['step']:.3f} s "
             f"({sim['step'] / sim['n_steps'] * 1e9:.0f} ns/step, real-time {mode.t_end / sim['step']:.0f}x) "
             "| — | — |")
    L.append(f"| heli_sim (rig build) | — | {sim['sim_rig']:.3f} s wall (real-time {mode.t_end / sim['sim_rig']:.0f}x) "
             "| — | — |")
    r = float(radau["ratio"])  # type: ignore[arg-type]
    L.append(f"| heli_sim (equiv) | SciPy Radau rtol {radau['rtol']:g}: {float(radau['t_radau']):.2f} s "  # type: ignore[arg-type]
             + (f"(error {float(radau['e_radau']):.1e} <= C's {float(radau['e_c']):.1e})"  # type: ignore[arg-type]
                if radau["matched"] else f"(the accuracy reference itself; no looser rtol reached C's error "
                f"{float(radau['e_c']):.1e})") +  # type: ignore[arg-type]
             f" | {r:.0f}x faster | >= 100x | {_verdict(r, 100.0, False)} |")
    L.append(f"| `python -m heli_ptc.codegen generate` (temp copy, whole process) | — | {cg['generate']:.2f} s "
             f"(generator's own: {cg['generate_inner']:.2f} s) | <= 3 s | {_verdict(cg['generate'], 3.0, True)} |")
    L.append(f"| `python -m heli_ptc.codegen check` | — | {cg['check']:.2f} s | <= 3 s "
             f"| {_verdict(cg['check'], 3.0, True)} |")
    if mode.quick:
        L.append("| harness rebuild after regeneration, fresh dir (configure + build, equiv and rig) | — "
                 "| not measured (--quick) | <= 10 s | not measured |")
    else:
        L.append(f"| harness rebuild after regeneration, fresh dir (configure + build, equiv) | — "
                 f"| {rebuild[0]:.2f} s | <= 10 s | {_verdict(rebuild[0], 10.0, True)} |")
        L.append(f"| same, rig build (adds heli_rig, plant server, test double) | — | {rebuild[1]:.2f} s "
                 f"| <= 10 s | {_verdict(rebuild[1], 10.0, True)} |")
    L.append(f"| heli_rig, 1 kHz, {rig_time}, sim backend (exit {rig_rc}) | — | wake-up latency p50 "
             f"{rig['p50']:.1f} us, p99 {rig['p99']:.1f} us, max {rig['max']:.1f} us; overruns "
             f"{rig['overruns']:.0f} of {rig['periods']:.0f}; controller max {rig['ctrl_max']:.2f} us "
             f"(mean {rig['ctrl_mean']:.2f} us) | report | — |")
    b = builds["rig"]
    L.append(f"| code size of the generated controller (heli_ctrl.o, -O2) | — | .text {b.text_bytes} bytes "
             "| report | — |")
    L.append(f"| stack use (-fstack-usage, -O2) | — | {b.stack or 'n/a'} | report | — |")
    if integ is not None:
        from heli_ptc.tools import bench_sim
        L += bench_sim.summary_rows(integ, _verdict)
    L += ["", "## Floors: what they call", "",
          "libm call counts are those the compiled generated objects make in one evaluation, counted "
          "per build by linking them with `-Wl,--wrap=sin,...` (`bench/count.c`; so GCC's own sin/cos -> "
          "sincos fusion is accounted for); divisions are the `(x/y)` of the generated function body "
          "(straight-line code, every one executed). The floor does exactly those calls, on the "
          "arguments the generated code passed at the same points (recorded by "
          "`bench/record.c`). Results are stored through an output pointer of a function in its own "
          "translation unit (no LTO), as the generated code stores into `res[]`; calls are independent "
          "(no artificial dependency chain), so a floor is libm throughput: a lower bound. fmin/fmax "
          "calls (amplifier clip, psi freeze) are not in the floor.", "",
          "| build | kernel | sincos | sin | cos | tanh | pow | div |", "|---|---|---|---|---|---|---|---|"]
    for n, bb in builds.items():
        for k in ("ref", "ctrl", "rk4"):
            c = bb.counts[k]
            L.append(f"| {n} | {k} | " + " | ".join(str(c[x]) for x in (*CALLS, "div")) + " |")
    L += ["", "## All medians (ns per call)", "", "| subject | " + " | ".join(builds) + " |",
          "|---|" + "---|" * len(builds)]
    for s in next(iter(micro.values())).ns:
        L.append(f"| {s} | " + " | ".join(f"{micro[n].ns[s]:.1f}" for n in builds) + " |")
    L += ["", "| ratio (median of per-repetition ratios) | " + " | ".join(builds) + " |",
          "|---|" + "---|" * len(builds)]
    for k in RATIOS:
        L.append(f"| {k} | " + " | ".join(f"{micro[n].ratio[k]:.3f}" if k in micro[n].ratio else "-"
                                           for n in builds) + " |")
    L += ["", "Hand-written law vs generated (max |hand - gen| / max over points |gen|, per output): "
          + "; ".join(f"{n}: {micro[n].check}" for n in builds), ""]
    L += ["## Simulator", "",
          f"- heli_sim runs the paper scenario {horizon} with `heli_cl_rk4`, `--decimate 1000`; wall time of "
          f"the process (start-up, scenario parse, CSV) median of {mode.sim_reps}: {sim['sim']:.3f} s.",
          f"- CasADi baseline: `heli_cl_rk4` iterated by `mapaccum` over all {sim['n_steps']} steps inside one "
          f"call of CasADi's SX virtual machine (Function construction not timed): {sim['cas']:.2f} s; its "
          f"final state differs from heli_sim's by {sim['cas_diff']:.1e} (max abs).",
          f"- SciPy Radau (tools/reference.stiff_trajectory: CasADi right-hand side and Jacobian called from "
          f"Python, restarts at t_s and clip crossings) at {radau['n_times']} report times every 0.1 s. "
          f"Accuracy matched: max-norm error of X against a Radau run at rtol {radau['truth_rtol']:g}/atol "
          f"{float(radau['truth_rtol']) * 1e-2:g} "  # type: ignore[arg-type]
          f"({float(radau['t_truth']):.1f} s): heli_sim {float(radau['e_c']):.2e}; Radau tried (rtol, error, s): "  # type: ignore[arg-type]
          + ", ".join(f"({a:g}, {e:.1e}, {t:.2f})" for a, e, t in radau["tried"])  # type: ignore[attr-defined]
          + f"; timed at rtol {radau['rtol']:g}.",
          "- heli_sim's error by time window (where its accuracy is lost; t_s = freeze time, psi_dot jumps "
          "there): " + ", ".join(f"{n}: {e:.1e}" for n, e in radau["e_windows"]) + ".", ""]  # type: ignore[attr-defined]
    if integ is not None:
        from heli_ptc.tools import bench_sim
        L += bench_sim.render(integ)
    if lev:
        L += ["## Levers (temp copies; rig -O2; alternating processes, medians)", "",
              "| lever | heli_ctrl_step ns (base -> variant) | ref+ctrl ns | heli_cl_rk4 ns | ctrl calls "
              "sincos/sin/cos/tanh/pow/div | rk4 calls |", "|---|---|---|---|---|---|"]
        for lv in lev:
            ns = lv["ns"]  # type: ignore[index]
            cnt = lv["counts"]  # type: ignore[index]

            def fmt(k: str, ns: dict = ns) -> str:  # type: ignore[type-arg]
                a, v = ns[k]
                return f"{a:.1f} -> {v:.1f} ({(v / a - 1) * 100:+.0f}%)"

            def cs(k: str, cnt: dict = cnt) -> str:  # type: ignore[type-arg]
                return "/".join(str(cnt[k][x]) for x in (*CALLS, "div"))

            L.append(f"| {lv['name']} | {fmt('gen_ctrl')} | {fmt('gen_refctrl')} | {fmt('gen_rk4')} | "
                     f"{cs('ctrl')} | {cs('rk4')} |")
        L.append("")
    return "\n".join(L) + "\n"


if __name__ == "__main__":
    raise SystemExit(main())
