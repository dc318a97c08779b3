"""case2_investigation.py - why does the case II baseline settle here when
the paper says it "tends to be unstable"?

The paper (Section V.B): "It is observed from Fig. 4 that the baseline
controller results in a very poor tracking performance.  All the variables
under the baseline controller tend to be unstable".  With ahvctl's reading
of the model the case II baseline settles with a 145 ft altitude offset.
This script tests, one run each, the hypotheses a reader would try
(investigate, do not tune: the paper's formula stays the default):

* a longer horizon (300 s, 600 s);
* other readings of the perturbation: Delta C_Malpha with the other sign
  (+0.25 while the rest is -0.25), Delta c_e with the other sign, both;
  Delta added to C_Malpha instead of scaling it (an additive reading makes
  no sense in units for the other six: m + 0.25 slug);
  every perturbation +0.25 except C_Malpha (the corner the sweep found
  failing has c_e -25 %, C_Malpha +25 %);
* starting from the perturbed plant's own trim instead of the nominal one;
* other engine constants (zeta, wn) = (0.7, 20) and (0.9, 10), the values
  of Wang & Stengel-based codes, in the plant and the design alike;
* limits on delta_e and beta_c (ahvctl.ActuatorLimits(), and beta_c <= 1).

It prints a Markdown table (the one in docs/reproduction.md): for each
hypothesis the baseline's end error and its drift over the last third of
the run, and whether it diverges.

Run:  python examples/case2_investigation.py [--only N]
"""

import os
import warnings
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from ahvctl import ActuatorLimits
from ahvctl.constants import NOMINAL, PERTURBATION_NAMES
from ahvctl.errors import SimulationError
from ahvctl.model import C_MA_NOMINAL

CASE2 = dict.fromkeys(PERTURBATION_NAMES, -0.25)
HYPOTHESES = [
    ("the paper's formula (ahvctl's default), 150 s", dict()),
    ("horizon 300 s", dict(t_final=300.0)),
    ("horizon 600 s", dict(t_final=600.0)),
    ("Delta C_Malpha = +0.25 (other sign)",
     dict(perturbations={**CASE2, "D_CMa": 0.25})),
    ("Delta c_e = +0.25 (other sign)",
     dict(perturbations={**CASE2, "D_ce": 0.25})),
    ("both signs flipped", dict(perturbations={**CASE2, "D_CMa": 0.25,
                                               "D_ce": 0.25})),
    ("additive Delta on C_Malpha: C_Malpha - 0.25",
     dict(perturbations={**CASE2, "D_CMa": -0.25 / C_MA_NOMINAL})),
    ("additive Delta on C_Malpha: C_Malpha + 0.25",
     dict(perturbations={**CASE2, "D_CMa": 0.25 / C_MA_NOMINAL})),
    ("all +0.25 but Delta C_Malpha = -0.25",
     dict(perturbations={**dict.fromkeys(PERTURBATION_NAMES, 0.25),
                         "D_CMa": -0.25})),
    ("start at the perturbed plant's own trim", dict(own_trim=True)),
    ("engine zeta = 0.7, wn = 20 rad/s", dict(engine=(0.7, 20.0))),
    ("engine zeta = 0.9, wn = 10 rad/s", dict(engine=(0.9, 10.0))),
    ("actuator limits (ActuatorLimits())",
     dict(actuators=ActuatorLimits())),
    ("actuator limits, beta_c <= 1",
     dict(actuators=ActuatorLimits(beta_c_max=1.0))),
]


def run(item):
    label, h = item
    from ahvctl import model
    from ahvctl.blocks.trim import trim
    from ahvctl.sim.scenarios import run_scenario

    if "engine" in h:          # the design's and the plant's constants
        zeta, wn = h["engine"]
        nominal = dict(NOMINAL, zeta=zeta, wn=wn)
        defaults = list(model.constants_vector.__defaults__)
        defaults[2] = nominal
        model.constants_vector.__defaults__ = tuple(defaults)
        model._branch_constants.cache_clear()
    kw = {}
    if h.get("own_trim"):
        kw["x0"] = trim(perturbations=-0.25).x
    t_final = h.get("t_final", 150.0)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            r = run_scenario("case2", "baseline", t_final=t_final,
                             perturbations=h.get("perturbations", -0.25),
                             actuators=h.get("actuators"), **kw)
    except SimulationError as exc:      # singular decoupling too
        return label, f"diverges: {type(exc).__name__} at t = {exc.t:.1f} s"
    t = r.time
    eV = np.asarray(r.outputs["V"]) - 15180.0
    eh = np.asarray(r.outputs["h"]) - 112000.0
    third = t >= 2 * t[-1] / 3
    drift_h = float(eh[third].max() - eh[third].min())
    return label, (f"e_V {eV[-1]:+.3g} ft/s, e_h {eh[-1]:+.4g} ft at "
                   f"{t[-1]:g} s; h varies by {drift_h:.3g} ft over the last "
                   f"third; peak |e_h| after 30 s "
                   f"{np.abs(eh[t >= 30]).max():.4g} ft")


def main():
    import argparse
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", type=int, default=None, metavar="N",
                    help="the first N hypotheses (a quick check)")
    a = ap.parse_args()
    todo = HYPOTHESES[:a.only] if a.only else HYPOTHESES
    with ProcessPoolExecutor(os.cpu_count()) as pool:
        rows = list(pool.map(run, todo))
    print("| hypothesis | case II baseline |\n|---|---|")
    for label, text in rows:
        print(f"| {label} | {text} |")


if __name__ == "__main__":
    main()
