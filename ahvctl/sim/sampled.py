"""The sampled-data loop: discrete controller and observer, zero-order hold.

A flight computer samples the (measured) state every ``Ts`` seconds,
computes, and holds its commands until the next sample.  This module
writes the paper's controller and observer as discrete-time
``ct.nlsys`` blocks (``dt=Ts``) and runs them against the continuous plant.

::

{DIAGRAM}

# --------------------------------------------------------------------------
# Block ``ndo``, method 'explicit'  (ct.NonlinearIOSystem, dt = Ts, 18 states)
#
#   states   w_hat1..6, xbar_hat_*, w_dot_hat1..6 at sample k (as the
#            continuous NDO, :mod:`ahvctl.blocks.observer`)
#   inputs   V ... beta_dot (sampled state), delta_e, beta_c (held input)
#   outputs  the states (no feedthrough: the estimate at t_k uses the data
#            up to t_(k-1))
#   params   ndo_lambda, ndo_L (as the continuous NDO)
#   update   s[k+1] = s[k] + Ts f(s[k], x[k], u[k]): forward Euler of
#            eq. (15), f the continuous block's own update function
# --------------------------------------------------------------------------
# Block ``ndo``, method 'implicit'  (ct.NonlinearIOSystem, dt = Ts, 27 states)
#
#   states   xbar_hat_* (z0), z1_V ... z1_beta_dot, w_dot_hat1..6 (z2) after
#            the sample t_(k-1) (module docstring: w_hat = z1 + Ts/2 z2);
#            F_V, F_gamma, F_h, F_alpha, F_q, F_beta_dot: the nominal model's
#            xbar' = fbar(x) + gbar(x) u at t_(k-1) (the known part);
#            held_delta_e, held_beta_c: the input held since t_(k-1);
#            started: 0 until the first sample is processed
#   inputs   V ... beta_dot (sampled state), delta_e, beta_c (held input)
#   outputs  w_hat1..6, xbar_hat_*, w_dot_hat1..6 after the sample t_k
#            (feedthrough from the sampled state only, not from u: the
#            controller can use them at t_k)
#   params   ndo_lambda, ndo_L (as the continuous NDO)
# --------------------------------------------------------------------------
# Block ``controller``  (ct.NonlinearIOSystem, dt = Ts)
#
#   static   delta_e, beta_c = eq. (18) of the sampled inputs (the
#            continuous block's own output function), held by the ZOH
#   delay    with ``delay=True`` two states ``u_delta_e, u_beta_c``: the
#            law computed at t_k is applied from t_(k+1) (one sample of
#            computation time)
# --------------------------------------------------------------------------

The implicit observer
---------------------
Per channel, eq. (15) is a second-order Levant differentiator whose three
injection terms are all functions of the one error ``sigma = z0 - xbar``
(``z1 - v0 = k0 [sigma]^(2/3)`` and ``sign(z2 - v1) = sign(sigma)``)::

    z0' = F + z1 - k0 [sigma]^(2/3)
    z1' =     z2 - c1 [sigma]^(1/3)        c1 = k1 sqrt(k0)
    z2' =        - k2 sign(sigma)          k_i = lambda_i L^(1/3, 1/2, 1)

with ``[s]^p = |s|^p sign(s)``.  The discretisation is the implicit
(backward) Euler method, every term taken at the end of the sample where
the new measurement ``y = xbar(t_(k+1))`` is known::

    z2+ = z2 - Ts k2 s,                  s in Sign(sigma+)   ([-1, 1] at 0)
    z1+ = z1 + Ts (z2+ - c1 [sigma+]^(1/3))
    z0+ = z0 + Ts (F + z1+ - k0 [sigma+]^(2/3)),         sigma+ = z0+ - y

Substituted, the last line is one scalar inclusion for ``sigma+``::

    sigma + a [sigma]^(2/3) + b [sigma]^(1/3) + c Sign(sigma)  ∋  e
    e = z0 + Ts (F + z1) + Ts^2 z2 - y,  a = Ts k0,  b = Ts^2 c1,  c = Ts^3 k2

Its left side is a monotone set-valued map, so the solution is unique: in
closed form ``sigma+ = 0, s = e / c`` where ``|e| <= c``; otherwise
``sigma+ = sign(e) rho^3`` with ``rho > 0`` the root of ``rho^3 + a rho^2
+ b rho = |e| - c``, found by Newton's method from an upper bound (the
cubic is convex and increasing for rho > 0, so the iterates decrease
monotonically to the root; stopped when a Newton step is below 4 ulp of
rho: within 8 ulp of an mpmath reference over a, b in 1e-40..1e40, in at
most 6 steps, by the review's measurement).

The outputs are linear combinations of the state::

    xbar_hat = z0,   w_hat = z1 + Ts/2 z2,   w_dot_hat = z2

Euler's chain lags: on a ramp ``w`` the state ``z1`` trails by ``Ts/2 w'``
(a bias proportional to ``w'``, which no bound on ``w''`` limits), and the
output combination removes exactly that.  What this gives, shown by the
tests and docs/digital.md:

- no chattering: the set-valued ``Sign(0) = [-1, 1]`` is resolved by the
  implicit step; on a constant disturbance the estimate is exact to
  rounding (the explicit scheme's ``z2`` jumps by ``+-Ts k2`` every
  sample), and once ``sigma = 0`` an error in ``(z1, z2)`` dies in two
  samples (the zero dynamics of the backward-Euler chain are deadbeat);
- no bias: for ``w`` with constant ``w'' = J``, ``|J| <= k2``, the steady
  errors are ``w_hat - w = -J Ts^2/3``, ``w_dot_hat - w' = -J Ts`` and
  ``xbar_hat = xbar``: bounded by ``L Ts^(3-i)`` whatever ``w`` and ``w'``
  are, the asymptotic accuracy of the sampled differentiator;
  constant and ramp disturbances are estimated exactly.

These are the two properties R. Seeber demands of a *proper* implicit
discretisation of the differentiator ("Proper implicit discretization of
arbitrary-order robust exact differentiators", arXiv:2404.02770, the
IRED): implicit Euler with outputs computed as linear combinations of the
state variables.  The coefficients here (``w_hat = z1 + Ts/2 z2``) are
ahvctl's own derivation for eq. (15) and have not been checked against the
paper's general formula.  Why not integrate the chain exactly instead
(Taylor propagation, which needs no output correction): then enforcing
``sigma+ = 0`` every sample leaves the error in ``(z1, z2)`` to the
sampling zeros of a zero-order-hold triple integrator, ``-2 +- sqrt(3)``,
one of them outside the unit circle; ahvctl's first version did that and
chattered at half the sampling rate in the closed loop (docs/digital.md).

The known part ``F`` over a sample is the trapezoidal mean of the
nominal model's ``p^T (f(x) + g(x) u)`` at both ends, with the input held
over the sample: ``(F(x_k, u_k) + F(x_(k+1), u_k)) / 2``, both available at
t_(k+1).  Holding ``F(x_k, u_k)`` alone would put ``Ts/2 F'`` into the
estimate of w (a bias proportional to how fast the state moves, 0.5 % of
the disturbance in the Fig. 2 study, measured); the trapezoid leaves
``O(Ts^2)``.  At the first sample the block outputs its (Remark-3) state.

The simulator
-------------
python-control's ``input_output_response`` runs one time base, so a
continuous plant with discrete blocks needs a loop of its own
(:func:`simulate_sampled`).  The loop is split in two interconnects, wired
by signal name: the *continuous part* (plant; with ``actuators`` the
elevator and throttle limit; with ``sensors`` the sensor block; with
``observer='continuous'`` today's NDO) and the *discrete part* (observer and
controller, ``dt = Ts``).  At each sample ``t_k``:

1. the continuous part's outputs (state, measured state, actual inputs,
   continuous estimates) are sampled and, with the commands, form the
   discrete part's inputs ``u_d[k]``;
2. the discrete part gives its outputs ``y_d[k] = h(x_d[k], u_d[k])`` (its
   blocks in dependency order, :func:`ahvctl.tools.interconnect.scheduled`) and
   its next state ``x_d[k+1] = f(x_d[k], u_d[k])``: the blocks' own
   update and output functions, as ``input_output_response`` would call
   them for a discrete system;
3. the commands among ``y_d[k]`` are held over ``[t_k, t_(k+1))`` and the
   continuous part is integrated by :class:`ahvctl.tools.solvers.RK4` in steps
   of ``dt`` (``Ts`` a whole multiple of ``dt``), split at the
   thrust-branch switch as in :func:`ahvctl.simulate`; no step straddles a
   sample instant, so no RK4 stage sees the held input jump.

Disturbances are evaluated at the RK4 stage times of each step (one
vectorised call), a jump falling on the step grid taken from the side the
step lies on.  Outputs are on the grid ``0, dt, ..., t_final``: the
continuous part's at the grid time, the discrete part's as held there.
"""

from __future__ import annotations

import math
import numbers
import textwrap
from dataclasses import dataclass
from math import copysign, sqrt

import control as ct
import numpy as np

from ..blocks.actuators import (
    COMMANDED,
    MEASURED,
    ActuatorLimits,
    SensorNoise,
    check_trim_within,
    elevator_system,
    engine_limit_system,
    sensor_system,
)
from ..blocks.controllers import Gains, controller_system
from ..blocks.observer import _gains, observer_system, remark3_initial_state
from ..blocks.plant import plant_system
from ..constants import (
    COMMAND_NAMES,
    DEFAULT_COMMAND,
    DEFAULT_DT,
    DISTURBANCE_NAMES,
    INPUT_NAMES,
    NDO_L,
    NDO_LAMBDA,
    NDO_STATES,
    STATE_NAMES,
    W_DOT_HAT,
    XBAR_HAT,
    XBAR_INDEX,
    XBAR_NAMES,
)
from ..errors import SimulationError, check_choice
from ..model.equations import thrust_switch
from ..model.numeric import nominal_rhs
from ..tools.interconnect import declare_feedthrough, feedthrough, scheduled
from ..tools.solvers import RK4
from .prepare import output_order, sample_signal, time_grid
from .loop import CONTROLLERS, OBSERVER_INPUTS, _renamed, block_compensation

__all__ = ["OBSERVER_METHODS", "SampledLoop", "check_sample_time",
           "discrete_controller_system", "discrete_observer_system",
           "implicit_ndo_estimates", "implicit_ndo_step", "sampled_loop",
           "simulate_sampled",
           "KNOWN_PART", "Z1_STATES", "DIAGRAM", "known_part"]

#: Observers of the sampled loop: discrete (forward Euler or implicit) or
#: the continuous NDO integrated with the plant.
OBSERVER_METHODS = ("implicit", "explicit", "continuous")
#: States of the implicit observer holding the known part of xbar'.
KNOWN_PART = tuple(f"F_{n}" for n in XBAR_NAMES)
#: States of the implicit observer holding the input of the last sample,
#: and whether a sample has been processed.
HELD_INPUT = ("held_delta_e", "held_beta_c")
STARTED = "started"
#: States of the implicit observer whose combination gives w_hat.
Z1_STATES = tuple(f"z1_{n}" for n in XBAR_NAMES)
#: The sampled loop, as drawn in the module docstring.
DIAGRAM = """\
          discrete part (dt = Ts)                 continuous part
     +-----------------------------+ ZOH   +-----------------------------+
yr ->| controller <-- w_hat -- ndo |------>| (actuators) --> plant  ---+ |--> x(t)
     |     ^                   ^   | u[k]  |                  (sensors)| |
     +-----|-------------------|---+       +---------------------------|-+
           +---- x[k] ---------+------<-- sample at t_k = k Ts <-------+"""
if __doc__:         # python -OO strips docstrings
    __doc__ = __doc__.replace("{DIAGRAM}", textwrap.indent(DIAGRAM, "    "))

#: Newton on the cubic stops when a step is below this fraction of rho.
_NEWTON_RTOL = 4.0 * np.finfo(float).eps
_NEWTON_MAXITER = 100


# ---------------------------------------------------------------------------
# the implicit step (one channel, plain floats)
# ---------------------------------------------------------------------------
def _cubic_root(a: float, b: float, E: float) -> float:
    """The positive root of ``rho^3 + a rho^2 + b rho = E`` (a, b >= 0, E > 0).

    Newton's method from the smallest of the bounds ``E^(1/3)``,
    ``sqrt(E/a)``, ``E/b`` (each term alone is at most E, and the largest
    term is at least E/3, so the start is within a factor 3 of the root).
    The cubic is convex and increasing on rho > 0: the iterates decrease
    monotonically to the root.  Stops when a step is below
    ``_NEWTON_RTOL * rho`` or makes no progress in floating point.
    """
    r = E ** (1.0 / 3.0)
    if a > 0.0:
        r = min(r, sqrt(E / a))
    if b > 0.0:
        r = min(r, E / b)
    for _ in range(_NEWTON_MAXITER):
        q = ((r + a) * r + b) * r - E
        if q <= 0.0:
            return r
        step = q / ((3.0 * r + 2.0 * a) * r + b)
        if not step > _NEWTON_RTOL * r:
            return r - step
        r -= step
    raise ArithmeticError(f"Newton did not converge on rho^3 + {a:g} rho^2 "
                          f"+ {b:g} rho = {E:g}")


def implicit_ndo_step(z0: float, z1: float, z2: float, F: float, y: float,
                      Ts: float, k0: float, c1: float, k2: float
                      ) -> tuple[float, float, float]:
    """One sample of the implicit discretisation of eq. (15), one channel.

    Parameters
    ----------
    z0, z1, z2 : float
        The observer's state after the previous sample (module docstring:
        ``z0 = xbar_hat``, ``z1``, ``z2 = w_dot_hat``).
    F : float
        Known part of xbar' over the sample (held).
    y : float
        The new measurement xbar(t_k).
    Ts : float
        Sample time [s].
    k0, c1, k2 : float
        Injection gains ``lambda0 L^(1/3)``, ``lambda1 L^(1/2) sqrt(k0)``,
        ``lambda2 L``.

    Returns
    -------
    (z0, z1, z2) after the sample; the estimates are ``xbar_hat = z0``,
    ``w_hat = z1 + Ts/2 z2``, ``w_dot_hat = z2``.
    """
    e = (z0 + Ts * (F + z1) + Ts * Ts * z2) - y
    c = Ts * Ts * Ts * k2
    if abs(e) <= c:             # on the sliding set: sigma = 0, s in [-1, 1]
        s = e / c
        sigma = psi1 = 0.0
    else:
        rho = _cubic_root(Ts * k0, Ts * Ts * c1, abs(e) - c)
        s = copysign(1.0, e)
        psi1 = s * rho
        sigma = psi1 * rho * rho
    z2n = z2 - Ts * k2 * s
    return y + sigma, z1 + Ts * (z2n - c1 * psi1), z2n


def implicit_ndo_estimates(z0: float, z1: float, z2: float, Ts: float
                           ) -> tuple[float, float, float]:
    """The estimates (xbar_hat, w_hat, w_dot_hat) from the implicit
    observer's state: ``(z0, z1 + Ts/2 z2, z2)`` (module docstring)."""
    return z0, z1 + 0.5 * Ts * z2, z2


def known_part(x, u) -> list[float]:
    """The known part of xbar' = p^T (f(x) + g(x) u), nominal model, d = 0.

    What the NDO's model predicts for the observed states (V, gamma, h,
    alpha, q, beta_dot) at state ``x`` (7) and input ``u`` (2); the lumped
    disturbance is the rest of xbar'.  The same generated function the
    plant and the continuous NDO evaluate.
    """
    F = nominal_rhs(x, u)
    return [F[j] for j in XBAR_INDEX]


# ---------------------------------------------------------------------------
# the blocks
# ---------------------------------------------------------------------------
def check_sample_time(sample_time, dt: float | None = None,
                      t_final: float | None = None) -> float:
    """Validate a sample time, optionally against a plant step and horizon.

    Raises
    ------
    ValueError
        If ``sample_time`` is not positive and finite, is not a whole
        multiple of ``dt``, or does not divide ``t_final`` into whole
        samples.
    """
    if not (isinstance(sample_time, numbers.Real)
            and not isinstance(sample_time, (bool, np.bool_))
            and math.isfinite(sample_time) and sample_time > 0):
        raise ValueError(f"sample time Ts must be a positive finite number of "
                         f"seconds, got {sample_time!r}")
    Ts = float(sample_time)
    for name, span, what in (("dt", dt, "a whole multiple of the plant's "
                              "step dt"), ("t_final", t_final,
                                           "a divisor of the horizon")):
        if span is None:
            continue
        ratio = Ts / span if name == "dt" else span / Ts
        if round(ratio) < 1 or abs(ratio - round(ratio)) > 1e-9 * ratio:
            raise ValueError(
                f"sample time Ts = {Ts:g} s must be {what} ({name} = "
                f"{span:g} s; ratio {ratio:g})")
    return Ts


def discrete_observer_system(method: str = "implicit",
                             sample_time: float = DEFAULT_DT,
                             ndo_lambda=NDO_LAMBDA, ndo_L=NDO_L,
                             name: str = "ndo") -> ct.NonlinearIOSystem:
    """The NDO of eq. (15) as a discrete-time block (``dt = sample_time``).

    Parameters
    ----------
    method : {'implicit', 'explicit'}
        ``'explicit'``: forward Euler of the continuous observer (its own
        update function); ``'implicit'``: the proper implicit
        discretisation of the module docstring.
    sample_time : float
        Ts [s].
    ndo_lambda, ndo_L : optional
        Observer gains, as :func:`ahvctl.blocks.observer.observer_system`.
    name : str
        System name.

    Returns
    -------
    control.NonlinearIOSystem
        Discrete block; signals in the module banner.  Start it with
        :func:`ahvctl.blocks.observer.remark3_initial_state` over its state labels
        (Remark 3; the implicit block's other states start at zero, and
        its first output is its state: the Remark-3 estimates at t = 0).
    """
    Ts = check_sample_time(sample_time)
    if method not in ("implicit", "explicit"):
        raise ValueError(f"unknown discrete observer {method!r}; valid: "
                         "implicit, explicit (or 'continuous' in "
                         "sampled_loop)")
    # the continuous block validates the gains and gives eq. (15)'s rhs
    cont = observer_system(ndo_lambda, ndo_L)
    params = dict(cont.params)
    inputs = list(STATE_NAMES + INPUT_NAMES)
    if method == "explicit":
        f = cont.updfcn

        def update(t, s, u, params):
            return s + Ts * np.asarray(f(t, s, u, params))

        block = ct.nlsys(update, None, dt=Ts, name=name, inputs=inputs,
                         states=list(NDO_STATES), outputs=list(NDO_STATES),
                         params=params)
        return declare_feedthrough(block, False)

    memo: dict = {}

    def estimate(s, u, params):
        """(state z0, z1, z2 after the sample, outputs) from the state s
        and the sampled state in u; memoised, since the output and the
        update function of one sample both need it."""
        key = (s.tobytes(), u[:7].tobytes(), id(params))
        if memo.get("key") != key:
            k0, k1, k2 = _gains(tuple(params.get("ndo_lambda", NDO_LAMBDA)),
                                tuple(params.get("ndo_L", NDO_L)))
            sl = s.tolist()
            x = u[:7].tolist()
            z = sl[:18]
            if sl[26]:          # a sample was processed: step to this one
                F_end = known_part(x, sl[24:26])
                for i, j in enumerate(XBAR_INDEX):
                    z[i], z[6 + i], z[12 + i] = implicit_ndo_step(
                        sl[i], sl[6 + i], sl[12 + i],
                        0.5 * (sl[18 + i] + F_end[i]), x[j], Ts,
                        k0[i], k1[i] * sqrt(k0[i]), k2[i])
            out = [0.0] * 18
            for i in range(6):
                out[6 + i], out[i], out[12 + i] = implicit_ndo_estimates(
                    z[i], z[6 + i], z[12 + i], Ts)
            memo.update(key=key, z=z, out=out)
        return memo["z"], memo["out"]

    def output(t, s, u, params):
        return estimate(s, u, params)[1]

    def update(t, s, u, params):
        ul = u.tolist()
        return (estimate(s, u, params)[0] + known_part(ul[:7], ul[7:9])
                + ul[7:9] + [1.0])

    block = ct.nlsys(update, output, dt=Ts, name=name, inputs=inputs,
                     states=list(XBAR_HAT + Z1_STATES + W_DOT_HAT + KNOWN_PART
                                 + HELD_INPUT + (STARTED,)),
                     outputs=list(NDO_STATES), params=params)
    direct = np.zeros((18, 9), dtype=bool)
    direct[:, :7] = True            # the sampled state, not the input u
    return declare_feedthrough(block, direct)


def discrete_controller_system(compensation: str = "full",
                               gains: Gains | None = None,
                               sample_time: float = DEFAULT_DT,
                               delay: bool = False,
                               name: str = "controller",
                               backend: str | None = None
                               ) -> ct.NonlinearIOSystem:
    """The law of eq. (18) as a discrete-time block (``dt = sample_time``).

    Parameters
    ----------
    compensation : {'full', 'naive', 'none'}
        As :func:`ahvctl.blocks.controllers.controller_system` (whose output
        function this block calls).
    gains : Gains, optional
    sample_time : float
        Ts [s].
    delay : bool
        One sample of computation delay: the law computed at t_k is held
        from t_(k+1) (states ``u_delta_e, u_beta_c``, started at the trim
        input by :func:`simulate_sampled`).  Default False: applied at t_k.
    name : str
    backend : {'numba', 'python'}, optional

    Returns
    -------
    control.NonlinearIOSystem
    """
    Ts = check_sample_time(sample_time)
    cont = controller_system(compensation, gains, backend=backend)
    law = cont.outfcn
    common = dict(dt=Ts, name=name, inputs=list(cont.input_labels),
                  outputs=list(cont.output_labels), params=dict(cont.params))
    if not delay:
        return declare_feedthrough(ct.nlsys(None, law, **common), True)

    def update(t, x, u, params):
        return law(t, x, u, params)

    block = ct.nlsys(update, None, states=["u_delta_e", "u_beta_c"], **common)
    return declare_feedthrough(block, False)


# ---------------------------------------------------------------------------
# the loop
# ---------------------------------------------------------------------------
@dataclass
class SampledLoop:
    """A continuous part and a discrete part, wired by signal name.

    Attributes
    ----------
    continuous : control.InterconnectedSystem
        Inputs: the held signals (``held``) and ``d1..d6``.
    discrete : control.InterconnectedSystem
        ``dt = sample_time``; inputs: the sampled signals (``sampled``) and
        ``yr_V, yr_h``.
    held : tuple of str
        Discrete outputs held (ZOH) as continuous inputs.
    sampled : tuple of str
        Continuous outputs sampled as discrete inputs.
    sample_time : float
    name : str
    """

    continuous: ct.InterconnectedSystem
    discrete: ct.InterconnectedSystem
    held: tuple
    sampled: tuple
    sample_time: float
    name: str

    def __post_init__(self):
        c_out, d_out = self.continuous.output_labels, self.discrete.output_labels
        for names, where, what in ((self.held, d_out, "discrete"),
                                   (self.sampled, c_out, "continuous")):
            missing = [n for n in names if n not in where]
            if missing:
                raise ValueError(f"{self.name}: signal(s) {missing} are not "
                                 f"outputs of the {what} part")
        c_in = list(self.continuous.input_labels)
        if c_in != list(self.held) + list(DISTURBANCE_NAMES):
            raise ValueError(f"{self.name}: the continuous part's inputs must "
                             f"be {list(self.held)} + d1..d6, got {c_in}")
        d_in = list(self.discrete.input_labels)
        if d_in != list(self.sampled) + list(COMMAND_NAMES):
            raise ValueError(f"{self.name}: the discrete part's inputs must "
                             f"be {list(self.sampled)} + yr_V, yr_h, got {d_in}")
        if not (self.discrete.dt == self.sample_time):
            raise ValueError(f"{self.name}: the discrete part has dt = "
                             f"{self.discrete.dt}, not Ts = {self.sample_time}")


def _check_discrete(block, role: str, Ts: float) -> None:
    dt = block.dt
    if not block.isdtime(strict=True) or dt is True or \
            abs(float(dt) - Ts) > 1e-9 * Ts:
        raise ValueError(f"{role} block {block.name!r} must be discrete with "
                         f"dt = Ts = {Ts:g} s, has dt = {dt}")


def sampled_loop(controller="ndobc", perturbations=None, *,
                 sample_time: float = DEFAULT_DT, observer: str = "implicit",
                 delay: bool = False, gains: Gains | None = None,
                 ndo_lambda=NDO_LAMBDA, ndo_L=NDO_L,
                 actuators: ActuatorLimits | None = None,
                 sensors: SensorNoise | None = None,
                 observer_input: str = "actual",
                 name: str | None = None,
                 backend: str | None = None) -> SampledLoop:
    """The sampled-data loop: Fig. 1 with a digital controller and observer.

    Parameters
    ----------
    controller : {'ndobc', 'baseline', 'naive'} or control.NonlinearIOSystem
        A name, or a discrete block of one's own (``dt = sample_time``,
        inputs ``V ... beta_dot, yr_V, yr_h`` [, ``w_hat1..6``], outputs
        ``delta_e, beta_c``).
    perturbations : optional
        Plant perturbations (:func:`ahvctl.model.perturbation_dict`).
    sample_time : float
        Ts [s] of the discrete blocks.
    observer : {'implicit', 'explicit', 'continuous'} or control.NonlinearIOSystem
        The discrete NDO (:func:`discrete_observer_system`), today's
        continuous NDO integrated with the plant and sampled by the
        controller, or a discrete block of one's own (inputs ``V ...
        beta_dot, delta_e, beta_c``, outputs including ``w_hat1..6``).
        Ignored for the baseline.
    delay : bool
        One sample of computation delay in the controller.
    gains, ndo_lambda, ndo_L : optional
        Controller and observer gains (default: the paper's).
    actuators, sensors, observer_input : optional
        As :func:`ahvctl.sim.loop.closed_loop`: the actuators are continuous
        (they act on the held commands), the sensors are sampled.
    name : str, optional
    backend : {'numba', 'python'}, optional

    Returns
    -------
    SampledLoop
    """
    Ts = check_sample_time(sample_time)
    check_choice("observer_input", observer_input, OBSERVER_INPUTS)
    if isinstance(observer, str):
        check_choice("observer", observer, OBSERVER_METHODS)
    if isinstance(controller, str):
        compensation = CONTROLLERS[check_choice("controller", controller,
                                                CONTROLLERS)]
        ctrl = discrete_controller_system(compensation, gains, Ts, delay,
                                          backend=backend)
        label = controller
    else:
        ctrl, label = controller, controller.name
        _check_discrete(ctrl, "controller", Ts)
        compensation = block_compensation(ctrl)
    measured = dict(zip(STATE_NAMES, MEASURED)) if sensors else {}
    commanded = dict(zip(INPUT_NAMES, COMMANDED)) if actuators else {}

    cont_blocks = [plant_system(perturbations, backend=backend)]
    cont_out = list(STATE_NAMES)
    disc_blocks = []
    if actuators:
        cont_blocks += [elevator_system(actuators),
                        engine_limit_system(actuators)]
        cont_out += list(INPUT_NAMES) + ["delta_e_rate"]
    if sensors:
        cont_blocks.append(sensor_system(sensors))
        cont_out += list(MEASURED)
    if compensation != "none":
        seen = dict(measured)
        if observer_input == "command":
            seen.update(commanded)
        if observer == "continuous":
            ndo = _renamed(observer_system(ndo_lambda, ndo_L, backend=backend),
                           inputs=seen)
            cont_blocks.append(ndo)
            cont_out += list(ndo.output_labels)
        else:
            ndo = (discrete_observer_system(observer, Ts, ndo_lambda, ndo_L)
                   if isinstance(observer, str) else observer)
            _check_discrete(ndo, "observer", Ts)
            disc_blocks.append(_renamed(ndo, inputs=seen))
    disc_blocks.append(_renamed(ctrl, inputs=measured, outputs=commanded))
    held = tuple(commanded.get(n, n) for n in INPUT_NAMES)
    produced = {n for b in disc_blocks for n in b.output_labels}
    needed = [n for b in disc_blocks for n in b.input_labels
              if n not in produced and n not in COMMAND_NAMES]
    sampled = tuple(dict.fromkeys(needed))
    missing = [n for n in sampled if n not in cont_out]
    if missing:
        raise ValueError(f"inputs {missing} of the discrete blocks are not "
                         f"signals of the continuous part {cont_out}")
    disc_out = list(held) + [n for b in disc_blocks for n in b.output_labels
                             if n not in held]
    label = name or f"ahv_{label}_sampled"
    continuous = scheduled(ct.interconnect(
        cont_blocks, inputs=list(held + DISTURBANCE_NAMES), outputs=cont_out,
        name=f"{label}_continuous"))
    discrete = scheduled(ct.interconnect(
        disc_blocks, inputs=list(sampled + COMMAND_NAMES),
        outputs=list(dict.fromkeys(disc_out)), dt=Ts,
        name=f"{label}_discrete"))
    return SampledLoop(continuous, discrete, held, sampled, Ts, label)


# ---------------------------------------------------------------------------
# the simulator
# ---------------------------------------------------------------------------
def simulate_sampled(controller="ndobc", *, sample_time: float = DEFAULT_DT,
                     observer: str | None = None, delay: bool = False,
                     t_final: float = 150.0, dt: float | None = None,
                     command=DEFAULT_COMMAND, disturbance=None,
                     perturbations=None, x0=None,
                     loop: SampledLoop | None = None,
                     params: dict | None = None,
                     resolve_switches: bool = True, breakpoints=(),
                     actuators: ActuatorLimits | None = None,
                     sensors: SensorNoise | None = None,
                     observer_input: str = "actual") -> ct.TimeResponseData:
    """Simulate the sampled-data loop from trim.

    Parameters
    ----------
    controller : str or control.NonlinearIOSystem
        As :func:`sampled_loop` (ignored if ``loop`` is given).
    sample_time : float
        Ts [s]: a whole multiple of ``dt`` that divides ``t_final``.
    observer : {'implicit', 'explicit', 'continuous'}, optional
        As :func:`sampled_loop` (default ``'implicit'``).
    delay : bool
        One sample of computation delay.
    t_final : float
        Horizon [s].
    dt : float, optional
        Plant RK4 step and output grid [s]; default ``min(Ts, 0.01)``.
    command, disturbance, perturbations, x0, params, actuators, sensors,
    observer_input :
        As :func:`ahvctl.simulate`.
    breakpoints : sequence of float
        Times [s] where the disturbance jumps; each must lie on the step
        grid ``k dt`` (where a step starts, the disturbance is read on the
        step's side, so no step straddles a jump).
    resolve_switches : bool
        Split RK4 steps at the thrust-branch switch (default True).
    loop : SampledLoop, optional
        A loop from :func:`sampled_loop` to use instead of building one
        (then the loop's own options hold: giving ``perturbations``,
        ``observer``, ``delay``, ``actuators``, ``sensors`` or
        ``observer_input`` too is refused).

    Returns
    -------
    control.TimeResponseData
        As :func:`ahvctl.simulate`: outputs the plant state, ``delta_e,
        beta_c``, ``w_hat1..6``, ``delta_e_cmd, beta_c_cmd`` and further
        signals; states: the continuous part's, then the discrete part's
        (as held); inputs ``yr_V, yr_h, d1..d6``.

    Raises
    ------
    ValueError
        A bad sample time (non-positive, not a multiple of dt, not dividing
        the horizon), horizon, command or disturbance.
    SimulationError
        If the run diverges (``EnvelopeError`` when the state leaves the
        envelope); the message gives the time.
    """
    from ..blocks.trim import trim

    Ts = check_sample_time(sample_time)
    dt = float(min(Ts, DEFAULT_DT) if dt is None else dt)
    T = time_grid(t_final, dt)
    check_sample_time(Ts, dt, t_final)
    if loop is None:
        loop = sampled_loop(controller, perturbations, sample_time=Ts,
                            observer=observer or "implicit", delay=delay,
                            actuators=actuators, sensors=sensors,
                            observer_input=observer_input)
    elif any(v for v in (perturbations is not None, observer, delay,
                         actuators, sensors, observer_input != "actual")):
        raise ValueError("with a prebuilt loop, give perturbations, observer, "
                         "delay, actuators, sensors and observer_input to "
                         "sampled_loop() instead")
    elif abs(loop.sample_time - Ts) > 1e-9 * Ts:
        raise ValueError(f"the loop's sample time is {loop.sample_time:g} s, "
                         f"not {Ts:g} s")
    for b in breakpoints:
        k = round(float(b) / dt)
        if abs(k * dt - float(b)) > 1e-9 * max(1.0, abs(float(b))):
            raise ValueError(f"disturbance jump at t = {b:g} s is not on the "
                             f"plant's step grid (dt = {dt:g} s); the "
                             "sampled-data simulator resolves jumps only "
                             "at step boundaries")
    per = round(Ts / dt)                  # plant steps per sample
    nominal = trim()
    if actuators is not None:
        check_trim_within(actuators, *nominal.u)
    x_plant = nominal.x if x0 is None else np.asarray(x0, dtype=float)
    if x_plant.shape != (7,) or not np.all(np.isfinite(x_plant)):
        raise ValueError(f"x0 must be 7 finite plant states "
                         f"({', '.join(STATE_NAMES)}), got {x_plant}")
    cont, disc = loop.continuous, loop.discrete
    xc = _initial_state(cont, x_plant, nominal.u)
    xd = _initial_state(disc, x_plant, nominal.u)
    for sys_ in (cont, disc):
        sys_._update_params(params or {})

    # signals: commands on the grid; disturbances at the RK4 stage times,
    # a jump at a grid time taken from the side of the step
    yr = sample_signal(command, T, 2, "command")
    n = len(T) - 1
    eps = 1e-9 * dt
    stage_t = np.empty(3 * n)
    stage_t[0::3] = T[:-1] + eps
    stage_t[1::3] = 0.5 * (T[:-1] + T[1:])
    stage_t[2::3] = T[1:] - eps
    D = sample_signal(disturbance, stage_t, 6, "disturbance").T.reshape(n, 3, 6)
    D_grid = sample_signal(disturbance, T, 6, "disturbance")

    c_out = list(cont.output_labels)
    sample_idx = [c_out.index(s) for s in loop.sampled]
    d_out = list(disc.output_labels)
    held_idx = [d_out.index(s) for s in loop.held]
    # the hold starts at the trim input (delta_e, beta_c or their commands)
    held = (np.array(nominal.u, dtype=float) if len(loop.held) == 2
            else np.zeros(len(loop.held)))
    # continuous outputs that feed through from the held input (a throttle
    # limit's beta_c): sampled again once the new commands are held
    ft = feedthrough(cont)
    ft = (np.ones((cont.noutputs, len(loop.held)), dtype=bool) if ft is None
          else np.asarray(ft)[:, :len(loop.held)])
    feeds = bool(ft.any())                  # some output, e.g. beta_c
    refeed = bool(ft[sample_idx].any())     # some sampled output
    cur = {"j": 0}

    def fun(t, y):
        j = cur["j"]
        t0 = T[j]
        theta = (t - t0) / dt               # 0 .. 1 within step j
        Dj = D[j]
        if theta <= 0.5:
            d = Dj[0] + (2.0 * theta) * (Dj[1] - Dj[0])
        else:
            d = Dj[1] + (2.0 * theta - 1.0) * (Dj[2] - Dj[1])
        return cont._rhs(t, y, np.concatenate([held, d]))

    switches = []
    if resolve_switches:
        k_beta = list(cont.state_labels).index("plant_beta")
        switches = [lambda t, y: thrust_switch(y[k_beta])]
    solver = RK4(fun, 0.0, xc, float(T[-1]), dt=dt, switches=switches)

    Yc = np.empty((cont.noutputs, len(T)))
    Yd = np.empty((disc.noutputs, len(T)))
    Xc = np.empty((cont.nstates, len(T)))
    Xd = np.empty((disc.nstates, len(T)))
    yd = None
    for j in range(len(T)):
        t = float(T[j])
        uc = np.concatenate([held, D_grid[:, j]])
        if j % per == 0:                      # a sample instant
            yc = cont._out(t, xc, uc)
            ud = np.concatenate([yc[sample_idx], yr[:, j]])
            try:
                yd = disc._out(t, xd, ud)
                held = yd[held_idx]
                uc = np.concatenate([held, D_grid[:, j]])
                if feeds:
                    yc = cont._out(t, xc, uc)       # with the new hold
                if refeed:
                    # the discrete outputs cannot depend on these signals
                    # (that would be an algebraic loop across the hold);
                    # the update reads them as they are over the sample
                    ud = np.concatenate([yc[sample_idx], yr[:, j]])
                xd_next = disc._rhs(t, xd, ud) if disc.nstates else xd
            except (ArithmeticError, ValueError) as exc:
                if isinstance(exc, ValueError) and \
                        "math domain" not in str(exc):
                    raise       # SingularDecouplingError, bad input: as is
                raise SimulationError(
                    f"{loop.name}: the discrete blocks failed at t = {t:.4f} s "
                    f"({type(exc).__name__}: {exc}); the run diverged",
                    t=t) from None
        else:                                 # between samples
            yc = cont._out(t, xc, uc)
        Xc[:, j], Xd[:, j], Yd[:, j] = xc, xd, yd
        Yc[:, j] = yc
        if j == len(T) - 1:
            break
        cur["j"] = j
        while solver.t < T[j + 1] - 0.5 * eps:
            solver.step()
            if solver.status == "failed":
                raise SimulationError(f"{loop.name}: {solver.message}",
                                      t=float(solver.t))
        xc = solver.y
        if (j + 1) % per == 0:
            xd = xd_next
    return _response(loop, T, Yc, Yd, Xc, Xd, np.vstack([yr, D_grid]))


def _initial_state(sys_, x_plant, u_trim) -> np.ndarray:
    """Remark 3 for observers, the plant at x_plant, actuator and held
    controller states at the trim input."""
    X0 = remark3_initial_state(x_plant, sys_.state_labels)
    for k, label in enumerate(sys_.state_labels):
        if "xbar_hat_" in label:
            continue
        if label.endswith("_delta_e"):
            X0[k] = u_trim[0]
        elif label.endswith("_beta_c"):
            X0[k] = u_trim[1]
    return X0


def _response(loop: SampledLoop, T, Yc, Yd, Xc, Xd, U) -> ct.TimeResponseData:
    """Outputs in the order of :func:`ahvctl.simulate`'s."""
    c_out = list(loop.continuous.output_labels)
    d_out = list(loop.discrete.output_labels)
    rows = {n: Yd[i] for i, n in enumerate(d_out)}
    rows.update({n: Yc[i] for i, n in enumerate(c_out)})   # actual beats held
    labels, Y = output_order(rows, len(T), exclude=MEASURED)
    return ct.TimeResponseData(
        T, Y, np.vstack([Xc, Xd]), U, output_labels=labels,
        state_labels=list(loop.continuous.state_labels)
        + list(loop.discrete.state_labels),
        input_labels=list(COMMAND_NAMES + DISTURBANCE_NAMES),
        sysname=loop.name, title=f"ahvctl sampled-data simulation of "
        f"{loop.name} (Ts = {loop.sample_time:g} s)", return_x=True)
