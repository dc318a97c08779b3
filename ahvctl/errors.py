"""Exceptions of ahvctl that are not plain ``ValueError`` s.

``SingularDecouplingError`` (a ``ValueError``) lives in :mod:`ahvctl.lie`,
``HurwitzError`` in :mod:`ahvctl.controllers`, ``TrimError`` in
:mod:`ahvctl.trim`.
"""

from __future__ import annotations

__all__ = ["SimulationError", "EnvelopeError"]


class SimulationError(RuntimeError):
    """A run that diverged or could not be integrated."""


class EnvelopeError(SimulationError):
    """The state left the region where the model's curve fits are used."""
