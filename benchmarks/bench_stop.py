"""bench_stop.py - how fast a running study stops on a signal.

Starts a real study in a subprocess (its own process group, as a shell
starts a command), waits until it has written some rows, sends the
signal and times the interval until the command has exited and no
process of its group is left:

* ``ahvctl sweep`` on the one-simulate()-per-run engine, SIGINT to the
  group (Ctrl-C) and SIGTERM to the command alone;
* ``ahvctl montecarlo`` on the batch engine, SIGINT to the group.

The tests (tests/test_studies.py, tests/test_montecarlo.py) assert only
the outcome of a stop (exit status 130 / 143, no process left, the
resumed file equal to the uninterrupted one); the latency is measured
here, where load from other processes cannot fail a test.  The runner
checks for a stop every 0.1 s and kills its workers at once, so the
expected latency is a fraction of a second plus the interpreter's exit.

Run:  python benchmarks/bench_stop.py [--repeat N]
"""

from __future__ import annotations

import argparse
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ENV = dict(os.environ, MPLBACKEND="Agg")
SWEEP = [sys.executable, "-m", "ahvctl.cli", "sweep", "--samples", "24",
         "--seed", "3", "--t-final", "30", "--controllers", "ndobc,baseline",
         "--jobs", "2", "--engine", "interconnect"]
MONTECARLO = [sys.executable, "-m", "ahvctl.cli", "montecarlo", "--samples",
              "400", "--t-final", "40", "--seed", "2", "--jobs", "2",
              "--controllers", "ndobc,baseline"]


def group_alive(pgid: int) -> bool:
    out = subprocess.run(["pgrep", "-g", str(pgid)], capture_output=True)
    return bool(out.stdout.strip())


def stop_latency(args, csv_name, signum, to_group, rows=5) -> tuple[float, int]:
    """Seconds from the signal to the last process of the group gone, and
    the exit status."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "study"
        proc = subprocess.Popen(args + ["--out", str(out)], env=ENV,
                                stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL,
                                start_new_session=True)
        path = out / csv_name
        while not (path.exists() and path.read_text().count("\n") > rows):
            if proc.poll() is not None:
                raise RuntimeError("the study ended before it was stopped")
            time.sleep(0.02)
        t0 = time.perf_counter()
        if to_group:
            os.killpg(proc.pid, signum)
        else:
            proc.send_signal(signum)
        status = proc.wait(timeout=120)
        while group_alive(proc.pid):
            time.sleep(0.01)
        return time.perf_counter() - t0, status


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    cases = [("sweep, SIGINT to the group", SWEEP, "sweep.csv",
              signal.SIGINT, True),
             ("sweep, SIGTERM to the command", SWEEP, "sweep.csv",
              signal.SIGTERM, False),
             ("montecarlo, SIGINT to the group", MONTECARLO,
              "montecarlo.csv", signal.SIGINT, True)]
    print(f"{'study and signal':36s} {'median [s]':>10s} {'max [s]':>8s}  "
          "exit status")
    for label, cmd, name, signum, group in cases:
        times, codes = [], set()
        for _ in range(args.repeat):
            dt, code = stop_latency(cmd, name, signum, group,
                                    rows=40 if name == "montecarlo.csv" else 5)
            times.append(dt)
            codes.add(code)
        print(f"{label:36s} {statistics.median(times):10.2f} "
              f"{max(times):8.2f}  {sorted(codes)}")


if __name__ == "__main__":
    main()
