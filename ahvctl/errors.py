"""Exceptions of ahvctl.

``HurwitzError`` lives in :mod:`ahvctl.controllers`, ``TrimError`` in
:mod:`ahvctl.trim` (both ``ValueError`` s).
"""

from __future__ import annotations

__all__ = ["SimulationError", "EnvelopeError", "SingularDecouplingError"]


class SimulationError(RuntimeError):
    """A run that diverged or could not be integrated."""


class EnvelopeError(SimulationError):
    """The state left the region where the model's curve fits are used."""


class SingularDecouplingError(ValueError):
    """The decoupling matrix is singular (or not finite) at the given point."""
