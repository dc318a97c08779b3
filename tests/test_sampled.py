"""The sampled-data loop: discrete observer and controller, zero-order hold.

Independent facts:
- the implicit discretisation on one channel, against the steady errors
  derived by hand for a disturbance with constant w'' = J (docs/digital.md,
  ahvctl/sim/sampled.py): xbar_hat exact, w_hat - w = -J Ts^2/3, w_dot_hat - w'
  = -J Ts; exact on constant and ramp disturbances; on a sinusoid the error
  scales as |w''| Ts^2 / 3 and |w''| Ts (Levant's asymptotic accuracy);
- the discrete blocks run under python-control's own discrete
  ``input_output_response``: on a constant lumped disturbance the implicit
  estimate is exact to rounding, the explicit (forward Euler) one chatters;
- a computation delay shifts the law by exactly one sample;
- as Ts -> 0 the sampled loop approaches the continuous loop, the gap
  shrinking like Ts (zero-order hold).
"""

from __future__ import annotations

from math import sqrt

import control as ct
import numpy as np
import pytest

from ahvctl.blocks.observer import remark3_initial_state
from ahvctl.cli import main
from ahvctl.constants import NDO_L, NDO_LAMBDA, NDO_STATES, W_HAT
from ahvctl.sim.sampled import (
    check_sample_time,
    discrete_controller_system,
    discrete_observer_system,
    implicit_ndo_estimates,
    implicit_ndo_step,
    known_part,
    sampled_loop,
    simulate_sampled,
)
from ahvctl.sim.scenarios import run_scenario
from ahvctl.sim.spec import LoopSpec
from ahvctl.sim.simulate import simulate
from ahvctl.studies.sweep import run_sweep


def _gains(L, lam=NDO_LAMBDA):
    k0, k1, k2 = lam[0] * L ** (1 / 3), lam[1] * sqrt(L), lam[2] * L
    return k0, k1 * sqrt(k0), k2


def _differentiate(w, w_dot, xbar, Ts, L, t_final):
    """Run the implicit step on xbar(t) (F = 0, so w = xbar') from the
    Remark-3 start; errors of (xbar_hat, w_hat, w_dot_hat) per sample."""
    k0, c1, k2 = _gains(L)
    t = np.arange(round(t_final / Ts) + 1) * Ts
    z = (xbar(0.0), 0.0, 0.0)
    err = np.zeros((len(t), 3))
    for k in range(1, len(t)):
        z = implicit_ndo_step(*z, 0.0, xbar(t[k]), Ts, k0, c1, k2)
        est = implicit_ndo_estimates(*z, Ts)
        err[k] = (est[0] - xbar(t[k]), est[1] - w(t[k]), est[2] - w_dot(t[k]))
    return t, err


@pytest.mark.parametrize("J", [0.0, 0.5, -0.5])
@pytest.mark.parametrize("Ts", [0.01, 0.02])
def test_implicit_step_on_a_parabolic_disturbance(J, Ts):
    """w = 2 - 0.7 t + J t^2/2 (|J| <= L/2): after a finite time the errors
    are the hand-derived constants; exact (to rounding) for J = 0."""
    w0, w1 = 2.0, -0.7
    t, err = _differentiate(lambda t: w0 + w1 * t + J * t * t / 2,
                            lambda t: w1 + J * t,
                            lambda t: 5 + w0 * t + w1 * t * t / 2 + J * t ** 3 / 6,
                            Ts, 1.0, 8.0)
    settled = t >= 6.0          # converged after < 5 s here (finite time)
    assert np.abs(err[settled, 0]).max() < 1e-12
    np.testing.assert_allclose(err[settled, 1], -J * Ts ** 2 / 3, atol=2e-11)
    np.testing.assert_allclose(err[settled, 2], -J * Ts, atol=2e-9)
    # and it did start far off: the errors at the start are O(1)
    assert np.abs(err[1:10, 1]).max() > 0.1


def test_implicit_step_on_a_sinusoid_has_levants_accuracy():
    """w = sin t with L = 2 max|w''|: after convergence |w_hat - w| ~
    |w''| Ts^2 / 3 and |w_dot_hat - w'| ~ |w''| Ts, so halving Ts divides
    them by 4 and 2."""
    errs = {}
    for Ts in (0.02, 0.01):
        t, err = _differentiate(np.sin, np.cos, lambda t: 3 - np.cos(t),
                                Ts, 2.0, 14.0)
        late = t >= 8.0
        errs[Ts] = np.abs(err[late]).max(axis=0)
        assert errs[Ts][0] < 1e-12
        assert errs[Ts][1] <= 0.34 * Ts ** 2
        assert errs[Ts][2] <= 1.01 * Ts
        assert errs[Ts][1] >= 0.3 * Ts ** 2     # the bound is the error
    assert errs[0.02][1] / errs[0.01][1] == pytest.approx(4.0, rel=0.01)
    assert errs[0.02][2] / errs[0.01][2] == pytest.approx(2.0, rel=0.01)


def test_cubic_root_is_the_root():
    from ahvctl.blocks.discrete import _cubic_root
    rng = np.random.default_rng(3)
    for a, b, E in rng.uniform(0, 5, (200, 3)) ** 4:
        r = _cubic_root(a, b, E + 1e-30)
        assert r > 0
        assert abs(((r + a) * r + b) * r - E) <= 1e-12 * max(E, 1e-30) + 1e-300


def _constant_disturbance_run(method, nominal_trim, n=600, Ts=0.01):
    """The discrete NDO under python-control's discrete simulation, fed a
    constant off-trim state and input: the lumped disturbance is then the
    constant w = -F(x, u) (xbar' = 0 = F + w)."""
    ndo = discrete_observer_system(method, Ts)
    x = nominal_trim.x + np.array([20.0, 1e-3, 0.0, 2e-3, 1e-3, 0.0, 0.0])
    u = nominal_trim.u + np.array([0.01, 0.05])
    w = -np.array(known_part(list(x), list(u)))
    T = np.arange(n) * Ts
    U = np.repeat(np.concatenate([x, u])[:, None], n, axis=1)
    resp = ct.input_output_response(
        ndo, T, U, remark3_initial_state(x, ndo.state_labels))
    w_hat = np.vstack([resp.outputs[n_] for n_ in W_HAT])
    return w, w_hat


def test_implicit_observer_is_exact_on_a_constant_disturbance(nominal_trim):
    w, w_hat = _constant_disturbance_run("implicit", nominal_trim)
    late = w_hat[:, -100:]
    assert np.abs(w).min() > 1e-5          # a real disturbance in each channel
    scale = np.abs(w)[:, None] + 1e-12
    # exact to rounding; the h channel's xbar is 1.1e5 ft, so rounding of
    # xbar differences divided by Ts sets the floor there
    err = np.abs(late - w[:, None])
    assert np.all(err <= 1e-9 * scale + 1e-9), err.max(axis=1)
    assert np.all(np.ptp(late, axis=1) <= 1e-9 * scale[:, 0] + 1e-9)


def test_explicit_observer_chatters_on_the_same_disturbance(nominal_trim):
    w, w_hat = _constant_disturbance_run("explicit", nominal_trim)
    late = w_hat[:, -100:]
    # forward Euler of the sign term: z2 jumps by ~Ts k2 every sample and
    # w_hat follows with an amplitude of order Ts^2 k2
    k2 = NDO_LAMBDA[2] * np.asarray(NDO_L)
    ptp = np.ptp(late, axis=1)
    assert np.all(ptp > 0.05 * 0.01 ** 2 * k2), ptp
    wi, wi_hat = _constant_disturbance_run("implicit", nominal_trim)
    assert np.all(ptp > 1e3 * (np.ptp(wi_hat[:, -100:], axis=1) + 1e-15))


def test_implicit_block_starts_at_remark_3(nominal_trim):
    ndo = discrete_observer_system("implicit", 0.01)
    s0 = remark3_initial_state(nominal_trim.x, ndo.state_labels)
    u = np.concatenate([nominal_trim.x, nominal_trim.u])
    y0 = ndo.output(0.0, s0, u)
    expected = remark3_initial_state(nominal_trim.x)      # NDO_STATES order
    np.testing.assert_array_equal(y0, expected)
    assert list(ndo.output_labels) == list(NDO_STATES)
    assert [s0[ndo.state_labels.index(f"xbar_hat_{n}")] for n in
            ("V", "h")] == [nominal_trim.x[0], nominal_trim.x[2]]


def test_computation_delay_shifts_the_law_by_one_sample():
    kw = dict(t_final=0.05, sample_time=0.01, perturbations=-0.25)
    now = simulate_sampled("ndobc", **kw)
    late = simulate_sampled("ndobc", delay=True, **kw)
    de_now = now.outputs[now.output_labels.index("delta_e")]
    de_late = late.outputs[late.output_labels.index("delta_e")]
    from ahvctl.blocks.trim import trim
    assert de_late[0] == trim().u[0]        # held trim input at t = 0
    assert de_late[1] == de_now[0]          # the law computed at t = 0
    assert de_now[1] != de_now[0]


@pytest.mark.slow
def test_sampled_loop_approaches_the_continuous_loop():
    """The gap to the continuous loop (dt = 0.001 s, command steps of 120
    ft/s and 2000 ft) shrinks like Ts: with the continuous NDO only the
    controller's zero-order hold differs; with the implicit NDO the observer
    is discretised too, and its gap is the same to three digits (its own
    discretisation error is of higher order)."""
    T, dt = 6.0, 0.001
    ref = simulate("ndobc", t_final=T, dt=dt)
    gaps = {}
    for obs in ("continuous", "implicit"):
        for Ts in (0.004, 0.002, 0.001):
            r = simulate("ndobc", t_final=T, dt=dt, sample_time=Ts,
                         observer=obs)
            gaps[obs, Ts] = [np.abs(r.outputs[n] - ref.outputs[n]).max()
                             for n in ("V", "h")]
    for obs in ("continuous", "implicit"):
        for k in (0, 1):
            g = [gaps[obs, Ts][k] for Ts in (0.004, 0.002, 0.001)]
            assert 1.8 < g[0] / g[1] < 2.2 and 1.8 < g[1] / g[2] < 2.2, \
                (obs, k, g)
        # ft, of an 822 ft response: the hold's O(Ts) with a small constant
        assert gaps[obs, 0.001][1] < 5e-4 * np.ptp(ref.outputs["h"])


@pytest.mark.slow
def test_case2_end_error_implicit_versus_explicit():
    """Case II, Ts = 0.01 s: the implicit observer ends within 0.05 ft of
    the altitude command (the continuous loop at dt = 0.01 s: 0.61 ft) and
    its w_hat chatters less than a tenth of the explicit one's."""
    out = {}
    for obs in ("implicit", "explicit"):
        r = run_scenario("case2", "ndobc", sample_time=0.01, observer=obs)
        last = r.time >= r.time[-1] - 20
        h = r.outputs[r.output_labels.index("h")]
        w = np.vstack([r.outputs[n] for n in W_HAT])[:, last]
        out[obs] = (h[-1] - 112000.0, np.ptp(w, axis=1))
    assert abs(out["implicit"][0]) <= 0.05
    assert abs(out["explicit"][0]) > 0.2
    assert np.all(out["implicit"][1] * 10 <= out["explicit"][1])


def test_sampled_loop_with_actuators_noise_and_continuous_observer():
    from ahvctl.blocks.actuators import ActuatorLimits, SensorNoise
    r = simulate("ndobc", t_final=0.5, sample_time=0.02,
                 actuators=ActuatorLimits(), sensors=SensorNoise(seed=1),
                 observer="continuous")
    labels = r.output_labels
    ref = simulate("ndobc", t_final=0.02, actuators=ActuatorLimits(),
                   sensors=SensorNoise(seed=1))
    assert labels[:17] == ref.output_labels[:17]      # simulate()'s order
    cmd = r.outputs[labels.index("delta_e_cmd")]
    # the command is held over each sample of 0.02 s (two plant steps)
    assert np.all(cmd[0::2][:-1] == cmd[1::2])
    # and the surface follows it continuously, not held
    de = r.outputs[labels.index("delta_e")]
    assert np.any(de[0::2][1:] != de[1::2])
    assert np.all(np.isfinite(r.outputs))


def test_custom_discrete_controller_block():
    """A user's discrete block in place of the law (here: the trim input
    held, open loop) plugs into the sampled loop."""
    from ahvctl.blocks.trim import trim
    u0 = trim().u
    ctrl = ct.nlsys(None, lambda t, x, u, p: u0, dt=0.01, name="hold",
                    inputs=["V", "gamma", "h", "alpha", "q", "beta",
                            "beta_dot", "yr_V", "yr_h"],
                    outputs=["delta_e", "beta_c"])
    loop = sampled_loop(ctrl, sample_time=0.01)
    r = simulate_sampled(loop=loop, sample_time=0.01, t_final=0.1)
    assert np.all(r.outputs[r.output_labels.index("delta_e")] == u0[0])
    with pytest.raises(ValueError, match="discrete with dt = Ts"):
        sampled_loop(ctrl, sample_time=0.02)


@pytest.mark.parametrize("Ts, match", [
    (0.0, "positive finite"), (-0.01, "positive finite"),
    (float("nan"), "positive finite"), ("0.01", "positive finite"),
    (0.015, "whole multiple of the plant's step"),
    (0.005, "whole multiple of the plant's step"),
    (0.03, "divisor of the horizon"),
])
def test_bad_sample_time(Ts, match):
    with pytest.raises(ValueError, match=match):
        simulate("ndobc", t_final=1.0, dt=0.01, sample_time=Ts)


def test_bad_sampled_options():
    with pytest.raises(ValueError, match="give sample_time too"):
        simulate("ndobc", t_final=0.1, observer="implicit")
    with pytest.raises(ValueError, match="unknown observer 'euler'.*"
                       "implicit, explicit, continuous"):
        simulate("ndobc", t_final=0.1, sample_time=0.01, observer="euler")
    with pytest.raises(ValueError, match="unknown controller"):
        simulate_sampled("pid", t_final=0.1)
    with pytest.raises(ValueError, match="not on the plant's step grid"):
        simulate_sampled("ndobc", t_final=1.0, breakpoints=(0.505,))
    block = discrete_observer_system("implicit", 0.01, name="mine")
    with pytest.raises(ValueError, match="observer block 'mine'"):
        run_sweep(np.zeros((1, 7)), ["ndobc"], t_final=0.1,
                  spec=LoopSpec(sample_time=0.01, observer=block))
    assert check_sample_time(0.02, 0.01, 1.0) == 0.02


@pytest.mark.parametrize("compensation", ["full", "naive", "none"])
def test_discrete_law_is_eq18_at_the_sample(nominal_trim, compensation):
    """The discrete law at a sample, against eq. (18) evaluated directly
    (controllers.control_law, plain floats) on the sampled inputs, with
    gains other than the defaults; with the computation delay it is the
    next sample's held input."""
    from ahvctl.blocks.controllers import Gains, control_law
    g = Gains(c10=3.0, c11=6.5, c12=4.5, c20=24.0, c21=50.0, c22=35.0,
              c23=10.0)
    x = nominal_trim.x + np.array([20.0, 1e-3, 50.0, 2e-3, 1e-3, 0.01, 0.0])
    yr = (15180.0, 112000.0)
    w_hat = np.linspace(-1e-3, 1e-3, 6)
    comp = compensation != "none"
    u = np.concatenate([x, yr] + ([w_hat] if comp else []))
    expected = control_law(0.0, list(x), yr, list(w_hat) if comp else None,
                           tuple(g.as_params().values()), compensation)
    d = discrete_controller_system(compensation, gains=g, sample_time=0.01)
    assert d.isdtime(strict=True) and d.dt == 0.01
    np.testing.assert_allclose(d.output(0.0, [], u), expected, rtol=1e-13)
    dd = discrete_controller_system(compensation, gains=g, sample_time=0.01,
                                    delay=True)
    held = [0.1, 0.2]
    assert list(dd.output(0.0, held, u)) == held
    np.testing.assert_allclose(dd.dynamics(0.0, held, u), expected,
                               rtol=1e-13)


def test_discrete_law_holds_the_trim_at_the_trim(nominal_trim):
    """At the trim, commanded to stay there and with no disturbance
    estimate, every error term and Lie derivative of the tracking error
    vanishes, so the law returns the trim input (an equilibrium of the
    loop; the trim is computed by its own solver, not by the law)."""
    d = discrete_controller_system("full", sample_time=0.02)
    yr = (nominal_trim.x[0], nominal_trim.x[2])
    u = np.concatenate([nominal_trim.x, yr, np.zeros(6)])
    np.testing.assert_allclose(d.output(0.0, [], u), nominal_trim.u,
                               rtol=0, atol=1e-10)


def test_cli_simulate_sampled(tmp_path, capsys):
    out = tmp_path / "run.csv"
    assert main(["simulate", "--scenario", "nominal", "--t-final", "0.2",
                 "--sample-time", "0.02", "--observer", "explicit",
                 "--out", str(out)]) == 0
    header = out.read_text().splitlines()[0]
    assert header.split(",")[:3] == ["time", "V", "gamma"]
    assert len(out.read_text().splitlines()) == 1 + 21    # output grid dt
    assert main(["simulate", "--scenario", "nominal", "--t-final", "0.2",
                 "--observer", "implicit"]) == 1
    assert "give --sample-time" in capsys.readouterr().err


def test_cli_sweep_and_reproduce_sampled(tmp_path):
    out = tmp_path / "sweep"
    assert main(["sweep", "--samples", "2", "--t-final", "0.2",
                 "--controllers", "ndobc", "--jobs", "1", "--sample-time",
                 "0.02", "--out", str(out)]) == 0
    rows = (out / "sweep.csv").read_text().splitlines()
    assert len(rows) == 3 and ",ok," in rows[1]
    assert '"sample_time": 0.02' in (out / "sweep.csv.config.json").read_text()
    # the interconnect engine gives the same rows
    assert main(["sweep", "--samples", "2", "--t-final", "0.2",
                 "--controllers", "ndobc", "--jobs", "1", "--engine",
                 "interconnect", "--sample-time", "0.02",
                 "--out", str(tmp_path / "s2")]) == 0
    assert (tmp_path / "s2" / "sweep.csv").read_text().splitlines() == rows
    rep = tmp_path / "rep"
    assert main(["reproduce", "--t-final", "0.2", "--jobs", "1",
                 "--sample-time", "0.01", "--observer", "explicit",
                 "--out", str(rep)]) == 0
    assert (rep / "fig2.png").exists() and (rep / "metrics.csv").exists()


@pytest.mark.slow
def test_implicit_estimate_tracks_the_true_lumped_disturbance():
    """Along the loop's own trajectory in the Fig. 2 study (sinusoids from
    100 s on), w_hat against eq. (12)'s w: the implicit NDO (trapezoidal
    known part) within 5e-4 of each channel's peak, at least ten times
    closer than forward Euler."""
    from ahvctl.sim.scenarios import SCENARIOS, true_lumped_disturbance
    sc = SCENARIOS["disturbance"]
    rel = {}
    for obs in ("implicit", "explicit"):
        r = run_scenario("disturbance", "ndobc", sample_time=0.01,
                         observer=obs, t_final=110.0)
        late = r.time >= 105.0
        w = true_lumped_disturbance(r, sc.perturbations, sc.disturbance)
        W = np.vstack([r.outputs[n] for n in W_HAT])
        rel[obs] = (np.abs(W[:, late] - w[:, late]).max(axis=1)
                    / np.abs(w[:, late]).max(axis=1))
    assert np.all(rel["implicit"] < 5e-4), rel["implicit"]
    assert np.all(10 * rel["implicit"] < rel["explicit"]), rel


def test_discrete_observer_with_actuators_reads_the_input_it_acts_with():
    """With limited actuators the throttle limit passes its command straight
    through: the implicit NDO must store the beta_c applied over the
    sample (not the previous sample's), and the hold starts at the trim
    input (not at zero)."""
    from ahvctl.blocks.actuators import ActuatorLimits
    from ahvctl.blocks.trim import trim
    r = simulate("ndobc", t_final=3.0, perturbations=-0.25, sample_time=0.02,
                 actuators=ActuatorLimits())
    held = r.states[r.state_labels.index("ndo_held_beta_c")]
    beta_c = r.outputs[r.output_labels.index("beta_c")]
    per = 2                                   # Ts / dt
    np.testing.assert_array_equal(held[per::per], beta_c[0:-per:per])
    assert beta_c[0] != 0.0 and held[0] == trim().u[1]
    # so the beta_dot channel sees no spurious disturbance from the hold
    w6 = r.outputs[r.output_labels.index("w_hat6")]
    assert np.abs(w6).max() < 0.05


def test_prebuilt_sampled_loop_options():
    loop = sampled_loop("ndobc", sample_time=0.02)
    r = simulate(loop=loop, t_final=0.1)           # Ts from the loop
    assert r.time[1] == pytest.approx(0.01)
    with pytest.raises(ValueError,
                       match="with a prebuilt loop, give perturbations"):
        simulate_sampled(loop=loop, sample_time=0.02, observer="explicit",
                         t_final=0.1)
    with pytest.raises(ValueError, match="positive finite"):
        check_sample_time(True)
    assert check_sample_time(np.int64(1)) == 1.0
    bad = ct.nlsys(None, lambda t, x, u, p: u[:1], dt=0.02, name="bad",
                   inputs=["V", "h"], outputs=["delta_e"])
    with pytest.raises(ValueError, match="no output.*beta_c"):
        sampled_loop(bad, sample_time=0.02)
