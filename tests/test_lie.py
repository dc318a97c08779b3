"""Tests for ahvctl.tools.lie (Lie derivatives, relative degrees, Definition 1/2).

Expected values are computed by hand (or numerically, for the finite
difference check), never from the code under test.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import sympy as sp
from scipy.integrate import solve_ivp

from ahvctl.tools.lie import (
    DisturbanceClass,
    InputRelativeDegree,
    SingularDecouplingError,
    classify_disturbance,
    disturbance_relative_degree,
    input_relative_degree,
    lie_derivative,
    relative_degree_chain,
)

x1, x2, x3 = sp.symbols("x1 x2 x3")


def _same(a, b) -> bool:
    return sp.simplify(sp.sympify(a) - sp.sympify(b)) == 0


def _same_matrix(A, B) -> bool:
    A, B = sp.Matrix(A), sp.Matrix(B)
    return A.shape == B.shape and sp.simplify(A - B) == sp.zeros(*A.shape)


# ---------------------------------------------------------------------------
# lie_derivative
# ---------------------------------------------------------------------------

PENDULUM_F = sp.Matrix([x2, -sp.sin(x1)])


def test_lie_pendulum_hand_computed():
    X = [x1, x2]
    assert _same(lie_derivative(x1, PENDULUM_F, X), x2)
    assert _same(lie_derivative(x1, PENDULUM_F, X, 2), -sp.sin(x1))
    # L_f^3 x1 = d/dx1(-sin x1) * x2 = -cos(x1) x2
    assert _same(lie_derivative(x1, PENDULUM_F, X, 3), -sp.cos(x1) * x2)
    assert lie_derivative(x1, PENDULUM_F, X, 0) == x1
    # scalar, not a Matrix, for an n x 1 field
    assert not isinstance(lie_derivative(x1, PENDULUM_F, X), sp.MatrixBase)


def test_lie_plain_list_field_and_matrix_phi():
    # a flat list is a column; a 1 x 1 Matrix phi is accepted
    out = lie_derivative(sp.Matrix([x1 * x2]), [1, x1], [x1, x2])
    assert _same(out, x2 + x1**2)


def test_lie_multi_column_field_row():
    # phi = x1*x2, grad = [x2, x1]
    g = sp.Matrix([[1, x1], [0, x2**2]])
    row = lie_derivative(x1 * x2, g, [x1, x2])
    assert isinstance(row, sp.MatrixBase) and row.shape == (1, 2)
    assert _same_matrix(row, [[x2, x1 * x2 + x1 * x2**2]])


def test_lie_nested_LgLf():
    # L_g L_f x1 for pendulum with g = [0, 1]^T and p = [1, x1]^T (2 columns)
    G = sp.Matrix([[0, 1], [1, x1]])
    row = lie_derivative(lie_derivative(x1, PENDULUM_F, [x1, x2], 1), G, [x1, x2])
    # L_f x1 = x2 -> grad = [0, 1] -> row = [1, x1]
    assert _same_matrix(row, [[1, x1]])


@pytest.mark.parametrize(
    "phi, field, order, match",
    [
        (x1, sp.Matrix([x2, x1, 0]), 1, "rows"),  # 3 rows for n = 2
        (x1, sp.Matrix([[x2, x1]]), 1, "row"),  # row instead of column
        (x1, sp.Matrix([[1, 0], [0, 1]]), 2, "order must be 1"),
        (sp.Matrix([x1, x2]), PENDULUM_F, 1, "scalar"),
        ([x1, x2], PENDULUM_F, 1, "scalar"),
        (x1, PENDULUM_F, -1, "non-negative"),
    ],
)
def test_lie_bad_input(phi, field, order, match):
    with pytest.raises(ValueError, match=match):
        lie_derivative(phi, field, [x1, x2], order)


def test_lie_bad_types():
    with pytest.raises(TypeError, match="non-negative integer"):
        lie_derivative(x1, PENDULUM_F, [x1, x2], 1.5)
    with pytest.raises(TypeError, match="Symbol"):
        lie_derivative(x1, PENDULUM_F, [x1, x1 + x2])
    with pytest.raises(ValueError, match="repeated"):
        lie_derivative(x1, PENDULUM_F, [x1, x1])


def test_lie_finite_difference_along_trajectory():
    # nonlinear damped pendulum; h(x) = x1**2 * x2 + cos(x2)
    X = [x1, x2]
    f = sp.Matrix([x2, -sp.sin(x1) - sp.Rational(1, 2) * x2 + x1 * x2**2 / 4])
    h = x1**2 * x2 + sp.cos(x2)
    fnum = sp.lambdify(X, list(f), "numpy")
    hnum = sp.lambdify(X, h, "numpy")
    x0 = np.array([0.7, -0.4])
    dt = 1e-3

    def rhs(_t, y):
        return fnum(*y)

    def h_at(t):
        sol = solve_ivp(rhs, (0.0, t), x0, method="DOP853", rtol=1e-12, atol=1e-13)
        return hnum(*sol.y[:, -1])

    hp, hm, h0 = h_at(dt), h_at(-dt), hnum(*x0)
    pt = {x1: x0[0], x2: x0[1]}
    Lf1 = float(lie_derivative(h, f, X).subs(pt))
    Lf2 = float(lie_derivative(h, f, X, 2).subs(pt))
    assert Lf1 == pytest.approx((hp - hm) / (2 * dt), rel=1e-6, abs=1e-8)
    assert Lf2 == pytest.approx((hp - 2 * h0 + hm) / dt**2, rel=1e-4, abs=1e-5)


# ---------------------------------------------------------------------------
# Paper eq. (10): matched / mismatched SISO pair
# ---------------------------------------------------------------------------

X2 = [x1, x2]
G10 = sp.Matrix([0, 1])


def test_eq10a_mismatched():
    f = sp.Matrix([sp.atan(x2), 0])
    p = sp.Matrix([1, 0])
    ird = input_relative_degree(f, G10, [x1], X2, point={x2: 0})
    assert isinstance(ird, InputRelativeDegree)
    assert ird.degrees == (2,)
    assert _same_matrix(ird.decoupling_matrix, [[1 / (1 + x2**2)]])
    assert ird.point == {x2: 0}
    assert disturbance_relative_degree(f, p, [x1], X2) == (1,)
    cls = classify_disturbance(f, G10, p, [x1], X2, point={x2: 0})
    assert isinstance(cls, DisturbanceClass)
    assert cls.kind == "mismatched"
    assert cls.input_degrees == (2,) and cls.disturbance_degrees == (1,)
    assert "o_0 = 1" in cls.reason and "rho_0 = 2" in cls.reason


def test_eq10b_matched():
    f = sp.Matrix([sp.atan(x2), 0])
    p = sp.Matrix([0, 1])
    assert input_relative_degree(f, G10, [x1], X2).degrees == (2,)
    assert disturbance_relative_degree(f, p, [x1], X2) == (2,)
    cls = classify_disturbance(f, G10, p, sp.Matrix([x1]), X2)
    assert cls.kind == "matched"
    assert (cls.input_degrees, cls.disturbance_degrees) == ((2,), (2,))


def test_results_are_frozen():
    f = sp.Matrix([sp.atan(x2), 0])
    ird = input_relative_degree(f, G10, [x1], X2)
    assert ird.point is None
    with pytest.raises(dataclasses.FrozenInstanceError):
        ird.degrees = (1,)


# ---------------------------------------------------------------------------
# Singular / non-finite decoupling matrix
# ---------------------------------------------------------------------------


def test_singular_decoupling_at_point():
    # x1' = x2**3, x2' = u, y = x1 -> L_g L_f h = 3 x2**2, zero at x2 = 0
    f = sp.Matrix([x2**3, 0])
    ok = input_relative_degree(f, G10, [x1], X2, point={x2: 1})
    assert ok.degrees == (2,)
    assert _same_matrix(ok.decoupling_matrix, [[3 * x2**2]])
    with pytest.raises(SingularDecouplingError, match="singular") as exc:
        input_relative_degree(f, G10, [x1], X2, point={x1: 0.3, x2: 0})
    msg = str(exc.value)
    assert "x2" in msg and "0.3" in msg and "det" in msg
    assert isinstance(exc.value, ValueError)


def test_nonfinite_decoupling_at_point():
    # x1' = log(x2) -> L_g L_f h = 1/x2, not finite at x2 = 0
    f = sp.Matrix([sp.log(x2), 0])
    with pytest.raises(SingularDecouplingError, match="not finite"):
        input_relative_degree(f, G10, [x1], X2, point={x2: 0})


def test_point_must_fix_all_symbols():
    k = sp.Symbol("k")
    f = sp.Matrix([k * x2**2, 0])  # A = 2 k x2
    with pytest.raises(ValueError, match="k"):
        input_relative_degree(f, G10, [x1], X2, point={x2: 1})
    res = input_relative_degree(f, G10, [x1], X2, point={x2: 1, k: 2})
    assert _same_matrix(res.decoupling_matrix, [[2 * k * x2]])


# ---------------------------------------------------------------------------
# MIMO
# ---------------------------------------------------------------------------

X3 = [x1, x2, x3]
F3 = sp.Matrix([x2, x1 * x3, -x3])
G3 = sp.Matrix([[0, 0], [1, x3], [x1, 1]])


def test_mimo_degrees_and_decoupling_matrix():
    # y1 = x1: L_g x1 = [0, 0]; L_f x1 = x2; L_g x2 = [1, x3]  -> rho1 = 2
    # y2 = x3: L_g x3 = [x1, 1]                                 -> rho2 = 1
    res = input_relative_degree(F3, G3, [x1, x3], X3, point={x1: 0, x2: 0, x3: 0})
    assert res.degrees == (2, 1)
    assert _same_matrix(res.decoupling_matrix, [[1, x3], [x1, 1]])
    # det A = 1 - x1 x3 vanishes at x1 = x3 = 1 (string keys accepted)
    with pytest.raises(SingularDecouplingError, match="x3"):
        input_relative_degree(F3, G3, [x1, x3], X3, point={"x1": 1, "x2": 5, "x3": 1})


def test_mimo_cross_index_mismatch():
    # disturbance on x3 only:
    #   y1: L_p x1 = 0, L_p x2 = 0, L_p (x1 x3) = x1 -> o1 = 3
    #   y2: L_p x3 = 1                             -> o2 = 1
    # o2 = 1 < rho1 = 2, so mismatched although o2 == rho2
    p = sp.Matrix([0, 0, 1])
    assert disturbance_relative_degree(F3, p, [x1, x3], X3) == (3, 1)
    cls = classify_disturbance(F3, G3, p, [x1, x3], X3)
    assert cls.kind == "mismatched"
    assert "o_1 = 1" in cls.reason and "rho_0 = 2" in cls.reason


def test_non_square_rejected():
    with pytest.raises(ValueError, match="square"):
        input_relative_degree(F3, G3, [x1], X3)


# ---------------------------------------------------------------------------
# Disturbance relative degree corner cases
# ---------------------------------------------------------------------------


def test_disturbance_never_reaches_output():
    # x1' = x2, x2' = u, x3' = -x3 + w, y = x1: w never reaches y
    f = sp.Matrix([x2, 0, -x3])
    g = sp.Matrix([0, 1, 0])
    p = sp.Matrix([0, 0, 1])
    assert disturbance_relative_degree(f, p, [x1], X3) == (None,)
    cls = classify_disturbance(f, g, p, [x1], X3)
    assert cls.kind == "matched" and cls.disturbance_degrees == (None,)
    assert "does not reach" in cls.reason


def test_disturbance_behind_input_is_matched():
    # x1' = x2, x2' = x3 + u, x3' = w, y = x1 -> rho = 2, o = 3
    f = sp.Matrix([x2, x3, 0])
    g = sp.Matrix([0, 1, 0])
    p = sp.Matrix([0, 0, 1])
    cls = classify_disturbance(f, g, p, [x1], X3)
    assert (cls.input_degrees, cls.disturbance_degrees) == ((2,), (3,))
    assert cls.kind == "matched"


def test_disturbance_multi_column_p():
    # p with 2 columns; second column reaches y = x1 directly
    f = sp.Matrix([x2, 0])
    p = sp.Matrix([[0, x2], [1, 0]])
    assert disturbance_relative_degree(f, p, [x1], X2) == (1,)
    # first column alone: o = 2
    assert disturbance_relative_degree(f, p[:, 0], [x1], X2) == (2,)


# ---------------------------------------------------------------------------
# No relative degree, simplify flag, chain
# ---------------------------------------------------------------------------


def test_no_relative_degree_names_output():
    # y2 = x2 is never affected by u
    f = sp.Matrix([0, 0])
    g = sp.Matrix([[1, 0], [0, 0]])
    with pytest.raises(ValueError, match=r"output 1"):
        input_relative_degree(f, g, [x1, x2], X2)


def test_simplify_flag_hidden_zero():
    # g1 = sin^2 + cos^2 - 1 is identically zero, but expand() cannot see it
    hidden = sp.sin(x2) ** 2 + sp.cos(x2) ** 2 - 1
    f = sp.Matrix([x2, 0])
    g = sp.Matrix([hidden, 1])
    assert input_relative_degree(f, g, [x1], X2, simplify=True).degrees == (2,)
    res = input_relative_degree(f, g, [x1], X2, simplify=True, point={x2: 0})
    assert _same_matrix(res.decoupling_matrix, [[1]])
    # default (expand) test treats it as nonzero; A(0) = [[0]] is singular
    assert input_relative_degree(f, g, [x1], X2).degrees == (1,)
    with pytest.raises(SingularDecouplingError):
        input_relative_degree(f, g, [x1], X2, point={x2: 0})


def test_float_zero_entries_are_zero():
    # a Float 0.0 entry (sympy: Float(0.0) != 0) must still count as zero
    f = sp.Matrix([x2, 0])
    g = sp.Matrix([sp.Float(0.0), 1.0])
    assert input_relative_degree(f, g, [x1], X2).degrees == (2,)


def test_relative_degree_chain():
    chain = relative_degree_chain(x1, PENDULUM_F, [x1, x2], 3)
    assert len(chain) == 3
    for got, want in zip(chain, [x1, x2, -sp.sin(x1)], strict=True):
        assert _same(got, want)
    assert relative_degree_chain(x1, PENDULUM_F, [x1, x2], 0) == []


# ---------------------------------------------------------------------------
# Size: a 7-state hypersonic-like model needs no sympy.simplify
# ---------------------------------------------------------------------------


def test_seven_state_model_needs_no_simplify(monkeypatch):
    """The relative degrees of a 7-state AHV-like model are decided with
    expand alone (simplify, slow on models of this size, is never called
    unless asked for) -- and they are right: (3, 4)."""
    import ahvctl.tools.lie as lie_module

    calls = []

    def no_simplify(*args, **kwargs):
        calls.append(args)
        raise AssertionError("sympy.simplify called")
    monkeypatch.setattr(lie_module.sympy, "simplify", no_simplify)
    V, h, gam, th, q, b, bd = X = sp.symbols("V h gamma theta q beta betadot")
    alpha = th - gam
    qbar = sp.Rational(1, 2) * 2.43e-5 * sp.exp(-h / 24000) * V**2
    r = h + 20903500
    thrust = qbar * 3603 * (0.02576 * b + 0.00336)
    drag = qbar * 3603 * (0.65 * alpha**2 + 0.004 * alpha + 0.008)
    lift = qbar * 3603 * 0.6 * alpha
    mom = (
        qbar * 3603 * 80 * (-0.035 * alpha**2 + 0.036 * alpha + 5.3e-6 - 0.0292 * alpha)
    )
    f = sp.Matrix(
        [
            (thrust * sp.cos(alpha) - drag) / 9375 - 1.39e16 * sp.sin(gam) / r**2,
            V * sp.sin(gam),
            (lift + thrust * sp.sin(alpha)) / (9375 * V)
            - (1.39e16 - V**2 * r) * sp.cos(gam) / (V * r**2),
            q,
            mom / 7e6,
            bd,
            -28 * bd - 400 * b,
        ]
    )
    g = sp.zeros(7, 2)
    g[6, 0] = 400  # throttle command -> betadot'
    g[4, 1] = qbar * 3603 * 80 * 0.0292 / 7e6  # elevator -> q'
    # V: V' ~ beta, beta' = betadot, betadot' ~ u1          -> rho_V = 3
    # h: h' ~ gamma, gamma' ~ theta, theta' = q, q' ~ u2  -> rho_h = 4
    pt = {V: 7846.0, h: 86000.0, gam: 0.0, th: 0.0315, q: 0.0, b: 0.18, bd: 0.0}
    res = input_relative_degree(f, g, [V, h], X, point=pt)
    assert res.degrees == (3, 4)
    assert lie_derivative(h, f, X, 4).free_symbols <= set(X)
    # a disturbance on V': L_p V = 1; L_p h = 0, L_p L_f h = sin(gamma)
    assert disturbance_relative_degree(f, sp.eye(7)[:, [0]], [V, h], X) == \
        (1, 2)
    assert calls == []
    # the patch is live: asking for simplify reaches it
    with pytest.raises(AssertionError, match="simplify called"):
        input_relative_degree(f, g, [V, h], X, simplify=True)
