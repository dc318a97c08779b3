"""Tests for the fixed-step RK4 solver in :mod:`ahvctl.tools.solvers`.

The reference values are independent of the implementation: analytic
solutions, the classical RK4 formula written out by hand, and the known
convergence order of the method.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable

import control as ct
import numpy as np
import pytest
from numpy.typing import NDArray
from scipy.integrate import solve_ivp

from ahvctl.tools.solvers import DEFAULT_DT, RK4

# Overflow in the blowing-up examples is expected before the solver stops.
ignore_overflow = pytest.mark.filterwarnings(
    "ignore:overflow encountered:RuntimeWarning",
    "ignore:invalid value encountered:RuntimeWarning",
)


def _decay(t: float, y: NDArray) -> NDArray:
    return -y


def _oscillator(t: float, y: NDArray) -> NDArray:
    return np.array([y[1], -y[0]])


class _Counted:
    """Wrap a right-hand side and count its calls."""

    def __init__(self, fun: Callable[[float, NDArray], NDArray]) -> None:
        self.fun = fun
        self.calls = 0

    def __call__(self, t: float, y: NDArray) -> NDArray:
        self.calls += 1
        return self.fun(t, y)


def _final_error(fun, y0, exact_at_1, dt: float) -> float:
    sol = solve_ivp(fun, (0.0, 1.0), y0, method=RK4, dt=dt)
    assert sol.success
    assert sol.t[-1] == 1.0
    return float(np.max(np.abs(sol.y[:, -1] - exact_at_1)))


# --------------------------------------------------------------------------
# accuracy and order
# --------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("fun", "y0", "exact_at_1"),
    [
        (_decay, [1.0], [math.exp(-1.0)]),
        (_oscillator, [1.0, 0.0], [math.cos(1.0), -math.sin(1.0)]),
    ],
    ids=["decay", "oscillator"],
)
def test_fourth_order_convergence(fun, y0, exact_at_1) -> None:
    errors = [_final_error(fun, y0, exact_at_1, dt) for dt in (0.1, 0.05, 0.025)]
    for coarse, fine in itertools.pairwise(errors):
        assert 12.0 < coarse / fine < 20.0
    # RK4 global error at dt = 0.01 is ~ t*h**4/120 for these problems.
    assert _final_error(fun, y0, exact_at_1, 0.01) < 1e-10


def test_one_step_matches_hand_formula() -> None:
    def f(t: float, y: NDArray) -> NDArray:
        return np.array([t * y[0] + math.sin(t), y[0] - t**2 * y[1]])

    t0, h = 0.2, 0.3
    y0 = np.array([1.0, -0.5])
    k1 = f(t0, y0)
    k2 = f(t0 + h / 2, y0 + h / 2 * k1)
    k3 = f(t0 + h / 2, y0 + h / 2 * k2)
    k4 = f(t0 + h, y0 + h * k3)
    expected = y0 + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)

    solver = RK4(f, t0, y0, t0 + 10 * h, dt=h)
    assert solver.step() is None
    assert solver.t == t0 + h
    assert solver.t_old == t0
    np.testing.assert_allclose(solver.y, expected, rtol=1e-14, atol=1e-15)
    assert solver.nfev == 4
    assert solver.njev == 0
    assert solver.nlu == 0


def test_default_dt() -> None:
    assert DEFAULT_DT == 0.01
    sol = solve_ivp(_decay, (0.0, 1.0), [1.0], method=RK4)
    assert sol.t.size == 101
    assert sol.nfev == 400


# --------------------------------------------------------------------------
# step grid and function-evaluation count
# --------------------------------------------------------------------------
def test_nfev_is_four_per_step_with_t_eval_on_grid() -> None:
    fun = _Counted(_decay)
    t_eval = np.linspace(0.0, 1.0, 101)
    sol = solve_ivp(fun, (0.0, 1.0), [1.0], method=RK4, dt=0.01, t_eval=t_eval)
    assert sol.success
    assert fun.calls == 400
    assert sol.nfev == 400
    assert sol.njev == 0
    assert sol.nlu == 0
    np.testing.assert_array_equal(sol.t, t_eval)
    np.testing.assert_allclose(sol.y[0], np.exp(-t_eval), rtol=1e-10)


def test_grid_is_multiplicative_and_last_step_shortened() -> None:
    t0, t_bound, dt = 0.3, 1.305, 0.01
    fun = _Counted(_decay)
    sol = solve_ivp(fun, (t0, t_bound), [1.0], method=RK4, dt=dt)
    n_full = 100  # (1.305 - 0.3) / 0.01 = 100.5
    assert sol.t.size == n_full + 2
    np.testing.assert_array_equal(sol.t[:-1], t0 + np.arange(n_full + 1) * dt)
    assert sol.t[-1] == t_bound
    assert fun.calls == sol.nfev == 4 * (n_full + 1)
    np.testing.assert_allclose(sol.y[0, -1], math.exp(-(t_bound - t0)), rtol=1e-10)


def test_no_sliver_step_from_rounding() -> None:
    # 0.1 * 3 != 0.3 in binary floating point; no extra tiny step may appear.
    fun = _Counted(_decay)
    sol = solve_ivp(fun, (0.0, 0.3), [1.0], method=RK4, dt=0.1)
    assert sol.t.size == 4
    assert sol.t[-1] == 0.3
    assert fun.calls == 12


def test_backward_integration() -> None:
    sol = solve_ivp(_decay, (1.0, 0.0), [math.exp(-1.0)], method=RK4, dt=0.01)
    assert sol.success
    assert sol.t.size == 101
    assert sol.t[-1] == 0.0
    np.testing.assert_allclose(sol.y[0, -1], 1.0, rtol=1e-10)


def test_dt_larger_than_span_takes_one_step() -> None:
    sol = solve_ivp(_decay, (0.0, 0.05), [1.0], method=RK4, dt=1.0)
    assert sol.t.tolist() == [0.0, 0.05]
    assert sol.nfev == 4


# --------------------------------------------------------------------------
# dense output
# --------------------------------------------------------------------------
def _cos(t: float, y: NDArray) -> NDArray:
    return np.array([math.cos(t)])


def test_dense_output_exact_at_step_ends() -> None:
    solver = RK4(_cos, 0.0, [0.0], 1.0, dt=0.1)
    while solver.status == "running":
        y_old = solver.y
        solver.step()
        interp = solver.dense_output()
        np.testing.assert_array_equal(interp(solver.t), solver.y)
        np.testing.assert_array_equal(interp(solver.t_old), y_old)
        np.testing.assert_array_equal(
            interp(np.array([solver.t_old, solver.t])),
            np.column_stack([y_old, solver.y]),
        )
    assert solver.status == "finished"
    assert solver.nfev == 40  # dense output costs no evaluations


def _midstep_error(dt: float, theta: float) -> float:
    sol = solve_ivp(_cos, (0.0, 1.0), [0.0], method=RK4, dt=dt, dense_output=True)
    t = (np.arange(round(1.0 / dt)) + theta) * dt
    return float(np.max(np.abs(sol.sol(t)[0] - np.sin(t))))


@pytest.mark.parametrize("theta", [0.3, 0.5, 0.8])
def test_dense_output_is_fourth_order_between_grid_points(theta: float) -> None:
    e1, e2 = _midstep_error(0.1, theta), _midstep_error(0.05, theta)
    assert e1 < 1e-6  # linear interpolation would give ~1e-3
    assert 12.0 < e1 / e2 < 20.0


def test_dense_output_scalar_and_vector_agree() -> None:
    solver = RK4(_oscillator, 0.0, [1.0, 0.0], 1.0, dt=0.1)
    solver.step()
    interp = solver.dense_output()
    ts = np.array([0.0, 0.025, 0.05, 0.1])
    vec = interp(ts)
    assert vec.shape == (2, 4)
    for i, t in enumerate(ts):
        np.testing.assert_allclose(interp(t), vec[:, i], rtol=1e-14, atol=1e-16)
        np.testing.assert_allclose(interp(np.array([t]))[:, 0], vec[:, i], rtol=1e-14)
    # Interpolation error of the order-3 extension is O(h**4); linear
    # interpolation would be off by ~h**2/8 ~ 1e-3 here.
    np.testing.assert_allclose(vec, [np.cos(ts), -np.sin(ts)], atol=5e-6)


def test_t_eval_finer_than_dt_interpolates() -> None:
    fun = _Counted(_oscillator)
    t_eval = np.linspace(0.0, 2.0, 801)  # spacing 0.0025 < dt = 0.01
    sol = solve_ivp(fun, (0.0, 2.0), [1.0, 0.0], method=RK4, dt=0.01, t_eval=t_eval)
    assert sol.success
    assert fun.calls == 4 * 200
    np.testing.assert_array_equal(sol.t, t_eval)
    np.testing.assert_allclose(sol.y[0], np.cos(t_eval), atol=1e-9)
    np.testing.assert_allclose(sol.y[1], -np.sin(t_eval), atol=1e-9)


# --------------------------------------------------------------------------
# python-control
# --------------------------------------------------------------------------
def _first_order_lag() -> ct.NonlinearIOSystem:
    return ct.nlsys(lambda t, x, u, params: -x + u, None, inputs=1, outputs=1, states=1)


@pytest.mark.parametrize("n_points", [501, 2001], ids=["on-grid", "finer"])
def test_input_output_response_step(n_points: int) -> None:
    T = np.linspace(0.0, 5.0, n_points)
    U = np.ones_like(T)
    resp = ct.input_output_response(
        _first_order_lag(),
        T,
        U,
        0.0,
        solve_ivp_method=RK4,
        solve_ivp_kwargs={"dt": 0.01},
    )
    np.testing.assert_array_equal(resp.time, T)
    np.testing.assert_allclose(resp.outputs, 1.0 - np.exp(-T), atol=1e-9)


# --------------------------------------------------------------------------
# divergence, discontinuities
# --------------------------------------------------------------------------
@ignore_overflow
def test_blow_up_fails_solve_ivp() -> None:
    # x' = x**2, x(0) = 1 has the solution 1/(1 - t), which blows up at t = 1.
    sol = solve_ivp(lambda t, y: y**2, (0.0, 2.0), [1.0], method=RK4, dt=0.01)
    assert not sol.success
    assert sol.status == -1
    assert "non-finite" in sol.message
    assert "t=" in sol.message
    assert 1.0 <= sol.t[-1] < 2.0
    assert np.all(np.isfinite(sol.y))
    assert sol.nfev % 4 == 0


@ignore_overflow
def test_blow_up_raises_in_input_output_response() -> None:
    sys = ct.nlsys(lambda t, x, u, params: x**2, None, inputs=1, outputs=1, states=1)
    T = np.linspace(0.0, 2.0, 201)
    with pytest.raises(RuntimeError, match="solve_ivp failed: .*non-finite"):
        ct.input_output_response(
            sys, T, 0.0, 1.0, solve_ivp_method=RK4, solve_ivp_kwargs={"dt": 0.01}
        )


def test_discontinuous_rhs_chatters_near_zero() -> None:
    dt = 0.01
    fun = _Counted(lambda t, y: -np.sign(y))
    t_eval = np.linspace(0.0, 3.0, 301)
    sol = solve_ivp(fun, (0.0, 3.0), [1.0], method=RK4, dt=dt, t_eval=t_eval)
    assert sol.success
    assert fun.calls == 4 * 300
    before = sol.t <= 0.9
    np.testing.assert_allclose(sol.y[0, before], 1.0 - sol.t[before], atol=1e-12)
    assert np.max(np.abs(sol.y[0, sol.t >= 1.0])) <= dt


# --------------------------------------------------------------------------
# options
# --------------------------------------------------------------------------
@pytest.mark.parametrize("bad", [0.0, -0.01, float("nan"), float("inf"), "x"])
def test_invalid_dt_raises(bad) -> None:
    with pytest.raises(ValueError, match="dt"):
        solve_ivp(_decay, (0.0, 1.0), [1.0], method=RK4, dt=bad)


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan")])
def test_invalid_first_step_raises(bad: float) -> None:
    with pytest.raises(ValueError, match="first_step"):
        RK4(_decay, 0.0, [1.0], 1.0, first_step=bad)


def test_first_step_is_an_alias_of_dt() -> None:
    a = solve_ivp(_decay, (0.0, 1.0), [1.0], method=RK4, first_step=0.05)
    b = solve_ivp(_decay, (0.0, 1.0), [1.0], method=RK4, dt=0.05)
    np.testing.assert_array_equal(a.t, b.t)
    np.testing.assert_array_equal(a.y, b.y)
    assert a.nfev == 80
    RK4(_decay, 0.0, [1.0], 1.0, dt=0.05, first_step=0.05)  # consistent: fine
    with pytest.raises(ValueError, match="first_step"):
        RK4(_decay, 0.0, [1.0], 1.0, dt=0.05, first_step=0.1)


def test_extraneous_options_warn() -> None:
    with pytest.warns(UserWarning, match="rtol"):
        solve_ivp(_decay, (0.0, 0.1), [1.0], method=RK4, rtol=1e-6)


def test_reused_output_buffer_is_safe() -> None:
    buf = np.empty(2)

    def f(t: float, y: NDArray) -> NDArray:
        buf[0], buf[1] = y[1], -y[0]
        return buf

    a = solve_ivp(f, (0.0, 1.0), [1.0, 0.0], method=RK4, dt=0.1, dense_output=True)
    b = solve_ivp(
        _oscillator, (0.0, 1.0), [1.0, 0.0], method=RK4, dt=0.1, dense_output=True
    )
    np.testing.assert_array_equal(a.y, b.y)
    t = np.linspace(0.0, 1.0, 37)
    np.testing.assert_array_equal(a.sol(t), b.sol(t))


# ---------------------------------------------------------------------------
# Switching functions: steps split where the right side jumps
# ---------------------------------------------------------------------------

def _jump_rhs(t, y):
    return np.array([-y[0] if y[0] > 0.5 else -3.0 * y[0]])


def test_switches_restore_fourth_order_across_a_jump():
    """x' = -x above 0.5, -3x below: exact x(2) = 0.5 exp(-3 (2 - ln 2))."""
    exact = 0.5 * math.exp(-3.0 * (2.0 - math.log(2.0)))
    errs = {}
    for sw in ((), (lambda t, y: y[0] - 0.5,)):
        for dt in (0.1, 0.05, 0.025):
            sol = solve_ivp(_jump_rhs, (0, 2), [1.0], method=RK4, dt=dt,
                            switches=sw, t_eval=[2.0])
            errs[len(sw), dt] = abs(sol.y[0, -1] - exact)
    # without: an O(dt) error that depends on where in a step the jump
    # falls (measured 2e-4, 3e-5, 5e-5); with: 3e-6, 2e-7, 8e-7, the last
    # set by the 1e-6 margin of the sliver step across the jump
    for dt in (0.1, 0.05, 0.025):
        assert errs[1, dt] < 1e-5
        assert errs[1, dt] < errs[0, dt] / 20


def test_switch_splitting_keeps_the_output_grid():
    T = np.linspace(0, 2, 41)
    sol = solve_ivp(_jump_rhs, (0, 2), [1.0], method=RK4, dt=0.05,
                    switches=[lambda t, y: y[0] - 0.5], t_eval=T)
    np.testing.assert_array_equal(sol.t, T)
    assert sol.nfev > 4 * 40            # the split step cost extra stages


def test_bad_switch_margin():
    with pytest.raises(ValueError, match="switch_margin"):
        solve_ivp(_jump_rhs, (0, 1), [1.0], method=RK4, switches=[],
                  switch_margin=0.0)


def test_sliding_on_a_switch_does_not_stall():
    """x' = -sign(x - 0.5): the solution reaches 0.5 and slides on it, so the
    switch is crossed at every step; the solver must keep going (each split
    only once in a while) and stay within O(dt) of 0.5."""
    sol = solve_ivp(lambda t, y: np.array([-np.sign(y[0] - 0.5)]), (0, 5),
                    [1.0], method=RK4, dt=0.01,
                    switches=[lambda t, y: y[0] - 0.5],
                    t_eval=np.linspace(0, 5, 501))
    assert sol.success and sol.t[-1] == 5.0
    assert sol.nfev < 4 * 500 * 3
    assert np.abs(sol.y[0, sol.t > 1.0] - 0.5).max() < 0.02
