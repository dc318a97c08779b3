"""The generated model evaluated on floats: the nominal right side, the
Lie terms on the branch the state is on, the lumped disturbance.

One home for what the observer, the sampled-data loop, the margins and
the linear analysis evaluate of the nominal model (the plant block
evaluates the *true* model, with its perturbations, in
:mod:`ahvctl.blocks.plant`).
"""

from __future__ import annotations

import numpy as np

from ..constants import XBAR_INDEX
from .codegen import compiled
from .equations import branch_constants, branch_index

__all__ = ["nominal_rhs", "nominal_lie_terms", "lumped_disturbance"]

_ZERO_D = [0.0] * 6


def nominal_rhs(x, u) -> list[float]:
    """F(x, u, 0; c_nominal): the nominal model's right side, d = 0.

    Parameters
    ----------
    x : sequence of float (7,)
        State, order STATE_NAMES [ft/s, rad, ft, rad, rad/s, -, 1/s].
    u : sequence of float (2,)
        ``[delta_e, beta_c]`` [rad, -].

    Returns
    -------
    list of float (7,)
        The state derivative, on the thrust branch that ``x[5]`` is on.
    """
    return compiled().rhs(x, u, _ZERO_D,
                          branch_constants()[branch_index(x[5])])


def nominal_lie_terms(x) -> list[float]:
    """The nominal model's Lie terms at x (7,), on the branch x[5] is on
    (layout: :func:`ahvctl.model.codegen.lie_layout`)."""
    return compiled().lie_terms(x, branch_constants()[branch_index(x[5])])


def lumped_disturbance(x, u, d=None, perturbations=None) -> np.ndarray:
    """The lumped disturbance w of eq. (12), at one point or along a run.

    ``w = p^T [F(x, u, d; c_true) - F(x, u, 0; c_nominal)]``: the external
    disturbances plus the effect of the plant's perturbations, as the
    nominal model sees them (what the NDO estimates).  Both sides are on
    the thrust branch that beta is on.

    Parameters
    ----------
    x : array_like (7,) or (7, N)
        State(s), order STATE_NAMES.
    u : array_like (2,) or (2, N)
        Control(s) ``[delta_e, beta_c]``.
    d : array_like (6,) or (6, N), optional
        External disturbances (default zero).
    perturbations : optional
        The true plant's perturbations (see :func:`perturbation_dict`).

    Returns
    -------
    ndarray (6,) or (6, N)
    """
    rhs = compiled().rhs
    X = np.asarray(x, dtype=float)
    single = X.ndim == 1
    X = X.reshape(7, -1)
    U = np.asarray(u, dtype=float).reshape(2, -1)
    D = (np.zeros((6, X.shape[1])) if d is None
         else np.asarray(d, dtype=float).reshape(6, -1))
    true_c = branch_constants(perturbations)
    nom_c = branch_constants(None)
    rows = list(XBAR_INDEX)
    W = np.empty((6, X.shape[1]))
    zero = [0.0] * 6
    for k in range(X.shape[1]):
        xk, uk = X[:, k].tolist(), U[:, k].tolist()
        b = branch_index(xk[5])
        W[:, k] = (np.array(rhs(xk, uk, D[:, k].tolist(), true_c[b]))
                   - np.array(rhs(xk, uk, zero, nom_c[b])))[rows]
    return W[:, 0] if single else W


