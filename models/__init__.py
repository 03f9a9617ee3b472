"""Symbolic models of the Quanser 2-DOF helicopter and the chapter's controller.

One source of truth: :mod:`heli_ptc.models.params` (numbers), :mod:`heli_ptc.models.signals`
(vector layouts), :mod:`heli_ptc.models.plant`, :mod:`heli_ptc.models.timing`,
:mod:`heli_ptc.models.reference`, :mod:`heli_ptc.models.controller`, :mod:`heli_ptc.models.closedloop`
(equations), :mod:`heli_ptc.models.scenario` (run-time parameter vectors).
"""


class ModelError(ValueError):
    """An inconsistent model definition under models/; the message names the file and what to do."""
