"""bench_lanes.py - the batch engine's lanes against one sample at a time.

``ahvctl.simulate_batch`` runs the samples of a loop the lanes support
four at a time (:mod:`ahvctl.sim.lanes`, ``run_lanes_k``) and every other
loop one at a time (``run_loop_k``).  This script times both on the same
samples of the Monte Carlo box (uniform, |Delta| <= 0.25, seed 0), calling
the compiled kernels directly (no Python around them), alternately, so
that both see the same load of the machine; it reports the median time per
150 s run of each and the median of the paired ratios, for each scenario
and controller asked, and checks that both give the same trajectories bit
for bit.

Run:  python benchmarks/bench_lanes.py [--repeat N] [--groups N]
      [--scenarios case2,disturbance,nominal] [--controllers ndobc,...]

The ratios are the numbers to compare across machines and loads.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np


def _prepared(scenario, controller, t_final):
    from ahvctl.sim import batch

    batch._RUNS.clear()
    batch.simulate_batch(scenario, controller, np.zeros((1, 7)),
                         t_final=t_final)
    (run,) = batch._RUNS.values()
    return run


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--groups", type=int, default=2,
                    help="groups of LANES samples a timing (default 2)")
    ap.add_argument("--t-final", type=float, default=150.0)
    ap.add_argument("--scenarios", default="case2,disturbance,nominal")
    ap.add_argument("--controllers", default="ndobc,baseline,naive")
    args = ap.parse_args(argv)

    import os

    from ahvctl.model.codegen import compiled
    from ahvctl.model.equations import branch_constants
    from ahvctl.studies.montecarlo import sample_perturbations

    L = compiled().module.LANES
    n = L * args.groups
    P = sample_perturbations(n, "uniform", 0.25, 0)
    consts = [tuple(np.array(c) for c in branch_constants(p)) for p in P]
    print(f"{os.cpu_count()} cores; {n} samples of the box, {args.t_final:g}"
          f" s runs; medians of {args.repeat} alternated timings")
    print(f"{'scenario':<12} {'controller':<10} {'one at a time':>14} "
          f"{'lanes':>9} {'ratio':>6}  bit for bit")
    for scenario in args.scenarios.split(","):
        for controller in args.controllers.split(","):
            run = _prepared(scenario, controller, args.t_final)
            if not run.lanes():
                print(f"{scenario:<12} {controller:<10} (not run by the "
                      "lanes)")
                continue
            m, nx = len(run.T), len(run.X0)
            one = run._buffers(n, m)
            lan = run._buffers(n, m)

            def scalar(run=run, one=one, nx=nx):
                for i in range(n):
                    run._call(*consts[i], [b[i] for b in one], np.zeros(4),
                              np.zeros(nx))

            def lanes(run=run, lan=lan, nx=nx):
                for g in range(0, n, L):
                    sl = slice(g, g + L)
                    run._call_lanes(consts[sl], [b[sl] for b in lan],
                                    np.zeros((L, 4)), np.zeros((L, nx)))
            scalar()
            lanes()
            ts, tl = [], []
            for _ in range(args.repeat):
                t0 = time.perf_counter()
                scalar()
                t1 = time.perf_counter()
                lanes()
                t2 = time.perf_counter()
                ts.append((t1 - t0) / n)
                tl.append((t2 - t1) / n)
            same = all(np.array_equal(a, b, equal_nan=True)
                       for a, b in zip(one, lan))
            ratio = statistics.median(a / b for a, b in zip(ts, tl))
            print(f"{scenario:<12} {controller:<10} "
                  f"{statistics.median(ts) * 1e3:11.2f} ms "
                  f"{statistics.median(tl) * 1e3:6.2f} ms {ratio:6.2f}  "
                  f"{'yes' if same else 'NO'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
