"""Lie derivatives and relative degrees of control-affine sympy models.

Generic tools for models of the form

.. math::

    \\dot x = f(x) + g(x) u + p(x) w, \\qquad y = h(x),

with ``x`` a sequence of ``n`` sympy symbols, ``f`` an ``n x 1`` sympy
``Matrix``, ``g`` an ``n x m`` input matrix, ``p`` an ``n x q`` disturbance
matrix and ``h`` a list (or column ``Matrix``) of scalar output expressions.

The input relative degree (IRD) follows A. Isidori, *Nonlinear Control
Systems*, 3rd ed., Springer, 1995, Sec. 5.1, and J. Yang, S. Li, C. Sun and
L. Guo, "Nonlinear-disturbance-observer-based robust flight control for
airbreathing hypersonic vehicles", IEEE Trans. Aerospace and Electronic
Systems 49(2), 2013, Definition 1.  The disturbance relative degree (DRD) and
the matched / mismatched classification follow Definition 2 of the same
paper.

No expression is simplified unless asked for (``simplify=True``): Lie
derivatives are built as ``Matrix([phi]).jacobian(x) * field`` so that large
models (several states, repeated Lie derivatives) stay tractable.  Nothing is
cached between calls.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import sympy

from ..errors import InputError, InputTypeError, SingularDecouplingError
from .decoupling import SINGULAR_RTOL, decoupling_singular

__all__ = [
    "DisturbanceClass",
    "InputRelativeDegree",
    "SingularDecouplingError",
    "classify_disturbance",
    "disturbance_relative_degree",
    "input_relative_degree",
    "lie_derivative",
    "relative_degree_chain",
]



# SingularDecouplingError lives in ahvctl.errors (no sympy needed to raise it)


@dataclass(frozen=True)
class InputRelativeDegree:
    """Input relative degrees and decoupling matrix of a square model.

    Attributes
    ----------
    degrees : tuple of int
        Input relative degree ``rho_i`` of each output ``h[i]``.
    decoupling_matrix : sympy.ImmutableMatrix
        The ``m x m`` decoupling matrix ``A(x)`` whose row ``i`` is
        ``L_g L_f^(rho_i - 1) h_i``.
    point : dict or None
        The point (symbol -> number) at which ``A(x)`` was checked for
        nonsingularity, or None if no point was given.
    """

    degrees: tuple[int, ...]
    decoupling_matrix: sympy.ImmutableMatrix
    point: dict | None = None


@dataclass(frozen=True)
class DisturbanceClass:
    """Matched / mismatched classification of a disturbance (Definition 2).

    Attributes
    ----------
    input_degrees : tuple of int
        Input relative degrees ``rho_i``.
    disturbance_degrees : tuple of (int or None)
        Disturbance relative degrees ``o_i``; None where the disturbance
        does not reach output ``i`` (up to the search order).
    kind : str
        ``"matched"`` or ``"mismatched"``.
    reason : str
        Human-readable justification of `kind`.
    """

    input_degrees: tuple[int, ...]
    disturbance_degrees: tuple[int | None, ...]
    kind: str
    reason: str


# ---------------------------------------------------------------------------
# Input normalisation helpers
# ---------------------------------------------------------------------------


def _as_symbols(x: Any) -> tuple[sympy.Symbol, ...]:
    if isinstance(x, sympy.MatrixBase):
        x = list(x)
    elif isinstance(x, sympy.Symbol):
        x = [x]
    try:
        xs = tuple(x)
    except TypeError:
        raise InputTypeError(
            f"x must be a sequence of sympy symbols, got {type(x).__name__}",
            "x", "a sequence of sympy symbols") from None
    if len(xs) == 0:
        raise InputError("x must contain at least one state symbol")
    for s in xs:
        if not isinstance(s, sympy.Symbol):
            raise InputTypeError(f"state {s!r} in x is not a sympy Symbol",
                                 "x", "a sequence of sympy symbols")
    if len(set(xs)) != len(xs):
        raise InputError(f"x contains repeated symbols: {xs}")
    return xs


def _as_field(field: Any, n: int, name: str = "field") -> sympy.Matrix:
    try:
        M = sympy.Matrix(field)
    except Exception as exc:  # sympy raises several types here
        raise InputError(
            f"{name} cannot be converted to a sympy Matrix: {exc}"
        ) from exc
    if M.rows != n or M.cols < 1:
        hint = ""
        if M.rows == 1 and M.cols == n:
            hint = " (got a row; pass a column, e.g. sympy.Matrix([...]))"
        raise InputError(
            f"{name} must have n = {n} rows (one per state) and at least one "
            f"column, got shape {M.rows} x {M.cols}{hint}"
        )
    return M


def _as_scalar(phi: Any, name: str = "phi") -> sympy.Expr:
    if isinstance(phi, (list, tuple, np.ndarray)):
        phi = sympy.Matrix(phi)
    if isinstance(phi, sympy.MatrixBase):
        if phi.shape != (1, 1):
            raise InputError(
                f"{name} must be a scalar expression, got a "
                f"{phi.rows} x {phi.cols} Matrix"
            )
        phi = phi[0, 0]
    try:
        return sympy.sympify(phi)
    except sympy.SympifyError as exc:
        raise InputError(f"{name} is not a valid sympy expression: {exc}") from exc


def _as_outputs(h: Any) -> list[sympy.Expr]:
    if isinstance(h, sympy.MatrixBase):
        if h.rows != 1 and h.cols != 1:
            raise InputError(
                f"h must be a vector of outputs, got a {h.rows} x {h.cols} Matrix"
            )
        items = list(h)
    elif isinstance(h, (list, tuple)):
        items = list(h)
    else:
        items = [h]
    if len(items) == 0:
        raise InputError("h must contain at least one output")
    return [_as_scalar(hi, name=f"h[{i}]") for i, hi in enumerate(items)]


def _as_order(order: Any, name: str = "order") -> int:
    if isinstance(order, bool) or not isinstance(order, (int, np.integer)):
        raise InputTypeError(
            f"{name} must be a non-negative integer, got {order!r}", name,
            "a non-negative integer")
    if order < 0:
        raise InputError(f"{name} must be a non-negative integer, got {order}")
    return int(order)


def _is_zero(expr: sympy.Expr, simplify: bool) -> bool:
    """Symbolic "identically zero" test (no numerical evaluation)."""
    expr = sympy.sympify(expr)
    if expr == 0 or (expr.is_Number and expr.is_zero):
        return True
    reduced = sympy.simplify(expr) if simplify else sympy.expand(expr)
    # ``Float(0.0) == 0`` is False in sympy, hence the explicit Number test
    return reduced == 0 or bool(reduced.is_Number and reduced.is_zero)


def _lie_row(phi: sympy.Expr, field: sympy.Matrix, x: tuple) -> sympy.Matrix:
    """Return the 1 x k row ``dphi/dx * field`` (no simplification)."""
    return sympy.Matrix([phi]).jacobian(x) * field


# ---------------------------------------------------------------------------
# Public API
# ---------------------------------------------------------------------------


def lie_derivative(
    phi: Any, field: Any, x: Sequence[sympy.Symbol], order: int = 1
) -> sympy.Expr | sympy.Matrix:
    """Lie derivative of a scalar function along a vector field.

    Computes ``L_field^order phi`` with ``L_field phi = (dphi/dx) field``.

    Parameters
    ----------
    phi : sympy expression (or 1 x 1 Matrix)
        Scalar function of the states.
    field : sympy Matrix or sequence
        Vector field with ``n`` rows.  An ``n x 1`` field (e.g. ``f``) gives a
        scalar result; an ``n x k`` field with ``k > 1`` (e.g. ``g`` or ``p``)
        is differentiated column by column and gives a ``1 x k`` row.  A flat
        list is interpreted as a column.
    x : sequence of sympy.Symbol
        State symbols, length ``n``.
    order : int, optional
        Number of repeated derivatives (default 1).  ``order=0`` returns
        `phi`.  For a multi-column field only ``order=1`` is allowed: write
        ``L_g L_f^k phi`` as
        ``lie_derivative(lie_derivative(phi, f, x, k), g, x)``.

    Returns
    -------
    sympy.Expr or sympy.Matrix
        Scalar expression for an ``n x 1`` field, ``1 x k`` Matrix otherwise.
        The result is not simplified.

    Raises
    ------
    ahvctl.errors.InputError
        If the shapes of `phi`, `field` and `x` are inconsistent, or if
        ``order != 1`` for a multi-column field.
    ahvctl.errors.InputTypeError
        If `x` does not hold sympy symbols or `order` is not an integer.

    Examples
    --------
    >>> import sympy
    >>> x1, x2 = sympy.symbols("x1 x2")
    >>> f = sympy.Matrix([x2, -sympy.sin(x1)])
    >>> lie_derivative(x1, f, [x1, x2], 2)
    -sin(x1)
    """
    xs = _as_symbols(x)
    F = _as_field(field, len(xs), name="field")
    phi = _as_scalar(phi)
    order = _as_order(order)

    if F.cols == 1:
        for _ in range(order):
            phi = _lie_row(phi, F, xs)[0, 0]
        return phi
    if order != 1:
        raise InputError(
            f"order must be 1 for a multi-column field ({F.rows} x {F.cols}), "
            f"got order={order}; nest calls to build L_g L_f^k phi"
        )
    return _lie_row(phi, F, xs)


def _first_nonzero_rows(
    f: sympy.Matrix,
    B: sympy.Matrix,
    h: list[sympy.Expr],
    x: tuple,
    max_order: int,
    simplify: bool,
) -> list[tuple[int | None, sympy.Matrix | None]]:
    """For each output, smallest k <= max_order with L_B L_f^(k-1) h_i != 0."""
    out: list[tuple[int | None, sympy.Matrix | None]] = []
    for hi in h:
        phi = hi
        found: tuple[int | None, sympy.Matrix | None] = (None, None)
        for k in range(1, max_order + 1):
            if k > 1:
                phi = _lie_row(phi, f, x)[0, 0]
            row = _lie_row(phi, B, x)
            if not all(_is_zero(e, simplify) for e in row):
                found = (k, row)
                break
        out.append(found)
    return out


def _normalise_point(point: Mapping, x: tuple) -> dict:
    by_name = {s.name: s for s in x}
    pt: dict = {}
    for key, val in point.items():
        if isinstance(key, str):
            if key not in by_name:
                raise InputError(f"point key {key!r} is not a state name in x")
            key = by_name[key]
        pt[key] = val
    return pt


def _check_nonsingular(A: sympy.Matrix, point: dict) -> None:
    A_pt = A.subs(point).evalf()
    free = A_pt.free_symbols
    if free:
        raise InputError(
            f"point {point} does not fix all symbols of the decoupling "
            f"matrix; missing values for {sorted(free, key=str)}"
        )
    vals = np.empty(A.shape, dtype=complex)
    for i in range(A.rows):
        for j in range(A.cols):
            try:
                vals[i, j] = complex(A_pt[i, j])
            except (TypeError, ValueError):
                vals[i, j] = complex(np.nan)
    if not np.all(np.isfinite(vals)):
        raise SingularDecouplingError(
            f"decoupling matrix A(x) is not finite at point {point}: "
            f"A = {A_pt.tolist()}"
        )
    scale = np.maximum(1.0, np.abs(vals.real))
    if np.any(np.abs(vals.imag) > 1e-12 * scale):
        raise SingularDecouplingError(
            f"decoupling matrix A(x) is not real at point {point}: A = {A_pt.tolist()}"
        )
    Anum = vals.real
    det = float(np.linalg.det(Anum))
    if decoupling_singular(det, Anum.tolist()):
        denom = float(np.prod(np.linalg.norm(Anum, axis=1)))
        rel_det = abs(det) / denom if denom > 0 else 0.0
        cond = float(np.linalg.cond(Anum)) if denom > 0 else math.inf
        raise SingularDecouplingError(
            f"decoupling matrix A(x) is singular at point {point}: "
            f"det = {det:.3e}, relative det = {rel_det:.3e} "
            f"(tol {SINGULAR_RTOL:g}), condition number = {cond:.3e}, "
            f"A = {Anum.tolist()}"
        )


def input_relative_degree(
    f: Any,
    g: Any,
    h: Any,
    x: Sequence[sympy.Symbol],
    point: Mapping | None = None,
    max_order: int | None = None,
    simplify: bool = False,
) -> InputRelativeDegree:
    """Input relative degrees and decoupling matrix (Definition 1).

    For each output ``h_i``, ``rho_i`` is the smallest ``k`` such that the
    row ``L_g L_f^(k-1) h_i`` is not identically zero (Isidori, Sec. 5.1;
    Yang et al. 2013, Definition 1).  The test is symbolic: an entry is zero
    if it is structurally zero or ``sympy.expand`` reduces it to zero (or
    ``sympy.simplify`` if `simplify` is True).  Identities hidden from
    `expand` (e.g. ``sin(x)**2 + cos(x)**2 - 1``) need ``simplify=True``.

    Parameters
    ----------
    f : sympy Matrix, n x 1
        Drift vector field.
    g : sympy Matrix, n x m
        Input matrix.
    h : sequence or sympy Matrix of m expressions
        Outputs (square systems only: as many outputs as inputs).
    x : sequence of sympy.Symbol
        State symbols, length ``n``.
    point : dict, optional
        Values (symbol or state name -> number) at which the decoupling
        matrix must be nonsingular.  Must fix every symbol appearing in
        ``A(x)`` (states and any model parameters).
    max_order : int, optional
        Largest relative degree searched for (default ``n``).
    simplify : bool, optional
        Use ``sympy.simplify`` in the zero test (slow on large models).

    Returns
    -------
    InputRelativeDegree
        Degrees, decoupling matrix ``A(x)`` and the point used.

    Raises
    ------
    ahvctl.errors.InputError
        On shape mismatch, non-square systems, or if some output has no
        relative degree ``<= max_order`` (the error names the output index).
    ahvctl.errors.InputTypeError
        If `x` does not hold sympy symbols or `max_order` is not an integer.
    SingularDecouplingError
        If `point` is given and ``A(point)`` is singular
        (:func:`ahvctl.tools.decoupling.decoupling_singular`: ``|det A| <=
        SINGULAR_RTOL prod_i ||A_i||_2``), non-finite or non-real.
    """
    xs = _as_symbols(x)
    n = len(xs)
    F = _as_field(f, n, name="f")
    if F.cols != 1:
        raise InputError(f"f must be an n x 1 column, got shape {F.rows} x {F.cols}")
    G = _as_field(g, n, name="g")
    H = _as_outputs(h)
    if len(H) != G.cols:
        raise InputError(
            f"input_relative_degree needs a square system: h has {len(H)} "
            f"outputs but g has {G.cols} input columns"
        )
    max_order = n if max_order is None else _as_order(max_order, "max_order")

    rows = _first_nonzero_rows(F, G, H, xs, max_order, simplify)
    degrees: list[int] = []
    A_rows = []
    for i, (k, row) in enumerate(rows):
        if k is None:
            raise InputError(
                f"output {i} (h[{i}] = {H[i]}) has no input relative degree "
                f"<= max_order = {max_order}: L_g L_f^(k-1) h[{i}] is "
                f"identically zero for k = 1..{max_order}"
            )
        degrees.append(k)
        A_rows.append(row)
    A = sympy.ImmutableMatrix(sympy.Matrix.vstack(*A_rows))

    pt = None
    if point is not None:
        pt = _normalise_point(point, xs)
        _check_nonsingular(A, pt)
    return InputRelativeDegree(degrees=tuple(degrees), decoupling_matrix=A, point=pt)


def disturbance_relative_degree(
    f: Any,
    p: Any,
    h: Any,
    x: Sequence[sympy.Symbol],
    max_order: int | None = None,
    simplify: bool = False,
) -> tuple[int | None, ...]:
    """Disturbance relative degrees (Definition 2).

    For each output ``h_i``, ``o_i`` is the smallest ``k`` such that
    ``L_p L_f^(k-1) h_i`` is not identically zero (same symbolic zero test
    as :func:`input_relative_degree`).

    Parameters
    ----------
    f : sympy Matrix, n x 1
        Drift vector field.
    p : sympy Matrix, n x q
        Disturbance input matrix.
    h : sequence or sympy Matrix of expressions
        Outputs (any number).
    x : sequence of sympy.Symbol
        State symbols, length ``n``.
    max_order : int, optional
        Largest degree searched for (default ``n``).
    simplify : bool, optional
        Use ``sympy.simplify`` in the zero test.

    Returns
    -------
    tuple of (int or None)
        ``o_i`` per output; None if the disturbance does not reach output
        ``i`` for any ``k <= max_order`` (for a model with ``n`` states and
        the default ``max_order``, it then never reaches it).

    Raises
    ------
    ahvctl.errors.InputError
        On shape mismatch.
    """
    xs = _as_symbols(x)
    n = len(xs)
    F = _as_field(f, n, name="f")
    if F.cols != 1:
        raise InputError(f"f must be an n x 1 column, got shape {F.rows} x {F.cols}")
    P = _as_field(p, n, name="p")
    H = _as_outputs(h)
    max_order = n if max_order is None else _as_order(max_order, "max_order")
    rows = _first_nonzero_rows(F, P, H, xs, max_order, simplify)
    return tuple(k for k, _ in rows)


def classify_disturbance(
    f: Any,
    g: Any,
    p: Any,
    h: Any,
    x: Sequence[sympy.Symbol],
    point: Mapping | None = None,
    *,
    max_order: int | None = None,
    simplify: bool = False,
) -> DisturbanceClass:
    """Classify a disturbance as matched or mismatched (Definition 2).

    The disturbance is *mismatched* if some disturbance relative degree is
    strictly lower than some input relative degree (``o_i < rho_j`` for some
    ``i, j``), and *matched* otherwise.  Outputs the disturbance never
    reaches (``o_i`` is None) cannot make it mismatched.  Indices in
    `reason` are 0-based (``o_0`` refers to ``h[0]``).

    Parameters
    ----------
    f, g, p : sympy Matrix
        Drift (n x 1), input (n x m) and disturbance (n x q) matrices.
    h : sequence or sympy Matrix of m expressions
        Outputs.
    x : sequence of sympy.Symbol
        State symbols.
    point : dict, optional
        Passed to :func:`input_relative_degree` (nonsingularity check).
    max_order : int, optional
        Largest degree searched for (default ``n``).
    simplify : bool, optional
        Use ``sympy.simplify`` in the zero tests.

    Returns
    -------
    DisturbanceClass
        Degrees, ``kind`` and ``reason``.

    Raises
    ------
    ahvctl.errors.InputError, SingularDecouplingError
        As raised by :func:`input_relative_degree`.
    """
    ird = input_relative_degree(
        f, g, h, x, point=point, max_order=max_order, simplify=simplify
    )
    drd = disturbance_relative_degree(
        f, p, h, x, max_order=max_order, simplify=simplify
    )
    rho = ird.degrees
    reached = [(i, o) for i, o in enumerate(drd) if o is not None]
    j_max = max(range(len(rho)), key=lambda j: rho[j])
    if reached:
        i_min, o_min = min(reached, key=lambda t: t[1])
    if reached and o_min < rho[j_max]:
        kind = "mismatched"
        reason = (
            f"disturbance relative degree o_{i_min} = {o_min} is lower than "
            f"input relative degree rho_{j_max} = {rho[j_max]}: the "
            f"disturbance enters the output dynamics before the control does"
        )
    else:
        kind = "matched"
        if reached:
            reason = (
                f"every disturbance relative degree (min o_{i_min} = {o_min}) "
                f"is >= every input relative degree (max rho_{j_max} = "
                f"{rho[j_max]})"
            )
        else:
            reason = "the disturbance does not reach any output"
    return DisturbanceClass(
        input_degrees=rho, disturbance_degrees=drd, kind=kind, reason=reason
    )


def relative_degree_chain(
    h_i: Any, f: Any, x: Sequence[sympy.Symbol], order: int
) -> list[sympy.Expr]:
    """Linearising coordinates ``[h_i, L_f h_i, ..., L_f^(order-1) h_i]``.

    Parameters
    ----------
    h_i : sympy expression
        One output.
    f : sympy Matrix, n x 1
        Drift vector field.
    x : sequence of sympy.Symbol
        State symbols.
    order : int
        Number of coordinates (typically the relative degree ``rho_i``).

    Returns
    -------
    list of sympy.Expr
        The ``order`` coordinates ``z_i`` (unsimplified).
    """
    xs = _as_symbols(x)
    F = _as_field(f, len(xs), name="f")
    if F.cols != 1:
        raise InputError(f"f must be an n x 1 column, got shape {F.rows} x {F.cols}")
    order = _as_order(order)
    phi = _as_scalar(h_i, name="h_i")
    chain: list[sympy.Expr] = []
    for k in range(order):
        if k:
            phi = _lie_row(phi, F, xs)[0, 0]
        chain.append(phi)
    return chain
