"""nonlinear_margins.py - stability margins of the nonlinear loop, measured.

The paper's finite-time NDO has no linearisation at convergence, so its
loop has no linear margins.  This script measures margins on the nonlinear
Fig. 1 loop instead: a gain, or a pure delay (6th-order Pade), on the
deviation of one plant input from trim, found by bisection as the value at
which the response to a small command step (V +1 ft/s, h +10 ft) stops
dying out (ahvctl.analysis.margins.simulated_gain_margin / simulated_delay_margin).
For the baseline these equal the linear margins of `ahvctl margins`
(tests/test_margins.py checks it); for NDOBC the result depends on what the
NDO reads: the plant's actual inputs (then a gain or delay at the input is
no disturbance to it, and NDOBC's margins are the baseline's) or the
controller's commands.  About 4 minutes on 2 cores.

Run:  python examples/nonlinear_margins.py [--iters N] [--only N]
"""

import argparse
import math
import os
from concurrent.futures import ProcessPoolExecutor

from ahvctl.analysis.margins import simulated_delay_margin, simulated_gain_margin

CASES = [("baseline", "actual"), ("ndobc", "actual"), ("ndobc", "command")]


def measure(args):
    controller, observer_input, channel, iters = args
    kw = dict(iters=iters, observer_input=observer_input)
    lo = simulated_gain_margin(controller, channel, side="low", **kw)
    hi = simulated_gain_margin(controller, channel, side="high", **kw)
    dm = simulated_delay_margin(controller, channel, **kw)
    return args, lo, hi, dm


def db(k):
    return "beyond" if k in (0.0, math.inf) else f"{20 * math.log10(k):+.2f}"


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--iters", type=int, default=7)
    ap.add_argument("--only", type=int, default=None, metavar="N",
                    help="the first N (loop, input) pairs (a quick check)")
    a = ap.parse_args()
    todo = [(c, o, ch, a.iters) for c, o in CASES for ch in (0, 1)]
    todo = todo[:a.only] if a.only else todo
    with ProcessPoolExecutor(os.cpu_count()) as pool:
        rows = list(pool.map(measure, todo))
    print("| loop | input | gain margin low [dB] | gain margin high [dB] | "
          "delay margin [s] |\n|---|---|---|---|---|")
    for (c, o, ch, _), lo, hi, dm in rows:
        name = c if c == "baseline" else f"{c} (NDO reads the {o} input)"
        print(f"| {name} | {('delta_e', 'beta_c')[ch]} | {db(lo[0])} .. "
              f"{db(lo[1])} | {db(hi[0])} .. {db(hi[1])} | "
              f"{dm[0]:.3f} .. {dm[1]:.3f} |")


if __name__ == "__main__":
    main()
