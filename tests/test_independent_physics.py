"""The model, the perturbations and the observer against hand evaluations.

Every expected value here is computed in this file from the model and the
observer as Yang et al. 2013 print them (Section II, eqs. (1)-(6) and
(15)): the constants are typed in from the paper and, for the engine's
zeta and wn that it does not print, from docs/model.md ("Constants"), not
imported from ahvctl; the equations written out with ``math`` on floats.  The package's
generated right side (``codegen.compiled().rhs``), its plant block and its
observer block must agree with them to rounding.  The last test runs the
paper's six 150 s runs and checks the claims' verdicts and the baseline's
offsets against algebraic predictions.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from ahvctl.blocks.observer import observer_system, remark3_initial_state
from ahvctl.blocks.plant import plant_system
from ahvctl.model import constants_vector
from ahvctl.model.codegen import compiled

# --------------------------------------------------------------------------
# Yang et al. 2013, Section II (engine: docs/model.md), typed in
# --------------------------------------------------------------------------
M0 = 9375.0             # slug
MU = 1.39e16            # ft^3/s^2
I0 = 7e6                # slug ft^2
RHO0 = 0.24325e-4       # slug/ft^3
S0 = 3603.0             # ft^2
CBAR0 = 80.0            # ft
R_E = 20_903_500.0      # ft
CE0 = 0.0292            # 1/rad
ZETA, WN = 0.7, 5.0     # engine
C_MA = 0.036617         # linear alpha coefficient of C_M(alpha)

PERTURBATIONS = ("D_m", "D_I", "D_S", "D_cbar", "D_rho", "D_ce", "D_CMa")

# Yang et al. 2013, eq. (15) and Section V (the observer's gains)
LAMBDA = (3.0, 1.5, 1.1)
#: L_i for the channels (V, gamma, h, alpha, q, beta_dot), in that order
L_CHANNEL = (10.0, 0.01, 100.0, 0.5, 1.0, 5.0)
#: rows of xbar (every state but beta) in x = [V, gamma, h, alpha, q, beta,
#: beta_dot]
XBAR_ROWS = (0, 1, 2, 3, 4, 6)

#: A point far from trim: climbing, pitching, elevator and throttle away
#: from their trim values; no term of C_M dominates the others.
X = [15200.0, 0.012, 111000.0, 0.045, 0.015, 0.6, 0.08]
U = [0.12, 0.55]
D = [0.3, -2e-4, 5.0, 0.01, 0.02, 0.1]
X_HIGH = [14800.0, -0.008, 109000.0, 0.02, -0.01, 1.4, -0.05]  # beta >= 1


def hand_terms(x, u, deltas=None):
    """The pieces of eqs. (1)-(6) at (x, u), perturbed by ``deltas``."""
    p = {k: 0.0 for k in PERTURBATIONS}
    p.update(deltas or {})
    V, gamma, h, alpha, q, beta, beta_dot = x
    delta_e, beta_c = u
    m = M0 * (1 + p["D_m"])
    I_yy = I0 * (1 + p["D_I"])
    S = S0 * (1 + p["D_S"])
    cbar = CBAR0 * (1 + p["D_cbar"])
    rho = RHO0 * (1 + p["D_rho"])
    c_e = CE0 * (1 + p["D_ce"])
    qbar = rho * V**2 / 2
    r = h + R_E
    C_T = 0.02576 * beta if beta < 1 else 0.0224 + 0.00336 * beta
    t = {
        "qbar": qbar, "qS": qbar * S, "r": r, "m": m, "I_yy": I_yy,
        "cbar": cbar,
        "C_L": 0.6203 * alpha,
        "C_D": 0.6450 * alpha**2 + 0.0043378 * alpha + 0.003772,
        "C_T": C_T,
        "C_M_alpha": (-0.035 * alpha**2 + C_MA * (1 + p["D_CMa"]) * alpha
                      + 5.3261e-6),
        "C_M_q": (cbar / (2 * V)) * q * (-6.796 * alpha**2 + 0.3015 * alpha
                                         - 0.2289),
        "C_M_de": c_e * (delta_e - alpha),
        # the gravity/curvature terms, which no perturbation touches
        "grav_V": -MU * math.sin(gamma) / r**2,
        "grav_gamma": -(MU - V**2 * r) * math.cos(gamma) / (V * r**2),
    }
    t["L"] = t["qS"] * t["C_L"]
    t["D"] = t["qS"] * t["C_D"]
    t["T"] = t["qS"] * t["C_T"]
    t["M_yy"] = t["qS"] * cbar * (t["C_M_alpha"] + t["C_M_de"] + t["C_M_q"])
    return t


def hand_rhs(x, u, d=(0.0,) * 6, deltas=None):
    """x' of eqs. (1)-(6) by hand."""
    V, gamma, h, alpha, q, beta, beta_dot = x
    t = hand_terms(x, u, deltas)
    V_dot = (t["T"] * math.cos(alpha) - t["D"]) / t["m"] + t["grav_V"] + d[0]
    gamma_dot = ((t["L"] + t["T"] * math.sin(alpha)) / (t["m"] * V)
                 + t["grav_gamma"] + d[1])
    return [V_dot, gamma_dot, V * math.sin(gamma) + d[2],
            q - gamma_dot + d[3], t["M_yy"] / t["I_yy"] + d[4], beta_dot,
            -2 * ZETA * WN * beta_dot - WN**2 * beta + WN**2 * u[1] + d[5]]


def package_rhs(x, u, d=(0.0,) * 6, deltas=None, backend="python"):
    """The plant block's right side (its state derivative)."""
    plant = plant_system(deltas, backend=backend)
    return np.asarray(plant.dynamics(0.0, np.array(x), np.array(list(u)
                                                              + list(d))))


def _backend_or_skip(backend):
    if backend == "numba" and not compiled().module.HAVE_NUMBA:
        pytest.skip("numba not installed")
    return backend


BACKENDS = ["python", "numba"]


# --------------------------------------------------------------------------
# The equations of motion
# --------------------------------------------------------------------------

@pytest.mark.parametrize("backend", BACKENDS)
def test_pitch_moment_equation_by_hand(backend):
    """q' = qbar S cbar (C_M(alpha) + C_M(delta_e) + C_M(q)) / I_yy + d5."""
    _backend_or_skip(backend)
    V, gamma, h, a, q, beta, beta_dot = X
    de = U[0]
    qbar = RHO0 * V**2 / 2
    C_M_alpha = -0.035 * a**2 + 0.036617 * a + 5.3261e-6
    C_M_q = (CBAR0 / (2 * V)) * q * (-6.796 * a**2 + 0.3015 * a - 0.2289)
    C_M_de = CE0 * (de - a)
    M_yy = qbar * S0 * CBAR0 * (C_M_alpha + C_M_q + C_M_de)
    q_dot = M_yy / I0 + D[4]
    # a point where every term counts: the smallest (C_M(q)) is 0.4 % of
    # the largest, so dropping or mis-scaling any of them moves q' by far
    # more than the tolerance below
    terms = np.abs([C_M_alpha, C_M_q, C_M_de])
    assert terms.min() > 1e-3 * terms.max()
    c = constants_vector(None, "low").tolist()
    assert compiled().rhs(X, U, D, c)[4] == pytest.approx(q_dot, rel=1e-12)
    assert package_rhs(X, U, D, backend=backend)[4] == pytest.approx(
        q_dot, rel=1e-12)


@pytest.mark.parametrize("backend", BACKENDS)
def test_force_equations_by_hand(backend):
    """V' (thrust, drag, gravity) and gamma' (lift, thrust, curvature)."""
    _backend_or_skip(backend)
    V, gamma, h, a, q, beta, beta_dot = X
    qS = RHO0 * V**2 / 2 * S0
    T = qS * 0.02576 * beta                        # beta < 1
    Drag = qS * (0.6450 * a**2 + 0.0043378 * a + 0.003772)
    L = qS * 0.6203 * a
    r = h + R_E
    V_dot = (T * math.cos(a) - Drag) / M0 - MU * math.sin(gamma) / r**2 + D[0]
    gamma_dot = ((L + T * math.sin(a)) / (M0 * V)
                 - (MU - V**2 * r) * math.cos(gamma) / (V * r**2) + D[1])
    F = package_rhs(X, U, D, backend=backend)
    assert F[0] == pytest.approx(V_dot, rel=1e-12)
    assert F[1] == pytest.approx(gamma_dot, rel=1e-12)
    assert F[2] == pytest.approx(V * math.sin(gamma) + D[2], rel=1e-14)
    # alpha' carries the full gamma', d2 included (docs/model.md, "Equations")
    assert F[3] == pytest.approx(q - gamma_dot + D[3], rel=1e-12)
    assert F[5] == beta_dot
    assert F[6] == pytest.approx(-2 * ZETA * WN * beta_dot - WN**2 * beta
                                 + WN**2 * U[1] + D[5], rel=1e-14)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("x", [X, X_HIGH], ids=["beta<1", "beta>=1"])
def test_whole_right_side_by_hand(x, backend):
    """All seven rows, on both thrust branches (C_T = 0.0224 + 0.00336 beta
    above beta = 1), with every perturbation at once."""
    _backend_or_skip(backend)
    deltas = dict(zip(PERTURBATIONS, (0.1, -0.2, 0.15, -0.1, 0.05, 0.2,
                                      -0.25)))
    F = package_rhs(x, U, D, deltas, backend=backend)
    ref = hand_rhs(x, U, D, deltas)
    np.testing.assert_allclose(F, ref, rtol=1e-12, atol=1e-15)


# --------------------------------------------------------------------------
# Each perturbation alone
# --------------------------------------------------------------------------

def _expected_perturbed(name, delta):
    """x' with one perturbation, from the nominal pieces and the way the
    parameter enters (Yang et al. 2013, Section II), d = 0."""
    V, gamma, h, a, q, beta, beta_dot = X
    t = hand_terms(X, U)                           # nominal pieces
    aero_V = (t["T"] * math.cos(a) - t["D"]) / M0  # (T cos a - D)/m
    aero_gamma = (t["L"] + t["T"] * math.sin(a)) / (M0 * V)
    K = t["qS"] * CBAR0 / I0                       # qbar S cbar / I_yy
    Ca, Cde, Cq = t["C_M_alpha"], t["C_M_de"], t["C_M_q"]
    k = 1.0 + delta
    if name == "D_m":               # 1/m: aero and thrust parts of V', gamma'
        aero_V, aero_gamma = aero_V / k, aero_gamma / k
    elif name in ("D_S", "D_rho"):  # qbar S: every aerodynamic force, M_yy
        aero_V, aero_gamma, K = aero_V * k, aero_gamma * k, K * k
    elif name == "D_I":             # 1/I_yy: q' only
        K = K / k
    elif name == "D_cbar":          # M_yy and cbar/(2V) in C_M(q)
        K, Cq = K * k, Cq * k
    elif name == "D_ce":            # C_M(delta_e) only
        Cde = Cde * k
    elif name == "D_CMa":           # the linear alpha term of C_M(alpha)
        Ca = Ca + delta * C_MA * a
    V_dot = aero_V + t["grav_V"]
    gamma_dot = aero_gamma + t["grav_gamma"]
    return {0: V_dot, 1: gamma_dot, 3: q - gamma_dot, 4: K * (Ca + Cde + Cq)}


#: Rows of x' each perturbation may change (the others must not move).
CHANGES = {"D_m": {0, 1, 3}, "D_I": {4}, "D_S": {0, 1, 3, 4},
           "D_rho": {0, 1, 3, 4}, "D_cbar": {4}, "D_ce": {4}, "D_CMa": {4}}


@pytest.mark.parametrize("delta", [0.1, -0.2])
@pytest.mark.parametrize("name", PERTURBATIONS)
def test_each_perturbation_alone(name, delta):
    nominal = package_rhs(X, U)
    F = package_rhs(X, U, deltas={name: delta})
    expected = _expected_perturbed(name, delta)
    for row in range(7):
        if row in CHANGES[name]:
            assert F[row] == pytest.approx(expected[row], rel=1e-12), row
            # ... and it does change it
            assert abs(F[row] - nominal[row]) > 1e-6 * abs(nominal[row])
        else:
            # the same constants: the same arithmetic, bit for bit
            assert F[row] == nominal[row], row


def test_perturbation_ratios():
    """The same facts as ratios of the package's own outputs."""
    n = package_rhs(X, U)
    t = hand_terms(X, U)
    q_dot = lambda **p: package_rhs(X, U, deltas=p)[4]   # noqa: E731
    assert q_dot(D_I=0.25) == pytest.approx(n[4] / 1.25, rel=1e-13)
    assert q_dot(D_S=0.2) == pytest.approx(n[4] * 1.2, rel=1e-13)
    assert q_dot(D_rho=0.2) == pytest.approx(q_dot(D_S=0.2), rel=1e-13)
    aero_V = n[0] - t["grav_V"]
    assert package_rhs(X, U, deltas={"D_m": 0.1})[0] - t["grav_V"] == \
        pytest.approx(aero_V / 1.1, rel=1e-12)


# --------------------------------------------------------------------------
# The observer, eq. (15)
# --------------------------------------------------------------------------

#: An observer state away from the plant's: z1 = w_hat, z0 = xbar + E0,
#: z2 = w_dot_hat, per channel (V, gamma, h, alpha, q, beta_dot).
Z1 = [0.2, -1e-4, 3.0, 0.004, -0.01, 0.05]
E0 = [0.5, -2e-4, 4.0, 1e-3, -2e-3, 0.03]
Z2 = [0.1, 1e-5, -2.0, 1e-3, 5e-3, -0.02]


def _sign(v):
    return (v > 0) - (v < 0)


def hand_channel(i, x, u):
    """(z0', z1', z2') of channel i by eq. (15), with the nominal model."""
    lam0, lam1, lam2 = LAMBDA
    L = L_CHANNEL[i]
    e0 = E0[i]                                     # z0 - xbar
    v0 = -lam0 * L ** (1 / 3) * abs(e0) ** (2 / 3) * _sign(e0) + Z1[i]
    v1 = (-lam1 * L ** 0.5 * abs(Z1[i] - v0) ** 0.5 * _sign(Z1[i] - v0)
          + Z2[i])
    v2 = -lam2 * L * _sign(Z2[i] - v1)
    model = hand_rhs(x, u)[XBAR_ROWS[i]]           # fbar + gbar u, nominal
    return v0 + model, v1, v2


def _observer_state(x):
    xbar = [x[j] for j in XBAR_ROWS]
    return np.array(Z1 + [xb + e for xb, e in zip(xbar, E0)] + Z2)


def _observer_rhs(x, u, backend):
    ndo = observer_system(backend=backend)
    return np.asarray(ndo.dynamics(0.0, _observer_state(x),
                                   np.array(list(x) + list(u))))


@pytest.mark.parametrize("backend", BACKENDS)
def test_observer_h_channel_by_hand(backend):
    """Channel 3 (h, L_3 = 100): the model term is V sin(gamma)."""
    _backend_or_skip(backend)
    V, gamma = X[0], X[1]
    e0, z1, z2, L = 4.0, 3.0, -2.0, 100.0
    v0 = -3.0 * L ** (1 / 3) * e0 ** (2 / 3) + z1
    v1 = -1.5 * L ** 0.5 * math.sqrt(abs(z1 - v0)) * _sign(z1 - v0) + z2
    v2 = -1.1 * L * _sign(z2 - v1)
    out = _observer_rhs(X, U, backend)
    assert out[6 + 2] == pytest.approx(v0 + V * math.sin(gamma), rel=1e-13)
    assert out[2] == pytest.approx(v1, rel=1e-13)
    assert out[12 + 2] == pytest.approx(v2, rel=1e-15)
    assert abs(v2) == pytest.approx(110.0)


@pytest.mark.parametrize("backend", BACKENDS)
def test_observer_q_channel_by_hand(backend):
    """Channel 5 (q, L_5 = 1): the model term is the nominal M_yy / I_yy."""
    _backend_or_skip(backend)
    e0, z1, z2 = -2e-3, -0.01, 5e-3
    v0 = 3.0 * abs(e0) ** (2 / 3) + z1             # L = 1, e0 < 0
    v1 = -1.5 * math.sqrt(abs(z1 - v0)) * _sign(z1 - v0) + z2
    v2 = -1.1 * _sign(z2 - v1)
    q_dot = hand_terms(X, U)["M_yy"] / I0
    out = _observer_rhs(X, U, backend)
    assert out[6 + 4] == pytest.approx(v0 + q_dot, rel=1e-12)
    assert out[4] == pytest.approx(v1, rel=1e-13)
    assert out[12 + 4] == pytest.approx(v2, rel=1e-15)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("x", [X, X_HIGH], ids=["beta<1", "beta>=1"])
def test_observer_every_channel_by_hand(x, backend):
    """All six channels: L_i in the order (V, gamma, h, alpha, q, beta_dot),
    the model term on the thrust branch beta is on."""
    _backend_or_skip(backend)
    out = _observer_rhs(x, U, backend)
    for i in range(6):
        z0_dot, z1_dot, z2_dot = hand_channel(i, x, U)
        assert out[6 + i] == pytest.approx(z0_dot, rel=1e-12), i
        assert out[i] == pytest.approx(z1_dot, rel=1e-12), i
        assert out[12 + i] == pytest.approx(z2_dot, rel=1e-15), i


def test_observer_channel_order_matters():
    """The hand evaluation above could not pass with the L_i permuted."""
    out = _observer_rhs(X, U, "python")
    for i, j in ((2, 4), (0, 5), (1, 3)):
        L = list(L_CHANNEL)
        L[i], L[j] = L[j], L[i]
        swapped = np.asarray(observer_system(ndo_L=L, backend="python")
                             .dynamics(0.0, _observer_state(X),
                                       np.array(X + U)))
        assert not np.allclose(swapped, out, rtol=1e-6, atol=0)


@pytest.mark.parametrize("backend", BACKENDS)
def test_observer_at_remark3_start_is_the_nominal_model(backend):
    """z0 = xbar, z1 = z2 = 0: v0 = v1 = v2 = 0, so z0' is the nominal
    model's xbar rows (to the bit: the plant's own right side, d = 0) and
    nothing else moves."""
    _backend_or_skip(backend)
    ndo = observer_system(backend=backend)
    out = np.asarray(ndo.dynamics(0.0, remark3_initial_state(X),
                                  np.array(X + U)))
    assert np.all(out[:6] == 0.0) and np.all(out[12:] == 0.0)
    F = package_rhs(X, U, backend=backend)
    assert out[6:12].tolist() == F[list(XBAR_ROWS)].tolist()
    np.testing.assert_allclose(out[6:12], np.array(hand_rhs(X, U))[
        list(XBAR_ROWS)], rtol=1e-12)


# --------------------------------------------------------------------------
# The paper's claims on the full 150 s horizon
# --------------------------------------------------------------------------

def _linear_window(kind):
    """The 130-150 s :class:`~ahvctl.studies.reproduce.Window` of the loop
    linearised at the commanded trim ('baseline', or 'ndobc-open' fed the
    perfect estimate w_hat = M d), driven from rest by the paper's
    disturbance over 0-150 s (``ct.forced_response``): the deviations from
    trim are the errors (the commanded step's transient, which is not
    simulated here, has decayed by 130 s: the slowest pole is -0.4)."""
    import control as ct

    from ahvctl.analysis.linear import (
        closed_loop_linearization,
        lumped_disturbance_map,
    )
    from ahvctl.blocks.trim import trim
    from ahvctl.constants import DISTURBANCE_NAMES
    from ahvctl.sim.scenarios import SCENARIOS, paper_disturbance
    from ahvctl.studies.reproduce import Window
    tp = trim(*SCENARIOS["disturbance"].command)
    lin = closed_loop_linearization(kind, tp)
    di = [lin.input_labels.index(n) for n in DISTURBANCE_NAMES]
    B, D = lin.B[:, di], lin.D[:, di]
    if kind != "baseline":
        from ahvctl.constants import W_HAT
        wi = [lin.input_labels.index(n) for n in W_HAT]
        M = lumped_disturbance_map(tp)
        B, D = B + lin.B[:, wi] @ M, D + lin.D[:, wi] @ M
    rows = [lin.output_labels.index(n) for n in ("V", "h")]
    T = np.arange(15001) * 0.01
    y = ct.forced_response(ct.ss(lin.A, B, lin.C[rows], D[rows]), T,
                           paper_disturbance(T)).outputs
    sel = T >= 130.0 - 1e-9
    return Window.of(y[0, sel], y[1, sel])


@pytest.mark.slow
def test_full_horizon_claims_and_offsets():
    """The six 150 s runs (~6 s on two cores): every verdict holds, and the
    measured offsets are the predicted ones."""
    from ahvctl.analysis.linear import dc_gains, eq23_matrices
    from ahvctl.blocks.controllers import Gains
    from ahvctl.blocks.trim import trim
    from ahvctl.model import lumped_disturbance
    from ahvctl.sim.scenarios import PAPER_CONTROLLERS, PAPER_STUDIES, SCENARIOS
    from ahvctl.studies.claims import claim_verdicts, measure_claims
    from ahvctl.studies.reproduce import run_many

    runs = run_many([(s, c) for s in PAPER_STUDIES for c in PAPER_CONTROLLERS],
                    jobs=2, progress=None)
    m = measure_claims(runs)
    verdicts = [v for _, _, v in claim_verdicts(m)]
    assert [v.split(":")[0].split(" for")[0] for v in verdicts] == \
        ["holds"] * 6
    assert "milder" in verdicts[3]                  # case I: only in h
    assert "differs for 'tend to be unstable'" in verdicts[5]
    # offset and oscillation separately (130-150 s) in h: the linearised
    # loops driven by the whole disturbance history (python-control's
    # forced_response; NDOBC with a perfect estimate w_hat = M d) predict
    # the baseline's ~+2420 ft offset and ~+-97 ft oscillation, and
    # NDOBC's ~+-42 ft (the estimate's error adds little in h)
    en, eb = m.sinusoid
    lin_b, lin_n = _linear_window("baseline"), _linear_window("ndobc-open")
    assert eb.offset_h == pytest.approx(lin_b.offset_h, rel=0.01)
    assert eb.osc_h == pytest.approx(lin_b.osc_h, rel=0.03)
    assert en.osc_h == pytest.approx(lin_n.osc_h, rel=0.01)
    assert abs(en.offset_h) < 1e-3 * abs(eb.offset_h)
    # in V the linear loops predict neither (the baseline's V under the
    # large d1, d3 is nonlinear: -26 ft/s predicted, -51 run; NDOBC's V
    # oscillation is the estimate's lag on the sinusoids, absent from the
    # perfect-estimate model): the ratio of the oscillations, ~12x in the
    # claims' table (docs/reproduction.md), is the runs' own number, a
    # regression bound
    assert 10 < eb.osc_V / en.osc_V < 14
    # Fig. 2, 90-100 s: the baseline sits at the offset that the loop
    # linearised at the commanded point predicts for d = (-5, 0, 30, 0, 0,
    # 0.5) (nonlinearity: 1.1 % in V, 0.06 % in h)
    d = np.array([-5.0, 0.0, 30.0, 0.0, 0.0, 0.5])
    pred = dc_gains("full", trim(*SCENARIOS["disturbance"].command))[
        "uncompensated"] @ d
    base = m.constant[1]
    np.testing.assert_allclose([base.offset_V, base.offset_h], pred,
                               rtol=0.02)
    assert base.offset_h == pytest.approx(pred[1], rel=2e-3)
    # cases I and II: settled at the eq. (22) offset of the lumped
    # disturbance, e_V = -Gamma_1 w / c10 and e_h = -Gamma_2 w / c20
    g = Gains()
    for case in ("case1", "case2"):
        r = runs[case, "baseline"]
        x = np.array([r.outputs[n][-1] for n in ("V", "gamma", "h", "alpha",
                                                  "q", "beta", "beta_dot")])
        u = np.array([r.outputs[n][-1] for n in ("delta_e", "beta_c")])
        w = lumped_disturbance(x, u, perturbations=SCENARIOS[case]
                               .perturbations)
        Gam = eq23_matrices(x, g)["Gamma"]
        e = np.array([x[0], x[2]]) - np.array(SCENARIOS[case].command)
        np.testing.assert_allclose(e, [-Gam[0] @ w / g.c10,
                                       -Gam[1] @ w / g.c20], rtol=1e-5)
        assert getattr(m, case)[1].offset_h == pytest.approx(e[1], rel=1e-4)
