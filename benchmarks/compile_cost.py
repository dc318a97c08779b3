"""compile_cost.py - the first compilation of the batch engine's fused loop.

Generates the model code into a fresh cache (not timed), then times the
first ``simulate_batch`` call of a short run, which compiles the fused
loop (``run_loop_k`` and the functions it calls), the first of a
sampled-data run (``run_sampled_k``) and the first of LANES runs (the
lanes, ``run_lanes_k``), in process CPU time and wall time.
Run it for two trees alternately to compare them:

    XDG_CACHE_HOME=$(mktemp -d) python benchmarks/compile_cost.py

(a fresh ``XDG_CACHE_HOME`` each time: with a warm cache it measures the
load from the cache instead).
"""

from __future__ import annotations

import time

import numpy as np


def main() -> int:
    from ahvctl.model.codegen import compiled
    from ahvctl.sim.batch import simulate_batch

    from ahvctl.sim.spec import LoopSpec

    compiled()
    lanes = compiled().module.LANES
    for what, spec, n in (("fused loop", "ndobc", 1),
                          ("sampled-data loop", LoopSpec(sample_time=0.01),
                           1),
                          ("lanes", "ndobc", lanes)):
        t0, w0 = time.process_time(), time.perf_counter()
        simulate_batch("nominal", spec, np.zeros((n, 7)), t_final=0.02)
        print(f"{what}, first compile: {time.process_time() - t0:.1f} s "
              f"CPU, {time.perf_counter() - w0:.1f} s wall", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
