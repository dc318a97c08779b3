"""The paper's simulation studies (Section V) as named scenarios.

Every scenario starts at the nominal Mach 15 trim (also the perturbed cases:
the perturbations are unknown to the designer, so the perturbed plant starts
out of equilibrium) and commands raw steps at t = 0 to V = 15,180 ft/s
(+120) and h = 112,000 ft (+2,000).  The paper does not state its horizon;
ahvctl uses 150 s.

===============  ========================================================
``nominal``      commands only
``disturbance``  Fig. 2: from t = 50 s d1 = -5, d3 = 30, d6 = 0.5; from
                 t = 100 s also d2 = 0.001 sin(0.2 pi t), d4 = 0.05,
                 d5 = 0.2 + 0.1 sin(0.3 pi t + pi)
``case1``        Fig. 3: every perturbation +0.25, no external disturbance
``case2``        Fig. 4: every perturbation -0.25, no external disturbance
===============  ========================================================
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..constants import DEFAULT_COMMAND, DEFAULT_DT, INPUT_NAMES, STATE_NAMES
from ..errors import check_choice
from ..model.numeric import lumped_disturbance
from .simulate import simulate

__all__ = ["Scenario", "SCENARIOS", "get_scenario", "run_scenario",
           "paper_disturbance", "true_lumped_disturbance", "PAPER_CONTROLLERS",
           "PAPER_STUDIES", "warm_up"]

#: The two controllers every paper scenario compares.
PAPER_CONTROLLERS = ("ndobc", "baseline")
#: The paper's three studies (Section V), in figure order.
PAPER_STUDIES = ("disturbance", "case1", "case2")


def paper_disturbance(T) -> np.ndarray:
    """External disturbances of the paper's Fig. 2 study on the times T.

    Parameters
    ----------
    T : array_like
        Times [s].

    Returns
    -------
    ndarray (6, len(T))
        d1 [ft/s^2], d2 [rad/s], d3 [ft/s], d4 [rad/s], d5 [rad/s^2],
        d6 [1/s^2].
    """
    T = np.asarray(T, dtype=float)
    on50 = (T >= 50.0).astype(float)
    on100 = (T >= 100.0).astype(float)
    return np.vstack([
        -5.0 * on50,
        0.001 * np.sin(0.2 * np.pi * T) * on100,
        30.0 * on50,
        0.05 * on100,
        (0.2 + 0.1 * np.sin(0.3 * np.pi * T + np.pi)) * on100,
        0.5 * on50,
    ])


@dataclass(frozen=True)
class Scenario:
    """A simulation study: what the plant sees, for how long.

    Attributes
    ----------
    name : str
        Key in :data:`SCENARIOS`.
    title : str
        One line for figures and tables.
    perturbations : float or dict or None
        Plant perturbations (see :func:`ahvctl.model.perturbation_dict`).
    disturbance : callable or None
        ``T -> (6, len(T))`` external disturbances.
    figure : str or None
        The paper's figure this reproduces (``'fig2'`` ...).
    breakpoints : tuple of float
        Times where the disturbance jumps (resolved by RK4 when
        ``resolve_switches=True``).
    command : (float, float)
        Commanded V [ft/s] and h [ft].
    t_final : float
        Horizon [s].
    """

    name: str
    title: str
    perturbations: float | dict | None = None
    disturbance: Callable | None = None
    figure: str | None = None
    command: tuple[float, float] = DEFAULT_COMMAND
    t_final: float = 150.0
    notes: str = field(default="", compare=False)
    #: times where the disturbance jumps (for ``resolve_switches``)
    breakpoints: tuple[float, ...] = ()


SCENARIOS: dict[str, Scenario] = {s.name: s for s in (
    Scenario("nominal", "Nominal: command steps only"),
    Scenario("disturbance", "External disturbances (paper Fig. 2)",
             disturbance=paper_disturbance, figure="fig2",
             notes="d1, d3, d6 from 50 s; d2, d4, d5 from 100 s",
             breakpoints=(50.0, 100.0)),
    Scenario("case1", "Case I: every perturbation +25 % (paper Fig. 3)",
             perturbations=0.25, figure="fig3"),
    Scenario("case2", "Case II: every perturbation -25 % (paper Fig. 4)",
             perturbations=-0.25, figure="fig4"),
)}


def get_scenario(name: str | Scenario) -> Scenario:
    """Look a scenario up by name (a Scenario is returned as it is)."""
    if isinstance(name, Scenario):
        return name
    return SCENARIOS[check_choice("scenario", name, SCENARIOS)]


def run_scenario(scenario: str | Scenario, controller: str = "ndobc", *,
                 t_final: float | None = None, dt: float = DEFAULT_DT,
                 **kwargs):
    """Run one scenario with one controller (see :func:`ahvctl.simulate`).

    Keyword arguments go to :func:`ahvctl.simulate`; ``perturbations=``
    replaces the scenario's own.

    Returns
    -------
    control.TimeResponseData
    """
    sc = get_scenario(scenario)
    kwargs.setdefault("perturbations", sc.perturbations)
    kwargs.setdefault("breakpoints", sc.breakpoints)
    return simulate(controller, t_final=sc.t_final if t_final is None
                    else t_final, dt=dt, command=sc.command,
                    disturbance=sc.disturbance, **kwargs)


def warm_up(controllers, dt: float = DEFAULT_DT) -> None:
    """Load the compiled kernels in this process (e.g. before it forks
    worker processes, which then inherit them)."""
    for controller in sorted(set(controllers)):
        run_scenario("nominal", controller, t_final=2 * dt, dt=dt)


def true_lumped_disturbance(resp, perturbations=None, disturbance=None
                            ) -> np.ndarray:
    """The lumped disturbance w(t) along a run (what the NDO estimates).

    :func:`ahvctl.model.lumped_disturbance` on the run's states and
    controls: the external disturbances plus the effect of the parameter
    perturbations (paper eq. 12).

    Returns
    -------
    ndarray (6, len(resp.time))
    """
    X = np.vstack([resp.outputs[n] for n in STATE_NAMES])
    U = np.vstack([resp.outputs[n] for n in INPUT_NAMES])
    D = None if disturbance is None else disturbance(resp.time)
    return lumped_disturbance(X, U, D, perturbations)
