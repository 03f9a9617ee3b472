"""Physical parameter sets of the Quanser 2-DOF helicopter: every number once.

Each value carries its unit and its source. Two sets ship:

``quanser`` (default)
    The assignment of Quanser's own setup script for the 2 DOF Helicopter
    (``setup_heli_2d_configuration.m``) and its specification sheet.
``seed-table``
    The chapter's Table 5.1 exactly as printed. Its four thrust-torque
    constants are shifted by one row with respect to Quanser's assignment
    (K_pp <- 0.072, K_yy <- 0.0068, K_py <- 0.204), which makes det K negative
    and needs about 35 V on the pitch motor to hold the body level. It is kept
    so that the chapter's other possible reading can be reproduced.

The rig limits (amplifier voltages, cable gains, encoder resolutions) are in
:data:`RIG`. Nothing else in the repository may type one of these numbers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from heli_ptc.models import ModelError


@dataclass(frozen=True)
class Param:
    """One physical constant with unit and provenance.

    Parameters
    ----------
    value : float
        The value in SI units.
    unit : str
        The SI unit.
    source : str
        Where the number comes from.
    """

    value: float
    unit: str
    source: str


_QUANSER = "Quanser setup_heli_2d_configuration.m / 2-DOF Helicopter spec sheet"
_SEED = "seed chapter, Table 5.1 as printed"

@dataclass(frozen=True)
class PlantParam:
    """Definition of one plant parameter: its slot in the PP vector, unit and meaning.

    Parameters
    ----------
    name : str
        Identifier (PP slot, C macro suffix ``HELI_PP_<NAME>``).
    unit : str
        SI unit; every parameter set must give the value in this unit.
    doc : str
        One-line meaning.
    positive : bool
        Whether a physical value must be > 0 (inertias, dampings, masses);
        otherwise it must only be finite (e.g. cross-coupling constants).
    """

    name: str
    unit: str
    doc: str
    positive: bool = True


#: The plant parameters, in the order of the C parameter vector PP
#: (:data:`models.signals.PP` is built from this tuple; nothing else orders them).
#: To add one: add a row here and its value to every set of :data:`PARAMETER_SETS`.
PLANT_PARAMS: tuple[PlantParam, ...] = (
    PlantParam("J_p", "kg m^2", "pitch inertia about the pivot (without m l^2)"),
    PlantParam("J_y", "kg m^2", "yaw inertia"),
    PlantParam("B_p", "N m s/rad", "pitch viscous damping"),
    PlantParam("B_y", "N m s/rad", "yaw viscous damping"),
    PlantParam("K_pp", "N m/V", "pitch torque from pitch motor", positive=False),
    PlantParam("K_py", "N m/V", "pitch torque from yaw motor", positive=False),
    PlantParam("K_yp", "N m/V", "yaw torque from pitch motor", positive=False),
    PlantParam("K_yy", "N m/V", "yaw torque from yaw motor", positive=False),
    PlantParam("m_h", "kg", "moving mass"),
    PlantParam("l_cm", "m", "centre-of-mass distance from the pitch axis"),
    PlantParam("g", "m/s^2", "gravitational acceleration"),
)

#: Names of :data:`PLANT_PARAMS`, in order.
PLANT_PARAM_NAMES: tuple[str, ...] = tuple(p.name for p in PLANT_PARAMS)

PARAMETER_SETS: dict[str, dict[str, Param]] = {
    "quanser": {
        "J_p": Param(0.0384, "kg m^2", _QUANSER + " (J_eq_p)"),
        "J_y": Param(0.0432, "kg m^2", _QUANSER + " (J_eq_y)"),
        "B_p": Param(0.800, "N m s/rad", _QUANSER + " (B_p)"),
        "B_y": Param(0.318, "N m s/rad", _QUANSER + " (B_y)"),
        "K_pp": Param(0.204, "N m/V", _QUANSER + " (K_pp)"),
        "K_py": Param(0.0068, "N m/V", _QUANSER + " (K_py)"),
        "K_yp": Param(0.0219, "N m/V", _QUANSER + " (K_yp)"),
        "K_yy": Param(0.072, "N m/V", _QUANSER + " (K_yy)"),
        "m_h": Param(1.3872, "kg", _QUANSER + " (m_heli)"),
        "l_cm": Param(0.186, "m", _QUANSER + " (l_cm; 0.18567 computed)"),
        "g": Param(9.81, "m/s^2", "standard value used by Quanser and Table 5.1"),
    },
    "seed-table": {
        "J_p": Param(0.0384, "kg m^2", _SEED),
        "J_y": Param(0.0432, "kg m^2", _SEED),
        "B_p": Param(0.8, "N m s/rad", _SEED + " (unit printed as N/V)"),
        "B_y": Param(0.318, "N m s/rad", _SEED + " (unit printed as N/V)"),
        "K_pp": Param(0.072, "N m/V", _SEED + " (row shifted w.r.t. Quanser)"),
        "K_py": Param(0.204, "N m/V", _SEED + " (row shifted w.r.t. Quanser)"),
        "K_yp": Param(0.0219, "N m/V", _SEED),
        "K_yy": Param(0.0068, "N m/V", _SEED + " (row shifted w.r.t. Quanser)"),
        "m_h": Param(1.3872, "kg", _SEED),
        "l_cm": Param(0.1855, "m", _SEED),
        "g": Param(9.81, "m/s^2", _SEED),
    },
}

DEFAULT_PARAMETER_SET = "quanser"

#: The parameter file (``plant.parameter_file`` of a scenario; written by ``heli identify``): one JSON
#: object, read by both scenario readers (models/scenario.py read_parameter_file, harness/src/scenario.c)::
#:
#:     {"format": "heli-parameters/1", "name": "my rig, 2026-12",
#:      "parameters": {"J_p": {"value": 0.0391, "unit": "kg m^2", "source": "identified from rig.csv",
#:                             "std_error": 0.0002, "doc": "..."}, ... every name of PLANT_PARAMS once},
#:      "identification": {... anything: what heli identify measured; not read}}
#:
#: ``value`` (number, in the range of the scenario key ``plant.<name>``), ``unit`` (exactly the unit of
#: PLANT_PARAMS) and ``source`` (non-empty text) are required; ``std_error`` (number >= 0) and ``doc``
#: (text) are optional. det K of the file must be non-zero with the sign of the scenario's parameter set.
PARAMETER_FILE_FORMAT = "heli-parameters/1"
#: The members of a parameter file's top-level object, and of each parameter's object (in the order the
#: readers check them; required: format, name, parameters; value, unit, source). Both readers take
#: these names from here (C: the generated heli_scenario_schema.h, HELI_PF_*).
PARAMETER_FILE_TOP: tuple[str, ...] = ("format", "name", "parameters", "identification")
PARAMETER_FILE_ENTRY: tuple[str, ...] = ("value", "unit", "source", "std_error", "doc")


def check_sets() -> None:
    """Check every parameter set against :data:`PLANT_PARAMS` (run at import).

    Raises
    ------
    models.ModelError
        A set lacks a parameter or has an unknown one, a unit differs from the
        definition, or a value is not finite (or not > 0 where it must be);
        the message names models/params.py, the set and the parameter.
    """
    where = "models/params.py"
    defs = {p.name: p for p in PLANT_PARAMS}
    if len(defs) != len(PLANT_PARAMS):
        raise ModelError(f"{where}: PLANT_PARAMS names a parameter twice")
    for set_name, values in PARAMETER_SETS.items():
        missing = [n for n in defs if n not in values]
        if missing:
            raise ModelError(f"{where}: parameter set {set_name!r} has no value for {', '.join(missing)} "
                             "(every set must give every parameter of PLANT_PARAMS)")
        for name, prm in values.items():
            if name not in defs:
                raise ModelError(f"{where}: parameter set {set_name!r}: {name!r} is not in PLANT_PARAMS "
                                 "(add a PlantParam row for it)")
            d = defs[name]
            if prm.unit != d.unit:
                raise ModelError(f"{where}: parameter set {set_name!r}: {name} has unit {prm.unit!r}, "
                                 f"PLANT_PARAMS says {d.unit!r}")
            if not isinstance(prm.value, int | float) or not math.isfinite(prm.value):
                raise ModelError(f"{where}: parameter set {set_name!r}: {name} = {prm.value!r} is not a finite number")
            if d.positive and not prm.value > 0:
                raise ModelError(f"{where}: parameter set {set_name!r}: {name} = {prm.value!r} must be > 0 "
                                 "(a physical inertia, damping, mass or length)")
        k = [values[n].value for n in ("K_pp", "K_py", "K_yp", "K_yy")]
        if k[0] * k[3] - k[1] * k[2] == 0:
            raise ModelError(f"{where}: parameter set {set_name!r}: det K = 0 (the input path inverts K)")
    for name, prm in RIG.items():
        if not math.isfinite(prm.value):
            raise ModelError(f"{where}: RIG[{name!r}] = {prm.value!r} is not finite")

#: Rig facts (amplifiers, DAC, encoders, velocity filter): docs/rig-facts.md, with sources.
RIG: dict[str, Param] = {
    "V_max_p": Param(24.0, "V", "UPM-2405 amplifier, pitch motor"),
    "V_max_y": Param(15.0, "V", "UPM-1503 amplifier, yaw motor"),
    "cable_gain_p": Param(5.0, "V/V", "UPM-2405 cable gain"),
    "cable_gain_y": Param(3.0, "V/V", "UPM-1503 cable gain"),
    "dac_max": Param(10.0, "V", "DAQ analog output range"),
    "enc_counts_p": Param(4096.0, "counts/rev", "pitch encoder, quadrature 4X"),
    "enc_counts_y": Param(8192.0, "counts/rev", "yaw encoder, quadrature 4X"),
    "enc_sign_p": Param(-1.0, "1", "pitch encoder gain is negative"),
    "enc_sign_y": Param(1.0, "1", "yaw encoder gain is positive"),
    "theta_rest": Param(math.radians(-40.5), "rad", "Quanser setup, nose resting down"),
    "sample_rate": Param(1000.0, "Hz", "Quanser controllers for this rig"),
    "vel_filter_wc": Param(2.0 * math.pi * 20.0, "rad/s", "Quanser derivative filter"),
    "vel_filter_zeta": Param(0.85, "1", "Quanser derivative filter"),
}


check_sets()


def parameter_set(name: str) -> dict[str, Param]:
    """Return the named plant parameter set.

    Parameters
    ----------
    name : str
        ``"quanser"`` or ``"seed-table"``.

    Returns
    -------
    dict of str to Param
        The set, keyed by :data:`PLANT_PARAM_NAMES`.

    Raises
    ------
    ValueError
        If the name is unknown; the message lists the known names.
    """
    try:
        return PARAMETER_SETS[name]
    except KeyError:
        known = ", ".join(sorted(PARAMETER_SETS))
        raise ValueError(f"params.set: unknown parameter set {name!r}; known: {known}") from None


def plant_values(name: str) -> dict[str, float]:
    """Return the plant parameter values of a set as plain floats.

    Parameters
    ----------
    name : str
        Name of the parameter set.

    Returns
    -------
    dict of str to float
        Value by parameter name, SI units.
    """
    return {k: p.value for k, p in parameter_set(name).items()}
