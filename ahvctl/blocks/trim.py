"""Trim of the AHV in level flight, with ``ct.find_operating_point``.

Given V and h (default: the cruise point, Mach 15 at 110,000 ft), level
flight fixes gamma = q = beta_dot = 0; the unknowns alpha, beta, delta_e and
beta_c solve V' = gamma' = q' = beta_dot' = 0.  Then h' = 0 and alpha' = 0
hold identically and beta_c = beta.  The trim is found on the plant block
itself, so a perturbed plant has its own trim.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import control as ct
import numpy as np

from ..constants import CRUISE, INPUT_NAMES, STATE_NAMES
from ..errors import TrimError, check_real
from ..model.equations import envelope_violation
from .plant import plant_system

__all__ = ["Trim", "TrimError", "trim"]


@dataclass(frozen=True)
class Trim:
    """A level-flight trim point.

    Attributes
    ----------
    x : ndarray (7,)
        State, order ``STATE_NAMES``.
    u : ndarray (2,)
        Control ``[delta_e, beta_c]``.
    residual : float
        Largest ``|state derivative|`` of the plant at the trim (in the state's
        own units per second).
    perturbations : dict
        The plant perturbations the trim was computed for.
    """

    x: np.ndarray
    u: np.ndarray
    residual: float
    perturbations: dict = field(default_factory=dict)

    @property
    def states(self) -> dict[str, float]:
        """State by name."""
        return dict(zip(STATE_NAMES, map(float, self.x)))

    @property
    def inputs(self) -> dict[str, float]:
        """Control by name."""
        return dict(zip(INPUT_NAMES, map(float, self.u)))

    @property
    def plant_input(self) -> np.ndarray:
        """Plant input vector ``[delta_e, beta_c, d1..d6]`` (d = 0)."""
        return np.concatenate([self.u, np.zeros(6)])


def trim(V: float = CRUISE["V"], h: float = CRUISE["h"],
         perturbations=None, *, guess: tuple[float, float, float] = (
             0.03, 0.2, 0.0)) -> Trim:
    """Level-flight trim of the (possibly perturbed) plant.

    Parameters
    ----------
    V : float
        Airspeed [ft/s], default 15,060 (Mach 15).
    h : float
        Altitude [ft], default 110,000.
    perturbations : see :func:`ahvctl.model.perturbation_dict`
        Plant perturbations (default nominal).
    guess : (alpha, beta, delta_e)
        Initial guess for the root finder.

    Returns
    -------
    Trim

    Raises
    ------
    ahvctl.errors.InputTypeError
        If V or h is not a real number (a string, None, a list): a
        TypeError.
    TrimError
        If V or h are not finite or lie outside the envelope
        (:data:`~ahvctl.constants.ENVELOPE`), if the root finder fails, or if
        the solution leaves the envelope (alpha or beta out of range).

    See Also
    --------
    ahvctl.Trim : The result.
    ahvctl.open_loop_linearization : The plant linearised at a trim.
    ahvctl.simulate : Runs the closed loop from the nominal trim.

    Examples
    --------
    The paper's cruise point, Mach 15 at 110,000 ft:

    >>> import ahvctl
    >>> tp = ahvctl.trim()
    >>> print(f"alpha = {tp.states['alpha']:.5f} rad, "
    ...       f"delta_e = {tp.inputs['delta_e']:.5f} rad, "
    ...       f"beta_c = {tp.inputs['beta_c']:.4f}")
    alpha = 0.03123 rad, delta_e = -0.00695 rad, beta_c = 0.1762
    >>> print(tp.residual < 1e-10)
    True

    Slower and lower, the vehicle needs a larger angle of attack:

    >>> print(f"{ahvctl.trim(14500.0, 108000.0).states['alpha']:.4f} rad")
    0.0350 rad
    """
    V, h = check_real("V", V, "trim"), check_real("h", h, "trim")
    outside = envelope_violation({"V": V, "h": h}, ("V", "h"))
    if outside:         # NaN fails the test too
        raise TrimError(f"outside the model's envelope: {outside}")
    plant = plant_system(perturbations)
    alpha0, beta0, de0 = guess
    x0 = [V, 0.0, h, alpha0, 0.0, beta0, 0.0]
    u0 = [de0, beta0] + [0.0] * 6
    # Free: the 7 states and 2 controls; constrained: the outputs V, gamma,
    # h, q, beta_dot (the plant outputs its full state) and 4 derivatives.
    xeq, ueq, result = ct.find_operating_point(
        plant, x0, u0, x0,
        iu=list(range(2, 8)),       # d1..d6 = 0
        iy=[0, 1, 2, 4, 6],         # V, h given; gamma = q = beta_dot = 0
        idx=[0, 1, 4, 6],           # V' = gamma' = q' = beta_dot' = 0
        root_kwargs={"options": {"xtol": 1e-14}},
        return_result=True)
    xeq = np.asarray(xeq, dtype=float)
    ueq = np.asarray(ueq, dtype=float)
    where = f"V = {V:g} ft/s, h = {h:g} ft"
    if not result.success or not np.all(np.isfinite(xeq)):
        raise TrimError(f"no level-flight trim found at {where}: "
                        f"{' '.join(str(result.message).split())}")
    outside = envelope_violation(xeq, ("alpha", "beta"))
    if outside:
        raise TrimError(f"no level-flight trim in the envelope at {where}: "
                        f"it needs {outside}")
    xeq[[0, 2]] = V, h          # the solver returns these to ~1e-12 ft/s, ft
    xeq[[1, 4, 6]] = 0.0        # ... and these to ~1e-22
    residual = float(np.max(np.abs(plant.dynamics(0.0, xeq, ueq))))
    return Trim(x=xeq, u=ueq[:2].copy(), residual=residual,
                perturbations=dict(plant.params))
