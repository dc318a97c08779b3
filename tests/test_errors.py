"""The error types of ahvctl: one family, told apart by type, never by
message; refused inputs are ``ahvctl.errors`` types that are still the
built-in ``ValueError`` / ``TypeError``."""

from __future__ import annotations

import ast
import math
import pickle
from pathlib import Path

import control as ct
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import ahvctl
from ahvctl import errors
from ahvctl.errors import (
    AhvctlError,
    ChoiceError,
    EnvelopeError,
    HurwitzError,
    InputError,
    InputTypeError,
    SimulationError,
    SingularDecouplingError,
    TrimError,
    check_choice,
    check_choices,
    check_real,
    diverged,
    wrong_type,
)
from ahvctl.tools.solvers import RK4

PACKAGE = Path(ahvctl.__file__).resolve().parent


# ---------------------------------------------------------------------------
# the family
# ---------------------------------------------------------------------------

@pytest.mark.parametrize("cls, builtin", [
    (InputError, ValueError), (ChoiceError, ValueError),
    (HurwitzError, ValueError), (TrimError, ValueError),
    (InputTypeError, TypeError), (SimulationError, RuntimeError),
    (EnvelopeError, RuntimeError), (SingularDecouplingError, ValueError),
    (SingularDecouplingError, RuntimeError)])
def test_each_error_is_its_builtin_too(cls, builtin):
    assert issubclass(cls, AhvctlError)
    assert issubclass(cls, builtin)


def test_singular_decoupling_is_a_simulation_error():
    assert issubclass(SingularDecouplingError, SimulationError)
    assert not issubclass(SingularDecouplingError, EnvelopeError)
    exc = SingularDecouplingError("A(x) singular", t=3.5)
    assert exc.t == 3.5
    with pytest.raises(SimulationError):
        raise exc


def test_the_family_is_exported():
    for name in ("AhvctlError", "InputError", "ChoiceError",
                 "InputTypeError", "SimulationError", "EnvelopeError",
                 "SingularDecouplingError", "HurwitzError", "TrimError"):
        assert getattr(ahvctl, name) is getattr(errors, name)
        assert name in ahvctl.__all__


@pytest.mark.parametrize("exc, attrs", [
    (SimulationError("diverged", t=2.0), {"t": 2.0}),
    (EnvelopeError("left", t=0.5), {"t": 0.5}),
    (SingularDecouplingError("singular", t=1.25), {"t": 1.25}),
    (ChoiceError("unknown x 'y'; valid: a", "x", "y", ["a"]),
     {"kind": "x", "value": "y", "valid": ("a",)}),
    (InputTypeError("V must be ...", "V", "a real number"),
     {"argument": "V", "accepted": "a real number"}),
    (TrimError("no trim"), {})])
def test_errors_survive_pickling(exc, attrs):
    """Worker processes send errors back pickled: type, message and
    attributes arrive intact."""
    back = pickle.loads(pickle.dumps(exc))
    assert type(back) is type(exc)
    assert str(back) == str(exc)
    for name, value in attrs.items():
        assert getattr(back, name) == value


# ---------------------------------------------------------------------------
# named choices
# ---------------------------------------------------------------------------

def test_check_choice():
    assert check_choice("backend", "numba", ("numba", "python")) == "numba"
    with pytest.raises(ChoiceError) as exc:
        check_choice("backend", "cuda", ("numba", "python"))
    assert str(exc.value) == "unknown backend 'cuda'; valid: numba, python"
    assert (exc.value.kind, exc.value.value, exc.value.valid) == (
        "backend", "cuda", ("numba", "python"))
    with pytest.raises(ChoiceError, match=r"unknown backend \['numba'\]"):
        check_choice("backend", ["numba"], {"numba": 1})   # unhashable


def test_check_choices():
    valid = ("ndobc", "baseline", "naive")
    assert check_choices("controller", ("naive",), valid) == ["naive"]
    with pytest.raises(ChoiceError) as exc:
        check_choices("controller", ["ndobc", "pid", "lqr"], valid)
    assert str(exc.value) == ("unknown controller(s) pid, lqr; valid: "
                              "ndobc, baseline, naive")
    assert exc.value.value == ["pid", "lqr"]
    with pytest.raises(ChoiceError, match=r"controller\(s\) \(none\); "
                       r"valid: a \(note\)"):
        check_choices("controller", [], ("a",), note=" (note)")


@pytest.mark.parametrize("call, match", [
    (lambda: ahvctl.get_scenario("fig9"), "unknown scenario 'fig9'"),
    (lambda: ahvctl.SensorNoise(std={"Mach": 1.0}),
     "unknown state in SensorNoise.std 'Mach'; valid: V, gamma"),
    (lambda: ahvctl.closed_loop_linearization("ndobc"),
     "unknown loop 'ndobc'; valid: baseline, ndobc-open, naive-open"),
    (lambda: __import__("ahvctl.model.equations", fromlist=["x"])
     .validate_perturbations({"D_foo": 0.1}),
     "unknown perturbation\\(s\\) D_foo; valid: D_m"),
    (lambda: __import__("ahvctl.model.equations", fromlist=["x"])
     .constants_vector(branch="mid"), "unknown thrust branch 'mid'"),
    (lambda: __import__("ahvctl.studies.ablation", fromlist=["x"])
     .component_scenario("d7"), "unknown component 'd7'"),
    (lambda: __import__("ahvctl.studies.ablation", fromlist=["x"])
     .run_ablation(controllers=("pid",)), "unknown controller\\(s\\) pid"),
    (lambda: __import__("ahvctl.studies.sweep", fromlist=["x"])
     .box_samples(4, method="grid"),
     "unknown sampling method 'grid'; valid: lhs, sobol"),
    (lambda: __import__("ahvctl.studies.montecarlo", fromlist=["x"])
     .run_montecarlo(None, 2, controllers=("pid",)),
     "unknown controller\\(s\\) pid"),
])
def test_unknown_names_are_choice_errors(call, match):
    with pytest.raises(ChoiceError, match=match):
        call()


# ---------------------------------------------------------------------------
# wrong types
# ---------------------------------------------------------------------------

@pytest.mark.parametrize("kwargs, name", [
    ({"V": "15060"}, "V"), ({"h": "110000"}, "h"), ({"V": None}, "V"),
    ({"h": [110000.0]}, "h"), ({"V": True}, "V")])
def test_trim_refuses_a_value_that_is_no_number(kwargs, name):
    with pytest.raises(InputTypeError) as exc:
        ahvctl.trim(**kwargs)
    assert isinstance(exc.value, TypeError)
    assert exc.value.argument == name
    assert str(exc.value).startswith(f"trim(): {name} must be a real number"
                                     f", got ")


def test_trim_takes_any_real_number():
    ref = ahvctl.trim()
    for V in (15060, np.float64(15060.0), np.array(15060.0)):
        assert ahvctl.trim(V=V).x.tolist() == ref.x.tolist()


def test_check_real_and_wrong_type():
    assert check_real("dt", 1) == 1.0
    with pytest.raises(InputTypeError, match=r"^f\(\): dt must be a real "
                       r"number, got str 'x'$"):
        check_real("dt", "x", "f")
    long = wrong_type("sys", list(range(100)), "a system")
    assert str(long) == "sys must be a system, got list"   # no long repr


def test_scheduled_refuses_a_system_that_is_no_interconnect():
    with pytest.raises(InputTypeError, match=r"scheduled\(\): sys must be "
                       r"a ct.InterconnectedSystem"):
        ahvctl.scheduled(ct.ss(-1, 1, 1, 0))


def test_lie_type_errors_name_the_argument():
    sympy = pytest.importorskip("sympy")
    from ahvctl.tools.lie import lie_derivative

    x = sympy.symbols("x1 x2")
    with pytest.raises(InputTypeError) as exc:
        lie_derivative(x[0], sympy.Matrix([x[1], 0]), x, order=1.5)
    assert exc.value.argument == "order"
    with pytest.raises(InputTypeError) as exc:
        lie_derivative(x[0], sympy.Matrix([x[1], 0]), 42)
    assert exc.value.argument == "x"


# ---------------------------------------------------------------------------
# values refused: ahvctl's types, still ValueErrors
# ---------------------------------------------------------------------------

@pytest.mark.parametrize("call", [
    lambda: ahvctl.ActuatorLimits(delta_e_max=-1.0),
    lambda: ahvctl.SensorNoise(seed=-1),
    lambda: ahvctl.observer_system(ndo_L=(1.0,) * 5),
    lambda: __import__("ahvctl.model.equations", fromlist=["x"])
    .validate_perturbations({"D_m": -1.5}),
    lambda: solve_ivp(lambda t, y: -y, (0.0, 1.0), [1.0], method=RK4,
                      dt=-0.1),
])
def test_refused_values_are_input_errors(call):
    with pytest.raises(InputError):
        call()


def test_builtin_value_and_type_errors_are_not_raised_by_ahvctl():
    """No module of ahvctl raises a bare ValueError or TypeError: each
    refused input is a type from ahvctl.errors.  (The compiled kernels
    raise nothing: numba's errors are their own.)"""
    builtin = {"ValueError", "TypeError"}
    still_builtin = {"sim/fused.py", "blocks/kernels.py"}
    found = []
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE).as_posix()
        if rel in still_builtin:
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Raise) and node.exc is not None:
                exc = node.exc.func if isinstance(node.exc, ast.Call) \
                    else node.exc
                if isinstance(exc, ast.Name) and exc.id in builtin:
                    found.append(f"{rel}:{node.lineno} {exc.id}")
    assert found == []


# ---------------------------------------------------------------------------
# divergence, by type and state
# ---------------------------------------------------------------------------

def test_diverged():
    inf_state = np.array([1.0, math.inf])
    assert diverged(OverflowError("x"), np.zeros(2))
    assert diverged(ZeroDivisionError("x"), np.zeros(2))
    # a domain error at a state that is not finite, whatever its wording
    for text in ("math domain error", "expected a finite input, got inf"):
        assert diverged(ValueError(text), inf_state)
    assert diverged(ValueError("x"), np.array([math.nan]), np.zeros(1))
    # at a finite state: a bug, not divergence
    assert not diverged(ValueError("math domain error"), np.zeros(2))
    # ahvctl's own errors are never divergence
    assert not diverged(SingularDecouplingError("s"), inf_state)
    assert not diverged(InputError("bad"), inf_state)
    assert not diverged(KeyError("k"), inf_state)


def blow_up_then_cos(t, y):
    """x' = x^2 (x = 1/(1 - t)), then cos of it: cos(inf) raises."""
    return np.array([y[0] ** 2 + 0.0 * math.cos(y[0])])


def test_rk4_reports_a_domain_error_at_an_infinite_state_as_divergence():
    with np.errstate(over="ignore", invalid="ignore"):
        sol = solve_ivp(blow_up_then_cos, (0.0, 2.0), [1.0], method=RK4,
                        dt=0.01)
    assert sol.status == -1
    assert "diverged" in sol.message and "ValueError" in sol.message
    assert 0.9 < sol.t[-1] < 1.1


def test_rk4_raises_a_value_error_at_a_finite_state():
    def buggy(t, y):
        return np.array([math.sqrt(y[0] - 2.0)])     # a bug, not divergence
    with pytest.raises(ValueError):
        solve_ivp(buggy, (0.0, 1.0), [1.0], method=RK4, dt=0.1)


def test_rk4_raises_ahvctl_errors_as_they_are():
    def singular(t, y):
        raise SingularDecouplingError("singular", t=t)
    with pytest.raises(SingularDecouplingError):
        solve_ivp(singular, (0.0, 1.0), [1.0], method=RK4, dt=0.1)


def test_a_singular_run_is_caught_as_a_simulation_error(nominal_trim):
    """A(x) is singular in vertical flight: one ``except SimulationError``
    catches it, as it catches every other failed run."""
    x0 = nominal_trim.x.copy()
    x0[1] = math.pi / 2
    with pytest.raises(SimulationError) as exc:
        ahvctl.simulate("baseline", t_final=0.1, x0=x0)
    assert type(exc.value) is SingularDecouplingError
    assert exc.value.t == 0.0
