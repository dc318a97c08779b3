"""The true plant: the AHV model with perturbations and external disturbances.

The block and its signals::

    # --------------------------------------------------------------------------
    # Block ``plant``  (ct.NonlinearIOSystem, continuous time)
    #
    #   states   V [ft/s], gamma [rad], h [ft], alpha [rad], q [rad/s],
    #            beta [-], beta_dot [1/s]
    #   inputs   delta_e [rad], beta_c [-], d1..d6 (units of the derivatives of
    #            V, gamma, h, alpha, q, beta_dot)
    #   outputs  the full state, under the state names
    #   params   D_m, D_I, D_S, D_cbar, D_rho, D_ce, D_CMa: relative
    #            perturbations of the true plant (Yang et al. 2013, eq. (7);
    #            docs/model.md, "Perturbations"), default 0
    # --------------------------------------------------------------------------

The right side is the generated ``rhs`` of :mod:`ahvctl.model.codegen` evaluated
with the perturbed model constants on the thrust branch that beta is on.
The perturbation parameters have names (``D_*``) that no other block reads,
so merging parameters in ``ct.interconnect`` cannot leak them into the
observer or the controller, which use nominal constants by construction.
"""

from __future__ import annotations

import control as ct
import numpy as np

from ..constants import DISTURBANCE_NAMES, INPUT_NAMES, PERTURBATION_NAMES, STATE_NAMES
from ..model.codegen import compiled, resolve_backend
from ..model.equations import branch_constants, branch_index, validate_perturbations
from ..tools.declarations import declare_feedthrough

__all__ = ["PLANT_INPUTS", "plant_rhs", "plant_system"]

#: Input signal names of the plant block, in order.
PLANT_INPUTS = INPUT_NAMES + DISTURBANCE_NAMES


def _deltas(params: dict) -> tuple:
    return tuple(float(params.get(k, 0.0)) for k in PERTURBATION_NAMES)


def plant_rhs(t, x, u, params):
    """Update function of the plant block (``updfcn`` of ``ct.nlsys``).

    Parameters
    ----------
    t : float
        Time [s] (unused: the plant is time invariant).
    x : ndarray (7,)
        State, order ``STATE_NAMES``.
    u : ndarray (8,)
        ``[delta_e, beta_c, d1, ..., d6]``.
    params : dict
        Perturbations ``D_*`` (missing ones are zero).

    Returns
    -------
    tuple of 7 floats
        State derivative.
    """
    c = branch_constants(_deltas(params))
    xl = x.tolist()
    ul = u.tolist()
    return compiled().rhs(xl, ul[:2], ul[2:], c[branch_index(xl[5])])


def _plant_rhs_numba():
    """Update function on the numba kernel (same arithmetic as plant_rhs)."""
    kernel = compiled().module.plant_rhs_k
    last = [None, None]     # (params dict, constant arrays): one lookup per run

    def plant_rhs_fast(t, x, u, params):
        if params is not last[0]:
            low, high = branch_constants(_deltas(params))
            last[:] = [params, (np.array(low), np.array(high))]
        c_low, c_high = last[1]
        return kernel(x, u, c_low, c_high)
    return plant_rhs_fast


def plant_system(perturbations=None, name: str = "plant",
                 backend: str | None = None) -> ct.NonlinearIOSystem:
    """Create the plant block.

    Parameters
    ----------
    perturbations : None, float, sequence of 7 or mapping
        Relative perturbations of the true plant (see
        :func:`ahvctl.model.perturbation_dict`); stored as the block's
        default parameters ``D_m ... D_CMa``.  Values outside the paper's
        box ``|Delta| <= 0.25`` give a warning; non-finite values, or ones
        that make a physical parameter non-positive, a ``ValueError``.
    name : str
        System name.
    backend : {'numba', 'python'}, optional
        Implementation of the right side (default: numba if installed,
        see :func:`ahvctl.model.codegen.resolve_backend`).

    Returns
    -------
    control.NonlinearIOSystem
        States and outputs ``V, gamma, h, alpha, q, beta, beta_dot``;
        inputs ``delta_e, beta_c, d1..d6``.

    Examples
    --------
    >>> import ahvctl
    >>> plant = ahvctl.plant_system({"D_m": 0.1})
    >>> plant.input_labels[:2]
    ['delta_e', 'beta_c']
    """
    deltas = validate_perturbations(perturbations, warn=False)
    branch_constants(deltas)      # full check, warns once
    updfcn = (_plant_rhs_numba() if resolve_backend(backend) == "numba"
              else plant_rhs)
    block = ct.nlsys(
        updfcn, None, name=name, states=list(STATE_NAMES),
        inputs=list(PLANT_INPUTS), outputs=list(STATE_NAMES),
        params=dict(deltas))
    return declare_feedthrough(block, False)     # outputs: the state
