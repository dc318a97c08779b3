"""The paper's controller and observer as discrete-time blocks (dt = Ts).

A flight computer samples the (measured) state every ``Ts`` seconds,
computes, and holds its commands until the next sample.  The blocks here
are the discrete forms of the continuous ones, made from their own
functions: the law is the continuous controller's output function; the
explicit NDO is forward Euler of the continuous NDO's right side; the
implicit NDO is the proper implicit discretisation below.  The
sampled-data loop (:func:`ahvctl.sim.loop.sampled_loop`) runs them
against the continuous plant (:mod:`ahvctl.sim.sampled`).

The blocks and their signals::

    # --------------------------------------------------------------------------
    # Block ``ndo``, method 'explicit'  (ct.NonlinearIOSystem, dt = Ts, 18 states)
    #
    #   states   w_hat1..6, xbar_hat_*, w_dot_hat1..6 at sample k (as the
    #            continuous NDO, ahvctl.blocks.observer)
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
most 6 steps, measured over that range).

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
one of them outside the unit circle: such a scheme chatters at half the
sampling rate in the closed loop (docs/digital.md).

The known part ``F`` over a sample is the trapezoidal mean of the
nominal model's ``p^T (f(x) + g(x) u)`` at both ends, with the input held
over the sample: ``(F(x_k, u_k) + F(x_(k+1), u_k)) / 2``, both available at
t_(k+1).  Holding ``F(x_k, u_k)`` alone would put ``Ts/2 F'`` into the
estimate of w (a bias proportional to how fast the state moves, 0.5 % of
the disturbance in the Fig. 2 study, measured); the trapezoid leaves
``O(Ts^2)``.  At the first sample the block outputs its (Remark-3) state.
"""

from __future__ import annotations

import math
import numbers
from math import copysign, sqrt

import control as ct
import numpy as np

from ..constants import (
    DEFAULT_DT,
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
from ..errors import InputError, check_choice
from ..model.numeric import nominal_rhs
from ..tools.declarations import declare_feedthrough
from .controllers import Gains, controller_system
from .observer import ndo_gains, observer_system

__all__ = ["check_sample_time", "discrete_controller_system",
           "discrete_observer_system", "implicit_ndo_estimates",
           "implicit_ndo_step", "known_part", "KNOWN_PART", "Z1_STATES",
           "HELD_INPUT", "STARTED"]

#: States of the implicit observer holding the known part of xbar'.
KNOWN_PART = tuple(f"F_{n}" for n in XBAR_NAMES)
#: States of the implicit observer holding the input of the last sample,
#: and whether a sample has been processed.
HELD_INPUT = ("held_delta_e", "held_beta_c")
STARTED = "started"
#: States of the implicit observer whose combination gives w_hat.
Z1_STATES = tuple(f"z1_{n}" for n in XBAR_NAMES)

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
        raise InputError(f"sample time Ts must be a positive finite number of "
                         f"seconds, got {sample_time!r}")
    Ts = float(sample_time)
    for name, span, what in (("dt", dt, "a whole multiple of the plant's "
                              "step dt"), ("t_final", t_final,
                                           "a divisor of the horizon")):
        if span is None:
            continue
        ratio = Ts / span if name == "dt" else span / Ts
        if round(ratio) < 1 or abs(ratio - round(ratio)) > 1e-9 * ratio:
            raise InputError(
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
        check_choice("discrete observer", method, ("implicit", "explicit"),
                     note=" (or 'continuous' in sampled_loop)")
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
            k0, k1, k2 = ndo_gains(tuple(params.get("ndo_lambda", NDO_LAMBDA)),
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


def _jit(f):            # in the generated module: numba.njit and its forms
    return f


_jit_inline = _jit_noref = _jit


# --- kernels ---
# The implicit NDO's step (from ahvctl/blocks/discrete.py), also compiled
# into the batch engine's sampled-data loop.
#: Newton on the cubic stops when a step is below this fraction of rho.
_NEWTON_RTOL = 4.0 * np.finfo(float).eps
_NEWTON_MAXITER = 100


@_jit_inline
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
    raise ArithmeticError("Newton's method did not converge on the implicit "
                          "NDO's cubic")


@_jit_inline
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
