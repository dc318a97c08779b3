"""The batch engine runs the same blocks as simulate(), to the last bit.

simulate() is the reference (python-control's input_output_response over
the scheduled interconnect, RK4 with switch splitting); simulate_batch()
must give the same trajectories (1e-9 relative would do; on one machine
the arithmetic is the same, so the test asks it bit for bit and reports the
largest relative difference when not), the same failures at the same times
with the same messages.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from ahvctl.blocks.actuators import ActuatorLimits, SensorNoise
from ahvctl.constants import PERTURBATION_NAMES
from ahvctl.errors import SimulationError, SingularDecouplingError
from ahvctl.sim.batch import simulate_batch
from ahvctl.sim.scenarios import Scenario, paper_disturbance, run_scenario
from ahvctl.studies.sweep import box_corners, run_sweep


def early_disturbance(T):
    """The paper's disturbance with its jumps moved to t = 1 s and 3 s."""
    T = np.asarray(T, dtype=float)
    return paper_disturbance(np.where(T >= 3, T + 97, np.where(T >= 1, T + 49,
                                                               T)))


EARLY = Scenario("early", "paper disturbances from 1 s and 3 s",
                 disturbance=early_disturbance, breakpoints=(1.0, 3.0),
                 t_final=8.0)
rng = np.random.default_rng(11)
SAMPLES = np.vstack([np.zeros(7), rng.uniform(-0.25, 0.25, (2, 7))])
#: A corner where NDOBC and the baseline leave the envelope (I_yy +25 %,
#: S, cbar, rho, c_e -25 %: a quarter of the elevator authority).
FAILING = np.array([0.0, 0.25, -0.25, -0.25, -0.25, -0.25, 0.25])


def reference(scenario, controller, row, t_final, **kw):
    """simulate()'s answer: (states, delta_e, beta_c, status, t, message)."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            r = run_scenario(scenario, controller, t_final=t_final,
                             perturbations=dict(zip(PERTURBATION_NAMES, row)),
                             **kw)
    except (SimulationError, SingularDecouplingError) as exc:
        return None, None, None, type(exc).__name__, exc.t, str(exc)
    return (np.asarray(r.states).T, np.asarray(r.outputs["delta_e"]),
            np.asarray(r.outputs["beta_c"]), "ok", None, "")


def assert_batch_equals_simulate(scenario, controller, P, t_final, **kw):
    b = simulate_batch(scenario, controller, P, t_final=t_final, **kw)
    for i, row in enumerate(P):
        X, de, bc, status, t_fail, msg = reference(scenario, controller, row,
                                                   t_final, **kw)
        if status == "ok":
            assert b.status[i] == "ok", (i, b.messages[i])
            rel = np.abs(b.loop_states[i] - X) / np.maximum(np.abs(X), 1e-300)
            assert np.array_equal(b.loop_states[i], X), rel.max()
            assert np.array_equal(b.inputs[i, :, 0], de)
            assert np.array_equal(b.inputs[i, :, 1], bc)
        else:
            assert b.status[i] == {"EnvelopeError": "envelope",
                                   "SingularDecouplingError": "singular"
                                   }.get(status, "diverged")
            assert b.t_fail[i] == t_fail and b.messages[i] == msg
    return b


@pytest.mark.parametrize("controller", ["ndobc", "baseline", "naive"])
@pytest.mark.parametrize("scenario", [EARLY, "case1", "case2"])
def test_batch_equals_simulate(scenario, controller):
    P = SAMPLES if scenario is EARLY else SAMPLES[:1]
    assert_batch_equals_simulate(scenario, controller, P, 8.0)


@pytest.mark.parametrize("kw", [
    dict(actuators=ActuatorLimits()),
    dict(actuators=ActuatorLimits(delta_e_max=0.03, delta_e_rate_max=0.05,
                                  beta_c_min=0.1, beta_c_max=0.6)),
    dict(actuators=ActuatorLimits(), observer_input="command"),
    dict(actuators=ActuatorLimits(), sensors=SensorNoise(seed=5)),
    dict(sensors=SensorNoise(seed=2, bias={"h": 20.0})),
], ids=["limited", "tight", "command", "limited+noise", "noise+bias"])
def test_batch_equals_simulate_with_actuators_and_sensors(kw):
    assert_batch_equals_simulate(EARLY, "ndobc", SAMPLES[:2], 6.0, **kw)


def test_batch_failures_are_simulates():
    P = np.vstack([np.zeros(7), FAILING])
    b = assert_batch_equals_simulate("nominal", "baseline", P, 20.0)
    assert list(b.status) == ["ok", "envelope"]
    assert 0 < b.t_fail[1] < 20 and "envelope" in b.messages[1]
    assert np.isnan(b.states[1, -1]).all()          # nothing after it


@pytest.mark.slow
@pytest.mark.parametrize("scenario", ["nominal", "disturbance", "case1",
                                      "case2"])
def test_batch_equals_simulate_paper_horizon(scenario):
    for controller in ("ndobc", "baseline"):
        assert_batch_equals_simulate(scenario, controller, np.zeros((1, 7)),
                                     None)


def test_sweep_rows_identical_with_either_engine():
    P = np.vstack([box_corners()[[3, 77]], FAILING])
    kw = dict(controllers=("ndobc", "baseline"), t_final=15.0, jobs=1)
    a = run_sweep(P, engine="batch", **kw)
    b = run_sweep(P, engine="interconnect", **kw)
    assert len(a.records) == 6
    for ra, rb in zip(a.records, b.records):
        assert ra.keys() == rb.keys()
        for k in ra:
            same = (ra[k] == rb[k]) or (ra[k] != ra[k] and rb[k] != rb[k])
            assert same, (k, ra[k], rb[k])
    assert a.traces.keys() == b.traces.keys()
    for key in a.traces:
        assert all(np.array_equal(x, y) for x, y in zip(a.traces[key],
                                                        b.traces[key]))


@pytest.mark.parametrize("args, match", [
    (("nominal", "pid", np.zeros((1, 7))), "unknown controller .pid.; valid: ndobc"),
    (("nominal", "ndobc", np.zeros((1, 6))), r"\(n, 7\) array"),
    (("nominal", "ndobc", np.full((1, 7), np.nan)), "must be finite"),
    (("mars", "ndobc", np.zeros((1, 7))), "unknown scenario"),
])
def test_batch_bad_input(args, match):
    with pytest.raises(ValueError, match=match):
        simulate_batch(*args, t_final=1.0)
    with pytest.raises(ValueError, match="valid: actual, command"):
        simulate_batch("nominal", "ndobc", np.zeros((1, 7)), t_final=1.0,
                       observer_input="measured")


def test_batch_result_response_feeds_the_metrics():
    from ahvctl.sim.metrics import run_metrics
    b = simulate_batch(EARLY, "ndobc", SAMPLES[:1], t_final=4.0)
    r = run_scenario(EARLY, "ndobc", t_final=4.0)
    ma = run_metrics(b.response(0), EARLY.command)
    mb = run_metrics(r, EARLY.command)
    assert ma == mb


@pytest.mark.parametrize("kw", [{}, dict(actuators=ActuatorLimits(),
                                         sensors=SensorNoise(seed=5))],
                         ids=["ideal", "limited+noise"])
def test_batch_result_view_is_the_response(kw):
    """BatchResult.view gives response()'s outputs by name (and stacked),
    without a TimeResponseData; the Monte Carlo rows come from it."""
    from ahvctl.sim.metrics import run_metrics
    b = simulate_batch(EARLY, "ndobc", SAMPLES[:2], t_final=4.0, **kw)
    for i in range(2):
        r, v = b.response(i), b.view(i)
        assert np.array_equal(v.time, r.time)
        assert np.array_equal(np.asarray(v.outputs), np.asarray(r.outputs))
        for name in r.output_labels:
            assert np.array_equal(v.outputs[name], r.outputs[name])
        names = ("V", "h", "delta_e", "beta_c", "beta_c_cmd") + (
            ("delta_e_rate",) if kw else ())
        part = b.view(i, names)
        assert np.asarray(part.outputs).shape == (len(names), len(r.time))
        act = kw.get("actuators")
        assert run_metrics(part, EARLY.command, actuators=act) == \
            run_metrics(r, EARLY.command, actuators=act)


def _sleeps_or_dies(task):
    import os
    import time
    if task == "die":
        os._exit(3)
    time.sleep(0.02)
    return task


@pytest.mark.parametrize("window", [1, 4])
def test_run_tasks_window(monkeypatch, window):
    """run_tasks submits a few tasks per worker at a time (the batch
    engine's studies hold one run per task); every task is delivered once,
    and after a worker's death the tasks not yet submitted still run."""
    from ahvctl.tools import runner as studies
    monkeypatch.setattr(studies, "_WINDOW_PER_WORKER", window)
    tasks = [f"t{k}" for k in range(30)]
    tasks[13] = "die"
    got = {}

    def deliver(k, r):
        assert k not in got
        got[k] = r
    studies.run_tasks(_sleeps_or_dies, tasks, deliver, jobs=2,
                      on_lost=lambda k: "LOST")
    assert got == {k: ("LOST" if t == "die" else t)
                   for k, t in enumerate(tasks)}
