"""The symbolic model against the float formulation and the paper's algebra."""

from __future__ import annotations

import math

import numpy as np
import pytest
import sympy as sp

from ahvctl import model
from ahvctl.constants import PERTURBATION_NAMES, THRUST_BRANCHES


def _c(perturbations=None, branch="low"):
    return dict(zip(model.CONSTANT_NAMES,
                    model.constants_vector(perturbations, branch)))


def _c_t_spec(beta):
    """C_T as Yang et al. 2013 print it (Section II)."""
    return 0.02576 * beta if beta < 1 else 0.0224 + 0.00336 * beta


def test_thrust_coefficient_is_the_spec_piecewise():
    beta = sp.Symbol("beta", real=True)
    piecewise = model.c_t_piecewise()
    for b in (0.0, 0.2, 0.999, 1.0, 1.7, 3.0):
        assert float(piecewise.subs(beta, b)) == pytest.approx(
            _c_t_spec(b), rel=1e-15, abs=1e-18)
        # the branch constants the model runs on give the same C_T
        c = dict(zip(model.CONSTANT_NAMES,
                     model.constants_vector(None, model.thrust_branch(b))))
        assert c["cT_slope"] * b + c["cT_offset"] == pytest.approx(
            _c_t_spec(b), rel=1e-15, abs=1e-18)
    assert model.thrust_branch(0.999) == "low"
    assert model.thrust_branch(1.0) == "high"       # beta >= 1 (Section II)
    assert dict(THRUST_BRANCHES) == {"low": (0.02576, 0.0),
                                     "high": (0.00336, 0.0224)}


def test_generated_rhs_equals_float_formulation(cm):
    rng = np.random.default_rng(1)
    for _ in range(20):
        x = [15060 + rng.normal(0, 200), rng.normal(0, 0.02),
             110000 + rng.normal(0, 2000), 0.03 + rng.normal(0, 0.02),
             rng.normal(0, 0.02), abs(rng.normal(0.5, 0.5)), rng.normal(0, .1)]
        u = list(rng.normal(0, 0.1, 2))
        d = list(rng.normal(0, 1, 6))
        c = _c(rng.uniform(-0.25, 0.25, 7), model.thrust_branch(x[5]))
        ref = model.equations_of_motion(x, u, d, c, ns=math)
        out = cm.rhs(x, u, d, [c[k] for k in model.CONSTANT_NAMES])
        np.testing.assert_allclose(out, ref, rtol=1e-12, atol=1e-14)


def test_hand_computed_derivatives_at_a_point():
    """A few right-side entries recomputed from eqs. (1)-(6) by hand (constants
    typed from the paper)."""
    V, gam, h, a, q, b, bd = 15000.0, 0.01, 100000.0, 0.02, 0.003, 0.5, 0.1
    de, bc = 0.01, 0.4
    c = _c()
    out = model.equations_of_motion([V, gam, h, a, q, b, bd], [de, bc],
                                    [0] * 6, c)
    r = h + 20_903_500.0
    qbar = 0.5 * 0.24325e-4 * V**2
    T = qbar * 3603.0 * 0.02576 * b
    D = qbar * 3603.0 * (0.6450 * a * a + 0.0043378 * a + 0.003772)
    Vdot = (T * math.cos(a) - D) / 9375.0 - 1.39e16 * math.sin(gam) / r**2
    assert out[0] == pytest.approx(Vdot, rel=1e-13)
    assert out[2] == pytest.approx(V * math.sin(gam), rel=1e-15)
    assert out[3] == pytest.approx(q - out[1], rel=1e-13)
    wn, zeta = 5.0, 0.7
    assert out[6] == pytest.approx(-2 * zeta * wn * bd - wn**2 * b + wn**2 * bc,
                                   rel=1e-14)


def test_disturbance_entry_d2_turns_alpha_the_other_way():
    x = [15060, 0, 110000, 0.03, 0, 0.2, 0]
    c = _c()
    base = model.equations_of_motion(x, [0, 0], [0] * 6, c)
    with_d2 = model.equations_of_motion(x, [0, 0], [0, 1e-3, 0, 0, 0, 0], c)
    assert with_d2[1] - base[1] == pytest.approx(1e-3)
    assert with_d2[3] - base[3] == pytest.approx(-1e-3)


def test_structure_f_g_p_h():
    M = model.symbolic_model()
    assert M.f.shape == (7, 1) and M.g.shape == (7, 2) and M.p.shape == (7, 6)
    # g: delta_e only in q', beta_c only in beta_ddot
    nz = [(i, j) for i in range(7) for j in range(2) if M.g[i, j] != 0]
    assert nz == [(4, 0), (6, 1)]
    # p^T p = I and the beta row of p is zero
    assert M.p.T * M.p == sp.eye(6)
    assert list(M.p.row(5)) == [0] * 6
    assert list(M.h) == [M.x[0], M.x[2]]


def test_perturbations_scale_constants():
    """m = m0 (1 + D_m) etc. (Yang et al. 2013, Section II), nominal values
    typed from the paper."""
    c0 = _c()
    assert (c0["m"], c0["mu"], c0["I_yy"], c0["rho"], c0["S"], c0["cbar"],
            c0["R_E"], c0["c_e"], c0["zeta"], c0["wn"], c0["C_Ma"]) == (
        9375.0, 1.39e16, 7e6, 0.24325e-4, 3603.0, 80.0, 20_903_500.0,
        0.0292, 0.7, 5.0, 0.036617)
    c1 = _c({"D_m": 0.1, "D_I": -0.05, "D_S": 0.2, "D_cbar": -0.2,
             "D_rho": 0.15, "D_ce": -0.1, "D_CMa": 0.25})
    assert c1["m"] == pytest.approx(9375.0 * 1.1, rel=1e-15)
    assert c1["I_yy"] == pytest.approx(7e6 * 0.95, rel=1e-15)
    assert c1["S"] == pytest.approx(3603.0 * 1.2, rel=1e-15)
    assert c1["cbar"] == pytest.approx(80.0 * 0.8, rel=1e-15)
    assert c1["rho"] == pytest.approx(0.24325e-4 * 1.15, rel=1e-15)
    assert c1["c_e"] == pytest.approx(0.0292 * 0.9, rel=1e-15)
    assert c1["C_Ma"] == pytest.approx(0.036617 * 1.25, rel=1e-15)
    # no perturbation of mu, R_E or the engine
    for k in ("mu", "R_E", "zeta", "wn", "cT_slope", "cT_offset"):
        assert c1[k] == c0[k]
    assert model.perturbation_dict(0.25) == {k: 0.25 for k in PERTURBATION_NAMES}
    assert model.perturbation_dict({"D_S": 0.1}) == {
        k: (0.1 if k == "D_S" else 0.0) for k in PERTURBATION_NAMES}


@pytest.mark.parametrize("bad, match", [
    ({"D_m": float("nan")}, "not finite"),
    ({"D_I": -1.0}, "non-positive"),
    ({"D_rho": -1.5}, "non-positive"),
    ({"D_foo": 0.1}, "unknown perturbation"),
    ([0.1, 0.2], "expected 7"),
])
def test_bad_perturbations_rejected(bad, match):
    with pytest.raises(ValueError, match=match):
        model.validate_perturbations(bad)


def test_perturbation_outside_box_warns():
    with pytest.warns(UserWarning, match="outside the paper's box"):
        model.validate_perturbations({"D_S": 0.4})


def test_bad_branch():
    with pytest.raises(ValueError, match="valid: low, high"):
        model.constants_vector(None, "middle")
