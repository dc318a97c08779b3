"""Actuators with limits, and noisy sensors: the loop on real hardware.

The paper's loop is ideal: the elevator moves at once to any angle, beta_c
takes any value, the controller and observer read the true state.  The
blocks here add what a vehicle cannot do, as blocks of the Fig. 1 loop
(:func:`ahvctl.sim.loop.closed_loop`, ``actuators=``, ``sensors=``); without
them the loop is the paper's, bit for bit.

The blocks and their signals::

    # --------------------------------------------------------------------------
    # Block ``elevator``  (ct.NonlinearIOSystem, continuous time, 2 states)
    #
    #   states   delta_e [rad]        surface position
    #            delta_e_r [rad/s]    actuator rate state (the surface moves at
    #                                 clip(delta_e_r, +-delta_e_rate_max))
    #   inputs   delta_e_cmd [rad]
    #   outputs  delta_e [rad]        within +-delta_e_max
    #            delta_e_rate [rad/s] the surface's rate, within
    #                                 +-delta_e_rate_max
    #   params   act_de_wn [rad/s], act_de_zeta [-], act_de_max [rad],
    #            act_de_rate_max [rad/s]
    # --------------------------------------------------------------------------
    # Block ``engine_limit``  (ct.NonlinearIOSystem, static)
    #
    #   inputs   beta_c_cmd [-]
    #   outputs  beta_c [-] = clip(beta_c_cmd, beta_c_min, beta_c_max)
    #   params   act_bc_min, act_bc_max
    # --------------------------------------------------------------------------
    # Block ``sensors``  (ct.NonlinearIOSystem, static, time varying)
    #
    #   inputs   V, gamma, h, alpha, q, beta, beta_dot (true state)
    #   outputs  V_meas, ..., beta_dot_meas = state + bias + n(t)
    #   params   none (the noise sequence is the block's own, from its seed)
    # --------------------------------------------------------------------------

Elevator.  Below the limits it is the second-order actuator
``delta_e'' + 2 zeta wn delta_e' + wn^2 delta_e = wn^2 delta_e_cmd``,
written with the rate as a state::

    r'       = wn^2 (clip(delta_e_cmd, +-P) - delta_e) - 2 zeta wn r
    delta_e' = clip(r, +-R)            (0 against a stop: |delta_e| >= P,
                                        moving outward)

The rate limit is a limit of the state's derivative (every RK4 stage sees
``|delta_e'| <= R``, so a step moves the surface at most ``R dt``); ``r``
is integrated only while it is inside +-R or moving back (conditional
integration: no windup of the rate).  The position limit saturates the
command and stops the state at the stops; the output ``delta_e`` is the
state clipped to +-P, which removes the at most one-step overshoot of the
numerical integration into the stop.

Sensors.  Each measured state is the true one plus an optional constant
bias plus band-limited white noise: independent zero-mean normal samples
of standard deviation ``std`` every ``sample_time`` seconds, linearly
interpolated (the band limit is about ``1/(2 sample_time)`` Hz; the
two-sided PSD is ``std^2 sample_time``).  The samples come from
``numpy.random.default_rng((seed, chunk))`` in chunks, so the sequence is
a function of ``(seed, t)`` alone: runs with one seed are identical, any
horizon, any step.  The plant, the loop's outputs and the CSV keep the
true state.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from types import MappingProxyType

import control as ct
import numpy as np

from ..constants import STATE_NAMES, STATE_UNITS
from ..errors import InputError, check_choice
from ..tools.declarations import declare_feedthrough

__all__ = ["ActuatorLimits", "SensorNoise", "elevator_system",
           "engine_limit_system", "sensor_system", "MEASURED",
           "COMMANDED", "DEFAULT_NOISE_STD", "check_trim_within"]

#: Names of the measured states (outputs of the sensor block).
MEASURED = tuple(f"{n}_meas" for n in STATE_NAMES)
#: Names of the controller's outputs when actuators are present.
COMMANDED = ("delta_e_cmd", "beta_c_cmd")


def _check_finite(owner: str, name: str, value: float, *, positive=False,
                  nonnegative=False) -> float:
    value = float(value)
    if not math.isfinite(value):
        raise InputError(f"{owner}.{name} = {value} is not finite")
    if positive and not value > 0:
        raise InputError(f"{owner}.{name} = {value} must be > 0")
    if nonnegative and value < 0:
        raise InputError(f"{owner}.{name} = {value} must be >= 0")
    return value


@dataclass(frozen=True)
class ActuatorLimits:
    """Elevator actuator and engine-command limits (sources: docs/model.md).

    Attributes
    ----------
    delta_e_max : float
        Elevator position limit [rad]: ``|delta_e| <= delta_e_max``.
    delta_e_rate_max : float
        Elevator rate limit [rad/s].
    delta_e_wn : float
        Natural frequency of the elevator actuator [rad/s].
    delta_e_zeta : float
        Damping ratio of the elevator actuator [-].
    beta_c_min, beta_c_max : float
        Range of the throttle command beta_c [-]; the engine dynamics
        (eq. 6) stay in the plant.

    Raises
    ------
    ValueError
        A value that is not finite, a limit, frequency or damping that is
        not positive, or ``beta_c_min >= beta_c_max``.
    """

    delta_e_max: float = math.radians(20.0)
    delta_e_rate_max: float = math.radians(60.0)
    delta_e_wn: float = 20.0
    delta_e_zeta: float = 0.7
    beta_c_min: float = 0.0
    beta_c_max: float = 2.0

    def __post_init__(self):
        for f in fields(self):
            positive = f.name.startswith("delta_e")
            _check_finite("ActuatorLimits", f.name, getattr(self, f.name),
                          positive=positive)
        if not self.beta_c_min < self.beta_c_max:
            raise InputError(
                f"ActuatorLimits.beta_c_min = {self.beta_c_min} must be below "
                f"beta_c_max = {self.beta_c_max}")

    def as_params(self) -> dict[str, float]:
        """The limits as block parameters (``act_*``)."""
        return {"act_de_wn": self.delta_e_wn, "act_de_zeta": self.delta_e_zeta,
                "act_de_max": self.delta_e_max,
                "act_de_rate_max": self.delta_e_rate_max,
                "act_bc_min": self.beta_c_min, "act_bc_max": self.beta_c_max}


def check_trim_within(limits: ActuatorLimits, delta_e: float,
                      beta_c: float) -> None:
    """Raise ``ValueError`` if a trim input lies outside the limits."""
    if abs(delta_e) > limits.delta_e_max:
        raise InputError(
            f"the trim needs delta_e = {delta_e:.4g} rad, outside "
            f"ActuatorLimits.delta_e_max = {limits.delta_e_max:.4g} rad")
    if not limits.beta_c_min <= beta_c <= limits.beta_c_max:
        raise InputError(
            f"the trim needs beta_c = {beta_c:.4g}, outside [beta_c_min, "
            f"beta_c_max] = [{limits.beta_c_min:g}, {limits.beta_c_max:g}]")


def _elevator_rhs(t, x, u, params):
    delta, r = x[0], x[1]
    P, R = params["act_de_max"], params["act_de_rate_max"]
    wn, zeta = params["act_de_wn"], params["act_de_zeta"]
    cmd = min(max(u[0], -P), P)
    r_dot = wn * wn * (cmd - delta) - 2.0 * zeta * wn * r
    if (r >= R and r_dot > 0.0) or (r <= -R and r_dot < 0.0):
        r_dot = 0.0                 # conditional integration: no windup
    return np.array([_surface_rate(delta, r, P, R), r_dot])


def _surface_rate(delta, r, P, R):
    rate = min(max(r, -R), R)
    if (delta >= P and rate > 0.0) or (delta <= -P and rate < 0.0):
        return 0.0                  # against a stop
    return rate


def _elevator_out(t, x, u, params):
    P, R = params["act_de_max"], params["act_de_rate_max"]
    return np.array([min(max(x[0], -P), P), _surface_rate(x[0], x[1], P, R)])


def elevator_system(limits: ActuatorLimits = ActuatorLimits(),
                    name: str = "elevator") -> ct.NonlinearIOSystem:
    """The elevator actuator block (see the module banner).

    Returns
    -------
    control.NonlinearIOSystem
        States ``delta_e, delta_e_r``; input ``delta_e_cmd``; outputs
        ``delta_e, delta_e_rate`` (functions of the state only).
    """
    p = limits.as_params()
    block = ct.nlsys(
        _elevator_rhs, _elevator_out, name=name,
        states=["delta_e", "delta_e_r"], inputs=["delta_e_cmd"],
        outputs=["delta_e", "delta_e_rate"],
        params={k: p[k] for k in ("act_de_wn", "act_de_zeta", "act_de_max",
                                  "act_de_rate_max")})
    return declare_feedthrough(block, False)     # outputs: the state's


def engine_limit_system(limits: ActuatorLimits = ActuatorLimits(),
                        name: str = "engine_limit") -> ct.NonlinearIOSystem:
    """The throttle-command limit block: ``beta_c = clip(beta_c_cmd)``."""
    def out(t, x, u, params):
        return np.array([min(max(u[0], params["act_bc_min"]),
                             params["act_bc_max"])])
    block = ct.nlsys(None, out, name=name, inputs=["beta_c_cmd"],
                     outputs=["beta_c"],
                     params={"act_bc_min": limits.beta_c_min,
                             "act_bc_max": limits.beta_c_max})
    return declare_feedthrough(block, True)


#: Default noise standard deviation of each measured state: V, h, alpha
#: and q from the F-16 sensor set of Elshabasy et al. (ISRN Aerospace
#: Engineering 2014, Table 3: 11 ft/s, 10 ft, 0.1 deg, 0.14 deg/s); gamma
#: as alpha and the engine states, ahvctl's choice (docs/model.md).
DEFAULT_NOISE_STD = MappingProxyType({
    "V": 11.0, "gamma": math.radians(0.1), "h": 10.0,
    "alpha": math.radians(0.1), "q": math.radians(0.14),
    "beta": 1e-3, "beta_dot": 1e-3,
})


@dataclass(frozen=True)
class SensorNoise:
    """Measurement noise and bias on the states the controller and NDO read.

    Attributes
    ----------
    seed : int
        Seed of the noise sequence (a non-negative integer).
    std : mapping
        Standard deviation of the noise on each state, by name (units of
        the state, :data:`~ahvctl.constants.STATE_UNITS`); missing names:
        :data:`DEFAULT_NOISE_STD`.  Zero switches a channel's noise off.
    bias : mapping
        Constant bias on each state, by name (default none).
    sample_time : float
        Spacing of the noise samples [s] (band limit ~1/(2 sample_time)).

    Raises
    ------
    ValueError
        A negative or non-finite level, an unknown state name, a negative
        seed or a non-positive sample time.
    """

    seed: int = 0
    std: Mapping[str, float] = field(default_factory=dict)
    bias: Mapping[str, float] = field(default_factory=dict)
    sample_time: float = 0.01

    def __post_init__(self):
        # copies: a caller's later change to its dicts cannot bypass the
        # checks below
        object.__setattr__(self, "std", dict(self.std))
        object.__setattr__(self, "bias", dict(self.bias))
        if not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise InputError(f"SensorNoise.seed = {self.seed!r} must be a "
                             "non-negative integer")
        for attr in ("std", "bias"):
            for name in getattr(self, attr):
                check_choice(f"state in SensorNoise.{attr}", name,
                             STATE_NAMES)
        for n, v in self.std.items():
            _check_finite("SensorNoise", f"std[{n!r}]", v, nonnegative=True)
        for n, v in self.bias.items():
            _check_finite("SensorNoise", f"bias[{n!r}]", v)
        _check_finite("SensorNoise", "sample_time", self.sample_time,
                      positive=True)

    @property
    def std_vector(self) -> np.ndarray:
        """Noise standard deviations in the order of STATE_NAMES."""
        return np.array([float(self.std.get(n, DEFAULT_NOISE_STD[n]))
                         for n in STATE_NAMES])

    @property
    def bias_vector(self) -> np.ndarray:
        """Biases in the order of STATE_NAMES."""
        return np.array([float(self.bias.get(n, 0.0)) for n in STATE_NAMES])

    def describe(self) -> str:
        """One line naming the levels (for figure titles and logs)."""
        s = ", ".join(f"{n} {v:g} {STATE_UNITS[n]}".replace(" -", "")
                      for n, v in zip(STATE_NAMES, self.std_vector))
        return f"noise seed {self.seed} (std: {s})"


class BandLimitedNoise:
    """``n(t)``: normal samples every ``sample_time`` s, linearly
    interpolated; a function of ``(seed, t)`` only.

    Parameters
    ----------
    std : ndarray (n,)
        Standard deviation of each channel.
    seed : int
    sample_time : float
    chunk : int
        Samples generated at a time (one generator per chunk).
    """

    def __init__(self, std, seed: int, sample_time: float, chunk: int = 4096):
        self.std = np.asarray(std, dtype=float)
        self.seed = int(seed)
        self.ts = float(sample_time)
        self.chunk = int(chunk)
        self._cache: dict[int, np.ndarray] = {}

    def _samples(self, c: int) -> np.ndarray:
        block = self._cache.get(c)
        if block is None:
            if len(self._cache) > 8:
                self._cache.clear()
            rng = np.random.default_rng((self.seed, c))
            block = rng.standard_normal((self.chunk, self.std.size)) * self.std
            self._cache[c] = block
        return block

    def sample(self, k: int) -> np.ndarray:
        """Sample ``k`` (at t = k sample_time), all channels."""
        c, i = divmod(k, self.chunk)
        return self._samples(c)[i]

    def __call__(self, t: float) -> np.ndarray:
        s = max(float(t), 0.0) / self.ts
        k = math.floor(s)
        frac = s - k
        a = self.sample(k)
        if frac == 0.0:
            return a
        return a + frac * (self.sample(k + 1) - a)


def sensor_system(noise: SensorNoise, name: str = "sensors"
                  ) -> ct.NonlinearIOSystem:
    """The sensor block: measured state = true state + bias + n(t)."""
    source = BandLimitedNoise(noise.std_vector, noise.seed, noise.sample_time)
    bias = noise.bias_vector

    def out(t, x, u, params):
        return u + bias + source(t)
    block = ct.nlsys(None, out, name=name, inputs=list(STATE_NAMES),
                     outputs=list(MEASURED))
    block.noise = source              # for inspection and tests
    return declare_feedthrough(block, True)
