"""Faults in flight (ahvctl.Fault) against facts that do not come from the
fault blocks.

Independent facts: each bad fault is refused with a message naming the
problem, and a label reads back as the same fault; an RK4 stop ends a step
at its time and resets the state there (y' = 1, analytic); an elevator or
throttle effectiveness loss k is the loop of Fig. 1 put together here by
hand with a gain k between the controller and the plant; a frozen sensor is
a hand-built zero-order hold of that state from the fault's time; a
surface stuck "where it was" is the surface stuck at the angle a healthy
run has there; a small sensor bias offsets the baseline loop's V and h by
the dc gain of its linearisation (and the NDOBC tracks the *measured*
output); the batch engine gives simulate()'s runs bit for bit for every
kind; no fault (or one beyond the horizon) is the paper's run bit for bit;
the sampled loop runs every kind, a hold between samples keeping the held
command of that sample.
"""

from __future__ import annotations

import warnings

import control as ct
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

import ahvctl
from ahvctl import (
    ActuatorLimits,
    EnvelopeError,
    Fault,
    FAULT_KINDS,
    LoopSpec,
    SensorLag,
    SensorNoise,
    SimulationError,
)
from ahvctl.analysis.linear import linearize_scaled
from ahvctl.blocks.observer import remark3_initial_state
from ahvctl.constants import (
    COMMAND_NAMES,
    DEFAULT_COMMAND,
    DISTURBANCE_NAMES,
    JUMP_SHIFT,
    STATE_NAMES,
    W_HAT,
)
from ahvctl.sim.loop import loop_blocks, renamed
from ahvctl.sim.prepare import rk4_switches
from ahvctl.tools.solvers import RK4

#: Typical excursion of each plant state (V, gamma, h, alpha, q, beta,
#: beta_dot): differences are compared in these units.
SCALE = np.array([100.0, 0.01, 1000.0, 0.01, 0.01, 0.1, 0.1])
LOOP_INPUTS = list(COMMAND_NAMES + DISTURBANCE_NAMES)
DT = 0.01


def outputs(resp) -> dict:
    """A response's outputs by name."""
    return dict(zip(resp.output_labels, resp.outputs))


def scaled_diff(xa, xb) -> np.ndarray:
    """Largest difference of each plant state over a run, in SCALE units."""
    return (np.abs(np.asarray(xa)[:7] - np.asarray(xb)[:7])
            / SCALE[:, None]).max(axis=1)


# ---------------------------------------------------------------------------
# 1. validation and the text form
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("args, kwargs, match", [
    (("elevator-loss", 1.5), {}, r"effectiveness k = 1\.5 must lie in \[0, 1\]"),
    (("throttle-loss", -0.1), {}, r"effectiveness k = -0\.1 must lie in \[0, 1\]"),
    (("elevator-loss",), {}, "needs a value"),
    (("sensor-bias", 0.01), {}, r"needs state= \(one of V, gamma, h"),
    (("sensor-freeze",), {}, "needs state="),
    (("sensor-bias", 0.01), {"state": "mach"}, "unknown fault state 'mach'"),
    (("elevator-bias", 0.01), {"state": "h"},
     "acts on the elevator, not on a state: drop state='h'"),
    (("throttle-stuck",), {"state": "V"}, "acts on the throttle"),
    (("elevator-stuck",), {"t": 5.0, "ramp": 2.0},
     "elevator-stuck fault cannot be ramped"),
    (("throttle-stuck", 0.2), {"ramp": 1.0},
     "throttle-stuck fault cannot be ramped"),
    (("sensor-drift", 1.0), {"state": "h", "ramp": 1.0}, "cannot be ramped"),
    (("elevator-loss", 0.5), {"t": -1.0}, r"time t must be >= 0 s, got -1"),
    (("elevator-loss", 0.5), {"ramp": -1.0}, r"ramp must be >= 0 s"),
    (("elevator-loss", 0.5), {"t": float("inf")}, "time t must be finite"),
    (("elevator-loss", float("nan")), {}, "value must be finite"),
    (("elevator-loss", "0.5"), {}, "value must be a number"),
    (("sensor-freeze", 1.0), {"state": "h"}, "takes no value"),
])
def test_bad_fault_is_refused_naming_the_problem(args, kwargs, match):
    with pytest.raises(ValueError, match=match):
        Fault(*args, **kwargs)


def test_unknown_kind_lists_the_valid_kinds():
    with pytest.raises(ValueError, match="unknown fault kind 'elevator-los'"
                       ) as info:
        Fault("elevator-los", 0.5)
    assert all(kind in str(info.value) for kind in FAULT_KINDS)
    assert len(FAULT_KINDS) == 8


@pytest.mark.parametrize("text, match", [
    ("elevator-loss:abc@5", "could not convert string to float: 'abc'"),
    ("elevator-loss:0.5@x", "could not convert"),
    ("elevator-loss:0.5@5+r", "could not convert"),
    ("sensor-bias:alpha=x@5", "could not convert"),
    ("wing-loss:0.5@5", "bad fault 'wing-loss:0.5@5'"),
    ("elevator-loss:2@5", r"k = 2 must lie in \[0, 1\]"),
    ("sensor-bias:mach=1@5", "unknown fault state 'mach'"),
])
def test_bad_text_names_the_syntax(text, match):
    with pytest.raises(ValueError, match=match) as info:
        Fault.parse(text)
    if "could not convert" in match or "bad fault" in match:
        message = str(info.value)
        assert "KIND[:VALUE][@T[+RAMP]]" in message        # the syntax
        assert all(kind in message for kind in FAULT_KINDS)


def test_parse_refuses_a_non_string():
    with pytest.raises(ValueError, match=r"KIND\[:VALUE\]"):
        Fault.parse(5)


#: One fault of every kind (both forms of the stuck ones).
ONE_OF_EACH = [
    Fault("elevator-loss", 0.5, t=60.0, ramp=2.0),
    Fault("elevator-stuck", t=60.0),
    Fault("elevator-stuck", -0.0125, t=60.5),
    Fault("elevator-bias", 0.002, t=1.25),
    Fault("throttle-loss", 0.0, t=0.0),
    Fault("throttle-stuck", t=5.005),
    Fault("throttle-stuck", 0.18, t=7.0),
    Fault("sensor-bias", -25.0, t=60.0, state="h", ramp=5.0),
    Fault("sensor-drift", 1e-05, t=3.0, state="alpha"),
    Fault("sensor-freeze", t=60.0, state="beta_dot"),
]


def test_every_kind_is_covered():
    assert {f.kind for f in ONE_OF_EACH} == set(FAULT_KINDS)


@pytest.mark.parametrize("fault", ONE_OF_EACH, ids=Fault.label)
def test_label_reads_back_as_the_same_fault(fault):
    assert Fault.parse(fault.label()) == fault


def test_label_examples():
    assert Fault.parse("sensor-bias:alpha=0.01@60+5") == Fault(
        "sensor-bias", 0.01, t=60.0, state="alpha", ramp=5.0)
    assert Fault.parse("elevator-stuck@60") == Fault("elevator-stuck", t=60)
    assert Fault.parse("throttle-loss:0.5") == Fault("throttle-loss", 0.5)
    assert Fault("sensor-freeze", t=60, state="h").label() == \
        "sensor-freeze:h@60"


def _six_digits(x: float) -> float:
    """x to the 6 significant digits the label writes."""
    return float(f"{x:.6g}")


@st.composite
def faults(draw):
    kind = draw(st.sampled_from(sorted(FAULT_KINDS)))
    spec = FAULT_KINDS[kind]
    t = _six_digits(draw(st.floats(0.0, 99999.0)))
    ramp = (_six_digits(draw(st.floats(0.0, 1000.0)))
            if spec.ramp and draw(st.booleans()) else 0.0)
    if kind.endswith("-loss"):
        value = _six_digits(draw(st.floats(0.0, 1.0)))
    elif spec.value == "none" or (spec.value == "optional"
                                  and draw(st.booleans())):
        value = None
    else:
        value = _six_digits(draw(st.floats(-1e6, 1e6)))
    state = (draw(st.sampled_from(STATE_NAMES)) if spec.target == "sensor"
             else None)
    return Fault(kind, value, t=t, state=state, ramp=ramp)


@settings(max_examples=300, deadline=None, derandomize=True, database=None,
          suppress_health_check=list(HealthCheck))
@given(faults())
def test_label_round_trip_property(fault):
    """Every fault whose numbers the label writes in full (6 significant
    digits, times below 1e6 s) reads back as itself."""
    assert Fault.parse(fault.label()) == fault


def test_label_keeps_every_digit():
    """The label writes a number with every digit it needs (a %g label
    would read back as k = 0.123457, another fault)."""
    f = Fault("elevator-loss", 0.123456789, t=60.0)
    assert f.label() == "elevator-loss:0.123456789@60"
    assert Fault.parse(f.label()) == f


def test_label_of_a_large_time_reads_back():
    """An exponent's sign is not a ramp: t = 1e6 s reads back as itself,
    with and without a ramp after it."""
    for f in (Fault("elevator-loss", 0.5, t=1e6),
              Fault("sensor-bias", 1e-7, t=2.5e6, state="h", ramp=1e6)):
        assert Fault.parse(f.label()) == f


# ---------------------------------------------------------------------------
# 2. RK4 stops on y' = 1 (RK4 integrates it exactly)
# ---------------------------------------------------------------------------
def one(t, y):
    return np.ones_like(y)


def test_rk4_stop_ends_the_step_and_resets():
    calls = []

    def reset(t, y):
        calls.append((t, y.copy()))
        return y + 10.0

    sol = solve_ivp(one, (0.0, 1.0), [0.0], method=RK4, dt=0.1,
                    stops=[(0.55, reset)])
    assert sol.success
    # the grid t0 + k dt (by multiplication), one extra step end at 0.55
    grid = [k * 0.1 for k in range(11)]
    assert sol.t.tolist() == grid[:6] + [0.55] + grid[6:]
    # the reset saw the state at 0.55 exactly, once
    assert len(calls) == 1 and calls[0][0] == 0.55
    assert calls[0][1] == pytest.approx([0.55], abs=1e-15)
    # y = t before, t + 10 from the stop on (the recorded state at 0.55 is
    # the one after the reset)
    expected = np.where(sol.t < 0.55, sol.t, sol.t + 10.0)
    np.testing.assert_allclose(sol.y[0], expected, rtol=0, atol=1e-13)
    assert sol.nfev == 4 * 11                      # 11 steps of 4 stages


def test_rk4_stop_with_t_eval_and_on_the_grid():
    sol = solve_ivp(one, (0.0, 1.0), [0.0], method=RK4, dt=0.1,
                    stops=[(0.55, lambda t, y: 2.0 * y)],
                    t_eval=[0.5, 0.525, 0.55, 0.575, 1.0])
    np.testing.assert_allclose(sol.y[0], [0.5, 0.525, 1.1, 1.125, 1.55],
                               rtol=0, atol=1e-13)
    # a stop on a grid point adds no step; two stops at one time act in
    # the order given; a stop beyond t_bound is not applied
    sol = solve_ivp(one, (0.0, 1.0), [0.0], method=RK4, dt=0.1,
                    stops=[(0.5, lambda t, y: 2.0 * y),
                           (0.5, lambda t, y: y + 1.0),
                           (3.0, lambda t, y: 0.0 * y)])
    assert sol.t.tolist() == [k * 0.1 for k in range(11)]
    np.testing.assert_allclose(sol.y[0, -1], 2.0 + 0.5, rtol=0, atol=1e-13)


def test_rk4_stop_at_t0_resets_the_initial_state():
    seen = []

    def reset(t, y):
        seen.append(t)
        return y + 5.0

    sol = solve_ivp(one, (0.0, 1.0), [0.0], method=RK4, dt=0.1,
                    stops=[(0.0, reset)], t_eval=[0.0, 0.5, 1.0])
    assert seen == [0.0]
    np.testing.assert_allclose(sol.y[0], [5.0, 5.5, 6.0], rtol=0, atol=1e-13)
    assert sol.nfev == 40                          # no extra step


# ---------------------------------------------------------------------------
# hand-built loops (python-control's own interconnect and RK4, as
# ahvctl.simulate calls them)
# ---------------------------------------------------------------------------
def run_by_hand(blocks, t_final, jumps=()):
    """ct.input_output_response of ct.interconnect(blocks) from the nominal
    trim (observer per Remark 3), the default command, RK4 dt = 0.01 split
    at the thrust switch and at ``jumps``."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")     # unused observer outputs
        loop = ct.interconnect(blocks, inputs=LOOP_INPUTS,
                               outputs=list(STATE_NAMES))
    T = np.linspace(0.0, t_final, int(round(t_final / DT)) + 1)
    U = np.zeros((len(LOOP_INPUTS), len(T)))
    U[0], U[1] = DEFAULT_COMMAND
    X0 = remark3_initial_state(ahvctl.trim().x, list(loop.state_labels))
    return ct.input_output_response(
        loop, T, U, X0, solve_ivp_method=RK4, t_eval=T,
        solve_ivp_kwargs=dict(dt=DT, switches=rk4_switches(
            loop.state_labels, list(jumps))))


def gain_loop(signal, gain):
    """Fig. 1 (NDOBC) with ``gain(t) * signal`` reaching the plant; the
    observer reads the signal itself."""
    plant, ndo, law = loop_blocks(LoopSpec()).continuous
    plant = renamed(plant, inputs={signal: signal + "_g"})
    g = ct.nlsys(None, lambda t, x, u, p: gain(t) * u, inputs=[signal],
                 outputs=[signal + "_g"], name="gain")
    return [plant, ndo, law, g]


# ---------------------------------------------------------------------------
# 3. effectiveness loss = a gain k on the plant's input
# ---------------------------------------------------------------------------
#: Measured scaled differences (static gain from t = 0 against the fault at
#: t = 0, acting from 1e-5 s), per state V ... beta_dot, 8 s:
#:   elevator k=0.5: 3.4e-4 5.9e-4 2.3e-4 1.1e-2 1.6e-2 1.3e-2 3.2e-2
#:   throttle k=0.7: 2.7e-4 1.2e-5 3.9e-6 2.9e-4 2.5e-4 6.0e-3 1.5e-2
#: (the finite-time NDO amplifies the 1e-5 s onset and the split first
#: step); the tolerances are 10x these, and k + 0.05 exceeds them (by 2x
#: to 12x in the worst-matched state).
LOSS_CASES = {
    "elevator": ("delta_e", 0.5, [3.4e-3, 5.9e-3, 2.3e-3, 0.11, 0.16, 0.13,
                                  0.32]),
    "throttle": ("beta_c", 0.7, [2.7e-3, 1.2e-4, 4e-5, 2.9e-3, 2.5e-3, 0.06,
                                 0.15]),
}


@pytest.mark.parametrize("surface", list(LOSS_CASES))
def test_loss_is_a_gain_from_its_onset_bit_for_bit(surface):
    """A gain that drops to k at t + JUMP_SHIFT (the documented onset, an
    RK4 switch there) is the fault, bit for bit."""
    signal, k, _ = LOSS_CASES[surface]
    on = 5.0 + JUMP_SHIFT
    hand = run_by_hand(gain_loop(signal, lambda t: k if t > on else 1.0),
                       8.0, jumps=[on])
    r = ahvctl.simulate("ndobc", t_final=8.0,
                        faults=[Fault(f"{surface}-loss", k, t=5.0)])
    assert np.array_equal(hand.states[:7], r.states[:7]), \
        scaled_diff(hand.states, r.states)
    o = outputs(r)
    eff = {"delta_e": "delta_e_eff", "beta_c": "beta_c_eff"}[signal]
    assert np.array_equal(o[eff][501:], k * o[signal][501:])
    assert np.array_equal(o[eff][:501], o[signal][:501])


@pytest.mark.parametrize("surface", list(LOSS_CASES))
def test_loss_from_the_start_is_a_static_gain(surface):
    signal, k, tol = LOSS_CASES[surface]
    r = ahvctl.simulate("ndobc", t_final=8.0,
                        faults=[Fault(f"{surface}-loss", k, t=0.0)])
    hand = run_by_hand(gain_loop(signal, lambda t: k), 8.0)
    diff = scaled_diff(hand.states, r.states)
    assert np.all(diff <= np.array(tol)), diff
    wrong = run_by_hand(gain_loop(signal, lambda t: k + 0.05), 8.0)
    assert np.any(scaled_diff(wrong.states, r.states) > np.array(tol))


# ---------------------------------------------------------------------------
# 4. a frozen sensor = a zero-order hold of the state from the fault's time
# ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def healthy10():
    """The paper's NDOBC run, 10 s."""
    return ahvctl.simulate("ndobc", t_final=10.0)


@pytest.mark.parametrize("state", ["h", "alpha"])
def test_frozen_sensor_is_a_zero_order_hold(healthy10, state):
    """Controller and NDO read ``state`` through a hold that gives x for
    t <= 5 and the healthy run's x(5) after: the fault's plant states bit
    for bit (measured: identical)."""
    j = STATE_NAMES.index(state)
    assert healthy10.time[500] == 5.0
    held = healthy10.states[j, 500]
    plant, ndo, law = loop_blocks(LoopSpec()).continuous
    reads = {state: state + "_read"}
    ndo, law = renamed(ndo, inputs=reads), renamed(law, inputs=reads)

    def out(t, x, u, params):       # the plant's outputs and the reading
        return np.append(x, x[j] if t <= 5.0 else held)
    # the reading is an output of the plant block itself: python-control's
    # iterating interconnect then never shows the controller a zero state
    sensed = ct.nlsys(plant.updfcn, out, states=list(STATE_NAMES),
                      inputs=list(plant.input_labels),
                      outputs=list(STATE_NAMES) + [state + "_read"],
                      params=plant.params, name="plant")
    hand = run_by_hand([sensed, ndo, law], 10.0)
    r = ahvctl.simulate("ndobc", t_final=10.0,
                        faults=[Fault("sensor-freeze", t=5.0, state=state)])
    assert np.array_equal(hand.states[:7], r.states[:7]), \
        scaled_diff(hand.states, r.states)
    assert np.array_equal(r.states[:7, :501], healthy10.states[:7, :501])
    assert scaled_diff(r.states, healthy10.states).max() > 1.0  # it matters


# ---------------------------------------------------------------------------
# 5. stuck where it was = stuck at that angle
# ---------------------------------------------------------------------------
def test_stuck_where_it_was_is_stuck_at_that_angle():
    healthy = ahvctl.simulate("ndobc", t_final=8.0)
    de5 = outputs(healthy)["delta_e"][500]          # delta_e at t = 5 s
    a = ahvctl.simulate("ndobc", t_final=8.0,
                        faults=[Fault("elevator-stuck", t=5.0)])
    b = ahvctl.simulate("ndobc", t_final=8.0,
                        faults=[Fault("elevator-stuck", de5, t=5.0)])
    for r in (a, b):
        o = outputs(r)
        assert np.all(o["delta_e_eff"][501:] == de5)
        assert np.array_equal(o["delta_e_eff"][:501], o["delta_e"][:501])
        assert np.array_equal(r.states[:7, :501], healthy.states[:7, :501])
        assert np.ptp(o["delta_e"][501:]) > 1e-3    # the command moves on
    # measured: 1.6e-9 at most (the angle's 1e-5 s onset)
    assert scaled_diff(a.states, b.states).max() < 2e-8
    c = ahvctl.simulate("ndobc", t_final=8.0,
                        faults=[Fault("elevator-stuck", de5 + 1e-3, t=5.0)])
    assert scaled_diff(a.states, c.states).max() > 0.1    # measured 3.7


def test_stuck_elevator_leaves_the_envelope_in_both_engines():
    """NDOBC with the elevator stuck at 5 s leaves the envelope (alpha)
    at 8.635 s: simulate() raises, the batch engine reports it, at the
    same time with the same message."""
    fault = Fault("elevator-stuck", t=5.0)
    with pytest.raises(EnvelopeError, match="alpha") as info:
        ahvctl.simulate("ndobc", t_final=10.0, faults=[fault])
    assert 8.5 < info.value.t < 8.8
    b = ahvctl.simulate_batch("nominal", LoopSpec(faults=(fault,)),
                              np.zeros((1, 7)), t_final=10.0)
    assert b.status[0] == "envelope"
    assert abs(b.t_fail[0] - info.value.t) < 1e-9
    assert b.messages[0] == str(info.value)


# ---------------------------------------------------------------------------
# 6. a sensor bias: the dc gain of the linearised baseline loop
# ---------------------------------------------------------------------------
def biased_baseline_loop():
    """Plant + baseline NDI reading alpha + b_alpha and h + b_h (two extra
    inputs), built here."""
    plant, law = loop_blocks(LoopSpec(controller="baseline")).continuous
    law = renamed(law, inputs={s: s + "_read" for s in STATE_NAMES})
    ia, ih = STATE_NAMES.index("alpha"), STATE_NAMES.index("h")

    def out(t, x, u, params):
        read = np.array(x, dtype=float)
        read[ia] += u[8]
        read[ih] += u[9]
        return np.concatenate([x, read])
    biased = ct.nlsys(plant.updfcn, out, states=list(STATE_NAMES),
                      inputs=list(plant.input_labels) + ["b_alpha", "b_h"],
                      outputs=list(STATE_NAMES)
                      + [s + "_read" for s in STATE_NAMES],
                      params=plant.params, name="plant")
    return ct.interconnect([biased, law], inputs=LOOP_INPUTS
                           + ["b_alpha", "b_h"], outputs=list(STATE_NAMES))


@pytest.fixture(scope="module")
def bias_gain():
    """dc gain {(biased state, output): gain} of the baseline loop
    linearised at its equilibrium for the default command (the trim at
    V, h = 15180 ft/s, 112000 ft)."""
    loop = biased_baseline_loop()
    tp = ahvctl.trim(*DEFAULT_COMMAND)
    ueq = np.r_[DEFAULT_COMMAND, np.zeros(8)]
    assert np.abs(loop.dynamics(0.0, tp.x, ueq)).max() < 1e-12  # equilibrium
    lin = linearize_scaled(loop, tp.x, ueq,
                           input_scale=np.r_[100.0, 1000.0, np.ones(6),
                                             1e-3, 10.0])
    assert np.linalg.eigvals(lin.A).real.max() < -0.39     # slowest: -0.4
    G = ct.dcgain(lin)
    iV, ih = STATE_NAMES.index("V"), STATE_NAMES.index("h")
    return {("alpha", "V"): G[iV, 8], ("alpha", "h"): G[ih, 8],
            ("h", "V"): G[iV, 9], ("h", "h"): G[ih, 9]}


#: The biases (small: the linear regime).
BIAS = {"alpha": 1e-4, "h": 10.0}


def end_offsets(controller, state, b, t_final, reference):
    """(dV, dh) at the end of a run with a bias b on ``state`` from t = 0,
    against ``reference`` (the same run without it)."""
    r = ahvctl.simulate(controller, t_final=t_final,
                        faults=[Fault("sensor-bias", b, t=0.0, state=state)])
    d = r.states[:7, -1] - reference.states[:7, -1]
    return d[0], d[2]


def test_bias_offsets_are_the_dc_gain_40s(bias_gain):
    """40 s (the slowest pole is -0.4 /s): measured relative errors against
    G b: alpha bias 5.5e-4 (V), 3.6e-4 (h); h bias 4e-6 (h), and V moves
    by 5e-6 ft/s (G: 2e-7)."""
    ref = ahvctl.simulate("baseline", t_final=40.0)
    dV, dh = end_offsets("baseline", "alpha", BIAS["alpha"], 40.0, ref)
    assert dV == pytest.approx(bias_gain["alpha", "V"] * BIAS["alpha"],
                               rel=1e-2)
    assert dh == pytest.approx(bias_gain["alpha", "h"] * BIAS["alpha"],
                               rel=5e-3)
    dV, dh = end_offsets("baseline", "h", BIAS["h"], 40.0, ref)
    assert dh == pytest.approx(bias_gain["h", "h"] * BIAS["h"], rel=1e-4)
    assert abs(dV) < 5e-5


@pytest.mark.slow
def test_bias_offsets_are_the_dc_gain_settled(bias_gain):
    """60 s, settled: the odd part (run(+b) - run(-b)) / 2 removes the
    quadratic term (0.17 % in V for the alpha bias) and is G b to 1.4e-6
    relative (measured; h bias: 3.4e-7)."""
    for state in ("alpha", "h"):
        b = BIAS[state]
        runs = [ahvctl.simulate("baseline", t_final=60.0, faults=[
            Fault("sensor-bias", s * b, t=0.0, state=state)])
            for s in (1.0, -1.0)]
        odd = (runs[0].states[:7, -1] - runs[1].states[:7, -1]) / 2
        assert odd[2] == pytest.approx(bias_gain[state, "h"] * b, rel=2e-5)
        if state == "alpha":
            assert odd[0] == pytest.approx(bias_gain[state, "V"] * b,
                                           rel=2e-5)
        else:                  # G = -2.4e-7 ft/s per ft: V does not move
            assert abs(odd[0] - bias_gain[state, "V"] * b) < 1e-7


def test_ndobc_tracks_the_measured_output(bias_gain):
    """The NDO gives offset-free tracking of the measured V and h: a bias b
    on h leaves the true h at -b (measured -10.0225 ft for b = 10 ft, the
    residual a steady w_hat3 of -0.0019 ft/s that shrinks with dt: the
    discretised sign terms), and an alpha bias leaves V and h nearly
    unmoved (measured dV = -7.1e-4 ft/s, dh = 0.068 ft at 40 s, the same
    at 60 s), where the baseline moves them by its dc gain (0.044 ft/s,
    -1.7 ft)."""
    ref = ahvctl.simulate("ndobc", t_final=40.0)
    dV, dh = end_offsets("ndobc", "h", BIAS["h"], 40.0, ref)
    assert abs(dh + BIAS["h"]) < 0.25
    assert abs(dV) < 0.03
    dV, dh = end_offsets("ndobc", "alpha", BIAS["alpha"], 40.0, ref)
    tol_V, tol_h = 5e-3, 0.3
    assert abs(dV) < tol_V and abs(dh) < tol_h
    # the tolerances separate it from the baseline's offsets
    assert abs(bias_gain["alpha", "V"] * BIAS["alpha"]) > 5 * tol_V
    assert abs(bias_gain["alpha", "h"] * BIAS["alpha"]) > 5 * tol_h


# ---------------------------------------------------------------------------
# 7. the batch engine = simulate(), bit for bit, every kind
# ---------------------------------------------------------------------------
#: Faults at 3 s for 6-s runs (with a stuck elevator NDOBC leaves the
#: envelope after 6.1 s).
KINDS = [
    Fault("elevator-loss", 0.5, t=3.0),
    Fault("elevator-loss", 0.3, t=3.0, ramp=1.5),
    Fault("elevator-stuck", t=3.0),
    Fault("elevator-stuck", -0.007, t=3.0),
    Fault("elevator-bias", 0.002, t=3.0, ramp=1.0),
    Fault("throttle-loss", 0.7, t=3.0),
    Fault("throttle-stuck", t=3.005),
    Fault("throttle-stuck", 0.18, t=3.0),
    Fault("sensor-bias", 5.0, t=3.0, state="h"),
    Fault("sensor-drift", 0.5, t=3.0, state="h"),
    Fault("sensor-freeze", t=3.0, state="alpha"),
]
CONFIGS = {
    "ideal": {},
    "limits": {"actuators": ActuatorLimits()},
    "noise+lag": {"sensors": SensorNoise(seed=3, std={"h": 1.0, "V": 0.5}),
                  "sensor_lag": SensorLag()},
}
COMPARED = list(STATE_NAMES) + ["delta_e", "beta_c", "delta_e_eff",
                                "beta_c_eff"] + list(W_HAT)


def grid_index(t: float) -> int:
    """The last grid point at or before t."""
    return int(np.floor(t / DT + 1e-9))


def check_profile(fault, time, o, smooth=True):
    """What the plant receives against the fault's profile (module
    docstring of ahvctl.blocks.faults), computed here (``smooth``: the
    signal is monotone between two grid points, so a hold between them
    lies between their values)."""
    if fault.target == "sensor":
        assert "delta_e_eff" not in o and "beta_c_eff" not in o
        return
    u = o["delta_e" if fault.target == "elevator" else "beta_c"]
    eff = o["delta_e_eff" if fault.target == "elevator" else "beta_c_eff"]
    after = time > fault.t
    assert np.array_equal(eff[~after], u[~after])
    s = np.clip((time - fault.t) / fault.ramp, 0, 1) if fault.ramp else 1.0
    if fault.kind.endswith("-loss"):
        want = u * (1.0 + (fault.value - 1.0) * s)
    elif fault.kind.endswith("-bias"):
        want = u + fault.value * s
    elif fault.value is not None:                   # stuck at a value
        want = np.full_like(u, fault.value)
    else:                                           # stuck where it was
        first = np.argmax(after)
        want = np.full_like(u, eff[first])
        k = grid_index(fault.t)
        if abs(k * DT - fault.t) < 1e-12:           # on the grid: u there
            assert eff[first] == u[k]
        elif smooth:                                # between two points
            assert min(u[k], u[k + 1]) <= eff[first] <= max(u[k], u[k + 1])
    np.testing.assert_allclose(eff[after], want[after] if np.ndim(want)
                               else want, rtol=1e-13, atol=1e-16)
    assert not np.array_equal(eff, u)


@pytest.mark.parametrize("config", list(CONFIGS))
@pytest.mark.parametrize("fault", KINDS, ids=Fault.label)
def test_batch_equals_simulate_for_every_kind(fault, config):
    spec = LoopSpec(faults=(fault,), **CONFIGS[config])
    b = ahvctl.simulate_batch("nominal", spec, np.zeros((1, 7)), t_final=6.0)
    try:
        r = ahvctl.run_scenario("nominal", spec, t_final=6.0,
                                perturbations=np.zeros(7))
    except SimulationError as exc:
        assert b.status[0] != "ok"
        assert b.t_fail[0] == exc.t and b.messages[0] == str(exc)
        return
    assert b.status[0] == "ok", b.messages[0]
    ob, os_ = outputs(b.response(0)), outputs(r)
    names = [n for n in COMPARED if n in os_]
    assert set(names) == {n for n in COMPARED if n in ob}
    assert ("delta_e_eff" in names) == (fault.target != "sensor")
    bad = [n for n in names if not np.array_equal(ob[n], os_[n])]
    assert not bad
    assert np.array_equal(b.loop_states[0], np.asarray(r.states).T)
    check_profile(fault, r.time, os_, smooth="sensors" not in CONFIGS[config])


def test_faults_on_one_signal_act_in_order_and_a_hold_at_t0():
    """A hold keeps the value the faults before it leave (0.5 delta_e(4)),
    a later bias adds to it; a hold at t = 0 is set at the initial state
    (an RK4 stop at t0); both engines agree."""
    spec = LoopSpec(faults=(Fault("elevator-loss", 0.5, t=2.0),
                            Fault("elevator-stuck", t=4.0),
                            Fault("elevator-bias", 0.001, t=5.0),
                            Fault("throttle-stuck", t=0.0)))
    r = ahvctl.simulate(spec, t_final=6.0)
    o = outputs(r)
    de, eff = o["delta_e"], o["delta_e_eff"]
    assert np.array_equal(eff[201:401], 0.5 * de[201:401])
    assert np.all(eff[401:501] == 0.5 * de[400])
    assert np.all(eff[501:] == 0.5 * de[400] + 0.001)
    assert np.all(o["beta_c_eff"][1:] == o["beta_c"][0])
    hold = [k for k, lb in enumerate(r.state_labels) if "hold" in lb]
    assert len(hold) == 2
    assert r.states[hold[1], 0] == o["beta_c"][0]    # set at t0
    b = ahvctl.simulate_batch("nominal", spec, np.zeros((1, 7)), t_final=6.0)
    assert b.status[0] == "ok"
    assert np.array_equal(b.loop_states[0], np.asarray(r.states).T)
    ob = outputs(b.response(0))
    assert all(np.array_equal(ob[n], o[n]) for n in COMPARED)


# ---------------------------------------------------------------------------
# 8. no fault: the paper's run, bit for bit
# ---------------------------------------------------------------------------
HEAD = list(STATE_NAMES) + ["delta_e", "beta_c", "delta_e_cmd",
                            "beta_c_cmd"] + list(W_HAT)


def assert_same_run(r, ref):
    o, oref = outputs(r), outputs(ref)
    assert np.array_equal(r.time, ref.time)
    for n in HEAD:
        assert np.array_equal(o[n], oref[n]), n
    labels = list(r.state_labels)           # a fault block adds states
    for k, label in enumerate(ref.state_labels):
        assert np.array_equal(r.states[labels.index(label)], ref.states[k])


@pytest.mark.parametrize("faults", [
    [], (),
    [Fault("elevator-loss", 0.5, t=9.0)],
    [Fault("elevator-stuck", t=8.0)],            # a hold at t_final
    [Fault("throttle-stuck", 0.1, t=7.999995)],  # onset after t_final
    [Fault("sensor-freeze", t=20.0, state="h"),
     Fault("sensor-drift", 1.0, t=8.0, state="V")],
], ids=["list", "tuple", "loss@9", "stuck@8", "stuck-onset-after",
        "sensors-later"])
def test_no_fault_in_the_horizon_is_the_paper_run(faults):
    ref = ahvctl.simulate(t_final=8.0)
    assert_same_run(ahvctl.simulate(t_final=8.0, faults=faults), ref)


def test_no_fault_defaults_of_the_spec_and_the_other_engines():
    assert LoopSpec(faults=[]) == LoopSpec()
    assert "faults" not in LoopSpec().parts()
    ref = ahvctl.simulate(t_final=4.0, sample_time=DT)
    r = ahvctl.simulate(t_final=4.0, sample_time=DT,
                        faults=[Fault("elevator-stuck", t=5.0)])
    assert_same_run(r, ref)
    b0 = ahvctl.simulate_batch("nominal", LoopSpec(), np.zeros((1, 7)),
                               t_final=4.0)
    b1 = ahvctl.simulate_batch(
        "nominal", LoopSpec(faults=(Fault("elevator-loss", 0.5, t=4.0),)),
        np.zeros((1, 7)), t_final=4.0)
    assert np.array_equal(b0.states, b1.states)
    assert np.array_equal(b0.inputs, b1.inputs)


@pytest.mark.slow
def test_no_fault_is_the_paper_run_150s():
    ref = ahvctl.simulate()
    assert_same_run(ahvctl.simulate(faults=[]), ref)
    assert_same_run(ahvctl.simulate(faults=[Fault("elevator-stuck",
                                                  t=150.0)]), ref)


# ---------------------------------------------------------------------------
# 9. the sampled-data loop
# ---------------------------------------------------------------------------
#: The faults of KINDS 2 s later (at 5 s and 5.005 s) in 8-s runs.
SAMPLED_KINDS = [Fault(f.kind, f.value, t=f.t + 2.0, state=f.state,
                       ramp=f.ramp) for f in KINDS]


@pytest.fixture(scope="module")
def healthy_sampled():
    return ahvctl.simulate("ndobc", t_final=8.0, sample_time=DT)


@pytest.mark.parametrize("fault", SAMPLED_KINDS, ids=Fault.label)
def test_sampled_loop_runs_every_kind(healthy_sampled, fault):
    r = ahvctl.simulate("ndobc", t_final=8.0, sample_time=DT,
                        faults=[fault])
    k = grid_index(fault.t)
    assert np.array_equal(r.states[:7, :k + 1],
                          healthy_sampled.states[:7, :k + 1])
    assert scaled_diff(r.states, healthy_sampled.states).max() > 1e-6
    check_profile(fault, r.time, outputs(r))


def test_sampled_stuck_between_samples_holds_that_samples_command(
        healthy_sampled):
    """Stuck at 5.005 s: over [5.00, 5.01) the engine receives the command
    computed at the 5.00 s sample, which it then keeps."""
    r = ahvctl.simulate("ndobc", t_final=8.0, sample_time=DT,
                        faults=[Fault("throttle-stuck", t=5.005)])
    o, oh = outputs(r), outputs(healthy_sampled)
    held = oh["beta_c"][500]                       # the 5.00 s sample's
    assert o["beta_c"][500] == held
    assert np.all(o["beta_c_eff"][501:] == held)
    assert oh["beta_c"][501] != held               # the command moves on
    assert not np.array_equal(o["beta_c"][501:], o["beta_c_eff"][501:])


@pytest.mark.parametrize("kind, signal", [("elevator-stuck", "delta_e"),
                                          ("throttle-stuck", "beta_c")])
def test_sampled_stuck_at_a_sample_holds_that_samples_command(
        healthy_sampled, kind, signal):
    """Stuck at 5.00 s, a sample instant: the outputs at 5.00 s show the
    command of that sample reaching the plant (the hold is right-continuous,
    [t_k, t_k+1)); stuck where it was, the surface keeps it, as the
    continuous loop does and as a stuck-at-that-value fault does.
    Measured: eff[500] = u[500] = -0.0073576 (5.00 s sample), eff[501:] =
    -0.0074382 = u[499] (the 4.99 s sample's)."""
    r = ahvctl.simulate("ndobc", t_final=8.0, sample_time=DT,
                        faults=[Fault(kind, t=5.0)])
    o = outputs(r)
    held = outputs(healthy_sampled)[signal][500]
    assert o[f"{signal}_eff"][500] == held           # passes
    assert np.all(o[f"{signal}_eff"][501:] == held)  # fails: u[499]


@pytest.mark.parametrize("t_fault", [5.0, 5.005])
def test_sampled_freeze_keeps_the_reading(t_fault):
    spec = LoopSpec(faults=(Fault("sensor-freeze", t=t_fault, state="h"),),
                    sample_time=DT)
    r = ahvctl.simulate(spec, t_final=8.0)
    cont = ahvctl.sampled_loop(spec).continuous     # what it reads
    o = outputs(r)
    k = list(cont.output_labels).index("h_meas")
    reading = np.array([cont.output(t, r.states[:cont.nstates, j], np.r_[
        o["delta_e"][j], o["beta_c"][j], np.zeros(6)])[k]
        for j, t in enumerate(r.time)])
    h = o["h"]
    after = r.time > t_fault
    assert np.array_equal(reading[~after], h[~after])
    assert np.all(reading[after] == reading[after][0])
    if t_fault == 5.0:
        assert reading[after][0] == h[500]
    else:                                  # h at 5.005, between two points
        assert h[500] < reading[after][0] < h[501]
    assert np.ptp(h[after]) > 10.0         # the true altitude moves on
