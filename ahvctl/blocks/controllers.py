"""Baseline nonlinear dynamic inversion and the composite NDOBC law (eq. 18).

The block and its signals::

    # --------------------------------------------------------------------------
    # Block ``controller``  (ct.NonlinearIOSystem, static)
    #
    #   inputs   V, gamma, h, alpha, q, beta, beta_dot (plant state),
    #            yr_V [ft/s], yr_h [ft] (commands),
    #            w_hat1..6 (disturbance estimate; compensated designs only)
    #   outputs  delta_e [rad], beta_c [-]
    #   params   c10, c11, c12 (velocity loop), c20, c21, c22, c23 (altitude
    #            loop); defaults from the paper
    # --------------------------------------------------------------------------

The law::

    u = A(x)^-1 [ -B(x) + v(x, y_r) + Gamma(x) w_hat ]
    v1 = -c10 (h1 - yr1) - c11 Lf h1 - c12 Lf^2 h1
    v2 = -c20 (h2 - yr2) - c21 Lf h2 - c22 Lf^2 h2 - c23 Lf^3 h2

with the compensation gain

``'full'`` (NDOBC, the paper's eq. 18)
    Gamma_1 = -c11 Lp h1 - c12 Lp Lf h1 - Lp Lf^2 h1,
    Gamma_2 = -c21 Lp h2 - c22 Lp Lf h2 - c23 Lp Lf^2 h2 - Lp Lf^3 h2;
``'naive'``
    Gamma = -[Lp Lf^2 h1 ; Lp Lf^3 h2]: cancels the estimate only where it
    enters with the input (the obvious design; it leaves offsets);
``'none'`` (baseline)
    no compensation and no ``w_hat`` inputs.

A, B and the L_p rows come from :mod:`ahvctl.model.codegen` (nominal constants, on
the thrust branch that beta is on).  The gains are validated: both
polynomials ``s^3 + c12 s^2 + c11 s + c10`` and
``s^4 + c23 s^3 + c22 s^2 + c21 s + c20`` must be Hurwitz (eq. 19).

python-control's own interconnect evaluates static blocks first with every
internal input at zero, then until the signals settle; the block therefore
returns zeros when its state inputs are all zero (an unphysical V = 0).  The
loops of :mod:`ahvctl.sim.loop` are scheduled
(:class:`~ahvctl.tools.interconnect.ScheduledInterconnect`) and evaluate the
controller exactly once per right-hand-side call.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from math import isfinite

import control as ct
import numpy as np

from ..constants import (
    COMMAND_NAMES,
    GAINS_H,
    GAINS_V,
    INPUT_NAMES,
    SINGULAR_RTOL,
    STATE_NAMES,
    W_HAT,
)
from ..errors import (
    EnvelopeError,
    HurwitzError,
    InputError,
    SingularDecouplingError,
    check_choice,
)
from ..model.codegen import compiled, resolve_backend
from ..model.equations import branch_constants, envelope_bounds, envelope_violation
from ..model.numeric import nominal_lie_terms
from ..tools.declarations import declare_feedthrough
from ..tools.decoupling import decoupling_singular

__all__ = ["law_coefficients", "controller_system", "Gains", "check_gains",
           "HurwitzError",
           "control_law", "COMPENSATIONS", "COMMAND_NAMES", "gamma_matrix",
           "gamma_weights", "SINGULAR_RTOL"]

COMPENSATIONS = ("full", "naive", "none")
GAIN_NAMES = ("c10", "c11", "c12", "c20", "c21", "c22", "c23")


@dataclass(frozen=True)
class Gains:
    """Controller gains c_ik of eq. (18) (defaults: the paper's)."""

    c10: float = GAINS_V[0]
    c11: float = GAINS_V[1]
    c12: float = GAINS_V[2]
    c20: float = GAINS_H[0]
    c21: float = GAINS_H[1]
    c22: float = GAINS_H[2]
    c23: float = GAINS_H[3]

    @property
    def velocity_polynomial(self) -> np.ndarray:
        """Coefficients of s^3 + c12 s^2 + c11 s + c10 (highest first)."""
        return np.array([1.0, self.c12, self.c11, self.c10])

    @property
    def altitude_polynomial(self) -> np.ndarray:
        """Coefficients of s^4 + c23 s^3 + c22 s^2 + c21 s + c20."""
        return np.array([1.0, self.c23, self.c22, self.c21, self.c20])

    def as_params(self) -> dict[str, float]:
        """The gains as block parameters ``{'c10': ..., ...}``."""
        return {k: float(getattr(self, k)) for k in GAIN_NAMES}


def check_gains(gains: Gains) -> Gains:
    """Check that both eq. (19) polynomials are Hurwitz.

    Raises
    ------
    HurwitzError
        Naming the offending polynomial and its roots.
    ValueError
        If a gain is not finite.
    """
    for k in GAIN_NAMES:
        if not isfinite(getattr(gains, k)):
            raise InputError(f"gain {k} = {getattr(gains, k)} is not finite")
    for label, coeffs in (
            ("velocity s^3 + c12 s^2 + c11 s + c10", gains.velocity_polynomial),
            ("altitude s^4 + c23 s^3 + c22 s^2 + c21 s + c20",
             gains.altitude_polynomial)):
        roots = np.roots(coeffs)
        if np.any(roots.real >= 0):
            shown = ", ".join(f"{r.real:+.4g}{r.imag:+.4g}j" for r in roots)
            raise HurwitzError(
                f"{label} polynomial is not Hurwitz (coefficients "
                f"{coeffs[1:].tolist()}): roots {shown}")
    return gains


def gamma_weights(gains: Gains = Gains(), compensation: str = "full",
                  degrees: tuple[int, ...] = (3, 4)) -> tuple:
    """The compensation gain Gamma of eq. (18) as a table of weights.

    ``Gamma_i w_hat = -sum_k w_ik (L_p z_k . w_hat)`` over the rows ``k`` of
    L_p (the entries of z, chain by chain): ``'full'`` weighs L_p Lf^j h_i
    by c_i(j+1) below the top of each chain and the top by 1; ``'naive'``
    keeps only the tops; ``'none'`` is empty.  The control law and
    :func:`gamma_matrix` both read this one table.

    Parameters
    ----------
    gains : Gains
    compensation : {'full', 'naive', 'none'}
    degrees : tuple of int
        Relative degrees (rho_1, rho_2) of the outputs: the chain lengths.

    Returns
    -------
    tuple of (k, w_1k, w_2k)
    """
    check_choice("compensation", compensation, COMPENSATIONS)
    values = tuple(gains.as_params().values())
    if len(values) != sum(degrees):
        raise InputError(f"{len(values)} gains do not fit relative degrees "
                         f"{degrees} (need {sum(degrees)})")
    if compensation == "none":
        return ()
    rows = []
    start = 0
    for i, rho in enumerate(degrees):
        for k in (rho - 1,) if compensation == "naive" else range(rho):
            w = 1.0 if k == rho - 1 else values[start + k + 1]
            rows.append((start + k, *(w if j == i else 0.0
                                      for j in range(len(degrees)))))
        start += rho
    return tuple(rows)


@lru_cache(maxsize=64)
def law_coefficients(gain_values: tuple, compensation: str,
                      degrees: tuple = (3, 4)) -> tuple:
    """Validated gains and the Gamma weights (:func:`gamma_weights`)."""
    gains = check_gains(Gains(*gain_values))
    return gains, gamma_weights(gains, compensation, degrees)


def gamma_matrix(Lp: np.ndarray, gains: Gains = Gains(),
                 compensation: str = "full") -> np.ndarray:
    """Compensation gain Gamma(x) (2x6) from the L_p rows (7x6).

    Parameters
    ----------
    Lp : ndarray (7, 6)
        ``L_p`` of [h1, Lf h1, Lf^2 h1, h2, Lf h2, Lf^2 h2, Lf^3 h2].
    gains : Gains
    compensation : {'full', 'naive', 'none'}
        Read from the same table as the law (:func:`gamma_weights`).
    """
    Lp = np.asarray(Lp, dtype=float)
    acc = np.zeros((2, Lp.shape[1]))
    for k, w1, w2 in gamma_weights(gains, compensation):
        acc[0] += w1 * Lp[k]
        acc[1] += w2 * Lp[k]
    return -acc


def control_law(t: float, x: list, yr: tuple, w_hat: list | None,
                gains: tuple, compensation: str) -> tuple[float, float]:
    """Evaluate eq. (18) with plain floats (the block's inner loop).

    Parameters
    ----------
    t : float
        Time (only for error messages).
    x : list of 7 floats
        Plant state.
    yr : (float, float)
        Commands (V [ft/s], h [ft]).
    w_hat : list of 6 floats or None
        Disturbance estimate (ignored for ``compensation='none'``).
    gains : tuple of 7 floats
        (c10, c11, c12, c20, c21, c22, c23).
    compensation : {'full', 'naive', 'none'}

    Returns
    -------
    (delta_e, beta_c)

    Raises
    ------
    EnvelopeError
        If V, h or alpha lie outside :data:`~ahvctl.constants.ENVELOPE`
        (a diverging run); the message gives the time and state.
    SingularDecouplingError
        If A(x) is singular (:func:`ahvctl.tools.decoupling.decoupling_singular`); the
        message gives the time and state.
    """
    outside = envelope_violation(x)
    if outside:
        raise EnvelopeError(
            f"state left the model's envelope at t = {t:.4f} s: {outside} "
            f"(state: {_state_text(x)})", t=t)
    cm = compiled()
    degrees = cm.relative_degrees
    _, weights = law_coefficients(gains, compensation, degrees)
    lt = nominal_lie_terms(x)
    b0, a0, lp0 = (cm.layout[k].start for k in ("B", "A", "Lp"))
    r = []
    z = 0
    for i, rho in enumerate(degrees):      # -B_i + v_i, eq. (18)
        ri = -lt[b0 + i] - gains[z] * (lt[z] - yr[i])
        for k in range(1, rho):
            ri -= gains[z + k] * lt[z + k]
        r.append(ri)
        z += rho
    r1, r2 = r
    if weights:
        w1, w2, w3, w4, w5, w6 = w_hat
        for k, wk1, wk2 in weights:
            b = lp0 + 6 * k
            lpw = (lt[b] * w1 + lt[b + 1] * w2 + lt[b + 2] * w3 + lt[b + 3] * w4
                   + lt[b + 4] * w5 + lt[b + 5] * w6)     # (L_p z_k) . w_hat
            r1 -= wk1 * lpw
            r2 -= wk2 * lpw
    a11, a12, a21, a22 = lt[a0:a0 + 4]
    det = a11 * a22 - a12 * a21
    if decoupling_singular(det, ((a11, a12), (a21, a22))):
        raise SingularDecouplingError(
            f"decoupling matrix A(x) singular at t = {t:.4f} s "
            f"(det = {det:.3g}, A = [[{a11:.4g}, {a12:.4g}], [{a21:.4g}, "
            f"{a22:.4g}]]); state: {_state_text(x)}", t=t)
    return ((a22 * r1 - a12 * r2) / det, (a11 * r2 - a21 * r1) / det)


def _state_text(x) -> str:
    return ", ".join(f"{n}={v:.6g}" for n, v in zip(STATE_NAMES, x))


def controller_system(compensation: str = "full", gains: Gains | None = None,
                      name: str = "controller", backend: str | None = None
                      ) -> ct.NonlinearIOSystem:
    """Create a controller block of eq. (18).

    Parameters
    ----------
    compensation : {'full', 'naive', 'none'}
        ``'full'`` is the paper's NDOBC, ``'none'`` the baseline NDI (which
        has no ``w_hat`` inputs), ``'naive'`` the input-channel-only
        compensation.
    gains : Gains, optional
        The c_ik (default: the paper's); validated (eq. 19).  They are the
        block's parameters ``c10 ... c23``, so they can also be changed per
        run (``params=`` of ``ct.input_output_response``).
    name : str
        System name.
    backend : {'numba', 'python'}, optional
        Implementation of the law (default: numba if installed).

    Returns
    -------
    control.NonlinearIOSystem
        Static block; see the module banner for its signals.

    Raises
    ------
    HurwitzError
        If a gain polynomial is not Hurwitz.
    """
    check_choice("compensation", compensation, COMPENSATIONS)
    gains = check_gains(gains or Gains())
    defaults = tuple(gains.as_params().values())
    compensated = compensation != "none"
    inputs = list(STATE_NAMES + COMMAND_NAMES + (W_HAT if compensated else ()))
    numba = resolve_backend(backend) == "numba"
    degrees = compiled().relative_degrees
    if numba:
        kernel = compiled().module.control_law_k
        c_low, c_high = (np.array(c) for c in branch_constants())
        envelope = envelope_bounds()
        no_w_hat = np.zeros(6)
    state = {"params": None}      # validated gains, once per run's params

    def output(t, x_, u, params):
        if params is not state["params"]:
            gvals = tuple(float(params.get(k, v))
                          for k, v in zip(GAIN_NAMES, defaults))
            _, weights = law_coefficients(gvals, compensation,
                                           degrees)              # validates
            state.update(params=params, gvals=gvals, gains=np.array(gvals),
                         weights=np.array(weights, dtype=float).reshape(-1, 3))
        if u[0] == 0.0 and not u[1:7].any():
            # python-control's iterating interconnect (schedule=False)
            # first evaluates static blocks with internal inputs still 0
            return _ZERO_U
        if numba:
            res = kernel(u[:7], u[7:9], u[9:15] if compensated else no_w_hat,
                         state["gains"], state["weights"], c_low, c_high, envelope,
                         SINGULAR_RTOL)
            if res[2] != 0.0:     # the reference raises the detailed error
                ul = u.tolist()
                control_law(t, ul[:7], (ul[7], ul[8]),
                            ul[9:15] if compensated else None, state["gvals"],
                            compensation)
            return res[:2]
        ul = u.tolist()
        return control_law(t, ul[:7], (ul[7], ul[8]),
                           ul[9:15] if compensated else None, state["gvals"],
                           compensation)

    block = ct.nlsys(None, output, name=name, inputs=inputs,
                     outputs=list(INPUT_NAMES), params=gains.as_params())
    return declare_feedthrough(block, True)   # static: u from x, yr, w_hat


_ZERO_U = (0.0, 0.0)
