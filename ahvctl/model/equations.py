"""The AHV longitudinal model: the only place where the physics is written.

The equations of motion of Yang et al. 2013, eqs. (1)-(6) (docs/model.md,
"Equations") are one pure function, :func:`equations_of_motion`, written
with a math namespace argument so that the *same* lines build the sympy
model (``ns=sympy``) and, for cross-checks, evaluate with plain floats
(``ns=math``).  Everything else in ahvctl -- the
plant's right side, the observer's model term, every Lie derivative of the
controllers -- derives from the sympy model built here (see
:mod:`ahvctl.model.codegen`).

Model constants
---------------
The physical constants are symbols of the model, collected in the vector
``c`` (order :data:`CONSTANT_NAMES`).  The true plant and the designer's
nominal model differ only in the *values* of ``c``: the seven relative
perturbations of Yang et al. 2013, Section II and eq. (7) (docs/model.md,
"Perturbations") map nominal constants to perturbed ones
(:func:`constants_vector`).  The piecewise thrust coefficient

    C_T = 0.02576 beta                 if beta < 1
        = 0.0224 + 0.00336 beta        if beta >= 1

is represented as ``C_T = cT_slope * beta + cT_offset`` with the branch
coefficients part of ``c``: the branch is chosen from beta at run time, so
everything built on the model (A, B, Gamma, the observer's model) follows the
branch that beta is on.  :func:`c_t_piecewise` is the closed form, for
documentation and tests.

Structure (Yang et al. 2013, eqs. (11)-(12))::

    x' = f(x) + g(x) u + p w,     y = h(x) = [V, h]

with ``p`` (7x6) putting ``w`` into every state row but beta.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import cache, lru_cache
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    import sympy as sp

from ..constants import (
    DISTURBANCE_NAMES,
    ENVELOPE,
    INPUT_NAMES,
    NOMINAL,
    PAPER_PERTURBATION_BOUND,
    PERTURBATION_NAMES,
    STATE_NAMES,
    STATE_UNITS,
    THRUST_BRANCHES,
    THRUST_SWITCH_BETA,
    XBAR_INDEX,
)
from ..errors import InputError, check_choice, check_choices

__all__ = [
    "CONSTANT_NAMES",
    "C_MA_NOMINAL",
    "c_t_piecewise",
    "P_MATRIX",
    "AHVModel",
    "ENVELOPE_STATES",
    "branch_constants",
    "branch_index",
    "constants_vector",
    "envelope_bounds",
    "envelope_violation",
    "thrust_switch",
    "equations_of_motion",
    "perturbation_dict",
    "symbolic_model",
    "thrust_branch",
    "validate_perturbations",
]

#: Nominal linear coefficient of C_M(alpha), scaled by (1 + D_CMa) (Yang et
#: al. 2013, Section II; docs/model.md, "Equations").
C_MA_NOMINAL = 0.036617

#: Order of the model-constant vector ``c``.
CONSTANT_NAMES = ("m", "mu", "I_yy", "rho", "S", "cbar", "R_E", "c_e",
                  "zeta", "wn", "C_Ma", "cT_slope", "cT_offset")

#: p of eq. (12): w enters state rows V, gamma, h, alpha, q, beta_dot.
P_MATRIX = np.zeros((7, 6))
P_MATRIX[list(XBAR_INDEX), range(6)] = 1.0
P_MATRIX.setflags(write=False)


def equations_of_motion(x: Sequence, u: Sequence, d: Sequence,
                        c: Mapping[str, Any], ns: Any = math) -> list:
    """Right side of the AHV longitudinal equations (paper eqs. 1-6).

    Parameters
    ----------
    x : sequence of 7
        State ``[V, gamma, h, alpha, q, beta, beta_dot]`` in
        ``[ft/s, rad, ft, rad, rad/s, -, 1/s]``.
    u : sequence of 2
        Control ``[delta_e, beta_c]`` in ``[rad, -]``.
    d : sequence of 6
        External disturbances ``d1..d6``, added to the derivatives of
        ``V, gamma, h, alpha, q, beta_dot`` (units of those derivatives).
        ``d2`` also enters ``alpha'`` through ``-gamma'`` (docs/model.md,
        "Equations": gamma' inside alpha' is the whole gamma' equation).
    c : mapping
        Model constants by name (:data:`CONSTANT_NAMES`): ``m`` [slug],
        ``mu`` [ft^3/s^2], ``I_yy`` [slug ft^2], ``rho`` [slug/ft^3],
        ``S`` [ft^2], ``cbar`` [ft], ``R_E`` [ft], ``c_e`` [1/rad],
        ``zeta`` [-], ``wn`` [rad/s], ``C_Ma`` [1/rad], ``cT_slope`` [-],
        ``cT_offset`` [-] (the thrust branch, see :func:`thrust_branch`).
    ns : module
        Namespace providing ``sin`` and ``cos``: :mod:`math` for floats,
        :mod:`sympy` for the symbolic model.

    Returns
    -------
    list of 7
        ``[V', gamma', h', alpha', q', beta', beta_dot']``.
    """
    V, gamma, h, alpha, q, beta, beta_dot = x
    delta_e, beta_c = u
    d1, d2, d3, d4, d5, d6 = d

    r = h + c["R_E"]
    qbar = c["rho"] * V**2 / 2
    qS = qbar * c["S"]

    C_L = 0.6203 * alpha
    C_D = 0.6450 * alpha**2 + 0.0043378 * alpha + 0.003772
    C_T = c["cT_slope"] * beta + c["cT_offset"]
    C_M_alpha = -0.035 * alpha**2 + c["C_Ma"] * alpha + 5.3261e-6
    C_M_q = c["cbar"] / (2 * V) * q * (-6.796 * alpha**2 + 0.3015 * alpha
                                       - 0.2289)
    C_M_de = c["c_e"] * (delta_e - alpha)

    L = qS * C_L
    D = qS * C_D
    T = qS * C_T
    M_yy = qS * c["cbar"] * (C_M_alpha + C_M_de + C_M_q)

    V_dot = (T * ns.cos(alpha) - D) / c["m"] \
        - c["mu"] * ns.sin(gamma) / r**2 + d1
    gamma_dot = (L + T * ns.sin(alpha)) / (c["m"] * V) \
        - (c["mu"] - V**2 * r) * ns.cos(gamma) / (V * r**2) + d2
    h_dot = V * ns.sin(gamma) + d3
    alpha_dot = q - gamma_dot + d4
    q_dot = M_yy / c["I_yy"] + d5
    beta_ddot = -2 * c["zeta"] * c["wn"] * beta_dot - c["wn"]**2 * beta \
        + c["wn"]**2 * beta_c + d6
    return [V_dot, gamma_dot, h_dot, alpha_dot, q_dot, beta_dot, beta_ddot]


# --------------------------------------------------------------------------
# The thrust branch: the one place the switch beta < 1 is decided
# --------------------------------------------------------------------------
def branch_index(beta: float) -> int:
    """Thrust branch of ``beta``: 0 (``'low'``, beta < 1) or 1 (``'high'``).

    Indexes the pairs of :func:`branch_constants`.  The numba kernels test
    the same ``beta < THRUST_SWITCH_BETA`` (the generated module carries
    the constant).
    """
    return 0 if beta < THRUST_SWITCH_BETA else 1


def thrust_branch(beta: float) -> str:
    """Name of the thrust branch that ``beta`` is on (``'low'``/``'high'``)."""
    return ("low", "high")[branch_index(beta)]


def thrust_switch(beta):
    """Switching function of the thrust branch: ``beta - 1`` (its sign
    changes where the branch does; for :class:`ahvctl.tools.solvers.RK4`)."""
    return beta - THRUST_SWITCH_BETA


def perturbation_dict(perturbations: Mapping[str, float] | Sequence[float]
                      | float | None = None) -> dict[str, float]:
    """Normalise a perturbation specification to a dict of the seven deltas.

    Parameters
    ----------
    perturbations : None, float, sequence of 7 or mapping
        ``None``: all zero.  A float: every delta equal to it (the paper's
        case I is ``0.25``, case II ``-0.25``).  A sequence: in the order of
        :data:`~ahvctl.constants.PERTURBATION_NAMES`.  A mapping: by name,
        missing names are zero.

    Returns
    -------
    dict
        ``{name: value}`` for every name of ``PERTURBATION_NAMES``.
    """
    if perturbations is None:
        return {k: 0.0 for k in PERTURBATION_NAMES}
    if isinstance(perturbations, Mapping):
        if perturbations:           # {}: the nominal plant
            check_choices("perturbation", perturbations, PERTURBATION_NAMES)
        return {k: float(perturbations.get(k, 0.0))
                for k in PERTURBATION_NAMES}
    if np.ndim(perturbations) == 0:
        return {k: float(perturbations) for k in PERTURBATION_NAMES}
    values = list(perturbations)
    if len(values) != len(PERTURBATION_NAMES):
        raise InputError(
            f"expected {len(PERTURBATION_NAMES)} perturbations "
            f"({', '.join(PERTURBATION_NAMES)}), got {len(values)}")
    return {k: float(v) for k, v in zip(PERTURBATION_NAMES, values)}


def validate_perturbations(perturbations=None, *, warn: bool = True
                           ) -> dict[str, float]:
    """Check a perturbation specification and return it as a dict.

    Raises
    ------
    ValueError
        If a value is not finite, or makes a mass, inertia, area, chord,
        density or elevator effectiveness non-positive (``Delta <= -1``).

    Warns
    -----
    UserWarning
        If a value lies outside the paper's box ``|Delta| <= 0.25``.
    """
    import warnings

    deltas = perturbation_dict(perturbations)
    for name, value in deltas.items():
        if not math.isfinite(value):
            raise InputError(f"perturbation {name} = {value} is not finite")
        if name != "D_CMa" and value <= -1.0:
            raise InputError(
                f"perturbation {name} = {value} makes its parameter "
                f"non-positive (1 + {name} = {1 + value:g}); a relative "
                "perturbation of a mass, inertia, area, chord, density or "
                "effectiveness must be > -1")
    outside = {k: v for k, v in deltas.items()
               if abs(v) > PAPER_PERTURBATION_BOUND + 1e-12}
    if outside and warn:
        warnings.warn(
            f"perturbation(s) {outside} lie outside the paper's box "
            f"|Delta| <= {PAPER_PERTURBATION_BOUND}", UserWarning,
            stacklevel=2)
    return deltas


def constants_vector(perturbations=None, branch: str = "low",
                     nominal: Mapping[str, float] = NOMINAL,
                     *, warn: bool = True) -> np.ndarray:
    """Model-constant vector ``c`` for given perturbations and thrust branch.

    Parameters
    ----------
    perturbations : see :func:`perturbation_dict`
        Relative perturbations; ``None`` gives the nominal model.
    branch : {'low', 'high'}
        Thrust branch (``beta < 1`` or ``beta >= 1``).
    nominal : mapping
        Nominal constants (default :data:`~ahvctl.constants.NOMINAL`).

    Returns
    -------
    ndarray of shape (13,)
        Values in the order of :data:`CONSTANT_NAMES`.
    """
    delta = validate_perturbations(perturbations, warn=warn)
    slope, offset = THRUST_BRANCHES[check_choice("thrust branch", branch,
                                                 THRUST_BRANCHES)]
    values = {
        "m": nominal["m"] * (1 + delta["D_m"]),
        "mu": nominal["mu"],
        "I_yy": nominal["I_yy"] * (1 + delta["D_I"]),
        "rho": nominal["rho"] * (1 + delta["D_rho"]),
        "S": nominal["S"] * (1 + delta["D_S"]),
        "cbar": nominal["cbar"] * (1 + delta["D_cbar"]),
        "R_E": nominal["R_E"],
        "c_e": nominal["c_e"] * (1 + delta["D_ce"]),
        "zeta": nominal["zeta"],
        "wn": nominal["wn"],
        "C_Ma": C_MA_NOMINAL * (1 + delta["D_CMa"]),
        "cT_slope": slope,
        "cT_offset": offset,
    }
    return np.array([values[k] for k in CONSTANT_NAMES])


@lru_cache(maxsize=256)
def _branch_constants(deltas: tuple) -> tuple[list, list]:
    # validates, and warns outside the paper's box once per distinct tuple
    low = constants_vector(deltas, "low").tolist()
    return low, constants_vector(deltas, "high", warn=False).tolist()


def branch_constants(perturbations=None) -> tuple[list, list]:
    """Model constants on both thrust branches, as lists of floats.

    Parameters
    ----------
    perturbations : see :func:`perturbation_dict`
        ``None``: the nominal model (what the observer and the controllers
        use).

    Returns
    -------
    (list, list)
        ``c`` on the low and the high branch (index with
        :func:`branch_index`); cached per distinct perturbation.  Do not
        modify them.
    """
    return _branch_constants(tuple(perturbation_dict(perturbations).values()))


# --------------------------------------------------------------------------
# Where the model is used: envelope, decoupling, lumped disturbance
# --------------------------------------------------------------------------
#: States a running controller checks against ENVELOPE.
ENVELOPE_STATES = ("V", "h", "alpha")


def envelope_bounds(names=ENVELOPE_STATES) -> np.ndarray:
    """``[lo_1, hi_1, lo_2, hi_2, ...]`` of ENVELOPE for ``names`` (the
    form the numba control-law kernel takes)."""
    return np.array([b for n in names for b in ENVELOPE[n]], dtype=float)


def envelope_violation(values, names=ENVELOPE_STATES) -> str | None:
    """Which of ``names`` lies outside ENVELOPE, as text (None: inside).

    Parameters
    ----------
    values : sequence of 7 (a state, order STATE_NAMES) or mapping
        Values by name.
    names : sequence of str
        Entries to check (default: V, h, alpha, as the controllers do).
    """
    if not isinstance(values, Mapping):
        values = dict(zip(STATE_NAMES, values))
    bad = []
    for n in names:
        lo, hi = ENVELOPE[n]
        if not lo <= values[n] <= hi:
            unit = STATE_UNITS.get(n, "")
            bad.append(f"{n} = {values[n]:.6g} not in [{lo:g}, {hi:g}]"
                       + (f" {unit}" if unit and unit != "-" else ""))
    return "; ".join(bad) or None


# --------------------------------------------------------------------------
# The symbolic model
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class AHVModel:
    """The AHV model as sympy objects (control-affine form of eq. 12).

    Attributes
    ----------
    x, u, d, c : tuple of sympy.Symbol
        State (7), control (2), external disturbance (6) and model-constant
        (13) symbols, in the orders of the name tuples.
    F : sympy.Matrix (7x1)
        Full right side ``F(x, u, d; c)``.
    f : sympy.Matrix (7x1)
        Drift ``F(x, 0, 0; c)``.
    g : sympy.Matrix (7x2)
        Input matrix ``dF/du`` (F is affine in u).
    p : sympy.Matrix (7x6)
        Lumped-disturbance matrix of eq. (12).
    h : sympy.Matrix (2x1)
        Outputs ``[V, h]``.
    """

    x: tuple
    u: tuple
    d: tuple
    c: tuple
    F: sp.Matrix
    f: sp.Matrix
    g: sp.Matrix
    p: sp.Matrix
    h: sp.Matrix


@cache
def symbolic_model() -> AHVModel:
    """Build (once) the sympy form of :func:`equations_of_motion`."""
    import sympy as sp  # imported here: runs need no sympy at all

    x = sp.symbols(STATE_NAMES, real=True)
    u = sp.symbols(INPUT_NAMES, real=True)
    d = sp.symbols(DISTURBANCE_NAMES, real=True)
    c = sp.symbols(CONSTANT_NAMES, real=True)
    F = sp.Matrix(equations_of_motion(x, u, d, dict(zip(CONSTANT_NAMES, c)),
                                      ns=sp))
    zero_u = {s: 0 for s in u}
    zero_d = {s: 0 for s in d}
    f = F.subs({**zero_u, **zero_d})
    g = F.jacobian(u).subs(zero_d)
    if (sp.expand(F.subs(zero_d) - f - g * sp.Matrix(u))
            != sp.zeros(7, 1)):      # pragma: no cover - model sanity
        raise AssertionError("the model is not affine in u")
    p = sp.Matrix(P_MATRIX.astype(int).tolist())
    h = sp.Matrix([x[0], x[2]])
    return AHVModel(x=x, u=u, d=d, c=c, F=F, f=f, g=g, p=p, h=h)


def c_t_piecewise():
    """The thrust coefficient C_T(beta) in closed form (Yang et al. 2013,
    Section II), sympy."""
    import sympy as sp

    beta = sp.Symbol("beta", real=True)
    (s_lo, o_lo), (s_hi, o_hi) = THRUST_BRANCHES["low"], THRUST_BRANCHES["high"]
    return sp.Piecewise((s_lo * beta + o_lo, beta < THRUST_SWITCH_BETA),
                        (s_hi * beta + o_hi, True))

