"""Robustness sweeps over the paper's uncertainty box.

The paper shows two corners of the seven-dimensional box ``|Delta| <= 0.25``
(all +0.25, all -0.25).  A sweep runs, for every sample of the box and
every chosen controller, one closed-loop run from the nominal trim with the
paper's commands (optionally under the Fig. 2 disturbances), and records
the metrics of :mod:`ahvctl.sim.metrics` and an *outcome*:

``ok``            the run finished;
``envelope``      the state left the model's envelope (diverging run);
``singular``      the decoupling matrix A(x) became singular;
``diverged``      the integration produced a non-finite state;
``non-finite``    the run finished but a signal is not finite;

with the time of the failure.  A failing run never stops the sweep.

Samples: :func:`box_corners` (all 2^7 = 128 corners) and
:func:`box_samples` (seeded Latin hypercube or scrambled Sobol points from
``scipy.stats.qmc``).  Runs go through the compiled batch engine
(:mod:`ahvctl.sim.batch`, default) or one :func:`ahvctl.simulate` each
(``engine='interconnect'``), with identical rows; they are spread over
local processes by default, or over a Dask cluster
(``scheduler='tcp://...'``); results come back in the order of the
samples, whatever ran them.
"""

from __future__ import annotations

import csv
import itertools
import math
import os
import sys
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from ..constants import PAPER_PERTURBATION_BOUND, PERTURBATION_NAMES
from ..errors import (
    EnvelopeError,
    InputError,
    SimulationError,
    SingularDecouplingError,
    check_choice,
)
from ..sim.metrics import METRIC_FIELDS
from ..sim.scenarios import get_scenario, run_scenario, warm_up
from ..tools.lock import locks_output
from ..tools.memory import (
    BYTES_PER_ROW,
    check_memory,
    parallel_runs,
    run_bytes,
)
from ..tools.solvers import DEFAULT_DT
from .records import (
    TRACE_STRIDE,
    batch_records,
    record,
    row_checks,
    study_spec,
    warm_batch,
)

__all__ = ["box_corners", "box_samples", "SweepResult", "run_sweep",
           "run_sweep_study", "load_sweep",
           "OUTCOMES", "ENGINES", "write_sweep_csv", "summary_table",
           "sweep_figures", "text_progress"]

OUTCOMES = ("ok", "envelope", "singular", "diverged", "non-finite",
            "worker_lost")
#: Every this many samples of a run are kept for the envelope figure.


def box_corners(bound: float = PAPER_PERTURBATION_BOUND) -> np.ndarray:
    """All 2^7 corners of the box ``|Delta_k| <= bound`` (128 x 7).

    Order: ``itertools.product((-bound, +bound), repeat=7)`` over
    :data:`~ahvctl.constants.PERTURBATION_NAMES`, so corner 0 is all
    ``-bound`` (the paper's case II) and corner 127 all ``+bound`` (case I).
    """
    return np.array(list(itertools.product((-bound, bound),
                                           repeat=len(PERTURBATION_NAMES))))


def box_samples(n: int, seed: int = 0, method: str = "lhs",
                bound: float = PAPER_PERTURBATION_BOUND) -> np.ndarray:
    """``n`` space-filling samples of the box (n x 7), reproducible by seed.

    Parameters
    ----------
    n : int
        Number of samples (>= 1).
    seed : int
        Seed of the generator.
    method : {'lhs', 'sobol'}
        Latin hypercube or scrambled Sobol (``scipy.stats.qmc``).
    bound : float
        Half-width of the box.
    """
    from scipy.stats import qmc

    if not (isinstance(n, (int, np.integer)) and n >= 1):
        raise InputError(f"number of samples must be a positive integer, "
                         f"got {n!r}")
    check_memory(2 * int(n) * len(PERTURBATION_NAMES) * 8, f"{n} samples",
                 "draw fewer samples (--samples)")
    d = len(PERTURBATION_NAMES)
    if method == "lhs":
        sampler = qmc.LatinHypercube(d=d, seed=seed)
    elif method == "sobol":
        sampler = qmc.Sobol(d=d, scramble=True, seed=seed)
    else:
        check_choice("sampling method", method, ("lhs", "sobol"))
    return qmc.scale(sampler.random(n), -bound, bound)


@dataclass
class SweepResult:
    """Results of a sweep, one row per (sample, controller), in order.

    Attributes
    ----------
    deltas : ndarray (n_samples, 7)
        The samples.
    records : list of dict
        One per run: ``sample``, the seven deltas, ``controller``,
        ``outcome``, ``t_fail`` and the metrics (NaN for failed runs).
    time : ndarray
        Times of the kept error traces.
    traces : dict
        ``{(sample, controller): (e_V, e_h)}`` on ``time`` (ok runs only).
    """

    deltas: np.ndarray
    records: list
    time: np.ndarray
    traces: dict = field(default_factory=dict)
    scenario: str = "nominal"

    def controllers(self) -> list[str]:
        return list(dict.fromkeys(r["controller"] for r in self.records))


#: Engines :func:`run_sweep` can run on.
ENGINES = ("batch", "interconnect")
#: Samples per batch-engine task: four, a group of the engine's lanes
#: (ahvctl.sim.lanes), so a stopped study redoes at most four runs a
#: worker (the engine caches its set-up per process).
BATCH_BLOCK = 4


def _one_run(task):
    """Run one sample with one controller (simulate()); never raises for a
    failed run."""
    index, deltas, controller, scenario, t_final, dt, spec = task
    sc = get_scenario(scenario)
    pert = dict(zip(PERTURBATION_NAMES, map(float, deltas)))
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")     # outside-the-box warnings
            resp = run_scenario(sc, spec=spec, t_final=t_final, dt=dt,
                                perturbations=pert)
    except SimulationError as exc:      # envelope, singular or diverged
        outcome = ("envelope" if isinstance(exc, EnvelopeError)
                   else "singular" if isinstance(exc, SingularDecouplingError)
                   else "diverged")
        return [record(index, deltas, controller, sc, failure=(
            outcome, exc.t if exc.t is not None else math.nan, str(exc)))]
    return [record(index, deltas, controller, sc, resp,
                   actuators=spec.actuators)]


def _batch_block(task):
    """Run a block of samples with one controller on the batch engine."""
    return batch_records(*task)


def run_sweep(deltas: np.ndarray, controllers: Sequence[str] = (
        "ndobc", "baseline", "naive"), *, scenario: str = "nominal",
        t_final: float = 100.0, dt: float = DEFAULT_DT,
        jobs: int | None = None, scheduler: str | None = None,
        progress: Callable[[int, int, int], None] | None = None,
        actuators=None, sensors=None, engine: str = "batch",
        sampling: dict | None = None, sensor_lag=None, faults=None,
        spec=None) -> SweepResult:
    """Run every sample of the box with every controller.

    Parameters
    ----------
    deltas : array_like (n, 7)
        Samples (see :func:`box_corners`, :func:`box_samples`).
    controllers : sequence of str
        Controllers to compare (``'ndobc'``, ``'baseline'``, ``'naive'``).
    scenario : str
        Commands and external disturbances (``'nominal'``: commands only,
        ``'disturbance'``: with the Fig. 2 disturbances).  Its own
        perturbations are replaced by each sample.
    t_final, dt : float
        Horizon and step of each run [s].
    jobs : int, optional
        Local worker processes (default: all cores; 1 runs in-process).
    scheduler : str, optional
        Address of a Dask distributed scheduler; the runs go there instead.
    progress : callable, optional
        ``progress(done, total, failures)`` as runs finish.
    actuators : ActuatorLimits, optional
    sensors : SensorNoise, optional
        Actuator and sensor blocks in every run (see
        :func:`ahvctl.sim.loop.closed_loop`); default the paper's ideal loop.
    engine : {'batch', 'interconnect'}
        ``'batch'`` (default): the compiled batch engine
        (:func:`ahvctl.sim.batch.simulate_batch`), blocks of
        :data:`BATCH_BLOCK` samples per task; ``'interconnect'``: one
        :func:`ahvctl.simulate` per run.  The rows are identical.
    sampling : dict, optional
        ``sample_time=`` (and ``observer=``, ``delay=``) of
        :func:`ahvctl.simulate`: the sampled-data loop (on either engine).
    sensor_lag : SensorLag, optional
        A first-order lag of the measurements in every run.
    faults : sequence of Fault, optional
        Faults in every run (:class:`ahvctl.Fault`).
    spec : LoopSpec, optional
        The loop of every run, instead of the settings above (its
        controller is replaced by each of ``controllers``).

    Returns
    -------
    SweepResult
        Rows in the order (sample, controller), whatever ran them.
    """
    from ..sim.variants import loop_names
    from ..sim.prepare import time_grid
    from ..tools.runner import run_tasks

    base = study_spec(spec, actuators=actuators, sensors=sensors,
                      sensor_lag=sensor_lag, faults=faults,
                      sampling=sampling)
    _check_engine(engine, base)
    deltas = np.atleast_2d(np.asarray(deltas, dtype=float))
    if deltas.shape[1] != len(PERTURBATION_NAMES):
        raise InputError(f"samples need {len(PERTURBATION_NAMES)} columns "
                         f"({', '.join(PERTURBATION_NAMES)}), got "
                         f"{deltas.shape[1]}")
    for c in controllers:
        check_choice("controller", c, loop_names(blocks=False))
        _check_engine(engine, base.replace(**_loop_settings(c)))
    get_scenario(scenario)
    T = time_grid(t_final, dt)
    _check_sweep_memory(len(deltas), len(controllers), len(T), jobs)

    n, nc = len(deltas), len(controllers)
    todo = {(i, c) for i in range(n) for c in controllers}
    tasks, keys = _sweep_tasks(deltas, todo, controllers, scenario, t_final,
                               dt, base, engine)
    results: dict = {}
    failures = 0

    def collect(k, out):
        nonlocal failures
        for key, rec in zip(keys[k], out):
            results[key] = rec
            failures += rec[0]["outcome"] != "ok"
        if progress:
            progress(len(results), n * nc, failures)

    run_tasks(_one_run if engine == "interconnect" else _batch_block, tasks,
              collect, jobs=jobs, scheduler=scheduler,
              initializer=_warm_up(engine, controllers, dt))
    records, traces = [], {}
    for i in range(n):
        for c in controllers:
            record, trace = results[i, c]
            records.append(record)
            if trace is not None:
                traces[i, c] = trace
    return SweepResult(deltas=deltas, records=records,
                       time=T[::TRACE_STRIDE], traces=traces,
                       scenario=scenario)


def _check_sweep_memory(samples: int, controllers: int, points: int,
                        jobs) -> None:
    """Refuse a sweep whose rows and kept error traces (every
    TRACE_STRIDE-th point of V and h, for the figures), with a run per
    worker, need more memory than there is."""
    runs = samples * controllers
    trace = 2 * 8 * (points // TRACE_STRIDE + 1)
    check_memory(runs * (BYTES_PER_ROW + trace)
                 + parallel_runs(jobs) * run_bytes(points),
                 f"a sweep of {runs} runs ({samples} samples x {controllers} "
                 f"controllers, {points} output points each)",
                 "run fewer samples (--samples), a shorter horizon "
                 "(--t-final) or a longer step (--dt)")


def _loop_settings(name: str) -> dict:
    """The LoopSpec settings of a named loop (ahvctl.sim.variants)."""
    from ..sim.variants import named_loops
    return named_loops(blocks=False)[name]


def _warm_up(engine: str, controllers, dt: float) -> Callable:
    """What to load in this process before it forks the workers."""
    if engine == "interconnect":
        return lambda: warm_up([_loop_settings(c)["controller"]
                                for c in controllers], dt)
    return lambda: warm_batch(controllers)


def _check_engine(engine: str, spec) -> None:
    """Refuse, before anything runs, a loop the engine cannot run."""
    from ..sim.batch import refuse_unsupported

    check_choice("engine", engine, ENGINES)
    if engine == "batch":
        refuse_unsupported(spec, " (use engine 'interconnect')")


def _sweep_tasks(deltas, todo, controllers, scenario, t_final, dt, spec,
                 engine):
    """Tasks (and the (sample, controller) keys of their rows) for the
    runs in ``todo``."""
    tasks, keys = [], []
    for c in controllers:
        idx = [i for i in range(len(deltas)) if (i, c) in todo]
        step = 1 if engine == "interconnect" else BATCH_BLOCK
        for start in range(0, len(idx), step):
            block = idx[start:start + step]
            spec_c = spec.replace(**_loop_settings(c))
            if engine == "interconnect":
                tasks.append((block[0], tuple(deltas[block[0]]), c, scenario,
                              t_final, dt, spec_c))
            else:
                tasks.append((block, deltas[block], c, scenario, t_final, dt,
                              spec_c))
            keys.append([(i, c) for i in block])
    return tasks, keys


@locks_output("sweep")
def run_sweep_study(out_dir, deltas, controllers=("ndobc", "baseline",
                                                  "naive"), *,
                    scenario: str = "nominal", t_final: float = 100.0,
                    dt: float = DEFAULT_DT, jobs: int | None = None,
                    scheduler: str | None = None, progress=None,
                    actuators=None, sensors=None, engine: str = "batch",
                    resume: bool = False, config: dict | None = None,
                    sampling: dict | None = None, sensor_lag=None,
                    faults=None, spec=None) -> SweepResult:
    """A sweep that writes as it goes: ``sweep.csv`` gets one flushed row
    per finished run (its error trace in ``traces/`` first), ``resume``
    runs only the missing ones, SIGINT/SIGTERM stop it cleanly
    (:mod:`ahvctl.tools.runner`); at the end the rows are sorted by sample and
    controller and the figures drawn from the files (:func:`load_sweep`).

    ``config`` (the command's options) is recorded beside the CSV and must
    match on resume.  A worker that dies twice on a run records it as
    ``worker_lost``.  ``sampling``, ``sensor_lag``, ``faults``, ``spec``: as
    :func:`run_sweep`.
    """
    from pathlib import Path

    from ..sim.variants import loop_names
    from ..tools.runner import RowFile, run_tasks

    base = study_spec(spec, actuators=actuators, sensors=sensors,
                      sensor_lag=sensor_lag, faults=faults,
                      sampling=sampling)
    _check_engine(engine, base)
    for c in controllers:
        check_choice("controller", c, loop_names(blocks=False))
        _check_engine(engine, base.replace(**_loop_settings(c)))
    deltas = np.atleast_2d(np.asarray(deltas, dtype=float))
    out = Path(out_dir)
    import hashlib
    recorded = {"samples_sha256": hashlib.sha256(deltas.tobytes()).hexdigest(),
                "scenario": scenario, "controllers": list(controllers),
                "t_final": float(t_final), "dt": float(dt),
                "actuators": repr(base.actuators),
                "sensors": repr(base.sensors),
                **({"sensor_lag": repr(base.sensor_lag)}
                   if base.sensor_lag else {}),
                **({"faults": [f.label() for f in base.faults]}
                   if base.faults else {}),
                **({"sampling": sampling} if sampling else {}),
                **(config or {})}
    from ..sim.prepare import time_grid
    _check_sweep_memory(len(deltas), len(controllers),
                        len(time_grid(t_final, dt)), jobs)
    rows = RowFile(out / "sweep.csv", CSV_FIELDS, recorded, resume=resume,
                   **row_checks(CSV_FIELDS, deltas, controllers))
    (out / "traces").mkdir(exist_ok=True)
    done = rows.done(lambda r: (int(r["sample"]), r["controller"]))
    todo = {(i, c) for i in range(len(deltas)) for c in controllers} - done
    tasks, keys = _sweep_tasks(deltas, todo, controllers, scenario, t_final,
                               dt, base, engine)
    work = _one_run if engine == "interconnect" else _batch_block
    total, failures = len(deltas) * len(controllers), 0
    finished = len(done)

    def on_result(k, out_records):
        nonlocal failures, finished
        for row, trace in out_records:
            if trace is not None:
                _save_trace(out / "traces", row, trace)
            rows.append(row)
            failures += row["outcome"] != "ok"
            finished += 1
        if progress:
            progress(finished, total, failures)

    def on_lost(k):
        sc = get_scenario(scenario)
        return [record(i, deltas[i], c, sc, failure=(
            "worker_lost", math.nan, "the worker running this run died "
            "twice")) for i, c in keys[k]]

    try:
        run_tasks(work, tasks, on_result, jobs=jobs, scheduler=scheduler,
                  on_lost=on_lost,
                  initializer=_warm_up(engine, controllers, dt))
    except BaseException:
        rows.discard_if_empty()         # e.g. an unreachable scheduler
        raise
    finally:
        rows.close()
    order = {c: n for n, c in enumerate(controllers)}
    rows.finish(lambda r: (int(r["sample"]), order[r["controller"]]),
                rows=False)
    return load_sweep(out, scenario)


def _save_trace(folder, row, trace):
    """Write a run's error trace atomically (before its row); the
    temporary file is removed if writing fails."""
    path = folder / f"{row['sample']}_{row['controller']}.npy"
    tmp = path.with_suffix(".tmp.npy")
    try:
        np.save(tmp, np.vstack(trace))
        os.replace(tmp, path)
    except BaseException as exc:
        tmp.unlink(missing_ok=True)
        if isinstance(exc, OSError):        # a full disk: name the file
            from ..tools.files import naming
            raise naming(exc, path) from None
        raise


def load_sweep(out_dir, scenario: str | None = None) -> SweepResult:
    """A :class:`SweepResult` from a sweep directory's ``sweep.csv`` and
    ``traces/`` alone (for ``ahvctl sweep --plots-only``)."""
    from pathlib import Path

    out = Path(out_dir)
    with open(out / "sweep.csv", newline="") as fh:
        text_rows = list(csv.DictReader(fh))
    config = {}
    cfg = out / "sweep.csv.config.json"
    if cfg.exists():
        import json
        config = json.loads(cfg.read_text())
    text = {"controller", "outcome", "message"}
    records = []
    for r in text_rows:
        rec = {k: (v if k in text else int(v) if k == "sample" else float(v))
               for k, v in r.items()}
        records.append(rec)
    n = max((r["sample"] for r in records), default=-1) + 1
    deltas = np.zeros((n, len(PERTURBATION_NAMES)))
    for r in records:
        deltas[r["sample"]] = [r[k] for k in PERTURBATION_NAMES]
    traces = {}
    for r in records:
        path = out / "traces" / f"{r['sample']}_{r['controller']}.npy"
        if r["outcome"] == "ok" and path.exists():
            E = np.load(path)
            traces[r["sample"], r["controller"]] = (E[0], E[1])
    dt = config.get("dt", DEFAULT_DT)
    if traces:
        m = len(next(iter(traces.values()))[0])
        time = np.arange(m) * dt * TRACE_STRIDE
    else:
        time = np.zeros(0)
    return SweepResult(deltas=deltas, records=records, time=time,
                       traces=traces,
                       scenario=scenario or config.get("scenario", "nominal"))





def text_progress(stream=None):
    """A one-line progress bar: runs done and failures (for ``progress``)."""
    stream = stream or sys.stderr
    tty = stream.isatty()
    last = [-1]

    def show(done, total, failures):
        width = 30
        fill = int(width * done / total)
        if not tty and fill == last[0] and done != total:
            return          # in a log: one line per step of the bar
        last[0] = fill
        bar = f"  [{'#' * fill}{'.' * (width - fill)}] {done}/{total} runs, " \
              f"{failures} failed"
        stream.write(("\r" + bar) if tty else (bar + "\n"))
        if tty and done == total:
            stream.write("\n")
        stream.flush()
    return show


CSV_FIELDS = (("sample",) + PERTURBATION_NAMES
              + ("controller", "outcome", "t_fail")
              + tuple(f for f in METRIC_FIELDS
                      if f not in ("scenario", "controller")) + ("message",))


def write_sweep_csv(result: SweepResult, path) -> None:
    """Write one row per run (the deltas, controller, outcome, metrics)."""
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(CSV_FIELDS))
        w.writeheader()
        w.writerows(result.records)


def summary_table(result: SweepResult) -> list[dict]:
    """Per controller: runs, failures, worst and median ``|end error|`` of V,
    h, and the sample with the worst ``|h|`` end error."""
    rows = []
    for c in result.controllers():
        recs = [r for r in result.records if r["controller"] == c]
        ok = [r for r in recs if r["outcome"] == "ok"]
        eV = np.array([abs(r["end_error_V"]) for r in ok])
        eh = np.array([abs(r["end_error_h"]) for r in ok])
        worst = max(ok, key=lambda r: abs(r["end_error_h"])) if ok else None
        rows.append({
            "controller": c, "runs": len(recs), "failures": len(recs) - len(ok),
            "worst_V": float(eV.max()) if ok else math.nan,
            "median_V": float(np.median(eV)) if ok else math.nan,
            "worst_h": float(eh.max()) if ok else math.nan,
            "median_h": float(np.median(eh)) if ok else math.nan,
            "worst_sample": worst["sample"] if worst else None,
            "worst_deltas": ({k: worst[k] for k in PERTURBATION_NAMES}
                             if worst else None),
        })
    return rows


def _deltas_label(d: dict) -> str:
    short = {"D_m": "m", "D_I": "I", "D_S": "S", "D_cbar": "c", "D_rho": "rho",
             "D_ce": "ce", "D_CMa": "CMa"}
    return " ".join(f"{short[k]}{v:+.2f}" for k, v in d.items())


def sweep_figures(result: SweepResult, out_dir, dpi: int = 110) -> list[str]:
    """Write ``envelope.png`` and ``end_errors.png``; return their names."""
    import matplotlib
    if matplotlib.get_backend().lower() not in ("agg", "pdf", "svg", "ps"):
        matplotlib.use("Agg")
    from pathlib import Path

    import matplotlib.pyplot as plt
    out = Path(out_dir)
    colors = {"ndobc": "C0", "baseline": "C3", "naive": "C2"}
    summary = {r["controller"]: r for r in summary_table(result)}
    fig, axes = plt.subplots(2, 1, figsize=(10, 8), sharex=True)
    draw_order = sorted(result.controllers(), key=lambda c: {
        "baseline": 0, "naive": 1, "ndobc": 2}.get(c, 3))   # NDOBC on top
    for c in draw_order:
        tr = [v for (i, cc), v in result.traces.items() if cc == c]
        if not tr:
            continue
        for ax, k in zip(axes, (0, 1)):
            E = np.array([t[k] for t in tr])
            ax.fill_between(result.time, E.min(axis=0), E.max(axis=0),
                            color=colors.get(c), alpha=0.25 if c != "ndobc"
                            else 0.55, lw=0,
                            label=f"{c} (min-max of {len(tr)} ok runs)")
            ax.plot(result.time, np.median(E, axis=0), color=colors.get(c),
                    lw=1)
    axes[0].set_ylabel("V - yr_V [ft/s]")
    axes[1].set_ylabel("h - yr_h [ft]")
    axes[1].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    axes[0].set_title(f"Envelope of tracking errors over the uncertainty box "
                      f"({result.scenario} scenario; line: median)")
    fig.tight_layout()
    fig.savefig(out / "envelope.png", dpi=dpi)
    plt.close(fig)

    ctrls = result.controllers()
    fig, axes = plt.subplots(1, 2, figsize=(11, 5.8))
    labels = [f"{c}\n{summary[c]['runs'] - summary[c]['failures']} ok, "
              f"{summary[c]['failures']} failed" for c in ctrls]
    for ax, key, unit in zip(axes, ("end_error_V", "end_error_h"),
                             ("ft/s", "ft")):
        data = [np.abs([r[key] for r in result.records
                        if r["controller"] == c and r["outcome"] == "ok"])
                for c in ctrls]
        data = [np.maximum(d, 1e-6) if len(d) else [np.nan] for d in data]
        ax.boxplot(data, tick_labels=labels, whis=(0, 100))
        ax.set_yscale("log")
        ax.set_ylabel(f"|{key.replace('end_error_', 'end error ')}| [{unit}]")
        ax.grid(True, alpha=0.3, which="both")
    worst = [f"worst |h| end error, {c}: sample {summary[c]['worst_sample']} "
             f"({_deltas_label(summary[c]['worst_deltas'])}), "
             f"{summary[c]['worst_h']:.3g} ft"
             for c in ctrls if summary[c]["worst_deltas"]]
    fig.text(0.01, 0.01, "\n".join(worst), fontsize=8, va="bottom")
    fig.suptitle("End errors over the uncertainty box "
                 f"({len(result.deltas)} samples; whiskers: min-max)")
    fig.tight_layout(rect=(0, 0.03 * (len(worst) + 1), 1, 1))
    fig.savefig(out / "end_errors.png", dpi=dpi)
    plt.close(fig)
    return ["envelope.png", "end_errors.png"]
