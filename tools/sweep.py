"""Monte Carlo robustness sweeps: ``heli sweep SPEC`` (issue 15, items 3 and 4).

N runs of one scenario over distributions of scenario keys (the simulated plant's parameters
``true_plant.<name>`` while the controller keeps its model ``plant.*``, initial states, reference
amplitudes, ``rig.sample_rate_hz``, ``rig.estimator``, ...), sampled by a scrambled Sobol sequence
or a Latin hypercube (:mod:`scipy.stats.qmc`, seeded), each run's encoder-noise seed derived from
the spec's seed and the run index. One Parquet table (pyarrow) holds every run: its index, seed,
inputs and outcome metrics; a markdown summary with histograms (PNG) lists the worst runs, each
with the one command that reproduces its row (``heli sweep SPEC --only I``).

Where the runs execute:

* ``mode: "continuous"``: in this process's C simulator (:func:`heli_ptc.tools.sim_api.simulate`,
  the continuous closed loop; the metrics from the generated law evaluated on the output rows);
* ``mode: "rig"``: the rig-realistic loop (encoders, sample rate, velocity filter or estimator,
  the rig's checks and safe stops) exists only in the ``heli_sim`` program: one ``heli_sim --mode
  rig`` process per run (no in-process path yet).

Scale-out (no home-made distribution layer): a local process pool
(:class:`concurrent.futures.ProcessPoolExecutor`, a tqdm progress bar) by default, or a Dask
distributed cluster with ``--scheduler ADDRESS``. Both run the same function on the same chunks of
run indices and the table is sorted by run, so a sweep gives the same table row by row wherever it
runs (the workers need this checkout at the same path: they load the libraries built here).

The spec (JSON, every key checked; messages name the key)::

    {"format": "heli-sweep/1",
     "scenario": "../scenarios/paper.json",      # relative to the spec file
     "runs": 64, "seed": 1, "sampler": "sobol",  # or "lhs"
     "mode": "continuous",                       # or "rig"
     "integrator": "rodas5p", "rtol": 5e-8, "atol": 5e-10,   # continuous mode
     "max_steps": 200000,                        # rodas5p: attempted steps before a run counts as failed
     "output_dt": 0.01,                          # s: the grid the metrics are taken on
     "noise_counts": 0.5, "allow_unsafe_gain": false,        # rig mode
     "set": {"sim.t_end": 12.0},                 # the same for every run (dotted scenario keys)
     "vary": {"true_plant.J_p": {"scale": [0.8, 1.2]},       # x the controller's model value
              "initial.theta_deg": {"uniform": [-30.0, -10.0]},
              "rig.estimator": {"choice": ["filter", "kalman"]}}}

Metrics (:data:`METRICS`): x1 = theta - z_d1 and x3 = psi - z_d3 (deg) at the output row nearest
t_p and their largest magnitude from t_p on; the largest commanded volts ``|V_cmd|`` per axis; the
fraction of rows with a command beyond its amplifier limit (clip); a chatter indicator (reversals
per second of the applied volts' increments larger than :data:`CHATTER_DV` on both sides); the
safe-stop cause (rig mode; ``none``, or ``sim_failed`` / ``refused`` with the message in ``error``).
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import json
import math
import os
import re
import subprocess
import sys
import tempfile
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

SPEC_FORMAT = "heli-sweep/1"
SAMPLERS = ("sobol", "lhs")
MODES = ("continuous", "rig")
KINDS = ("uniform", "scale", "choice")
#: An increment of the applied volts larger than this (V) counts for the chatter indicator.
CHATTER_DV = 0.1

#: Outcome columns of the table, in order, with their meaning.
METRICS: dict[str, str] = {
    "x1_tp_deg": "|x1| at the output row nearest t_p (deg)",
    "x3_tp_deg": "|x3| at the output row nearest t_p (deg)",
    "x1_max_after_deg": "max |x1| over t >= t_p (deg; NaN if the run ends before t_p)",
    "x3_max_after_deg": "max |x3| over t >= t_p (deg)",
    "peak_vp": "max |V_cmd_p|, the commanded pitch volts before the amplifier clip (V)",
    "peak_vy": "max |V_cmd_y| (V)",
    "clip_frac": "fraction of output rows with |V_cmd| beyond its amplifier limit on either axis",
    "chatter_hz": f"reversals per second of the applied volts' increments (both > {CHATTER_DV} V), max over axes",
    "stop_cause": "none, a safe-stop cause of the rig loop, sim_failed or refused",
    "error": "the simulator's message when it failed or refused ('' otherwise)",
}


class SpecError(ValueError):
    """A sweep spec is invalid; the message names the key."""


@dataclass(frozen=True)
class Dist:
    """The distribution of one varied scenario key.

    Parameters
    ----------
    key : str
        Dotted scenario key.
    kind : str
        ``uniform`` (lo + u (hi - lo)), ``scale`` (the base value times lo + u (hi - lo); for
        ``true_plant.<name>`` the base is the controller's model value) or ``choice``.
    lo, hi : float
        Range (uniform, scale).
    choices : tuple
        Values of a ``choice`` (u in [k/n, (k+1)/n) picks the k-th).
    """

    key: str
    kind: str
    lo: float = 0.0
    hi: float = 0.0
    choices: tuple[Any, ...] = ()


@dataclass(frozen=True)
class Spec:
    """A validated sweep spec (see the module docstring for the keys)."""

    path: str
    scenario: str
    runs: int
    seed: int = 0
    sampler: str = "sobol"
    mode: str = "continuous"
    integrator: str = "rodas5p"
    rtol: float = 5e-8
    atol: float = 5e-10
    max_steps: int = 200000
    output_dt: float = 0.01
    noise_counts: float = 0.0
    allow_unsafe_gain: bool = False
    fixed: dict[str, Any] = field(default_factory=dict)
    vary: tuple[Dist, ...] = ()


_SPEC_KEYS = ("format", "scenario", "runs", "seed", "sampler", "mode", "integrator", "rtol", "atol", "max_steps",
              "output_dt", "noise_counts", "allow_unsafe_gain", "set", "vary")


def _num(d: dict[str, Any], key: str, default: float | None, lo: float, hi: float, *, lo_open: bool = False,
         integer: bool = False) -> Any:
    if key not in d:
        if default is None:
            raise SpecError(f"{key}: required key is missing")
        return default
    v = d[key]
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise SpecError(f"{key}: expected a{'n integer' if integer else ' finite number'}, got {json.dumps(v)}")
    if integer and v != int(v):
        raise SpecError(f"{key}: expected an integer, got {json.dumps(v)}")
    if (v <= lo if lo_open else v < lo) or v > hi:
        raise SpecError(f"{key}: {v!r} is out of range {'(' if lo_open else '['}{lo:g}, {hi:g}]")
    return int(v) if integer else float(v)


def _enum(d: dict[str, Any], key: str, choices: Sequence[str], default: str) -> str:
    v = d.get(key, default)
    if v not in choices:
        raise SpecError(f"{key}: expected one of {', '.join(choices)}; got {json.dumps(v)}")
    return str(v)


def _dist(key: str, v: Any) -> Dist:
    from heli_ptc.models import scenario as S

    where = f"vary.{key}"
    k = S.SCHEMA_BY_PATH.get(key)
    if k is None:
        raise SpecError(f"{where}: not a scenario key")
    if not isinstance(v, dict) or len(v) != 1 or next(iter(v)) not in KINDS:
        raise SpecError(f"{where}: expected one of {{\"uniform\": [lo, hi]}}, {{\"scale\": [lo, hi]}}, "
                        f"{{\"choice\": [...]}}; got {json.dumps(v)}")
    kind, arg = next(iter(v.items()))
    if kind == "choice":
        if not isinstance(arg, list) or not arg:
            raise SpecError(f"{where}.choice: expected a non-empty array")
        return Dist(key, kind, choices=tuple(arg))
    if k.kind not in ("number", "integer"):
        raise SpecError(f"{where}.{kind}: {key} is a {k.kind} key: only choice applies")
    ok = (isinstance(arg, list) and len(arg) == 2 and all(isinstance(x, int | float) and not isinstance(x, bool)
                                                          and math.isfinite(x) for x in arg))
    if not ok or not arg[0] <= arg[1]:
        raise SpecError(f"{where}.{kind}: expected [lo, hi], two finite numbers with lo <= hi; got {json.dumps(arg)}")
    return Dist(key, kind, float(arg[0]), float(arg[1]))


def parse_spec(doc: Any, path: str = "") -> Spec:
    """Validate a sweep spec document.

    Parameters
    ----------
    doc : Any
        The parsed JSON.
    path : str
        The spec file ("" for none): ``scenario`` is relative to its directory.

    Returns
    -------
    Spec
        The spec, ``scenario`` as a path that opens from the working directory.

    Raises
    ------
    SpecError
        The first problem; the message starts with the key.
    """
    if not isinstance(doc, dict):
        raise SpecError("spec: the top level must be a JSON object")
    for k in doc:
        if k not in _SPEC_KEYS:
            raise SpecError(f"{k}: unknown key (known: {', '.join(_SPEC_KEYS)})")
    if doc.get("format") != SPEC_FORMAT:
        raise SpecError(f"format: expected \"{SPEC_FORMAT}\", got {json.dumps(doc.get('format'))}")
    scen = doc.get("scenario")
    if not isinstance(scen, str) or not scen:
        raise SpecError(f"scenario: expected a scenario file name, got {json.dumps(scen)}")
    scen_path = scen if os.path.isabs(scen) else os.path.join(os.path.dirname(path), scen)
    fixed = doc.get("set", {})
    if not isinstance(fixed, dict):
        raise SpecError(f"set: expected an object of dotted scenario keys, got {json.dumps(fixed)}")
    vary = doc.get("vary", {})
    if not isinstance(vary, dict):
        raise SpecError(f"vary: expected an object of dotted scenario keys, got {json.dumps(vary)}")
    dists = tuple(_dist(k, v) for k, v in vary.items())
    for k in fixed:
        if k in vary:
            raise SpecError(f"set.{k}: also in vary")
    aug = doc.get("allow_unsafe_gain", False)
    if not isinstance(aug, bool):
        raise SpecError(f"allow_unsafe_gain: expected true or false, got {json.dumps(aug)}")
    spec = Spec(path=path, scenario=scen_path, runs=_num(doc, "runs", None, 1, 1e7, integer=True),
                seed=_num(doc, "seed", 0, 0, 2**32 - 1, integer=True),
                sampler=_enum(doc, "sampler", SAMPLERS, "sobol"), mode=_enum(doc, "mode", MODES, "continuous"),
                integrator=_enum(doc, "integrator", ("rk4", "rodas5p"), "rodas5p"),
                rtol=_num(doc, "rtol", 5e-8, 1e-14, 0.1), atol=_num(doc, "atol", 5e-10, 1e-16, 1.0),
                max_steps=_num(doc, "max_steps", 200000, 1, 1e9, integer=True),
                output_dt=_num(doc, "output_dt", 0.01, 0.0, 10.0, lo_open=True),
                noise_counts=_num(doc, "noise_counts", 0.0, 0.0, 1e3), allow_unsafe_gain=aug,
                fixed=dict(fixed), vary=dists)
    if spec.mode == "continuous" and spec.noise_counts:
        raise SpecError("noise_counts: sensor noise needs mode \"rig\" (the continuous loop has no encoders)")
    _base(spec)  # the scenario, the fixed keys and each distribution's end points must be valid
    for dd in spec.vary:  # every choice, and both ends of every range
        ends = [(k + 0.5) / len(dd.choices) for k in range(len(dd.choices))] if dd.kind == "choice" else [0.0, 1.0]
        for u in ends:
            try:
                _overrides_for(spec, {d.key: _value(spec, d, u if d is dd else 0.5) for d in spec.vary})
            except SpecError as e:
                raise SpecError(f"vary.{dd.key}: {e}") from None
    return spec


def load_spec(path: str | Path) -> Spec:
    """Read and validate a spec file (:func:`parse_spec`); messages start with the file name."""
    p = os.fspath(path)
    try:
        doc = json.loads(Path(p).read_text())
    except OSError as e:
        raise SpecError(f"{p}: cannot read: {e.strerror}") from None
    except json.JSONDecodeError as e:
        raise SpecError(f"{p}: invalid JSON: {e}") from None
    try:
        return parse_spec(doc, p)
    except SpecError as e:
        raise SpecError(f"{p}: {e}") from None


# ---- the runs' inputs -------------------------------------------------------------------------

_BASE: dict[tuple[str, str], tuple[Any, Any]] = {}


def _base(spec: Spec) -> tuple[Any, Any]:
    """The scenario document with the fixed keys, and its vectors (cached per process)."""
    from heli_ptc.models import scenario as S

    key = (spec.scenario, json.dumps(spec.fixed, sort_keys=True))
    if key not in _BASE:
        try:
            raw = S.read_json(spec.scenario)
            if spec.fixed:
                raw = S.with_overrides(raw, spec.fixed)
            vec = S.vectors(S.validate(raw, spec.scenario))
        except S.ScenarioError as e:
            raise SpecError(f"scenario: {e}") from None
        _BASE[key] = (raw, vec)
    return _BASE[key]


def _value(spec: Spec, d: Dist, u: float) -> Any:
    """The value of distribution d at the unit coordinate u."""
    if d.kind == "choice":
        return d.choices[min(int(u * len(d.choices)), len(d.choices) - 1)]
    x = d.lo + u * (d.hi - d.lo)
    if d.kind == "scale":
        from heli_ptc.models import signals

        _, vec = _base(spec)
        name = d.key.partition(".")[2]
        given = vec.values.get(d.key)
        if given is None and d.key.startswith("true_plant."):
            given = float(vec.pp[signals.PP.index(name)])  # the controller's model value
        if given is None:
            raise SpecError(f"vary.{d.key}.scale: the scenario gives no value to scale")
        x = float(given) * x
    return x


def samples(spec: Spec) -> list[dict[str, Any]]:
    """The varied values of every run, in run order.

    Parameters
    ----------
    spec : Spec
        The sweep.

    Returns
    -------
    list of dict
        Value by dotted key for each of the ``spec.runs`` runs.
    """
    from scipy.stats import qmc

    n, d = spec.runs, len(spec.vary)
    if d == 0:
        return [{} for _ in range(n)]
    if spec.sampler == "sobol":
        eng = qmc.Sobol(d, scramble=True, rng=spec.seed)
        with warnings.catch_warnings():  # any n is allowed; a power of 2 keeps Sobol's balance (stated in README)
            warnings.simplefilter("ignore", UserWarning)
            u = eng.random(n)
    else:
        u = qmc.LatinHypercube(d, rng=spec.seed).random(n)
    return [{dist.key: _value(spec, dist, float(u[i, j])) for j, dist in enumerate(spec.vary)} for i in range(n)]


def noise_seed(spec: Spec, i: int) -> int:
    """The encoder-noise seed of run i (heli_sim --seed): from the spec's seed and i, in [1, 2^31)."""
    s = np.random.SeedSequence([spec.seed, i]).generate_state(1, dtype=np.uint32)[0]
    return int(s) % (2**31 - 1) + 1


def _overrides_for(spec: Spec, inputs: dict[str, Any]) -> Any:
    """The run's scenario document (validated) and vectors."""
    from heli_ptc.models import scenario as S

    raw, _ = _base(spec)
    try:
        doc = S.with_overrides(raw, inputs) if inputs else raw
        return doc, S.vectors(S.validate(doc, spec.scenario))
    except S.ScenarioError as e:
        raise SpecError(str(e)) from None


# ---- one run ----------------------------------------------------------------------------------

@dataclass
class _Runtime:
    """Per-process state of a worker: the libraries, loaded once."""

    lib: Any = None
    heli_sim: str | None = None


_RT = _Runtime()


def _metrics(t: np.ndarray, x1: np.ndarray, x3: np.ndarray, v_cmd: np.ndarray, v: np.ndarray, tp: float,
             vmax: tuple[float, float], t_end: float) -> dict[str, Any]:
    """The outcome metrics of one run from its output rows (angles in rad, volts (M, 2))."""
    i_tp = int(np.argmin(np.abs(t - tp)))
    after = t >= tp
    m: dict[str, Any] = {
        "x1_tp_deg": float(np.degrees(abs(x1[i_tp]))) if t[-1] >= tp else math.nan,
        "x3_tp_deg": float(np.degrees(abs(x3[i_tp]))) if t[-1] >= tp else math.nan,
        "x1_max_after_deg": float(np.degrees(np.max(np.abs(x1[after])))) if after.any() else math.nan,
        "x3_max_after_deg": float(np.degrees(np.max(np.abs(x3[after])))) if after.any() else math.nan,
        "peak_vp": float(np.max(np.abs(v_cmd[:, 0]))),
        "peak_vy": float(np.max(np.abs(v_cmd[:, 1]))),
        "clip_frac": float(np.mean((np.abs(v_cmd[:, 0]) > vmax[0]) | (np.abs(v_cmd[:, 1]) > vmax[1]))),
    }
    rev = []
    for a in range(2):
        d = np.diff(v[:, a])
        big = np.abs(d) > CHATTER_DV
        rev.append(int(np.sum(big[1:] & big[:-1] & (np.sign(d[1:]) != np.sign(d[:-1])))))
    m["chatter_hz"] = max(rev) / t_end
    return m


def _failed(cause: str, msg: str) -> dict[str, Any]:
    return {k: math.nan for k in METRICS if k not in ("stop_cause", "error")} | {"stop_cause": cause,
                                                                                  "error": msg}


def _run_continuous(spec: Spec, vec: Any) -> dict[str, Any]:
    from heli_ptc.codegen.loader import GeneratedLib
    from heli_ptc.models import signals
    from heli_ptc.tools import sim_api

    dec = _decimate(spec, vec.dt)
    try:
        r = sim_api.simulate(vec, spec.integrator, decimate=dec, rtol=spec.rtol, atol=spec.atol,
                             max_steps=spec.max_steps)
    except sim_api.SimulationError as e:
        return _failed("sim_failed", str(e))
    if _RT.lib is None:
        _RT.lib = GeneratedLib()
    nz = signals.Z.size
    (ref,) = _RT.lib.heli_reference(r.t, vec.refp)
    _u, _hu, v_cmd, v, _ed, diag = _RT.lib.heli_ctrl_step(r.t, r.x[:, :nz], ref, r.x[:, nz:], vec.pc, vec.pp)
    vmax = tuple(float(x) for x in signals.PP.pick(vec.pp, "V_max_p", "V_max_y"))
    m = _metrics(r.t, diag[:, signals.DIAG.index("x1")], diag[:, signals.DIAG.index("x3")], v_cmd, v,
                 float(vec.values["timing.tp"]), vmax, float(r.t[-1]))
    return m | {"stop_cause": "none", "error": ""}


def _decimate(spec: Spec, step: float) -> int:
    dec = round(spec.output_dt / step)
    if dec < 1 or abs(dec * step - spec.output_dt) > 1e-9 * spec.output_dt:
        raise SpecError(f"output_dt: {spec.output_dt!r} s is not a whole number of steps of {step!r} s")
    return dec


def _run_rig(spec: Spec, doc: Any, vec: Any, seed: int) -> dict[str, Any]:
    from heli_ptc.models import scenario as S
    from heli_ptc.models import signals
    from heli_ptc.tools import harness

    doc = S.anchor_parameter_file(doc, spec.scenario)  # the run's scenario is written elsewhere
    rate = float(vec.values["rig.sample_rate_hz"])
    dec = _decimate(spec, 1.0 / rate)
    with tempfile.TemporaryDirectory(prefix="heli-sweep-") as tmp:
        scen, out = Path(tmp) / "run.json", Path(tmp) / "run.csv"
        scen.write_text(json.dumps(doc))
        if _RT.heli_sim is None:
            _RT.heli_sim = str(harness.build("equiv", targets=("heli_sim",)) / "heli_sim")
        cmd = [_RT.heli_sim, str(scen), "--mode", "rig", "--seed", str(seed), "--decimate",
               str(dec), "-o", str(out)]
        if spec.noise_counts > 0:
            cmd += ["--noise-counts", repr(spec.noise_counts)]
        if spec.allow_unsafe_gain:
            cmd.append("--allow-unsafe-gain")
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=3600)
        if r.returncode == 2:
            return _failed("refused", r.stderr.strip().splitlines()[-1] if r.stderr.strip() else "exit 2")
        stop = re.search(r"safe stop \(([a-z_]+)\)", r.stderr)
        try:
            tab = np.genfromtxt(out, delimiter=",", names=True)
        except (OSError, ValueError):
            tab = None
        if tab is None or tab.size < 2:
            return _failed(stop.group(1) if stop else "sim_failed", r.stderr.strip()[-300:])
    col = {n: np.atleast_1d(tab[n]) for n in ("t", "theta", "theta_ref", "psi", "psi_ref", "V_cmd_p", "V_cmd_y",
                                              "V_p", "V_y")}
    vmax = tuple(float(x) for x in signals.PP.pick(vec.pp, "V_max_p", "V_max_y"))
    # the TRUE plant's errors (heli_sim --mode rig writes the true state in theta, psi; the row's x1, x3 are the
    # law's view, from the measured or estimated state)
    m = _metrics(col["t"], col["theta"] - col["theta_ref"], col["psi"] - col["psi_ref"],
                 np.column_stack([col["V_cmd_p"], col["V_cmd_y"]]),
                 np.column_stack([col["V_p"], col["V_y"]]), float(vec.values["timing.tp"]), vmax,
                 float(col["t"][-1]))
    return m | {"stop_cause": stop.group(1) if stop else "none", "error": ""}


def run_one(spec: Spec, i: int, inputs: dict[str, Any]) -> dict[str, Any]:
    """Run i of a sweep and return its table row.

    Parameters
    ----------
    spec : Spec
        The sweep.
    i : int
        Run index.
    inputs : dict
        Its varied values (:func:`samples`).

    Returns
    -------
    dict
        ``run``, ``seed``, the inputs and :data:`METRICS`.
    """
    seed = noise_seed(spec, i)
    row: dict[str, Any] = {"run": i, "seed": seed} | {f"in:{k}": v for k, v in inputs.items()}
    try:
        doc, vec = _overrides_for(spec, inputs)
    except SpecError as e:
        return row | _failed("refused", str(e))
    if spec.mode == "continuous":
        return row | _run_continuous(spec, vec)
    return row | _run_rig(spec, doc, vec, seed)


def run_chunk(spec_doc: dict[str, Any], items: list[tuple[int, dict[str, Any]]],
              sim_lib: str | None = None) -> list[tuple[dict[str, Any], float]]:
    """Run a chunk of a sweep (the function a worker runs, locally or on Dask).

    Parameters
    ----------
    spec_doc : dict
        The spec as :func:`dataclasses.asdict` gives it.
    items : list of (int, dict)
        Run indices and their inputs.
    sim_lib : str, optional
        What the caller built (:func:`prepare`): ``libheli_simulate.so`` (continuous mode) or
        ``heli_sim`` (rig mode); None: build or find it here.

    Returns
    -------
    list of (dict, float)
        Each run's row and its compute time (s).
    """
    from heli_ptc.tools import sim_api

    spec = _spec_from_doc(spec_doc)
    if sim_lib is not None and spec.mode == "continuous":
        sim_api.use_library(sim_lib)
    elif sim_lib is not None:
        _RT.heli_sim = sim_lib
    out = []
    for i, inputs in items:
        t0 = time.perf_counter()
        row = run_one(spec, i, inputs)
        out.append((row, time.perf_counter() - t0))
    return out


def _spec_from_doc(d: dict[str, Any]) -> Spec:
    return Spec(**(d | {"vary": tuple(Dist(**(x | {"choices": tuple(x["choices"])})) for x in d["vary"])}))


# ---- the sweep ----------------------------------------------------------------------------------

@dataclass
class SweepResult:
    """A finished sweep.

    Attributes
    ----------
    table : pyarrow.Table
        One row per run, sorted by run.
    wall_s : float
        Wall time of the runs (dispatch to the last result).
    compute_s : ndarray, shape (N,)
        Each run's compute time inside its worker (s), by run.
    workers : int
        Processes (local) or Dask worker threads that ran it.
    """

    table: Any
    wall_s: float
    compute_s: np.ndarray
    workers: int


def _chunks(items: list[tuple[int, dict[str, Any]]], n: int) -> list[list[tuple[int, dict[str, Any]]]]:
    return [items[k:k + n] for k in range(0, len(items), n)]


def prepare(spec: Spec) -> str | None:
    """Build what the workers load, here, before any starts; the path of the simulator they run."""
    from heli_ptc.codegen.loader import GeneratedLib
    from heli_ptc.tools import harness, sim_api

    if spec.mode == "continuous":
        GeneratedLib()  # builds build/pyext once, here
        return str(sim_api.library_path())
    return str(harness.build("equiv", targets=("heli_sim",)) / "heli_sim")


def run_sweep(spec: Spec, workers: int | None = None, scheduler: str | None = None, progress: bool = True,
              chunk: int | None = None, only: Sequence[int] | None = None) -> SweepResult:
    """Run a sweep on a local process pool or a Dask cluster.

    Parameters
    ----------
    spec : Spec
        The sweep.
    workers : int, optional
        Local processes (default: the CPUs); ignored with ``scheduler``.
    scheduler : str, optional
        A Dask scheduler's address (``tcp://host:8786``) or a ``distributed.Client``.
    progress : bool
        A tqdm progress bar on stderr.
    chunk : int, optional
        Runs per task (default: about 8 tasks per worker, at most 64 runs).
    only : sequence of int, optional
        Run just these indices (in this process).

    Returns
    -------
    SweepResult
        The table and the timings.
    """
    import pyarrow as pa

    inputs = samples(spec)
    idx = list(range(spec.runs)) if only is None else [int(i) for i in only]
    for i in idx:
        if not 0 <= i < spec.runs:
            raise SpecError(f"--only: run {i} is not in 0..{spec.runs - 1}")
    items = [(i, inputs[i]) for i in idx]
    doc = asdict(spec)
    lib = prepare(spec)
    t0 = time.perf_counter()
    results: list[tuple[dict[str, Any], float]] = []
    if only is not None:
        results = run_chunk(doc, items, lib)
        n_workers = 1
    elif scheduler is not None:
        results, n_workers = _on_dask(scheduler, doc, items, lib, chunk, progress)
    else:
        n_workers = workers or os.cpu_count() or 1
        size = chunk or max(1, min(64, math.ceil(len(items) / (8 * n_workers))))
        with cf.ProcessPoolExecutor(n_workers) as pool, _bar(len(items), progress) as bar:
            futs = [pool.submit(run_chunk, doc, c, lib) for c in _chunks(items, size)]
            for f in cf.as_completed(futs):
                res = f.result()
                results += res
                bar.update(len(res))
    wall = time.perf_counter() - t0
    results.sort(key=lambda rc: rc[0]["run"])
    rows = [r for r, _ in results]
    cols = ["run", "seed", *[f"in:{d.key}" for d in spec.vary], *METRICS]
    table = pa.table({c: [r.get(c) for r in rows] for c in cols})
    meta = {"heli-sweep": json.dumps({k: v for k, v in doc.items()}, default=str)}
    return SweepResult(table.replace_schema_metadata(meta), wall, np.array([s for _, s in results]), n_workers)


def _bar(n: int, on: bool) -> Any:
    from tqdm import tqdm

    return tqdm(total=n, disable=not on, unit="run", file=sys.stderr, dynamic_ncols=True)


def _on_dask(scheduler: Any, doc: dict[str, Any], items: list[tuple[int, dict[str, Any]]], lib: str | None,
             chunk: int | None, progress: bool) -> tuple[list[tuple[dict[str, Any], float]], int]:
    from distributed import Client, as_completed

    client = scheduler if isinstance(scheduler, Client) else Client(scheduler)
    try:
        n_workers = max(1, sum(client.nthreads().values()))
        size = chunk or max(1, min(64, math.ceil(len(items) / (8 * n_workers))))
        futs = client.map(run_chunk, [doc] * len(_chunks(items, size)), _chunks(items, size),
                          [lib] * len(_chunks(items, size)), pure=False)
        out: list[tuple[dict[str, Any], float]] = []
        with _bar(len(items), progress) as bar:
            for f in as_completed(futs):
                res = f.result()
                out += res
                bar.update(len(res))
        return out, n_workers
    finally:
        if client is not scheduler:
            client.close()


# ---- outputs -----------------------------------------------------------------------------------

def repro_command(spec_path: str, i: int) -> str:
    """The command that reproduces run i's row (prints it as JSON)."""
    return f"python -m heli_ptc.tools.heli sweep {spec_path} --only {i}"


def write_report(spec: Spec, res: SweepResult, table_path: Path, worst: int = 5) -> tuple[Path, Path]:
    """The summary report (markdown) and the histograms (PNG) beside the table.

    Parameters
    ----------
    spec : Spec
        The sweep.
    res : SweepResult
        Its result.
    table_path : Path
        The Parquet file written.
    worst : int
        Worst runs listed (by max(x1_max_after_deg, x3_max_after_deg); failed runs first).

    Returns
    -------
    (Path, Path)
        The markdown file and the PNG.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    d = res.table.to_pydict()
    n = len(d["run"])
    md, png = table_path.with_suffix(".md"), table_path.with_name(table_path.stem + "_hist.png")
    num = [k for k in METRICS if k not in ("stop_cause", "error")]
    fig, axes = plt.subplots(2, 4, figsize=(14, 6))
    for ax, k in zip(axes.ravel(), num, strict=True):
        x = np.array(d[k], dtype=float)
        x = x[np.isfinite(x)]
        ax.hist(x, bins=min(40, max(5, int(np.sqrt(max(len(x), 1))))), color="0.35")
        ax.set_title(k, fontsize=9)
    fig.suptitle(f"heli sweep {spec.path}: {n} runs ({spec.mode}, {spec.sampler}, seed {spec.seed})", fontsize=10)
    fig.tight_layout()
    fig.savefig(png, dpi=100)
    plt.close(fig)
    causes: dict[str, int] = {}
    for c in d["stop_cause"]:
        causes[c] = causes.get(c, 0) + 1

    def badness(j: int) -> float:
        if d["stop_cause"][j] != "none":
            return math.inf
        v = [d["x1_max_after_deg"][j], d["x3_max_after_deg"][j]]
        v = [x for x in v if x is not None and math.isfinite(x)]
        return max(v) if v else -math.inf

    order = sorted(range(n), key=lambda j: (-badness(j), d["run"][j]))[:worst]
    ins = [f"in:{dd.key}" for dd in spec.vary]
    L = [f"# Sweep {spec.path}", "",
         f"{n} runs of `{spec.scenario}`, mode {spec.mode}"
         + (f" ({spec.integrator}, rtol {spec.rtol:g}, atol {spec.atol:g})" if spec.mode == "continuous" else
            f" (heli_sim --mode rig, noise {spec.noise_counts:g} counts)")
         + f", {spec.sampler} sampling, seed {spec.seed}, metrics on a {spec.output_dt:g} s grid; "
         f"table `{table_path.name}`, histograms `{png.name}`.", "",
         "Varied: " + (", ".join(f"`{dd.key}` {dd.kind} " + (str(list(dd.choices)) if dd.kind == "choice"
                                                              else f"[{dd.lo:g}, {dd.hi:g}]") for dd in spec.vary)
                      or "nothing"), "",
         "Stop causes: " + ", ".join(f"{c} {k}" for c, k in sorted(causes.items())), "",
         "| metric | median | max |", "|---|---|---|"]
    for k in num:
        x = np.array(d[k], dtype=float)
        x = x[np.isfinite(x)]
        L.append(f"| {k} | {np.median(x):.4g} | {np.max(x):.4g} |" if x.size else f"| {k} | - | - |")
    L += ["", f"## The {len(order)} worst runs", "",
          "| run | " + " | ".join(ins) + " | x1 max after t_p (deg) | x3 max after (deg) | peak V_p | clip | "
          "stop | reproduce |", "|" + "---|" * (len(ins) + 7)]
    for j in order:
        vals = " | ".join(f"{d[c][j]:.6g}" if isinstance(d[c][j], float) else str(d[c][j]) for c in ins)
        L.append(f"| {d['run'][j]} | {vals}{' | ' if ins else ''}{d['x1_max_after_deg'][j]:.4g} | "
                 f"{d['x3_max_after_deg'][j]:.4g} | {d['peak_vp'][j]:.4g} | {d['clip_frac'][j]:.3g} | "
                 f"{d['stop_cause'][j]} | `{repro_command(spec.path, d['run'][j])}` |")
    L += ["", "Metrics: " + "; ".join(f"`{k}` {v}" for k, v in METRICS.items()) + "."]
    md.write_text("\n".join(L) + "\n")
    return md, png


def write_table(table: Any, path: Path) -> None:
    """Write the table as Parquet (pyarrow)."""
    import pyarrow.parquet as pq

    path.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(table, path)


# ---- the command line ------------------------------------------------------------------------

def add_subparser(sub: Any, add: Callable[..., argparse.ArgumentParser]) -> None:
    """Add ``sweep`` to the ``heli`` command line (tools/heli.py calls this once).

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The subcommands of ``heli``.
    add : callable
        ``heli``'s ``add_subcommand(sub, name, fn, help)``: the common flags
        and the exit codes in the ``--help`` epilog (tools/exit_codes.py).
    """
    hlp = "Monte Carlo robustness sweep over a scenario (tools/sweep.py): Parquet table, report, histograms"
    p = add(sub, "sweep", cmd_sweep, hlp)
    p.add_argument("spec", help="sweep spec (JSON, format heli-sweep/1; see tools/sweep.py or the README)")
    p.add_argument("-o", "--output", help="Parquet table (default out/sweep/<spec>.parquet); the report and "
                   "histograms beside it")
    p.add_argument("--workers", type=int, help="local processes (default: the CPUs)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="run on this Dask scheduler instead (tcp://host:8786)")
    p.add_argument("--only", type=int, action="append", metavar="I",
                   help="run just run I here and print its row as JSON (reproduces a row of the table)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar (as --quiet)")


def cmd_sweep(args: argparse.Namespace) -> int:
    """Run ``heli sweep``: exit 0 the table was written (a failed run is a row), 2 a bad spec or option."""
    from heli_ptc import out_dir

    try:
        if args.workers is not None and args.workers < 1:
            raise SpecError(f"--workers: expected >= 1, got {args.workers}")
        spec = load_spec(args.spec)
        res = run_sweep(spec, workers=args.workers, scheduler=args.scheduler,
                        progress=not (args.no_progress or args.quiet), only=args.only)
    except SpecError as e:
        print(f"heli sweep: error: {e}", file=sys.stderr)
        return 2
    if args.only is not None:
        for row in res.table.to_pylist():
            print(json.dumps(row, default=str))
        return 0
    out = Path(args.output) if args.output else out_dir() / "sweep" / (Path(args.spec).stem + ".parquet")
    write_table(res.table, out)
    md, png = write_report(spec, res, out)
    n = res.table.num_rows
    print(f"heli sweep: {n} runs in {res.wall_s:.1f} s on {res.workers} worker(s) "
          f"({60.0 * n / (res.wall_s * res.workers):.0f} runs per core-minute); "
          f"median run {np.median(res.compute_s) * 1e3:.1f} ms")
    for p in (out, md, png):
        print(f"heli sweep: wrote {p}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m heli_ptc.tools.sweep SPEC ...`` (the same as ``heli sweep``)."""
    ap = argparse.ArgumentParser(prog="python -m heli_ptc.tools.sweep")
    sub = ap.add_subparsers(dest="cmd")
    add_subparser(sub)
    args = ap.parse_args(["sweep", *(sys.argv[1:] if argv is None else argv)])
    fn: Callable[[argparse.Namespace], int] = args.fn
    return fn(args)


if __name__ == "__main__":
    os.environ.setdefault("MPLBACKEND", "Agg")
    raise SystemExit(main())
