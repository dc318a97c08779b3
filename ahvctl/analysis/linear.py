"""Linear analysis at trim.

``ct.linearize`` differentiates by forward differences with one absolute
step ``eps`` for every state and input.  The AHV's states span nine orders of
magnitude (h ~ 1e5 ft enters through r = h + R_E ~ 2e7 ft, angles ~ 1e-2
rad), so no single step suits them all.  :func:`linearize_scaled` therefore
linearises a copy of the system written in scaled coordinates
``x = S_x xs``, ``u = S_u us`` (with python-control's own ``ct.linearize``)
and maps the result back: ``A = S_x A_s S_x^-1``, ``B = S_x B_s S_u^-1``,
``C = C_s S_x^-1``, ``D = D_s S_u^-1``.  Calling ``ct.linearize`` once with
``eps`` and once with ``-eps`` and averaging gives a central difference.
"""

from __future__ import annotations

from dataclasses import dataclass

import control as ct
import numpy as np
from scipy.optimize import linear_sum_assignment

from ..blocks.controllers import Gains, check_gains, gamma_matrix
from ..blocks.plant import plant_system
from ..blocks.trim import Trim
from ..blocks.trim import trim as _trim
from ..constants import DISTURBANCE_NAMES, OUTPUT_NAMES, STATE_NAMES, W_HAT
from ..errors import InputError, check_choice
from ..model.codegen import lie_layout
from ..model.numeric import lumped_disturbance, nominal_lie_terms

__all__ = [
    "STATE_SCALE", "linearize_scaled", "open_loop_linearization", "Mode",
    "name_modes", "controllability_rank", "closed_loop_linearization",
    "eigenvalue_table", "lumped_disturbance_map", "dc_gains",
    "reference_model", "eq23_matrices", "eq23_residuals",
    "sensor_bias_gains",
]

#: Typical excursion of each state, used to scale finite differences.
STATE_SCALE = {"V": 100.0, "gamma": 0.01, "h": 1000.0, "alpha": 0.01,
               "q": 0.01, "beta": 0.1, "beta_dot": 0.1}
_DEFAULT_INPUT_SCALE = {"delta_e": 0.01, "beta_c": 0.1, "yr_V": 100.0,
                        "yr_h": 1000.0}


def _scale_vector(labels, table, default=1.0):
    """Scale of each signal; interconnected names like ``plant_V`` or
    ``ndo_xbar_hat_h`` take the scale of their longest known suffix."""
    keys = sorted(table, key=len, reverse=True)

    def lookup(name):
        for k in keys:
            if name == k or name.endswith(("_" + k, "." + k)):
                return table[k]
        return default
    return np.array([lookup(n) for n in labels], dtype=float)


def linearize_scaled(sys: ct.NonlinearIOSystem, xeq, ueq, *, eps: float = 1e-6,
                     state_scale=None, input_scale=None, params=None,
                     central: bool = True) -> ct.StateSpace:
    """``ct.linearize`` with a per-signal finite-difference step.

    Parameters
    ----------
    sys : control.NonlinearIOSystem
        System to linearise (any, e.g. the plant or a closed loop).
    xeq, ueq : array_like
        Operating point.
    eps : float
        Relative step: signal ``k`` is perturbed by ``eps * scale[k]``.
    state_scale, input_scale : array_like, optional
        Typical magnitudes of the states and inputs.  By default taken from
        :data:`STATE_SCALE` by signal name (other signals: 1).
    params : dict, optional
        Passed to the system.
    central : bool
        Average ``ct.linearize`` with ``+eps`` and ``-eps`` (a central
        difference, error O(eps^2) instead of O(eps)).  Default True.

    Returns
    -------
    control.StateSpace
        The linearisation in the original coordinates, with the system's
        signal names.
    """
    xeq = np.asarray(xeq, dtype=float)
    ueq = np.asarray(ueq, dtype=float)
    sx = (np.asarray(state_scale, dtype=float) if state_scale is not None
          else _scale_vector(sys.state_labels, STATE_SCALE))
    su = (np.asarray(input_scale, dtype=float) if input_scale is not None
          else _scale_vector(sys.input_labels,
                             {**STATE_SCALE, **_DEFAULT_INPUT_SCALE}))
    # python-control's public evaluation (parameters set at each call: a
    # linearisation takes a few dozen calls)
    def upd(t, xs, us, _params):
        return sys.dynamics(t, sx * xs, su * us, params) / sx

    def out(t, xs, us, _params):
        return sys.output(t, sx * xs, su * us, params)

    scaled = ct.nlsys(upd, out, states=sys.nstates, inputs=sys.ninputs,
                      outputs=sys.noutputs, name=sys.name + "_scaled")
    L = ct.linearize(scaled, xeq / sx, ueq / su, eps=eps)
    if central:     # forward and backward differences averaged
        Lb = ct.linearize(scaled, xeq / sx, ueq / su, eps=-eps)
        L = ct.ss((L.A + Lb.A) / 2, (L.B + Lb.B) / 2, (L.C + Lb.C) / 2,
                  (L.D + Lb.D) / 2)
    A = (L.A * sx[:, None]) / sx[None, :]
    B = (L.B * sx[:, None]) / su[None, :]
    C = L.C / sx[None, :]
    D = L.D / su[None, :]
    return ct.ss(A, B, C, D, states=sys.state_labels, inputs=sys.input_labels,
                 outputs=sys.output_labels, name=sys.name + "_lin")


def open_loop_linearization(trim_point: Trim | None = None,
                            perturbations=None) -> ct.StateSpace:
    """Linearise the plant at trim.

    Parameters
    ----------
    trim_point : Trim, optional
        Operating point (default: the nominal cruise trim, or the trim of
        the perturbed plant if ``perturbations`` are given).
    perturbations : optional
        Plant perturbations.

    Returns
    -------
    control.StateSpace
        7 states, inputs ``delta_e, beta_c, d1..d6``, outputs the state.
    """
    tp = trim_point if trim_point is not None else _trim(
        perturbations=perturbations)
    plant = plant_system(perturbations)
    return linearize_scaled(plant, tp.x, tp.plant_input)


@dataclass(frozen=True)
class Mode:
    """An eigenvalue of the linearised plant with its physical name."""

    name: str
    eigenvalue: complex
    #: natural frequency ``|lambda|`` [rad/s]
    wn: float
    #: damping ratio ``-Re(lambda)/|lambda|`` (1 for a stable real pole)
    zeta: float


_MODE_GROUPS = {
    "short period": ("alpha", "q"),
    "engine": ("beta", "beta_dot"),
    "phugoid": ("V", "gamma"),
    "altitude": ("h",),
}


def name_modes(A: np.ndarray, state_names=STATE_NAMES) -> list[Mode]:
    """Name the eigenvalues of an AHV plant matrix by their mode shapes.

    Each eigenvector is scaled by :data:`STATE_SCALE` and the mode is named
    after the group of states with the largest share: (alpha, q) short
    period, (beta, beta_dot) engine, (V, gamma) phugoid, h altitude; a
    complex pair in the (V, gamma, h) groups is the phugoid (its altitude
    excursion dominates), a real eigenvalue dominated by h the altitude mode.

    Returns
    -------
    list of Mode
        In order of increasing real part.
    """
    ev, W = np.linalg.eig(np.asarray(A, dtype=float))
    scale = np.array([STATE_SCALE[n] for n in state_names])
    modes = []
    for k in np.argsort(ev.real, kind="stable"):
        lam = complex(ev[k])
        w = np.abs(W[:, k]) / scale
        share = {g: max(w[state_names.index(s)] for s in states)
                 for g, states in _MODE_GROUPS.items()}
        name = max(share, key=share.get)
        if name in ("phugoid", "altitude"):
            name = "phugoid" if abs(lam.imag) > 0 else "altitude"
        wn = abs(lam)
        zeta = -lam.real / wn if wn > 0 else 1.0
        modes.append(Mode(name=name, eigenvalue=lam, wn=wn, zeta=zeta))
    return modes


def controllability_rank(sys: ct.StateSpace, inputs=("delta_e", "beta_c"),
                         *, rtol: float = 1e-9) -> int:
    """Rank of the controllability matrix from the named inputs.

    The matrix is formed in the scaled coordinates of :data:`STATE_SCALE`
    (where available) so that the rank decision is not distorted by units.
    """
    idx = [sys.input_labels.index(n) for n in inputs]
    sx = _scale_vector(sys.state_labels, STATE_SCALE)
    As = sys.A * (1 / sx)[:, None] * sx[None, :]
    Bs = sys.B[:, idx] * (1 / sx)[:, None]
    Wc = ct.ctrb(As, Bs)
    s = np.linalg.svd(Wc, compute_uv=False)
    return int(np.sum(s > rtol * s[0]))


# --------------------------------------------------------------------------
# Closed loop at trim
# --------------------------------------------------------------------------
def reference_model(gains: Gains = Gains()) -> ct.StateSpace:
    """The linear reference model that exact linearisation produces.

    ``V/yr_V = c10 / (s^3 + c12 s^2 + c11 s + c10)`` and
    ``h/yr_h = c20 / (s^4 + c23 s^3 + c22 s^2 + c21 s + c20)``: a diagonal
    2x2 system (inputs ``yr_V, yr_h``, outputs ``V, h``), as a state space
    (MIMO transfer-function conversion would need slycot).
    """
    tv = ct.ss(ct.tf([gains.c10], gains.velocity_polynomial))
    th = ct.ss(ct.tf([gains.c20], gains.altitude_polynomial))
    ref = ct.append(tv, th)
    return ct.ss(ref.A, ref.B, ref.C, ref.D, inputs=["yr_V", "yr_h"],
                 outputs=list(OUTPUT_NAMES), name="reference")


def closed_loop_linearization(controller: str = "baseline",
                              trim_point: Trim | None = None,
                              gains: Gains | None = None,
                              actuators=None) -> ct.StateSpace:
    """Linearise a smooth closed loop at trim.

    Parameters
    ----------
    controller : {'baseline', 'ndobc-open', 'naive-open'}
        ``'baseline'``: plant + NDI (inputs ``yr_V, yr_h, d1..d6``).
        ``'ndobc-open'`` / ``'naive-open'``: plant + compensating controller
        with ``w_hat1..6`` as extra inputs (the NDO itself has no
        linearisation: its right side is not differentiable at zero error).
    trim_point : Trim, optional
        Default: the nominal cruise trim; commands are set to its V and h.
    gains : Gains, optional
    actuators : ActuatorLimits, optional
        With ``'baseline'``: include the elevator actuator's dynamics (and
        the throttle limit, inactive at trim), linearised inside the
        limits.

    Returns
    -------
    control.StateSpace
    """
    from ..sim.loop import closed_loop, loop_with_estimate_input
    from ..sim.prepare import initial_state

    tp = trim_point if trim_point is not None else _trim()
    if controller == "baseline":
        sys = closed_loop("baseline", gains=gains, actuators=actuators)
        ueq = np.concatenate([[tp.x[0], tp.x[2]], np.zeros(6)])
        if actuators is not None:
            return linearize_scaled(sys, initial_state(sys, tp.x, tp.u), ueq)
    elif controller in ("ndobc-open", "naive-open"):
        sys = loop_with_estimate_input(
            "full" if controller == "ndobc-open" else "naive", gains=gains)
        ueq = np.concatenate([[tp.x[0], tp.x[2]], np.zeros(12)])
    else:
        check_choice("loop", controller,
                     ("baseline", "ndobc-open", "naive-open"),
                     note=" (the NDO loop itself is not differentiable at "
                     "trim)")
    if actuators is not None:
        raise InputError("actuators= is available for the 'baseline' loop")
    return linearize_scaled(sys, tp.x, ueq)


def eigenvalue_table(gains: Gains = Gains(), trim_point: Trim | None = None,
                     actuators=None) -> list[tuple[complex, complex, str]]:
    """Baseline closed-loop eigenvalues beside the eq. (19) polynomial roots.

    Parameters
    ----------
    gains : Gains
    trim_point : Trim, optional
    actuators : ActuatorLimits, optional
        Include the elevator actuator's dynamics: the eigenvalues then move
        away from the roots (by how much the actuator bandwidth allows),
        and the actuator's own pair is listed with root NaN.

    Returns
    -------
    list of (eigenvalue, root, polynomial)
        Each eigenvalue of the linearised baseline loop matched to the
        nearest unused root of the velocity or altitude polynomial
        (``'actuator'`` for the eigenvalues left over).
    """
    check_gains(gains)
    lin = closed_loop_linearization("baseline", trim_point, gains, actuators)
    ev = np.linalg.eigvals(lin.A)
    roots = ([(complex(r), "velocity") for r in np.roots(gains.velocity_polynomial)]
             + [(complex(r), "altitude")
                for r in np.roots(gains.altitude_polynomial)])
    roots.sort(key=lambda rl: (rl[0].real, rl[0].imag))
    # one eigenvalue per root, closest in total (optimal assignment)
    cost = np.abs(ev[:, None] - np.array([r for r, _ in roots])[None, :])
    rows, cols = linear_sum_assignment(cost)
    match = dict(zip(cols, rows))
    table = [(complex(ev[match[j]]), r, label)
             for j, (r, label) in enumerate(roots)]
    rest = sorted(set(range(len(ev))) - set(rows),
                  key=lambda k: (ev[k].real, ev[k].imag))
    table += [(complex(ev[k]), complex(np.nan), "actuator") for k in rest]
    return table


def lumped_disturbance_map(trim_point: Trim | None = None) -> np.ndarray:
    """The 6x6 matrix M with ``w = M d`` for external disturbances.

    w (:func:`ahvctl.model.lumped_disturbance`) is affine in d; M is read
    off it column by column (it is the identity but for the alpha row,
    which carries ``d4 - d2``).
    """
    tp = trim_point if trim_point is not None else _trim()
    base = lumped_disturbance(tp.x, tp.u)
    return np.column_stack([lumped_disturbance(tp.x, tp.u, e) - base
                            for e in np.eye(6)])


def dc_gains(compensation: str = "full", trim_point: Trim | None = None,
             gains: Gains | None = None) -> dict[str, np.ndarray]:
    """Steady-state gains from each d_i to (V, h) at trim.

    Returns
    -------
    dict
        ``'uncompensated'``: w_hat = 0 (the baseline), ``'compensated'``:
        w_hat = w = M d (perfect estimate), each 2x6 [ft/s and ft per unit
        of d_i]; rows V, h, columns d1..d6.
    """
    tp = trim_point if trim_point is not None else _trim()
    lin = closed_loop_linearization(
        "ndobc-open" if compensation == "full" else "naive-open", tp, gains)
    G = ct.dcgain(lin)
    out = [lin.output_labels.index(n) for n in OUTPUT_NAMES]
    id_ = [lin.input_labels.index(n) for n in DISTURBANCE_NAMES]
    iw = [lin.input_labels.index(n) for n in W_HAT]
    Gd, Gw = G[np.ix_(out, id_)], G[np.ix_(out, iw)]
    return {"uncompensated": Gd,
            "compensated": Gd + Gw @ lumped_disturbance_map(tp)}


def sensor_bias_gains(trim_point: Trim | None = None,
                      gains: Gains | None = None) -> np.ndarray:
    """Steady-state offsets of the true V and h per unit of a constant bias
    on each measured state, for the baseline loop linearised at trim.

    The baseline controller reads ``x + b`` (a static block adds the bias
    inputs ``b_V ... b_beta_dot`` to the state); the loop plant + NDI is
    smooth, so its linearisation at trim gives the dc gains from b to the
    plant's V and h.

    Returns
    -------
    ndarray (2, 7)
        Rows V [ft/s], h [ft]; columns per unit (the state's) of the bias
        on V ... beta_dot.
    """
    from ..blocks.actuators import MEASURED
    from ..blocks.controllers import controller_system
    from ..sim.loop import renamed
    from ..tools.interconnect import scheduled

    tp = trim_point if trim_point is not None else _trim()
    bias_names = [f"b_{n}" for n in STATE_NAMES]
    n = len(STATE_NAMES)
    adder = ct.nlsys(None, lambda t, x, u, params: u[:n] + u[n:],
                     inputs=list(STATE_NAMES) + bias_names,
                     outputs=list(MEASURED), name="bias")
    law = renamed(controller_system("none", gains),
                  inputs=dict(zip(STATE_NAMES, MEASURED)))
    inputs = ["yr_V", "yr_h"] + list(DISTURBANCE_NAMES) + bias_names
    sys = scheduled(ct.interconnect(
        [plant_system(), law, adder], inputs=inputs,
        outputs=list(OUTPUT_NAMES), name="ahv_biased"))
    ueq = np.concatenate([[tp.x[0], tp.x[2]], np.zeros(len(inputs) - 2)])
    G = np.asarray(ct.dcgain(linearize_scaled(sys, tp.x, ueq)))
    return G[:, len(inputs) - n:]


def eq23_matrices(x, gains: Gains = Gains()) -> dict[str, np.ndarray]:
    """The matrices of the closed-loop z-dynamics (paper eqs. 22-23) at x.

    Returns
    -------
    dict
        ``Abar`` (7x7, block-diagonal companion matrices), ``C`` (2x7),
        ``Phi`` (7x6), ``D`` (7x6) and ``Gamma`` (2x6).
    """
    x = np.asarray(x, dtype=float)
    T = np.array(nominal_lie_terms(x.tolist()))
    Lp = T[lie_layout()["Lp"]].reshape(7, 6)
    Gam = gamma_matrix(Lp, gains, "full")
    Abar = np.zeros((7, 7))
    Abar[0, 1] = Abar[1, 2] = 1.0
    Abar[2, :3] = [-gains.c10, -gains.c11, -gains.c12]
    Abar[3, 4] = Abar[4, 5] = Abar[5, 6] = 1.0
    Abar[6, 3:] = [-gains.c20, -gains.c21, -gains.c22, -gains.c23]
    C = np.zeros((2, 7))
    C[0, 0] = C[1, 3] = 1.0
    Phi = np.zeros((7, 6))
    Phi[2], Phi[6] = Gam[0], Gam[1]
    D = Lp.copy()
    D[2] += Gam[0]
    D[6] += Gam[1]
    return {"Abar": Abar, "C": C, "Phi": Phi, "D": D, "Gamma": Gam}


def eq23_residuals(x, yr, gains: Gains = Gains()) -> tuple[np.ndarray, np.ndarray]:
    """``C Abar^-1 D(x)`` and ``C Abar^-1 R(y_r) + y_r`` (both zero by eq. 23)."""
    m = eq23_matrices(x, gains)
    R = np.zeros(7)
    R[2], R[6] = gains.c10 * yr[0], gains.c20 * yr[1]
    CAi = m["C"] @ np.linalg.inv(m["Abar"])
    return CAi @ m["D"], CAi @ R + np.asarray(yr, dtype=float)
