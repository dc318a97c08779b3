"""The sampled-data loop on the batch engine equals simulate_sampled.

The batch engine's sampled driver (ahvctl/sim/fused.py, run_sampled_k)
reproduces ahvctl.sim.sampled.simulate_sampled operation for operation:
the same samples, holds, discrete updates, RK4 steps of the continuous
part and disturbance samples, so its trajectories are simulate()'s with
sample_time=, bit for bit.
"""

from __future__ import annotations

import numpy as np
import pytest

import ahvctl
from ahvctl import ActuatorLimits, Fault, LoopSpec, SensorLag, SensorNoise
from ahvctl.errors import UnsupportedBlockError

CASES = {
    "implicit": dict(),
    "explicit": dict(observer="explicit"),
    "continuous": dict(observer="continuous"),
    "baseline": dict(controller="baseline"),
    "hardware+noise+delay": dict(actuators=ActuatorLimits(),
                                 sensors=SensorNoise(seed=3), delay=True),
    "command+lag": dict(actuators=ActuatorLimits(), observer_input="command",
                        sensor_lag=SensorLag(0.02), observer="explicit"),
    "faults": dict(actuators=ActuatorLimits(), faults=(
        Fault("throttle-stuck", t=2.0),                   # at a sample
        Fault("elevator-loss", 0.7, t=1.003, ramp=0.5),
        Fault("sensor-freeze", t=3.005, state="gamma"))),  # between samples
}


def _outputs(resp):
    return dict(zip(resp.output_labels, resp.outputs))


class _nowarn:
    def __enter__(self):
        import warnings
        self._w = warnings.catch_warnings()
        self._w.__enter__()
        warnings.simplefilter("ignore")

    def __exit__(self, *exc):
        return self._w.__exit__(*exc)


def _both(spec, scenario="disturbance", pert=-0.25, t_final=8.0):
    P = np.full((1, 7), pert)
    with _nowarn():
        b = ahvctl.simulate_batch(scenario, spec, P, t_final=t_final)
    r = ahvctl.run_scenario(scenario, spec, t_final=t_final,
                            perturbations=P[0])
    return b, r


@pytest.mark.parametrize("name", list(CASES))
def test_sampled_batch_equals_simulate_bit_for_bit(name):
    """Every state (continuous and discrete, as held) and every output of
    simulate(sample_time=0.01) -- plant state, inputs, held commands,
    w_hat and the observer's other outputs, effective inputs -- equal the
    batch engine's; the case II plant under the Fig. 2 disturbances (their
    jump at 50 s is in the next test)."""
    spec = LoopSpec(sample_time=0.01, **CASES[name])
    b, r = _both(spec)
    assert b.status[0] == "ok"
    assert b.state_labels == list(r.state_labels)
    assert np.array_equal(b.loop_states[0].T, r.states)
    ob, o = _outputs(b.response(0)), _outputs(r)
    assert set(o) <= set(ob), set(o) - set(ob)
    for n in o:
        assert np.array_equal(o[n], ob[n]), n


def test_a_disturbance_jump_and_a_longer_sample():
    """Ts = 0.02 s (two plant steps a sample), the Fig. 2 disturbance with
    its jump at 50 s: bit for bit over 55 s."""
    spec = LoopSpec(sample_time=0.02, observer="explicit")
    b, r = _both(spec, t_final=55.0)
    assert np.array_equal(b.loop_states[0].T, r.states)
    assert np.array_equal(b.states[0, :, 2], _outputs(r)["h"])


def test_a_failure_is_reported_as_simulate_raises_it():
    """A frozen pitch-rate reading makes the sampled loop leave the
    envelope: the batch engine's status, time and message are those of
    simulate()'s EnvelopeError."""
    spec = LoopSpec(sample_time=0.01,
                    faults=(Fault("sensor-freeze", t=2.0, state="q"),))
    P = np.full((1, 7), -0.25)
    with _nowarn():
        b = ahvctl.simulate_batch("case2", spec, P, t_final=30.0)
    with pytest.raises(ahvctl.EnvelopeError) as err:
        ahvctl.run_scenario("case2", spec, t_final=30.0)
    assert b.status[0] == "envelope"
    assert b.t_fail[0] == pytest.approx(err.value.t)
    assert b.messages[0] == str(err.value)
    assert np.isnan(b.states[0, -1]).all()


def test_many_samples_each_equal_its_own_run():
    """A block of perturbed plants in one call: each row is the run of its
    own plant (the per-run set-up does not leak between rows)."""
    P = np.array([[0.2, -0.1, 0.05, 0.0, -0.2, 0.1, 0.25],
                  [-0.25] * 7, [0.0] * 7])
    spec = LoopSpec(sample_time=0.01, actuators=ActuatorLimits())
    with _nowarn():
        b = ahvctl.simulate_batch("nominal", spec, P, t_final=5.0, jobs=1)
        for i in (0, 2):
            one = ahvctl.simulate_batch("nominal", spec, P[i:i + 1],
                                        t_final=5.0)
            assert np.array_equal(one.loop_states[0], b.loop_states[i])
    r = ahvctl.run_scenario("nominal", spec, t_final=5.0,
                            perturbations=P[1])
    assert np.array_equal(b.loop_states[1].T, r.states)


def test_the_engine_still_refuses_blocks_of_ones_own_by_name():
    block = ahvctl.discrete_observer_system("implicit", 0.01, name="my_ndo")
    spec = LoopSpec(sample_time=0.01, observer=block)
    with pytest.raises(UnsupportedBlockError,
                       match="observer block 'my_ndo'"):
        ahvctl.simulate_batch("nominal", spec, np.zeros((1, 7)), t_final=1)
