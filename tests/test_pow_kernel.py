"""ahvctl.tools.pow_kernel: the maths library's pow written out gives the
library's results bit for bit (compiled and as plain Python), and the
lanes use it only where that holds."""
import numpy as np
import pytest

from ahvctl.model.codegen import compiled
from ahvctl.sim import batch


def _library_agrees():
    if not batch.pow_port_exact():
        pytest.skip("pow_k is not this machine's library pow (not glibc's "
                    "x86-64 FMA build): the lanes call the library")


@pytest.mark.parametrize("y", [2.0 / 3.0, 0.5, 1.0 / 3.0, 2.5, -0.7])
def test_compiled_pow_k_is_the_library_pow(y):
    """400,000 arguments over every exponent, the observer's range and
    near 1: not one bit different (y = 2/3 is the observer's)."""
    _library_agrees()
    m = compiled().module
    rng = np.random.default_rng(7)
    bits = rng.integers(0x0010000000000000, 0x7ff0000000000000, 200000,
                        dtype=np.int64)
    xs = np.concatenate([bits.view(np.float64),
                         10.0 ** rng.uniform(-20, 8, 200000),
                         1.0 + np.arange(-500, 501) * 2.0 ** -52])
    if abs(y) > 1:      # keep |y ln x| < 512 (pow_k's range)
        xs = xs[np.abs(y * np.log(xs)) < 500]
    assert m.pow_mismatches_k(xs, y) == 0


def test_plain_pow_k_is_the_library_pow():
    """The plain-Python form (the multiply-adds exact with fractions)."""
    _library_agrees()
    from ahvctl.tools import pow_kernel as pk

    rng = np.random.default_rng(8)
    xs = list(10.0 ** rng.uniform(-12, 6, 400)) + [1.0, 1.0 + 2.0 ** -52,
                                                    1.0 - 2.0 ** -53, 0.5,
                                                    2.2250738585072014e-308,
                                                    1.7976931348623157e308]
    for x in xs:
        assert pk.float_bits(pk.pow_k(float(x), 2 / 3)) == pk.float_bits(
            float(x) ** (2 / 3)), x


def test_pow_k_range_and_the_library_for_the_rest():
    """pow_exact_range: positive normal floats only; the observer's update
    takes 0, subnormal, inf and nan errors to the library's results."""
    from ahvctl.tools import pow_kernel as pk

    assert pk.pow_exact_range(1.0) and pk.pow_exact_range(1e-300)
    for x in (0.0, 5e-324, 1e-310, np.inf, np.nan, -1.0):
        assert not pk.pow_exact_range(x)
    m = compiled().module
    from ahvctl.constants import NDO_L, NDO_LAMBDA
    from ahvctl.blocks.observer import ndo_gains

    L = m.LANES
    k0, k1, k2 = (np.array(k) for k in ndo_gains(NDO_LAMBDA, NDO_L))
    # errors xbar_hat - x of the six channels (x[XBAR_INDEX]): 0, a
    # subnormal, inf, nan, and two normal ones
    plant = [1.0, 0.0, 1.0, 1.0, 1.0, 0.0, 1.0]        # x[0:7]
    hat = [1.0, 1e-310, np.inf, np.nan, 4.0, -5e-324]   # xbar_hat
    x = np.zeros(25 * L)
    for j, v in enumerate(plant):
        x[j * L:(j + 1) * L] = v
    for i, v in enumerate(hat):
        x[(13 + i) * L:(14 + i) * L] = v
    F = np.zeros(7 * L)
    outs = []
    for written_pow in (True, False):
        out = np.zeros(25 * L)
        m._ndo_lanes_k(x, 7, k0, k1, k2, F, out, written_pow)
        outs.append(out)
    assert np.array_equal(outs[0], outs[1], equal_nan=True)


def test_lanes_with_the_library_pow_give_the_same_runs(monkeypatch):
    """AHVCTL_POW=library (the library's pow in the lanes): the same
    trajectories, bit for bit, as with pow_k."""
    from ahvctl.studies.montecarlo import sample_perturbations

    _library_agrees()
    P = sample_perturbations(4, "uniform", 0.25, 3)
    a = batch.simulate_batch("case2", "ndobc", P, t_final=8.0)
    monkeypatch.setenv("AHVCTL_POW", "library")
    b = batch.simulate_batch("case2", "ndobc", P, t_final=8.0)
    assert not batch.pow_port_exact()
    assert np.array_equal(a.loop_states, b.loop_states)


def test_bench_pow_runs_and_compares(capsys):
    """benchmarks/bench_pow.py runs, and finds both pows' bits the same."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parent.parent / "benchmarks" / \
        "bench_pow.py"
    spec = importlib.util.spec_from_file_location("bench_pow", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert module.main(["--repeat", "1", "--passes", "10"]) == 0
    out = capsys.readouterr().out
    assert out.count("same bits: yes") == 2 and "NO" not in out
