"""Monte Carlo: sampling, intervals, streaming, stop and resume."""

from __future__ import annotations

import csv
import json
import math
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from ahvctl.cli import main
from ahvctl.studies.montecarlo import (
    CSV_FIELDS,
    run_montecarlo,
    sample_perturbations,
    wilson_interval,
)
from ahvctl.tools.runner import ConfigMismatch


def test_uniform_and_truncated_normal_samples():
    u = sample_perturbations(20000, "uniform", 0.25, seed=1)
    assert u.shape == (20000, 7) and np.abs(u).max() <= 0.25
    np.testing.assert_allclose(u.std(axis=0), 0.25 / math.sqrt(3), rtol=0.02)
    g = sample_perturbations(20000, "normal", 0.3, seed=1)
    assert np.abs(g).max() <= 0.3
    # sigma = B/3 truncated at 3 sigma: std = 0.9866 sigma
    np.testing.assert_allclose(g.std(axis=0), 0.1 * 0.98658, rtol=0.02)
    assert np.array_equal(sample_perturbations(5, seed=7),
                          sample_perturbations(5, seed=7))


@pytest.mark.parametrize("kwargs, match", [
    (dict(n=10, distribution="cauchy"), "valid: uniform, normal"),
    (dict(n=0), "at least 1"),
    (dict(n=10, bound=1.0), r"must lie in \(0, 1\)"),
    (dict(n=10, bound=-0.1), r"must lie in \(0, 1\)"),
])
def test_bad_sampling(kwargs, match):
    with pytest.raises(ValueError, match=match):
        sample_perturbations(**kwargs)


def test_wilson_interval_closed_forms():
    z2 = 1.959963984540054 ** 2
    assert wilson_interval(0, 40) == (0.0, pytest.approx(z2 / (40 + z2)))
    lo, hi = wilson_interval(40, 40)
    assert lo == pytest.approx(40 / (40 + z2)) and hi == 1.0
    lo, hi = wilson_interval(50, 100)          # symmetric about 1/2
    assert lo + hi == pytest.approx(1.0) and hi - lo == pytest.approx(
        2 * 1.959963984540054 * math.sqrt(0.25 / 100 + z2 / 4e4)
        / (1 + z2 / 100))


def read(path):
    with open(path) as fh:
        return list(csv.DictReader(fh))


def test_study_files_and_summary(tmp_path):
    rows = run_montecarlo(tmp_path, 60, t_final=15.0, seed=3, jobs=1,
                          controllers=("ndobc", "baseline"), progress=False)
    on_disk = read(tmp_path / "montecarlo.csv")
    assert on_disk == rows and list(on_disk[0]) == list(CSV_FIELDS)
    assert [(int(r["sample"]), r["controller"]) for r in rows] == [
        (i, c) for i in range(60) for c in ("ndobc", "baseline")]
    s = json.loads((tmp_path / "summary.json").read_text())
    for c, e in s["controllers"].items():
        mine = [r for r in rows if r["controller"] == c]
        k = sum(r["status"] != "ok" for r in mine)
        assert e["runs"] == 60 and e["failures"] == k
        assert e["p_fail_95"] == list(wilson_interval(k, 60))
        ok = [abs(float(r["end_error_h"])) for r in mine if r["status"] == "ok"]
        assert e["abs_end_error_h_quantiles"]["50"] == pytest.approx(
            float(np.median(ok)))
    for name in ("pfail.png", "failures.png", "end_errors.png"):
        assert (tmp_path / name).stat().st_size > 5000


def test_sensitivity_of_a_known_function():
    """Y = 10 + 3 D_m + 20 D_I^2 over uniform samples on [-B, B]
    (Var(3U) = 3 B^2, Var(U^2) = 4 B^4 / 45 for U uniform on [-B, B])."""
    from ahvctl.constants import PERTURBATION_NAMES
    from ahvctl.studies.montecarlo import _sensitivity
    X = sample_perturbations(5000, seed=4, bound=0.5)
    y = 10 + 3 * X[:, 0] + 20 * X[:, 1] ** 2      # > 0: |y| = y
    rows = [{**dict(zip(PERTURBATION_NAMES, map(str, x))), "status": "ok",
             "max_err_h": str(v)} for x, v in zip(X, y)]
    S = _sensitivity(rows, rows)["abs_max_err_h"]
    B = 0.5
    v0, v1 = 9 * B**2 / 3, 400 * 4 * B**4 / 45
    assert S["D_m"] == pytest.approx(v0 / (v0 + v1), abs=0.03)
    assert S["D_I"] == pytest.approx(v1 / (v0 + v1), abs=0.03)
    assert max(S[k] for k in PERTURBATION_NAMES[2:]) < 0.02


def test_refuses_to_mix_studies(tmp_path):
    run_montecarlo(tmp_path, 4, t_final=2.0, jobs=1, controllers=("ndobc",),
                   progress=False)
    with pytest.raises(ConfigMismatch, match="exists and is not empty"):
        run_montecarlo(tmp_path, 4, t_final=2.0, jobs=1,
                       controllers=("ndobc",), progress=False)
    with pytest.raises(ConfigMismatch, match="seed: recorded 0, now 5"):
        run_montecarlo(tmp_path, 4, t_final=2.0, jobs=1, seed=5,
                       controllers=("ndobc",), progress=False, resume=True)
    assert main(["montecarlo", "--samples", "4", "--t-final", "2",
                 "--controllers", "ndobc", "--bound", "0.3", "--resume",
                 "--out", str(tmp_path)]) == 1


def test_interrupted_and_resumed_equals_uninterrupted(tmp_path):
    """SIGINT mid-study: exit 130 within 5 s, no worker left, every
    finished row on disk; --resume then gives the uninterrupted file."""
    args = [sys.executable, "-m", "ahvctl.cli", "montecarlo", "--samples",
            "400", "--t-final", "40", "--seed", "2", "--jobs", "2",
            "--controllers", "ndobc,baseline"]
    whole, part = tmp_path / "whole", tmp_path / "part"
    env = dict(os.environ, MPLBACKEND="Agg")
    subprocess.run(args + ["--out", str(whole)], check=True, env=env,
                   capture_output=True, timeout=600)
    proc = subprocess.Popen(args + ["--out", str(part)], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            start_new_session=True)
    csv_path = part / "montecarlo.csv"
    deadline = time.time() + 120
    while time.time() < deadline:
        if csv_path.exists() and csv_path.read_text().count("\n") > 40:
            break
        time.sleep(0.05)
    t0 = time.time()
    os.killpg(proc.pid, signal.SIGINT)         # Ctrl-C: the process group
    _, err = proc.communicate(timeout=30)
    assert time.time() - t0 < 5
    assert proc.returncode == 130, err.decode()[-500:]
    assert b"--resume" in err
    rows = read(csv_path)
    assert 0 < len(rows) < 800
    # nobody of the study is left running
    out = subprocess.run(["pgrep", "-g", str(proc.pid)], capture_output=True)
    assert out.stdout.strip() == b""
    subprocess.run(args + ["--out", str(part), "--resume"], check=True,
                   env=env, capture_output=True, timeout=600)
    assert (part / "montecarlo.csv").read_text() == \
        (whole / "montecarlo.csv").read_text()
