"""Actuators, limits and sensors in the Fig. 1 loop.

Independent facts: the elevator below its limits is the second-order
actuator wn^2 / (s^2 + 2 zeta wn s + wn^2) (analytic step response); with
large steps it moves at exactly its rate limit and stops at its position
limit; the ideal loop is the paper's, bit for bit, against a loop put
together here by hand from the three blocks; as the actuator gets fast the
closed-loop eigenvalues return to the eq. (19) roots (singular
perturbation).
"""

from __future__ import annotations

import math

import control as ct
import numpy as np
import pytest

from ahvctl.analysis.linear import eigenvalue_table
from ahvctl.blocks.actuators import (
    MEASURED,
    ActuatorLimits,
    BandLimitedNoise,
    SensorNoise,
    elevator_system,
    engine_limit_system,
    sensor_system,
)
from ahvctl.blocks.controllers import controller_system
from ahvctl.blocks.observer import observer_system
from ahvctl.blocks.plant import plant_system
from ahvctl.cli import main
from ahvctl.constants import (
    COMMAND_NAMES,
    DISTURBANCE_NAMES,
    INPUT_NAMES,
    NDO_STATES,
    STATE_NAMES,
)
from ahvctl.sim.loop import closed_loop
from ahvctl.sim.metrics import run_metrics
from ahvctl.sim.scenarios import SCENARIOS, paper_disturbance, run_scenario
from ahvctl.sim.simulate import simulate
from ahvctl.tools.solvers import RK4

#: Limits tight enough that a short run hits all three (the trim, delta_e =
#: -0.0069 rad and beta = 0.176, lies inside them).
TIGHT = ActuatorLimits(delta_e_max=0.03, delta_e_rate_max=0.05,
                       beta_c_min=0.1, beta_c_max=0.6)


def early_disturbance(T):
    T = np.asarray(T, dtype=float)
    return paper_disturbance(np.where(T >= 3, T + 97, np.where(T >= 1, T + 49,
                                                               T)))


# ---------------------------------------------------------------------------
# The ideal loop is the paper's
# ---------------------------------------------------------------------------

def test_default_loop_is_the_papers_bit_for_bit():
    """closed_loop() without actuators or sensors against the Fig. 1 loop
    assembled here from the three blocks, wired by name."""
    by_hand = ct.interconnect(
        [plant_system(), observer_system(), controller_system("full")],
        inputs=list(COMMAND_NAMES + DISTURBANCE_NAMES),
        outputs=list(STATE_NAMES + INPUT_NAMES + NDO_STATES), name="hand")
    kw = dict(t_final=6.0, disturbance=early_disturbance)
    a = simulate("ndobc", **kw)
    b = simulate(loop=by_hand, **kw)
    assert [s.name for s in closed_loop("ndobc").syslist] == \
        ["plant", "ndo", "controller"]
    assert np.asarray(a.states).tolist() == np.asarray(b.states).tolist()
    for n in STATE_NAMES + INPUT_NAMES:
        assert a.outputs[n].tolist() == b.outputs[n].tolist()
    # the commands of the ideal loop are the plant inputs
    assert a.outputs["delta_e_cmd"].tolist() == a.outputs["delta_e"].tolist()


# ---------------------------------------------------------------------------
# The blocks
# ---------------------------------------------------------------------------

def step_response(limits, amplitude, T):
    act = elevator_system(limits)
    return ct.input_output_response(
        act, T, np.full(len(T), amplitude), [0.0, 0.0],
        solve_ivp_method=RK4, solve_ivp_kwargs={"dt": T[1] - T[0]})


def test_elevator_below_its_limits_is_second_order():
    lim = ActuatorLimits(delta_e_wn=20.0, delta_e_zeta=0.7)
    T = np.linspace(0, 1.0, 1001)
    a = 1e-3                      # peak rate ~ a wn = 0.02 rad/s << 1.05
    y = step_response(lim, a, T).outputs[0]
    wn, z = 20.0, 0.7
    wd = wn * math.sqrt(1 - z * z)
    exact = a * (1 - np.exp(-z * wn * T) * (np.cos(wd * T)
                                            + z / math.sqrt(1 - z * z)
                                            * np.sin(wd * T)))
    np.testing.assert_allclose(y, exact, rtol=0, atol=1e-6 * a)


def test_elevator_rate_and_position_limits():
    lim = ActuatorLimits(delta_e_max=0.2, delta_e_rate_max=0.5)
    T = np.linspace(0, 2.0, 2001)
    resp = step_response(lim, 1.0, T)         # far beyond the stop
    y, rate = resp.outputs
    assert np.abs(y).max() <= 0.2              # never beyond the stop
    assert y[-1] == pytest.approx(0.2, abs=1e-12)
    slope = np.diff(y) / np.diff(T)
    assert np.abs(slope).max() <= 0.5 * (1 + 1e-9)
    assert np.abs(rate).max() <= 0.5
    # it slews at the limit: 0.2 rad at 0.5 rad/s takes ~0.4 s
    moving = T[np.argmax(y >= 0.2 - 1e-12)]
    assert 0.4 <= moving <= 0.5
    assert np.mean(np.isclose(slope[T[1:] < 0.35], 0.5)) > 0.8


@pytest.mark.parametrize("sign", [1.0, -1.0], ids=["up", "down"])
def test_elevator_rate_and_position_clips_of_the_block(sign):
    """The block's right side and outputs at chosen states, both ways
    (P = 0.2 rad, R = 0.5 rad/s, wn = 20, zeta = 0.7): the surface's rate
    is r clipped to [-R, R], zero against a stop when pushing outward; the
    output is the state clipped to [-P, P]; the command is clipped to
    [-P, P] before the second-order dynamics; r stops integrating beyond
    +-R when still pushing outward (no windup)."""
    P, R, wn, z = 0.2, 0.5, 20.0, 0.7
    blk = elevator_system(ActuatorLimits(delta_e_max=P, delta_e_rate_max=R,
                                         delta_e_wn=wn, delta_e_zeta=z))
    s = sign

    def f(delta, r, cmd):
        return blk.dynamics(0.0, [s * delta, s * r], [s * cmd]).tolist()

    def g(delta, r):
        return blk.output(0.0, [s * delta, s * r], [0.0]).tolist()
    # inside the limits: the linear actuator
    assert f(0.05, 0.1, 0.1) == pytest.approx(
        [s * 0.1, s * (wn * wn * 0.05 - 2 * z * wn * 0.1)], rel=1e-14)
    # rate beyond the limit: the surface moves at R; r keeps integrating
    # only when it comes back
    assert f(0.0, 3 * R, 0.0)[0] == s * R
    assert f(0.0, 3 * R, 0.0)[1] == pytest.approx(s * (-2 * z * wn * 3 * R))
    assert f(0.0, 3 * R, 1.0 * P) == [s * R, 0.0]      # pushing outward
    assert g(0.0, 3 * R) == [0.0, s * R]
    # against the stop, pushing outward: no motion; pulling back: moves
    assert f(P, 0.3, P)[0] == 0.0
    assert f(P + 1e-3, 0.3, P)[0] == 0.0
    assert f(P, -0.3, 0.0)[0] == s * -0.3
    # the output clips the (at most one-step) overshoot into the stop
    assert g(P + 1e-3, 0.3) == [s * P, 0.0]
    assert g(P - 1e-3, 0.3) == [s * (P - 1e-3), s * 0.3]
    # a command beyond the stop acts as the stop
    assert f(0.1, 0.0, 5 * P) == f(0.1, 0.0, P)
    assert f(0.1, 0.0, P)[1] == pytest.approx(s * wn * wn * (P - 0.1))


@pytest.mark.parametrize("amplitude", [1.0, -1.0], ids=["up", "down"])
def test_elevator_slews_and_stops_both_ways(amplitude):
    """A step far beyond the stop, up or down: the surface slews at exactly
    R = 0.5 rad/s and stops at the stop, P = 0.2 rad, on its own side."""
    lim = ActuatorLimits(delta_e_max=0.2, delta_e_rate_max=0.5)
    T = np.linspace(0, 2.0, 2001)
    y, rate = step_response(lim, amplitude, T).outputs
    s = math.copysign(1.0, amplitude)
    assert np.all(s * y >= -1e-15) and np.all(s * y <= 0.2)
    assert y[-1] == pytest.approx(s * 0.2, abs=1e-12)
    slope = np.diff(y) / np.diff(T)
    assert np.all(s * slope <= 0.5 * (1 + 1e-9))
    assert np.all(np.abs(rate) <= 0.5)
    # at the rate limit until it nears the stop: r leaves R once
    # wn^2 (P - delta) < 2 zeta wn R, at delta = 0.165 rad, t ~ 0.33 s
    assert np.allclose(slope[(T[1:] > 0.01) & (T[1:] < 0.3)], s * 0.5,
                       rtol=1e-9)
    # held against the stop (the rate state still pushes outward)
    at_stop = (T >= 0.45) & (T <= 0.5)
    assert np.all(y[at_stop] == s * 0.2) and np.all(rate[at_stop] == 0.0)


def test_engine_limit_clips():
    blk = engine_limit_system(TIGHT)
    for cmd, expected in ((0.3, 0.3), (5.0, 0.6), (-1.0, 0.1)):
        assert blk.output(0.0, [], [cmd]).tolist() == [expected]


def test_sensor_block_adds_bias_and_noise():
    noise = SensorNoise(seed=4, bias={"h": 25.0}, std={"V": 2.0})
    blk = sensor_system(noise)
    x = np.arange(7, dtype=float)
    y = blk.output(0.37, [], x)
    assert blk.output_labels == list(MEASURED)
    np.testing.assert_allclose(y, x + noise.bias_vector + blk.noise(0.37),
                               rtol=1e-15, atol=1e-14)
    # the bias is the mean error: over 4000 independent samples (one per
    # sample_time) the mean of 10 ft noise has a standard error of 0.16 ft
    T = np.arange(4000) * noise.sample_time
    err = np.array([blk.output(t, [], x) for t in T]) - x
    assert err[:, 2].mean() == pytest.approx(25.0, abs=0.8)
    assert err[:, 2].std() == pytest.approx(10.0, rel=0.06)
    assert err[:, 0].mean() == pytest.approx(0.0, abs=0.2)     # 2 ft/s
    assert err[:, 0].std() == pytest.approx(2.0, rel=0.06)
    # with every std zero the measurement is the state plus the bias
    quiet = SensorNoise(seed=4, bias={"h": 25.0, "alpha": -0.01},
                        std={n: 0.0 for n in STATE_NAMES})
    y = sensor_system(quiet).output(0.37, [], x)
    assert (y - x).tolist() == pytest.approx([0, 0, 25.0, -0.01, 0, 0, 0],
                                             rel=1e-12, abs=1e-15)


def test_band_limited_noise_statistics_and_reproducibility():
    std = np.array([1.0, 0.01])
    n = BandLimitedNoise(std, seed=9, sample_time=0.01)
    samples = np.array([n(k * 0.01) for k in range(20000)])
    np.testing.assert_allclose(samples.std(axis=0), std, rtol=0.03)
    assert np.all(np.abs(samples.mean(axis=0)) < 0.03 * std)
    # linear between samples, a function of (seed, t) alone
    np.testing.assert_allclose(n(0.015), (n(0.01) + n(0.02)) / 2,
                               rtol=1e-14, atol=1e-16)
    m = BandLimitedNoise(std, seed=9, sample_time=0.01)
    assert m(123.456).tolist() == n(123.456).tolist()
    assert BandLimitedNoise(std, 10, 0.01)(1.0).tolist() != n(1.0).tolist()


# ---------------------------------------------------------------------------
# Bad input
# ---------------------------------------------------------------------------

@pytest.mark.parametrize("kwargs, match", [
    ({"delta_e_max": math.nan}, "delta_e_max = nan is not finite"),
    ({"delta_e_rate_max": -1.0}, "delta_e_rate_max = -1.0 must be > 0"),
    ({"delta_e_wn": 0.0}, "delta_e_wn = 0.0 must be > 0"),
    ({"beta_c_min": 1.0, "beta_c_max": 0.5}, "beta_c_min = 1.0 must be below"),
    ({"beta_c_max": math.inf}, "beta_c_max = inf is not finite"),
])
def test_bad_limits(kwargs, match):
    with pytest.raises(ValueError, match=match):
        ActuatorLimits(**kwargs)


@pytest.mark.parametrize("kwargs, match", [
    ({"std": {"V": -1.0}}, r"std\['V'\] = -1.0 must be >= 0"),
    ({"std": {"Mach": 1.0}}, "unknown state.*Mach.*valid: V, gamma"),
    ({"bias": {"h": math.nan}}, "bias.*not finite"),
    ({"seed": -3}, "seed = -3 must be a non-negative integer"),
    ({"sample_time": 0.0}, "sample_time = 0.0 must be > 0"),
])
def test_bad_noise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        SensorNoise(**kwargs)


def test_trim_outside_the_limits():
    with pytest.raises(ValueError, match="trim needs beta_c = 0.176.*outside"):
        simulate("ndobc", t_final=0.1, actuators=ActuatorLimits(
            beta_c_min=0.5, beta_c_max=1.0))
    with pytest.raises(ValueError, match="trim needs delta_e"):
        simulate("baseline", t_final=0.1, actuators=ActuatorLimits(
            delta_e_max=0.001))


def test_unknown_observer_input():
    with pytest.raises(ValueError, match="valid: actual, command"):
        closed_loop("ndobc", actuators=ActuatorLimits(), observer_input="cmd")


# ---------------------------------------------------------------------------
# The loop with actuators and sensors
# ---------------------------------------------------------------------------

def test_tight_limits_hold_in_the_loop():
    """A run that saturates all three limits respects them at every sample
    and reports how long it sat on each."""
    resp = simulate("ndobc", t_final=10.0, actuators=TIGHT)
    de, bc = resp.outputs["delta_e"], resp.outputs["beta_c"]
    assert np.abs(de).max() <= TIGHT.delta_e_max
    assert np.abs(np.diff(de) / np.diff(resp.time)).max() <= \
        TIGHT.delta_e_rate_max * (1 + 1e-9)
    assert bc.min() >= TIGHT.beta_c_min and bc.max() <= TIGHT.beta_c_max
    m = run_metrics(resp, SCENARIOS["nominal"].command, actuators=TIGHT)
    assert m.sat_delta_e_rate > 0.05 and m.sat_beta_c > 0.05
    assert 0 < m.sat_delta_e_position < 1
    ideal = run_metrics(simulate("ndobc", t_final=2.0),
                        SCENARIOS["nominal"].command)
    assert ideal.sat_delta_e_rate == ideal.sat_beta_c == 0.0


@pytest.mark.slow
@pytest.mark.parametrize("c", ["ndobc", "baseline"])
@pytest.mark.parametrize("name", ["disturbance", "case1", "case2"])
def test_default_limits_hold_over_the_paper_studies(name, c):
    lim = ActuatorLimits()
    r = run_scenario(name, c, actuators=lim)
    de, bc = r.outputs["delta_e"], r.outputs["beta_c"]
    assert np.abs(de).max() <= lim.delta_e_max
    assert np.abs(np.diff(de) / np.diff(r.time)).max() <= \
        lim.delta_e_rate_max * (1 + 1e-9)
    assert lim.beta_c_min <= bc.min() and bc.max() <= lim.beta_c_max
    if name == "case2":       # beta_c = 2.28 asked for, 2 given
        assert r.outputs["beta_c_cmd"].max() > lim.beta_c_max


def test_observer_input_wiring():
    def ndo_inputs(**kw):
        loop = closed_loop("ndobc", actuators=ActuatorLimits(), **kw)
        return next(s for s in loop.syslist if s.name == "ndo").input_labels
    assert ndo_inputs()[7:] == ["delta_e", "beta_c"]
    assert ndo_inputs(observer_input="command")[7:] == ["delta_e_cmd",
                                                         "beta_c_cmd"]
    assert ndo_inputs(sensors=SensorNoise())[:7] == list(MEASURED)


def test_noise_is_reproducible_and_seeded():
    kw = dict(t_final=2.0, actuators=ActuatorLimits())
    a = simulate("ndobc", sensors=SensorNoise(seed=1), **kw)
    b = simulate("ndobc", sensors=SensorNoise(seed=1), **kw)
    c = simulate("ndobc", sensors=SensorNoise(seed=2), **kw)
    assert np.asarray(a.outputs).tolist() == np.asarray(b.outputs).tolist()
    assert not np.array_equal(a.outputs["delta_e"], c.outputs["delta_e"])
    # the loop's outputs are the true state: V at t = 0 is the trim's
    assert a.outputs["V"][0] == pytest.approx(15060.0, abs=1e-9)


def test_own_controller_plugs_in_with_actuators():
    """A user's block with the documented names (outputs delta_e, beta_c)
    gives the same run as the built-in one; the builder renames a copy."""
    mine = controller_system("none", name="mine")
    lim = ActuatorLimits()
    a = simulate(loop=closed_loop(mine, actuators=lim), t_final=3.0)
    b = simulate("baseline", actuators=lim, t_final=3.0)
    assert mine.output_labels == ["delta_e", "beta_c"]     # not renamed
    assert np.asarray(a.states).tolist() == np.asarray(b.states).tolist()
    with pytest.raises(ValueError, match="outputs must include delta_e"):
        closed_loop(ct.nlsys(None, lambda t, x, u, p: u[:1],
                             inputs=list(STATE_NAMES), outputs=["u"]))


def test_actuator_dynamics_move_the_eq19_poles():
    ideal = eigenvalue_table()
    shifts = []
    for wn in (20.0, 100.0, 500.0):
        table = eigenvalue_table(actuators=ActuatorLimits(delta_e_wn=wn))
        act = [e for e, _, lab in table if lab == "actuator"]
        # the actuator's own pair: -zeta wn +- j wn sqrt(1 - zeta^2),
        # roughly (it is coupled to the airframe)
        assert len(act) == 2
        assert abs(abs(act[0]) - wn) < 0.15 * wn
        shifts.append(max(abs(e - r) for e, r, lab in table
                          if lab != "actuator"))
    assert shifts[0] > shifts[1] > shifts[2]      # back to eq. (19)
    assert shifts[2] < 0.05
    assert max(abs(e - r) for e, r, _ in ideal) < 1e-6


def test_cli_simulate_with_actuators_and_noise(tmp_path):
    out = tmp_path / "run.csv"
    assert main(["simulate", "--scenario", "nominal", "--t-final", "1",
                 "--actuators", "limited", "--noise-seed", "3",
                 "--out", str(out)]) == 0
    head = out.read_text().splitlines()[0].split(",")
    assert head[-2:] == ["delta_e_cmd", "beta_c_cmd"]
    data = np.loadtxt(out, delimiter=",", skiprows=1)
    # the actuator lags its command
    assert np.abs(data[:, head.index("delta_e")]
                  - data[:, head.index("delta_e_cmd")]).max() > 0


def test_cli_reproduce_and_sweep_take_the_loop_options(tmp_path):
    out = tmp_path / "rep"
    assert main(["reproduce", "--out", str(out), "--t-final", "2",
                 "--jobs", "1", "--actuators", "limited",
                 "--noise-seed", "4"]) == 0
    head = (out / "metrics.csv").read_text().splitlines()[0].split(",")
    assert "sat_delta_e_rate" in head and "sat_beta_c" in head
    out = tmp_path / "sweep"
    assert main(["sweep", "--samples", "2", "--t-final", "2", "--jobs", "1",
                 "--controllers", "ndobc", "--actuators", "limited",
                 "--out", str(out)]) == 0
    assert (out / "sweep.csv").read_text().count("\n") == 3
