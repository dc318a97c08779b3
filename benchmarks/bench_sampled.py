"""bench_sampled.py - cost of the sampled-data loop against the continuous one.

For each paper study (Fig. 2 disturbances, case I, case II) with NDOBC this
times a 150 s run of today's continuous loop (``ahvctl.simulate``: the
Fig. 1 interconnect through ``ct.input_output_response``, RK4 at dt = 0.01
s) and of the sampled-data loop at Ts = 0.01 s (``simulate(...,
sample_time=0.01, observer=...)``) with each observer, and prints the
ratios.  The budget: a sampled run costs at most 1.5x a continuous one.

Run:  python benchmarks/bench_sampled.py [--repeat N] [--t-final S]

Medians of --repeat runs; the ratios are the numbers to compare across
machines (both paths are timed alternately, so load from other processes
affects them alike).
"""

from __future__ import annotations

import argparse
import statistics
import time

from ahvctl.sim.scenarios import run_scenario

STUDIES = ("disturbance", "case1", "case2")
OBSERVERS = ("implicit", "explicit", "continuous")


def timed(fn):
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--t-final", type=float, default=150.0)
    args = ap.parse_args()
    T = args.t_final
    run_scenario("nominal", "ndobc", t_final=0.1)                # warm up
    run_scenario("nominal", "ndobc", t_final=0.1, sample_time=0.01)
    print(f"{'study':12s} {'continuous [s]':>14s} " + " ".join(
        f"{o + ' [s]':>15s} {'ratio':>6s}" for o in OBSERVERS))
    worst = 0.0
    for study in STUDIES:
        times = {k: [] for k in ("continuous-loop",) + OBSERVERS}
        for _ in range(args.repeat):            # alternate the paths
            times["continuous-loop"].append(
                timed(lambda s=study: run_scenario(s, "ndobc", t_final=T)))
            for o in OBSERVERS:
                times[o].append(timed(lambda o=o, s=study: run_scenario(
                    s, "ndobc", t_final=T, sample_time=0.01, observer=o)))
        med = {k: statistics.median(v) for k, v in times.items()}
        ratios = {o: med[o] / med["continuous-loop"] for o in OBSERVERS}
        worst = max(worst, *ratios.values())
        print(f"{study:12s} {med['continuous-loop']:14.2f} " + " ".join(
            f"{med[o]:15.2f} {ratios[o]:6.2f}" for o in OBSERVERS))
    print(f"worst ratio sampled / continuous: {worst:.2f} (budget 1.5)")


if __name__ == "__main__":
    main()
