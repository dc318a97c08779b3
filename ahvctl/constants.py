"""Constants of the AHV model and of the paper's design, and signal names.

The physical constants, the paper's gains and flight condition, the
envelope ahvctl uses, the signal names every block and result shares, and
the defaults of a run (command, step) live here, with unit and source.  The
model's own curve-fit coefficients are written in the equations
(:func:`ahvctl.model.equations_of_motion`); numerical tolerances of a
method live with the method.  US customary units throughout (ft, slug, s,
rad), as in the paper.

Sources
-------
[YLSG13]  J. Yang, S. Li, C. Sun, L. Guo, "Nonlinear-Disturbance-Observer-
          Based Robust Flight Control for Airbreathing Hypersonic Vehicles",
          IEEE Trans. Aerospace and Electronic Systems 49(2), 2013.
[MODEL]   docs/model.md of this repository: the model as ahvctl reads
          [YLSG13] (equations, constants, perturbations, trim), with what
          the paper leaves out.
"""

from __future__ import annotations

from types import MappingProxyType

from .tools.decoupling import SINGULAR_RTOL

__all__ = [
    "COMMAND_NAMES",
    "CRUISE",
    "DEFAULT_COMMAND",
    "DEFAULT_DT",
    "DISTURBANCE_NAMES",
    "ENVELOPE",
    "GAINS_H",
    "GAINS_V",
    "INPUT_NAMES",
    "INPUT_UNITS",
    "JUMP_SHIFT",
    "NDO_L",
    "NDO_LAMBDA",
    "NOMINAL",
    "OUTPUT_NAMES",
    "PAPER_PERTURBATION_BOUND",
    "PERTURBATION_NAMES",
    "STATE_NAMES",
    "STATE_UNITS",
    "THRUST_BRANCHES",
    "THRUST_SWITCH_BETA",
    "W_DOT_HAT",
    "W_HAT",
    "XBAR_HAT",
    "XBAR_INDEX",
    "XBAR_NAMES",
    "NDO_STATES",
    "SINGULAR_RTOL",
]

# --------------------------------------------------------------------------
# Signal names (order matters: it is the order of the state vector)
# --------------------------------------------------------------------------
#: Plant state, [YLSG13] eqs. (1)-(6).
STATE_NAMES = ("V", "gamma", "h", "alpha", "q", "beta", "beta_dot")
#: Control inputs: elevator deflection and throttle command.
INPUT_NAMES = ("delta_e", "beta_c")
#: External disturbances d1..d6, entering state rows 1-5 and 7 ([MODEL],
#: "Equations").
DISTURBANCE_NAMES = tuple(f"d{i}" for i in range(1, 7))
#: Controlled outputs y = [V, h].
OUTPUT_NAMES = ("V", "h")
#: The observed sub-state xbar = p^T x (every state but beta), the state of
#: the observer of [YLSG13] eq. (15).
XBAR_NAMES = ("V", "gamma", "h", "alpha", "q", "beta_dot")
#: Rows of xbar in the state vector (the rows of p that w enters).
XBAR_INDEX = tuple(STATE_NAMES.index(n) for n in XBAR_NAMES)
#: Commands: velocity [ft/s] and altitude [ft].
COMMAND_NAMES = ("yr_V", "yr_h")
#: The NDO's estimates: w (z1), xbar (z0) and w' (z2) of eq. (15), channel
#: order XBAR_NAMES; together the observer's state, in this order.
W_HAT = tuple(f"w_hat{i}" for i in range(1, 7))
XBAR_HAT = tuple(f"xbar_hat_{n}" for n in XBAR_NAMES)
W_DOT_HAT = tuple(f"w_dot_hat{i}" for i in range(1, 7))
NDO_STATES = W_HAT + XBAR_HAT + W_DOT_HAT

STATE_UNITS = MappingProxyType({
    "V": "ft/s", "gamma": "rad", "h": "ft", "alpha": "rad", "q": "rad/s",
    "beta": "-", "beta_dot": "1/s",
})
INPUT_UNITS = MappingProxyType({"delta_e": "rad", "beta_c": "-"})

# --------------------------------------------------------------------------
# Nominal physical constants, [YLSG13] Section II / [MODEL] "Constants"
# --------------------------------------------------------------------------
NOMINAL = MappingProxyType({
    "m": 9375.0,            # slug, vehicle mass
    "mu": 1.39e16,          # ft^3/s^2, gravitational constant
    "I_yy": 7.0e6,          # slug ft^2, pitch moment of inertia
    "rho": 0.24325e-4,      # slug/ft^3, air density (constant in this model)
    "S": 3603.0,            # ft^2, reference area
    "cbar": 80.0,           # ft, mean aerodynamic chord
    "R_E": 20_903_500.0,    # ft, radius of the Earth
    "c_e": 0.0292,          # 1/rad, elevator effectiveness
    # Engine (second-order throttle dynamics).  Not printed in [YLSG13];
    # the values commonly used with this model ([MODEL], "Constants").
    "zeta": 0.7,            # -, engine damping ratio
    "wn": 5.0,              # rad/s, engine natural frequency
})

#: The seven relative perturbations of [YLSG13] Section II (bounds: eq.
#: (7); [MODEL], "Perturbations"), in order.  Each scales its
#: nominal value by (1 + Delta); ``D_CMa`` scales the linear alpha term of
#: C_M(alpha).  They act on the true plant only.
PERTURBATION_NAMES = ("D_m", "D_I", "D_S", "D_cbar", "D_rho", "D_ce", "D_CMa")
#: The paper's uncertainty box: ``|Delta| <= 0.25`` for every parameter.
PAPER_PERTURBATION_BOUND = 0.25

#: Thrust coefficient C_T = slope * beta + offset on each branch ([YLSG13]
#: Section II; [MODEL], "Equations").
#: Continuous at beta = 1: 0.02576 = 0.0224 + 0.00336.
THRUST_BRANCHES = MappingProxyType({
    "low": (0.02576, 0.0),          # beta < 1
    "high": (0.00336, 0.0224),      # beta >= 1
})
THRUST_SWITCH_BETA = 1.0

# --------------------------------------------------------------------------
# Flight condition
# --------------------------------------------------------------------------
#: Cruise (trim) point, [YLSG13] Section II (the nominal cruising flight):
#: Mach 15 at 110,000 ft, level flight ([MODEL], "Trim").
CRUISE = MappingProxyType({"V": 15060.0, "h": 110_000.0})

#: The paper's commands ([YLSG13] Section V): V = 15,180 ft/s (+120 from cruise),
#: h = 112,000 ft (+2,000), raw steps at t = 0.
DEFAULT_COMMAND = (15180.0, 112000.0)
#: Default step of the fixed-step RK4 and of the output grid [s].
DEFAULT_DT = 0.01
#: A disturbance jump at a breakpoint b, and a fault that jumps at its time
#: t, act from b + JUMP_SHIFT (resp. t + JUMP_SHIFT) [s]: off the output
#: grid, and the RK4 steps are split around them.
JUMP_SHIFT = 1e-5

#: Region in which the curve fits of the model are used by ahvctl: trims
#: outside it are rejected, and a simulation leaving it is reported.  The
#: paper states no envelope; these bounds are generous around the cruise
#: point (alpha within +-20 deg, speeds of Mach ~5-25).
ENVELOPE = MappingProxyType({
    "V": (5_000.0, 25_000.0),        # ft/s
    "h": (50_000.0, 200_000.0),      # ft
    "alpha": (-0.35, 0.35),          # rad
    "beta": (0.0, 5.0),              # -, throttle setting at trim
})

#: The decoupling matrix A(x) counts as singular where
#: ``|det A| <= SINGULAR_RTOL * prod_i ||A_i||_2`` (rows A_i); defined with
#: :func:`ahvctl.tools.decoupling.decoupling_singular`.
#: (``SINGULAR_RTOL`` is imported at the top of this module.)

# --------------------------------------------------------------------------
# The paper's design, [YLSG13] Section V (the observer of eq. (15), the law
# of eq. (18))
# --------------------------------------------------------------------------
#: Finite-time NDO gains lambda0, lambda1, lambda2 (eq. 15).
NDO_LAMBDA = (3.0, 1.5, 1.1)
#: Lipschitz constants L_i for the channels (V, gamma, h, alpha, q, beta_dot).
NDO_L = (10.0, 0.01, 100.0, 0.5, 1.0, 5.0)

#: Velocity loop gains (c10, c11, c12): s^3 + c12 s^2 + c11 s + c10.
GAINS_V = (0.16, 0.92, 1.7)
#: Altitude loop gains (c20, c21, c22, c23): s^4 + c23 s^3 + ... + c20.
GAINS_H = (0.096, 0.712, 1.94, 2.3)
