"""digital_montecarlo.py - the digital NDOBC over the uncertainty box.

Does the 100 Hz implementation of the paper's design, with real actuators
and noisy sensors, survive the +-25 % box?  For each sample time Ts in
{0.005, 0.01, 0.02, 0.05} s and each discrete observer (explicit: forward
Euler of eq. (15); implicit: the proper implicit discretisation), a Monte
Carlo of NDOBC and the baseline over the same 2,000 samples of the box, on
the batch engine's sampled-data loop (bit-identical to
``ahvctl.simulate(sample_time=...)``), with ahvctl's limited actuators and
default sensor noise.  It writes one Monte Carlo study a cell, a
``summary.json`` and the Markdown table that docs/digital.md includes.

Run:  python examples/digital_montecarlo.py [--out DIR] [--samples N]
      [--t-final S] [--jobs J] [--resume]
(about 10 minutes on 2 cores for 2,000 samples a cell; each cell resumes)
"""

import argparse
import time

from ahvctl.studies.digital import run_digital_study


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="docs/figures/digital")
    p.add_argument("--samples", type=int, default=2000)
    p.add_argument("--t-final", type=float, default=100.0)
    p.add_argument("--jobs", type=int, default=None)
    p.add_argument("--resume", action="store_true")
    args = p.parse_args(argv)
    t0 = time.perf_counter()
    summary = run_digital_study(args.out, args.samples,
                                t_final=args.t_final, jobs=args.jobs,
                                resume=args.resume, progress=print)
    print(open(f"{args.out}/table.md").read())
    print(f"{len(summary['cells'])} cells in {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
