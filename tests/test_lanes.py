"""The batch engine's lanes give every sample its own run, to the last bit.

simulate_batch runs full groups of LANES samples of a loop the lanes
support together (ahvctl.sim.lanes.run_lanes_k) and every other sample one
at a time (run_loop_k, itself bit for bit simulate()'s: tests/test_batch.py).
The lanes must change nothing: the same trajectories, inputs, failures,
failure times and messages, whichever lane a sample runs in, with the
thrust switch crossed (a lane's step then splits alone), disturbance
jumps (every lane splits), samples leaving the envelope while the others
go on, and idle lanes.
"""

from __future__ import annotations

import numpy as np
import pytest

from ahvctl.blocks.actuators import ActuatorLimits, SensorNoise
from ahvctl.blocks.faults import Fault
from ahvctl.model.codegen import compiled
from ahvctl.sim import batch
from ahvctl.sim.batch import simulate_batch
from ahvctl.sim.spec import LoopSpec
from ahvctl.studies.montecarlo import sample_perturbations
from test_batch import EARLY, FAILING, reference

LANES = compiled().module.LANES
THRUST_SWITCH = compiled().module.THRUST_SWITCH
#: Two full groups and a rest: samples of the box, the corner that leaves
#: the envelope (lane 2 of the first group) and the nominal plant.
P = sample_perturbations(2 * LANES + 1, "uniform", 0.25, 3)
P[2] = FAILING
P[-1] = 0.0


def _runs(scenario, controller, P, t_final, monkeypatch, **kw):
    """(with lanes, one at a time) of the same call."""
    monkeypatch.delenv("AHVCTL_LANES", raising=False)
    batch._RUNS.clear()
    lanes = simulate_batch(scenario, controller, P, t_final=t_final, **kw)
    monkeypatch.setenv("AHVCTL_LANES", "0")
    batch._RUNS.clear()
    one = simulate_batch(scenario, controller, P, t_final=t_final, **kw)
    monkeypatch.delenv("AHVCTL_LANES")
    batch._RUNS.clear()
    return lanes, one


def assert_same(a, b):
    for name in ("loop_states", "inputs", "commands", "effective"):
        x, y = getattr(a, name), getattr(b, name)
        assert np.array_equal(x, y, equal_nan=True), (
            f"{name}: largest difference "
            f"{np.nanmax(np.abs(x - y)):.3g}")
    assert list(a.status) == list(b.status)
    assert np.array_equal(a.t_fail, b.t_fail, equal_nan=True)
    assert a.messages == b.messages


def _crossed(states) -> int:
    """Runs whose beta crosses the thrust switch (a split step)."""
    beta = states[:, :, 5]
    return int(np.sum(np.any(beta >= THRUST_SWITCH, axis=1)
                      & np.any(beta < THRUST_SWITCH, axis=1)))


@pytest.mark.parametrize("controller", ["ndobc", "baseline", "naive"])
def test_lanes_equal_one_at_a_time(controller, monkeypatch):
    lanes, one = _runs("case2", controller, P, 40.0, monkeypatch)
    assert_same(lanes, one)
    # what the lanes had to handle: steps split at the thrust switch (a
    # lane's own split), and a sample that leaves the envelope in a group
    crossed = _crossed(one.states[:2 * LANES])
    assert crossed > 0
    assert one.status[2] == "envelope"
    assert (one.status[:2 * LANES] == "ok").sum() >= 2 * LANES - 2


def test_lanes_split_together_at_disturbance_jumps(monkeypatch):
    lanes, one = _runs(EARLY, "ndobc", P[:2 * LANES], 8.0, monkeypatch)
    assert_same(lanes, one)


def test_lanes_equal_simulate():
    """One group against the reference itself (python-control)."""
    batch._RUNS.clear()
    Q = P[:LANES]
    b = simulate_batch(EARLY, "baseline", Q, t_final=6.0)
    for i, row in enumerate(Q):
        X, de, bc, status, t_fail, msg = reference(EARLY, "baseline", row,
                                                   6.0)
        if status == "ok":
            assert b.status[i] == "ok"
            assert np.array_equal(b.states[i], X)
            assert np.array_equal(b.inputs[i, :, 0], de)
            assert np.array_equal(b.inputs[i, :, 1], bc)
        else:
            assert b.status[i] == "envelope"
            assert b.t_fail[i] == t_fail
            assert b.messages[i] == msg
    assert "envelope" in set(b.status) and "ok" in set(b.status)


def test_idle_lanes_and_a_failing_first_lane():
    """A group of fewer samples than lanes (the kernel's idle lanes)."""
    from ahvctl.model.equations import branch_constants

    batch._RUNS.clear()
    simulate_batch("case2", "ndobc", P[:1], t_final=40.0)
    (run,) = batch._RUNS.values()
    Q = np.vstack([FAILING, P[0]])
    consts = [tuple(np.array(c) for c in branch_constants(p)) for p in Q]
    m, nx = len(run.T), len(run.X0)
    bufs, prog, fy = run._buffers(2, m), np.zeros((2, 4)), np.zeros((2, nx))
    status = run._call_lanes(consts, bufs, prog, fy)
    for i in range(2):
        mine, p1, f1 = run._buffers(1, m), np.zeros(4), np.zeros(nx)
        code = run._call(*consts[i], [b[0] for b in mine], p1, f1)
        assert status[i] == code
        assert np.array_equal(prog[i], p1) and np.array_equal(fy[i], f1)
        rows = int(p1[0])
        for a, b in zip(bufs, mine):
            assert np.array_equal(a[i, :rows], b[0, :rows])
    assert list(status) == [1, 0]


def test_lanes_error_falls_back_to_one_at_a_time(monkeypatch):
    """An arithmetic error in a group: its samples run one at a time."""
    def fail(*args, **kw):
        raise ZeroDivisionError("division by zero")
    lanes, one = _runs(EARLY, "ndobc", P[:LANES], 4.0, monkeypatch)
    monkeypatch.setattr(batch._Run, "_call_lanes", fail)
    batch._RUNS.clear()
    fallback = simulate_batch(EARLY, "ndobc", P[:LANES], t_final=4.0)
    assert_same(fallback, one)
    assert_same(lanes, one)


@pytest.mark.parametrize("spec, used", [
    (LoopSpec(), True),
    (LoopSpec(controller="baseline"), True),
    (LoopSpec(controller="naive"), True),
    (LoopSpec(actuators=ActuatorLimits()), False),
    (LoopSpec(sensors=SensorNoise(seed=1)), False),
    (LoopSpec(faults=(Fault.parse("elevator-loss:0.5@10"),)), False),
    (LoopSpec(controller="lqi"), False),
])
def test_which_loops_the_lanes_run(spec, used, monkeypatch):
    batch._RUNS.clear()
    simulate_batch("nominal", spec, np.zeros((1, 7)), t_final=0.05)
    (run,) = batch._RUNS.values()
    assert run.lanes() is used
    monkeypatch.setenv("AHVCTL_LANES", "0")
    assert run.lanes() is False


def test_weights_out_of_order_run_one_at_a_time():
    """law_finish_unrolled takes the weights' rows in ascending order: a
    law whose rows are not distinct and ascending runs one at a time."""
    batch._RUNS.clear()
    simulate_batch("nominal", "naive", np.zeros((1, 7)), t_final=0.05)
    (run,) = batch._RUNS.values()
    a = dict(run.arrays)
    assert batch.lanes_apply(a)
    a["weights"] = run.arrays["weights"][::-1].copy()
    assert not batch.lanes_apply(a)
    a["weights"] = np.repeat(run.arrays["weights"][:1], 2, axis=0)
    assert not batch.lanes_apply(a)


def test_sampled_loop_runs_one_at_a_time():
    batch._RUNS.clear()
    simulate_batch("nominal", LoopSpec(sample_time=0.02), np.zeros((1, 7)),
                   t_final=0.1)
    (run,) = batch._RUNS.values()
    assert run.lanes() is False


def test_vectorised_restores_numba_config():
    import numba

    was = numba.config.SLP_VECTORIZE
    with batch._vectorised():
        assert numba.config.SLP_VECTORIZE == 1
    assert numba.config.SLP_VECTORIZE == was


def test_montecarlo_rows_are_the_same_with_lanes(tmp_path, monkeypatch):
    """A study's tasks are groups of four samples: the lanes run them, and
    the rows are those of one run at a time, byte for byte."""
    from ahvctl.studies import montecarlo

    assert montecarlo.BLOCK == LANES
    files = []
    for flag in ("1", "0"):
        monkeypatch.setenv("AHVCTL_LANES", flag)
        out = tmp_path / flag
        montecarlo.run_montecarlo(out, 2 * LANES + 1, t_final=30.0, seed=4,
                                  jobs=1, controllers=("ndobc", "baseline"),
                                  progress=False)
        files.append((out / "montecarlo.csv").read_bytes())
    assert files[0] == files[1]


def _lane_states(seed=0):
    """Four states of a perturbed case II run and their lane-minor form."""
    rng = np.random.default_rng(seed)
    batch._RUNS.clear()
    r = simulate_batch("case2", "ndobc", P[:1], t_final=30.0)
    rows = r.loop_states[0][rng.choice(len(r.time), LANES, replace=False)]
    return rows, np.ascontiguousarray(rows.T).ravel()


@pytest.mark.parametrize("compiled_code", [True, False])
def test_lane_kernels_equal_the_one_sample_kernels(compiled_code):
    """Every lane of x_calls_lanes, lie_terms_lanes, rhs_lanes,
    law_finish_lanes, law_finish_unrolled and ndo_update_lanes (with pow_k and with the
    library's pow) is the one-sample kernel's result for that sample, bit
    for bit: compiled (with the vectoriser on) and as plain Python."""
    from ahvctl.model.equations import branch_constants
    from ahvctl.blocks.controllers import Gains, law_coefficients
    from ahvctl.blocks.observer import ndo_gains

    m = compiled().module
    fn = (lambda f: f) if compiled_code else (lambda f: f.py_func)
    rows, X = _lane_states()
    c = [np.array(c) for c in branch_constants(P[0])]
    C1 = [c[0] if x[5] < THRUST_SWITCH else c[1] for x in rows]
    C = np.ascontiguousarray(np.array(C1).T).ravel()
    u = np.array([[0.01 * k, 0.2 + 0.01 * k] for k in range(LANES)])
    U = np.ascontiguousarray(u.T).ravel()
    d = np.linspace(-1e-3, 1e-3, 6)
    gvals = tuple(Gains().as_params().values())
    w = np.array(law_coefficients(gvals, "full")[1], dtype=float)
    from ahvctl.constants import NDO_L, NDO_LAMBDA
    k0, k1, k2 = (np.array(k) for k in ndo_gains(NDO_LAMBDA, NDO_L))
    yr = np.array([7850.0, 86000.0])
    with batch._vectorised():
        XC = np.empty(m.N_XC * LANES)
        fn(m.x_calls_lanes)(X, XC)
        LT = np.empty(m.N_LIE * LANES)
        fn(m.lie_terms_lanes)(X, C, XC, LT)
        F = np.empty(7 * LANES)
        fn(m.rhs_lanes)(X, U, d, C, XC, F)
        RES = np.zeros(4 * LANES)
        singular = fn(m.law_finish_lanes)(LT, yr, X, 7, LANES, 1,
                                          np.array(gvals), w.reshape(-1, 3),
                                          1e-9, RES, LANES)
        RESU = np.zeros(4 * LANES)      # the printed form of the lanes
        assert fn(m.law_finish_unrolled)(LT, yr, X, 7, LANES, 1,
                                         np.array(gvals), w.reshape(-1, 3),
                                         1e-9, RESU) == 0
        DYS = []
        for written_pow in (True, False):
            DYS.append(np.zeros(len(rows[0]) * LANES))
            fn(m.ndo_update_lanes)(X, 7, X, k0, k1, k2, F, DYS[-1], 7, LANES,
                                   written_pow)
    assert singular == 0
    for k, x in enumerate(rows):
        xc = np.empty(m.N_XC)
        fn(m.x_calls_to)(x, xc)
        assert np.array_equal(XC[k::LANES], xc)
        lt = np.empty(m.N_LIE)
        fn(m.lie_terms_to)(x, C1[k], xc, lt)
        assert np.array_equal(LT[k::LANES], lt)
        f = np.empty(7)
        fn(m.rhs_to)(x, u[k], d, C1[k], xc, f)
        assert np.array_equal(F[k::LANES], f)
        res = np.zeros(4)
        assert fn(m.law_finish_to)(lt, yr, x, 7, np.array(gvals),
                                   w.reshape(-1, 3), 1e-9, res) == 0
        assert np.array_equal(RES[k::LANES][[0, 1, 3]], res[[0, 1, 3]])
        assert np.array_equal(RESU[k::LANES][[0, 1, 3]], res[[0, 1, 3]])
        dy = np.zeros(len(x))
        fn(m.ndo_update_to)(x, 7, x, k0, k1, k2, f, dy, 7)
        for DY in DYS:      # the library's pow written out, the library's
            assert np.array_equal(DY[k::LANES][7:], dy[7:])


def _benchmark(name):
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parent.parent / "benchmarks" / name
    spec = importlib.util.spec_from_file_location(name[:-3], path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_bench_lanes_runs_and_compares(capsys):
    """benchmarks/bench_lanes.py (package internals): it runs, and finds
    the two paths bit for bit."""
    bench = _benchmark("bench_lanes.py")
    assert bench.main(["--repeat", "1", "--groups", "1", "--t-final", "2",
                       "--scenarios", "nominal",
                       "--controllers", "baseline,lqi"]) == 0
    out = capsys.readouterr().out
    assert "baseline" in out and " yes" in out and " NO" not in out
    assert "lqi" in out and "not run by the lanes" in out


def test_bench_montecarlo_rate_runs(capsys):
    """bench.py's Monte Carlo rate calls the study's task as it is."""
    _benchmark("bench.py").montecarlo_rate(n=5)
    assert "runs/s on one core" in capsys.readouterr().out
