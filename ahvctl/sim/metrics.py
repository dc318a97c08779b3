"""Tracking metrics of a run.

All errors are ``y - y_r`` for y = (V, h) against the commanded values.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from scipy.integrate import trapezoid

from ..constants import CRUISE

__all__ = ["RunMetrics", "run_metrics", "settling_time", "METRIC_FIELDS"]


@dataclass(frozen=True)
class RunMetrics:
    """Metrics of one run (units: ft/s for V, ft for h, rad, s).

    ``settle_*`` is the time after which the error stays within 2 % of the
    commanded step (NaN if it never does within the horizon).  ``sat_*``
    are fractions of the run's samples with the elevator on its position
    limit, on its rate limit, and the throttle command beyond its range
    (0 for the ideal actuators).
    """

    scenario: str
    controller: str
    end_error_V: float
    end_error_h: float
    max_error_last20_V: float
    max_error_last20_h: float
    iae_V: float
    iae_h: float
    settle_V: float
    settle_h: float
    peak_abs_delta_e: float
    beta_c_min: float
    beta_c_max: float
    sat_delta_e_position: float = 0.0
    sat_delta_e_rate: float = 0.0
    sat_beta_c: float = 0.0

    def as_dict(self) -> dict:
        return asdict(self)


METRIC_FIELDS = tuple(RunMetrics.__dataclass_fields__)


def settling_time(t: np.ndarray, err: np.ndarray, band: float) -> float:
    """First time after which ``|err|`` stays within ``band`` (NaN if never).

    Parameters
    ----------
    t, err : ndarray
        Times and error samples.
    band : float
        Half-width of the band (> 0).
    """
    outside = np.flatnonzero(np.abs(err) > band)
    if outside.size == 0:
        return float(t[0])
    if outside[-1] == len(t) - 1:
        return math.nan
    return float(t[outside[-1] + 1])


def _sig(resp, name):
    return np.asarray(resp.outputs[name])


def run_metrics(resp, command, *, y0=(CRUISE["V"], CRUISE["h"]),
                scenario: str = "",
                controller: str = "", window: float = 20.0,
                band: float = 0.02, actuators=None) -> RunMetrics:
    """Metrics of a run.

    Parameters
    ----------
    resp : control.TimeResponseData
        A run from :func:`ahvctl.simulate`.
    command : (float, float)
        Commanded V [ft/s] and h [ft] (constant).
    y0 : (float, float)
        Initial V and h, for the size of the step (settling band); default
        the cruise point.
    window : float
        Length of the final window for the largest error [s].
    band : float
        Settling band as a fraction of the step.
    actuators : ActuatorLimits, optional
        The limits of the run's actuators, for the ``sat_*`` fractions.
    """
    t = np.asarray(resp.time)
    eV = _sig(resp, "V") - command[0]
    eh = _sig(resp, "h") - command[1]
    last = t >= t[-1] - window
    step_V = abs(command[0] - y0[0]) or 1.0
    step_h = abs(command[1] - y0[1]) or 1.0
    beta_c = _sig(resp, "beta_c")
    sat = {}
    if actuators is not None:
        # "on a limit": within 1e-9 of it (relative), as the blocks clip
        tol = 1e-9
        de = np.abs(_sig(resp, "delta_e"))
        rate = np.abs(_sig(resp, "delta_e_rate"))
        cmd = _sig(resp, "beta_c_cmd")
        sat = dict(
            sat_delta_e_position=float(np.mean(
                de >= actuators.delta_e_max * (1 - tol))),
            sat_delta_e_rate=float(np.mean(
                rate >= actuators.delta_e_rate_max * (1 - tol))),
            sat_beta_c=float(np.mean((cmd < actuators.beta_c_min)
                                     | (cmd > actuators.beta_c_max))))
    return RunMetrics(
        scenario=scenario, controller=controller,
        end_error_V=float(eV[-1]), end_error_h=float(eh[-1]),
        max_error_last20_V=float(np.abs(eV[last]).max()),
        max_error_last20_h=float(np.abs(eh[last]).max()),
        iae_V=float(trapezoid(np.abs(eV), t)),
        iae_h=float(trapezoid(np.abs(eh), t)),
        settle_V=settling_time(t, eV, band * step_V),
        settle_h=settling_time(t, eh, band * step_h),
        peak_abs_delta_e=float(np.abs(_sig(resp, "delta_e")).max()),
        beta_c_min=float(beta_c.min()), beta_c_max=float(beta_c.max()),
        **sat)
