"""Robustness sweeps: samples, outcomes, order, local vs Dask, the CLI."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest

from ahvctl.cli import main
from ahvctl.studies.sweep import (
    box_corners,
    box_samples,
    run_sweep,
    summary_table,
    sweep_figures,
    write_sweep_csv,
)


def test_corners():
    C = box_corners()
    assert C.shape == (128, 7)
    assert len({tuple(r) for r in C}) == 128
    assert set(np.unique(C)) == {-0.25, 0.25}
    assert np.all(C[0] == -0.25) and np.all(C[-1] == 0.25)   # case II, case I


@pytest.mark.parametrize("method", ["lhs", "sobol"])
def test_samples_reproducible_and_space_filling(method):
    a, b = box_samples(16, seed=3, method=method), box_samples(16, 3, method)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, box_samples(16, seed=4, method=method))
    assert a.shape == (16, 7) and np.all(np.abs(a) <= 0.25)
    if method == "lhs":     # one sample in each of the 16 strata per axis
        strata = np.floor((a + 0.25) / 0.5 * 16).astype(int)
        for k in range(7):
            assert sorted(strata[:, k]) == list(range(16))


@pytest.mark.parametrize("kwargs, match", [
    (dict(n=0), "positive integer"), (dict(n=4, method="grid"), "lhs, sobol")])
def test_bad_samples(kwargs, match):
    with pytest.raises(ValueError, match=match):
        box_samples(**kwargs)


@pytest.fixture(scope="module")
def small_sweep():
    """Corners 0 (case II), 5 and 127 (case I), 20 s, in-process."""
    return run_sweep(box_corners()[[0, 5, 127]], ("ndobc", "baseline"),
                     t_final=20.0, jobs=1)


def test_sweep_records_and_failures(small_sweep):
    recs = small_sweep.records
    assert [(r["sample"], r["controller"]) for r in recs] == [
        (i, c) for i in range(3) for c in ("ndobc", "baseline")]
    by = {(r["sample"], r["controller"]): r for r in recs}
    # corner 5 (D_cbar, D_CMa = +0.25, the rest -0.25) drives the baseline
    # out of the envelope; the sweep records it and goes on
    failed = by[1, "baseline"]
    assert failed["outcome"] == "envelope"
    assert 0.0 < failed["t_fail"] < 20.0
    assert math.isnan(failed["end_error_h"])
    assert "envelope" in failed["message"]
    assert by[1, "ndobc"]["outcome"] == "ok"
    # corner 0 is the paper's case II: same end error as the scenario run
    from ahvctl.sim.metrics import run_metrics
    from ahvctl.sim.scenarios import SCENARIOS, run_scenario
    ref = run_metrics(run_scenario("case2", "baseline", t_final=20.0),
                      SCENARIOS["case2"].command)
    assert by[0, "baseline"]["end_error_h"] == ref.end_error_h
    assert (0, "ndobc") in small_sweep.traces
    assert (1, "baseline") not in small_sweep.traces


def test_summary_table(small_sweep):
    rows = {r["controller"]: r for r in summary_table(small_sweep)}
    assert rows["baseline"]["runs"] == 3 and rows["baseline"]["failures"] == 1
    assert rows["ndobc"]["failures"] == 0
    ends = [abs(r["end_error_h"]) for r in small_sweep.records
            if r["controller"] == "ndobc"]
    assert rows["ndobc"]["worst_h"] == max(ends)
    assert rows["ndobc"]["median_h"] == float(np.median(ends))


def test_parallel_equals_serial(small_sweep):
    par = run_sweep(box_corners()[[0, 5, 127]], ("ndobc", "baseline"),
                    t_final=20.0, jobs=2)
    assert par.records == small_sweep.records or all(
        _same(a, b) for a, b in zip(par.records, small_sweep.records))


def _same(a, b):
    return all((x == y) or (isinstance(x, float) and math.isnan(x)
                            and math.isnan(y)) for x, y in
               zip(a.values(), b.values())) and a.keys() == b.keys()


@pytest.mark.slow
def test_dask_cluster_equals_local():
    distributed = pytest.importorskip("dask.distributed")
    deltas = box_samples(3, seed=1)
    local = run_sweep(deltas, ("ndobc", "naive"), t_final=5.0, jobs=1)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1,
                                  processes=True, dashboard_address=None
                                  ) as cluster:
        remote = run_sweep(deltas, ("ndobc", "naive"), t_final=5.0,
                           scheduler=cluster.scheduler_address)
    assert len(remote.records) == 6
    assert all(_same(a, b) for a, b in zip(local.records, remote.records))
    assert summary_table(local) == summary_table(remote)


def test_csv_and_figures(small_sweep, tmp_path):
    write_sweep_csv(small_sweep, tmp_path / "sweep.csv")
    with open(tmp_path / "sweep.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 6
    assert {"D_m", "D_CMa", "controller", "outcome", "t_fail",
            "end_error_h", "iae_V"} <= set(rows[0])
    for name in sweep_figures(small_sweep, tmp_path):
        assert (tmp_path / name).stat().st_size > 10_000


def test_cli_sweep(tmp_path, capsys):
    assert main(["sweep", "--samples", "2", "--controllers", "ndobc",
                 "--t-final", "2", "--jobs", "1", "--out", str(tmp_path)]) == 0
    text = capsys.readouterr()
    assert "ndobc" in text.out and "2/2 runs" in text.err
    assert (tmp_path / "sweep.csv").exists()


@pytest.mark.parametrize("args, match", [
    (["sweep", "--out", "x"], "nothing to run"),
    (["sweep", "--corners", "--controllers", "ndobc,pid", "--out", "x"],
     "unknown controller(s) pid; valid: ndobc, baseline, naive"),
    (["sweep", "--corners", "--t-final", "-1", "--out", "x"],
     "must be positive"),
    (["sweep", "--corners", "--scenario", "case1", "--out", "x"],
     "invalid choice: 'case1'"),
])
def test_cli_sweep_errors(args, match, tmp_path, monkeypatch, capsys):
    """In this process (tests/test_cli.py runs the module entry point in a
    subprocess): a nonzero status and a one-line error."""
    monkeypatch.chdir(tmp_path)
    try:
        status = main(args)
    except SystemExit as exc:           # argparse's errors
        status = exc.code
    assert status not in (0, None)
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and match in lines[0], err
