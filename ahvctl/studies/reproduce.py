"""Reproduce the paper's Section V: six runs, Figs. 2-4, observer figure, metrics.

:func:`reproduce` runs the three studies (``disturbance``, ``case1``,
``case2``) with NDOBC and the baseline, spreading the runs over the local
cores, and writes into a directory:

``fig2.png, fig3.png, fig4.png``
    eight panels each, in the style of the paper's figures;
``fig2_observer.png``
    each lumped disturbance w_i of the Fig. 2 study against its estimate;
``metrics.csv, metrics.json``
    :class:`~ahvctl.sim.metrics.RunMetrics` of every run;
``claims.md``
    each claim of the paper's Section V beside what the runs measure
    (:func:`claims_table`: the numbers read off the runs by
    :func:`measure_claims`, judged by the pure function
    :func:`claim_verdicts` against :data:`CLAIM_THRESHOLDS`).
"""

from __future__ import annotations

import csv
import json
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Callable

import numpy as np

from ..sim.metrics import METRIC_FIELDS, RunMetrics, run_metrics
from ..sim.scenarios import (
    PAPER_CONTROLLERS,
    SCENARIOS,
    run_scenario,
    true_lumped_disturbance,
    warm_up,
)
from ..tools.solvers import DEFAULT_DT

__all__ = ["reproduce", "PAPER_STUDIES", "run_many", "write_metrics",
           "metrics_table", "claims_table", "ClaimMeasurements", "Window",
           "measure_claims", "claim_verdicts", "CLAIM_THRESHOLDS",
           "PAPER_WORDS", "undisclosed_facts"]

#: The paper's three studies, in figure order.
PAPER_STUDIES = ("disturbance", "case1", "case2")


def _job(scenario: str, controller: str, t_final, dt, loop_options=None):
    t0 = time.perf_counter()
    resp = run_scenario(scenario, controller, t_final=t_final, dt=dt,
                        **(loop_options or {}))
    return resp, time.perf_counter() - t0


def _job_task(task):
    return _job(*task)


def _run_path(store: Path, pair) -> Path:
    return store / f"{pair[0]}_{pair[1]}.npz"


def save_run(path: Path, resp) -> None:
    """Write a run (TimeResponseData) to ``path`` atomically (.npz)."""
    tmp = path.with_suffix(".tmp.npz")
    np.savez(tmp, time=resp.time, outputs=np.asarray(resp.outputs),
             states=np.asarray(resp.states), inputs=np.asarray(resp.inputs),
             output_labels=np.array(resp.output_labels),
             state_labels=np.array(resp.state_labels),
             input_labels=np.array(resp.input_labels),
             sysname=np.array(resp.sysname or ""))
    os.replace(tmp, path)


def load_run(path: Path):
    """A run written by :func:`save_run`, as ``ct.TimeResponseData``."""
    import control as ct
    with np.load(path) as z:
        return ct.TimeResponseData(
            z["time"], z["outputs"], z["states"], z["inputs"],
            output_labels=list(z["output_labels"]),
            state_labels=list(z["state_labels"]),
            input_labels=list(z["input_labels"]),
            sysname=str(z["sysname"]), return_x=True)


def run_many(pairs, *, t_final=None, dt=DEFAULT_DT, jobs: int | None = None,
             progress: Callable[[str], None] | None = None,
             on_result: Callable | None = None,
             loop_options: dict | None = None, store=None,
             resume: bool = False) -> dict:
    """Run (scenario, controller) pairs, in parallel over local processes.

    Parameters
    ----------
    pairs : iterable of (str, str)
        Scenario and controller names.
    t_final, dt : float, optional
        Horizon (default: each scenario's) and step.
    jobs : int, optional
        Worker processes (default: the number of cores; 1 runs in-process).
    progress : callable, optional
        Called with a one-line message as each run finishes.
    on_result : callable, optional
        Called as ``on_result(pair, response)`` in this process as each run
        finishes (e.g. to draw figures while the other runs go on).
    loop_options : dict, optional
        ``actuators=``, ``sensors=`` for every run (see
        :func:`ahvctl.simulate`).
    store : path, optional
        Write each finished run there (``<scenario>_<controller>.npz``) as
        it finishes; with ``resume``, runs already there are loaded instead
        of run again.
    resume : bool

    Returns
    -------
    dict
        ``{(scenario, controller): TimeResponseData}`` in the order of
        ``pairs``, whatever order the runs finished in.

    Raises
    ------
    ahvctl.tools.runner.StudyInterrupted
        On SIGINT/SIGTERM (the finished runs are in ``store``).
    """
    from ..tools.runner import run_tasks

    pairs = list(pairs)
    done: dict = {}

    def report(pair, wall):
        if progress:
            progress(f"[{len(done)}/{len(pairs)}] {pair[0]:12s} "
                     f"{pair[1]:9s} {wall:6.1f} s")
        if on_result:
            on_result(pair, done[pair])

    todo = []
    for pair in pairs:
        path = None if store is None else _run_path(Path(store), pair)
        if resume and path is not None and path.exists():
            done[pair] = load_run(path)
            report(pair, 0.0)
        else:
            todo.append(pair)

    def finished(k, result):
        pair = todo[k]
        done[pair], wall = result
        if store is not None:
            save_run(_run_path(Path(store), pair), done[pair])
        report(pair, wall)

    run_tasks(_job_task, [(*pair, t_final, dt, loop_options) for pair in todo],
              finished, jobs=jobs,
              initializer=lambda: warm_up({c for _, c in todo}, dt))
    return {pair: done[pair] for pair in pairs}


def _check_store(store: Path, config: dict, resume: bool) -> None:
    """Record the runs' configuration; on resume it must be the same."""
    from ..tools.runner import ConfigMismatch, config_difference
    store.mkdir(parents=True, exist_ok=True)
    path = store / "config.json"
    if resume and path.exists():
        shown = config_difference(json.loads(path.read_text()), config)
        if shown:
            raise ConfigMismatch(
                f"{store} holds runs made with other options ({shown})")
    elif not resume:
        for old_run in store.glob("*.npz"):
            old_run.unlink()            # a fresh reproduction
    path.write_text(json.dumps(config, indent=2))


def write_metrics(metrics: list[RunMetrics], out_dir: Path) -> None:
    """Write ``metrics.csv`` and ``metrics.json``."""
    rows = [m.as_dict() for m in metrics]
    with open(out_dir / "metrics.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(METRIC_FIELDS))
        writer.writeheader()
        writer.writerows(rows)

    def clean(v):       # JSON has no NaN: "not settled" is null
        return None if isinstance(v, float) and v != v else v
    with open(out_dir / "metrics.json", "w") as fh:
        json.dump([{k: clean(v) for k, v in r.items()} for r in rows], fh,
                  indent=1)


def metrics_table(metrics: list[RunMetrics]) -> str:
    """A short fixed-width table of the main metrics."""
    lines = [f"{'scenario':12s} {'controller':10s} {'end err V':>10s} "
             f"{'end err h':>10s} {'max|eV| 20s':>11s} {'max|eh| 20s':>11s} "
             f"{'settle V':>8s} {'settle h':>8s}",
             f"{'':12s} {'':10s} {'[ft/s]':>10s} {'[ft]':>10s} {'[ft/s]':>11s} "
             f"{'[ft]':>11s} {'[s]':>8s} {'[s]':>8s}"]
    for m in metrics:
        def st(v):
            return "  never" if v != v else f"{v:8.1f}"
        lines.append(
            f"{m.scenario:12s} {m.controller:10s} {m.end_error_V:10.3f} "
            f"{m.end_error_h:10.2f} {m.max_error_last20_V:11.3f} "
            f"{m.max_error_last20_h:11.2f} {st(m.settle_V)} {st(m.settle_h)}")
    return "\n".join(lines)


def _window_error(resp, command, t0, t1):
    """The errors over t0 <= t <= t1 as a :class:`Window` (None if the run
    ends before t1)."""
    t = np.asarray(resp.time)
    if t[-1] < t1 - 1e-9:
        return None
    sel = (t >= t0 - 1e-9) & (t <= t1 + 1e-9)
    eV = np.asarray(resp.outputs["V"])[sel] - command[0]
    eh = np.asarray(resp.outputs["h"])[sel] - command[1]
    return Window.of(eV, eh)


#: The paper's words (Section V), quoted in the claims table.
PAPER_WORDS = MappingProxyType({
    "recovery": "response curves of the variables under the proposed NDOBC "
                "method are overlapped with those under the baseline "
                "control method during the first 50 s",
    "fig2": "the baseline controller results in undesirable control "
            "performance, while the resultant NDOBC obtains fine external "
            "disturbance rejection properties",
    "case1": "the baseline controller method leads to a poor tracking "
             "performance, while the outputs under the NDOBC are able to "
             "track their commands timely and without any steady state "
             "errors",
    "case2": "the baseline controller results in a very poor tracking "
             "performance. All the variables under the baseline controller "
             "tend to be unstable [...] the proposed NDOBC method achieves "
             "excellent robust tracking performance",
})

#: Thresholds of the verdicts (:func:`claim_verdicts`).
#:
#: ``recovery``  largest NDOBC - baseline difference (any state or control,
#:               t < 50 s) that still counts as "overlapped": Remark 3 says
#:               bit for bit, so 0.
#: ``offset``    "without steady-state error" / "rejects the disturbance":
#:               NDOBC's offset (mean error over the window), in V and in h,
#:               below this fraction of the baseline's, or negligible.
#: ``negligible``  fraction of the command step (120 ft/s, 2,000 ft) below
#:               which an offset counts as no offset (for NDOBC: tracked;
#:               for the baseline: no degradation in that output).
#: ``settled``   the case II baseline "settles" (is not unstable) if h
#:               changes by less than this fraction of its offset over the
#:               second half of the run.
CLAIM_THRESHOLDS = MappingProxyType({
    "recovery": 0.0, "offset": 0.01, "negligible": 0.001, "settled": 0.01})


@dataclass(frozen=True)
class Window:
    """Tracking errors over a window: offsets (means) and oscillation
    amplitudes (half the peak-to-peak range) of e_V [ft/s] and e_h [ft]."""

    offset_V: float
    offset_h: float
    osc_V: float
    osc_h: float

    @classmethod
    def of(cls, eV, eh) -> Window:
        return cls(float(np.mean(eV)), float(np.mean(eh)),
                   float(np.ptp(eV) / 2), float(np.ptp(eh) / 2))

    def text(self) -> str:
        return (f"e_V {self.offset_V:+.3g} ± {self.osc_V:.2g} ft/s, "
                f"e_h {self.offset_h:+.4g} ± {self.osc_h:.2g} ft")


@dataclass(frozen=True)
class ClaimMeasurements:
    """The numbers of the six runs that the Section V claims are judged on.

    Each window entry is a pair ``(NDOBC, baseline)`` of :class:`Window`
    (None where the run ends before the window does).

    Attributes
    ----------
    recovery_diff : float
        Fig. 2 run, t < 50 s: largest ``|NDOBC - baseline|`` of any state or
        control.
    constant : (Window, Window)
        Fig. 2 run, 90-100 s (d1, d3, d6 constant).
    sinusoid : (Window, Window)
        Fig. 2 run, 130-150 s (d2, d5 sinusoidal, d4 constant).
    case1, case2 : (Window, Window)
        Cases I and II, the last 10 s of the run.
    case2_drift : float
        ``|h(end) - h(middle)|`` of the case II baseline [ft].
    step : (float, float)
        The command steps in V [ft/s] and h [ft] (for "negligible").
    """

    recovery_diff: float
    constant: tuple
    sinusoid: tuple
    case1: tuple
    case2: tuple
    case2_drift: float
    step: tuple = (120.0, 2000.0)


def measure_claims(runs: dict) -> ClaimMeasurements:
    """Read :class:`ClaimMeasurements` off the six runs.

    Parameters
    ----------
    runs : dict
        ``{(scenario, controller): TimeResponseData}`` for the six runs of
        :data:`PAPER_STUDIES` x :data:`PAPER_CONTROLLERS`.
    """
    from ..constants import CRUISE

    cmd = SCENARIOS["disturbance"].command
    a, b = runs["disturbance", "ndobc"], runs["disturbance", "baseline"]
    t = np.asarray(a.time)
    before = t < 50.0
    diff = float(np.abs(np.asarray(a.outputs[:9])[:, before]
                        - np.asarray(b.outputs[:9])[:, before]).max())
    constant = tuple(_window_error(r, cmd, 90.0, 100.0) for r in (a, b))
    sinusoid = tuple(_window_error(r, cmd, 130.0, 150.0) for r in (a, b))
    cases = {}
    for case in ("case1", "case2"):
        n, bl = runs[case, "ndobc"], runs[case, "baseline"]
        tn = float(np.asarray(n.time)[-1])
        cases[case] = tuple(_window_error(r, SCENARIOS[case].command,
                                          tn - 10.0, tn) for r in (n, bl))
    h = np.asarray(runs["case2", "baseline"].outputs["h"])
    drift = float(abs(h[-1] - h[len(h) // 2]))
    return ClaimMeasurements(
        recovery_diff=diff, constant=constant, sinusoid=sinusoid,
        case1=cases["case1"], case2=cases["case2"], case2_drift=drift,
        step=(abs(cmd[0] - CRUISE["V"]), abs(cmd[1] - CRUISE["h"])))


def _rejects(m, en, eb, thresholds) -> tuple[bool, list[str]]:
    """Whether NDOBC removes the offsets the baseline leaves (V and h), and
    the outputs where the baseline's offset is negligible."""
    ok, negligible = True, []
    for out, step in (("V", m.step[0]), ("h", m.step[1])):
        ob, on = abs(getattr(eb, f"offset_{out}")), abs(
            getattr(en, f"offset_{out}"))
        if ob < thresholds["negligible"] * step:
            negligible.append(out)
        # NDOBC's offset: below the resolution, or a small part of the
        # baseline's
        ok &= (on < thresholds["negligible"] * step
               or on < thresholds["offset"] * ob)
    return ok, negligible


def _offset_text(m, w, out) -> str:
    value = abs(getattr(w, f"offset_{out}"))
    unit, step = {"V": ("ft/s", m.step[0]), "h": ("ft", m.step[1])}[out]
    return f"{value:.3g} {unit}, {100 * value / step:.2g} % of the step"


def claim_verdicts(m: ClaimMeasurements, thresholds=CLAIM_THRESHOLDS
                   ) -> list[tuple[str, str, str]]:
    """Each Section V claim, in the paper's words, beside its measurement
    and verdict.

    A pure function of the measured numbers (see :data:`CLAIM_THRESHOLDS`
    for what each verdict compares).  Each verdict starts with ``holds``,
    ``differs`` or ``n/a``, then says what the numbers show.

    Returns
    -------
    list of (claim, measured, verdict)
    """
    rows = []
    W = PAPER_WORDS

    def measured(label, pair):
        en, eb = pair
        if en is None or eb is None:
            return f"{label}: n/a (horizon too short)"
        return f"{label}: NDOBC {en.text()}; baseline {eb.text()}"

    rows.append((f"Fig. 2, t < 50 s: \"{W['recovery']}\" (nominal "
                 "performance recovery)",
                 "largest difference of any state or control: "
                 f"{m.recovery_diff:.3g}",
                 "holds" if m.recovery_diff <= thresholds["recovery"]
                 else "differs"))

    no_offset = ("differs: the baseline leaves no offset either (below "
                 f"{100 * thresholds['negligible']:g} % of the step in V "
                 "and h)")
    en, eb = m.constant
    if en is None or eb is None:
        verdict = "n/a"
    else:
        ok, negligible = _rejects(m, en, eb, thresholds)
        verdict = (no_offset if len(negligible) == 2 else
                   "holds: NDOBC removes the offsets in V and h" if ok
                   else "differs")
    rows.append((f"Fig. 2, 50-100 s (d1, d3, d6 constant): \"{W['fig2']}\"",
                 measured("90-100 s", m.constant), verdict))

    en, eb = m.sinusoid
    if en is None or eb is None:
        verdict = "n/a"
    elif max(en.osc_V, en.osc_h, eb.osc_V, eb.osc_h) <= 0:
        verdict = "n/a (no oscillation measured)"
    elif len(_rejects(m, en, eb, thresholds)[1]) == 2:
        verdict = no_offset
    else:
        ok, _ = _rejects(m, en, eb, thresholds)
        rV = eb.osc_V / en.osc_V if en.osc_V else math.inf
        rh = eb.osc_h / en.osc_h if en.osc_h else math.inf
        verdict = (
            (f"holds for the offsets; a bounded oscillation of "
             f"±{en.osc_h:.2g} ft, ±{en.osc_V:.2g} ft/s remains under NDOBC "
             f"(the baseline's: {rh:.2g}x in h, {rV:.2g}x in V, around its "
             f"offsets), left by the mismatched d2 sinusoid: Gamma "
             "decouples a mismatched disturbance only at zero frequency "
             "(eq. 24; ahvctl ablation)") if ok else "differs")
    rows.append((f"Fig. 2, after 100 s (d2, d5 sinusoidal, d4 constant): "
                 f"\"{W['fig2']}\"", measured("130-150 s", m.sinusoid),
                 verdict))

    for case in ("case1", "case2"):
        en, eb = getattr(m, case)
        fig = SCENARIOS[case].figure.replace("fig", "Fig. ")
        ok, negligible = _rejects(m, en, eb, thresholds)
        if len(negligible) == 2:
            rows.append((f"{fig} ({case}): \"{W[case]}\"",
                         measured("last 10 s", (en, eb)), no_offset))
            continue
        milder = ""
        if negligible:
            kept = [o for o in ("V", "h") if o not in negligible]
            milder = "".join(
                [f"; the baseline leaves an offset only in "
                 f"{' and '.join(kept) or 'neither output'}"]
                + [f" ({_offset_text(m, eb, o)})" for o in kept]
                + [f"; in {o} it tracks ({_offset_text(m, eb, o)})"
                   for o in negligible]
                + [": a milder degradation than the paper describes"])
        rows.append((f"{fig} ({case}): \"{W[case]}\"",
                     measured("last 10 s", (en, eb)),
                     ("holds: NDOBC tracks without steady-state error, the "
                      "baseline does not" + milder) if ok else "differs"))

    e1, e2 = abs(m.case1[1].offset_h), abs(m.case2[1].offset_h)
    if e2 <= e1:
        verdict = "differs"
    elif m.case2_drift < thresholds["settled"] * e2:
        verdict = ("holds for 'very poor' (case II is the hardest); "
                   "differs for 'tend to be unstable': the baseline settles "
                   "to an offset (docs/reproduction.md, case II table)")
    else:
        verdict = ("holds for 'very poor'; 'tend to be unstable': not "
                   "settled within the horizon")
    rows.append((f"Fig. 4: \"{W['case2']}\" (baseline)",
                 f"baseline h offset case II {e2:.3g} ft vs case I "
                 f"{e1:.3g} ft; h changes by {m.case2_drift:.3g} ft over "
                 "the second half of the run", verdict))
    return rows


def _pair_order(pair):
    """(study, controller) in the paper's order (unknown ones last)."""
    s, c = pair
    return (PAPER_STUDIES.index(s) if s in PAPER_STUDIES else 99,
            PAPER_CONTROLLERS.index(c) if c in PAPER_CONTROLLERS else 99, s, c)


def undisclosed_facts(runs: dict) -> list[str]:
    """Facts of the six runs that the paper's figures do not show: where
    beta crosses the thrust curve's kink (beta = 1, where the control law
    jumps), negative throttle commands, the largest throttle command."""
    facts = []
    crossings = []
    runs = {k: runs[k] for k in sorted(runs, key=_pair_order)}
    for (name, c), r in runs.items():
        beta = np.asarray(r.outputs["beta"])
        up = np.flatnonzero(beta >= 1.0)
        if up.size:
            crossings.append(f"{name}/{c} at {r.time[up[0]]:.2f} s")
    if crossings:
        facts.append("beta crosses the thrust curve's kink (beta = 1, where "
                     "dC_T/dbeta drops 7.7-fold and the control law jumps) "
                     "in " + ", ".join(crossings))
    for (name, c), r in runs.items():
        bc = np.asarray(r.outputs["beta_c"])
        if bc.min() < 0:
            facts.append(f"{name}/{c}: beta_c goes negative (negative "
                         f"thrust command) down to {bc.min():.3g}, in "
                         f"{np.mean(bc < 0):.1%} of the samples")
    name, c = max(runs, key=lambda k: np.asarray(runs[k].outputs["beta_c"])
                  .max())
    facts.append(f"the largest throttle command is beta_c = "
                 f"{np.asarray(runs[name, c].outputs['beta_c']).max():.3g} "
                 f"({name}/{c}); no actuator limit is applied (the paper "
                 "states none; see docs/implementation.md for limited "
                 "actuators)")
    return facts


def claims_table(runs: dict) -> list[tuple[str, str, str]]:
    """Each Section V claim beside what the runs measure.

    :func:`claim_verdicts` of :func:`measure_claims`.

    Parameters
    ----------
    runs : dict
        ``{(scenario, controller): TimeResponseData}`` for the six runs.

    Returns
    -------
    list of (claim, measured, verdict)
    """
    return claim_verdicts(measure_claims(runs))


def _claims_markdown(rows) -> str:
    out = ["| paper's claim | measured by ahvctl | verdict |",
           "|---|---|---|"]
    def cell(text):
        return text.replace("|", "\\|")
    out += [f"| {cell(c)} | {cell(m)} | {cell(v)} |" for c, m, v in rows]
    return "\n".join(out) + "\n"


def reproduce(out_dir: str | os.PathLike, *, t_final: float | None = None,
              dt: float = DEFAULT_DT, jobs: int | None = None,
              progress: Callable[[str], None] | None = print,
              dpi: int = 110, actuators=None, sensors=None,
              resume: bool = False,
              sampling: dict | None = None) -> list[RunMetrics]:
    """Run the paper's six runs and write figures and metrics.

    Parameters
    ----------
    out_dir : path
        Output directory (created if needed).
    t_final : float, optional
        Horizon (default 150 s, the scenarios').
    dt : float
        Step (default 0.01 s).
    jobs : int, optional
        Worker processes (default: all cores).
    progress : callable or None
        Receives one line per finished run.
    dpi : int
        Resolution of the figures.
    actuators : ActuatorLimits, optional
    sensors : SensorNoise, optional
        Run the studies with limited actuators and/or sensor noise (default:
        the paper's ideal loop); the figure titles say so.
    resume : bool
        Continue an interrupted reproduction in ``out_dir``: the runs
        already in ``out_dir/runs`` (written as each finishes) are loaded,
        only the others run.  Refused if they were made with other options.
    sampling : dict, optional
        ``sample_time=`` (and ``observer=``, ``delay=``) of
        :func:`ahvctl.simulate`: run the studies on the sampled-data loop
        (default: the paper's continuous loop).

    Returns
    -------
    list of RunMetrics
    """
    import matplotlib
    if matplotlib.get_backend().lower() not in ("agg", "pdf", "svg", "ps"):
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .plots import observer_figure, paper_figure

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    pairs = [(s, c) for s in PAPER_STUDIES for c in PAPER_CONTROLLERS]
    runs: dict = {}

    def draw(name):
        sc = SCENARIOS[name]
        by_ctrl = {c: runs[name, c] for c in PAPER_CONTROLLERS}
        fig = paper_figure(by_ctrl, sc.command, sc.title + suffix)
        fig.savefig(out / f"{sc.figure}.png", dpi=dpi)
        plt.close(fig)
        if name == "disturbance":
            resp = runs["disturbance", "ndobc"]
            w = true_lumped_disturbance(resp, sc.perturbations, sc.disturbance)
            fig = observer_figure(
                resp, w, "NDO estimates in the disturbance study (Fig. 2 "
                "run): w_i (grey) and w_hat_i (blue)")
            fig.savefig(out / "fig2_observer.png", dpi=dpi)
            plt.close(fig)

    def on_result(pair, resp):      # draw a study's figure once it is done
        runs[pair] = resp
        if all((pair[0], c) in runs for c in PAPER_CONTROLLERS):
            draw(pair[0])

    suffix = "".join(
        [" - limited actuators" if actuators is not None else "",
         f" - sensor noise (seed {sensors.seed})" if sensors is not None
         else "",
         f" - sampled at Ts = {sampling['sample_time']:g} s "
         f"({sampling.get('observer') or 'implicit'} NDO)" if sampling
         else ""])
    store = out / "runs"
    _check_store(store, {"t_final": t_final, "dt": dt,
                         "actuators": None if actuators is None
                         else repr(actuators),
                         "sensors": None if sensors is None
                         else repr(sensors),
                         **({"sampling": sampling} if sampling else {})},
                 resume)
    run_many(pairs, t_final=t_final, dt=dt, jobs=jobs, progress=progress,
             on_result=on_result,
             loop_options={"actuators": actuators, "sensors": sensors,
                           **(sampling or {})},
             store=store, resume=resume)
    metrics = [run_metrics(runs[name, c], SCENARIOS[name].command,
                           scenario=name, controller=c, actuators=actuators)
               for name, c in pairs]
    write_metrics(metrics, out)
    (out / "claims.md").write_text(
        _claims_markdown(claims_table(runs))
        + "\nNot shown by the paper's figures (measured in these runs):\n\n"
        + "".join(f"* {f}\n" for f in undisclosed_facts(runs)))
    return metrics
