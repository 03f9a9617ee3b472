"""Symbolic models of the Quanser 2-DOF helicopter and the chapter's controller.

One source of truth: :mod:`models.params` (numbers), :mod:`models.signals`
(vector layouts), :mod:`models.plant`, :mod:`models.timing`,
:mod:`models.reference`, :mod:`models.controller`, :mod:`models.closedloop`
(equations), :mod:`models.scenario` (run-time parameter vectors).
"""


class ModelError(ValueError):
    """An inconsistent model definition under models/; the message names the file and what to do."""
