"""Closed-loop linear analysis at trim and the paper's algebra (eqs. 19-25)."""

from __future__ import annotations

import numpy as np
import pytest

from ahvctl.analysis.linear import (
    closed_loop_linearization,
    dc_gains,
    eigenvalue_table,
    eq23_matrices,
    eq23_residuals,
    lumped_disturbance_map,
)
from ahvctl.blocks.controllers import Gains, HurwitzError, check_gains


def test_baseline_eigenvalues_are_the_polynomial_roots():
    """The paper's gains factor by hand as s^3 + 1.7 s^2 + 0.92 s + 0.16 =
    (s + 0.4)(s + 0.5)(s + 0.8) and s^4 + 2.3 s^3 + 1.94 s^2 + 0.712 s +
    0.096 = (s + 0.4)(s + 0.5)(s + 0.6)(s + 0.8): the linearised baseline
    loop must have exactly these eigenvalues (exact linearisation)."""
    table = eigenvalue_table()
    assert len(table) == 7
    assert sorted(lbl for *_, lbl in table).count("velocity") == 3
    # double roots split by ~1e-7 numerically
    ev = np.sort_complex(np.array([e for e, _, _ in table]))
    np.testing.assert_allclose(ev.real, [-0.8, -0.8, -0.6, -0.5, -0.5,
                                         -0.4, -0.4], atol=1e-5)
    np.testing.assert_allclose(ev.imag, 0.0, atol=1e-5)
    for e, root, _ in table:        # each paired with its own root
        assert abs(e - root) < 1e-5


def test_eigenvalues_follow_other_gains():
    # distinct roots (repeated ones are ill-conditioned: a 4-fold root moves
    # by eps^(1/4) under a finite-difference error eps)
    g = Gains(c10=3.0, c11=6.5, c12=4.5,                 # (s+1)(s+1.5)(s+2)
              c20=24.0, c21=50.0, c22=35.0, c23=10.0)    # (s+1)(s+2)(s+3)(s+4)
    ev = np.sort(np.linalg.eigvals(closed_loop_linearization("baseline",
                                                             gains=g).A).real)
    np.testing.assert_allclose(ev, [-4, -3, -2, -2, -1.5, -1, -1], atol=1e-4)


def test_hurwitz_check():
    check_gains(Gains())
    with pytest.raises(HurwitzError, match="roots"):
        check_gains(Gains(c11=0.05))        # s^3 + 1.7 s^2 + 0.05 s + 0.16
    with pytest.raises(ValueError, match="not finite"):
        check_gains(Gains(c23=float("inf")))


def test_ndo_loop_has_no_linearisation():
    with pytest.raises(ValueError, match="not differentiable"):
        closed_loop_linearization("ndobc")


def test_lumped_disturbance_map():
    M = lumped_disturbance_map()
    expected = np.eye(6)
    # w4 = d4 - d2: alpha' carries the whole gamma' (docs/model.md,
    # "Equations"), so the lumped w of eq. (12) has d4 - d2 in the alpha row
    expected[3, 1] = -1.0
    np.testing.assert_allclose(M, expected, atol=1e-12)


def test_dc_gain_zero_with_perfect_compensation():
    g = dc_gains("full")
    U, C = g["uncompensated"], g["compensated"]
    # every d_i moves (V, h) without compensation ...
    assert np.all(np.abs(U).max(axis=0) > 1e-3)
    # ... and perfect compensation removes it (to finite-difference accuracy)
    assert np.all(np.abs(C) <= 1e-5 * np.abs(U).max(axis=0))


def test_naive_compensation_leaves_dc_gain():
    g = dc_gains("naive")
    C, U = g["compensated"], g["uncompensated"]
    # mismatched channels are not cancelled by input-channel compensation
    assert np.abs(C[1, 1]) > 0.1 * np.abs(U[1, 1])      # d2 -> h


def test_eq23_identities(nominal_trim):
    x = nominal_trim.x + np.array([50.0, 0.003, 300.0, 0.005, 0.002, 0.05, 0.01])
    Dres, Rres = eq23_residuals(x, (15180.0, 112000.0))
    m = eq23_matrices(x)
    assert np.abs(m["D"]).max() > 1.0                     # not trivially zero
    # C Abar^-1 D(x) = 0 relative to the size of D
    assert np.abs(Dres).max() < 1e-12 * np.abs(m["D"]).max() * 100
    assert np.abs(Rres).max() < 1e-9 * 112000.0
    # Abar's eigenvalues are the roots of the eq. (19) polynomials, factored
    # by hand (see test_baseline_eigenvalues_are_the_polynomial_roots)
    np.testing.assert_allclose(np.poly(m["Abar"][:3, :3]),
                               np.poly([-0.4, -0.5, -0.8]), atol=1e-12)
    np.testing.assert_allclose(np.poly(m["Abar"][3:, 3:]),
                               np.poly([-0.4, -0.5, -0.6, -0.8]), atol=1e-12)
    assert np.all(m["Abar"][:3, 3:] == 0) and np.all(m["Abar"][3:, :3] == 0)


def test_eq23_abar_follows_other_gains(nominal_trim):
    """With gains of hand-factored polynomials, (s + 1)(s + 1.5)(s + 2) and
    (s + 1)(s + 2)(s + 3)(s + 4), Abar has their roots; and they are the
    eigenvalues of the loop linearised by finite differences (a second
    formulation: the nonlinear law and plant, not the z-coordinates)."""
    g = Gains(c10=3.0, c11=6.5, c12=4.5, c20=24.0, c21=50.0, c22=35.0,
              c23=10.0)
    A = eq23_matrices(nominal_trim.x, g)["Abar"]
    hand = [-4, -3, -2, -2, -1.5, -1, -1]
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(A).real), hand,
                               atol=1e-6)
    np.testing.assert_allclose(np.linalg.eigvals(A).imag, 0, atol=1e-6)
    lin = closed_loop_linearization("baseline", gains=g)
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(lin.A).real),
                               np.sort(np.linalg.eigvals(A).real), atol=1e-4)


def test_eq23_fails_for_naive_gamma(nominal_trim):
    """The identity is specific to the paper's Gamma: with the naive one
    C Abar^-1 D(x) != 0 (this is why the naive design keeps offsets)."""
    m = eq23_matrices(nominal_trim.x)
    Lp = m["D"] - m["Phi"]                  # D = Lp rows + Phi
    Dn = Lp.copy()
    Dn[2] -= Lp[2]
    Dn[6] -= Lp[6]
    res = m["C"] @ np.linalg.inv(m["Abar"]) @ Dn
    assert np.abs(res).max() > 1e-3
