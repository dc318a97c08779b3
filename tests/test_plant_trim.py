"""Plant block, trim, relative degrees of the AHV, open-loop linearisation."""

from __future__ import annotations

import warnings

import control as ct
import numpy as np
import pytest
import sympy as sp

from ahvctl import model
from ahvctl.tools import lie
from ahvctl.analysis.linear import (
    controllability_rank,
    linearize_scaled,
    name_modes,
    open_loop_linearization,
)
from ahvctl.blocks.plant import plant_system
from ahvctl.blocks.trim import TrimError, trim
from ahvctl.constants import NOMINAL, STATE_NAMES

STATE_SCALE = np.array([15060.0, 1.0, 110000.0, 1.0, 1.0, 1.0, 1.0])


def test_plant_signals():
    P = plant_system()
    assert isinstance(P, ct.NonlinearIOSystem)
    assert P.name == "plant"
    assert P.state_labels == list(STATE_NAMES)
    assert P.output_labels == list(STATE_NAMES)
    assert P.input_labels == ["delta_e", "beta_c"] + [f"d{i}" for i in range(1, 7)]
    assert P.params["D_m"] == 0.0


@pytest.mark.parametrize("bad, match", [
    ({"D_m": np.inf}, "not finite"), ({"D_S": -1.0}, "non-positive"),
    ({"D_x": 0.1}, "unknown perturbation")])
def test_plant_rejects_bad_perturbations(bad, match):
    with pytest.raises(ValueError, match=match):
        plant_system(bad)


def test_plant_warns_outside_box_but_builds():
    with pytest.warns(UserWarning, match="outside the paper's box"):
        P = plant_system({"D_ce": 0.3})
    assert P.params["D_ce"] == 0.3


def test_runtime_params_are_validated(nominal_trim):
    P = plant_system()
    with pytest.raises(ValueError, match="non-positive"):
        P.dynamics(0, nominal_trim.x, nominal_trim.plant_input,
                   params={"D_I": -2.0})


def test_plant_uses_perturbed_constants(nominal_trim):
    """q' scales as 1/I_yy: a +25% inertia divides it by 1.25."""
    x = nominal_trim.x.copy()
    u = nominal_trim.plant_input
    u[0] += 0.01                   # elevator step: q' != 0
    q0 = plant_system().dynamics(0, x, u)[4]
    q1 = plant_system({"D_I": 0.25}).dynamics(0, x, u)[4]
    assert q1 == pytest.approx(q0 / 1.25, rel=1e-12)


def test_plant_thrust_branch_follows_beta(nominal_trim):
    """V' slope in beta drops 7.7x across beta = 1 (C_T of Yang et al. 2013,
    Section II)."""
    P = plant_system()
    x = nominal_trim.x.copy()
    u = nominal_trim.plant_input

    def vdot(b):
        x[5] = b
        return P.dynamics(0, x, u)[0]
    lo = (vdot(0.99) - vdot(0.98)) / 0.01
    hi = (vdot(1.02) - vdot(1.01)) / 0.01
    # V' is linear in beta on each branch: the differences are exact up
    # to rounding
    assert lo / hi == pytest.approx(0.02576 / 0.00336, rel=1e-9)
    assert vdot(1.0 - 1e-12) == pytest.approx(vdot(1.0), abs=1e-9)  # continuous


def test_trim_residual_is_machine_precision(nominal_trim):
    P = plant_system()
    xdot = P.dynamics(0, nominal_trim.x, nominal_trim.plant_input)
    assert np.max(np.abs(xdot) / STATE_SCALE) < 1e-14
    s = nominal_trim.states
    # beta_dot' = wn^2 (beta_c - beta) = 0 at trim (not imposed: solved)
    assert nominal_trim.inputs["beta_c"] == pytest.approx(s["beta"], rel=1e-12)
    # physically sensible cruise: ~1.8 deg angle of attack, beta < 1
    assert 0.02 < s["alpha"] < 0.04 and 0.1 < s["beta"] < 0.3


def test_trim_balances_forces_analytically(nominal_trim):
    """At the trim, T cos(alpha) = D and L + T sin(alpha) = m(g_eff) V."""
    s = nominal_trim.states
    V, h, a, b = s["V"], s["h"], s["alpha"], s["beta"]
    qS = 0.5 * NOMINAL["rho"] * V**2 * NOMINAL["S"]
    T = qS * 0.02576 * b
    D = qS * (0.6450 * a * a + 0.0043378 * a + 0.003772)
    L = qS * 0.6203 * a
    r = h + NOMINAL["R_E"]
    assert T * np.cos(a) == pytest.approx(D, rel=1e-12)
    # gamma' = 0: (L + T sin a)/(m V) = (mu - V^2 r)/(V r^2)
    lhs = (L + T * np.sin(a)) / (NOMINAL["m"] * V)
    assert lhs == pytest.approx((NOMINAL["mu"] - V**2 * r) / (V * r**2), rel=1e-10)
    # q' = 0 with q = 0: C_M(alpha) + c_e (delta_e - alpha) = 0, so
    # delta_e = alpha - C_M(alpha) / c_e (Section II of the paper, typed)
    C_M_alpha = -0.035 * a * a + 0.036617 * a + 5.3261e-6
    assert nominal_trim.inputs["delta_e"] == pytest.approx(
        a - C_M_alpha / 0.0292, rel=1e-10)


@pytest.mark.parametrize("pert", [0.25, -0.25])
def test_trim_of_perturbed_plant(pert):
    tp = trim(perturbations=pert)
    P = plant_system(pert)
    xdot = P.dynamics(0, tp.x, tp.plant_input)
    assert np.max(np.abs(xdot) / STATE_SCALE) < 1e-13
    assert tp.perturbations["D_m"] == pert


def test_trim_at_other_condition():
    tp = trim(V=14000.0, h=105000.0)
    assert tp.states["V"] == 14000.0 and tp.residual < 1e-10


@pytest.mark.parametrize("V, h, match", [
    (1e6, 110000.0, "outside the model's envelope"),
    (float("nan"), 110000.0, "outside the model's envelope"),
    (15060.0, 1e7, "outside the model's envelope"),
    (5000.0, 110000.0, "trim"),
])
def test_no_trim(V, h, match):
    with pytest.raises(TrimError, match=match):
        trim(V, h)


# ---------------------------------------------------------------------------
# Relative degrees of the AHV (paper Section II-B)
# ---------------------------------------------------------------------------

@pytest.fixture(scope="module")
def ahv_point(nominal_trim):
    M = model.symbolic_model()
    c = model.constants_vector()
    return {**dict(zip(M.x, nominal_trim.x)), **dict(zip(M.c, c))}


def test_ahv_relative_degrees(ahv_point):
    M = model.symbolic_model()
    ird = lie.input_relative_degree(M.f, M.g, M.h, M.x, point=ahv_point)
    assert ird.degrees == (3, 4)
    assert lie.disturbance_relative_degree(M.f, M.p, M.h, M.x) == (1, 1)
    cls = lie.classify_disturbance(M.f, M.g, M.p, M.h, M.x, point=ahv_point)
    assert cls.kind == "mismatched"
    # 3 + 4 = n: no zero dynamics
    assert sum(ird.degrees) == len(M.x)
    A = np.array(sp.Matrix(ird.decoupling_matrix).subs(ahv_point), dtype=float)
    assert abs(np.linalg.det(A)) > 1e-3 * np.prod(np.linalg.norm(A, axis=1))


def test_ahv_decoupling_matrix_singular_case_detected(ahv_point):
    """With no air (rho = 0) neither control acts on V or h: A(x) = 0."""
    M = model.symbolic_model()
    point = dict(ahv_point)
    point[M.c[3]] = 0.0              # rho = 0: no aerodynamic forces
    with pytest.raises(lie.SingularDecouplingError):
        lie.input_relative_degree(M.f, M.g, M.h, M.x, point=point)


# ---------------------------------------------------------------------------
# Open-loop linearisation
# ---------------------------------------------------------------------------

def _central_jacobian(fun, z0, steps):
    J = np.zeros((len(fun(z0)), len(z0)))
    for k, hk in enumerate(steps):
        e = np.zeros(len(z0))
        e[k] = hk
        J[:, k] = (fun(z0 + e) - fun(z0 - e)) / (2 * hk)
    return J


def test_linearize_matches_central_differences(nominal_trim):
    P = plant_system()
    lin = open_loop_linearization(nominal_trim)
    x0, u0 = nominal_trim.x, nominal_trim.plant_input
    sx = np.array([1.0, 1e-4, 10.0, 1e-4, 1e-4, 1e-3, 1e-3])
    Ac = _central_jacobian(lambda x: P.dynamics(0, x, u0), x0, sx)
    Bc = _central_jacobian(lambda u: P.dynamics(0, x0, u), u0, [1e-4] * 8)
    scale = np.abs(Ac).max(axis=1, keepdims=True) + 1e-30
    np.testing.assert_allclose(lin.A / scale, Ac / scale, atol=1e-5)
    np.testing.assert_allclose(lin.B, Bc, rtol=1e-6, atol=1e-10)


def test_plain_linearize_with_absolute_eps_is_worse_in_h(nominal_trim):
    """Why linearize_scaled exists: d(gamma')/dh by one absolute eps."""
    P = plant_system()
    lin = linearize_scaled(P, nominal_trim.x, nominal_trim.plant_input)
    raw = ct.linearize(P, nominal_trim.x, nominal_trim.plant_input)
    ref = lin.A[1, 2]
    assert abs(raw.A[1, 2] - ref) > 1e-4 * abs(ref)


def test_open_loop_modes(nominal_trim):
    lin = open_loop_linearization(nominal_trim)
    modes = name_modes(lin.A)
    names = sorted(m.name for m in modes)
    assert names == ["altitude", "engine", "engine", "phugoid", "phugoid",
                     "short period", "short period"]
    engine = next(m for m in modes if m.name == "engine")
    # engine poles are exactly those of s^2 + 2 zeta wn s + wn^2
    assert engine.wn == pytest.approx(NOMINAL["wn"], rel=1e-8)
    assert engine.zeta == pytest.approx(NOMINAL["zeta"], rel=1e-8)
    sp_modes = sorted(m.eigenvalue.real for m in modes if m.name == "short period")
    assert sp_modes[0] < 0 < sp_modes[1]      # statically unstable airframe
    assert controllability_rank(lin) == 7


def test_short_period_from_2x2_approximation(nominal_trim):
    """Short-period roots agree with the (alpha, q) 2x2 block to ~1%."""
    lin = open_loop_linearization(nominal_trim)
    A2 = lin.A[np.ix_([3, 4], [3, 4])]
    ev2 = np.sort(np.linalg.eigvals(A2).real)
    ev = np.sort([m.eigenvalue.real for m in name_modes(lin.A)
                  if m.name == "short period"])
    np.testing.assert_allclose(ev, ev2, rtol=0.02)


def test_no_warnings_building_nominal_objects(nominal_trim):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        plant_system()
        trim()
