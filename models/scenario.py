"""The scenario format: one JSON file read by Python (``json``) and C (harness/src/scenario.c).

The schema below is the single definition of every key: its type, unit,
range, default and meaning. ``python -m heli_ptc.codegen generate`` exports it to
``generated/heli_scenario_schema.h`` so that the C reader validates exactly
the same rules; the README's key-by-key table is printed from it
(``python -m heli_ptc.codegen schema``).

Keys are written in nested objects in the file and named by their dotted path
(``gains.gamma1``); a dotted name in a file, or a name given twice, is an
error. Both readers accept the same files and give the same message for the
same file: :func:`read_json` and :func:`validate` list the checks in order.
Angles are in degrees where people think in degrees (keys ending in ``_deg``
/ ``_deg_s``); everything is converted to SI on load.
"""

from __future__ import annotations

import functools
import json
import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from heli_ptc.models import ModelError, estimator, params, plant, signals
from heli_ptc.models.backend import Backend, Expr

SCHEMA_ID = "heli-scenario/1"


class ScenarioError(ValueError):
    """A scenario file is invalid; the message names the key."""


@dataclass(frozen=True)
class Key:
    """One scenario key.

    Parameters
    ----------
    path : str
        Dotted path, e.g. ``"gains.gamma1"``.
    kind : str
        ``number``, ``integer``, ``bool``, ``enum``, ``vector`` or ``matrix``.
    unit : str
        Unit of the value as written in the file.
    doc : str
        Meaning.
    default : Any
        Default value; ``None`` means the key is required.
    lo, hi : float
        Allowed range (every element of a vector or matrix).
    lo_open : bool
        Whether ``lo`` itself is excluded (``> lo`` instead of ``>= lo``).
    choices : tuple of str
        Allowed strings of an ``enum``.
    n : int
        Length of a ``vector``; rows = cols of a ``matrix``.
    to : tuple of str
        The vector slots the value goes to, as ``"VEC.slot"`` of
        :mod:`heli_ptc.models.signals` (``REFP``, ``PC``, ``PP``, ``X``), one per element
        (a matrix row by row); an enum gives the index of its choice. Values in
        ``deg`` or ``deg/s`` are converted to radians. Empty: the key is read by
        the harness itself (``sim.*``, ``rig.*``) or by :func:`to_vectors`
        (``plant.parameter_set``, ``estimates.*``).
    optional : bool
        The key may be absent and then has no value (``default`` must be
        ``None``); :data:`KV` holds a 0/1 "given" slot before its value.
    """

    path: str
    kind: str
    unit: str
    doc: str
    default: Any = None
    lo: float = -math.inf
    hi: float = math.inf
    lo_open: bool = False
    choices: tuple[str, ...] = ()
    n: int = 0
    to: tuple[str, ...] = ()
    optional: bool = False


_POS = {"lo": 0.0, "lo_open": True}
_PLANT_HI = 1e3  # the largest plant-parameter override accepted, in its SI unit


def _matrix_slots(vec: str, stem: str, n: int) -> tuple[str, ...]:
    """Slots ``VEC.<stem>_<i><j>`` of an n x n matrix, row by row."""
    return tuple(f"{vec}.{stem}_{i}{j}" for i in range(n) for j in range(n))


_R = params.RIG

SCHEMA: tuple[Key, ...] = (
    Key("schema", "enum", "", "format identifier", choices=(SCHEMA_ID,)),
    Key("name", "string", "", "free-text scenario name", default=""),
    # plant
    Key("plant.parameter_set", "enum", "", "physical parameter set (models/params.py)",
        choices=tuple(params.PARAMETER_SETS)),
    Key("plant.yaw_inertia", "enum", "", "plant yaw inertia: J_y as in (5.10), or J_y + m l^2 cos^2 theta",
        default="seed", choices=signals.YAW_INERTIA_MODELS, to=("PP.yaw_inertia",)),
    Key("plant.parameter_file", "string", "", "parameter file (JSON, format heli-parameters/1 of models/params.py; "
        "a path relative to the scenario file): its values replace the set's; plant.<name> apply on top",
        optional=True),
    # per-parameter overrides of the chosen set (your rig's numbers); absent: the set's value
    *(Key(f"plant.{p.name}", "number", p.unit, f"override of {p.name} ({p.doc}); absent: the set's value",
          optional=True, hi=_PLANT_HI, **(_POS if p.positive else {"lo": -_PLANT_HI}))
      for p in params.PLANT_PARAMS),
    # the simulated plant when it differs from the controller's model (plant.*: the model; robustness runs)
    *(Key(f"true_plant.{p.name}", "number", p.unit, f"the simulated plant's {p.name} when it differs from the "
          "controller's model; absent: the model's (plant.*)",
          optional=True, hi=_PLANT_HI, **(_POS if p.positive else {"lo": -_PLANT_HI}))
      for p in params.PLANT_PARAMS),
    # initial state
    Key("initial.theta_deg", "number", "deg", "z1(0), pitch angle", lo=-90.0, hi=90.0, to=("X.theta",)),
    Key("initial.theta_dot_deg_s", "number", "deg/s", "z2(0), pitch rate", lo=-1000.0, hi=1000.0, to=("X.theta_dot",)),
    Key("initial.psi_deg", "number", "deg", "z3(0), yaw angle", lo=-3600.0, hi=3600.0, to=("X.psi",)),
    Key("initial.psi_dot_deg_s", "number", "deg/s", "z4(0), yaw rate", lo=-1000.0, hi=1000.0, to=("X.psi_dot",)),
    # reference
    Key("reference.pitch_amp_deg", "number", "deg", "pitch reference amplitude", lo=-90.0, hi=90.0, to=("REFP.amp_p",)),
    Key("reference.pitch_freq_hz", "number", "Hz", "pitch reference frequency", lo=0.0, hi=50.0, to=("REFP.freq_p",)),
    Key("reference.pitch_offset_deg", "number", "deg", "pitch reference offset", default=0.0, lo=-90.0, hi=90.0,
        to=("REFP.off_p",)),
    Key("reference.yaw_amp_deg", "number", "deg", "yaw reference amplitude", lo=-3600.0, hi=3600.0, to=("REFP.amp_y",)),
    Key("reference.yaw_freq_hz", "number", "Hz", "yaw reference frequency", lo=0.0, hi=50.0, to=("REFP.freq_y",)),
    Key("reference.yaw_offset_deg", "number", "deg", "yaw reference offset", default=0.0, lo=-3600.0, hi=3600.0,
        to=("REFP.off_y",)),
    # prescribed time
    Key("timing.tp", "number", "s", "prescribed time t_p", hi=1e6, **_POS, to=("PC.tp",)),
    Key("timing.ts", "number", "s", "freeze time t_s (0 <= t_s < t_p): psi held at psi(t_s) from t_s on",
        lo=0.0, hi=1e6, to=("PC.ts",)),
    Key("timing.psi_kind", "enum", "", "psi(t, t_p): tp_over = t_p/(t_p-t), inverse = 1/(t_p-t), "
        "power = (t_p/(t_p-t))^m", default="tp_over", choices=signals.PSI_KINDS, to=("PC.psi_kind",)),
    Key("timing.psi_m", "number", "1", "exponent m of psi_kind power (m >= 1, Definition 5.3)",
        default=1.0, lo=1.0, hi=20.0, to=("PC.psi_m",)),
    # gains
    Key("gains.gamma1", "number", "1", "gamma_1 of (5.20)", hi=1e6, **_POS, to=("PC.gamma1",)),
    Key("gains.gamma2", "number", "1", "gamma_2 of (5.23)", hi=1e6, **_POS, to=("PC.gamma2",)),
    Key("gains.gamma3", "number", "1", "gamma_3 of (5.21)", hi=1e6, **_POS, to=("PC.gamma3",)),
    Key("gains.gamma4", "number", "1", "gamma_4 of (5.24)", hi=1e6, **_POS, to=("PC.gamma4",)),
    Key("gains.a1", "number", "1", "a_1* of (5.23)", hi=1e6, **_POS, to=("PC.a1",)),
    Key("gains.a2", "number", "1", "a_2* of (5.24)", hi=1e6, **_POS, to=("PC.a2",)),
    Key("gains.xi1", "matrix", "1", "Xi_1 of (5.25), symmetric positive definite 3x3", n=3, lo=-1e6, hi=1e6,
        to=_matrix_slots("PC", "xi1", 3)),
    Key("gains.xi2", "matrix", "1", "Xi_2 of (5.26), symmetric positive definite 2x2", n=2, lo=-1e6, hi=1e6,
        to=_matrix_slots("PC", "xi2", 2)),
    Key("gains.ups1", "number", "1", "Upsilon_1 of (5.27)", hi=1e6, **_POS, to=("PC.ups1",)),
    Key("gains.ups2", "number", "1", "Upsilon_2 of (5.28)", hi=1e6, **_POS, to=("PC.ups2",)),
    # bounds
    Key("bounds.q1", "number", "rad/s", "bound of h_1(sigma_1)", hi=1e6, **_POS, to=("PC.q1",)),
    Key("bounds.qp", "number", "N m", "bound of h_p(u_p)", hi=1e6, **_POS, to=("PC.qp",)),
    Key("bounds.q2", "number", "rad/s", "bound of h_2(sigma_2)", hi=1e6, **_POS, to=("PC.q2",)),
    Key("bounds.qy", "number", "N m", "bound of h_y(u_y)", hi=1e6, **_POS, to=("PC.qy",)),
    Key("input_path", "enum", "", "reading of the (5.11) input path (models/signals.py INPUT_PATHS)",
        default="torque", choices=signals.INPUT_PATHS, to=("PC.input_path",)),
    # initial estimates
    Key("estimates.phi0", "enum", "", "Phi_hat(0): zero, nominal (true values of the set) or given",
        default="zero", choices=("zero", "nominal", "given")),
    Key("estimates.phi1", "vector", "", "Phi1_hat(0) when phi0 = given", default=(0.0, 0.0, 0.0),
        n=3, lo=-1e6, hi=1e6),
    Key("estimates.phi2", "vector", "", "Phi2_hat(0) when phi0 = given", default=(0.0, 0.0), n=2,
        lo=-1e6, hi=1e6),
    Key("estimates.rho0", "enum", "", "rho_hat(0): nominal (1/b of the set) or given",
        default="nominal", choices=("nominal", "given")),
    Key("estimates.rho", "vector", "kg m^2", "rho_hat(0) when rho0 = given", default=(1.0, 1.0), n=2,
        lo=0.0, hi=1e6, lo_open=True),
    # simulation
    Key("sim.t_end", "number", "s", "end time", hi=3600.0, **_POS),
    Key("sim.dt", "number", "s", "integration step (continuous mode) or plant sub-step (sampled)",
        hi=0.01, **_POS),
    Key("sim.mode", "enum", "", "continuous (controller in every RK4 stage) or sampled (ZOH)",
        default="continuous", choices=("continuous", "sampled")),
    Key("sim.decimate", "integer", "1", "write every n-th step to the CSV", default=10, lo=1, hi=1e9),
    Key("sim.integrator", "enum", "", "continuous mode: rk4 (fixed step sim.dt, the bit-exact path) or rodas5p "
        "(variable-step linearly implicit, sim.rtol/sim.atol; sim.dt then only sets the output grid)",
        default="rk4", choices=("rk4", "rodas5p")),
    Key("sim.rtol", "number", "1", "rodas5p: relative tolerance of the local error estimate", default=1e-8,
        lo=1e-14, hi=0.1),
    Key("sim.atol", "number", "1", "rodas5p: absolute tolerance (SI units of each state)", default=1e-10,
        lo=1e-16, hi=1.0),
    # rig (sampled mode of the simulator and the rig loop)
    Key("rig.sample_rate_hz", "number", "Hz", "controller sample rate", default=_R["sample_rate"].value,
        lo=10.0, hi=100000.0),
    Key("rig.run_time_s", "number", "s", "rig loop stops (safely) after this time", default=30.0,
        hi=3600.0, **_POS),
    Key("rig.backend", "enum", "", "I/O backend of the rig loop", default="sim",
        choices=("sim", "udp", "quanser")),
    Key("rig.theta_limit_deg", "number", "deg", "safe stop if |pitch| exceeds this", default=60.0,
        hi=90.0, **_POS),
    Key("rig.psi_limit_deg", "number", "deg", "safe stop if |yaw| exceeds this", default=180.0,
        hi=3600.0, **_POS),
    Key("rig.rate_limit_deg_s", "number", "deg/s", "safe stop if a rate exceeds this", default=400.0,
        hi=1e5, **_POS),
    Key("rig.theta_rest_deg", "number", "deg", "pitch angle at encoder zero (nose resting down)",
        default=math.degrees(_R["theta_rest"].value), lo=-90.0, hi=90.0),
    Key("rig.enc_counts_p", "number", "counts/rev", "pitch encoder resolution",
        default=_R["enc_counts_p"].value, **_POS, hi=1e9),
    Key("rig.enc_counts_y", "number", "counts/rev", "yaw encoder resolution",
        default=_R["enc_counts_y"].value, **_POS, hi=1e9),
    Key("rig.enc_sign_p", "number", "1", "pitch encoder sign (+1 or -1)", default=_R["enc_sign_p"].value,
        lo=-1.0, hi=1.0),
    Key("rig.enc_sign_y", "number", "1", "yaw encoder sign (+1 or -1)", default=_R["enc_sign_y"].value,
        lo=-1.0, hi=1.0),
    Key("rig.vel_filter_wc", "number", "rad/s", "velocity filter cut-off", default=_R["vel_filter_wc"].value,
        hi=1e5, **_POS),
    Key("rig.vel_filter_zeta", "number", "1", "velocity filter damping", default=_R["vel_filter_zeta"].value,
        hi=10.0, **_POS),
    Key("rig.udp_port", "integer", "1", "UDP plant server port on 127.0.0.1", default=47555, lo=1024,
        hi=65535),
    Key("rig.udp_timeout_ms", "number", "ms", "receive timeout of one UDP reply", default=5.0, hi=1000.0,
        **_POS),
    Key("rig.udp_max_lost", "integer", "1", "lost/late packets in a row before a safe stop", default=5,
        lo=1, hi=1000),
    Key("rig.max_overrun_streak", "integer", "1", "missed deadlines in a row before a safe stop",
        default=10, lo=1, hi=100000),
    Key("rig.lock_memory", "bool", "", "mlockall before the loop (if permitted)", default=True),
    Key("rig.realtime", "bool", "", "SCHED_FIFO (if permitted)", default=True),
    Key("rig.delay_samples", "integer", "samples", "SAFETY: the computation delay of the rig loop: 0 = the "
        "volts computed from the reading at t_k are written at once (read, compute, write within one period), "
        "1 = they are written at t_{k+1} (0 V first); heli_rig writes that way, heli_sim --mode rig simulates "
        "it and the gain check analyses it (models/sampled.py step_delayed); heli_sim --delay overrides it",
        default=0, lo=0, hi=1),
    # the rig's state estimate (models/estimator.py)
    Key("rig.estimator", "enum", "", "what the law sees: filter = encoder angles + the velocity filter (today's "
        "rig), kalman = the model-based estimator (models/estimator.py)", default="filter",
        choices=("filter", "kalman")),
    Key("estimator.q_acc", "number", "(rad/s^2)^2/Hz", "kalman: white acceleration noise density on theta_ddot, "
        "psi_ddot (larger: faster, noisier rates)", default=1e-6, hi=1e3, **_POS),
    Key("estimator.q_dist", "number", "(rad/s^3)^2/Hz", "kalman: random-walk density of the acceleration "
        "disturbances d_p, d_y (larger: model error absorbed faster)", default=1e-4, hi=1e6, **_POS),
    Key("estimator.substeps", "integer", "1", "kalman: RK4 sub-steps of the prediction per sample period",
        default=2, lo=1, hi=estimator.MAX_SUBSTEPS),
    Key("estimator.innov_limit_counts", "number", "counts", "kalman, SAFETY: an innovation |measured - predicted "
        "angle| above this many counts of that axis's encoder, estimator.innov_periods periods in a row, is a safe "
        "stop (cause estimator_innovation)", default=4.0, lo=1.0, hi=1e6),
    Key("estimator.innov_periods", "integer", "1", "kalman, SAFETY: periods in a row beyond "
        "estimator.innov_limit_counts before that safe stop", default=20, lo=1, hi=100000),
    Key("estimator.innov_model_error", "number", "1", "kalman, SAFETY: the relative error of the model's input "
        "acceleration (K/J) the innovation stop tolerates: its bound is estimator.innov_limit_counts plus this "
        "times the innovation such an error causes by the estimator's linearised error dynamics "
        "(models/estimator.py mismatch_step); 0: the fixed bound alone", default=0.3, lo=0.0, hi=10.0),
)

SCHEMA_BY_PATH: dict[str, Key] = {k.path: k for k in SCHEMA}


_SECTIONS = frozenset(p.split(".", 1)[0] for p in SCHEMA_BY_PATH if "." in p)

#: A scenario file is at most this many bytes (harness/src/scenario.c HELI_MAX_FILE_BYTES).
MAX_FILE_BYTES = 1 << 20
#: Arrays/objects nest at most this deep (harness/src/json_reader.h HELI_JSON_MAX_DEPTH).
MAX_DEPTH = 64
#: sim.t_end / sim.dt is at most this (harness/src/scenario.c HELI_MAX_STEPS).
MAX_STEPS = 1e9
#: Texts from the file are cut to this many characters in messages (scenario.c HELI_SHOW_CHARS).
SHOW_CHARS = 40


def _text(s: str) -> str:
    """A name or string from the file as messages show it (scenario.c put_text).

    Each character escaped as ``json.dumps`` (ASCII only) escapes it, whole
    escapes only, at most :data:`SHOW_CHARS` characters, then ``...`` if
    anything was left out.
    """
    out: list[str] = []
    used = 0
    for ch in s:
        e = json.dumps(ch)[1:-1]
        if used + len(e) > SHOW_CHARS:
            out.append("...")
            break
        out.append(e)
        used += len(e)
    return "".join(out)


def _show(v: Any) -> str:
    """A value in a "got ..." message (scenario.c show)."""
    if v is True or v is False or v is None:
        return json.dumps(v)
    if isinstance(v, str):
        return f'"{_text(v)}"'
    if isinstance(v, dict | _Pairs):
        return "an object"
    if isinstance(v, list | tuple):
        return "an array"
    if isinstance(v, int | float):
        try:
            return repr(float(v))
        except OverflowError:  # a Python int given as an override
            return "a number too large for a double"
    return type(v).__name__


def _leaves(raw: dict[str, Any]) -> dict[str, Any]:
    """The members in file order, as value by dotted path (scenario.c collect)."""
    out: dict[str, Any] = {}
    for k, v in raw.items():
        if "." in k:
            raise ScenarioError(f"{_text(k)}: dotted key name (write keys nested)")
        if k in SCHEMA_BY_PATH:
            out[k] = v
            continue
        if k not in _SECTIONS:
            raise ScenarioError(f"{_text(k)}: unknown key")
        if not isinstance(v, dict):
            raise ScenarioError(f"{k}: expected an object, got {_show(v)}")
        if not v:
            raise ScenarioError(f"{k}: empty section")
        for k2, v2 in v.items():
            if "." in k2:
                raise ScenarioError(f"{k}.{_text(k2)}: dotted key name (write keys nested)")
            if f"{k}.{k2}" not in SCHEMA_BY_PATH:
                raise ScenarioError(f"{k}.{_text(k2)}: unknown key")
            out[f"{k}.{k2}"] = v2
    return out


def _is_num(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def _as_float(key: Key, v: int | float) -> float:
    try:
        return float(v)
    except OverflowError:  # a Python int given as an override (files give floats)
        raise ScenarioError(f"{key.path}: number too large") from None


def _check_range(key: Key, x: float, label: str | None = None) -> None:
    what = key.path if label is None else label
    if not math.isfinite(x):
        raise ScenarioError(f"{what}: must be finite, got {x!r}")
    low_bad = x <= key.lo if key.lo_open else x < key.lo
    if low_bad or x > key.hi:
        lb = "(" if key.lo_open else "["
        raise ScenarioError(f"{what}: {x!r} is out of range {lb}{key.lo:g}, {key.hi:g}]")


def _check_value(key: Key, v: Any) -> Any:
    if key.kind == "number":
        if not _is_num(v):
            raise ScenarioError(f"{key.path}: expected a number, got {_show(v)}")
        x = _as_float(key, v)
        _check_range(key, x)
        return x
    if key.kind == "integer":
        if not _is_num(v):
            raise ScenarioError(f"{key.path}: expected an integer, got {_show(v)}")
        x = _as_float(key, v)
        if not math.isfinite(x) or x != math.floor(x):
            raise ScenarioError(f"{key.path}: expected an integer, got {_show(v)}")
        _check_range(key, x)
        return int(x)
    if key.kind == "bool":
        if not isinstance(v, bool):
            raise ScenarioError(f"{key.path}: expected true or false, got {_show(v)}")
        return v
    if key.kind == "string":
        if not isinstance(v, str):
            raise ScenarioError(f"{key.path}: expected a string, got {_show(v)}")
        if "\x00" in v:  # files cannot hold one (read_json); an override can
            raise ScenarioError(f"{key.path}: NUL character in a string")
        return v
    if key.kind == "enum":
        if not isinstance(v, str) or v not in key.choices:
            raise ScenarioError(f"{key.path}: expected one of {', '.join(key.choices)}; got {_show(v)}")
        return v
    if key.kind == "vector":
        if not isinstance(v, list | tuple) or len(v) != key.n:
            raise ScenarioError(f"{key.path}: expected an array of {key.n} numbers")
        for x in v:
            if not _is_num(x):
                raise ScenarioError(f"{key.path}: expected an array of {key.n} numbers")
            _check_range(key, _as_float(key, x))
        return tuple(float(x) for x in v)
    if key.kind == "matrix":
        ok = isinstance(v, list | tuple) and len(v) == key.n and all(
            isinstance(r, list | tuple) and len(r) == key.n for r in v)
        if not ok:
            raise ScenarioError(f"{key.path}: expected a {key.n}x{key.n} array of arrays of numbers")
        rows = []
        for r in v:
            for x in r:
                if not _is_num(x):
                    raise ScenarioError(f"{key.path}: expected a {key.n}x{key.n} array of arrays of numbers")
                _check_range(key, _as_float(key, x))
            rows.append(tuple(float(x) for x in r))
        return tuple(rows)
    raise AssertionError(key.kind)


def _check_spd(path: str, m: tuple[tuple[float, ...], ...]) -> None:
    n = len(m)
    if any(m[i][j] != m[j][i] for i in range(n) for j in range(n)):
        raise ScenarioError(f"{path}: must be symmetric")
    # Sylvester's criterion with the leading minors written out as cofactor
    # expansions, in the same floating-point order as the C reader
    # (harness/src/scenario.c check_spd), so both decide borderline matrices alike.
    a = [x for row in m for x in row]
    d1 = a[0]
    d2 = a[0] * a[n + 1] - a[1] * a[n] if n >= 2 else 1.0
    d3 = 1.0
    if n == 3:
        d3 = (a[0] * (a[4] * a[8] - a[5] * a[7]) - a[1] * (a[3] * a[8] - a[5] * a[6])
              + a[2] * (a[3] * a[7] - a[4] * a[6]))
    if n > 3 or not (d1 > 0.0 and d2 > 0.0 and d3 > 0.0):
        raise ScenarioError(f"{path}: must be positive definite")


def validate(raw: dict[str, Any], base: str = "") -> dict[str, Any]:
    """Validate a parsed scenario and fill in defaults.

    Parameters
    ----------
    raw : dict
        The parsed JSON object (nested sections), as :func:`read_json`
        returns it (or built by hand).
    base : str
        The scenario file's path: ``plant.parameter_file`` is relative to its
        directory ("": to the working directory).

    Returns
    -------
    dict
        Value by dotted path for every key of :data:`SCHEMA`.

    Raises
    ------
    ScenarioError
        In this order (the C reader's, harness/src/scenario.c): the top level
        not an object; the members in file order: a dotted name, an unknown
        key, a section that is not an object or is empty, then a section's
        members (dotted name, unknown key); every key in schema order: wrong
        type, out-of-range value, missing required key; then the pairs:
        ``timing.ts`` >= ``timing.tp``, ``sim.dt`` > ``sim.t_end`` or more than
        :data:`MAX_STEPS` steps, non-SPD ``Xi``, encoder signs; then the
        parameter file (:func:`read_parameter_file`). The message starts with
        the key's path.
    """
    if not isinstance(raw, dict):
        raise ScenarioError("scenario: the top level must be a JSON object")
    flat = _leaves(raw)
    out: dict[str, Any] = {}
    for key in SCHEMA:
        if key.path in flat:
            out[key.path] = _check_value(key, flat[key.path])
        elif key.optional:
            out[key.path] = None
        elif key.default is None:
            raise ScenarioError(f"{key.path}: required key is missing")
        else:
            out[key.path] = key.default
    if not out["timing.ts"] < out["timing.tp"]:
        raise ScenarioError(
            f"timing.ts: must be < timing.tp (got ts={out['timing.ts']!r}, tp={out['timing.tp']!r})")
    t_end, dt = out["sim.t_end"], out["sim.dt"]
    if not dt <= t_end:
        raise ScenarioError(f"sim.dt: must be <= sim.t_end (got dt={dt!r}, t_end={t_end!r})")
    if not t_end / dt <= MAX_STEPS:
        raise ScenarioError(f"sim.dt: sim.t_end / sim.dt = {t_end / dt!r} steps, more than 1e9 "
                            f"(got dt={dt!r}, t_end={t_end!r})")
    _check_spd("gains.xi1", out["gains.xi1"])
    _check_spd("gains.xi2", out["gains.xi2"])
    for s in ("rig.enc_sign_p", "rig.enc_sign_y"):
        if out[s] not in (-1.0, 1.0):
            raise ScenarioError(f"{s}: must be +1 or -1")
    if out["plant.parameter_file"] is not None:
        pf = read_parameter_file(parameter_file_path(out["plant.parameter_file"], base),
                                 out["plant.parameter_set"])
        for name, prm in pf.values.items():  # plant.<name> apply on top of the file
            if out[f"plant.{name}"] is None:
                out[f"plant.{name}"] = prm.value
        out[PARAMETER_FILE] = pf
    return out


#: Where :func:`validate` puts the :class:`ParameterFile` read (not a schema key).
PARAMETER_FILE = "plant.parameter_file (read)"


@dataclass(frozen=True)
class ParameterFile:
    """A validated parameter file (format :data:`models.params.PARAMETER_FILE_FORMAT`).

    Attributes
    ----------
    path : str
        The file as opened (:func:`parameter_file_path`).
    name : str
        Its ``name`` ("" if none).
    values : dict of str to models.params.Param
        Value, unit and source of every :data:`models.params.PLANT_PARAMS` name.
    std_error : dict of str to float
        The standard errors the file gives.
    """

    path: str
    name: str
    values: dict[str, params.Param]
    std_error: dict[str, float]


def parameter_file_path(name: str, base: str) -> str:
    """The parameter file a scenario names, as both readers open it.

    Parameters
    ----------
    name : str
        ``plant.parameter_file`` as written.
    base : str
        The scenario file's path ("" for none).

    Returns
    -------
    str
        ``name`` if absolute, else the scenario's directory (``base`` up to its last ``/``) + ``name``.
    """
    return name if name.startswith("/") else base[:base.rfind("/") + 1] + name


def anchor_parameter_file(raw: Any, base: str) -> Any:
    """A scenario document to be written elsewhere: its relative ``plant.parameter_file`` made absolute.

    Parameters
    ----------
    raw : Any
        The parsed scenario (:func:`read_json`, :func:`with_overrides`).
    base : str
        The path the document was read from.

    Returns
    -------
    Any
        A copy naming the same parameter file from any directory (``raw`` itself if it names none).
    """
    plant = raw.get("plant") if isinstance(raw, dict) else None
    name = plant.get("parameter_file") if isinstance(plant, dict) else None
    if not isinstance(name, str) or name.startswith("/"):
        return raw
    doc = json.loads(json.dumps(raw))
    doc["plant"]["parameter_file"] = os.path.abspath(parameter_file_path(name, base))
    return doc


_PF_TOP = params.PARAMETER_FILE_TOP
_PF_ENTRY = params.PARAMETER_FILE_ENTRY
_STD_ERROR = Key("std_error", "number", "", "standard error", lo=0.0)


def read_parameter_file(path: str, set_name: str) -> ParameterFile:
    """Read and validate a parameter file, as harness/src/scenario.c does.

    Checks, in this order (messages start ``plant.parameter_file: <path>:``): the file and its JSON
    as :func:`read_json` (and a name given twice in a parameter's object); the top level an object;
    its members in file order (one of format, name, parameters, identification); ``format``,
    ``name``, ``parameters`` (an object); each parameter in file order: a name of
    :data:`models.params.PLANT_PARAMS`, an object, its members in file order (value, unit,
    source, std_error, doc), ``value`` a number in the range of the key ``plant.<name>``,
    ``unit`` exactly the parameter's, ``source`` non-empty text, ``std_error`` a number >= 0,
    ``doc`` text; a parameter missing (in PLANT_PARAMS order); det K = 0, or its sign opposite
    to the set ``set_name``'s.

    Parameters
    ----------
    path : str
        The file.
    set_name : str
        The scenario's ``plant.parameter_set`` (the sign of det K).

    Returns
    -------
    ParameterFile
        The values.

    Raises
    ------
    ScenarioError
        The first problem.
    """
    pre = f"plant.parameter_file: {path}"
    try:
        doc = _read_pairs(path)
    except ScenarioError as e:
        raise ScenarioError(f"plant.parameter_file: {e}") from None
    if not isinstance(doc, _Pairs):
        raise ScenarioError(f"{pre}: the top level must be a JSON object")
    try:
        _check_duplicates(doc)
        for k, v in doc:
            if k == "parameters" and isinstance(v, _Pairs):
                for k2, v2 in v:
                    seen: set[str] = set()
                    for k3, _ in (v2 if isinstance(v2, _Pairs) else []):
                        if k3 in seen:
                            raise ScenarioError(f"parameters.{_text(k2)}.{_text(k3)}: duplicate key")
                        seen.add(k3)
    except ScenarioError as e:
        raise ScenarioError(f"{pre}: {e}") from None
    top = dict(doc)
    for k, _ in doc:
        if k not in _PF_TOP:
            raise ScenarioError(f"{pre}: {_text(k)}: unknown key")
    if "format" not in top:
        raise ScenarioError(f"{pre}: format: required key is missing")
    if top["format"] != params.PARAMETER_FILE_FORMAT:
        raise ScenarioError(f'{pre}: format: expected "{params.PARAMETER_FILE_FORMAT}", got {_show(top["format"])}')
    if "name" in top and not isinstance(top["name"], str):
        raise ScenarioError(f"{pre}: name: expected a string, got {_show(top['name'])}")
    if "parameters" not in top:
        raise ScenarioError(f"{pre}: parameters: required key is missing")
    if not isinstance(top["parameters"], _Pairs):
        raise ScenarioError(f"{pre}: parameters: expected an object, got {_show(top['parameters'])}")
    units = {p.name: p.unit for p in params.PLANT_PARAMS}
    values: dict[str, params.Param] = {}
    std: dict[str, float] = {}
    for n, e in top["parameters"]:
        what = f"{pre}: parameters.{_text(n)}"
        if n not in units:
            raise ScenarioError(f"{what}: unknown parameter (known: {', '.join(units)})")
        if not isinstance(e, _Pairs):
            raise ScenarioError(f"{what}: expected an object, got {_show(e)}")
        for k, _ in e:
            if k not in _PF_ENTRY:
                raise ScenarioError(f"{what}.{_text(k)}: unknown key")
        ent = dict(e)
        for k in ("value", "unit", "source"):
            if k not in ent:
                raise ScenarioError(f"{what}.{k}: required key is missing")
        x = ent["value"]
        if not _is_num(x):
            raise ScenarioError(f"{what}.value: expected a number, got {_show(x)}")
        _check_range(SCHEMA_BY_PATH[f"plant.{n}"], float(x), f"{what}.value")
        if ent["unit"] != units[n]:
            raise ScenarioError(f'{what}.unit: expected "{units[n]}", got {_show(ent["unit"])}')
        if not isinstance(ent["source"], str):
            raise ScenarioError(f"{what}.source: expected a string, got {_show(ent['source'])}")
        if not ent["source"]:
            raise ScenarioError(f"{what}.source: must not be empty")
        if "std_error" in ent:
            if not _is_num(ent["std_error"]):
                raise ScenarioError(f"{what}.std_error: expected a number, got {_show(ent['std_error'])}")
            _check_range(_STD_ERROR, float(ent["std_error"]), f"{what}.std_error")
            std[n] = float(ent["std_error"])
        if "doc" in ent and not isinstance(ent["doc"], str):
            raise ScenarioError(f"{what}.doc: expected a string, got {_show(ent['doc'])}")
        values[n] = params.Param(float(x), units[n], ent["source"])
    for n in units:
        if n not in values:
            raise ScenarioError(f"{pre}: parameters.{n}: missing (a parameter file gives every parameter)")
    kpp, kpy, kyp, kyy = (values[n].value for n in ("K_pp", "K_py", "K_yp", "K_yy"))
    det = kpp * kyy - kpy * kyp
    if not det != 0.0:
        raise ScenarioError(f"{pre}: det K = K_pp K_yy - K_py K_yp must not be 0 (the input path inverts K)")
    ref = params.PARAMETER_SETS[set_name]
    det_set = ref["K_pp"].value * ref["K_yy"].value - ref["K_py"].value * ref["K_yp"].value
    if (det > 0.0) != (det_set > 0.0):
        raise ScenarioError(f"{pre}: det K = {det!r} has the sign opposite to parameter set {set_name}'s "
                            f"({det_set!r}): check which motor each K belongs to")
    return ParameterFile(path, top.get("name", ""), values, std)


def load(path: str | Path) -> dict[str, Any]:
    """Read and validate a scenario file.

    Parameters
    ----------
    path : str or Path
        JSON file.

    Returns
    -------
    dict
        See :func:`validate`.

    Raises
    ------
    ScenarioError
        Any :func:`read_json` or :func:`validate` error.
    """
    return validate(read_json(path), os.fspath(path))


def _read_text(src: str) -> str:
    """The file checks of :func:`read_json`: readable, at most :data:`MAX_FILE_BYTES`, UTF-8."""
    try:
        with open(src, "rb") as f:
            data = f.read(MAX_FILE_BYTES + 1)
    except OSError as e:
        raise ScenarioError(f"{src}: cannot read: {e.strerror}") from None
    if len(data) > MAX_FILE_BYTES:
        raise ScenarioError(f"{src}: cannot read: larger than {MAX_FILE_BYTES} bytes")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        raise ScenarioError(f"{src}: not UTF-8 text") from None


def _read_pairs(src: str) -> Any:
    """A file's document with objects as member lists (:class:`_Pairs`), after the JSON checks."""
    text = _read_text(src)
    doc, problem = _parse(text)
    if problem is not None:
        pos, why = problem
        line, col = _line_col(text, pos)
        raise ScenarioError(f"{src}: invalid JSON at line {line} column {col}: {why}")
    return doc


def read_json(path: str | Path) -> Any:
    """Read a scenario file's JSON strictly, as the C reader does.

    Checks, in this order (harness/src/scenario.c and json_reader.c make the
    same ones, with the same messages): the file readable and at most
    :data:`MAX_FILE_BYTES` bytes (``<file>: cannot read: ...``); UTF-8
    (``<file>: not UTF-8 text``); JSON syntax as Python's ``json`` reads it,
    with arrays/objects nested at most :data:`MAX_DEPTH` deep (the first error
    in file order); then NaN/Infinity, an escaped NUL or a lone surrogate
    escape (the first in file order) -- all as ``<file>: invalid JSON at line
    L column C: <reason>`` (lines end at LF, CRLF or CR; columns count
    characters); then a name given twice in the top object or in an object
    directly in it (``<path>: duplicate key``, the first in file order).

    Parameters
    ----------
    path : str or Path
        JSON file.

    Returns
    -------
    Any
        The parsed document, objects as dicts, every number as a float.
    """
    src = os.fspath(path)
    return _parse_text(_read_text(src), src)


def _parse_text(text: str, src: str) -> Any:
    """The JSON checks of :func:`read_json` on decoded text (``src`` names it in messages)."""
    doc, problem = _parse(text)
    if problem is not None:
        pos, why = problem
        line, col = _line_col(text, pos)
        raise ScenarioError(f"{src}: invalid JSON at line {line} column {col}: {why}")
    _check_duplicates(doc)
    return _plain(doc)


class _Pairs(list):  # type: ignore[type-arg]
    """An object's members in file order, duplicates kept (object_pairs_hook)."""


def _constant(name: str) -> float:
    return math.nan  # reported by _soft_problem, with its position


# json's own reasons, where they end in a position word ("... at"), without it.
_REASONS = {
    "Unterminated string starting at": "Unterminated string",
    "Invalid control character at": "Invalid control character",
    "Unexpected UTF-8 BOM (decode using utf-8-sig)": "Unexpected UTF-8 BOM",
}
_DEPTH_TOKENS = re.compile(r'"[^"\\]*(?:\\.[^"\\]*)*"?|[\[\]{}]', re.S)
_SOFT_TOKENS = re.compile(r'"[^"\\]*(?:\\.[^"\\]*)*"|NaN|-?Infinity', re.S)
_ESCAPE = re.compile(r"\\(?:u([0-9a-fA-F]{4})|.)", re.S)


def _parse(text: str) -> tuple[Any, tuple[int, str] | None]:
    """The document, or None and (position, reason) of the first problem."""
    deep = _too_deep(text)
    try:
        # Parsing only the text before a level too deep, json never recurses more
        # than MAX_DEPTH levels and still finds any syntax error before that level;
        # the prefix then ends with "Expecting value" unless the bracket is itself
        # misplaced (where a ':' or ',' or a name is expected), a syntax error.
        doc = json.loads(text if deep < 0 else text[:deep], object_pairs_hook=_Pairs, parse_int=float,
                         parse_constant=_constant)
    except json.JSONDecodeError as e:
        if deep < 0 or e.pos < deep or e.msg != "Expecting value":
            return None, _reason(e)
    if deep >= 0:
        return None, (deep, f"Nested deeper than {MAX_DEPTH} levels")
    return doc, _soft_problem(text)


def _reason(e: json.JSONDecodeError) -> tuple[int, str]:
    """Position and reason of a json error; a trailing comma reported at the comma (as json >= 3.13 does)."""
    pos, doc = e.pos, e.doc
    closing = doc[pos:pos + 1]
    if (e.msg, closing) in (("Expecting value", "]"), ("Expecting property name enclosed in double quotes", "}")):
        comma = len(doc[:pos].rstrip(" \t\n\r")) - 1
        if comma >= 0 and doc[comma] == ",":
            return comma, "Illegal trailing comma before end of " + ("array" if closing == "]" else "object")
    return pos, _REASONS.get(e.msg, e.msg)


def _too_deep(text: str) -> int:
    """Offset of the bracket that opens level MAX_DEPTH + 1, or -1.

    Exact wherever the text before it is valid JSON so far (elsewhere json
    reports an earlier error anyway).
    """
    depth = 0
    for m in _DEPTH_TOKENS.finditer(text):
        c = m.group()[0]
        if c in "[{":
            depth += 1
            if depth > MAX_DEPTH:
                return m.start()
        elif c in "]}":
            depth -= 1
    return -1


def _soft_problem(text: str) -> tuple[int, str] | None:
    """The first NaN/Infinity, escaped NUL or lone surrogate escape of valid JSON text."""
    for m in _SOFT_TOKENS.finditer(text):
        tok = m.group()
        if tok[0] != '"':
            return m.start(), f"{tok} is not valid JSON"
        if "\\u" not in tok:
            continue
        esc = [(e.start(), int(e.group(1), 16) if e.group(1) else -1, e.end()) for e in _ESCAPE.finditer(tok)]
        i = 0
        while i < len(esc):
            at, u, end = esc[i]
            i += 1
            if 0xD800 <= u <= 0xDBFF and i < len(esc) and esc[i][0] == end and 0xDC00 <= esc[i][1] <= 0xDFFF:
                i += 1  # a surrogate pair
            elif u == 0:
                return m.start() + at, "NUL character (\\u0000) in a string"
            elif 0xD800 <= u <= 0xDFFF:
                return m.start() + at, "Lone surrogate escape (\\ud800 to \\udfff) in a string"
    return None


def _line_col(text: str, pos: int) -> tuple[int, int]:
    """Line and character column (from 1) of offset pos; a line ends at LF, CRLF or CR."""
    head = text[:pos]
    line = 1 + head.count("\n") + head.count("\r") - head.count("\r\n")
    return line, pos - max(head.rfind("\n"), head.rfind("\r"))


def _check_duplicates(doc: Any) -> None:
    """A name given twice in the top object or in an object directly in it (the first in file order)."""
    if not isinstance(doc, _Pairs):
        return
    seen: set[str] = set()
    for k, v in doc:
        if k in seen:
            raise ScenarioError(f"{_text(k)}: duplicate key")
        seen.add(k)
        if isinstance(v, _Pairs):
            inner: set[str] = set()
            for k2, _ in v:
                if k2 in inner:
                    raise ScenarioError(f"{_text(k)}.{_text(k2)}: duplicate key")
                inner.add(k2)


def _plain(x: Any) -> Any:
    if isinstance(x, _Pairs):
        return {k: _plain(v) for k, v in x}
    if isinstance(x, list):
        return [_plain(v) for v in x]
    return x


@dataclass
class Vectors:
    """A validated scenario as the numeric vectors the generated C takes.

    Attributes
    ----------
    refp : ndarray, shape (6,)
        REFP (SI).
    pc : ndarray, shape (30,)
        PC.
    pp : ndarray, shape (14,)
        PP: the controller's model of the plant (and the plant, unless ``true_plant.*``).
    x0 : ndarray, shape (11,)
        Initial closed-loop state X(0) (SI).
    t_end, dt : float
        End time and step (s).
    values : dict
        The validated values (:func:`validate`).
    pp_true : ndarray, shape (14,), optional
        PP of the simulated plant (``true_plant.*`` over ``pp``); None: a copy of ``pp``.
    """

    refp: np.ndarray
    pc: np.ndarray
    pp: np.ndarray
    x0: np.ndarray
    t_end: float
    dt: float
    values: dict[str, Any] = field(default_factory=dict)
    pp_true: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.pp_true is None:
            self.pp_true = np.array(self.pp, dtype=float, copy=True)


#: Vectors a key's ``to`` may name, and what :func:`to_vectors` returns.
TARGETS: dict[str, signals.Vector] = {"REFP": signals.REFP, "PC": signals.PC, "PP": signals.PP, "X": signals.X,
                                      "PP_TRUE": signals.PP}

#: Degree units converted to radians on load (``x * (pi / 180)``, as ``math.radians``).
DEGREE_UNITS = ("deg", "deg/s")


def _n_elem(key: Key) -> int:
    """Number of numeric values a key has (0 for strings)."""
    if key.kind == "string":
        return 0
    if key.kind == "vector":
        return key.n
    if key.kind == "matrix":
        return key.n * key.n
    return 1


def _kv_names(key: Key) -> list[str]:
    stem = key.path.replace(".", "__")
    n = _n_elem(key)
    names = [stem] if n == 1 and key.kind not in ("vector", "matrix") else [f"{stem}_{i}" for i in range(n)]
    return ([f"{stem}__given"] if key.optional and n else []) + names


#: The numeric scenario values in one vector, one slot per element of every
#: non-string key (enum: index of the choice; bool: 0/1; an optional key: a
#: 0/1 "given" slot, then its value, 0 when absent), in schema order.
#: Both readers validate a file into this vector and then evaluate the
#: generated ``heli_scenario_vectors`` on it (:func:`to_vectors`).
KV = signals.Vector("KV", "scenario values (models/scenario.py SCHEMA order; enum = choice index)", tuple(
    signals.Entry(name, "1" if name.endswith("__given") else (k.unit or ("enum" if k.kind == "enum" else "1")),
                  k.path)
    for k in SCHEMA for name in _kv_names(k)))

#: First value slot in :data:`KV` of each key (-1 for strings), by dotted path.
KV_OFFSET: dict[str, int] = {}
#: The "given" slot of each optional key (-1 for the others).
KV_GIVEN: dict[str, int] = {}
_off = 0
for _k in SCHEMA:
    _given = _k.optional and _n_elem(_k) > 0
    KV_GIVEN[_k.path] = _off if _given else -1
    _off += int(_given)
    KV_OFFSET[_k.path] = _off if _n_elem(_k) else -1
    _off += _n_elem(_k)
del _off, _k, _given


def _check_targets() -> None:
    """Every ``to`` slot exists and no slot is written twice (at import: a model error)."""
    seen: dict[str, str] = {}
    for k in SCHEMA:
        if k.to and len(k.to) != _n_elem(k):
            raise ModelError(f"models/scenario.py: {k.path}: 'to' names {len(k.to)} slots for "
                                f"{_n_elem(k)} values")
        for slot in k.to:
            vec, _, name = slot.partition(".")
            if vec not in TARGETS:
                raise ModelError(f"models/scenario.py: {k.path}: to={slot!r}: vector must be one of "
                                    f"{', '.join(TARGETS)}")
            if name not in TARGETS[vec].names:
                raise ModelError(f"models/scenario.py: {k.path}: to={slot!r}: {vec} has no slot {name!r} "
                                    f"(slots: {', '.join(TARGETS[vec].names)})")
            if slot in seen:
                raise ModelError(f"models/scenario.py: {slot} is written by both {seen[slot]} and {k.path}")
            seen[slot] = k.path


_check_targets()


def kv_values(v: dict[str, Any]) -> np.ndarray:
    """Validated values as the :data:`KV` vector.

    Parameters
    ----------
    v : dict
        Output of :func:`validate`.

    Returns
    -------
    ndarray, shape (KV.size,)
        Numbers as float; enums as the index of the choice; bools as 0/1.
    """
    kv = np.zeros(KV.size)
    for k in SCHEMA:
        off, x = KV_OFFSET[k.path], v[k.path]
        if k.kind == "string":
            continue
        if k.optional:
            kv[KV_GIVEN[k.path]] = 0.0 if x is None else 1.0
            if x is None:
                continue
        if k.kind == "enum":
            kv[off] = k.choices.index(x)
        elif k.kind == "vector":
            kv[off:off + k.n] = x
        elif k.kind == "matrix":
            kv[off:off + k.n * k.n] = [e for row in x for e in row]
        else:
            kv[off] = float(x)
    return kv


def to_vectors(b: Backend, kv: Expr) -> dict[str, list[Expr]]:
    """The parameter vectors and X(0) of a scenario, from its :data:`KV` vector (symbolic).

    One definition of the conversion for both readers: generated to C as
    ``heli_scenario_vectors`` and evaluated by :func:`vectors` in Python.

    Parameters
    ----------
    b : Backend
        Symbolic backend.
    kv : Expr
        Scenario values, shape (KV.size,).

    Returns
    -------
    dict of str to list of Expr
        ``REFP``, ``PC``, ``PP`` (the controller's model), ``X`` (= X(0)) and ``PP_TRUE`` (the
        simulated plant: ``true_plant.<name>`` where given, else PP), each in its layout.
    """
    def val(path: str, i: int = 0) -> Expr:
        return kv[KV_OFFSET[path] + i]

    def choice_is(path: str, choice: str) -> Expr:
        return b.eq(val(path), SCHEMA_BY_PATH[path].choices.index(choice))

    out: dict[str, dict[str, Expr]] = {vec: {} for vec in TARGETS}
    # the parameter set: every plant parameter of the chosen set, then the amplifier limits
    sets = list(params.PARAMETER_SETS)
    for p in params.PLANT_PARAMS:
        e: Expr = params.PARAMETER_SETS[sets[-1]][p.name].value
        for name in reversed(sets[:-1]):
            e = b.if_else(choice_is("plant.parameter_set", name), params.PARAMETER_SETS[name][p.name].value, e)
        over = f"plant.{p.name}"
        if over in SCHEMA_BY_PATH:  # the scenario's own value, when it gives one
            e = b.if_else(b.eq(kv[KV_GIVEN[over]], 1), val(over), e)
        out["PP"][p.name] = e
    out["PP"]["V_max_p"] = params.RIG["V_max_p"].value
    out["PP"]["V_max_y"] = params.RIG["V_max_y"].value
    # keys with a slot
    for k in SCHEMA:
        for i, slot in enumerate(k.to):
            vec, _, name = slot.partition(".")
            x = val(k.path, i)
            out[vec][name] = x * (math.pi / 180.0) if k.unit in DEGREE_UNITS else x
    # the simulated plant: the model, with the true_plant.<name> the scenario gives
    for name in signals.PP.names:
        tru = f"true_plant.{name}"
        e = out["PP"][name]
        out["PP_TRUE"][name] = b.if_else(b.eq(kv[KV_GIVEN[tru]], 1), val(tru), e) if tru in SCHEMA_BY_PATH else e
    # initial estimates: zero, the nominal values of the controller's model, or given
    pp = signals.PP.pack(out["PP"])
    nominal = dict(zip(signals.EST.names, plant.nominal_estimates(pp), strict=True))
    given = [val("estimates.phi1", i) for i in range(3)] + [val("estimates.phi2", i) for i in range(2)]
    for i, name in enumerate(("phi1_0", "phi1_1", "phi1_2", "phi2_0", "phi2_1")):
        out["X"][name] = b.if_else(choice_is("estimates.phi0", "nominal"), nominal[name],
                                   b.if_else(choice_is("estimates.phi0", "given"), given[i], 0.0))
    for i, name in enumerate(("rho1", "rho2")):
        out["X"][name] = b.if_else(choice_is("estimates.rho0", "nominal"), nominal[name],
                                   val("estimates.rho", i))
    return {vec: TARGETS[vec].pack(vals) for vec, vals in out.items()}


@functools.cache
def _vectors_function() -> Any:
    import casadi as ca
    from heli_ptc.models.backend import CasadiBackend
    kv = ca.SX.sym("kv", KV.size)
    o = to_vectors(CasadiBackend, kv)
    return ca.Function("heli_scenario_vectors", [kv], [ca.vertcat(*o[v]) for v in TARGETS],
                       ["kv"], [v.lower() for v in TARGETS])


def vectors(v: dict[str, Any]) -> Vectors:
    """Convert validated scenario values to the C parameter vectors.

    Evaluates :func:`to_vectors` (the function the C reader runs, generated)
    on :func:`kv_values`.

    Parameters
    ----------
    v : dict
        Output of :func:`validate`.

    Returns
    -------
    Vectors
        The numeric vectors, SI units.
    """
    res = _vectors_function()(kv_values(v))
    refp, pc, pp, x0, pp_true = (np.array(r, dtype=float).ravel() for r in res)
    kpp, kpy, kyp, kyy = signals.PP.pick(pp, "K_pp", "K_py", "K_yp", "K_yy")
    if not kpp * kyy - kpy * kyp != 0.0:  # the plant's K after the overrides (as harness/src/scenario.c)
        raise ScenarioError("plant: det K = K_pp K_yy - K_py K_yp must not be 0 (the input path inverts K)")
    return Vectors(refp, pc, pp, x0, v["sim.t_end"], v["sim.dt"], v, pp_true)


def with_overrides(raw: Any, overrides: dict[str, Any], src: str = "overrides") -> Any:
    """A parsed scenario with dotted-path overrides applied, read again as the C reader reads a file.

    The document is written as JSON text and parsed by the same checks as a file (:func:`read_json`),
    so that an override the C reader would refuse in the written file (a lone surrogate, NaN) is
    refused here too, with the same message.

    Parameters
    ----------
    raw : Any
        The parsed scenario (:func:`read_json`).
    overrides : dict
        Value by dotted path (e.g. ``{"timing.ts": 9.0}``).
    src : str
        What messages call the text.

    Returns
    -------
    Any
        The new document.

    Raises
    ------
    ScenarioError
        An unknown key, a path through a value that is not an object, or any check of :func:`read_json`.
    """
    if not isinstance(raw, dict):
        raise ScenarioError("scenario: the top level must be a JSON object")
    doc = json.loads(json.dumps(raw))  # a copy
    for dotted, val in overrides.items():
        if dotted not in SCHEMA_BY_PATH:
            raise ScenarioError(f"{dotted}: unknown key")
        node = doc
        parts = dotted.split(".")
        for i, part in enumerate(parts[:-1]):
            node = node.setdefault(part, {})
            if not isinstance(node, dict):  # the message the readers give for such a file
                raise ScenarioError(f"{'.'.join(parts[:i + 1])}: expected an object, got {_show(node)}")
        node[parts[-1]] = val
    try:
        text = json.dumps(doc, allow_nan=True)
    except (TypeError, ValueError) as e:
        raise ScenarioError(f"{src}: cannot be written as JSON: {e}") from None
    return _parse_text(text, src)


def load_vectors(path: str | Path, overrides: dict[str, Any] | None = None) -> Vectors:
    """Load a scenario file, apply dotted-path overrides, validate, convert.

    Parameters
    ----------
    path : str or Path
        Scenario JSON file.
    overrides : dict, optional
        Value by dotted path (e.g. ``{"plant.parameter_set": "seed-table"}``),
        applied before validation.

    Returns
    -------
    Vectors
        The numeric vectors.
    """
    raw = read_json(path)
    if overrides:
        raw = with_overrides(raw, overrides)
    return vectors(validate(raw, os.fspath(path)))
