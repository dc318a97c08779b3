"""The scheduled interconnect against python-control's own, for any loop.

Each case builds a loop with ``ct.interconnect`` and compares
``ct.input_output_response`` of python-control's ``InterconnectedSystem``
(the reference: its iteration) with that of ``scheduled(loop)``: states and
outputs bit for bit where the arithmetic is the same (one-to-one wiring),
else to 1e-12 relative.  Where no order can be proved, the scheduled system
must fall back to python-control's iteration with a warning, never raise a
false algebraic loop, and must raise where python-control raises.
"""

from __future__ import annotations

import warnings

import control as ct
import numpy as np
import pytest

from ahvctl.blocks.observer import remark3_initial_state
from ahvctl.constants import DISTURBANCE_NAMES, STATE_NAMES
from ahvctl.errors import ScheduleFallbackWarning
from ahvctl.sim.loop import closed_loop
from ahvctl.tools.interconnect import (
    ScheduledInterconnect,
    check_internals,
    declare_feedthrough,
    feedthrough,
    python_control_checked,
    scheduled,
)
from ahvctl.tools.solvers import RK4

T = np.linspace(0.0, 5.0, 501)


def respond(sys, U, X0, T=T):
    return ct.input_output_response(sys, T, U, X0, solve_ivp_method=RK4,
                                    solve_ivp_kwargs={"dt": T[1] - T[0]})


def assert_same(a, b, exact=True):
    for name in ("states", "outputs"):
        x, y = np.asarray(getattr(a, name)), np.asarray(getattr(b, name))
        assert x.shape == y.shape
        if exact:
            assert x.tolist() == y.tolist(), name
        else:
            np.testing.assert_allclose(x, y, rtol=1e-12, atol=0, err_msg=name)
    assert np.abs(np.asarray(a.outputs)).max() > 0      # something happened


def scheduled_quietly(loop):
    with warnings.catch_warnings():
        warnings.simplefilter("error", ScheduleFallbackWarning)
        return scheduled(loop)


def count_calls(block):
    """Wrap a block's output function; return the list its calls go to."""
    calls = []
    inner = block.outfcn
    block.outfcn = lambda t, x, u, p: calls.append(t) or inner(t, x, u, p)
    return calls


# ---------------------------------------------------------------------------
# Loops of small blocks
# ---------------------------------------------------------------------------

def ss_loop():
    """Plant and PI controller, both ct.ss, in feedback; the plant has
    D = 0, the controller D != 0 (a direct path from e to v)."""
    P = ct.ss([[0.0, 1.0], [-2.0, -0.5]], [[0.0], [1.0]], [[1.0, 0.0]], 0.0,
              name="P", inputs="u", outputs="y")
    K = ct.ss(-1.0, 1.0, 2.0, 0.5, name="K", inputs="e", outputs="v")
    return ct.interconnect([K, P], connections=[["P.u", "K.v"],
                                                ["K.e", "-P.y"]],
                           inplist=["K.e"], inputs="r", outlist=["P.y", "K.v"],
                           outputs=["y", "v"], name="ss_loop")


def test_statespace_blocks_in_feedback():
    loop = ss_loop()
    assert feedthrough(loop.syslist[1]).tolist() == [[False]]    # D = 0
    assert feedthrough(loop.syslist[0]).tolist() == [[True]]
    fast = scheduled_quietly(loop)
    assert fast.schedule_order == ["P", "K"]
    assert_same(respond(fast, 1.0, [0.2, 0.0, 0.0]),
                respond(loop, 1.0, [0.2, 0.0, 0.0]), exact=False)


def nonfeedthrough_loop():
    """An nlsys with a state and an output function of the state alone, in
    feedback with a static gain."""
    N = ct.nlsys(lambda t, x, u, p: -x + u,
                 lambda t, x, u, p: np.sin(x) + x**2,
                 states=1, inputs="u", outputs="y", name="N")
    K = ct.nlsys(None, lambda t, x, u, p: 3.0 * np.tanh(u), inputs="e",
                 outputs="v", name="K")
    loop = ct.interconnect([K, N], connections=[["N.u", "K.v"],
                                                ["K.e", "N.y"]],
                           inplist=["K.e"], inputs="r", outlist=["N.y"],
                           outputs="y", name="nf_loop")
    return loop, N, K


def test_nlsys_output_of_state_only_falls_back_unless_declared():
    loop, N, K = nonfeedthrough_loop()
    ref = respond(loop, -1.0, [0.5])
    # undeclared: python-control's iteration, with a warning
    with pytest.warns(ScheduleFallbackWarning, match="K, N"):
        fallback = scheduled(loop)
    assert fallback.schedule_order is None
    assert_same(respond(fallback, -1.0, [0.5]), ref)
    # declared: scheduled, each block once per right-hand side
    declare_feedthrough(N, False)
    fast = scheduled_quietly(loop)
    assert fast.schedule_order == ["N", "K"]
    assert_same(respond(fast, -1.0, [0.5]), ref)
    calls = count_calls(K)
    fast._update_params({})
    fast._rhs(0.0, np.array([0.3]), np.array([1.0]))
    assert len(calls) == 1


def test_static_feedthrough_chain_is_ordered():
    """r -> K1 -> K2 -> P, P.x -> K1, blocks listed against the order."""
    P = ct.nlsys(lambda t, x, u, p: -0.5 * x + u, None, states=1,
                 inputs="u", outputs="x", name="P")
    K1 = ct.nlsys(None, lambda t, x, u, p: u[0] - u[1], inputs=["r", "x"],
                  outputs="e", name="K1")
    K2 = ct.nlsys(None, lambda t, x, u, p: 2.0 * np.tanh(u), inputs="e",
                  outputs="u", name="K2")
    loop = ct.interconnect([K2, K1, P], inputs="r", outputs="x",
                           name="chain")       # wired by signal name
    fast = scheduled_quietly(loop)
    assert fast.schedule_order == ["K1", "K2"]
    assert_same(respond(fast, 1.0, [0.0]), respond(loop, 1.0, [0.0]))


@pytest.mark.parametrize("offset", [1.0, 0.0])
def test_true_algebraic_loop_behaves_as_python_control(offset):
    """a = b + offset, b = a: no solution for offset != 0 (python-control
    raises), the zero solution for offset = 0 (python-control accepts it)."""
    A = ct.nlsys(None, lambda t, x, u, p: u + offset, inputs="b",
                 outputs="a", name="A")
    B = ct.nlsys(None, lambda t, x, u, p: u, inputs="a", outputs="b",
                 name="B")
    P = ct.nlsys(lambda t, x, u, p: -x + u, None, states=1, inputs="a",
                 outputs="x", name="P")
    loop = ct.interconnect([A, B, P], inputs=[], outputs="x", name="alg")
    with pytest.warns(ScheduleFallbackWarning, match="A, B"):
        fast = scheduled(loop)
    if offset:
        for sys in (loop, fast):
            with pytest.raises(RuntimeError, match="algebraic loop"):
                respond(sys, np.zeros((0, len(T))), [1.0])
    else:
        a, b = respond(fast, np.zeros((0, len(T))), [1.0]), \
            respond(loop, np.zeros((0, len(T))), [1.0])
        assert_same(a, b)


def test_gains_in_the_connections():
    """Non-unit connection gains use python-control's matrix products."""
    P = ct.nlsys(lambda t, x, u, p: -x + u, None, states=["x"], inputs=["u"],
                 outputs=["x"], name="P")
    K = ct.nlsys(None, lambda t, x, u, p: 2.0 * u, inputs=["e"],
                 outputs=["v"], name="K")
    loop = ct.interconnect([P, K], connections=[["P.u", "K.v"],
                                                ["K.e", "-P.x"]],
                           inplist=["K.e"], inputs=["r"], outlist=["P.x"],
                           outputs=["y"])
    fast = scheduled_quietly(loop)
    resp = respond(fast, 1.0, 0.0, T=np.linspace(0, 20, 201))
    assert_same(resp, respond(loop, 1.0, 0.0, T=np.linspace(0, 20, 201)),
                exact=False)
    # closed loop x' = -x + 2 (r - x): steady state 2/3, rate 3
    assert resp.outputs[-1] == pytest.approx(2 / 3, rel=1e-12)


def test_set_maps_after_scheduling():
    loop = ss_loop()
    fast = scheduled_quietly(loop)
    X0 = [0.2, 0.0, 0.0]
    # rewire: the plant input gets 3 v instead of v
    M = loop.connect_map.copy()
    M[M == 1.0] = 3.0
    loop.set_connect_map(M.copy())
    fast.set_connect_map(M.copy())
    assert_same(respond(fast, 1.0, X0), respond(loop, 1.0, X0), exact=False)
    # in place: positive feedback on e
    loop.connect_map[loop.connect_map == -1.0] = 0.5
    fast.connect_map[fast.connect_map == -1.0] = 0.5
    assert_same(respond(fast, 1.0, X0), respond(loop, 1.0, X0), exact=False)
    # outputs: y doubled, v unchanged
    omap = loop.output_map.copy()
    omap[0] *= 2.0
    loop.set_output_map(omap.copy())
    fast.set_output_map(omap.copy())
    a, b = respond(fast, 1.0, X0), respond(loop, 1.0, X0)
    assert_same(a, b, exact=False)
    # the maps were copied: the original's edits did not reach the clone
    # through shared arrays (both were edited alike above), and a fresh
    # clone of the edited loop answers like the edited clone
    assert_same(respond(scheduled_quietly(loop), 1.0, X0), a, exact=False)


def test_scheduled_is_not_python_controls_input():
    with pytest.raises(TypeError, match="InterconnectedSystem"):
        scheduled(ct.ss(-1, 1, 1, 0))


# ---------------------------------------------------------------------------
# The Fig. 1 loop
# ---------------------------------------------------------------------------

@pytest.fixture(scope="module")
def loop_points(nominal_trim):
    rng = np.random.default_rng(3)
    pts = []
    for _ in range(20):
        x = nominal_trim.x + rng.normal(0, 1, 7) * [50, 0.01, 500, 0.01,
                                                    0.01, 0.1, 0.1]
        s = remark3_initial_state(x) + rng.normal(0, 1e-3, 18)
        pts.append((np.concatenate([x, s]),
                    np.concatenate([[15180.0, 112000.0], rng.normal(0, 1, 6)])))
    return pts


@pytest.mark.parametrize("backend", ["python", "numba"])
def test_fig1_schedule_equals_iteration(loop_points, backend):
    it = closed_loop("ndobc", 0.2, backend=backend, schedule=False)
    sc = scheduled_quietly(it)
    assert sc.schedule_order == ["controller"]
    for X, U in loop_points:
        assert sc.dynamics(0.0, X, U).tolist() == it.dynamics(0.0, X, U).tolist()
        assert sc.output(0.0, X, U).tolist() == it.output(0.0, X, U).tolist()


def test_fig1_signals_equal_python_controls_static_io(loop_points):
    """The schedule's internal signals are python-control's fixed point."""
    it = closed_loop("ndobc", schedule=False)
    sc = scheduled_quietly(it)
    ny = sum(s.noutputs for s in it.syslist)
    for X, U in loop_points[:5]:
        it._update_params({})
        sc._update_params({})
        ulist, ylist = it._compute_static_io(0.0, X, U)
        y = sc._signals(0.0, X, U)[:ny]
        assert y.tolist() == ylist[:ny].tolist()
        assert (it.connect_map @ y + it.input_map @ U).tolist() == \
            ulist.tolist()


def test_fig1_controller_evaluated_once(nominal_trim):
    X = np.concatenate([nominal_trim.x, remark3_initial_state(nominal_trim.x)])
    U = np.array([15180.0, 112000.0] + [0.0] * 6)

    def count(loop):
        calls = count_calls(next(s for s in loop.syslist
                                 if s.name == "controller"))
        loop._update_params({})
        loop._rhs(0.0, X, U)
        return len(calls)
    assert count(closed_loop("ndobc")) == 1
    assert count(closed_loop("ndobc", schedule=False)) == 3   # python-control


def nested(schedule_inner, schedule_outer):
    """The baseline loop behind a first-order command prefilter."""
    inner = closed_loop("baseline", schedule=schedule_inner)
    pre = ct.ss(-np.eye(2), np.eye(2), np.eye(2), np.zeros((2, 2)),
                inputs=["r_V", "r_h"], outputs=["yr_V", "yr_h"], name="pre")
    outer = ct.interconnect(
        [pre, inner], inputs=["r_V", "r_h", *DISTURBANCE_NAMES],
        outputs=["V", "h", "delta_e"], name="outer", check_unused=False)
    return (scheduled_quietly(outer) if schedule_outer else outer), inner


@pytest.mark.parametrize("schedule_outer", [False, True])
def test_scheduled_loop_nested_in_an_interconnect(nominal_trim,
                                                  schedule_outer):
    T2 = np.linspace(0.0, 3.0, 301)
    U = np.vstack([np.full(len(T2), 15180.0), np.full(len(T2), 112000.0),
                   np.zeros((6, len(T2)))])
    X0 = np.concatenate([[nominal_trim.x[0], nominal_trim.x[2]],
                         nominal_trim.x])
    ref, _ = nested(False, False)
    fast, inner = nested(True, schedule_outer)
    assert_same(respond(fast, U, X0, T2), respond(ref, U, X0, T2))
    # the nested loop runs its own schedule: one controller call for a
    # right-hand side of the outer system (whose inner outputs feed nothing)
    calls = count_calls(next(s for s in inner.syslist
                             if s.name == "controller"))
    fast._update_params({})
    fast._rhs(0.0, X0, U[:, 0])
    assert len(calls) == (1 if schedule_outer else 3)   # 3: python-control
    # the inner loop's feedthrough is worked out from its blocks: V and h
    # are plant states, delta_e reads the command directly
    ft = feedthrough(inner)
    rows = [inner.output_labels.index(n) for n in ("V", "h", "delta_e")]
    cols = [inner.input_labels.index(n) for n in ("yr_V", "d1")]
    assert ft[np.ix_(rows, cols)].tolist() == [[False, False], [False, False],
                                              [True, False]]


# ---------------------------------------------------------------------------
# python-control internals the schedule relies on
# ---------------------------------------------------------------------------

def test_python_control_internals_are_as_checked():
    loop = closed_loop("ndobc", schedule=False)
    check_internals(loop)                  # raises if anything changed
    fast = scheduled_quietly(loop)
    assert isinstance(fast, ScheduledInterconnect)
    # the closures python-control calls on a nested system reach the
    # scheduled evaluation, not the original's iteration
    assert fast.updfcn.__closure__[0].cell_contents is fast
    assert python_control_checked()          # compared as versions


def test_changed_internals_fail_loudly():
    loop = closed_loop("baseline", schedule=False)
    broken = scheduled_quietly(loop)
    broken.output_map = broken.output_map[:, :3]
    with pytest.raises(RuntimeError, match="checked against python-control"):
        check_internals(broken)
    del broken.connect_map
    with pytest.raises(RuntimeError, match="no attribute 'connect_map'"):
        check_internals(broken)


def test_plant_and_observer_outputs_are_state_slices():
    loop = closed_loop("ndobc")
    names = [s.name for s in loop.syslist]
    for block in ("plant", "ndo"):
        ft = feedthrough(loop.syslist[names.index(block)])
        assert not ft.any()
    ctrl = loop.syslist[names.index("controller")]
    assert feedthrough(ctrl).all()
    assert list(loop.state_labels[:7]) == [f"plant_{n}" for n in STATE_NAMES]
