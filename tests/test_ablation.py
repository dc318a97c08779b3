"""Each Fig. 2 disturbance component alone: runs against the linearised
closed loop's prediction (steady-state gain for constants, frequency
response at the sinusoid's frequency, a perfect estimate for NDOBC)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ahvctl.cli import main
from ahvctl.sim.scenarios import paper_disturbance
from ahvctl.studies.ablation import (
    COMPONENTS,
    component_scenario,
    predict,
    run_ablation,
)


@pytest.fixture(scope="module")
def rows():
    """Components switched on at 5 s, 60 s runs, errors over 40-60 s."""
    out = run_ablation(None, ("ndobc", "baseline", "naive"), t_final=60.0,
                       start=5.0, jobs=1)
    return {(r["component"], r["controller"]): r for r in out}


def test_components_add_up_to_the_paper_disturbance():
    T = np.linspace(0, 150, 3001)
    total = sum(c(T) for c in COMPONENTS.values())
    np.testing.assert_allclose(total, paper_disturbance(T), atol=1e-15)


@pytest.mark.parametrize("name", list(COMPONENTS))
@pytest.mark.parametrize("controller", ["baseline", "naive"])
def test_altitude_residual_is_the_linear_prediction(rows, name, controller):
    r = rows[name, controller]
    assert r["status"] == "ok"
    if r["predicted_h"] > 0.1:
        assert r["max_err_h"] == pytest.approx(r["predicted_h"], rel=0.03)
    else:        # cancelled where it enters (naive: d5, d6): what is left
        assert r["max_err_h"] < 0.3     # is the NDO's discretisation bias


def _perfect_estimate_amplitude_h():
    """|h| of NDOBC's steady oscillation under the d2 sinusoid (amplitude
    1e-3 at 0.2 pi rad/s) with a perfect estimate, assembled a second way:
    plant and control law wired by ``ct.interconnect``, the estimate w_hat
    = M d by hand (w2 = d2, w4 = d4 - d2: w_hat2 = d2, w_hat4 = -d2),
    linearised by ``ct.linearize`` at the commanded trim, and the gain read
    off python-control's frequency response."""
    import warnings

    import control as ct

    from ahvctl.blocks.controllers import controller_system
    from ahvctl.blocks.plant import plant_system
    from ahvctl.blocks.trim import trim
    from ahvctl.constants import INPUT_NAMES, STATE_NAMES
    cmd = (15180.0, 112000.0)
    tp = trim(*cmd)
    est = ct.ss(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((3, 0)),
                [[1.0], [1.0], [-1.0]], inputs=["v"],
                outputs=["d2", "w_hat2", "w_hat4"], name="est")
    conns = ([[f"c.{n}", f"plant.{n}"] for n in STATE_NAMES]
             + [[f"plant.{n}", f"c.{n}"] for n in INPUT_NAMES]
             + [["plant.d2", "est.d2"], ["c.w_hat2", "est.w_hat2"],
                ["c.w_hat4", "est.w_hat4"]])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")          # the unused inputs
        G = ct.interconnect([plant_system(), controller_system(
            "full", name="c"), est], connections=conns,
            inplist=["est.v", "c.yr_V", "c.yr_h"],
            inputs=["v", "yr_V", "yr_h"], outlist=["plant.h"], outputs=["h"])
    lin = ct.linearize(G, tp.x, [0.0, *cmd])
    w = 0.2 * math.pi
    return 1e-3 * float(ct.frequency_response(lin[0, 0], [w]).magnitude[0])


def test_the_d2_sinusoid_leaves_ndobc_its_oscillation(rows):
    """The mismatched gamma-channel sinusoid alone gives NDOBC's ~42 ft,
    as the linear loop with a perfect estimate predicts (eq. 24: Gamma
    decouples a mismatched disturbance only at zero frequency)."""
    r = rows["d2_sin", "ndobc"]
    by_ct = _perfect_estimate_amplitude_h()
    assert 40.0 < by_ct < 45.0                  # the ~42 ft above
    assert r["predicted_h"] == pytest.approx(by_ct, rel=1e-4)
    assert r["max_err_h"] == pytest.approx(r["predicted_h"], rel=0.03)
    # every other component alone leaves NDOBC below 0.3 ft, predicted ~0
    for name in COMPONENTS:
        if name != "d2_sin":
            assert rows[name, "ndobc"]["max_err_h"] < 0.3
            assert rows[name, "ndobc"]["predicted_h"] < 1e-5


def test_velocity_prediction_where_the_response_is_linear(rows):
    for name in ("d1", "d6", "d5_const"):
        r = rows[name, "baseline"]
        assert r["max_err_V"] == pytest.approx(r["predicted_V"], rel=0.03)


def test_bad_input():
    with pytest.raises(ValueError, match="unknown component 'd7'"):
        component_scenario("d7")
    with pytest.raises(ValueError, match="valid: ndobc, baseline, naive"):
        run_ablation(None, ("pid",))
    with pytest.raises(ValueError, match="must leave the 20 s window"):
        run_ablation(None, ("ndobc",), t_final=60.0)   # starts at 50/100 s


def test_prediction_is_zero_frequency_gain_for_constants():
    from ahvctl.analysis.linear import dc_gains
    from ahvctl.blocks.trim import trim
    g = dc_gains("full", trim(15180.0, 112000.0))["uncompensated"]
    c = COMPONENTS["d3"]
    assert predict("d3", "baseline")[1] == pytest.approx(
        abs(g[1, 2] * c.offset), rel=1e-6)
    assert math.isfinite(predict("d2_sin", "ndobc")[0])


def test_cli(tmp_path):
    assert main(["ablation", "--controllers", "baseline", "--t-final", "130",
                 "--jobs", "1", "--out", str(tmp_path)]) == 0
    text = (tmp_path / "ablation.csv").read_text().splitlines()
    assert text[0].startswith("component,controller,status,max_err_V")
    assert len(text) == 1 + len(COMPONENTS)
    assert (tmp_path / "ablation.png").stat().st_size > 10_000


def test_every_component_must_be_on_in_the_window():
    with pytest.raises(ValueError, match="start at up to 100 s"):
        run_ablation(None, ("ndobc",), t_final=110.0,
                     components=("d1", "d2_sin"))
    with pytest.raises(ValueError, match="no components given"):
        run_ablation(None, ("ndobc",), components=())
    with pytest.raises(ValueError, match="window = -1"):
        run_ablation(None, ("ndobc",), window=-1.0)
