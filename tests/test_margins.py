"""Stability margins at trim: the tools on analytic loops, the loop's
margins consistent (python-control's crossings against the eigenvalues),
and the nonlinear loop's simulated margins against the linear ones."""

from __future__ import annotations

import json
import math

import control as ct
import pytest

from ahvctl.analysis.margins import (
    BREAK_POINTS,
    delay_margin,
    loop_margins,
    margins_table,
    stable_gain_range,
)
from ahvctl.analysis.simulated_margins import converges as _converges
from ahvctl.cli import main


def test_tools_on_an_unstable_first_order_loop():
    """L = 2 / (s - 1): stable for k > 1/2 (GM low -6.02 dB, none above);
    |L(jw)| = 1 at w = sqrt(3) with phase -120 deg: PM 60 deg, delay
    margin (pi/3) / sqrt(3) = 0.6046 s."""
    L = ct.ss(1.0, 1.0, 2.0, 0.0, name="L")
    lo, hi = stable_gain_range(L)
    assert lo == pytest.approx(0.5, rel=1e-8) and hi >= 1e4
    assert delay_margin(L) == pytest.approx(math.pi / 3 / math.sqrt(3),
                                            rel=1e-4)


def test_tools_on_a_stable_third_order_loop():
    """L = 4 / (s + 1)^3: the closed loop s^3 + 3 s^2 + 3 s + 1 + 4k is
    stable (Routh) for 3 * 3 > 1 + 4k, i.e. k < 2; no lower limit."""
    L = ct.ss(ct.tf([4.0], [1, 3, 3, 1]))
    lo, hi = stable_gain_range(L)
    assert hi == pytest.approx(2.0, rel=1e-8) and lo <= 1e-4


@pytest.fixture(scope="module")
def table():
    return margins_table()


def test_every_break_point_is_consistent(table):
    """loop_margins raises if stability_margins' crossings contradict the
    eigenvalues; every break point of both designs gets through."""
    for c in ("baseline", "ndobc-ldo"):
        assert set(table[c]) == set(BREAK_POINTS) | {"inputs (simultaneous)"}
        for p in BREAK_POINTS:
            m = table[c][p]
            assert m["gain_margin_db_low"] < 0 < m["gain_margin_db_high"]
            assert m["delay_margin_s"] > 0


def test_known_margins_of_the_baseline(table):
    m = table["baseline"]
    # the elevator loop: 8 dB down, no upper limit, 62 deg, 0.52 s
    assert m["input delta_e"]["gain_margin_db_low"] == pytest.approx(
        -7.96, abs=0.02)
    assert m["input delta_e"]["gain_margin_db_high"] == math.inf
    # the throttle loop: +0.29 dB (3.4 %) destabilises the inversion of
    # the engine; its disk margin is tiny
    assert m["input beta_c"]["gain_margin_db_high"] == pytest.approx(
        0.29, abs=0.01)
    assert m["input beta_c"]["disk_margin_alpha"] < 0.05


def test_simultaneous_margin_is_below_each_single_loop(table):
    for c in ("baseline", "ndobc-ldo"):
        sim = table[c]["inputs (simultaneous)"]
        single = min(table[c][p]["disk_margin_alpha"]
                     for p in ("input delta_e", "input beta_c"))
        assert sim["disk_margin_alpha"] <= single * (1 + 1e-6)
        assert sim["disk_margin_alpha_unstructured"] <= \
            sim["disk_margin_alpha"] * (1 + 1e-6)


def test_actuator_dynamics_reduce_the_elevator_margins():
    from ahvctl.blocks.actuators import ActuatorLimits
    ideal = loop_margins("input delta_e")
    act = loop_margins("input delta_e", actuators=ActuatorLimits())
    assert act.delay_margin_s < ideal.delay_margin_s
    assert act.gain_margin_db_high < ideal.gain_margin_db_high


@pytest.mark.slow
def test_simulated_margins_of_the_baseline_agree_with_the_linear(table):
    """The nonlinear loop with a gain (or a delay) on one input converges
    just inside the linear margin and not just outside it."""
    m = table["baseline"]
    k_lo = m["input delta_e"]["stable_gain_range"][0]
    assert _converges("baseline", 0, 1.05 * k_lo)
    assert not _converges("baseline", 0, 0.95 * k_lo)
    k_hi = m["input beta_c"]["stable_gain_range"][1]
    assert _converges("baseline", 1, 1 + 0.9 * (k_hi - 1))
    assert not _converges("baseline", 1, 1 + 1.1 * (k_hi - 1) + 0.02)
    tau = m["input delta_e"]["delay_margin_s"]
    assert _converges("baseline", 0, 1.0, 0.95 * tau)
    assert not _converges("baseline", 0, 1.0, 1.05 * tau)


def test_cli_json_and_plot(tmp_path, capsys):
    png = tmp_path / "nichols.png"
    assert main(["margins", "--controller", "baseline", "--json", "--plot",
                 str(png)]) == 0
    data = json.loads(capsys.readouterr().out.replace("Infinity", "1e999"))
    row = data["baseline"]["input delta_e"]
    for key in ("gain_margin_db_low", "gain_margin_db_high",
                "phase_margin_deg", "delay_margin_s", "disk_margin_alpha",
                "gain_crossover_rad_s", "phase_crossovers_rad_s"):
        assert key in row
    assert png.stat().st_size > 20_000
    assert main(["margins", "--controller", "ndobc"]) == 1
