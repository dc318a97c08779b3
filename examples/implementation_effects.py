"""implementation_effects.py - the paper's studies on a vehicle that cannot
do everything.

The paper's loop is ideal: the elevator moves at once to any angle, beta_c
takes any value, the controller and the NDO read the true state.  This
script runs the three studies of Section V (Fig. 2 disturbances, case I,
case II) with NDOBC and the baseline in four loops:

* ``ideal``: the paper's;
* ``limited``: ``ahvctl.ActuatorLimits()`` (second-order elevator, 20 deg,
  60 deg/s; beta_c in [0, 2]);
* ``limited+noise``: the same, with ``ahvctl.SensorNoise(seed=1)`` on every
  state the controller and the NDO read;
* ``hard``: limits that bind in every study (beta_c <= 1, 10 deg, 30 deg/s);

and, for NDOBC with limits, the NDO fed the controller's *commands*
(``observer_input='command'``) instead of the actual actuator outputs.  It
prints a Markdown table (the one in docs/implementation.md) and draws the
tracking errors.

Run:  python examples/implementation_effects.py [--out DIR] [--t-final S]
      [--jobs J]
"""

import argparse
import math
import os
import warnings
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from ahvctl import ActuatorLimits, SensorNoise
from ahvctl.errors import SimulationError
from ahvctl.sim.metrics import run_metrics
from ahvctl.sim.scenarios import SCENARIOS, run_scenario, warm_up

STUDIES = ("disturbance", "case1", "case2")
HARD = ActuatorLimits(delta_e_max=math.radians(10.0),
                      delta_e_rate_max=math.radians(30.0), beta_c_max=1.0)
LOOPS = {
    "ideal": dict(),
    "limited": dict(actuators=ActuatorLimits()),
    "limited+noise": dict(actuators=ActuatorLimits(),
                          sensors=SensorNoise(seed=1)),
    "hard": dict(actuators=HARD),
}


def cases():
    for study in STUDIES:
        for loop in LOOPS:
            for controller in ("ndobc", "baseline"):
                yield study, loop, controller, "actual"
            if loop != "ideal":
                yield study, loop, "ndobc", "command"


def run(case, t_final=None):
    study, loop, controller, observer_input = case
    kw = dict(LOOPS[loop])
    if kw and controller == "ndobc":
        kw["observer_input"] = observer_input
    sc = SCENARIOS[study]
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            r = run_scenario(study, controller, t_final=t_final, **kw)
    except SimulationError as exc:      # singular decoupling too
        return case, {"outcome": f"fails at t = {exc.t:.1f} s"}, None
    m = run_metrics(r, sc.command, actuators=kw.get("actuators"))
    trace = (r.time[::10], np.asarray(r.outputs["V"])[::10] - sc.command[0],
             np.asarray(r.outputs["h"])[::10] - sc.command[1])
    return case, {"outcome": "ok", **m.as_dict()}, trace


def label(case):
    study, loop, controller, observer_input = case
    extra = " (NDO fed commands)" if observer_input == "command" else ""
    return f"{controller}{extra}"


def table(results) -> str:
    rows = ["| study | loop | controller | max abs e_V, last 20 s [ft/s] | "
            "max abs e_h, last 20 s [ft] | IAE h [ft s] | elevator on rate "
            "limit | elevator on stop | beta_c beyond range |",
            "|---|---|---|---:|---:|---:|---:|---:|---:|"]
    for case, m, _ in results:
        study, loop = case[:2]
        if m["outcome"] != "ok":
            rows.append(f"| {study} | {loop} | {label(case)} | "
                        f"{m['outcome']} | | | | | |")
            continue
        rows.append(
            f"| {study} | {loop} | {label(case)} | "
            f"{m['max_error_last20_V']:.3g} | {m['max_error_last20_h']:.3g} | "
            f"{m['iae_h']:.3g} | {m['sat_delta_e_rate']:.1%} | "
            f"{m['sat_delta_e_position']:.1%} | {m['sat_beta_c']:.1%} |")
    return "\n".join(rows)


def figure(results, out_dir):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    styles = {"ideal": "-", "limited": "--", "limited+noise": ":",
              "hard": "-."}
    for study in STUDIES:
        fig, axes = plt.subplots(2, 2, figsize=(11, 6), sharex=True)
        for case, _m, trace in results:
            if case[0] != study or trace is None or case[3] == "command":
                continue
            col = 0 if case[2] == "ndobc" else 1
            t, eV, eh = trace
            axes[0, col].plot(t, eV, styles[case[1]], lw=1, label=case[1])
            axes[1, col].plot(t, eh, styles[case[1]], lw=1, label=case[1])
        for col, name in enumerate(("NDOBC", "baseline")):
            axes[0, col].set_title(name)
            axes[0, col].set_ylabel("V - yr_V [ft/s]")
            axes[1, col].set_ylabel("h - yr_h [ft]")
            axes[1, col].set_xlabel("time [s]")
            axes[0, col].legend(fontsize=8)
        fig.suptitle(f"{SCENARIOS[study].title}: ideal and limited "
                     "actuators, sensor noise")
        fig.tight_layout()
        path = os.path.join(out_dir, f"implementation_{study}.png")
        fig.savefig(path, dpi=100)
        plt.close(fig)
        paths.append(path)
    return paths


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=None, help="directory for the figures")
    ap.add_argument("--t-final", type=float, default=None)
    ap.add_argument("--jobs", type=int, default=os.cpu_count())
    args = ap.parse_args()
    warm_up(("ndobc", "baseline"))
    todo = list(cases())
    with ProcessPoolExecutor(args.jobs) as pool:
        results = list(pool.map(run, todo, [args.t_final] * len(todo)))
    print(table(results))
    if args.out:
        os.makedirs(args.out, exist_ok=True)
        for path in figure(results, args.out):
            print("wrote", path)


if __name__ == "__main__":
    main()
