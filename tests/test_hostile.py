"""Hostile values at the public API (hypothesis, derandomized: the same
examples every run): only ahvctl's own errors come back, never another
exception."""

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import ahvctl
from ahvctl.errors import AhvctlError

BAD = st.one_of(
    st.none(), st.booleans(), st.integers(-10**12, 10**12),
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=8),
    st.lists(st.floats(allow_nan=True), max_size=9),
    st.dictionaries(st.text(max_size=5), st.floats(), max_size=3),
    st.just(object()), st.just(np.array([np.nan])), st.just(-1.0),
    st.just(0.0), st.just(1e300))

SETTINGS = settings(max_examples=60, deadline=None, derandomize=True,
                    database=None,
                    suppress_health_check=list(HealthCheck))


def only_own_errors(call):
    try:
        call()
    except AhvctlError:
        pass


FIELDS = ["controller", "gains", "observer", "ndo_lambda", "ndo_L",
          "observer_input", "actuators", "sensors", "sensor_lag",
          "sample_time", "delay", "name"]


@SETTINGS
@given(field=st.sampled_from(FIELDS), value=BAD)
def test_loop_spec(field, value):
    only_own_errors(lambda: ahvctl.LoopSpec(**{field: value}))


@SETTINGS
@given(V=BAD, h=BAD)
def test_trim(V, h):
    only_own_errors(lambda: ahvctl.trim(V=V, h=h))


@SETTINGS
@given(field=st.sampled_from(FIELDS[:3] + ["actuators", "sensors",
                                           "observer_input"]), value=BAD)
def test_closed_loop(field, value):
    only_own_errors(lambda: ahvctl.closed_loop(**{field: value}))


@SETTINGS
@given(t_final=BAD, dt=BAD)
def test_simulate_horizon(t_final, dt):
    only_own_errors(lambda: ahvctl.simulate("baseline", t_final=t_final,
                                            dt=dt))


@SETTINGS
@given(scenario=BAD, perturbations=BAD, t_final=BAD)
def test_simulate_batch(scenario, perturbations, t_final):
    only_own_errors(lambda: ahvctl.simulate_batch(
        scenario, "baseline", perturbations, t_final=t_final))
