"""Generated Lie derivatives against finite differences of lower levels.

Independent facts: h1 = V and h2 = h are exact; each level z[k+1] must be the
directional derivative of z[k] along the model's vector field, and the top
level must equal B + A u for the controls u; L_p z[k] is the directional
derivative along the columns of p.  These are checked by central differences
of the generated functions, and also along an open-loop trajectory integrated
with a tight-tolerance adaptive solver.  The cache: a miss writes one file
under $XDG_CACHE_HOME/ahvctl, a hit imports it without generating.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from ahvctl import model
from ahvctl.model import codegen

# Chain structure of z: (index in z, index of its derivative in the flat
# output): h1 -> Lf h1 -> Lf^2 h1 -> B1 ; h2 -> ... -> Lf^3 h2 -> B2
_CHAINS = [(0, 1), (1, 2), (3, 4), (4, 5), (5, 6)]
_TOPS = [(2, 0), (6, 1)]          # (z index, row of A/B)
SCALE = np.array([100.0, 0.01, 1000.0, 0.01, 0.01, 0.1, 0.1])


def _parts(cm, x, c):
    flat = np.array(cm.lie_terms(list(x), c))
    L = codegen.LIE_LAYOUT
    return (flat[L["z"]], flat[L["B"]], flat[L["A"]].reshape(2, 2),
            flat[L["Lp"]].reshape(7, 6))


def _directional(fun, x, v, eps):
    """Central difference of fun along direction v (in scaled units)."""
    step = eps * v
    return (np.asarray(fun(x + step)) - np.asarray(fun(x - step))) / (2 * eps)


@pytest.fixture(params=["low", "high"])
def point(request, nominal_trim):
    x = nominal_trim.x.copy()
    x += np.array([30.0, 0.002, 150.0, 0.004, -0.003, 0.0, 0.02])
    if request.param == "high":
        x[5] = 1.3
    c = model.constants_vector(None, model.thrust_branch(x[5])).tolist()
    return x, c


def test_z_starts_with_the_outputs(cm, point):
    x, c = point
    z, *_ = _parts(cm, x, c)
    assert z[0] == x[0] and z[3] == x[2]


def test_lie_chain_by_central_differences(cm, point):
    x, c = point
    z, B, A, _Lp = _parts(cm, x, c)
    u = np.array([0.01, 0.3])
    F = np.array(cm.rhs(list(x), list(u), [0.0] * 6, c))
    zfun = lambda xx: _parts(cm, xx, c)[0]
    dz = _directional(zfun, x, F, 1e-4)           # d/dt z along x' = F
    for k, kk in _CHAINS:   # below the relative degree: no u dependence
        assert dz[k] == pytest.approx(z[kk], rel=2e-6, abs=1e-9), \
            f"z[{k}] -> z[{kk}]"
    for k, row in _TOPS:
        assert dz[k] == pytest.approx(B[row] + A[row] @ u, rel=2e-6), \
            f"top of chain {row}"


def test_decoupling_matrix_by_differences_in_u(cm, point):
    x, c = point
    _z, _B, A, _Lp = _parts(cm, x, c)
    zfun = lambda xx: _parts(cm, xx, c)[0]
    for j in range(2):
        e = np.zeros(2)
        e[j] = 1.0
        G = (np.array(cm.rhs(list(x), list(e), [0.0] * 6, c))
             - np.array(cm.rhs(list(x), [0.0, 0.0], [0.0] * 6, c)))
        dz = _directional(zfun, x, G, 1e-3 / np.abs(G).max())
        np.testing.assert_allclose([dz[2], dz[6]], A[:, j], rtol=1e-5)
        # below the top of each chain L_g vanishes (IRD 3 and 4)
        np.testing.assert_allclose(dz[[0, 1, 3, 4, 5]], 0.0, atol=1e-7)


def test_Lp_by_central_differences(cm, point):
    x, c = point
    _z, _B, _A, Lp = _parts(cm, x, c)
    zfun = lambda xx: _parts(cm, xx, c)[0]
    for j, row in enumerate((0, 1, 2, 3, 4, 6)):
        e = np.zeros(7)
        e[row] = 1.0
        dz = _directional(zfun, x, e, 1e-4 * SCALE[row])
        np.testing.assert_allclose(dz, Lp[:, j], rtol=1e-5,
                                   atol=1e-9 * np.abs(Lp).max())
    # L_p h1 = e1 and L_p h2 = e3 exactly
    assert list(Lp[0]) == [1, 0, 0, 0, 0, 0]
    assert list(Lp[3]) == [0, 0, 1, 0, 0, 0]


def test_second_derivative_of_V_along_open_loop_trajectory(cm, nominal_trim):
    """L_f^2 h1 = d^2 V / dt^2 along x' = f + g u with constant u (IRD 3)."""
    c = model.constants_vector().tolist()
    u = list(nominal_trim.u + np.array([0.002, 0.05]))
    x0 = nominal_trim.x + np.array([20.0, 0.001, 0, 0.002, 0.001, 0, 0])
    sol = solve_ivp(lambda t, x: cm.rhs(list(x), u, [0.0] * 6, c),
                    (0, 2.0), x0, method="DOP853", rtol=1e-13, atol=1e-13,
                    dense_output=True)
    dt = 1e-2
    for t in (0.5, 1.0, 1.5):
        V = [sol.sol(t + k * dt)[0] for k in (-1, 0, 1)]
        d2V = (V[0] - 2 * V[1] + V[2]) / dt**2
        z = _parts(cm, sol.sol(t), c)[0]
        assert d2V == pytest.approx(z[2], rel=1e-4, abs=1e-6)
        hs = [sol.sol(t + k * 1e-3)[2] for k in (-1, 1)]
        assert (hs[1] - hs[0]) / 2e-3 == pytest.approx(z[4], rel=2e-6)


def _restore_module(name, module):
    if module is None:
        sys.modules.pop(name, None)
    else:
        sys.modules[name] = module


def _cached_files(root):
    return sorted((root / "ahvctl").glob("ahvctl_generated_*.py"))


@pytest.mark.slow
def test_source_is_readable_and_cached(cm, tmp_path, monkeypatch):
    """A cache miss generates the module once (sympy, ~6 s) and writes it
    under $XDG_CACHE_HOME/ahvctl; the next load imports that file without
    generating anything; the module's source is the code that runs."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.delenv("AHVCTL_NO_CACHE", raising=False)
    calls = []
    real_generate = codegen.generate_source

    def counted():
        calls.append(1)
        return real_generate()
    monkeypatch.setattr(codegen, "generate_source", counted)
    name = f"ahvctl_generated_{codegen._cache_key()}"
    saved = sys.modules.get(name)       # _load_module registers the module
    try:
        first = codegen._load_module()
        assert len(calls) == 1
        files = _cached_files(tmp_path)
        assert len(files) == 1 and Path(first.__file__) == files[0]
        stamp = files[0].stat().st_mtime_ns
        text = files[0].read_text()

        def fail():
            raise AssertionError("regenerated on a cache hit")
        monkeypatch.setattr(codegen, "generate_source", fail)
        second = codegen._load_module()
    finally:                            # the process keeps its own module
        _restore_module(name, saved)
    assert _cached_files(tmp_path) == files
    assert files[0].stat().st_mtime_ns == stamp
    assert Path(second.__file__) == files[0]
    # the cached file is what the process runs, and the text kept on
    # CompiledModel: same functions, same results (unless the sources were
    # edited since this process loaded its module: then the key differs)
    if name == cm.module.__name__:
        assert text == cm.source
    x = [15100.0, 0.01, 110500.0, 0.03, 0.002, 0.4, 0.01]
    u, d = [0.01, 0.35], [0.1, 0.0, 1.0, 0.0, 0.01, 0.0]
    c = model.constants_vector(0.1).tolist()
    assert second.rhs(x, u, d, c) == cm.rhs(x, u, d, c)
    assert second.lie_terms(x, c) == cm.lie_terms(x, c)


@pytest.mark.parametrize("how", ["AHVCTL_NO_CACHE", "unwritable"])
def test_no_cache_runs_in_memory(cm, tmp_path, monkeypatch, how):
    """With the cache bypassed, or a cache directory that cannot be
    created, the module is generated and executed in memory and nothing
    is written."""
    monkeypatch.setattr(codegen, "generate_source", lambda: cm.source)
    if how == "AHVCTL_NO_CACHE":
        monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
        monkeypatch.setenv("AHVCTL_NO_CACHE", "1")
    else:
        blocker = tmp_path / "file"
        blocker.write_text("not a directory")
        monkeypatch.setenv("XDG_CACHE_HOME", str(blocker))
        monkeypatch.delenv("AHVCTL_NO_CACHE", raising=False)
    name = f"ahvctl_generated_{codegen._cache_key()}"
    saved = sys.modules.get(name)
    try:
        module = codegen._load_module()
    finally:
        _restore_module(name, saved)
    assert module.__source__ == cm.source
    assert not hasattr(module, "__file__")
    assert sorted(p.name for p in tmp_path.iterdir()) == (
        [] if how == "AHVCTL_NO_CACHE" else ["file"])
    x = [15060.0, 0.0, 110000.0, 0.03, 0.0, 0.2, 0.0]
    c = model.constants_vector().tolist()
    assert module.rhs(x, [0.0, 0.2], [0.0] * 6, c) == \
        cm.rhs(x, [0.0, 0.2], [0.0] * 6, c)


def test_a_name_defined_twice_in_the_kernel_sources_is_refused():
    """Two kernel sources defining one function would bind every caller in
    the generated module to the last definition (a silent wrong kernel):
    the generator refuses it by name; today's sources define each once."""
    from ahvctl.model.generate import check_unique_names, generate_source

    check_unique_names(generate_source())
    twice = "def f(x):\n    return x\n\n\ndef g(x):\n    return x\n\n\n" \
            "def f(x):\n    return -x\n"
    from ahvctl.errors import AhvctlError
    with pytest.raises(AhvctlError, match="define f more than once"):
        check_unique_names(twice)
