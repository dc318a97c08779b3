"""Section V claims on shortened horizons; the reproduce and simulate CLI."""

from __future__ import annotations

import csv
import json
import math
import subprocess
import sys

import numpy as np
import pytest

from ahvctl.cli import CSV_COLUMNS, main
from ahvctl.metrics import run_metrics, settling_time
from ahvctl.scenarios import (
    SCENARIOS, get_scenario, paper_disturbance, run_scenario,
    true_lumped_disturbance)


def sig(r, name):
    return np.asarray(r.outputs[list(r.output_labels).index(name)])


# ---------------------------------------------------------------------------
# Scenarios as data
# ---------------------------------------------------------------------------

def test_scenarios_defined_as_in_the_paper():
    assert set(SCENARIOS) == {"nominal", "disturbance", "case1", "case2"}
    for sc in SCENARIOS.values():
        assert sc.command == (15180.0, 112000.0) and sc.t_final == 150.0
    assert SCENARIOS["case1"].perturbations == 0.25
    assert SCENARIOS["case2"].perturbations == -0.25
    assert SCENARIOS["disturbance"].figure == "fig2"
    with pytest.raises(ValueError, match="valid: nominal, disturbance, case1, case2"):
        get_scenario("case3")


def test_paper_disturbance_values():
    d = paper_disturbance([10.0, 60.0, 102.5])
    np.testing.assert_allclose(d[:, 0], 0.0)
    np.testing.assert_allclose(d[:, 1], [-5, 0, 30, 0, 0, 0.5])
    t = 102.5
    np.testing.assert_allclose(d[:, 2], [-5, 0.001 * math.sin(0.2 * math.pi * t), 30,
                                         0.05, 0.2 + 0.1 * math.sin(0.3 * math.pi * t
                                                                    + math.pi), 0.5])


# ---------------------------------------------------------------------------
# Claims of Section V
# ---------------------------------------------------------------------------

@pytest.fixture(scope="module")
def disturbance_runs():
    return {c: run_scenario("disturbance", c, t_final=80.0)
            for c in ("ndobc", "baseline")}


def test_controllers_coincide_before_50s(disturbance_runs):
    """Nominal performance recovery: identical until the disturbance starts."""
    a, b = disturbance_runs["ndobc"], disturbance_runs["baseline"]
    before = a.time < 50.0
    np.testing.assert_array_equal(a.outputs[:9, before], b.outputs[:9, before])
    assert np.all(a.outputs[9:15, before] == 0.0)
    # ... and differ once it acts
    assert abs(sig(a, "h")[-1] - sig(b, "h")[-1]) > 100.0


def test_observer_tracks_lumped_disturbance(disturbance_runs):
    r = disturbance_runs["ndobc"]
    w = true_lumped_disturbance(r, None, paper_disturbance)
    late = r.time > 60.0
    what = r.outputs[9:15]
    for i in (0, 2, 5):                         # d1, d3, d6 act from 50 s
        assert np.abs(what[i, late] - w[i, late]).max() < 1e-3 * abs(w[i, -1])


def test_ndobc_recovers_commands_under_constant_disturbances(disturbance_runs):
    """With d1, d3, d6 from t = 50 s, NDOBC returns to the commands
    (the baseline does not) well before the sinusoids start at 100 s."""
    a, b = disturbance_runs["ndobc"], disturbance_runs["baseline"]
    eV, eh = sig(a, "V")[-1] - 15180, sig(a, "h")[-1] - 112000
    assert abs(eV) < 0.05 and abs(eh) < 0.5
    assert abs(sig(b, "h")[-1] - 112000) > 100 * max(abs(eh), 0.01)


@pytest.fixture(scope="module")
def case_runs():
    return {(sc, c): run_scenario(sc, c, t_final=60.0)
            for sc in ("case1", "case2") for c in ("ndobc", "baseline")}


@pytest.mark.parametrize("case", ["case1", "case2"])
def test_ndobc_end_errors_far_below_baseline(case_runs, case):
    sc = SCENARIOS[case]
    n = run_metrics(case_runs[case, "ndobc"], sc.command)
    b = run_metrics(case_runs[case, "baseline"], sc.command)
    # NDOBC's residual is the observer's discrete-time estimation bias
    # (case II at 60 s: 0.62 ft at dt = 0.01 s, 0.006 ft at 0.002 s,
    # 0.001 ft at 0.001 s); the baseline's offsets are 80-145 ft
    assert abs(n.end_error_h) < 1.0 and abs(n.end_error_V) < 0.05
    assert abs(b.end_error_h) > 50.0
    assert abs(n.end_error_h) < 0.01 * abs(b.end_error_h)


def test_case2_is_hardest_for_the_baseline(case_runs):
    e1 = abs(sig(case_runs["case1", "baseline"], "h")[-1] - 112000)
    e2 = abs(sig(case_runs["case2", "baseline"], "h")[-1] - 112000)
    assert e2 > 1.5 * e1
    # settles to an offset rather than diverging (a departure from the paper)
    h = sig(case_runs["case2", "baseline"], "h")
    assert abs(h[-1] - h[-1000]) < 1.0


# ---------------------------------------------------------------------------
# Metrics against analytic answers
# ---------------------------------------------------------------------------

class _Fake:
    """A response whose V error is 120 e^{-t} and h error -2000 e^{-t/2}."""

    def __init__(self, T):
        self.time = T
        self.output_labels = ["V", "h", "delta_e", "beta_c"]
        self.outputs = np.vstack([15180 - 120 * np.exp(-T),
                                  112000 - 2000 * np.exp(-T / 2),
                                  0.1 * np.sin(T), 0.2 + 0.1 * np.cos(T)])


def test_metrics_analytic():
    T = np.linspace(0, 30, 30001)
    m = run_metrics(_Fake(T), (15180.0, 112000.0))
    assert m.iae_V == pytest.approx(120 * (1 - math.exp(-30)), rel=1e-6)
    assert m.iae_h == pytest.approx(4000 * (1 - math.exp(-15)), rel=1e-6)
    assert m.settle_V == pytest.approx(math.log(50), abs=2e-3)     # 2 % band
    assert m.settle_h == pytest.approx(2 * math.log(50), abs=2e-3)
    assert m.peak_abs_delta_e == pytest.approx(0.1, abs=1e-6)
    assert (m.beta_c_min, m.beta_c_max) == pytest.approx((0.1, 0.3), abs=1e-6)
    assert m.end_error_V == pytest.approx(-120 * math.exp(-30))
    assert math.isnan(settling_time(T, np.ones_like(T), 0.5))   # never settles


# ---------------------------------------------------------------------------
# CLI
# ---------------------------------------------------------------------------

def test_cli_simulate_csv_and_plot(tmp_path, capsys):
    out, png = tmp_path / "run.csv", tmp_path / "run.png"
    assert main(["simulate", "--scenario", "disturbance", "--controller",
                 "baseline", "--t-final", "2", "--dt", "0.02", "--out",
                 str(out), "--plot", str(png)]) == 0
    with open(out) as fh:
        rows = list(csv.reader(fh))
    assert tuple(rows[0]) == CSV_COLUMNS
    assert len(rows) == 1 + 101                     # one row per step
    data = np.array(rows[1:], dtype=float)
    assert data[-1, 0] == pytest.approx(2.0)
    np.testing.assert_array_equal(data[:, 10:], 0.0)  # no observer: w_hat = 0
    assert png.stat().st_size > 10_000
    assert "end error" in capsys.readouterr().out


def test_cli_reproduce_short(tmp_path, capsys):
    assert main(["reproduce", "--out", str(tmp_path), "--t-final", "3",
                 "--jobs", "2"]) == 0
    assert "nominal performance recovery" in (tmp_path / "claims.md").read_text()
    for f in ("fig2.png", "fig3.png", "fig4.png", "fig2_observer.png"):
        assert (tmp_path / f).stat().st_size > 10_000
    with open(tmp_path / "metrics.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [(r["scenario"], r["controller"]) for r in rows] == [
        (s, c) for s in ("disturbance", "case1", "case2")
        for c in ("ndobc", "baseline")]
    js = json.loads((tmp_path / "metrics.json").read_text())
    assert len(js) == 6 and "iae_h" in js[0]
    text = capsys.readouterr().out
    assert "[6/6]" in text and "total time" in text


@pytest.mark.parametrize("args, match", [
    (["simulate", "--scenario", "case3"], "invalid choice: 'case3'"),
    (["simulate", "--scenario", "case1", "--controller", "pid"],
     "choose from 'ndobc', 'baseline', 'naive'"),
    (["simulate", "--scenario", "case1", "--t-final", "0"], "must be positive"),
    (["simulate", "--scenario", "case1", "--t-final", "inf"], "not a finite"),
    (["simulate", "--scenario", "case1", "--t-final", "10", "--dt", "0.3"],
     "does not divide"),
    (["reproduce", "--out", "x", "--dt", "-1"], "must be positive"),
    (["reproduce"], "--out"),
])
def test_cli_errors(args, match):
    res = subprocess.run([sys.executable, "-m", "ahvctl.cli", *args],
                         capture_output=True, text=True, timeout=120,
                         check=False)
    assert res.returncode != 0
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and match in lines[0], res.stderr
