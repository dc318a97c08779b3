"""The fast path (numba kernels, scheduled interconnect) changes nothing.

The scheduled interconnect alone is tested in tests/test_interconnect.py.

The reference is the pre-optimisation implementation, kept in the package:
plain-Python block functions (``backend='python'``) joined by
python-control's own iterating interconnect (``schedule=False``).
"""

from __future__ import annotations

import numpy as np
import pytest

from ahvctl.blocks.controllers import Gains, control_law, controller_system
from ahvctl.blocks.observer import _ndo_rhs, remark3_initial_state
from ahvctl.blocks.observer import ndo_gains as _gains
from ahvctl.constants import THRUST_SWITCH_BETA
from ahvctl.model import constants_vector
from ahvctl.model.codegen import compiled, resolve_backend
from ahvctl.sim.loop import closed_loop
from ahvctl.sim.scenarios import paper_disturbance
from ahvctl.sim.simulate import simulate

numba_only = pytest.mark.skipif(not compiled().module.HAVE_NUMBA,
                                reason="numba not installed")


def early_disturbance(T):
    """The paper's disturbance profile, shifted to start at t = 1 s (and
    its sinusoids at t = 3 s), so that a short run exercises the observer."""
    T = np.asarray(T, dtype=float)
    return paper_disturbance(np.where(T >= 3, T + 97, np.where(T >= 1, T + 49, T)))


@pytest.fixture(scope="module")
def random_points(nominal_trim):
    rng = np.random.default_rng(7)
    pts = []
    for k in range(40):
        x = nominal_trim.x + rng.normal(0, 1, 7) * [50, 0.01, 500, 0.01, 0.01,
                                                    0.1, 0.1]
        if k % 4 == 0:
            x[5] = 1.0 + abs(x[5])           # upper thrust branch too
        s = remark3_initial_state(x) + rng.normal(0, 1e-3, 18)
        pts.append((x, s, rng.normal(0, 0.05, 2), rng.normal(0, 1, 6)))
    return pts


# ---------------------------------------------------------------------------
# Kernels against the plain-Python reference, bit for bit
# ---------------------------------------------------------------------------

@numba_only
def test_generated_array_functions_equal_reference(random_points):
    mod = compiled().module
    for x, _, u, d in random_points:
        c = constants_vector(0.1, "low" if x[5] < 1 else "high")
        assert mod.rhs_a(x, u, d, c).tolist() == list(
            mod.rhs(x.tolist(), u.tolist(), d.tolist(), c.tolist()))
        assert mod.lie_terms_a(x, c).tolist() == list(
            mod.lie_terms(x.tolist(), c.tolist()))


@numba_only
def test_observer_kernel_equals_reference(random_points):
    mod = compiled().module
    k0, k1, k2 = (np.array(k) for k in _gains((3.0, 1.5, 1.1),
                                              (10, 0.01, 100, 0.5, 1, 5)))
    lo, hi = constants_vector(None, "low"), constants_vector(None, "high")
    for x, s, u, _ in random_points:
        uu = np.concatenate([x, u])
        ref = _ndo_rhs(0.0, s, uu, {})
        assert mod.ndo_rhs_k(s, uu, k0, k1, k2, lo, hi).tolist() == ref
    assert mod.THRUST_SWITCH == THRUST_SWITCH_BETA


@numba_only
@pytest.mark.parametrize("compensation", ["full", "naive", "none"])
def test_controller_kernel_equals_reference(random_points, compensation):
    fast = controller_system(compensation, backend="numba")
    ref = controller_system(compensation, backend="python")
    for x, s, _, _ in random_points:
        u = np.concatenate([x, [15180.0, 112000.0]]
                           + ([s[:6]] if compensation != "none" else []))
        a = np.asarray(fast.output(0.0, [], u))
        b = np.asarray(ref.output(0.0, [], u))
        assert a.tolist() == b.tolist()
        assert b.tolist() == list(control_law(
            0.0, x.tolist(), (15180.0, 112000.0),
            s[:6].tolist() if compensation != "none" else None,
            tuple(Gains().as_params().values()), compensation))


def test_backend_names():
    assert resolve_backend("python") == "python"
    with pytest.raises(ValueError, match="valid: numba, python"):
        resolve_backend("fortran")
    with pytest.raises(ValueError, match="valid: numba, python"):
        closed_loop("ndobc", backend="cython")


# ---------------------------------------------------------------------------
# Whole trajectories: fast path vs the pre-optimisation implementation
# ---------------------------------------------------------------------------

@pytest.mark.parametrize("controller, perturbations", [
    ("ndobc", None), ("ndobc", 0.25), ("baseline", -0.25), ("naive", None)])
def test_trajectories_match_reference(controller, perturbations):
    kwargs = dict(t_final=8.0, disturbance=early_disturbance)
    ref = simulate(loop=closed_loop(controller, perturbations, backend="python",
                                    schedule=False), **kwargs)
    new = simulate(loop=closed_loop(controller, perturbations), **kwargs)
    a, b = np.asarray(new.outputs), np.asarray(ref.outputs)
    assert np.abs(b[9:15]).max() > 0 or controller == "baseline"  # observer on
    rel = np.abs(a - b) / np.maximum(np.abs(b), 1e-300)
    assert np.all((rel <= 1e-9) | (np.abs(a - b) <= 1e-12)), rel.max()
    np.testing.assert_array_equal(np.asarray(new.states), np.asarray(ref.states))


def test_benchmark_fused_loop_still_builds():
    """benchmarks/bench.py uses package internals: its fused loop must
    still build and agree with simulate() (short run)."""
    import importlib.util
    from pathlib import Path
    path = Path(__file__).resolve().parent.parent / "benchmarks" / "bench.py"
    spec = importlib.util.spec_from_file_location("bench", path)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    a = bench.run_fused("case1", "ndobc", t_final=0.5)
    b = simulate("ndobc", t_final=0.5, perturbations=0.25)
    assert np.asarray(a.outputs[:9]).tolist() == \
        np.asarray(b.outputs[:9]).tolist()
