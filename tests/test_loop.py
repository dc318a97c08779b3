"""The Fig. 1 loop: blocks, exact linearisation, Remark 3, disturbance rejection.

Independent references: the linear reference model built from the c_ik
polynomials (exact linearisation), the paper's Remark 3 (bit-identical runs
with no disturbance), the lumped disturbance w = M d read off the model, and
the eq. (19) polynomial roots.
"""

from __future__ import annotations

import math

import control as ct
import numpy as np
import pytest

from ahvctl.analysis.linear import lumped_disturbance_map, reference_model
from ahvctl.blocks.controllers import (
    Gains,
    HurwitzError,
    control_law,
    controller_system,
)
from ahvctl.blocks.observer import NDO_STATES, observer_system, remark3_initial_state
from ahvctl.errors import EnvelopeError, SimulationError
from ahvctl.sim.loop import DIAGRAM, closed_loop
from ahvctl.sim.simulate import simulate
from ahvctl.tools.lie import SingularDecouplingError

#: The paper's disturbance magnitudes (Yang et al. 2013, Section V), one
#: channel at a time.
PAPER_D = (-5.0, 0.001, 30.0, 0.05, 0.2, 0.5)


def sig(resp, name):
    return resp.outputs[resp.output_labels.index(name)]


# ---------------------------------------------------------------------------
# Blocks and wiring
# ---------------------------------------------------------------------------

def test_blocks_signals():
    ndo = observer_system()
    assert ndo.name == "ndo" and ndo.nstates == 18
    assert ndo.output_labels[:6] == [f"w_hat{i}" for i in range(1, 7)]
    assert ndo.input_labels == ["V", "gamma", "h", "alpha", "q", "beta",
                                "beta_dot", "delta_e", "beta_c"]
    c = controller_system("full")
    assert c.nstates == 0 and c.output_labels == ["delta_e", "beta_c"]
    assert c.input_labels[7:9] == ["yr_V", "yr_h"]
    assert controller_system("none").ninputs == 9
    loop = closed_loop("ndobc")
    assert loop.input_labels == ["yr_V", "yr_h"] + [f"d{i}" for i in range(1, 7)]
    for name in ("V", "h", "delta_e", "beta_c", "w_hat1", "w_hat6"):
        assert name in loop.output_labels
    assert loop.nstates == 7 + 18
    assert closed_loop("baseline").nstates == 7
    assert "controller" in DIAGRAM and "ndo" in DIAGRAM


def test_unknown_names():
    with pytest.raises(ValueError, match="valid: ndobc, baseline, naive"):
        closed_loop("pid")
    with pytest.raises(ValueError, match="valid: full, naive, none"):
        controller_system("half")


def test_plant_perturbations_do_not_leak(nominal_trim):
    """Inside a perturbed loop the controller and observer act as nominal."""
    x = nominal_trim.x + np.array([5.0, 0.001, 20.0, 0.002, 0.001, 0.01, 0.0])
    s = remark3_initial_state(x) + 0.01
    yr = [15180.0, 112000.0]
    loop = closed_loop("ndobc", 0.25)
    X = np.concatenate([x, s])
    U = np.concatenate([yr, np.zeros(6)])
    y = loop.output(0.0, X, U)
    u_loop = y[[loop.output_labels.index("delta_e"),
                loop.output_labels.index("beta_c")]]
    ctrl = controller_system("full")
    u_ref = ctrl.output(0.0, [], np.concatenate([x, yr, s[:6]]))
    np.testing.assert_array_equal(u_loop, u_ref)
    xdot = loop.dynamics(0.0, X, U)
    ndo_ref = observer_system().dynamics(0.0, s, np.concatenate([x, u_ref]))
    np.testing.assert_array_equal(xdot[7:], ndo_ref)
    # ... while the plant inside is the perturbed one
    from ahvctl.blocks.plant import plant_system
    plant_ref = plant_system(0.25).dynamics(
        0.0, x, np.concatenate([u_ref, np.zeros(6)]))
    np.testing.assert_array_equal(xdot[:7], plant_ref)


# ---------------------------------------------------------------------------
# Gains (eq. 19) and the singular decoupling matrix
# ---------------------------------------------------------------------------

def test_non_hurwitz_gains_rejected_with_roots():
    with pytest.raises(HurwitzError, match=r"velocity .* not Hurwitz .* roots"):
        controller_system("full", Gains(c10=0.16, c11=0.92, c12=-1.7))
    # s^4 + 2.3 s^3 + 1.94 s^2 + 0.712 s + 5 has roots in the right half plane
    with pytest.raises(HurwitzError, match="altitude"):
        closed_loop("baseline", gains=Gains(c20=5.0))


def test_non_hurwitz_gains_passed_as_run_params_rejected():
    with pytest.raises(HurwitzError):
        simulate("baseline", t_final=0.1, params={"c12": 0.0})


def test_singular_decoupling_matrix_stops_the_run(nominal_trim):
    """A(x) is singular in vertical flight (gamma = pi/2)."""
    x0 = nominal_trim.x.copy()
    x0[1] = math.pi / 2
    with pytest.raises(SingularDecouplingError,
                       match=r"singular at t = 0\.0000 s .* gamma=1\.5708"):
        simulate("baseline", t_final=1.0, x0=x0)
    with pytest.raises(SingularDecouplingError):
        control_law(3.0, list(x0), (15060.0, 110000.0), None,
                    tuple(Gains().as_params().values()), "none")


# ---------------------------------------------------------------------------
# Exact linearisation and Remark 3
# ---------------------------------------------------------------------------

def test_exact_linearisation_follows_reference_model(nominal_trim):
    """Small steps (beta stays below 1): V, h follow the c_ik reference model."""
    V0, h0 = nominal_trim.x[0], nominal_trim.x[2]
    r = simulate("baseline", t_final=30.0, command=(V0 + 20.0, h0 + 200.0))
    assert sig(r, "beta").max() < 1.0
    ref = ct.forced_response(reference_model(), r.time,
                             np.vstack([np.full_like(r.time, 20.0),
                                        np.full_like(r.time, 200.0)]))
    # measured: 3e-10 ft/s and 9e-10 ft; RK4 error bounds it, not the law
    assert np.max(np.abs(sig(r, "V") - V0 - ref.outputs[0])) < 1e-6
    assert np.max(np.abs(sig(r, "h") - h0 - ref.outputs[1])) < 1e-5
    # and the response is not trivially small
    assert sig(r, "h")[-1] - h0 > 150


def test_remark3_nominal_performance_recovery():
    """No disturbance: NDOBC equals the baseline bit for bit, w_hat = 0."""
    a = simulate("ndobc", t_final=10.0)
    b = simulate("baseline", t_final=10.0)
    np.testing.assert_array_equal(a.outputs[:9], b.outputs[:9])
    assert np.all(a.outputs[9:15] == 0.0)
    assert sig(a, "V")[-1] - 15060.0 > 10          # it did move


# ---------------------------------------------------------------------------
# Constant disturbances, one channel at a time
# ---------------------------------------------------------------------------

@pytest.fixture(scope="module")
def hold_runs(nominal_trim):
    """Both controllers holding trim under each constant d_i (40 s)."""
    V0, h0 = nominal_trim.x[0], nominal_trim.x[2]
    M = lumped_disturbance_map(nominal_trim)
    out = {}

    def run(ch, ctrl):
        if (ch, ctrl) not in out:
            d = np.zeros(6)
            d[ch] = PAPER_D[ch]
            r = simulate(ctrl, t_final=40.0, command=(V0, h0),
                         disturbance=lambda T, d=d: np.outer(d, np.ones_like(T)))
            out[ch, ctrl] = (r, M @ d, sig(r, "V") - V0, sig(r, "h") - h0)
        return out[ch, ctrl]
    return run


@pytest.mark.parametrize("ch", range(6), ids=[f"d{i}" for i in range(1, 7)])
def test_observer_converges_in_finite_time(hold_runs, ch):
    r, w, _, _ = hold_runs(ch, "ndobc")
    what = r.outputs[9:15]
    err = np.abs(what - w[:, None]).max(axis=0) / np.abs(w).max()
    assert err[0] == pytest.approx(1.0)                 # starts at w_hat = 0
    converged = np.flatnonzero(err > 0.02)
    t_conv = r.time[converged[-1] + 1]                  # stays within 2% after
    assert t_conv < 5.0, f"converged only at {t_conv} s"
    # stationary accuracy is set by the sign-term chatter at dt = 0.01
    # (z2 moves by lambda2 L_i dt per step).  Regression bounds, 3x what
    # was measured (4e-5, 1.0e-2, 6.7e-5, 2.0e-4, 1.0e-4, 2.0e-4 relative);
    # that the residual is a discretisation effect, shrinking with dt, is
    # tested in tests/test_reproduction.py
    bound = (1.2e-4, 3e-2, 2e-4, 6e-4, 3e-4, 6e-4)[ch]
    assert err[-500:].max() < bound


@pytest.mark.parametrize("ch", range(6), ids=[f"d{i}" for i in range(1, 7)])
def test_ndobc_removes_steady_state_error(hold_runs, ch):
    _, _, eV, eh = hold_runs(ch, "ndobc")
    _, _, bV, bh = hold_runs(ch, "baseline")
    last = slice(-500, None)                            # last 5 s
    assert np.abs(eV[last]).max() < 0.01, "V error under NDOBC (ft/s)"
    assert np.abs(eh[last]).max() < 0.05, "h error under NDOBC (ft)"
    # at least 1000x smaller than the baseline's in the output it disturbs
    worst_b = max(abs(bV[-1]) / 1.0, abs(bh[-1]) / 10.0)
    worst_n = max(abs(eV[-1]) / 1.0, abs(eh[-1]) / 10.0)
    assert worst_n < 1e-3 * worst_b


@pytest.mark.parametrize("ch, output, least", [
    (0, "V", 10.0), (1, "h", 100.0), (2, "h", 100.0), (3, "h", 100.0)])
def test_baseline_keeps_error_under_mismatched_disturbance(hold_runs, ch,
                                                          output, least):
    _, _, bV, bh = hold_runs(ch, "baseline")
    e = bV if output == "V" else bh
    assert abs(e[-1]) > least
    assert abs(e[-1] - e[-500]) < 1e-2 * abs(e[-1])     # settled, not drifting


# ---------------------------------------------------------------------------
# Bad input to simulate
# ---------------------------------------------------------------------------

@pytest.mark.parametrize("kwargs, exc, match", [
    (dict(t_final=-1.0), ValueError, "t_final must be a positive"),
    (dict(t_final=float("nan")), ValueError, "t_final must be a positive"),
    (dict(t_final=1.0, dt=0.3), ValueError, "does not divide"),
    (dict(t_final=1.0, dt=0.0), ValueError, "dt must be a positive"),
    (dict(t_final=1.0, command=(float("nan"), 112000.0)), ValueError,
     "command is not finite"),
    (dict(t_final=1.0, disturbance=lambda t: (0, 0)), ValueError,
     "disturbance must give 6 values"),
    (dict(controller="lqr", t_final=1.0), ValueError, "valid: ndobc"),
])
def test_simulate_bad_input(kwargs, exc, match):
    with pytest.raises(exc, match=match):
        simulate(**kwargs)


def test_run_leaving_the_envelope_is_reported():
    """An absurd command drives the state out of the model: a clear error."""
    with pytest.raises(EnvelopeError, match=r"left the model's envelope at t = "):
        simulate("baseline", t_final=60.0, dt=0.05, command=(15060.0, 5e6))


def test_unstable_step_size_is_reported():
    """dt = 2 s is outside RK4's stability region for this loop (dt = 1 s
    still works): the run blows up and says so, with the time."""
    with pytest.raises(SimulationError, match=r"at t = 2\.0000 s"):
        simulate("baseline", t_final=100.0, dt=2.0)


def test_observer_names():
    assert len(NDO_STATES) == 18 and NDO_STATES[6] == "xbar_hat_V"
