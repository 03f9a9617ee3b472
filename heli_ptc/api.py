"""The Python API for notebooks and scripts: scenarios, simulations, the compiled law, limits, references.

Everything here is a thin, typed layer over the existing paths of the toolchain, so that a
result of the API is the result of the tool it names:

* :class:`Scenario` -- an immutable, validated scenario (the reader of
  :mod:`heli_ptc.models.scenario`: ``read_json``, ``with_overrides``, ``validate``, ``vectors``).
* :func:`simulate` -- a closed-loop run as a :class:`SimulationResult`: ``mode="continuous"``
  in this process through ``libheli_simulate.so`` (:func:`heli_ptc.tools.sim_api.simulate`),
  ``"sampled"`` and ``"rig"`` through the ``heli_sim`` program (see :func:`simulate`).
* :func:`law`, :func:`plant_rhs`, :func:`closed_loop_rhs` and :func:`compiled` -- the generated C
  (:class:`heli_ptc.codegen.loader.GeneratedLib`) on arrays of points, with named outputs
  (:class:`Outputs`); one shared library object, safe to call from several threads.
* :func:`limit` -- what a sample rate carries (``heli_sim --limit``, in this process) as a
  :class:`LimitResult`.
* :func:`reference` -- the CasADi reference trajectories (:mod:`heli_ptc.tools.reference`) as a
  :class:`SimulationResult`.

Names, units and the column layout of every trajectory come from :data:`heli_ptc.models.signals.CSV`
(the table the C simulator writes); the layout of every port of the compiled functions from
:mod:`heli_ptc.codegen.exports`. Conventions follow python-control: time first, then state, then
inputs and parameters (``law(t, z, refp, est, pc, pp)``), SI units throughout, results with
``.t``, ``.x``, ``.to_pandas()`` and ``.plot()``.

Examples
--------
>>> from heli_ptc import api                                                 # doctest: +SKIP
>>> sc = api.Scenario.bundled("paper").with_({"sim.t_end": 2.0})              # doctest: +SKIP
>>> res = api.simulate(sc)                                                    # doctest: +SKIP
>>> res["theta"].shape, res.units["theta"]                                    # doctest: +SKIP
((2001,), 'rad')
"""

from __future__ import annotations

import json
import math
import subprocess
import tempfile
import threading
import time
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from heli_ptc import ROOT
from heli_ptc.models import scenario as _sc
from heli_ptc.models import signals
from heli_ptc.models.scenario import ScenarioError, Vectors

if TYPE_CHECKING:  # imported lazily at run time: pandas and matplotlib are only needed by to_pandas/plot
    import pandas as pd
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = [
    "MODES", "SENSINGS", "REFERENCES", "Scenario", "ScenarioError", "SimulationError", "SimulationResult",
    "Outputs", "CompiledFunction", "LimitResult", "simulate", "law", "plant_rhs", "closed_loop_rhs",
    "compiled", "limit", "reference",
]

#: Simulation modes of :func:`simulate` (those of ``heli_sim --mode``).
MODES: tuple[str, ...] = ("continuous", "sampled", "rig")

#: Sensing models of :func:`limit` (``heli_sim --sensing``).
SENSINGS: tuple[str, ...] = ("filter", "ideal", "kalman")

#: Reference trajectories of :func:`reference` (:mod:`heli_ptc.tools.reference`).
REFERENCES: tuple[str, ...] = ("casadi", "stiff")

_LOCK = threading.Lock()  # guards the process-wide builds and caches below (library, heli_sim, functions)


class SimulationError(RuntimeError):
    """A simulation failed at run time (the C simulator's message), or ``heli_sim`` refused to run.

    Attributes
    ----------
    returncode : int or None
        Exit status of ``heli_sim`` (1 run-time failure, 2 refused input) when it ran as a program.
    """

    def __init__(self, message: str, returncode: int | None = None) -> None:
        super().__init__(message)
        self.returncode = returncode


# ---------------------------------------------------------------- checks --

def _check_real(name: str, value: object, *, positive: bool = False) -> float:
    """``value`` as a finite float (positive if asked), or an error naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"{name}: expected a real number, got {type(value).__name__} {value!r}")
    x = float(value)
    if not math.isfinite(x):
        raise ValueError(f"{name}: must be finite, got {x!r}")
    if positive and not x > 0.0:
        raise ValueError(f"{name}: must be > 0, got {x!r}")
    return x


def _check_int(name: str, value: object, lo: int) -> int:
    """``value`` as an int >= ``lo``, or an error naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"{name}: expected an integer, got {type(value).__name__} {value!r}")
    if int(value) < lo:
        raise ValueError(f"{name}: must be >= {lo}, got {int(value)}")
    return int(value)


def _check_choice(name: str, value: object, choices: Sequence[str]) -> str:
    """``value`` if it is one of ``choices``, or an error naming ``name``."""
    if not isinstance(value, str) or value not in choices:
        raise ValueError(f"{name}: expected one of {', '.join(map(repr, choices))}, got {value!r}")
    return value


def _check_scenario(value: object) -> Scenario:
    if not isinstance(value, Scenario):
        raise TypeError(f"scenario: expected a heli_ptc.api.Scenario (Scenario.load(path)), "
                        f"got {type(value).__name__}")
    return value


def _frozen(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


# -------------------------------------------------------------- scenario --

def _dotted(overrides: Mapping[str, Any] | None, kw: Mapping[str, Any]) -> dict[str, Any]:
    """Dotted-path overrides from a mapping and from keywords (``timing__ts`` is ``timing.ts``)."""
    out: dict[str, Any] = {}
    if overrides is not None:
        if not isinstance(overrides, Mapping):
            raise TypeError(f"overrides: expected a dict of dotted keys, got {type(overrides).__name__}")
        for k, v in overrides.items():
            if not isinstance(k, str):
                raise TypeError(f"overrides: keys must be dotted key strings such as 'timing.ts', got {k!r}")
            out[k] = v
    for k, v in kw.items():
        out[k.replace("__", ".")] = v
    return out


def _plain_json(value: Any) -> Any:
    """Override values as JSON values (NumPy scalars and arrays to Python numbers and lists)."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, (list, tuple)):
        return [_plain_json(v) for v in value]
    return value


@dataclass(frozen=True, eq=False)
class Scenario:
    """An immutable, validated scenario.

    Made by :meth:`load`, :meth:`bundled` or :meth:`from_dict`, and changed only by
    :meth:`with_`, which returns a new scenario. Every scenario has passed the reader of
    :mod:`heli_ptc.models.scenario` (the rules the C reader applies to the same file), so a
    bad file or override raises :class:`ScenarioError` at once, its message naming the key.

    Attributes
    ----------
    path : Path or None
        The file it was loaded from (kept through :meth:`with_`); None for :meth:`from_dict`.
    overrides : Mapping of str to Any
        The dotted-path overrides applied on top of the file, in order (read-only).
    values : Mapping of str to Any
        The validated value of every schema key by dotted path, defaults filled in, SI where the
        schema converts (read-only).
    vectors : Vectors
        The numeric vectors the generated C takes: ``refp`` (6,), ``pc`` (30,), ``pp`` (14,),
        ``x0`` (11,) (read-only arrays), ``t_end`` and ``dt`` (s).
    z0, est0 : ndarray, shapes (4,) and (7,)
        The plant state and the estimates of ``x0``, by slot name.
    """

    _text: str = field(repr=False)
    path: Path | None = None
    overrides: Mapping[str, Any] = field(default_factory=dict)
    values: Mapping[str, Any] = field(init=False, repr=False)
    vectors: Vectors = field(init=False, repr=False)

    def __post_init__(self) -> None:
        raw = json.loads(self._text)
        vals = _sc.validate(raw)
        vec = _sc.vectors(vals)
        for name in ("refp", "pc", "pp", "x0"):
            setattr(vec, name, _frozen(np.ascontiguousarray(getattr(vec, name), dtype=np.float64)))
        vec.values = MappingProxyType(dict(vals))  # type: ignore[assignment]
        object.__setattr__(self, "overrides", MappingProxyType(dict(self.overrides)))
        object.__setattr__(self, "values", vec.values)
        object.__setattr__(self, "vectors", vec)

    # ------------------------------------------------------------ making

    @classmethod
    def load(cls, path: str | Path) -> Scenario:
        """Read and validate a scenario file.

        Parameters
        ----------
        path : str or Path
            A scenario JSON file (schema ``heli-scenario/1``, README "The scenario format").

        Returns
        -------
        Scenario
            The validated scenario.

        Raises
        ------
        TypeError
            ``path`` is not a str or Path.
        ScenarioError
            The file is unreadable or invalid (the message names the key, or the file and line).
        """
        if not isinstance(path, (str, Path)):
            raise TypeError(f"path: expected a str or Path, got {type(path).__name__}")
        p = Path(path)
        raw = _sc.read_json(p)
        return cls(json.dumps(raw), p.resolve(), {})

    @classmethod
    def bundled(cls, name: str) -> Scenario:
        """A scenario shipped with the toolchain (``scenarios/<name>.json``), e.g. ``"paper"``.

        Parameters
        ----------
        name : str
            File stem: one of :meth:`bundled_names`.

        Returns
        -------
        Scenario
            The validated scenario.

        Raises
        ------
        ValueError
            No such bundled scenario (the message lists them).
        """
        names = cls.bundled_names()
        _check_choice("name", name, names)
        return cls.load(ROOT / "scenarios" / f"{name}.json")

    @staticmethod
    def bundled_names() -> tuple[str, ...]:
        """Stems of the bundled scenarios.

        Returns
        -------
        tuple of str
            Sorted names usable with :meth:`bundled`.
        """
        return tuple(sorted(p.stem for p in (ROOT / "scenarios").glob("*.json")))

    @classmethod
    def from_dict(cls, doc: Mapping[str, Any]) -> Scenario:
        """A scenario from a nested dict of the file's form (as :meth:`to_dict` returns it).

        Parameters
        ----------
        doc : Mapping
            Sections as nested objects (``{"timing": {"tp": 10.0, ...}, ...}``).

        Returns
        -------
        Scenario
            The validated scenario (``path`` None).

        Raises
        ------
        ScenarioError
            Invalid document, or one that the file readers would refuse as JSON text.
        """
        if not isinstance(doc, Mapping):
            raise TypeError(f"doc: expected a dict of the scenario file's form, got {type(doc).__name__}")
        raw = _sc.with_overrides(dict(doc), {}, src="doc")  # the same JSON text checks as a file
        return cls(json.dumps(raw), None, {})

    def with_(self, overrides: Mapping[str, Any] | None = None, /, **keys: Any) -> Scenario:
        """A new scenario with some keys changed (this one is unchanged).

        Parameters
        ----------
        overrides : Mapping of str to Any, optional
            Value by dotted key, e.g. ``{"timing.ts": 9.5, "plant.parameter_set": "seed-table"}``
            (values as in the file: degrees where the key says ``_deg``).
        **keys : Any
            The same as keywords, ``__`` standing for the dot: ``timing__ts=9.5``.
            Applied after ``overrides``.

        Returns
        -------
        Scenario
            Validated, with :attr:`overrides` extended and :attr:`path` kept.

        Raises
        ------
        TypeError
            ``overrides`` is not a mapping of strings.
        ScenarioError
            An unknown key or an invalid value; the message starts with the key.
        """
        new = _dotted(overrides, keys)
        new = {k: _plain_json(v) for k, v in new.items()}
        raw = _sc.with_overrides(json.loads(self._text), new)
        return Scenario(json.dumps(raw), self.path, {**self.overrides, **new})

    # ------------------------------------------------------------ reading

    @property
    def z0(self) -> np.ndarray:
        """The plant part of X(0) (layout :data:`heli_ptc.models.signals.Z`), shape (4,), SI."""
        return _frozen(self.vectors.x0[[signals.X.index(n) for n in signals.Z.names]])

    @property
    def est0(self) -> np.ndarray:
        """The estimates of X(0) (layout :data:`heli_ptc.models.signals.EST`), shape (7,)."""
        return _frozen(self.vectors.x0[[signals.X.index(n) for n in signals.EST.names]])

    def to_dict(self) -> dict[str, Any]:
        """The scenario document in the file's nested form (a fresh copy).

        Returns
        -------
        dict
            Sections as nested dicts; writing it as JSON gives a file equal to this scenario.
        """
        return json.loads(self._text)

    def to_json(self) -> str:
        """The scenario document as JSON text (indented).

        Returns
        -------
        str
            Text the Python and C readers accept, ending in a newline.
        """
        return json.dumps(self.to_dict(), indent=2) + "\n"

    def write(self, path: str | Path) -> Path:
        """Write the scenario as a JSON file (for ``heli_sim``, ``heli_rig`` or the CLI).

        Parameters
        ----------
        path : str or Path
            The file to write.

        Returns
        -------
        Path
            ``path``.
        """
        if not isinstance(path, (str, Path)):
            raise TypeError(f"path: expected a str or Path, got {type(path).__name__}")
        p = Path(path)
        p.write_text(self.to_json(), encoding="utf-8")
        return p

    def __eq__(self, other: object) -> bool:
        """Equal when the documents are equal (key order aside); ``path`` and ``overrides`` are provenance."""
        if not isinstance(other, Scenario):
            return NotImplemented
        return self._key() == other._key()

    def __hash__(self) -> int:
        return hash(self._key())

    def _key(self) -> str:
        return json.dumps(json.loads(self._text), sort_keys=True)

    def __repr__(self) -> str:
        src = self.path.name if self.path is not None else "<dict>"
        extra = f", overrides={dict(self.overrides)!r}" if self.overrides else ""
        return f"Scenario({src!r}{extra})"


# ---------------------------------------------------------------- labels --

def _unit_of(vec: signals.Vector | None, slot: str) -> str:
    return "s" if vec is None else vec.entries[vec.index(slot)].unit


#: Unit of every column of the trajectory table (models/signals.py CSV).
_CSV_UNITS: dict[str, str] = {col: _unit_of(signals.CSV_SOURCES[src], slot) for col, src, slot in signals.CSV}
_MEAS = "_meas"


def _column_unit(name: str) -> str:
    """Unit of a trajectory column; rig mode's ``<z slot>_meas`` has its slot's unit, other extras ''."""
    if name in _CSV_UNITS:
        return _CSV_UNITS[name]
    if name.endswith(_MEAS) and name[:-len(_MEAS)] in signals.Z.names:
        return _unit_of(signals.Z, name[:-len(_MEAS)])
    return ""


#: Default panels of :meth:`SimulationResult.plot`: tracking per axis, then the motor voltages.
DEFAULT_PLOT: tuple[tuple[str, ...], ...] = (("theta", "theta_ref"), ("psi", "psi_ref"), ("V_p", "V_y"))


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """A closed-loop trajectory with named, unit-labelled signals.

    Row k holds X(t_k) and the controller evaluated at (t_k, X(t_k)) with the reference at t_k:
    the columns of :data:`heli_ptc.models.signals.CSV_COLUMNS`, in that order (rig mode adds the
    measured state ``<slot>_meas`` and the raw rig values after them, as ``heli_sim`` writes them).

    Attributes
    ----------
    mode : str
        ``continuous``, ``sampled``, ``rig``, or ``reference:casadi`` / ``reference:stiff``.
    scenario : Scenario
        The scenario that ran (with the run's ``sim.*`` overrides applied).
    columns : tuple of str
        Signal names, in column order.
    data : ndarray, shape (M, len(columns))
        The table, SI units (read-only).
    units : Mapping of str to str
        Unit of every column (``"1"`` dimensionless, ``"enum"`` a selector, ``""`` unknown).
    stats : Mapping of str to float
        Integrator counts (continuous: ``steps``, ``rejected``, ``failed``, ``rhs_evals``,
        ``jac_evals``, ``lu``, ``h_min``, ``h_max``, ``min_pivot``, ``events``, ``clip_evals``,
        ``max_overshoot`` (:func:`heli_ptc.tools.sim_api.simulate`); every mode: ``rows``, ``wall_s``).
    log : str
        What ``heli_sim`` printed on standard error (sampled and rig modes; notes, rig stops).
    """

    mode: str
    scenario: Scenario
    columns: tuple[str, ...]
    data: np.ndarray = field(repr=False)
    units: Mapping[str, str] = field(repr=False)
    stats: Mapping[str, float] = field(default_factory=dict, repr=False)
    log: str = field(default="", repr=False)

    def __post_init__(self) -> None:
        if self.data.ndim != 2 or self.data.shape[1] != len(self.columns):
            raise ValueError(f"data: expected shape (M, {len(self.columns)}), got {self.data.shape}")
        _frozen(self.data)
        object.__setattr__(self, "units", MappingProxyType(dict(self.units)))
        object.__setattr__(self, "stats", MappingProxyType(dict(self.stats)))
        object.__setattr__(self, "_index", {c: i for i, c in enumerate(self.columns)})

    @property
    def t(self) -> np.ndarray:
        """Times t_k, s, shape (M,)."""
        return self["t"]

    @property
    def x(self) -> np.ndarray:
        """Closed-loop state X(t_k) (layout :data:`heli_ptc.models.signals.X`), shape (M, 11).

        In rig mode the true plant state of the simulated rig, not the measured one.
        """
        idx = [self._index[n] for n in signals.X.names]  # type: ignore[attr-defined]
        return self.data[:, idx]

    def __getitem__(self, name: str) -> np.ndarray:
        """One signal by name, shape (M,), e.g. ``res["theta"]`` (a read-only view)."""
        try:
            return self.data[:, self._index[name]]  # type: ignore[attr-defined]
        except (KeyError, TypeError):
            raise KeyError(f"signal {name!r}: not a column of this result (columns: {', '.join(self.columns)})") \
                from None

    def __contains__(self, name: object) -> bool:
        return name in self._index  # type: ignore[attr-defined]

    def __len__(self) -> int:
        return self.data.shape[0]

    def __repr__(self) -> str:
        t = self.data[:, 0]
        span = f"t = {t[0]:g}..{t[-1]:g} s" if len(t) else "empty"
        return f"<SimulationResult {self.mode}: {len(self)} rows x {len(self.columns)} signals, {span}>"

    def to_pandas(self) -> pd.DataFrame:
        """The table as a pandas DataFrame, one column per signal, indexed by time.

        Returns
        -------
        pandas.DataFrame
            Shape (M, len(columns) - 1) with index ``t`` (s); ``df.attrs["units"]`` maps every column
            (and ``t``) to its unit, ``df.attrs["mode"]`` is :attr:`mode`.
        """
        import pandas as pd

        df = pd.DataFrame(np.array(self.data[:, 1:]), columns=list(self.columns[1:]),
                          index=pd.Index(np.array(self.data[:, 0]), name="t"))
        df.attrs["units"] = dict(self.units)
        df.attrs["mode"] = self.mode
        return df

    def plot(self, *panels: str | Sequence[str], ax: Axes | Sequence[Axes] | None = None) -> tuple[Figure, list[Axes]]:
        """Plot signals against time, one panel per group.

        Works without a display: a new figure is a :class:`matplotlib.figure.Figure` made without
        pyplot (no GUI backend, no global state); in a notebook it shows as the cell's output.

        Parameters
        ----------
        *panels : str or sequence of str
            One entry per panel: a signal name or several names sharing the panel. Default
            :data:`DEFAULT_PLOT` (pitch and its reference, yaw and its reference, the voltages).
        ax : Axes or sequence or array of Axes, optional
            Draw into these (one per panel, e.g. from ``plt.subplots(n)``) instead of a new figure.

        Returns
        -------
        fig : matplotlib.figure.Figure
            The figure.
        axes : list of matplotlib.axes.Axes
            One per panel, y labelled with the unit.

        Raises
        ------
        KeyError
            A name that is not a column (the message lists the columns).
        ValueError
            ``ax`` does not have one axes per panel.
        """
        groups = [(p,) if isinstance(p, str) else tuple(p) for p in (panels or DEFAULT_PLOT)]
        for g in groups:
            if not g:
                raise ValueError("panels: an empty panel")
            for name in g:
                if not isinstance(name, str) or name not in self:
                    self[name]  # raises the KeyError that lists the columns
        if ax is None:
            from matplotlib.figure import Figure

            fig = Figure(figsize=(8.0, 2.2 * len(groups)), layout="constrained")
            axes = list(np.atleast_1d(fig.subplots(len(groups), 1, sharex=True, squeeze=False)[:, 0]))
        else:
            axes = list(np.ravel(ax)) if isinstance(ax, (Sequence, np.ndarray)) else [ax]  # plt.subplots arrays too
            if len(axes) != len(groups):
                raise ValueError(f"ax: expected {len(groups)} axes (one per panel), got {len(axes)}")
            fig = axes[0].figure
        t = self.t
        for a, g in zip(axes, groups, strict=True):
            for name in g:
                a.plot(t, self[name], label=name)
            units = sorted({self.units[n] for n in g})
            a.set_ylabel(", ".join(u or "?" for u in units))
            a.legend(loc="best", fontsize="small")
            a.grid(True, alpha=0.3)
        axes[-1].set_xlabel("t (s)")
        return fig, axes


def _table(sources: Mapping[str, np.ndarray]) -> np.ndarray:
    """The :data:`signals.CSV` table from its sources at M points: ``t`` (M,), each port (M, size)."""
    cols = []
    for _, src, slot in signals.CSV:
        vec = signals.CSV_SOURCES[src]
        cols.append(sources[src] if vec is None else sources[src][:, vec.index(slot)])
    return np.column_stack(cols) if cols else np.empty((0, 0))


def _rows(vec: Vectors, t: np.ndarray, x: np.ndarray) -> np.ndarray:
    """The table at (t_k, X_k): the reference and the law through the generated C, at every row."""
    nz = signals.Z.size
    lib = _generated()
    (r,) = lib.heli_reference(t, vec.refp)
    u, hu, v_cmd, v, _est_dot, diag = lib.heli_ctrl_step(t, x[:, :nz], r, x[:, nz:], vec.pc, vec.pp)
    return _table({"t": t, "x": x, "r": r, "u": u, "hu": hu, "v_cmd": v_cmd, "v": v, "diag": diag})


# -------------------------------------------------------------- simulate --

def _run_overrides(scenario: Scenario, mode: str, t_end: float | None, dt: float | None, decimate: int | None,
                   integrator: str | None, rtol: float | None, atol: float | None) -> Scenario:
    """The scenario with the run's arguments as its ``sim.*`` keys (validated by the reader)."""
    o: dict[str, Any] = {}
    if t_end is not None:
        o["sim.t_end"] = _check_real("t_end", t_end, positive=True)
    if dt is not None:
        o["sim.dt"] = _check_real("dt", dt, positive=True)
    if decimate is not None:
        o["sim.decimate"] = _check_int("decimate", decimate, 1)
    if integrator is not None:
        o["sim.integrator"] = _check_choice("integrator", integrator, _sc.SCHEMA_BY_PATH["sim.integrator"].choices)
    if rtol is not None:
        o["sim.rtol"] = _check_real("rtol", rtol, positive=True)
    if atol is not None:
        o["sim.atol"] = _check_real("atol", atol, positive=True)
    if mode in _sc.SCHEMA_BY_PATH["sim.mode"].choices and mode != scenario.values["sim.mode"]:
        o["sim.mode"] = mode
    if not o:
        return scenario
    names = {"sim.t_end": "t_end", "sim.dt": "dt", "sim.decimate": "decimate", "sim.integrator": "integrator",
             "sim.rtol": "rtol", "sim.atol": "atol", "sim.mode": "mode"}
    try:
        return scenario.with_(o)
    except ScenarioError as e:  # name the argument as well as the key
        key = str(e).split(":", 1)[0]
        raise ScenarioError(f"{names.get(key, key)} ({e})") from None


def simulate(scenario: Scenario, mode: str | None = None, *, t_end: float | None = None, dt: float | None = None,
             decimate: int | None = None, integrator: str | None = None, rtol: float | None = None,
             atol: float | None = None, x0: ArrayLike | None = None, h0: float = 0.0, h_max: float = 0.0,
             max_steps: int = 0, noise_counts: float = 0.0, delay: int | None = None, seed: int = 1,
             allow_unsafe_gain: bool = False) -> SimulationResult:
    """Simulate the closed loop of a scenario.

    ``mode="continuous"`` runs in this process: the C simulator core ``libheli_simulate.so``
    (:func:`heli_ptc.tools.sim_api.simulate`, the continuous mode of ``heli_sim``, bit for bit),
    then the reference and the law through the generated C at every row for the other columns.
    Thread-safe: concurrent calls share no mutable state.

    ``mode="sampled"`` and ``mode="rig"`` run the ``heli_sim`` program (equivalence build) on the
    scenario written to a temporary directory and read its CSV back (``%.17g``: exact). This is a
    documented limitation: their loops live in ``harness/src/sim_main.c`` and are not yet a library,
    so these modes cost a process start and a CSV round trip (about 730 bytes a row) and report
    ``heli_sim``'s exit status in :class:`SimulationError`.

    Parameters
    ----------
    scenario : Scenario
        What to simulate.
    mode : {"continuous", "sampled", "rig"}, optional
        Default: the scenario's ``sim.mode``. sampled: the law at ``rig.sample_rate_hz`` with
        the volts held over plant RK4 sub-steps of ``sim.dt``. rig: the rig's own per-period code
        (encoder counts, velocity filter or estimator, SAFETY checks, write path) against the rig's
        sim plant; refuses a ``timing.ts`` the sample rate does not carry (``SimulationError``
        with ``returncode`` 2) unless ``allow_unsafe_gain``.
    t_end, dt : float, optional
        ``sim.t_end`` and ``sim.dt`` of this run (s).
    decimate : int, optional
        ``sim.decimate``: a row every ``decimate``-th step (sampled, rig: sample) and the last.
    integrator : {"rk4", "rodas5p"}, optional
        Continuous mode: ``sim.integrator``.
    rtol, atol : float, optional
        ``sim.rtol``, ``sim.atol`` (rodas5p).
    x0 : array_like, shape (11,), optional
        Continuous mode: initial closed-loop state X(0) instead of the scenario's (finite).
    h0, h_max : float
        Continuous rodas5p: first and largest step, s (0: automatic, none).
    max_steps : int
        Continuous rodas5p: cap on attempted steps (0: the C default).
    noise_counts : float
        Rig mode: sigma of seeded Gaussian encoder noise, counts (0: none).
    delay : {0, 1}, optional
        Rig mode: 1 = one-sample computation delay, 0 = none (``heli_sim --delay``, which wins over the
        scenario's ``rig.delay_samples``); default: the scenario's ``rig.delay_samples``.
    seed : int
        Rig mode: noise seed (>= 0).
    allow_unsafe_gain : bool
        Rig mode: run even if the sample rate does not carry the held psi.

    Returns
    -------
    SimulationResult
        The table of :data:`heli_ptc.models.signals.CSV` (rig mode: plus its extra columns).

    Raises
    ------
    TypeError, ValueError
        An argument of the wrong type, shape or value (the message names it).
    ScenarioError
        An argument the scenario's rules refuse (e.g. ``dt`` > ``t_end``; names argument and key).
    SimulationError
        The run failed (non-finite state, step size underflow) or ``heli_sim`` refused.
    """
    scenario = _check_scenario(scenario)
    mode = _check_choice("mode", scenario.values["sim.mode"] if mode is None else mode, MODES)
    run = _run_overrides(scenario, mode, t_end, dt, decimate, integrator, rtol, atol)
    extra = _rig_flags(mode, noise_counts, delay, seed, allow_unsafe_gain)
    if mode == "continuous":
        return _continuous(run, x0, h0, h_max, max_steps)
    if x0 is not None:
        raise ValueError(f"x0: only for mode='continuous' (mode {mode!r} starts from the scenario's initial.* keys)")
    if (h0, h_max, max_steps) != (0.0, 0.0, 0):
        raise ValueError("h0, h_max, max_steps: rodas5p options, only for mode='continuous'")
    return _heli_sim(run, mode, extra)


def _rig_flags(mode: str, noise_counts: float, delay: int | None, seed: int, allow_unsafe_gain: bool) -> list[str]:
    """The rig-mode options as heli_sim flags (checked); outside rig mode they must keep their defaults."""
    if mode != "rig":
        for name, given in (("noise_counts", noise_counts != 0.0), ("delay", delay not in (None, 0)),
                            ("seed", seed != 1),
                            ("allow_unsafe_gain", allow_unsafe_gain is not False)):
            if given:
                raise ValueError(f"{name}: a rig-mode option, not for mode={mode!r}")
        return []
    noise = _check_real("noise_counts", noise_counts)
    if noise < 0.0:
        raise ValueError(f"noise_counts: must be >= 0, got {noise!r}")
    if delay is not None and _check_int("delay", delay, 0) not in (0, 1):
        raise ValueError(f"delay: must be 0 or 1, got {delay!r}")
    if not isinstance(allow_unsafe_gain, bool):
        raise TypeError(f"allow_unsafe_gain: expected a bool, got {type(allow_unsafe_gain).__name__}")
    flags = ["--noise-counts", repr(noise), "--seed", str(_check_int("seed", seed, 0))]
    flags += [] if delay is None else ["--delay", str(int(delay))]  # None: the scenario's rig.delay_samples
    return flags + (["--allow-unsafe-gain"] if allow_unsafe_gain else [])


def _continuous(run: Scenario, x0: ArrayLike | None, h0: float, h_max: float, max_steps: int) -> SimulationResult:
    from heli_ptc.tools import sim_api

    x = None
    if x0 is not None:
        x = np.asarray(x0)
        if x.dtype.kind not in "fiu":
            raise TypeError(f"x0: expected real numbers, got an array of dtype {x.dtype}")
        if x.shape != (signals.X.size,):
            raise ValueError(f"x0: expected shape ({signals.X.size},) (layout X: {', '.join(signals.X.names)}), "
                             f"got {x.shape}")
        if not np.isfinite(x).all():
            raise ValueError(f"x0: must be finite, got {x.tolist()}")
    h0 = _check_real("h0", h0)
    h_max = _check_real("h_max", h_max)
    max_steps = _check_int("max_steps", max_steps, 0)
    w0 = time.perf_counter()
    try:
        r = sim_api.simulate(run.vectors, x0=x, h0=h0, h_max=h_max, max_steps=max_steps)
    except sim_api.SimulationError as e:
        raise SimulationError(str(e)) from None
    data = _rows(run.vectors, r.t, r.x)
    stats = {**r.stats, "rows": float(len(r.t)), "wall_s": time.perf_counter() - w0}
    return SimulationResult("continuous", run, signals.CSV_COLUMNS, data,
                            {c: _column_unit(c) for c in signals.CSV_COLUMNS}, stats)


_HELI_SIM: list[Path] = []


def _heli_sim_path() -> Path:
    """``heli_sim`` of the equivalence build: built (or checked up to date) once per process, as the library."""
    from heli_ptc.tools import harness

    with _LOCK:
        if not _HELI_SIM:
            _HELI_SIM.append(harness.sim_path("equiv"))
        return _HELI_SIM[0]


def _heli_sim(run: Scenario, mode: str, extra: list[str]) -> SimulationResult:
    exe = _heli_sim_path()
    with tempfile.TemporaryDirectory(prefix="heli_api_") as td:
        scen = run.write(Path(td) / "scenario.json")
        csv = Path(td) / "sim.csv"
        w0 = time.perf_counter()
        p = subprocess.run([str(exe), str(scen), "-o", str(csv), "--mode", mode, *extra],
                           capture_output=True, text=True)
        wall = time.perf_counter() - w0
        if p.returncode != 0:
            raise SimulationError(f"heli_sim --mode {mode} exited {p.returncode}: "
                                  f"{p.stderr.strip() or p.stdout.strip()}", p.returncode)
        with csv.open(encoding="utf-8") as f:
            header = tuple(f.readline().strip().split(","))
            data = np.loadtxt(f, delimiter=",", ndmin=2)
    if data.size == 0:
        data = np.empty((0, len(header)))
    return SimulationResult(mode, run, header, data, {c: _column_unit(c) for c in header},
                            {"rows": float(data.shape[0]), "wall_s": wall}, p.stderr)


# ------------------------------------------------------- compiled functions --

_LIB: Any = None


def _generated() -> Any:
    """The one :class:`GeneratedLib` of this process (compiled on first use, under a lock)."""
    global _LIB
    with _LOCK:
        if _LIB is None:
            from heli_ptc.codegen.loader import GeneratedLib

            _LIB = GeneratedLib()
        return _LIB


def _layout(key: str) -> signals.Vector | None:
    return next((v for v in signals.ALL if v.key == key), None)


@dataclass(frozen=True, eq=False)
class Outputs(Mapping[str, np.ndarray]):
    """Named outputs of a compiled function: a read-only mapping of port name to array.

    ``out["u"]`` is a port, shape ``(size,)`` at one point or ``(n, size)`` at n points;
    ``out["u.u_p"]`` (or ``out["u_p"]`` when that slot name is unique among the ports) one slot of
    it, shape ``()`` or ``(n,)``. Ports are also attributes (``out.u``).

    Attributes
    ----------
    function : str
        The generated function (C symbol).
    ports : Mapping of str to ndarray
        Output arrays by port name, in the export's order.
    layouts : Mapping of str to Vector or None
        The :mod:`heli_ptc.models.signals` layout of each port (None for a scalar port).
    """

    function: str
    ports: Mapping[str, np.ndarray]
    layouts: Mapping[str, signals.Vector | None] = field(repr=False)

    def __getitem__(self, name: str) -> np.ndarray:
        if name in self.ports:
            return self.ports[name]
        port, _, slot = name.rpartition(".")
        hits = [(p, v) for p, v in self.layouts.items() if v is not None and (not port or p == port)
                and slot in v.names]
        if len(hits) == 1:
            p, v = hits[0]
            return self.ports[p][..., v.index(slot)]
        if len(hits) > 1:
            raise KeyError(f"{name!r}: slot of several ports ({', '.join(p for p, _ in hits)}); "
                           f"say which, e.g. {hits[0][0] + '.' + slot!r}")
        raise KeyError(f"{name!r}: not an output of {self.function} (ports: {', '.join(self.ports)}; "
                       "a slot as 'port.slot')")

    def __getattr__(self, name: str) -> np.ndarray:
        ports = self.__dict__.get("ports")
        if ports is not None and name in ports:
            return ports[name]
        raise AttributeError(name)

    def __iter__(self) -> Iterator[str]:
        return iter(self.ports)

    def __len__(self) -> int:
        return len(self.ports)

    def __repr__(self) -> str:
        return f"<Outputs of {self.function}: " + ", ".join(f"{k} {v.shape}" for k, v in self.ports.items()) + ">"

    def to_pandas(self) -> pd.DataFrame:
        """One column per slot (``port.slot``), one row per point.

        Returns
        -------
        pandas.DataFrame
            Shape (n, total size) (one row for a one-point call); ``df.attrs["units"]`` maps
            every column to its unit.
        """
        import pandas as pd

        cols: dict[str, np.ndarray] = {}
        units: dict[str, str] = {}
        for p, a in self.ports.items():
            v = self.layouts[p]
            a2 = np.atleast_2d(a)
            names = v.names if v is not None else [str(i) for i in range(a2.shape[1])]
            for i, s in enumerate(names):
                cols[f"{p}.{s}"] = a2[:, i]
                units[f"{p}.{s}"] = v.entries[i].unit if v is not None else ""
        df = pd.DataFrame(cols)
        df.attrs["units"] = units
        return df


class CompiledFunction:
    """One generated C function on arrays, with named outputs.

    Backed by :class:`heli_ptc.codegen.loader.CFunction` of the process's one compiled library:
    arguments are checked there (real numbers; the port's shape ``(k,)`` for one point or
    ``(n, k)`` for n points, scalar ports ``()`` or ``(n,)``; finite), with messages naming the
    function and the argument; point i of an n-point call is bit for bit the one-point call.

    Thread-safe: every call evaluates in buffers of its own (the wrapper keeps no per-object
    input, output or work arrays), so one object may be used by several threads at once.

    Parameters
    ----------
    name : str
        The export (C symbol), e.g. ``"heli_ctrl_step"``.
    """

    def __init__(self, name: str) -> None:
        lib = _generated()
        _check_choice("name", name, tuple(lib.functions))
        self._f = lib.functions[name]
        self.name = name
        self.export = self._f.export
        self.inputs: tuple[str, ...] = tuple(p.name for p in self.export.inputs)
        self.outputs: tuple[str, ...] = tuple(p.name for p in self.export.outputs)
        self._layouts = {p.name: _layout(p.layout) if p.size > 1 else None for p in self.export.outputs}

    def __repr__(self) -> str:
        return f"<CompiledFunction {self.name}({', '.join(self.inputs)}) -> ({', '.join(self.outputs)})>"

    def __call__(self, *args: ArrayLike, **kwargs: ArrayLike) -> Outputs:
        """Evaluate at one point or at n points.

        Parameters
        ----------
        *args, **kwargs : float or array_like
            The inputs in :attr:`inputs` order, by position or by name.

        Returns
        -------
        Outputs
            Every output port, shape ``(size,)`` or ``(n, size)`` (scalar ports too).

        Raises
        ------
        TypeError
            A missing, repeated or unknown argument, or one that is not real numbers.
        ValueError
            A shape that fits neither one point nor n points, different n, a non-finite value.
        """
        if len(args) > len(self.inputs):
            raise TypeError(f"{self.name}: takes {len(self.inputs)} arguments ({', '.join(self.inputs)}), "
                            f"got {len(args)}")
        bound = dict(zip(self.inputs, args, strict=False))
        for k, v in kwargs.items():
            if k not in self.inputs:
                raise TypeError(f"{self.name}: unknown argument {k!r} (arguments: {', '.join(self.inputs)})")
            if k in bound:
                raise TypeError(f"{self.name}: argument {k!r} given twice")
            bound[k] = v
        missing = [n for n in self.inputs if n not in bound]
        if missing:
            raise TypeError(f"{self.name}: missing argument(s) {', '.join(map(repr, missing))}")
        outs = self._f(*(bound[n] for n in self.inputs))
        return Outputs(self.name, MappingProxyType(dict(zip(self.outputs, outs, strict=True))),
                       MappingProxyType(self._layouts))


_FUNCS: dict[str, CompiledFunction] = {}


def compiled(name: str) -> CompiledFunction:
    """A generated function by name, on arrays (one shared object per name).

    Parameters
    ----------
    name : str
        An export of :mod:`heli_ptc.codegen.exports`, e.g. ``"heli_ctrl_step"``,
        ``"heli_plant_rk4"``, ``"heli_sampled_step"``.

    Returns
    -------
    CompiledFunction
        Callable on one point or n points; thread-safe.

    Raises
    ------
    ValueError
        No such export (the message lists them).
    """
    f = _FUNCS.get(name)
    if f is None:
        f = CompiledFunction(name)
        with _LOCK:
            f = _FUNCS.setdefault(name, f)
    return f


def law(t: ArrayLike, z: ArrayLike, refp: ArrayLike, est: ArrayLike, pc: ArrayLike, pp: ArrayLike) -> Outputs:
    """The control law (5.16)-(5.28) and the (5.11) input path, from the generated C.

    The reference r = z_d(t) and its derivatives come from ``heli_reference(t, refp)``, then
    ``heli_ctrl_step(t, z, r, est, pc, pp)``. Any argument may carry a leading axis of n points;
    the others are held at every point (e.g. n states with one ``pc`` and ``pp``).

    Parameters
    ----------
    t : float or array_like, shape () or (n,)
        Time, s.
    z : array_like, shape (4,) or (n, 4)
        Plant state (layout :data:`heli_ptc.models.signals.Z`).
    refp : array_like, shape (6,) or (n, 6)
        Reference parameters (``Scenario.vectors.refp``).
    est : array_like, shape (7,) or (n, 7)
        Adaptive estimates (layout EST; :attr:`Scenario.est0` at t = 0).
    pc : array_like, shape (30,) or (n, 30)
        Controller parameters (``Scenario.vectors.pc``).
    pp : array_like, shape (14,) or (n, 14)
        Plant parameters (``Scenario.vectors.pp``).

    Returns
    -------
    Outputs
        ``r`` (REF), ``u`` (U, N m), ``hu`` (HU), ``v_cmd`` and ``v`` (V, volts before and after
        the amplifier clip), ``est_dot`` (d/dt EST), ``diag`` (DIAG); each ``(size,)`` or
        ``(n, size)``.

    Raises
    ------
    TypeError, ValueError
        A bad argument (the message names it: dtype, shape, finiteness).
    """
    r = compiled("heli_reference")(t, refp)["r"]
    out = compiled("heli_ctrl_step")(t, z, r, est, pc, pp)
    layouts = {"r": signals.REF, **out.layouts}
    return Outputs("heli_ctrl_step", MappingProxyType({"r": r, **out.ports}), MappingProxyType(layouts))


def plant_rhs(z: ArrayLike, v: ArrayLike, pp: ArrayLike) -> Outputs:
    """The plant's right-hand side dz/dt = f(z, V) (5.9)-(5.10), from the generated C.

    Parameters
    ----------
    z : array_like, shape (4,) or (n, 4)
        Plant state (layout :data:`heli_ptc.models.signals.Z`).
    v : array_like, shape (2,) or (n, 2)
        Motor voltages (layout V), V.
    pp : array_like, shape (14,) or (n, 14)
        Plant parameters.

    Returns
    -------
    Outputs
        ``z_dot``, shape (4,) or (n, 4).
    """
    return compiled("heli_plant_rhs")(z, v, pp)


def closed_loop_rhs(t: ArrayLike, x: ArrayLike, refp: ArrayLike, pc: ArrayLike, pp: ArrayLike,
                    pp_true: ArrayLike | None = None) -> Outputs:
    """The continuous closed loop's right-hand side dX/dt, from the generated C.

    Parameters
    ----------
    t : float or array_like, shape () or (n,)
        Time, s.
    x : array_like, shape (11,) or (n, 11)
        Closed-loop state (layout :data:`heli_ptc.models.signals.X`).
    refp, pc, pp : array_like, shapes (6,), (30,), (14,) or with a leading n
        Reference, controller parameters and the controller's plant model.
    pp_true : array_like, shape (14,) or (n, 14), optional
        The simulated plant's parameters (a scenario's ``vectors.pp_true``,
        ``true_plant.*``); default ``pp`` (plant = model).

    Returns
    -------
    Outputs
        ``x_dot``, shape (11,) or (n, 11).
    """
    return compiled("heli_cl_rhs")(t, x, refp, pc, pp, pp if pp_true is None else pp_true)


# ----------------------------------------------------------------- limit --

@dataclass(frozen=True)
class LimitResult:
    """What a sample rate carries (``heli_sim --limit``, harness/src/limit.c).

    The latest freeze time t_s whose held psi(t_s) the sampled loop survives: the rig's start-up
    gain check.

    Attributes
    ----------
    rate_hz : float
        Sample rate, Hz.
    period : float
        Sample period T = 1 / rate_hz, s.
    sensing : str
        ``filter`` (encoder angles through the velocity filter) or ``ideal``.
    ts_max : float
        Latest carried t_s, s (0: not even t_s = 0).
    psi_max : float
        psi(ts_max), the largest held gain (unit of psi: 1 for ``tp_over`` and ``power``, 1/s for
        ``inverse``).
    ts_unstable : float
        Smallest t_s found not carried, s (inf: carried up to t_p (1 - 1e-6)).
    lyapunov_at : float
        Largest Lyapunov exponent of the fast part at ts_max, 1/s.
    runs : int
        Sampled-loop simulations of the bisection.
    wall_s : float
        Wall time of the search, s.
    """

    rate_hz: float
    period: float
    sensing: str
    ts_max: float
    psi_max: float
    ts_unstable: float
    lyapunov_at: float
    runs: int
    wall_s: float

    def to_dict(self) -> dict[str, Any]:
        """The fields by name.

        Returns
        -------
        dict of str to Any
            ``rate_hz``, ``period``, ``sensing``, ``ts_max``, ``psi_max``, ``ts_unstable``,
            ``lyapunov_at``, ``runs``, ``wall_s``.
        """
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


def limit(scenario: Scenario, rate_hz: float | None = None, sensing: str = "filter") -> LimitResult:
    """What a sample rate carries for a scenario: the C limit tool, in this process.

    ``heli_sim --limit`` as a library call (``heli_limit_json`` of libheli_simulate.so,
    harness/src/limit_api.c, through :func:`heli_ptc.tools.sim_api.limit`): the scenario read by
    the C reader, then the bisection of heli_limit.h, the code of the rig's start-up gain check;
    bounded by its sample and wall-time budget. Thread-safe.

    Parameters
    ----------
    scenario : Scenario
        Gains, plant, reference and t_p (its ``timing.ts`` is what is searched for); its
        ``rig.delay_samples`` is the computation delay analysed (1: the delayed map).
    rate_hz : float, optional
        Sample rate, Hz, as the scenario key ``rig.sample_rate_hz`` (its range); default the
        scenario's.
    sensing : {"filter", "ideal", "kalman"}
        Encoder angles through the velocity filter, the true state, or the encoder angles through the
        Kalman estimator (``rig.estimator = "kalman"``, its ``estimator.*`` keys).

    Returns
    -------
    LimitResult
        The bisection's result.

    Raises
    ------
    TypeError, ValueError
        A bad argument (named).
    ScenarioError
        ``rate_hz`` outside the range of ``rig.sample_rate_hz``.
    SimulationError
        The search failed (its budget exhausted).
    """
    from heli_ptc.tools import sim_api

    scenario = _check_scenario(scenario)
    if rate_hz is not None:
        rate = _check_real("rate_hz", rate_hz, positive=True)
        try:
            scenario = scenario.with_({"rig.sample_rate_hz": rate})
        except ScenarioError as e:
            raise ScenarioError(f"rate_hz ({e})") from None
    sensing = _check_choice("sensing", sensing, SENSINGS)
    w0 = time.perf_counter()
    try:
        d = sim_api.limit(scenario.to_json(), sensing)
    except sim_api.SimulationError as e:
        raise SimulationError(str(e)) from None
    wall = time.perf_counter() - w0
    return LimitResult(float(scenario.values["rig.sample_rate_hz"]), float(d["T"]), str(d["sensing"]),
                       float(d["ts_max"]), float(d["psi_max"]), float(d["ts_unstable"]), float(d["lyapunov_at"]),
                       int(d["runs"]), wall)


# ------------------------------------------------------------- reference --

def reference(scenario: Scenario, kind: str = "casadi", *, t_end: float | None = None, decimate: int | None = None,
              rtol: float = 1e-10, atol: float = 1e-12) -> SimulationResult:
    """A reference trajectory of the continuous closed loop, computed in CasADi (not the C).

    Parameters
    ----------
    scenario : Scenario
        What to integrate.
    kind : {"casadi", "stiff"}
        ``casadi``: ``heli_cl_rk4`` iterated in CasADi at ``sim.dt`` (expected bit for bit equal
        to :func:`simulate` with rk4, :func:`heli_ptc.tools.reference.casadi_trajectory`).
        ``stiff``: SciPy's Radau on ``heli_cl_rhs`` with the CasADi Jacobian, restarted at t_s and
        at amplifier-clip crossings (:func:`heli_ptc.tools.reference.stiff_trajectory`), on the
        same output rows.
    t_end : float, optional
        ``sim.t_end`` of this run, s.
    decimate : int, optional
        ``sim.decimate`` of this run: rows at every ``decimate``-th RK4 step and the last.
    rtol, atol : float
        ``stiff`` tolerances.

    Returns
    -------
    SimulationResult
        Mode ``reference:<kind>``, the :data:`heli_ptc.models.signals.CSV` table (the reference
        and the law at every row evaluated in CasADi); stats ``rows``, ``wall_s`` (stiff also
        ``nfev``, ``n_restarts``).
    """
    from heli_ptc.tools import reference as ref

    scenario = _check_scenario(scenario)
    kind = _check_choice("kind", kind, REFERENCES)
    run = _run_overrides(scenario, "continuous", t_end, None, decimate, None, None, None)
    vec = run.vectors
    w0 = time.perf_counter()
    stats: dict[str, float] = {}
    if kind == "casadi":
        data = ref.reference_rows(vec, decimate=run.values["sim.decimate"])
    else:
        rtol = _check_real("rtol", rtol, positive=True)
        atol = _check_real("atol", atol, positive=True)
        k = ref.rows_for_steps(ref.n_steps_of(vec), run.values["sim.decimate"])
        t = k.astype(float) * vec.dt
        st = ref.stiff_trajectory(vec, t, rtol=rtol, atol=atol)
        data = ref.diagnostics(vec, st.t, st.x)
        stats = {"nfev": float(st.nfev), "n_restarts": float(st.n_restarts)}
    stats.update(rows=float(data.shape[0]), wall_s=time.perf_counter() - w0)
    return SimulationResult(f"reference:{kind}", run, signals.CSV_COLUMNS, np.ascontiguousarray(data),
                            {c: _column_unit(c) for c in signals.CSV_COLUMNS}, stats)
