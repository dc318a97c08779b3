"""When a decoupling matrix counts as singular (no dependencies: the
numeric control law and the symbolic relative-degree check share it)."""

from __future__ import annotations

import math

__all__ = ["SINGULAR_RTOL", "decoupling_singular"]

#: The decoupling matrix A(x) counts as singular where
#: ``|det A| <= SINGULAR_RTOL * prod_i ||A_i||_2`` (rows A_i): ahvctl's
#: choice, used by the control law (plain Python and compiled) and by
#: :func:`ahvctl.tools.lie.input_relative_degree` alike.
SINGULAR_RTOL = 1e-10


def decoupling_singular(det: float, rows, rtol: float = SINGULAR_RTOL) -> bool:
    """Whether a decoupling matrix counts as singular.

    ``|det A| <= rtol * prod_i ||A_i||_2`` over the rows ``A_i``
    (or a non-finite determinant).  The numba control law evaluates the
    same expression for its 2x2 matrix.

    Parameters
    ----------
    det : float
        ``det A``.
    rows : sequence of sequences of float
        The rows of ``A``.
    rtol : float
        Relative threshold (default
        :data:`~ahvctl.constants.SINGULAR_RTOL`).
    """
    scale = 1.0
    for row in rows:
        scale *= math.sqrt(sum(v * v for v in row))
    return not abs(det) > rtol * scale
