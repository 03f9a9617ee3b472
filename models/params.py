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

#: Names of the plant parameters, in the order of the C parameter vector.
PLANT_PARAM_NAMES: tuple[str, ...] = (
    "J_p",   # pitch moment of inertia about the pivot (without m*l^2), kg m^2
    "J_y",   # yaw moment of inertia, kg m^2
    "B_p",   # pitch viscous damping, N m s/rad
    "B_y",   # yaw viscous damping, N m s/rad
    "K_pp",  # pitch torque from pitch motor, N m/V
    "K_py",  # pitch torque from yaw motor, N m/V
    "K_yp",  # yaw torque from pitch motor, N m/V
    "K_yy",  # yaw torque from yaw motor, N m/V
    "m_h",   # moving mass, kg
    "l_cm",  # centre-of-mass distance from the pitch axis, m
    "g",     # gravitational acceleration, m/s^2
)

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

#: Rig facts (amplifiers, DAC, encoders): FACTS.md section 2.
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


def nominal_rho(name: str) -> tuple[float, float]:
    """Nominal rho = (1/b_p, 1/b_y) = (J_p + m l^2, J_y) of a set.

    Parameters
    ----------
    name : str
        Name of the parameter set.

    Returns
    -------
    tuple of float
        ``(rho1, rho2)`` in kg m^2.
    """
    v = plant_values(name)
    return v["J_p"] + v["m_h"] * v["l_cm"] ** 2, v["J_y"]


def nominal_phi(name: str) -> tuple[float, ...]:
    """True Phi_1 (3) and Phi_2 (2) of (5.11) for a set, concatenated.

    Parameters
    ----------
    name : str
        Name of the parameter set.

    Returns
    -------
    tuple of float
        ``(B_p/Jt, m g l/Jt, m l^2/Jt, B_y/J_y, 2 m l^2/J_y)``, shape (5,),
        with ``Jt = J_p + m l^2``.
    """
    v = plant_values(name)
    ml2 = v["m_h"] * v["l_cm"] ** 2
    jt = v["J_p"] + ml2
    return (
        v["B_p"] / jt,
        v["m_h"] * v["g"] * v["l_cm"] / jt,
        ml2 / jt,
        v["B_y"] / v["J_y"],
        2.0 * ml2 / v["J_y"],
    )
