"""ahvctl against the python-control it builds on: the version range, the
texts it relies on, linear interconnects under scheduling, and evaluation
through the public ``dynamics`` / ``output``."""

from __future__ import annotations

import re
import warnings
from pathlib import Path

import control as ct
import numpy as np
import pytest
from packaging.specifiers import SpecifierSet

from ahvctl.analysis.linear import linearize_scaled
from ahvctl.tools.interconnect import (
    CHECKED_PYTHON_CONTROL,
    PYTHON_CONTROL_RANGE,
    ScheduledInterconnect,
    ScheduledLinearInterconnect,
    python_control_checked,
    scheduled,
)
from ahvctl.tools.solvers import RK4

ROOT = Path(__file__).resolve().parents[1]


# ---------------------------------------------------------------------------
# the version range
# ---------------------------------------------------------------------------

def test_pyproject_bounds_control_to_the_checked_range():
    text = (ROOT / "pyproject.toml").read_text()
    control = re.findall(r'^\s*"control([^"]*)",', text, re.M)
    assert len(control) == 1
    assert SpecifierSet(control[0]) == SpecifierSet(PYTHON_CONTROL_RANGE)
    assert CHECKED_PYTHON_CONTROL in SpecifierSet(PYTHON_CONTROL_RANGE)
    assert re.search(r'^\s*"packaging[^"]*",', text, re.M)


@pytest.mark.parametrize("version, inside", [
    ("0.10.2", True), ("0.10.10", True), ("0.10.3", True),
    ("0.10.1", False), ("0.9.4", False), ("0.11.0", False), ("1.0", False)])
def test_versions_compare_as_versions_not_strings(version, inside):
    # as strings "0.10.10" < "0.10.2" and "0.9.4" > "0.10.2"
    assert python_control_checked(version) is inside


def test_installed_python_control_is_in_the_checked_range():
    assert python_control_checked()


def test_failed_check_names_version_and_range():
    from ahvctl.sim.loop import closed_loop
    from ahvctl.tools.interconnect import check_internals

    loop = closed_loop("baseline", schedule=False)
    loop.output_map = loop.output_map[:, :3]
    with pytest.raises(RuntimeError) as exc:
        check_internals(loop)
    msg = str(exc.value)
    assert f"python-control {ct.__version__} (inside the range " \
        f"{PYTHON_CONTROL_RANGE}" in msg
    assert f"checked against python-control {CHECKED_PYTHON_CONTROL}" in msg


# ---------------------------------------------------------------------------
# where RK4 failed: reported as data, not read from a message
# ---------------------------------------------------------------------------

def test_rk4_reports_where_it_failed():
    """A failing RK4 step appends (t, t_new, message) to the ``failures``
    option; python-control passes the message on as ``RuntimeError('solve_ivp
    failed: <message>')``; simulate() raises its SimulationError with the
    time from the list, parsing no text."""
    sys_ = ct.nlsys(lambda t, x, u, p: x**2, None, states=1, inputs=0,
                    outputs=1, name="blow_up")      # x = 1/(1 - t)
    T = np.linspace(0.0, 2.0, 201)
    failures = []
    with warnings.catch_warnings(), np.errstate(over="ignore",
                                                invalid="ignore"):
        warnings.simplefilter("ignore", RuntimeWarning)
        with pytest.raises(RuntimeError) as exc:
            ct.input_output_response(
                sys_, T, 0, [1.0], solve_ivp_method=RK4,
                solve_ivp_kwargs={"dt": 0.01, "failures": failures})
    assert len(failures) == 1
    t0, t1, message = failures[0]
    assert 0.9 < t0 < 1.1 and t1 == pytest.approx(t0 + 0.01)
    assert str(exc.value) == f"solve_ivp failed: {message}"


# ---------------------------------------------------------------------------
# linear interconnects keep their type
# ---------------------------------------------------------------------------

def linear_loop():
    P = ct.ss([[0.0, 1.0], [-2.0, -0.5]], [[0.0], [1.0]], [[1.0, 0.0]], 0.0,
              name="P", inputs="u", outputs="y")
    K = ct.ss(-1.0, 1.0, 2.0, 0.5, name="K", inputs="e", outputs="v")
    return ct.interconnect([K, P], connections=[["P.u", "K.v"],
                                                ["K.e", "-P.y"]],
                           inplist=["K.e"], inputs="r",
                           outlist=["P.y", "K.v"], outputs=["y", "v"],
                           name="lin_loop")


def test_scheduled_linear_interconnect_is_still_a_statespace():
    loop = linear_loop()
    assert isinstance(loop, ct.LinearICSystem)
    fast = scheduled(loop)
    assert isinstance(fast, ct.StateSpace)
    assert isinstance(fast, ct.LinearICSystem)
    assert isinstance(fast, ScheduledLinearInterconnect)
    assert fast.schedule_order == ["P", "K"]
    for name in "ABCD":
        assert np.array_equal(getattr(fast, name), getattr(loop, name))
    # state-space operations work as on python-control's own
    np.testing.assert_array_equal(ct.dcgain(fast), ct.dcgain(loop))
    assert ct.feedback(fast[0, 0], 1.0).nstates == loop.nstates
    T = np.linspace(0.0, 5.0, 501)
    a = ct.input_output_response(fast, T, 1.0, [0.2, 0.0, 0.0])
    b = ct.input_output_response(loop, T, 1.0, [0.2, 0.0, 0.0])
    np.testing.assert_allclose(a.outputs, b.outputs, rtol=1e-12, atol=1e-15)


def test_nonlinear_interconnect_stays_a_scheduled_interconnect():
    N = ct.nlsys(lambda t, x, u, p: -x + u, None, states=1, inputs="u",
                 outputs="y", name="N")
    K = ct.ss(-1.0, 1.0, 2.0, 0.5, name="K", inputs="e", outputs="u")
    loop = ct.interconnect([N, K], connections=[["N.u", "K.u"],
                                                ["K.e", "-N.y"]],
                           inplist=["K.e"], inputs="r", outlist=["N.y"],
                           outputs="y", name="nl_loop")
    fast = scheduled(loop)
    assert type(fast) is ScheduledInterconnect
    assert not isinstance(fast, ct.StateSpace)


def header_free(text: str) -> str:
    """A printed system without its first line (the class name)."""
    return text.split("\n", 1)[1]


def test_printing_is_python_controls():
    loop = linear_loop()
    fast = scheduled(loop)
    assert str(fast).startswith("<ScheduledLinearInterconnect>: lin_loop")
    assert header_free(str(fast)) == header_free(str(loop))
    assert "A = [[" in str(fast)                      # the matrices too
    assert repr(fast) == repr(loop).replace("LinearICSystem",
                                            "ScheduledLinearInterconnect")
    assert fast._repr_html_() is not None


def test_printing_the_fig1_loop():
    from ahvctl.sim.loop import closed_loop

    loop = closed_loop("ndobc", schedule=False)
    fast = closed_loop("ndobc")
    assert isinstance(fast, ScheduledInterconnect)
    assert str(fast).startswith("<ScheduledInterconnect>: ahv_ndobc")
    assert header_free(str(fast)) == header_free(str(loop))
    assert repr(fast) == repr(loop).replace("InterconnectedSystem",
                                            "ScheduledInterconnect")


# ---------------------------------------------------------------------------
# linearisation through the public evaluation
# ---------------------------------------------------------------------------

def test_linearize_scaled_uses_the_public_evaluation(monkeypatch):
    """``linearize_scaled`` calls ``dynamics`` / ``output`` with the given
    parameters, never the private ``_rhs`` / ``_out``."""
    sys_ = ct.nlsys(lambda t, x, u, p: -p["a"] * x + u,
                    lambda t, x, u, p: 2.0 * x, states=1, inputs=1,
                    outputs=1, params={"a": 1.0}, name="first_order")

    def refuse(*args, **kwargs):
        raise AssertionError("private evaluation called")
    monkeypatch.setattr(sys_, "_rhs", refuse)
    monkeypatch.setattr(sys_, "_out", refuse)
    # dynamics / output of the class, without the instance's private calls
    monkeypatch.setattr(sys_, "dynamics", lambda t, x, u, params=None: (
        -(params or sys_.params)["a"] * x + u))
    monkeypatch.setattr(sys_, "output", lambda t, x, u, params=None: 2.0 * x)
    lin = linearize_scaled(sys_, [0.0], [0.0], params={"a": 3.0})
    assert lin.A[0, 0] == pytest.approx(-3.0, rel=1e-9)
    assert lin.C[0, 0] == pytest.approx(2.0, rel=1e-9)

