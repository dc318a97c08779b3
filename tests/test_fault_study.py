"""The fault study (ahvctl faults) and the --fault option of the commands."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

from ahvctl import Fault, LoopSpec
from ahvctl.cli import main
from ahvctl.errors import UnsupportedBlockError
from ahvctl.studies.faults import fault_controllers, fault_grid, run_faults


def run_main(args, capsys):
    try:
        status = main(list(args))
    except SystemExit as exc:
        status = exc.code
    return status, capsys.readouterr()


@pytest.mark.parametrize("text, match", [
    ("elevator-los:0.5@5", "kinds: elevator-loss, elevator-stuck"),
    ("elevator-loss:1.5@5", "must lie in [0, 1]"),
    ("sensor-bias:0.01@5", "unknown fault state '0.01'"),
    ("sensor-freeze@5", "needs state="),
    ("elevator-stuck@5+2", "cannot be ramped"),
    ("elevator-loss:abc@5", "KIND[:VALUE][@T[+RAMP]]"),
])
def test_a_bad_fault_string_is_one_line_naming_the_syntax(text, match,
                                                          capsys):
    status, out = run_main(["simulate", "--t-final", "1", "--fault", text],
                           capsys)
    lines = [ln for ln in out.err.splitlines() if ln.strip()]
    assert status == 2 and len(lines) == 1, out.err
    assert match in lines[0] and "--fault" in lines[0]


def test_simulate_with_faults_from_the_command_line(tmp_path, capsys):
    """--fault reaches the loop: the CSV's delta_e follows the healthy
    command, and a run with an elevator bias ends elsewhere than one
    without (the same command otherwise)."""
    base = ["simulate", "--t-final", "4", "--scenario", "nominal"]
    assert main(base + ["--out", str(tmp_path / "a.csv")]) == 0
    assert main(base + ["--fault", "elevator-bias:0.01@1", "--fault",
                        "sensor-drift:h=1@2", "--out",
                        str(tmp_path / "b.csv")]) == 0
    a = np.genfromtxt(tmp_path / "a.csv", delimiter=",", names=True)
    b = np.genfromtxt(tmp_path / "b.csv", delimiter=",", names=True)
    before = a["time"] <= 1.0
    assert np.array_equal(a["h"][before], b["h"][before])
    assert abs(a["h"][-1] - b["h"][-1]) > 0.3
    after = a["time"] > 1.0 + 1e-4
    assert np.all(a["delta_e"][after] != b["delta_e"][after])
    capsys.readouterr()


def test_the_linear_and_simulated_margins_refuse_faults_by_name():
    from ahvctl.analysis.margins import loop_margins
    from ahvctl.analysis.simulated_margins import perturbed_loop

    spec = LoopSpec(controller="baseline",
                    faults=(Fault("elevator-loss", 0.5, t=1),))
    with pytest.raises(UnsupportedBlockError, match="faults"):
        perturbed_loop(spec, 0)
    with pytest.raises(UnsupportedBlockError, match="faults"):
        loop_margins("input delta_e", spec=spec)


def test_the_grid_covers_every_kind_and_state():
    cases = fault_grid(60.0)
    assert cases[0].fault is None and cases[0].label == "none"
    kinds = {c.kind for c in cases[1:]}
    from ahvctl import FAULT_KINDS
    assert kinds == set(FAULT_KINDS)
    states = {c.fault.state for c in cases if c.kind == "sensor-bias"}
    assert states == {"V", "gamma", "h", "alpha", "q", "beta", "beta_dot"}
    assert {c.fault.t for c in cases if c.kind == "elevator-stuck"} == {
        10.0, 30.0, 60.0, 100.0}
    assert "ndobc-command" in fault_controllers()
    assert "baseline-command" not in fault_controllers()


def _rows(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_a_small_study_its_predictions_and_a_byte_identical_resume(
        tmp_path):
    """Sensor biases on two states for the baseline and NDOBC, 40 s runs:
    every row is there; the baseline's offset from an alpha bias matches
    the linearised loop's dc gain (an independent computation:
    ct.linearize of plant + NDI with a bias input); a V bias moves the true
    V by -b; a resumed study with its last rows removed rewrites the same
    file."""
    out = tmp_path / "f"
    kw = dict(controllers=["baseline", "ndobc"], t_final=40.0, t_fault=5.0,
              kinds=["sensor-bias"], actuators=None, jobs=1, figures=False)
    rows = run_faults(out, **kw)
    assert len(rows) == (1 + 3 * 7) * 2
    assert all(r["status"] == "ok" for r in rows)
    by = {(r["fault"], r["controller"]): r for r in rows}
    small = Fault("sensor-bias", 0.1 * math.pi / 180, t=5.0, state="alpha")
    r = by[(fault_grid(5.0, ["sensor-bias"])[4].label, "baseline")]
    assert r["state"] == "alpha" and r["level"] == 1.0
    # measured against the linear prediction (settled within 35 s: 2 %)
    assert r["end_err_h"] == pytest.approx(r["pred_err_h"], rel=0.03)
    assert abs(r["end_err_h"]) > 10.0            # a real offset
    v = by[("sensor-bias:V=11@5", "baseline")]
    assert v["end_err_V"] == pytest.approx(-11.0, abs=0.05)
    assert small.state == "alpha"
    text = (out / "faults.csv").read_bytes()
    summary = json.loads((out / "summary.json").read_text())
    assert len(summary["rows"]) == len(rows)
    assert "### sensor-bias" in (out / "report.md").read_text()
    # a torn study: drop the last five rows, resume
    lines = text.decode().splitlines(keepends=True)
    (out / "faults.csv").write_text("".join(lines[:-5]))
    rows2 = run_faults(out, resume=True, **kw)
    assert (out / "faults.csv").read_bytes() == text
    assert len(rows2) == len(rows)
    # another configuration into the same directory is refused
    from ahvctl.tools.runner import ConfigMismatch
    with pytest.raises(ConfigMismatch):
        run_faults(out, resume=True, **{**kw, "t_final": 30.0})


def test_the_command_writes_the_map(tmp_path, capsys):
    status, out = run_main(["faults", "--out", str(tmp_path), "--kinds",
                            "elevator-loss,throttle-stuck", "--t-final",
                            "20", "--fault-time", "5", "--jobs", "1"],
                           capsys)
    assert status == 0, out.err
    names = {p.name for p in tmp_path.iterdir()}
    assert {"faults.csv", "summary.json", "report.md",
            "faults_elevator-loss.png", "faults_throttle-stuck.png"} <= names
    rows = _rows(tmp_path / "faults.csv")
    # 1 healthy + 5 losses + the stuck time inside 20 s, x 3 controllers
    assert len(rows) == (1 + 5 + 1) * 3
    assert "ndobc-command" in out.out
    status, out = run_main(["faults", "--out", str(tmp_path / "x"),
                            "--controllers", "ndobc,frob"], capsys)
    assert status == 2 and "unknown controller(s) frob" in out.err
