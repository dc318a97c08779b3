"""Linear analysis at trim.

``ct.linearize`` differentiates by forward differences with one absolute
step ``eps`` for every state and input.  The AHV's states span nine orders of
magnitude (h ~ 1e5 ft enters through r = h + R_E ~ 2e7 ft, angles ~ 1e-2
rad), so no single step suits them all.  :func:`linearize_scaled` therefore
linearises a copy of the system written in scaled coordinates
``x = S_x xs``, ``u = S_u us`` (with python-control's own ``ct.linearize``)
and maps the result back: ``A = S_x A_s S_x^-1``, ``B = S_x B_s S_u^-1``,
``C = C_s S_x^-1``, ``D = D_s S_u^-1``.
"""

from __future__ import annotations

from dataclasses import dataclass

import control as ct
import numpy as np

from .constants import STATE_NAMES
from .plant import plant_system
from .trim import Trim
from .trim import trim as _trim

__all__ = [
    "STATE_SCALE",
    "Mode",
    "controllability_rank",
    "linearize_scaled",
    "name_modes",
    "open_loop_linearization",
]

#: Typical excursion of each state, used to scale finite differences.
STATE_SCALE = {"V": 100.0, "gamma": 0.01, "h": 1000.0, "alpha": 0.01,
               "q": 0.01, "beta": 0.1, "beta_dot": 0.1}
_DEFAULT_INPUT_SCALE = {"delta_e": 0.01, "beta_c": 0.1, "yr_V": 100.0,
                        "yr_h": 1000.0}


def _scale_vector(labels, table, default=1.0):
    return np.array([table.get(name.split(".")[-1], default)
                     for name in labels], dtype=float)


def linearize_scaled(sys: ct.NonlinearIOSystem, xeq, ueq, *, eps: float = 1e-6,
                     state_scale=None, input_scale=None, params=None
                     ) -> ct.StateSpace:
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
    sys._update_params(params)

    def upd(t, xs, us, _params):
        return sys._rhs(t, sx * xs, su * us) / sx

    def out(t, xs, us, _params):
        return sys._out(t, sx * xs, su * us)

    scaled = ct.nlsys(upd, out, states=sys.nstates, inputs=sys.ninputs,
                      outputs=sys.noutputs, name=sys.name + "_scaled")
    L = ct.linearize(scaled, xeq / sx, ueq / su, eps=eps)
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
    #: natural frequency |lambda| [rad/s]
    wn: float
    #: damping ratio -Re(lambda)/|lambda| (1 for a stable real pole)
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
