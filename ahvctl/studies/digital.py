"""The digital loop at Monte Carlo scale: P(fail) per sample time and observer.

The question a flight-control engineer asks of the paper's design is not
whether the continuous loop survives the uncertainty box but whether its
digital implementation does, with real actuators and noisy sensors.  For
each sample time ``Ts`` and discrete observer (:mod:`ahvctl.blocks.discrete`)
this study runs a Monte Carlo (:func:`ahvctl.studies.montecarlo.run_montecarlo`,
on the batch engine's sampled-data loop) of NDOBC and the baseline over
the same samples of the box, with ahvctl's limited actuators and default
sensor noise, and tabulates P(fail) with its 95 % Wilson interval and
quantiles of the end errors.

Each cell is a Monte Carlo study of its own in ``out_dir/Ts<Ts>_<observer>``
(streamed, resumable, locked); the baseline has no observer and runs once
per sample time (in the first observer's cell).  The plant step is
``dt = min(Ts, 0.01)``.  ``summary.json`` and ``table.md`` collect the cells.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from ..blocks.actuators import ActuatorLimits, SensorNoise
from ..constants import PAPER_PERTURBATION_BOUND
from ..errors import InputError, check_choices
from ..tools.files import write_atomic

__all__ = ["SAMPLE_TIMES", "DIGITAL_OBSERVERS", "run_digital_study",
           "digital_table"]

#: The sample times of the study [s].
SAMPLE_TIMES = (0.005, 0.01, 0.02, 0.05)
#: The discrete observers of the study.
DIGITAL_OBSERVERS = ("explicit", "implicit")


def _cell_name(Ts: float, observer: str) -> str:
    return f"Ts{Ts:g}_{observer}"


def run_digital_study(out_dir, samples: int = 2000, *,
                      sample_times=SAMPLE_TIMES,
                      observers=DIGITAL_OBSERVERS,
                      controllers=("ndobc", "baseline"),
                      t_final: float = 100.0, seed: int = 0,
                      noise_seed: int = 0, jobs: int | None = None,
                      resume: bool = False, progress=None) -> dict:
    """Run (or continue) the digital study into ``out_dir``.

    Parameters
    ----------
    out_dir : path
    samples : int
        Samples of the box a cell (uniform, ``|Delta| <= 0.25``, the same
        samples in every cell: seed ``seed``).
    sample_times : sequence of float
        Ts [s].
    observers : sequence of {'explicit', 'implicit'}
    controllers : sequence of str
        Named controllers (the baseline once per Ts).
    t_final : float
        Horizon [s].
    noise_seed : int
        Seed of the sensor noise (:class:`~ahvctl.SensorNoise` defaults).
    jobs : int, optional
    resume : bool
        Continue the cells already in ``out_dir``.
    progress : callable, optional
        Receives one line per finished cell.

    Returns
    -------
    dict
        The summary written to ``summary.json``.
    """
    from .montecarlo import run_montecarlo

    observers = check_choices("observer", observers, DIGITAL_OBSERVERS)
    times = [float(t) for t in sample_times]
    if not times or any(not (math.isfinite(t) and t > 0) for t in times):
        raise InputError(f"sample times must be positive, got {times}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    cells = []
    for Ts in times:
        for k, obs in enumerate(observers):
            ctrls = [c for c in controllers
                     if k == 0 or c != "baseline"]
            name = _cell_name(Ts, obs)
            run_montecarlo(
                out / name, samples, bound=PAPER_PERTURBATION_BOUND,
                seed=seed, scenario="nominal", controllers=ctrls,
                t_final=t_final, dt=min(Ts, 0.01), jobs=jobs, resume=resume,
                actuators=ActuatorLimits(),
                sensors=SensorNoise(seed=noise_seed),
                sampling={"sample_time": Ts, "observer": obs,
                          "delay": False}, progress=False)
            summary = json.loads((out / name / "summary.json").read_text())
            for c, e in summary["controllers"].items():
                cells.append({"sample_time": Ts, "observer": obs
                              if c != "baseline" else "-", "controller": c,
                              "cell": name, **{k_: e[k_] for k_ in (
                                  "runs", "failures", "p_fail", "p_fail_95",
                                  "abs_end_error_V_quantiles",
                                  "abs_end_error_h_quantiles")}})
            if progress:
                progress(f"{name}: done")
    summary = {"samples": int(samples), "seed": int(seed),
               "noise_seed": int(noise_seed), "t_final": float(t_final),
               "actuators": "ActuatorLimits()", "noise": "SensorNoise()",
               "cells": cells}
    write_atomic(out / "summary.json", json.dumps(summary, indent=1))
    write_atomic(out / "table.md", digital_table(summary))
    return summary


def _q(v) -> str:
    return "-" if v is None else f"{v:.3g}"


def digital_table(summary: dict) -> str:
    """The study's table (markdown): a row per sample time, observer and
    controller: runs, failures, P(fail) with its 95 % interval, the median
    and 99th percentile of the end ``|e_V|`` [ft/s] and ``|e_h|`` [ft] of the runs
    that finished."""
    lines = [f"{summary['samples']} samples of the box |Delta| <= 0.25 a "
             f"cell (uniform, seed {summary['seed']}), {summary['t_final']:g}"
             " s runs of the nominal commands, limited actuators, default "
             f"sensor noise (seed {summary['noise_seed']}), plant step "
             "min(Ts, 0.01 s). Regenerate: `python examples/"
             "digital_montecarlo.py --out docs/figures/digital`.", "",
             "| Ts [s] | observer | controller | runs | failed | P(fail) | "
             "95 % interval | median end \\|e_V\\| | 99 % \\|e_V\\| | "
             "median end \\|e_h\\| | 99 % \\|e_h\\| |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for c in summary["cells"]:
        lo, hi = c["p_fail_95"]
        qv, qh = c["abs_end_error_V_quantiles"], c["abs_end_error_h_quantiles"]
        lines.append(
            f"| {c['sample_time']:g} | {c['observer']} | {c['controller']} | "
            f"{c['runs']} | {c['failures']} | {c['p_fail']:.4f} | "
            f"[{lo:.4f}, {hi:.4f}] | {_q(qv['50'])} | {_q(qv['99'])} | "
            f"{_q(qh['50'])} | {_q(qh['99'])} |")
    return "\n".join(lines) + "\n"
