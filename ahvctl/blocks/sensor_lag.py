"""A first-order lag on the measured states: the sensors' own dynamics.

Real sensors do not report the state at once: an air-data probe, an
inertial unit's filter, a radar altimeter each smooth what they measure.
The simplest model is a first-order lag per measured state, with time
constant ``tau``: the signal the controller and the NDO read trails the
true one by about ``tau`` seconds and is attenuated above ``1/tau`` rad/s.
It is off by default (the paper's loop reads the true state).

The block and its signals::

    # --------------------------------------------------------------------------
    # Block ``sensor_lag``  (ct.NonlinearIOSystem, continuous time,
    #                        one state per lagged measurement)
    #
    #   states   <s> for each lagged state s [the unit of s]: the reading
    #   inputs   V, gamma, h, alpha, q, beta, beta_dot: what the sensor sees
    #            (the true state, or the noisy one after the sensor block)
    #   outputs  V_meas, ..., beta_dot_meas: the lagged reading of a lagged
    #            state, the input itself of the others
    #   params   none (the time constants are the block's own)
    #
    #   state equation   s' = (u_s - s) / tau_s
    # --------------------------------------------------------------------------

The loop builders place it after the sensor block (the noise is lagged as
well, as in a sensor with an output filter); every engine runs it: the
interconnect loop, the sampled-data loop (in the continuous part, before
the sampler) and the batch engine.  It starts at rest on the plant's
initial state.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import control as ct
import numpy as np

from ..constants import STATE_NAMES
from ..errors import InputError, check_choice
from ..tools.declarations import declare_feedthrough, declare_start
from .actuators import MEASURED

__all__ = ["SensorLag", "sensor_lag_system"]


@dataclass(frozen=True)
class SensorLag:
    """First-order lags on measured states.

    Attributes
    ----------
    tau : float or mapping
        Time constant [s]: one for every lagged state, or by state name
        (``{'q': 0.02, 'alpha': 0.05}``: only those states are lagged).
        Positive and finite.

    Raises
    ------
    ValueError
        An unknown state name, a non-positive or non-finite time constant,
        no lagged state.
    """

    tau: float | Mapping[str, float] = 0.02
    _taus: dict = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        if isinstance(self.tau, Mapping):
            taus = dict(self.tau)
            for n in taus:
                check_choice("state", n, STATE_NAMES)
            object.__setattr__(self, "tau", tuple(sorted(taus.items())))
        elif isinstance(self.tau, (tuple, list)):
            taus = dict(self.tau)
            for n in taus:
                check_choice("state", n, STATE_NAMES)
        else:
            taus = {n: self.tau for n in STATE_NAMES}
        if not taus:
            raise InputError("SensorLag.tau names no state to lag")
        for n, v in taus.items():
            if isinstance(v, bool) or not isinstance(v, (int, float)) or \
                    not (math.isfinite(v) and v > 0
                         and math.isfinite(1.0 / v)):
                raise InputError(f"SensorLag.tau[{n!r}] = {v!r} must be a "
                                 "positive finite time constant [s] (with a "
                                 "finite bandwidth 1/tau)")
        object.__setattr__(self, "_taus", {n: float(taus[n])
                                           for n in STATE_NAMES if n in taus})

    @property
    def states(self) -> tuple:
        """The lagged states, in the order of STATE_NAMES."""
        return tuple(self._taus)

    @property
    def tau_vector(self) -> np.ndarray:
        """Time constants in the order of STATE_NAMES (0: not lagged)."""
        return np.array([self._taus.get(n, 0.0) for n in STATE_NAMES])


def sensor_lag_system(lag: SensorLag, name: str = "sensor_lag"
                      ) -> ct.NonlinearIOSystem:
    """The sensor-lag block (signals in the module banner)."""
    idx = [STATE_NAMES.index(n) for n in lag.states]
    taus = [lag._taus[n] for n in lag.states]
    lagged = dict(zip(idx, range(len(idx))))

    def update(t, x, u, params):
        return np.array([(u[j] - x[k]) / tau
                         for k, (j, tau) in enumerate(zip(idx, taus))])

    def output(t, x, u, params):
        return np.array([x[lagged[j]] if j in lagged else u[j]
                         for j in range(len(STATE_NAMES))])

    block = ct.nlsys(update, output, name=name, states=list(lag.states),
                     inputs=list(STATE_NAMES), outputs=list(MEASURED))
    direct = np.eye(len(STATE_NAMES), dtype=bool)
    direct[idx, idx] = False        # a lagged reading is its state
    declare_feedthrough(block, direct)

    def start(x_plant, u_trim):
        return np.asarray(x_plant, dtype=float)[idx]
    return declare_start(block, start)
