"""Ordered names of every signal vector: the one layout shared by C, CSV and plots.

Each :class:`Vector` becomes, in ``generated/heli_layout.h``, a size macro
``HELI_N<NAME>`` and one index macro ``HELI_<NAME>_<ENTRY>`` per slot. The
Python loader, the scenario reader and the CSV writer all take their indices
from here. Reordering a vector changes the layout hash, which the C harness
checks at build time.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from heli_ptc.models import params


@dataclass(frozen=True)
class Entry:
    """One slot of a signal vector.

    Parameters
    ----------
    name : str
        Identifier (C macro suffix, CSV column).
    unit : str
        SI unit, ``"1"`` for dimensionless, ``"enum"`` for a selector.
    doc : str
        One-line description.
    """

    name: str
    unit: str
    doc: str


@dataclass(frozen=True)
class Vector:
    """An ordered signal vector.

    Parameters
    ----------
    key : str
        Short upper-case key used in C macros (``Z`` -> ``HELI_NZ``).
    doc : str
        What the vector holds.
    entries : tuple of Entry
        The slots in order.
    """

    key: str
    doc: str
    entries: tuple[Entry, ...]

    @property
    def size(self) -> int:
        """Number of slots."""
        return len(self.entries)

    @property
    def names(self) -> list[str]:
        """Slot names in order."""
        return [e.name for e in self.entries]

    def index(self, name: str) -> int:
        """Index of a slot by name.

        Parameters
        ----------
        name : str
            Slot name.

        Returns
        -------
        int
            Zero-based index.
        """
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(f"{self.key}: no slot named {name!r}") from None

    def pick(self, vec: Any, *names: str) -> list[Any]:
        """Entries of a vector laid out as this one, by slot name.

        Parameters
        ----------
        vec : indexable
            A symbolic or numeric vector of this layout, shape (size,).
        *names : str
            Slot names.

        Returns
        -------
        list
            ``[vec[index(n)] for n in names]``.
        """
        return [vec[self.index(n)] for n in names]

    def unpack(self, vec: Any) -> list[Any]:
        """Every entry of ``vec`` in slot order, after checking its length.

        Parameters
        ----------
        vec : indexable
            A vector of this layout, shape (size,).

        Returns
        -------
        list
            ``[vec[0], ..., vec[size - 1]]``.
        """
        n = vec.numel() if hasattr(vec, "numel") else len(vec)
        if n != self.size:
            raise ValueError(f"{self.key}: expected {self.size} entries ({', '.join(self.names)}), got {n}")
        return [vec[i] for i in range(n)]

    def pack(self, values: dict[str, Any]) -> list[Any]:
        """A list in slot order from values by slot name.

        Parameters
        ----------
        values : dict of str to Any
            One value per slot; a missing or an unknown name is an error.

        Returns
        -------
        list
            Values in slot order, length ``size``.
        """
        missing = [n for n in self.names if n not in values]
        extra = [n for n in values if n not in self.names]
        if missing or extra:
            what = []
            if missing:
                what.append(f"no value for {', '.join(missing)}")
            if extra:
                what.append(f"{', '.join(extra)} not a slot (slots: {', '.join(self.names)})")
            raise KeyError(f"{self.key}: {'; '.join(what)}")
        return [values[n] for n in self.names]


def _v(key: str, doc: str, *rows: tuple[str, str, str]) -> Vector:
    return Vector(key, doc, tuple(Entry(*r) for r in rows))


Z = _v(
    "Z", "plant state z of (5.12)",
    ("theta", "rad", "pitch angle z1 (0 = level, positive nose up)"),
    ("theta_dot", "rad/s", "pitch rate z2"),
    ("psi", "rad", "yaw angle z3"),
    ("psi_dot", "rad/s", "yaw rate z4"),
)

EST = _v(
    "EST", "adaptive estimates: Phi1_hat (3), Phi2_hat (2), rho1_hat, rho2_hat",
    ("phi1_0", "1/s", "estimate of B_p/(J_p+m l^2)"),
    ("phi1_1", "1/s^2", "estimate of m g l/(J_p+m l^2)"),
    ("phi1_2", "1", "estimate of m l^2/(J_p+m l^2)"),
    ("phi2_0", "1/s", "estimate of B_y/J_y"),
    ("phi2_1", "1", "estimate of 2 m l^2/J_y"),
    ("rho1", "kg m^2", "estimate of rho1 = 1/b_p = J_p + m l^2"),
    ("rho2", "kg m^2", "estimate of rho2 = 1/b_y = J_y"),
)

REF = _v(
    "REF", "reference signals and their time derivatives",
    ("zd1", "rad", "pitch reference z_d1"),
    ("zd1_dot", "rad/s", "d/dt z_d1"),
    ("zd1_ddot", "rad/s^2", "d2/dt2 z_d1"),
    ("zd3", "rad", "yaw reference z_d3"),
    ("zd3_dot", "rad/s", "d/dt z_d3"),
    ("zd3_ddot", "rad/s^2", "d2/dt2 z_d3"),
)

REFP = _v(
    "REFP", "reference parameters: z_d = amp sin(2 pi freq t) + off per axis",
    ("amp_p", "rad", "pitch reference amplitude"),
    ("freq_p", "Hz", "pitch reference frequency"),
    ("off_p", "rad", "pitch reference offset"),
    ("amp_y", "rad", "yaw reference amplitude"),
    ("freq_y", "Hz", "yaw reference frequency"),
    ("off_y", "rad", "yaw reference offset"),
)

PSI_KINDS: tuple[str, ...] = ("tp_over", "inverse", "power")
"""psi(t, tp) family: tp/(tp-t), 1/(tp-t), (tp/(tp-t))^m (index = psi_kind)."""

INPUT_PATHS: tuple[str, ...] = ("torque", "tanh_volts", "u_volts")
"""Readings of the (5.11) input path (index = input_path).

torque
    u are torques (5.14)-(5.15); V = K^-1 [h_p(u_p), h_y(u_y)] (default).
tanh_volts
    u are torques; V = q tanh(K^-1 u / q), the tanh applied to volts.
u_volts
    u read as volts; V = [h_p(u_p), h_y(u_y)].
"""

YAW_INERTIA_MODELS: tuple[str, ...] = ("seed", "lagrangian")
"""Yaw inertia of the plant: J_y alone as in (5.10), or J_y + m l^2 cos^2(theta)."""

PC = _v(
    "PC", "controller parameters (runtime, not baked into the C)",
    ("gamma1", "1", "gain of sigma1 (5.20)"),
    ("gamma2", "1", "gain of x2 in u_p (5.23)"),
    ("gamma3", "1", "gain of sigma2 (5.21)"),
    ("gamma4", "1", "gain of x4 in u_y (5.24)"),
    ("a1", "1", "a1* of (5.23)"),
    ("a2", "1", "a2* of (5.24)"),
    *((f"xi1_{i}{j}", "1", f"Xi_1[{i},{j}] adaptive gain (5.25)") for i in range(3) for j in range(3)),
    *((f"xi2_{i}{j}", "1", f"Xi_2[{i},{j}] adaptive gain (5.26)") for i in range(2) for j in range(2)),
    ("ups1", "1", "Upsilon_1 of (5.27)"),
    ("ups2", "1", "Upsilon_2 of (5.28)"),
    ("q1", "rad/s", "bound of h_1(sigma1)"),
    ("qp", "N m", "bound of h_p(u_p)"),
    ("q2", "rad/s", "bound of h_2(sigma2)"),
    ("qy", "N m", "bound of h_y(u_y)"),
    ("tp", "s", "prescribed time t_p"),
    ("ts", "s", "freeze time t_s < t_p: psi held at psi(t_s) for t >= t_s"),
    ("psi_kind", "enum", "psi family: 0 tp/(tp-t), 1 1/(tp-t), 2 (tp/(tp-t))^m"),
    ("psi_m", "1", "exponent m of psi_kind 2"),
    ("input_path", "enum", "0 torque (default), 1 tanh_volts, 2 u_volts"),
)

PP = Vector(
    "PP", "plant parameters (models/params.py PLANT_PARAMS), amplifier limits, plant options",
    tuple(Entry(p.name, p.unit, p.doc) for p in params.PLANT_PARAMS) + (
        Entry("V_max_p", "V", "pitch amplifier limit"),
        Entry("V_max_y", "V", "yaw amplifier limit"),
        Entry("yaw_inertia", "enum", "0 J_y as in (5.10), 1 J_y + m l^2 cos^2(theta)"),
    ),
)

U = _v(
    "U", "controller output",
    ("u_p", "N m", "u_p of (5.23), before h_p"),
    ("u_y", "N m", "u_y of (5.24), before h_y"),
)

HU = _v(
    "HU", "constrained controller output",
    ("hu_p", "N m", "h_p(u_p) = qp tanh(u_p/qp)"),
    ("hu_y", "N m", "h_y(u_y) = qy tanh(u_y/qy)"),
)

V = _v(
    "V", "motor voltages",
    ("V_p", "V", "pitch motor voltage"),
    ("V_y", "V", "yaw motor voltage"),
)

DIAG = _v(
    "DIAG", "controller diagnostics",
    ("x1", "rad", "x1 = z1 - z_d1 (5.16)"),
    ("x2", "rad/s", "x2 = z2 - h1 - dz_d1 (5.17)"),
    ("x3", "rad", "x3 = z3 - z_d3 (5.18)"),
    ("x4", "rad/s", "x4 = z4 - h2 - dz_d3 (5.19)"),
    ("sigma1", "rad/s", "virtual control (5.20)"),
    ("sigma2", "rad/s", "virtual control (5.21)"),
    ("h1", "rad/s", "h_1(sigma1)"),
    ("h2", "rad/s", "h_2(sigma2)"),
    ("h1_dot", "rad/s^2", "d/dt h_1(sigma1), by symbolic differentiation"),
    ("h2_dot", "rad/s^2", "d/dt h_2(sigma2), by symbolic differentiation"),
    ("psi_t", "1/s or 1", "prescribed-time function psi(t, tp) (frozen after ts)"),
    ("psi_t_dot", "", "d/dt psi(t, tp) (0 after ts)"),
    ("ubar_p", "rad/s^2", "u_bar_p of (5.23)"),
    ("ubar_y", "rad/s^2", "u_bar_y of (5.24)"),
)

X = Vector("X", "closed-loop state: z (4) then estimates (7)", Z.entries + EST.entries)

S = Vector("S", "sampled-loop state (models/sampled.py): X then the velocity filter states",
           X.entries + (Entry("filt_p_s1", "rad/s", "pitch velocity filter state s1"),
                        Entry("filt_p_s2", "rad/s", "pitch velocity filter state s2"),
                        Entry("filt_y_s1", "rad/s", "yaw velocity filter state s1"),
                        Entry("filt_y_s2", "rad/s", "yaw velocity filter state s2")))

FC = _v(
    "FC", "velocity filter coefficients (Tustin, transposed direct form II, b1 = 0)",
    ("b0", "1/s", "numerator coefficient b0"),
    ("b2", "1/s", "numerator coefficient b2 = -b0"),
    ("a1", "1", "denominator coefficient a1"),
    ("a2", "1", "denominator coefficient a2"),
)

XH = Vector("XH", "state estimator (models/estimator.py): the plant state z, then an acceleration disturbance per axis",
            Z.entries + (Entry("d_p", "rad/s^2", "pitch acceleration disturbance (random walk)"),
                         Entry("d_y", "rad/s^2", "yaw acceleration disturbance (random walk)")))

YM = _v(
    "YM", "measured angles (encoders)",
    ("theta", "rad", "pitch angle from the pitch encoder"),
    ("psi", "rad", "yaw angle from the yaw encoder"),
)

#: Prefix of the estimator's slots in :data:`SK` (its names repeat those of Z).
SK_PREFIX = "kf_"

SK = Vector("SK", "sampled-loop state with the Kalman estimator (models/sampled.py step_kalman): X then the "
            "estimator's prior XH", X.entries + tuple(
                Entry(f"{SK_PREFIX}{e.name}", e.unit, f"estimator prior: {e.doc}") for e in XH.entries))

KL = Vector("KL", "estimator gain L[state, measured] (models/estimator.py correct)", tuple(
    Entry(f"{s.name}_by_{m.name}", f"({s.unit})/({m.unit})", f"gain from the {m.name} innovation to {s.name}")
    for s in XH.entries for m in YM.entries))

#: Prefix of the held volts' slots in :data:`SD` and :data:`SKD` (their names repeat those of V).
HELD_PREFIX = "held_"

#: The held volts of a one-sample computation delay (``rig.delay_samples = 1``): what the plant sees over
#: [t_k, t_{k+1}], the clipped volts the law computed at t_{k-1} (0 V before the first).
_HELD = tuple(Entry(f"{HELD_PREFIX}{e.name}", e.unit, f"held over the period (computed one sample before): {e.doc}")
              for e in V.entries)

SD = Vector("SD", "sampled-loop state with a one-sample delay (models/sampled.py step_delayed): S then the held "
            "volts", S.entries + _HELD)

SKD = Vector("SKD", "sampled-loop state with the Kalman estimator and a one-sample delay (models/sampled.py "
             "step_kalman_delayed): SK then the held volts", SK.entries + _HELD)

ALL: tuple[Vector, ...] = (Z, EST, REF, REFP, PC, PP, U, HU, V, DIAG, X, S, FC, XH, YM, KL, SK, SD, SKD)

#: Where each CSV column comes from: a port of the row's sources (``t``; ``x`` = X(t_k), the state the
#: law saw and the estimates it used; ``r`` = the reference; ``u``, ``hu``, ``v_cmd``, ``v``, ``diag`` =
#: the outputs of the control law) and the slot in that port's layout.
CSV_SOURCES: dict[str, Vector | None] = {"t": None, "x": X, "r": REF, "u": U, "hu": HU, "v_cmd": V, "v": V,
                                         "diag": DIAG}

#: The trajectory CSV (C simulator, rig log, Python reference), SI units: (column, source, slot).
#: Row k holds X(t_k) and the controller evaluated at (t_k, X(t_k)) with the reference at t_k.
CSV: tuple[tuple[str, str, str], ...] = (
    (("t", "t", ""),) + tuple((n, "x", n) for n in Z.names) + (("theta_ref", "r", "zd1"), ("psi_ref", "r", "zd3"))
    + tuple((n, "diag", n) for n in DIAG.names) + tuple((n, "u", n) for n in U.names)
    + tuple((n, "hu", n) for n in HU.names) + tuple((f"V_cmd_{n[2:]}", "v_cmd", n) for n in V.names)
    + tuple((n, "v", n) for n in V.names) + tuple((n, "x", n) for n in EST.names)
)

#: Column names of :data:`CSV`.
CSV_COLUMNS: tuple[str, ...] = tuple(c[0] for c in CSV)


def csv_row(sources: dict[str, Any]) -> list[Any]:
    """One CSV row from its sources (symbolic or numeric).

    Parameters
    ----------
    sources : dict of str to Any
        ``t`` (scalar) and one vector per other key of :data:`CSV_SOURCES`.

    Returns
    -------
    list
        The row in :data:`CSV_COLUMNS` order.
    """
    row = []
    for _, src, slot in CSV:
        vec = CSV_SOURCES[src]
        row.append(sources[src] if vec is None else sources[src][vec.index(slot)])
    return row
