"""Exceptions and warnings of ahvctl, in one place.

The modules that raise them re-export them (``ahvctl.blocks.controllers.
HurwitzError``, ``ahvctl.blocks.trim.TrimError``, ...); importing this module
needs nothing but the standard library.
"""

from __future__ import annotations

__all__ = ["SimulationError", "EnvelopeError", "SingularDecouplingError",
           "HurwitzError", "TrimError", "ScheduleFallbackWarning",
           "check_choice", "LoopSpecError", "UnsupportedBlockError"]


class SimulationError(RuntimeError):
    """A run that diverged or could not be integrated.

    ``t`` is the time [s] at which it failed, when known.
    """

    def __init__(self, message: str, t: float | None = None):
        super().__init__(message)
        self.t = t


class EnvelopeError(SimulationError):
    """The state left the region where the model's curve fits are used."""


class SingularDecouplingError(ValueError):
    """The decoupling matrix is singular (or not finite) at the given point.

    ``t`` is the time [s] of a run at which it happened, when known.
    """

    def __init__(self, message: str, t: float | None = None):
        super().__init__(message)
        self.t = t


class HurwitzError(ValueError):
    """A gain polynomial of eq. (19) is not Hurwitz (the message names it
    and its roots)."""


class TrimError(ValueError):
    """No level-flight trim exists (in the model's envelope)."""


class ScheduleFallbackWarning(UserWarning):
    """A scheduled interconnect could not prove an evaluation order and uses
    python-control's own iteration (see :mod:`ahvctl.tools.interconnect`)."""


def check_choice(kind: str, value, valid):
    """``value`` if it is one of ``valid``, else a ValueError naming the
    valid choices."""
    if value not in valid:
        raise ValueError(f"unknown {kind} {value!r}; valid: "
                         f"{', '.join(valid)}")
    return value


class LoopSpecError(ValueError):
    """A loop specification that cannot be built: an unknown block name, a
    setting of the wrong type, settings that do not go together."""


class UnsupportedBlockError(ValueError):
    """An engine asked to run a part of a loop it cannot run (the message
    names the part and what the engine runs)."""
