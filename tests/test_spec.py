"""The loop described once (LoopSpec) and a block added through it: the
sensor lag, in every engine."""

import numpy as np
import pytest

import ahvctl
from ahvctl import LoopSpec, SensorLag
from ahvctl.errors import LoopSpecError, UnsupportedBlockError
from ahvctl.sim.loop import closed_loop, sampled_loop, state_layout
from ahvctl.sim.scenarios import run_scenario
from ahvctl.sim.spec import as_spec

LAG = SensorLag({"q": 0.02, "alpha": 0.05, "h": 0.1})


# --------------------------------------------------------------------------
# the specification
# --------------------------------------------------------------------------
@pytest.mark.parametrize("kwargs, match", [
    ({"controller": "pid"}, "unknown controller 'pid'; valid: ndobc"),
    ({"controller": 42}, "controller must be one of"),
    ({"observer_input": "both"}, "unknown observer_input"),
    ({"observer": "implicit"}, "discrete NDO: give sample_time"),
    ({"observer": "euler", "sample_time": 0.01}, "unknown observer 'euler'"),
    ({"delay": True}, "needs a sample_time"),
    ({"sample_time": 0.0}, "positive finite"),
    ({"sample_time": True}, "positive finite"),
    ({"actuators": "limited"}, "ActuatorLimits or None"),
    ({"sensor_lag": 0.02}, "SensorLag or None"),
    ({"ndo_L": "fast"}, "ndo_L must be a sequence"),
])
def test_spec_refuses_bad_settings(kwargs, match):
    with pytest.raises(LoopSpecError, match=match):
        LoopSpec(**kwargs)


@pytest.mark.parametrize("tau, match", [
    ({"speed": 0.1}, "unknown state 'speed'"), ({"q": 0.0}, "positive"),
    ({"q": float("nan")}, "positive"), (-1.0, "positive"), ({}, "no state"),
])
def test_sensor_lag_refuses_bad_time_constants(tau, match):
    with pytest.raises(ValueError, match=match):
        SensorLag(tau)


def test_keywords_build_a_spec_and_never_override_one():
    spec = as_spec(None, controller="baseline",
                   actuators=ahvctl.ActuatorLimits())
    assert spec == LoopSpec("baseline", actuators=ahvctl.ActuatorLimits())
    assert as_spec(spec) is spec
    with pytest.raises(LoopSpecError, match="give actuators in the LoopSpec"):
        as_spec(LoopSpec(), actuators=ahvctl.ActuatorLimits())
    with pytest.raises(LoopSpecError, match="unknown loop setting"):
        as_spec(None, actuator=None)
    with pytest.raises(LoopSpecError, match="with a prebuilt loop"):
        ahvctl.simulate(loop=closed_loop("baseline"), t_final=0.1,
                        actuators=ahvctl.ActuatorLimits())


def test_layout_is_named_and_follows_the_blocks():
    loop = closed_loop(LoopSpec(actuators=ahvctl.ActuatorLimits(),
                                sensor_lag=LAG))
    lay = state_layout(loop)
    assert list(lay) == ["plant", "ndo", "elevator", "sensor_lag"]
    assert lay["plant"] == slice(0, 7) and lay["ndo"] == slice(7, 25)
    assert lay["elevator"] == slice(25, 27)
    assert lay["sensor_lag"] == slice(27, 30)
    labels = loop.state_labels
    assert [labels[k] for k in range(27, 30)] == [
        "sensor_lag_h", "sensor_lag_alpha", "sensor_lag_q"]
    base = state_layout(closed_loop("baseline"))
    assert list(base) == ["plant"]


def test_the_paper_loop_is_unchanged_by_the_spec():
    """A default LoopSpec is the paper's loop: the same blocks and states,
    the same run bit for bit as the keyword form (new effects are off by
    default)."""
    a = ahvctl.simulate("ndobc", t_final=2.0, sensor_lag=None)
    b = ahvctl.simulate(spec=LoopSpec(), t_final=2.0)
    c = ahvctl.simulate(LoopSpec(), t_final=2.0)
    for r in (b, c):
        assert r.state_labels == a.state_labels
        assert np.array_equal(r.states, a.states)
        assert np.array_equal(r.outputs, a.outputs)
    assert len(a.state_labels) == 25


# --------------------------------------------------------------------------
# the sensor lag in every engine
# --------------------------------------------------------------------------
def _lagged(t, u, tau, s0):
    """First-order lag of a signal sampled at t (linear between samples),
    integrated exactly: an independent formulation of s' = (u - s)/tau."""
    s = np.empty_like(u)
    s[0] = s0
    for k in range(len(t) - 1):
        h = t[k + 1] - t[k]
        a = np.exp(-h / tau)
        slope = (u[k + 1] - u[k]) / h
        # exact response to u(t) = u_k + slope (t - t_k)
        s[k + 1] = (u[k + 1] - slope * tau
                    + (s[k] - u[k] + slope * tau) * a)
    return s


def test_lag_state_is_a_first_order_filter_of_the_state():
    """In the closed loop, the lag's state is the first-order filter of the
    plant state it measures (compared with the exact filter of the
    recorded trajectory, linear between output samples)."""
    r = run_scenario("case2", "ndobc", t_final=4.0, dt=0.005,
                     sensor_lag=LAG)
    X = r.states
    labels = list(r.state_labels)
    for name in LAG.states:
        tau = LAG._taus[name]
        x = X[labels.index(f"plant_{name}")]
        s = X[labels.index(f"sensor_lag_{name}")]
        ref = _lagged(r.time, x, tau, x[0])
        scale = np.ptp(x) + 1e-12
        assert np.max(np.abs(s - ref)) < 2e-4 * scale, name
        assert np.max(np.abs(s - x)) > 1e-3 * scale, name   # it does lag


def test_lag_changes_the_run_and_vanishes_as_tau_goes_to_zero():
    """The effect of the lag on h over 2 s shrinks with tau (about in
    proportion, a first-order effect); a lag faster than the RK4 step can
    integrate is refused."""
    run = lambda **kw: run_scenario("case2", "ndobc", t_final=2.0,
                                    dt=0.002, **kw)
    base = run()
    h = list(base.output_labels).index("h")
    d = [np.max(np.abs(run(sensor_lag=SensorLag(tau)).outputs[h]
                       - base.outputs[h])) for tau in (0.02, 0.005)]
    assert d[0] > 0.1
    assert 0.1 * d[0] < d[1] < 0.5 * d[0]
    with pytest.raises(LoopSpecError, match="too short for the RK4 step"):
        run_scenario("case2", "ndobc", t_final=0.1,
                     sensor_lag=SensorLag(1e-3))


@pytest.mark.parametrize("extra", [
    {}, {"actuators": ahvctl.ActuatorLimits(),
         "sensors": ahvctl.SensorNoise(seed=4)},
    {"actuators": ahvctl.ActuatorLimits(), "observer_input": "command"},
])
def test_batch_runs_the_lag_bit_for_bit(extra):
    """The batch engine's fused loop with the lag's kernel gives
    simulate()'s trajectory exactly (states, inputs and commands)."""
    P = np.array([[0.1, -0.2, 0.15, 0.0, 0.05, -0.1, 0.2]])
    b = ahvctl.simulate_batch("disturbance", "ndobc", P, t_final=3.0,
                              sensor_lag=LAG, **extra)
    pert = dict(zip(ahvctl.PERTURBATION_NAMES, P[0]))
    r = run_scenario("disturbance", "ndobc", t_final=3.0, sensor_lag=LAG,
                     perturbations=pert, **extra)
    assert b.status[0] == "ok"
    assert b.state_labels == list(r.state_labels)
    assert np.array_equal(b.loop_states[0], r.states.T)
    for i, n in enumerate(("delta_e", "beta_c")):
        assert np.array_equal(b.inputs[0, :, i], r.outputs[n])
    for i, n in enumerate(("delta_e_cmd", "beta_c_cmd")):
        assert np.array_equal(b.commands[0, :, i], r.outputs[n])


def test_sampled_loop_runs_the_lag_before_the_sampler():
    loop = sampled_loop(LoopSpec(sample_time=0.02, sensor_lag=LAG))
    assert "sensor_lag" in [b.name for b in loop.continuous.syslist]
    assert set(loop.sampled) >= {"q_meas", "alpha_meas", "h_meas"}
    r = ahvctl.simulate(t_final=2.0, sample_time=0.02, sensor_lag=LAG,
                        perturbations=-0.25)
    labels = list(r.state_labels)
    x = r.states[labels.index("plant_q")]
    s = r.states[labels.index("sensor_lag_q")]
    ref = _lagged(r.time, x, 0.02, x[0])
    assert np.max(np.abs(s - ref)) < 2e-4 * (np.ptp(x) + 1e-12)


def test_linear_margins_see_the_lag_in_series_at_an_output():
    """Broken at a lagged measurement, the loop is the unlagged one in
    series with 1/(tau s + 1) (the lag sits at the break point)."""
    from ahvctl.analysis.margins import broken_loop
    tau = 0.05
    spec = LoopSpec("baseline", sensor_lag=SensorLag({"q": tau}))
    L0 = broken_loop("output q", "baseline")
    L1 = broken_loop("output q", "baseline", spec=spec)
    w = np.logspace(-2, 2, 9)
    expected = L0(1j * w) / (1j * w * tau + 1)
    np.testing.assert_allclose(L1(1j * w), expected, rtol=1e-7)


def test_simulated_margins_build_the_lagged_loop():
    from ahvctl.analysis.simulated_margins import perturbed_loop
    spec = LoopSpec("baseline", sensor_lag=LAG)
    loop = perturbed_loop(spec, 1, 1.0)
    assert "sensor_lag" in [b.name for b in loop.syslist]
    r = ahvctl.simulate(loop=loop, t_final=1.0)
    ref = run_scenario("nominal", "baseline", t_final=1.0, sensor_lag=LAG)
    # a unit gain on the command is no perturbation (u0 + (u - u0): a
    # rounding apart)
    np.testing.assert_allclose(r.outputs[:9], ref.outputs[:9], rtol=1e-9,
                               atol=1e-9)


def test_engines_refuse_what_they_cannot_run_by_name():
    import control as ct
    own = ct.nlsys(None, lambda t, x, u, p: u[:2], name="mine",
                   inputs=list(ahvctl.STATE_NAMES) + ["yr_V", "yr_h"],
                   outputs=["delta_e", "beta_c"])
    with pytest.raises(UnsupportedBlockError, match="controller block 'mine'"):
        ahvctl.simulate_batch("nominal", LoopSpec(own), np.zeros((1, 7)))
    mine = ahvctl.discrete_observer_system("implicit", 0.01, name="mine")
    with pytest.raises(UnsupportedBlockError, match="observer block 'mine'"):
        ahvctl.simulate_batch("nominal", LoopSpec(sample_time=0.01,
                                                  observer=mine),
                              np.zeros((1, 7)))
    from ahvctl.analysis.margins import loop_margins
    with pytest.raises(UnsupportedBlockError, match="sampling"):
        loop_margins("input delta_e", "baseline",
                     spec=LoopSpec(sample_time=0.01))
    with pytest.raises(UnsupportedBlockError, match="sensors"):
        loop_margins("input delta_e", "baseline",
                     spec=LoopSpec(sensors=ahvctl.SensorNoise()))
    from ahvctl.studies.sweep import run_sweep
    with pytest.raises(UnsupportedBlockError, match="use engine "
                       "'interconnect'"):
        run_sweep(np.zeros((1, 7)), ["ndobc"], t_final=0.1,
                  spec=LoopSpec(sample_time=0.01, observer=mine))
