"""Monte Carlo robustness: how likely is each design to fail?

A robustness claim over the paper's box ``|Delta| <= 0.25`` is a statement
about a distribution (the stochastic-robustness view: Stengel & Ray 1991;
Wang & Stengel judged NDI designs for this vehicle so).  This module
samples the seven relative perturbations, runs every sample with every
controller on the compiled batch engine (:mod:`ahvctl.sim.batch`), streams one
CSV row per run to ``montecarlo.csv`` as runs finish (:mod:`ahvctl.tools.runner`:
an interrupted study keeps every finished row, ``resume`` runs only what is
missing), and summarises:

* per controller: runs, failures, the probability of failure with its 95 %
  Wilson score interval, quantiles of the end errors;
* the share of each parameter in the variance of the altitude error and in
  failure: first-order Sobol indices estimated from the given samples
  (SALib's binned given-data estimator, Plischke 2010, which needs no
  special sampling design);
* figures: probability of failure with intervals, the failing samples in
  the plane of the two most influential parameters, histograms of the end
  errors.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from ..constants import DEFAULT_DT, PAPER_PERTURBATION_BOUND, PERTURBATION_NAMES
from ..errors import InputError, check_choice, check_choices
from ..sim.metrics import METRIC_FIELDS
from ..tools.files import write_atomic
from ..tools.lock import locks_output
from ..tools.memory import (
    BYTES_PER_COLUMN_ROW,
    check_memory,
    parallel_runs,
    run_bytes,
)
from ..tools.runner import RowFile, run_tasks, stop_signals
from ..tools.columns import Columns
from .random_faults import RandomFault, draw_faults, fault_columns, faults_of
from .records import (
    TEXT_FIELDS,
    batch_records,
    row_checks,
    study_spec,
    warm_batch,
)

__all__ = ["DISTRIBUTIONS", "sample_perturbations", "wilson_interval",
           "run_montecarlo", "summarize", "montecarlo_figures", "CSV_FIELDS",
           "CSV_TYPES", "FAULT_BINS", "fault_table"]

DISTRIBUTIONS = ("uniform", "normal")
#: Samples per task: the batch engine's lanes (ahvctl.sim.lanes) run four
#: at once, so a stopped study redoes at most four runs a worker (the
#: engine caches its set-up per process).  A study with random faults
#: has a loop per sample: one a task.
BLOCK = 4
_METRICS = [f for f in METRIC_FIELDS if f not in ("scenario", "controller")]
#: Columns of montecarlo.csv.
CSV_FIELDS = (("sample",) + PERTURBATION_NAMES
              + ("controller", "status", "t_fail", "max_err_V", "max_err_h")
              + tuple(_METRICS) + ("message",))
#: How each number of montecarlo.csv parses (the other fields are text).
CSV_TYPES = {f: int if f == "sample" else float for f in CSV_FIELDS
             if f not in TEXT_FIELDS}


def sample_perturbations(n: int, distribution: str = "uniform",
                         bound: float = PAPER_PERTURBATION_BOUND,
                         seed: int = 0) -> np.ndarray:
    """Random relative perturbations of the seven parameters.

    Parameters
    ----------
    n : int
        Number of samples (>= 1).
    distribution : {'uniform', 'normal'}
        Uniform in [-bound, bound], or normal with sigma = bound / 3
        truncated to [-bound, bound].
    bound : float
        In (0, 1): a relative perturbation of -1 would make a mass or an
        area zero.
    seed : int

    Returns
    -------
    ndarray (n, 7)
        Columns in the order of PERTURBATION_NAMES.
    """
    check_choice("distribution", distribution, DISTRIBUTIONS)
    if not (isinstance(n, (int, np.integer)) and n >= 1):
        raise InputError(f"the number of samples must be at least 1, got {n!r}")
    # the matrix and the sampler's temporaries (truncnorm: a few copies)
    check_memory(4 * int(n) * len(PERTURBATION_NAMES) * 8, f"{n} samples",
                 "draw fewer samples (--samples)")
    if not (math.isfinite(bound) and 0 < bound < 1):
        raise InputError(f"bound = {bound} must lie in (0, 1)")
    rng = np.random.default_rng(seed)
    shape = (int(n), len(PERTURBATION_NAMES))
    if distribution == "uniform":
        return rng.uniform(-bound, bound, shape)
    from scipy.stats import truncnorm
    return truncnorm.rvs(-3.0, 3.0, loc=0.0, scale=bound / 3.0, size=shape,
                         random_state=rng)


def wilson_interval(k: int, n: int, confidence_level: float = 0.95
                    ) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion k/n (95 % by
    default): scipy's ``binomtest(k, n).proportion_ci(method='wilson')``,
    exactly 0 below for k = 0 and exactly 1 above for k = n; (nan, nan)
    for n = 0."""
    if n <= 0:
        return (math.nan, math.nan)
    from scipy.stats import binomtest
    ci = binomtest(int(k), int(n)).proportion_ci(
        confidence_level=confidence_level, method="wilson")
    return (float(ci.low), float(ci.high))


def _task(task):
    """Run one block of samples with one controller: its CSV rows (the
    sweep's records, :func:`ahvctl.studies.records.batch_records`, under
    this study's column names)."""
    rows = []
    *task, drawn = task
    if drawn is not None:           # this sample's random faults
        names, values, random_faults = drawn
        spec = task[-1]
        task[-1] = spec.replace(faults=spec.faults
                                + faults_of(random_faults, values))
    for rec, _ in batch_records(*task):
        row = dict(rec)
        row["status"] = row.pop("outcome")
        row["max_err_V"] = row["max_error_last20_V"]
        row["max_err_h"] = row["max_error_last20_h"]
        if drawn is not None:
            row.update(zip(names, map(float, values)))
        rows.append(row)
    return rows


def _config(samples, distribution, bound, seed, scenario, controllers,
            t_final, dt, actuators, sensors, sensor_lag=None,
            faults=(), sampling=None, random_faults=()) -> dict:
    from dataclasses import asdict
    return {"command": "montecarlo", "samples": int(samples),
            "distribution": distribution, "bound": float(bound),
            "seed": int(seed), "scenario": scenario,
            "controllers": list(controllers), "t_final": float(t_final),
            "dt": float(dt),
            "actuators": None if actuators is None else asdict(actuators),
            "sensors": None if sensors is None else
            {**asdict(sensors), "std": dict(sensors.std),
             "bias": dict(sensors.bias)},
            **({"sensor_lag": dict(zip(sensor_lag.states,
                                       sensor_lag.tau_vector[
                                           sensor_lag.tau_vector > 0]))}
               if sensor_lag is not None else {}),
            **({"faults": [f.label() for f in faults]} if faults else {}),
            **({"random_faults": [f.label() for f in random_faults]}
               if random_faults else {}),
            **({"sampling": sampling} if sampling else {})}


def _sampling_of(spec) -> dict | None:
    """The sampled-data options of a study's loop (None: continuous)."""
    if not spec.sampled:
        return None
    return {"sample_time": spec.sample_time,
            "observer": spec.observer_method, "delay": spec.delay}


@locks_output("montecarlo study")
def run_montecarlo(out_dir, samples: int, *, distribution: str = "uniform",
                   bound: float = PAPER_PERTURBATION_BOUND, seed: int = 0,
                   scenario: str = "nominal",
                   controllers=("ndobc", "baseline", "naive"),
                   t_final: float = 100.0, dt: float = DEFAULT_DT,
                   jobs: int | None = None, scheduler: str | None = None,
                   resume: bool = False, actuators=None, sensors=None,
                   sensor_lag=None, faults=None,
                   sampling: dict | None = None, spec=None,
                   random_faults=(), progress: bool = True) -> Columns:
    """Run (or continue) a Monte Carlo study into ``out_dir``.

    Writes ``montecarlo.csv`` (streamed, then sorted by sample and
    controller), ``montecarlo.csv.config.json``, ``summary.json`` and the
    figures.  Returns the rows as :class:`~ahvctl.tools.columns.Columns`
    (a column per field of :data:`CSV_FIELDS`: numbers as arrays, text as
    arrays of strings; ``.row(i)``, ``.rows()``, ``.select(mask)``),
    read back from the sorted file, which a long study's parent holds at
    about 8 bytes a number.  The loop of every run: ``spec``
    (:class:`~ahvctl.sim.spec.LoopSpec`, its controller replaced by each of
    ``controllers``) or the settings ``actuators``, ``sensors``,
    ``sensor_lag``, ``faults`` and ``sampling`` (``sample_time=``,
    ``observer=``, ``delay=``: the sampled-data loop); it runs on the batch
    engine, which refuses what it cannot run by name.

    ``random_faults`` (:class:`~ahvctl.studies.random_faults.RandomFault`,
    or their text forms): faults drawn anew for each sample, the same for
    every controller (:func:`~ahvctl.studies.random_faults.draw_faults`),
    on top of ``faults``.  The rows then have the drawn values and times
    (``fault1_value``, ``fault1_t``, ...), the summary the probability of
    failure in five bins of each drawn range, and ``faults.png`` draws it.

    Raises
    ------
    ValueError
        Bad distribution, bound, sample count, controller or scenario.
    ahvctl.tools.runner.ConfigMismatch
        ``resume`` into a study of another configuration, or a non-empty
        results file without ``resume``.
    ahvctl.tools.runner.StudyInterrupted
        Stopped by SIGINT/SIGTERM (every finished row is on disk).
    """
    from ..sim.batch import SUPPORTED_PARTS, refuse_unsupported
    from ..sim.prepare import time_grid
    from ..sim.scenarios import get_scenario
    from ..sim.variants import loop_names, named_loops

    base = study_spec(spec, actuators=actuators, sensors=sensors,
                      sensor_lag=sensor_lag, faults=faults,
                      sampling=sampling)
    base.refuse("batch engine", SUPPORTED_PARTS)
    # the figures' modules now, not in the stop window at the end: a signal
    # during a compiled module's import is an ImportError, not a stop
    _load_plotting()
    check_choices("controller", controllers, loop_names(blocks=False))
    for c in controllers:                       # before any file is made
        refuse_unsupported(base.replace(**named_loops(blocks=False)[c]))
    get_scenario(scenario)
    T = time_grid(t_final, dt)
    if isinstance(samples, (int, np.integer)) and samples >= 1:
        runs = int(samples) * len(controllers)
        check_memory(runs * BYTES_PER_COLUMN_ROW + parallel_runs(jobs)
                     * run_bytes(len(T)), f"{runs} runs ({samples} samples x "
                     f"{len(controllers)} controllers)",
                     "run fewer samples (--samples), or split the study")
    P = sample_perturbations(samples, distribution, bound, seed)
    random_faults = tuple(f if isinstance(f, RandomFault)
                          else RandomFault.parse(f) for f in random_faults)
    extra = fault_columns(random_faults)
    drawn = draw_faults(random_faults, len(P), seed)
    fields = CSV_FIELDS[:-1] + extra + CSV_FIELDS[-1:]
    out = Path(out_dir)
    checks = row_checks(fields, P, controllers)
    if random_faults:
        checks["check"] = _drawn_check(checks["check"], extra, drawn)
    rowfile = RowFile(out / "montecarlo.csv", fields,
                      _config(samples, distribution, bound, seed, scenario,
                              controllers, t_final, dt, base.actuators,
                              base.sensors, base.sensor_lag, base.faults,
                              _sampling_of(base), random_faults),
                      resume=resume, **checks)
    done = rowfile.done(lambda r: (int(r["sample"]), r["controller"]))
    tasks = []
    for c in controllers:
        todo = [i for i in range(len(P)) if (i, c) not in done]
        spec_c = base.replace(**named_loops(blocks=False)[c])  # one a loop
        block = 1 if random_faults else BLOCK
        for start in range(0, len(todo), block):
            idx = todo[start:start + block]
            tasks.append((idx, P[idx], c, scenario, t_final, dt, spec_c,
                          (extra, drawn[idx[0]], random_faults)
                          if random_faults else None))
    total = len(P) * len(controllers)
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=total, initial=len(done), unit="run",
                   desc="montecarlo", dynamic_ncols=True)

    def on_result(k, rows):
        for row in rows:
            rowfile.append(row)
        if bar is not None:
            bar.update(len(rows))
    def on_lost(k):
        idx, P_k, c = tasks[k][0], tasks[k][1], tasks[k][2]
        rows = []
        for i, row in zip(idx, P_k):
            r = {"sample": i, **dict(zip(PERTURBATION_NAMES, map(float, row))),
                 "controller": c, "status": "worker_lost",
                 "t_fail": math.nan, "max_err_V": math.nan,
                 "max_err_h": math.nan,
                 "message": "the worker running this run died twice"}
            r.update({f: math.nan for f in _METRICS})
            r.update(zip(extra, map(float, drawn[i])))
            rows.append(r)
        return rows

    try:
        run_tasks(_task, tasks, on_result, jobs=jobs, scheduler=scheduler,
                  initializer=lambda: warm_batch(controllers),
                  on_lost=on_lost)
    except BaseException:
        rowfile.discard_if_empty()      # e.g. an unreachable scheduler
        raise
    finally:
        if bar is not None:
            bar.close()
        rowfile.close()
    order = {c: n for n, c in enumerate(controllers)}
    with stop_signals(total, total, "while writing the summary and figures"):
        rowfile.finish(lambda r: (int(r["sample"]), order[r["controller"]]),
                       rows=False)
        table = Columns.read(rowfile.path, fields,
                             {**CSV_TYPES, **dict.fromkeys(extra, float)},
                             count=rowfile.count)
        summary = summarize(table, controllers, config=rowfile.config,
                            random_faults=random_faults)
        write_atomic(out / "summary.json", json.dumps(summary, indent=2))
        if random_faults:
            write_atomic(out / "faults.md", fault_table(summary))
        montecarlo_figures(table, summary, out)
    return table


def fault_table(summary: dict) -> str:
    """The probability of failure by the random faults' draws, as a
    markdown table per drawn quantity (a row per controller, a column per
    bin: P(fail) and its 95 % Wilson interval)."""
    ctrls = list(summary["controllers"])
    config = summary.get("config") or {}
    labels = config.get("random_faults", [])
    out = [f"{summary['controllers'][ctrls[0]]['runs']} samples of the box "
           f"(|Delta| <= {config.get('bound', '?')}, "
           f"{config.get('distribution', '?')}, seed {config.get('seed', '?')}"
           f"), {config.get('t_final', '?')} s runs of the "
           f"{config.get('scenario', '?')} commands; random faults: "
           + ", ".join(f"`{x}`" for x in labels) + ".", ""]
    for name in summary["controllers"][ctrls[0]].get("by_fault", {}):
        edges = summary["controllers"][ctrls[0]]["by_fault"][name]["edges"]
        k, _, q = name.partition("_")
        what = "time [s]" if q == "t" else "value"
        out += [f"P(fail) by the drawn {what} of fault {k[len('fault'):]}:",
                "", "| controller | " + " | ".join(
                    f"[{a:.3g}, {b:.3g}{']' if i == len(edges) - 2 else ')'}"
                    for i, (a, b) in enumerate(zip(edges, edges[1:])))
                + " |", "|---" * len(edges) + "|"]
        for c in ctrls:
            b = summary["controllers"][c]["by_fault"][name]
            cells = ["-" if p is None else
                     f"{p:.3f} ({lo:.3f}-{hi:.3f}, {n})" for p, (lo, hi), n in
                     zip(b["p_fail"], [ci or (0, 0) for ci in b["p_fail_95"]],
                         b["runs"])]
            out.append(f"| {c} | " + " | ".join(cells) + " |")
        out.append("")
    out.append("Each cell: P(fail) (95 % Wilson interval, runs in the bin).")
    return "\n".join(out) + "\n"


def _drawn_check(check, names, drawn):
    """``check`` of :func:`~ahvctl.studies.records.row_checks`, also
    refusing a row whose drawn faults are not its sample's."""
    def both(row):
        problem = check(row)
        if problem:
            return problem
        i = int(row["sample"])
        for j, name in enumerate(names):
            v = float(row[name])
            if not (v == drawn[i, j] or (v != v and drawn[i, j] != drawn[i, j])):
                return (f"sample {i} has {name} = {row[name]}, the study's "
                        f"draw is {drawn[i, j]!r}")
        return None
    return both


def _load_plotting() -> None:
    """Import matplotlib (Agg) and pyplot now, before the figure stage."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.backends.backend_agg  # noqa: F401
    import matplotlib.pyplot  # noqa: F401


def _columns(rows) -> Columns:
    """The study's rows as columns (rows given as dicts of text are
    parsed)."""
    if isinstance(rows, Columns):
        return rows
    rows = list(rows)
    fields = list(rows[0]) if rows else list(CSV_FIELDS)
    return Columns.from_rows(rows, fields, {f: t for f, t in
                                            CSV_TYPES.items() if f in fields})


def summarize(rows, controllers, config: dict | None = None,
              random_faults=()) -> dict:
    """Per controller: runs, failures, probability of failure with its 95 %
    Wilson interval, quantiles of ``|end error|``; and first-order Sobol
    indices of the parameters for ``|e_h|`` (ok runs) and failure.  With
    ``random_faults``, also the probability of failure (with its interval)
    in :data:`FAULT_BINS` equal bins of each drawn value and time whose
    range is not a point (``by_fault``).

    ``rows``: the study's rows, as :class:`~ahvctl.tools.columns.Columns`
    (what :func:`run_montecarlo` returns) or as dicts of text (a
    ``csv.DictReader`` of ``montecarlo.csv``)."""
    table = _columns(rows)
    ranges = {}
    for k, rf in enumerate(random_faults, start=1):
        if rf.low.value is not None and rf.low.value < rf.high.value:
            ranges[f"fault{k}_value"] = (rf.low.value, rf.high.value)
        if rf.low.t < rf.high.t:
            ranges[f"fault{k}_t"] = (rf.low.t, rf.high.t)
    out = {"config": config, "controllers": {}}
    status = table["status"]
    for c in controllers:
        mine = table["controller"] == c
        n = int(mine.sum())
        good = mine & (status == "ok")
        fails = n - int(good.sum())
        lo, hi = wilson_interval(fails, n)
        entry = {"runs": n, "failures": fails,
                 "p_fail": fails / n if n else math.nan,
                 "p_fail_95": [lo, hi],
                 "failures_by_status": {
                     s: int((status[mine] == s).sum())
                     for s in sorted(set(status[mine]) - {"ok"})}}
        for key in ("end_error_V", "end_error_h", "max_err_h"):
            v = np.abs(table[key][good].astype(float))
            entry[f"abs_{key}_quantiles"] = {
                q: (float(np.quantile(v, float(q) / 100)) if v.size
                    else None) for q in ("50", "90", "99")}
        entry["sensitivity"] = _sensitivity(table.select(mine),
                                            table.select(good))
        if ranges:
            entry["by_fault"] = {
                name: _binned(table[name][mine].astype(float),
                              status[mine] != "ok", lo, hi)
                for name, (lo, hi) in ranges.items()}
        out["controllers"][c] = entry
    return out


#: Bins of a drawn fault value or time in the summary.
FAULT_BINS = 5


def _binned(x, failed, lo: float, hi: float) -> dict:
    """Runs, failures and P(fail) with its Wilson interval in FAULT_BINS
    equal bins of [lo, hi]."""
    edges = np.linspace(lo, hi, FAULT_BINS + 1)
    which = np.clip(np.searchsorted(edges, x, side="right") - 1, 0,
                    FAULT_BINS - 1)
    runs = [int((which == b).sum()) for b in range(FAULT_BINS)]
    fails = [int(((which == b) & failed).sum()) for b in range(FAULT_BINS)]
    return {"edges": [float(e) for e in edges], "runs": runs,
            "failures": fails,
            "p_fail": [f / n if n else None for f, n in zip(fails, runs)],
            "p_fail_95": [list(wilson_interval(f, n)) if n else None
                          for f, n in zip(fails, runs)]}


def _sensitivity(rs, ok) -> dict:
    """First-order Sobol indices of ``|e_h|`` over the ok runs and of the
    failure indicator over all runs, from the given samples (SALib's
    ``sobol_first``, the binned estimator of Var(E[Y | X_i]) / Var(Y) of
    Plischke 2010, with SALib's choice of the number of bins).  ``rs``,
    ``ok``: the runs as :class:`~ahvctl.tools.columns.Columns` (or dicts
    of text)."""
    from SALib.analyze.delta import sobol_first

    rs, ok = _columns(rs), _columns(ok)
    res = {}
    for name, subset, y in (
            ("abs_max_err_h", ok,
             lambda t: np.abs(t["max_err_h"].astype(float))),
            ("failure", rs,
             lambda t: (t["status"] != "ok").astype(float))):
        Y = y(subset) if len(subset) else np.array([])
        if len(subset) < 50 or np.ptp(Y) == 0:
            res[name] = None            # too few samples, or no variation
            continue
        X = np.column_stack([subset[k].astype(float)
                             for k in PERTURBATION_NAMES])
        N = len(Y)
        M = min(math.ceil(N ** (2 / (7 + math.tanh((1500 - N) / 500)))), 48)
        edges = np.linspace(0, N, M + 1)
        res[name] = {k: float(sobol_first(Y, X[:, i], edges))
                     for i, k in enumerate(PERTURBATION_NAMES)}
    return res


def montecarlo_figures(rows, summary, out_dir, dpi: int = 110) -> list[str]:
    """pfail.png, failures.png, end_errors.png in ``out_dir``."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    ctrls = list(summary["controllers"])
    paths = []
    fig, ax = plt.subplots(figsize=(6, 3.5))
    p = [summary["controllers"][c]["p_fail"] for c in ctrls]
    ci = np.array([summary["controllers"][c]["p_fail_95"] for c in ctrls])
    ax.errorbar(range(len(ctrls)), p, capsize=6, fmt="o",
                yerr=np.maximum(0.0, [np.array(p) - ci[:, 0],
                                      ci[:, 1] - np.array(p)]))
    ax.set_xticks(range(len(ctrls)), ctrls)
    ax.set_ylabel("probability of failure")
    n = summary["controllers"][ctrls[0]]["runs"]
    ax.set_title(f"{n} samples, 95 % Wilson intervals")
    fig.tight_layout()
    paths.append(str(out / "pfail.png"))
    fig.savefig(paths[-1], dpi=dpi)
    plt.close(fig)

    table = _columns(rows)
    fig, axes = plt.subplots(1, len(ctrls), figsize=(4 * len(ctrls), 3.8),
                             squeeze=False)
    for ax, c in zip(axes[0], ctrls):
        rs = table.select(table["controller"] == c)
        sens = summary["controllers"][c]["sensitivity"]
        s = sens.get("failure") or sens.get("abs_max_err_h") or {}
        pair = (sorted(s, key=s.get, reverse=True)[:2] if s
                else list(PERTURBATION_NAMES[:2]))
        X = np.column_stack([rs[k].astype(float) for k in pair])
        bad = rs["status"] != "ok"
        ax.scatter(X[~bad, 0], X[~bad, 1], s=3, c="0.7", label="ok")
        ax.scatter(X[bad, 0], X[bad, 1], s=6, c="C3", label="failed")
        ax.set_xlabel(pair[0])
        ax.set_ylabel(pair[1])
        ax.set_title(f"{c}: {bad.sum()} failures")
        ax.legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    paths.append(str(out / "failures.png"))
    fig.savefig(paths[-1], dpi=dpi)
    plt.close(fig)

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    for c in ctrls:
        ok = table.select((table["controller"] == c)
                          & (table["status"] == "ok"))
        for ax, key, unit in ((axes[0], "end_error_V", "ft/s"),
                              (axes[1], "end_error_h", "ft")):
            v = np.abs(ok[key].astype(float))
            v = v[v > 0]
            if v.size:
                ax.hist(np.log10(v), bins=50, histtype="step", label=c)
            ax.set_xlabel(f"log10 |{key}| [{unit}]")
    axes[0].set_ylabel("runs")
    axes[0].legend()
    fig.tight_layout()
    paths.append(str(out / "end_errors.png"))
    fig.savefig(paths[-1], dpi=dpi)
    plt.close(fig)

    binned = [name for name in
              summary["controllers"][ctrls[0]].get("by_fault", {})]
    if binned:
        fig, axes = plt.subplots(1, len(binned), squeeze=False,
                                 figsize=(4.5 * len(binned), 3.6))
        for ax, name in zip(axes[0], binned):
            for j, c in enumerate(ctrls):
                b = summary["controllers"][c]["by_fault"][name]
                e = np.array(b["edges"])
                mid = (e[:-1] + e[1:]) / 2 + (j - (len(ctrls) - 1) / 2) * (
                    e[1] - e[0]) * 0.08
                has = [p is not None for p in b["p_fail"]]
                p = np.array([v for v in b["p_fail"] if v is not None])
                ci = np.array([v for v in b["p_fail_95"] if v is not None])
                if p.size:
                    ax.errorbar(mid[has], p, capsize=3, fmt="o-", ms=4,
                                label=c, yerr=np.maximum(
                                    0.0, [p - ci[:, 0], ci[:, 1] - p]))
            k, _, q = name.partition("_")
            labels = (summary.get("config") or {}).get("random_faults", [])
            n = int(k[len("fault"):]) - 1
            kind = labels[n].partition(":")[0].partition("@")[0] \
                if n < len(labels) else k
            ax.set_xlabel(f"{kind}: drawn {'time [s]' if q == 't' else q}")
            ax.set_ylabel("probability of failure")
            ax.grid(True, alpha=0.3)
        axes[0, 0].legend(fontsize=8)
        faults = summary.get("config", {}) or {}
        fig.suptitle("P(fail) by the random fault's draw, 95 % Wilson "
                     "intervals: " + ", ".join(faults.get("random_faults",
                                                          [])), fontsize=9)
        fig.tight_layout()
        paths.append(str(out / "faults.png"))
        fig.savefig(paths[-1], dpi=dpi)
        plt.close(fig)
    return paths
