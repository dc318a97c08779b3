"""Fingerprint of the project's reference runs, to check a change bit for bit.

Writes (``--write FILE.npz``) or compares (``--compare FILE.npz``) every
time, state and output array of:

* the paper's 12 runs (4 scenarios x 3 controllers, 150 s, continuous loop);
* the implementation loop: case II with limited actuators and sensor noise,
  NDOBC, both observer inputs (60 s);
* the sampled-data loop: case II at Ts = 0.01 s with each observer (60 s)
  and with actuators, noise and a computation delay;
* the batch engine: the disturbance scenario over 8 corners of the box,
  each controller (60 s).

``--quick`` shortens every horizon to 10 s.  A comparison prints each
array that differs and exits 1 if any does.

    python benchmarks/fingerprint.py --write /tmp/before.npz
    # ... change the code ...
    python benchmarks/fingerprint.py --compare /tmp/before.npz
"""

from __future__ import annotations

import argparse
import itertools
import sys

import numpy as np

import ahvctl
from ahvctl.sim.scenarios import SCENARIOS, run_scenario


def _add(out: dict, key: str, resp) -> None:
    out[f"{key}/time"] = np.asarray(resp.time)
    out[f"{key}/states"] = np.asarray(resp.states)
    out[f"{key}/outputs"] = np.asarray(resp.outputs)
    out[f"{key}/output_labels"] = np.array(list(resp.output_labels))
    out[f"{key}/state_labels"] = np.array(list(resp.state_labels))


def fingerprint(quick: bool = False) -> dict:
    """Every array of the reference runs, by name."""
    out: dict = {}
    tf = (lambda t: 10.0) if quick else (lambda t: t)
    for sc, ctrl in itertools.product(SCENARIOS, ("ndobc", "baseline",
                                                  "naive")):
        _add(out, f"paper/{sc}/{ctrl}", run_scenario(sc, ctrl,
                                                     t_final=tf(150.0)))
    act, noise = ahvctl.ActuatorLimits(), ahvctl.SensorNoise(seed=3)
    for oi in ("actual", "command"):
        _add(out, f"impl/{oi}", run_scenario(
            "case2", "ndobc", t_final=tf(60.0), actuators=act, sensors=noise,
            observer_input=oi))
    for obs in ("implicit", "explicit", "continuous"):
        _add(out, f"sampled/{obs}", run_scenario(
            "case2", "ndobc", t_final=tf(60.0), sample_time=0.01,
            observer=obs))
    _add(out, "sampled/all", run_scenario(
        "case2", "ndobc", t_final=tf(60.0), sample_time=0.01,
        observer="implicit", delay=True, actuators=act, sensors=noise))
    P = np.array(list(itertools.product((-0.25, 0.25), repeat=3)))
    P = np.hstack([P, np.tile(P[:, :1], (1, 4))])
    for ctrl in ("ndobc", "baseline", "naive"):
        b = ahvctl.simulate_batch("disturbance", ctrl, P, t_final=tf(60.0))
        out[f"batch/{ctrl}/loop_states"] = b.loop_states
        out[f"batch/{ctrl}/inputs"] = b.inputs
        out[f"batch/{ctrl}/commands"] = b.commands
        out[f"batch/{ctrl}/status"] = np.asarray(b.status)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    g = ap.add_mutually_exclusive_group(required=True)
    g.add_argument("--write", metavar="FILE.npz")
    g.add_argument("--compare", metavar="FILE.npz")
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args(argv)
    now = fingerprint(args.quick)
    if args.write:
        np.savez_compressed(args.write, **now)
        print(f"{len(now)} arrays written to {args.write}")
        return 0
    ref = dict(np.load(args.compare))
    bad = 0
    for key in sorted(set(ref) | set(now)):
        a, b = ref.get(key), now.get(key)
        if a is None or b is None:
            print(f"{key}: only in {'the reference' if b is None else 'now'}")
            bad += 1
        elif a.shape != b.shape or not np.array_equal(a, b, equal_nan=(
                a.dtype.kind == "f")):
            diff = (np.nanmax(np.abs(a - b)) if a.shape == b.shape
                    and a.dtype.kind == "f" else "shape/labels")
            print(f"{key}: differs ({diff})")
            bad += 1
    print(f"{len(ref)} arrays compared, {bad} differ")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
