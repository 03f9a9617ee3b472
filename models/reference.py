"""Reference trajectories z_d1(t), z_d3(t) with derivatives by differentiation.

The chapter's references are 15 sin(2 pi 0.05 t) and 10 sin(2 pi 0.05 t),
read as degrees and converted to radians by the scenario reader. Amplitude,
frequency and offset of each axis are run-time parameters (``REFP``).
"""

from __future__ import annotations

import math

from heli_ptc.models import signals
from heli_ptc.models.backend import Backend, Expr


def sine(b: Backend, t: Expr, amp: Expr, freq: Expr, off: Expr) -> Expr:
    """z_d(t) = amp sin(2 pi freq t) + off.

    Parameters
    ----------
    b : Backend
        Symbolic backend.
    t : Expr
        Time (s), scalar symbol.
    amp, freq, off : Expr
        Amplitude (rad), frequency (Hz), offset (rad).

    Returns
    -------
    Expr
        Scalar reference angle (rad).
    """
    return amp * b.sin(2 * math.pi * freq * t) + off


def reference(b: Backend, t: Expr, refp: Expr) -> list[Expr]:
    """Reference vector REF = [z_d1, dz_d1, ddz_d1, z_d3, dz_d3, ddz_d3].

    Parameters
    ----------
    b : Backend
        Symbolic backend.
    t : Expr
        Time (s), any scalar expression (derivatives are taken with respect
        to a placeholder symbol that is then replaced by ``t``).
    refp : Expr
        REFP vector, shape (6,).

    Returns
    -------
    list of Expr
        Six scalars, layout :data:`models.signals.REF`.
    """
    tau = b.scalar("t_ref")
    out: dict[str, Expr] = {}
    for ref, axis in (("zd1", "p"), ("zd3", "y")):
        amp, freq, off = signals.REFP.pick(refp, f"amp_{axis}", f"freq_{axis}", f"off_{axis}")
        zd = sine(b, tau, amp, freq, off)
        zd_dot = b.diff(zd, tau)
        zd_ddot = b.diff(zd_dot, tau)
        for name, e in ((ref, zd), (f"{ref}_dot", zd_dot), (f"{ref}_ddot", zd_ddot)):
            out[name] = b.subs(e, [(tau, t)])
    return signals.REF.pack(out)
