"""What every robustness study shares: the loop of a study, a run's row.

A study (sweep, Monte Carlo) runs one loop with several controllers over
many perturbed plants.  :func:`study_spec` is the loop: a
:class:`~ahvctl.sim.spec.LoopSpec` whose controller each task replaces;
:func:`record` turns a finished (or failed) run into the study's row.
"""

from __future__ import annotations

import math
import warnings

import numpy as np

from ..constants import PERTURBATION_NAMES
from ..sim.metrics import METRIC_FIELDS, run_metrics
from ..sim.spec import LoopSpec, spec_from

__all__ = ["study_spec", "record", "batch_records", "metric_names", "metric_signals",
           "METRIC_SIGNALS", "TRACE_STRIDE", "warm_batch", "row_checks",
           "TEXT_FIELDS"]

#: Every TRACE_STRIDE-th output sample is kept in a run's error trace.
TRACE_STRIDE = 10


def study_spec(spec: LoopSpec | None = None, *, sampling: dict | None = None,
               **settings) -> LoopSpec:
    """The loop of a study: ``spec``, or one built from the settings
    (``actuators=``, ``sensors=``, ``sensor_lag=`` ... and the sampled-data
    options ``sampling = {'sample_time': ..., 'observer': ...,
    'delay': ...}``); each task replaces its controller."""
    return spec_from(None, spec, **settings, **(sampling or {}))


def metric_names() -> list:
    """The metric columns of a study's row."""
    return [f for f in METRIC_FIELDS if f not in ("scenario", "controller")]


#: Outputs ahvctl.sim.metrics.run_metrics reads (and delta_e_rate with
#: actuators): all that :func:`record` needs of a run.
METRIC_SIGNALS = ("V", "h", "delta_e", "beta_c", "beta_c_cmd")


def metric_signals(actuators) -> tuple:
    """The outputs :func:`record` reads of a run with these actuators."""
    return METRIC_SIGNALS + (("delta_e_rate",) if actuators is not None
                             else ())


def record(index, deltas, controller, sc, resp=None, failure=None,
            actuators=None):
    """One sweep row from a finished run or a failure ``(outcome, t,
    message)``, and the error trace of a finished run."""
    pert = dict(zip(PERTURBATION_NAMES, map(float, deltas)))
    record = {"sample": index, **pert, "controller": controller,
              "outcome": "ok", "t_fail": math.nan, "message": ""}
    if failure is None and resp is not None:
        y = np.asarray(resp.outputs)
        if not np.all(np.isfinite(y)):
            k = int(np.argwhere(~np.isfinite(y))[0][1])
            failure = ("non-finite", float(resp.time[k]), "non-finite signal")
    if failure is not None:
        outcome, t, message = failure
        record.update(outcome=outcome, t_fail=t,
                      message=message.splitlines()[0][:200])
        record.update({f: math.nan for f in metric_names()})
        return record, None
    m = run_metrics(resp, sc.command, scenario=sc.name,
                    controller=controller, actuators=actuators)
    record.update({f: getattr(m, f) for f in metric_names()})
    trace = (np.asarray(resp.outputs["V"])[::TRACE_STRIDE] - sc.command[0],
             np.asarray(resp.outputs["h"])[::TRACE_STRIDE] - sc.command[1])
    return record, trace


def warm_batch(controllers) -> None:
    """Load the compiled batch kernels (one run at a time and the lanes)
    before forking workers."""
    from ..model.codegen import compiled
    from ..sim.batch import simulate_batch
    from ..sim.variants import named_spec
    group = np.zeros((compiled().module.LANES + 1, 7))
    for c in sorted(set(controllers)):
        simulate_batch("nominal", named_spec(c), group, t_final=0.02)


#: Text columns of a study's rows (every other column is a number).
TEXT_FIELDS = ("controller", "outcome", "status", "message")


def row_checks(fields, samples, controllers) -> dict:
    """What :class:`~ahvctl.tools.runner.RowFile` checks of a resumed
    study's rows (its ``types``, ``key`` and ``check``): every number
    parses, one row per (sample, controller), and a row's seven parameters
    are those of its sample in ``samples`` (n x 7) for one of
    ``controllers``."""
    samples = np.asarray(samples, dtype=float)
    controllers = list(controllers)
    types = {f: int if f == "sample" else float
             for f in fields if f not in TEXT_FIELDS}

    def key(row):
        return int(row["sample"]), row["controller"]

    def check(row):
        i = int(row["sample"])
        if not 0 <= i < len(samples):
            return (f"sample {i} is outside the study's {len(samples)} "
                    "samples")
        if row["controller"] not in controllers:
            return (f"controller {row['controller']!r} is not one of the "
                    f"study's ({', '.join(controllers)})")
        for j, name in enumerate(PERTURBATION_NAMES):
            if float(row[name]) != samples[i, j]:
                return (f"sample {i} has {name} = {row[name]}, the "
                        f"study's design has {samples[i, j]!r}")
        return None
    return {"types": types, "key": key, "check": check}


def batch_records(indices, P, controller, scenario, t_final, dt,
                  spec) -> list:
    """The rows ``(record, trace)`` of a block of samples run with one
    controller on the batch engine (views of its runs: no
    TimeResponseData per run; an ok run's signals are all finite, the
    engine checks every state and input)."""
    from ..sim.batch import simulate_batch
    from ..sim.scenarios import get_scenario

    sc = get_scenario(scenario)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")     # a study's box is its own
        b = simulate_batch(sc, spec=spec, perturbations=P, t_final=t_final,
                           dt=dt)
    names = metric_signals(spec.actuators)
    out = []
    for i, index in enumerate(indices):
        if b.status[i] == "ok":
            out.append(record(index, P[i], controller, sc, b.view(i, names),
                              actuators=spec.actuators))
        else:
            out.append(record(index, P[i], controller, sc, failure=(
                str(b.status[i]), float(b.t_fail[i]), b.messages[i])))
    return out
