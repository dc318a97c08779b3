"""The model layer: one definition of each fact, checked against the paper.

The thrust switch, the xbar rows, the nominal constants, the envelope, the
decoupling criterion, the lumped disturbance, the layout of the generated
Lie terms and Gamma each have one home; these tests check each home
against an independent statement of the same fact (the paper's equations
written out here), and that the kernels' copy in ahvctl/blocks/kernels.py runs as
plain Python with the compiled kernels' results.
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from ahvctl import model
from ahvctl.analysis.linear import lumped_disturbance_map
from ahvctl.blocks.controllers import Gains, gamma_matrix, gamma_weights
from ahvctl.constants import (
    ENVELOPE,
    SINGULAR_RTOL,
    STATE_NAMES,
    THRUST_SWITCH_BETA,
    XBAR_INDEX,
    XBAR_NAMES,
)
from ahvctl.model.codegen import compiled
from ahvctl.tools.decoupling import decoupling_singular


def test_xbar_rows_and_p():
    assert XBAR_INDEX == (0, 1, 2, 3, 4, 6)          # every state but beta
    assert [STATE_NAMES[i] for i in XBAR_INDEX] == list(XBAR_NAMES)
    P = model.P_MATRIX
    assert P.shape == (7, 6) and P.sum() == 6 and not P[5].any()


def test_thrust_branch_is_decided_in_one_place():
    assert model.branch_index(THRUST_SWITCH_BETA - 1e-12) == 0
    assert model.branch_index(THRUST_SWITCH_BETA) == 1      # beta >= 1: high
    assert model.thrust_branch(0.5) == "low"
    assert model.thrust_switch(1.25) == pytest.approx(0.25)
    low, high = model.branch_constants()
    names = model.CONSTANT_NAMES
    # C_T continuous at the switch: 0.02576 = 0.0224 + 0.00336
    ct_low = low[names.index("cT_slope")] + low[names.index("cT_offset")]
    ct_high = high[names.index("cT_slope")] + high[names.index("cT_offset")]
    assert ct_low == pytest.approx(0.02576, rel=1e-15)
    assert ct_high == pytest.approx(0.02576, rel=1e-15)
    # the generated kernels test the same constant
    assert compiled().module.THRUST_SWITCH == THRUST_SWITCH_BETA


def test_relative_degrees_are_derived_and_the_layout_follows():
    cm = compiled()
    assert cm.relative_degrees == (3, 4)     # the paper: IRD of (V, h)
    L = cm.layout
    nz = sum(cm.relative_degrees)
    assert [L[k].stop - L[k].start for k in ("z", "B", "A", "Lp")] == \
        [nz, 2, 4, nz * 6]
    assert L["Lp"].stop == len(cm.lie_terms([15060.0, 0, 110000.0, 0.03, 0,
                                             0.2, 0], model.branch_constants()[0]))


def test_gamma_table_is_eq18(nominal_trim):
    """Gamma of eq. (18) written out by hand against the shared table."""
    g = Gains()
    rng = np.random.default_rng(0)
    Lp = rng.normal(size=(7, 6))
    full = -np.vstack([g.c11 * Lp[0] + g.c12 * Lp[1] + Lp[2],
                       g.c21 * Lp[3] + g.c22 * Lp[4] + g.c23 * Lp[5] + Lp[6]])
    np.testing.assert_allclose(gamma_matrix(Lp, g, "full"), full,
                               rtol=1e-15, atol=1e-15)
    np.testing.assert_array_equal(gamma_matrix(Lp, g, "naive"),
                                  -np.vstack([Lp[2], Lp[6]]))
    assert gamma_weights(g, "none") == ()
    with pytest.raises(ValueError, match="valid: full, naive, none"):
        gamma_weights(g, "partial")


def test_lumped_disturbance_map_is_eq12(nominal_trim):
    """w = p^T (F(d) - F(0)): identity, but alpha' carries d4 - d2."""
    M = lumped_disturbance_map(nominal_trim)
    expected = np.eye(6)
    expected[3, 1] = -1.0
    np.testing.assert_allclose(M, expected, atol=1e-12)


def test_lumped_disturbance_of_a_perturbation(nominal_trim):
    """D_I alone scales q' by 1/(1 + D_I): w5 = q'_true - q'_nominal."""
    x = nominal_trim.x + np.array([0, 0, 0, 0.01, 0, 0, 0])   # off trim
    u = nominal_trim.u
    F = np.array(compiled().rhs(x.tolist(), u.tolist(), [0.0] * 6,
                                model.branch_constants()[0]))
    w = model.lumped_disturbance(x, u, perturbations={"D_I": 0.25})
    np.testing.assert_allclose(w, [0, 0, 0, 0, F[4] / 1.25 - F[4], 0],
                               rtol=1e-12, atol=1e-15)


def test_envelope_violation_names_the_state():
    x = [15060.0, 0.0, 110000.0, 0.03, 0.0, 0.2, 0.0]
    assert model.envelope_violation(x) is None
    x[3] = ENVELOPE["alpha"][1] + 0.01
    assert model.envelope_violation(x).startswith("alpha = 0.36 not in")
    assert model.envelope_bounds().tolist() == [
        *ENVELOPE["V"], *ENVELOPE["h"], *ENVELOPE["alpha"]]


def test_decoupling_criterion():
    # relative determinant of [[1, 0], [1, eps]] is eps / sqrt(1 + eps^2)
    for eps, singular in ((0.5 * SINGULAR_RTOL, True),
                          (2.0 * SINGULAR_RTOL, False)):
        A = [[1.0, 0.0], [1.0, eps]]
        assert decoupling_singular(eps, A) is singular
    assert decoupling_singular(float("nan"), [[1.0, 0.0], [0.0, 1.0]])


def test_kernels_module_runs_as_plain_python(nominal_trim):
    """ahvctl/blocks/kernels.py imported as a module (plain Python, _jit the
    identity) gives what its compiled copy in the generated module gives."""
    mod = compiled().module
    if not mod.HAVE_NUMBA:
        pytest.skip("numba not installed")
    from ahvctl.blocks import kernels as plain
    assert plain.plant_rhs_k is not mod.plant_rhs_k
    rng = np.random.default_rng(1)
    low, high = (np.array(c) for c in model.branch_constants())
    g = np.array(list(Gains().as_params().values()))
    weights = np.array(gamma_weights(Gains(), "full"))
    env = model.envelope_bounds()
    k = [np.full(6, v) for v in (3.0, 1.5, 1.1)]
    for n in range(10):
        x = nominal_trim.x + rng.normal(0, 1, 7) * [50, 0.01, 500, 0.01, 0.01,
                                                    0.1, 0.1]
        if n % 2:
            x[5] = 1.2
        u = np.concatenate([rng.normal(0, 0.05, 2), rng.normal(0, 1, 6)])
        s = rng.normal(0, 1e-2, 18)
        assert plain.plant_rhs_k(x, u, low, high).tolist() == \
            mod.plant_rhs_k(x, u, low, high).tolist()
        uu = np.concatenate([x, u[:2]])
        assert plain.ndo_rhs_k(s, uu, *k, low, high).tolist() == \
            mod.ndo_rhs_k(s, uu, *k, low, high).tolist()
        args = (x, np.array([15180.0, 112000.0]), s[:6], g, weights, low,
                high, env, SINGULAR_RTOL)
        assert plain.control_law_k(*args).tolist() == \
            mod.control_law_k(*args).tolist()


@pytest.mark.slow
def test_import_does_no_work_and_survives_OO(tmp_path):
    """`import ahvctl` generates no code (an empty cache stays empty) and
    works with docstrings stripped."""
    code = ("import sys, ahvctl, ahvctl.sim.loop; "
            "assert 'sympy' not in sys.modules, 'sympy imported'; "
            "assert 'numba' not in sys.modules, 'numba imported'; "
            "print(len(ahvctl.sim.loop.DIAGRAM))")
    env = {"XDG_CACHE_HOME": str(tmp_path), "PATH": "/usr/bin:/bin"}
    for flags in ([], ["-OO"]):
        out = subprocess.run([sys.executable, *flags, "-c", code], env=env,
                             capture_output=True, text=True, timeout=120)
        assert out.returncode == 0, out.stderr
        assert int(out.stdout) > 100
    assert not (tmp_path / "ahvctl").exists()
