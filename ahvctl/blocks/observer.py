"""Finite-time nonlinear disturbance observer (paper eq. 15).

The block and its signals::

    # --------------------------------------------------------------------------
    # Block ``ndo``  (ct.NonlinearIOSystem, continuous time, 18 states)
    #
    #   states   w_hat1..6        z1: estimate of the lumped disturbance w
    #            xbar_hat_V, xbar_hat_gamma, xbar_hat_h, xbar_hat_alpha,
    #            xbar_hat_q, xbar_hat_beta_dot
    #                             z0: estimate of xbar = p^T x
    #            w_dot_hat1..6    z2: estimate of w'
    #   inputs   V, gamma, h, alpha, q, beta, beta_dot (plant state),
    #            delta_e, beta_c (control)
    #   outputs  the states, under the same names
    #   params   ndo_lambda = (lambda0, lambda1, lambda2), default (3, 1.5, 1.1)
    #            ndo_L = (L_1..L_6) for (V, gamma, h, alpha, q, beta_dot),
    #            default (10, 0.01, 100, 0.5, 1, 5)
    # --------------------------------------------------------------------------

For each channel i (xbar_i, with Lipschitz constant L_i)::

    z0' = v0 + fbar(x) + gbar(x) u
    z1' = v1
    z2' = v2
    v0 = -lambda0 L^(1/3) |z0 - xbar|^(2/3) sign(z0 - xbar) + z1
    v1 = -lambda1 L^(1/2) |z1 - v0|^(1/2)  sign(z1 - v0)   + z2
    v2 = -lambda2 L        sign(z2 - v1)

with sign(0) = 0.  ``fbar + gbar u`` is p^T of the *nominal* model's right
side, evaluated by the very function the plant uses (``codegen.rhs``) with
nominal constants and d = 0: with no disturbance and the Remark-3 initial
state (:func:`remark3_initial_state`) the estimate stays exactly zero.

The right side is discontinuous (sign) and not differentiable at zero error
(fractional powers): simulate it with a fixed-step method
(:class:`ahvctl.tools.solvers.RK4`), and do not linearise it.
"""

from __future__ import annotations

from functools import lru_cache
from math import copysign, isfinite, sqrt

import control as ct
import numpy as np

from ..constants import (
    INPUT_NAMES,
    NDO_L,
    NDO_LAMBDA,
    NDO_STATES,
    STATE_NAMES,
    W_DOT_HAT,
    W_HAT,
    XBAR_HAT,
    XBAR_INDEX,
    XBAR_NAMES,
)
from ..errors import InputError
from ..model.codegen import compiled, resolve_backend
from ..model.equations import branch_constants
from ..model.numeric import nominal_rhs
from ..tools.declarations import declare_feedthrough

__all__ = ["ndo_gains", "observer_system", "remark3_initial_state", "NDO_STATES",
           "W_HAT", "XBAR_HAT", "W_DOT_HAT", "XBAR_INDEX"]

_ZERO_D = [0.0] * 6


@lru_cache(maxsize=64)
def ndo_gains(lam: tuple, L: tuple) -> tuple:
    """Validated per-channel gains (k0, k1, k2) = lambda_k L^(1/3, 1/2, 1)."""
    if len(lam) != 3 or len(L) != 6:
        raise InputError(
            f"ndo_lambda needs 3 values and ndo_L 6 (one per channel "
            f"{', '.join(XBAR_NAMES)}); got {len(lam)} and {len(L)}")
    for name, vals in (("ndo_lambda", lam), ("ndo_L", L)):
        if not all(isfinite(v) and v > 0 for v in vals):
            raise InputError(f"{name} = {vals}: every value must be finite "
                             "and positive")
    return tuple(zip(*[(lam[0] * Li ** (1 / 3), lam[1] * sqrt(Li),
                        lam[2] * Li) for Li in L]))


def _ndo_rhs(t, s, u, params):
    k0, k1, k2 = ndo_gains(tuple(params.get("ndo_lambda", NDO_LAMBDA)),
                        tuple(params.get("ndo_L", NDO_L)))
    sl = s.tolist()
    ul = u.tolist()
    x = ul[:7]
    F = nominal_rhs(x, ul[7:9])
    out = [0.0] * 18
    for i, j in enumerate(XBAR_INDEX):
        z1 = sl[i]              # w_hat
        e0 = sl[6 + i] - x[j]   # z0 - xbar
        z2 = sl[12 + i]
        v0 = -k0[i] * copysign(abs(e0) ** (2 / 3), e0) + z1
        e1 = z1 - v0
        v1 = -k1[i] * copysign(sqrt(abs(e1)), e1) + z2
        e2 = z2 - v1
        out[i] = v1
        out[6 + i] = v0 + F[j]
        out[12 + i] = -k2[i] * ((e2 > 0.0) - (e2 < 0.0))
    return out


def _ndo_rhs_numba():
    """Update function on the numba kernel (same arithmetic as _ndo_rhs)."""
    kernel = compiled().module.ndo_rhs_k
    c_low, c_high = (np.array(c) for c in branch_constants())
    last = [None, None]

    def ndo_rhs_fast(t, s, u, params):
        if params is not last[0]:
            gains = ndo_gains(tuple(params.get("ndo_lambda", NDO_LAMBDA)),
                           tuple(params.get("ndo_L", NDO_L)))
            last[:] = [params, tuple(np.array(k) for k in gains)]
        k0, k1, k2 = last[1]
        return kernel(s, u, k0, k1, k2, c_low, c_high)
    return ndo_rhs_fast


def observer_system(ndo_lambda=NDO_LAMBDA, ndo_L=NDO_L, name: str = "ndo",
                    backend: str | None = None) -> ct.NonlinearIOSystem:
    """Create the finite-time NDO block of eq. (15).

    Parameters
    ----------
    ndo_lambda : sequence of 3 floats
        Observer coefficients (lambda0, lambda1, lambda2) > 0.
    ndo_L : sequence of 6 floats
        Lipschitz constants for the channels (V, gamma, h, alpha, q,
        beta_dot) > 0.
    name : str
        System name.
    backend : {'numba', 'python'}, optional
        Implementation of the right side (default: numba if installed).

    Returns
    -------
    control.NonlinearIOSystem
        See the module banner for its signals.
    """
    params = {"ndo_lambda": tuple(map(float, ndo_lambda)),
              "ndo_L": tuple(map(float, ndo_L))}
    ndo_gains(params["ndo_lambda"], params["ndo_L"])       # validate now
    updfcn = (_ndo_rhs_numba() if resolve_backend(backend) == "numba"
              else _ndo_rhs)
    block = ct.nlsys(updfcn, None, name=name, states=list(NDO_STATES),
                     inputs=list(STATE_NAMES + INPUT_NAMES),
                     outputs=list(NDO_STATES), params=params)
    return declare_feedthrough(block, False)     # outputs: the state


def remark3_initial_state(x0, state_labels=None) -> np.ndarray:
    """Initial observer state of Remark 3: z0 = xbar(0), z1 = z2 = 0.

    Parameters
    ----------
    x0 : array_like (7,)
        Initial plant state.
    state_labels : sequence of str, optional
        States to fill, by name (e.g. a loop's ``state_labels``): every
        label ending in ``xbar_hat_<s>`` takes the plant state ``s``, a
        plant state (``<s>``, ``plant_<s>`` or ``plant.<s>``) its own value,
        every other state (estimates of w and w') zero.  A custom observer
        that follows this naming gets the Remark-3 start for free.
        Default: the 18 states of :func:`observer_system`.

    Returns
    -------
    ndarray
        ``(18,)`` in the order of :data:`NDO_STATES`, or one value per
        label.
    """
    x0 = np.asarray(x0, dtype=float).reshape(-1)
    if x0.shape != (7,):
        raise InputError(f"expected a plant state of 7 values, got {x0.shape}")
    if state_labels is None:
        state_labels = NDO_STATES
    value = dict(zip(STATE_NAMES, x0))
    return np.array([value.get(plant_state_of(lb), 0.0)
                     for lb in state_labels])


def plant_state_of(label: str) -> str | None:
    """The plant state a state label stands for in Remark 3's start.

    ``<s>``, ``plant_<s>``, ``plant.<s>``: the plant state ``s``;
    ``<anything>xbar_hat_<s>``: an estimate of it, started at it.  Other
    labels: None.
    """
    if "xbar_hat_" in label:
        name = label.rsplit("xbar_hat_", 1)[1]
    elif label[:6] in ("plant_", "plant."):
        name = label[6:]
    else:
        name = label
    return name if name in STATE_NAMES else None
