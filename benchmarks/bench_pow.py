"""bench_pow.py - pow_k (the maths library's pow written out) against the
library's pow.

``ahvctl.tools.pow_kernel.pow_k`` is glibc's pow, operation for
operation, for the observer's |e|^(2/3) in the batch engine's lanes.
This script times, in compiled loops (alternately, medians of the
repeats):

1. 24 powers a pass (six channels x four lanes, the arguments the
   observer's errors of a case II run give), from the library and from
   ``pow_k``: nanoseconds a power;
2. the observer's update of the lanes (``_ndo_lanes_k``: the 24 powers
   and the arithmetic around them) with each: nanoseconds a sample;

and checks both give the same bits.

Run:  python benchmarks/bench_pow.py [--repeat N] [--passes N]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--passes", type=int, default=60000,
                    help="passes a timing (default 60,000: a 150 s run's "
                    "right-side evaluations)")
    args = ap.parse_args(argv)

    import numba

    from ahvctl.constants import NDO_L, NDO_LAMBDA
    from ahvctl.blocks.observer import ndo_gains
    from ahvctl.model.codegen import compiled
    from ahvctl.sim import batch
    from ahvctl.studies.montecarlo import sample_perturbations

    m = compiled().module
    L = m.LANES
    P = sample_perturbations(L, "uniform", 0.25, 0)
    r = batch.simulate_batch("case2", "ndobc", P, t_final=20.0)
    X = np.ascontiguousarray(r.loop_states[:, -1, :].T).ravel()
    xbar = list(m.XBAR_INDEX)
    errs = np.abs(r.loop_states[:, -1, 13:19] - r.loop_states[:, -1, xbar])
    xs = np.ascontiguousarray(errs.T).ravel()        # lane-minor
    k0, k1, k2 = (np.array(k) for k in ndo_gains(NDO_LAMBDA, NDO_L))
    F = np.zeros(7 * L)
    pow_k = m.pow_k

    @numba.njit(error_model="numpy")
    def powers(n, xs, out, written):
        for _ in range(n):
            for j in range(xs.shape[0]):
                a = xs[j]
                if written:
                    p = pow_k(a if a != 0.0 else 1.0, 2.0 / 3.0)
                    out[j] = 0.0 if a == 0.0 else p
                else:
                    out[j] = a ** (2.0 / 3.0)
            xs[0] = xs[0] + 0.0 * out[1]        # a dependence between passes
        return 0

    @numba.njit
    def updates(n, X, F, out, written):
        for _ in range(n):
            m._ndo_lanes_k(X, 7, k0, k1, k2, F, out, written)
            X[0] = X[0] + 0.0 * out[7 * L]
        return 0

    outs = {}
    cases = {"powers": (powers, lambda: (xs.copy(), np.zeros(len(xs))),
                        len(xs)),
             "observer update": (updates,
                                 lambda: (X.copy(), F, np.zeros(len(X))),
                                 L)}
    with batch._vectorised():
        for name, (fn, make, per) in cases.items():
            times = {True: [], False: []}
            for written in (True, False):
                a = make()
                fn(2, *a, written)
                outs[name, written] = a[-1].copy()
            for k in range(args.repeat):
                for written in ((True, False) if k % 2 else (False, True)):
                    a = make()
                    t0 = time.perf_counter()
                    fn(args.passes, *a, written)
                    times[written].append(time.perf_counter() - t0)
            lib = statistics.median(times[False]) / args.passes / per * 1e9
            wr = statistics.median(times[True]) / args.passes / per * 1e9
            same = np.array_equal(outs[name, True], outs[name, False])
            unit = "a power" if name == "powers" else "a sample"
            print(f"{name:16s} library {lib:6.1f} ns {unit}, pow_k "
                  f"{wr:6.1f} ns: {lib / wr:.2f} times faster; same bits: "
                  f"{'yes' if same else 'NO'}")
    print(f"pow_k is the library's pow on the check arguments: "
          f"{batch.pow_port_exact()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
