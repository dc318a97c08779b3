"""bench.py - timing and accuracy of ahvctl's simulation path.

For each paper run (scenario x controller) this prints the median wall time
of a 150 s run at dt = 0.01 s, the number of right-hand-side and output
evaluations, the cost of one evaluation of each block and of the
interconnect itself, and the ratio to a *fused* single-block version of the
same loop (one ``ct.nlsys`` calling the same compiled kernels, no
interconnect): the price of keeping plant, observer and controller as
separate blocks.  It then compares the default step with dt = 0.001 s, the
plain-Python reference implementation with the default one, and times
``ahvctl reproduce``.

Run:  python benchmarks/bench.py [--repeat N] [--quick] [--no-reproduce]

Timings vary between runs on a shared machine; medians of --repeat runs are
reported, and ratios are the numbers to compare across machines.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time

import control as ct
import numpy as np

from ahvctl.blocks.controllers import Gains, law_coefficients
from ahvctl.blocks.observer import ndo_gains
from ahvctl.model.codegen import compiled
from ahvctl.sim.loop import closed_loop
from ahvctl.sim.scenarios import SCENARIOS, run_scenario
from ahvctl.sim.simulate import simulate

RUNS = [(s, c) for s in ("disturbance", "case1", "case2")
        for c in ("ndobc", "baseline")]


def median_time(fn, repeat):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


# --------------------------------------------------------------------------
# The fused single-block loop: same kernels, no interconnect
# --------------------------------------------------------------------------
def fused_loop(controller: str, perturbations) -> ct.NonlinearIOSystem:
    """Plant + observer + controller as one ct.nlsys on the same kernels."""
    mod = compiled().module
    from ahvctl.constants import NDO_L, NDO_LAMBDA, SINGULAR_RTOL
    from ahvctl.model import branch_constants, envelope_bounds
    pl, ph = (np.array(c) for c in branch_constants(perturbations))
    nl, nh = (np.array(c) for c in branch_constants())
    env = envelope_bounds()
    comp = "full" if controller == "ndobc" else "none"
    gvals = tuple(Gains().as_params().values())
    _, weights = law_coefficients(gvals, comp)
    g, W = np.array(gvals), np.array(weights, dtype=float).reshape(-1, 3)
    k0, k1, k2 = (np.array(k) for k in ndo_gains(NDO_LAMBDA, NDO_L))
    zero6 = np.zeros(6)
    observer = controller == "ndobc"

    def law(X, U):
        x = X[:7]
        res = mod.control_law_k(x, U[:2], X[7:13] if observer else zero6, g,
                                W, nl, nh, env, SINGULAR_RTOL)
        if res[2] != 0:
            raise RuntimeError("fused loop: envelope or singular A(x)")
        return res[:2]

    def rhs(t, X, U, params):
        u = law(X, U)
        xp = mod.plant_rhs_k(X[:7], np.concatenate([u, U[2:]]), pl, ph)
        if not observer:
            return xp
        xo = mod.ndo_rhs_k(X[7:], np.concatenate([X[:7], u]), k0, k1, k2,
                           nl, nh)
        return np.concatenate([xp, xo])

    def out(t, X, U, params):
        return np.concatenate([X[:7], law(X, U)])

    from ahvctl.blocks.observer import NDO_STATES
    from ahvctl.constants import INPUT_NAMES, STATE_NAMES
    states = [f"plant_{n}" for n in STATE_NAMES] + (
        [f"ndo_{n}" for n in NDO_STATES] if observer else [])
    return ct.nlsys(rhs, out, states=states, inputs=8,
                    outputs=list(STATE_NAMES + INPUT_NAMES), name="fused")


def run_fused(scenario, controller, dt=0.01, t_final=None):
    """The fused loop through the same simulate() (same solver settings)."""
    sc = SCENARIOS[scenario]
    return simulate(loop=fused_loop(controller, sc.perturbations),
                    t_final=t_final or sc.t_final, dt=dt, command=sc.command,
                    disturbance=sc.disturbance, breakpoints=sc.breakpoints)


# --------------------------------------------------------------------------
# Per-evaluation costs
# --------------------------------------------------------------------------
def per_call_costs(loop, resp, n=3000):
    """Microsecond cost of one evaluation of each block and of the loop."""
    loop._update_params({})
    X = np.asarray(resp.states)
    U = np.asarray(resp.inputs)
    pick = np.linspace(0, X.shape[1] - 1, 100).astype(int)
    pts = [(X[:, k].copy(), U[:, k].copy()) for k in pick]
    out = {}

    def cycle(fn):
        t0 = time.perf_counter()
        for i in range(n):
            fn(*pts[i % len(pts)])
        return (time.perf_counter() - t0) / n * 1e6

    out["loop._rhs"] = cycle(lambda x, u: loop._rhs(0.0, x, u))
    out["loop._out"] = cycle(lambda x, u: loop._out(0.0, x, u))
    # block inputs as the schedule forms them, then each block alone
    blocks = {}
    for x, u in pts:
        y = loop._signals(0.0, x, u)
        for blk, _f, xs, sel, idx, conn, inp in loop._dynamic_steps:
            blocks.setdefault(blk.name, []).append(
                ("rhs", blk, x[xs], y[idx] if sel
                 else conn @ y[:loop._ny] + inp @ u))
        for blk, _f, xs, _ys, sel, idx, conn, inp in loop._static_steps:
            blocks.setdefault(blk.name, []).append(
                ("out", blk, x[xs], y[idx] if sel
                 else conn @ y[:loop._ny] + inp @ u))
    for name, calls in blocks.items():
        t0 = time.perf_counter()
        for i in range(n):
            kind, blk, xi, ui = calls[i % len(calls)]
            fn = blk.updfcn if kind == "rhs" else blk.outfcn
            fn(0.0, xi, ui, blk._current_params)
        out[name] = (time.perf_counter() - t0) / n * 1e6
    out["interconnect"] = out["loop._rhs"] - sum(
        out[k] for k in blocks)
    return out


def count_evaluations(loop, scenario):
    counts = {"rhs": 0, "out": 0}
    rhs, outf = loop._rhs, loop._out

    def crhs(t, x, u):
        counts["rhs"] += 1
        return rhs(t, x, u)

    def cout(t, x, u):
        counts["out"] += 1
        return outf(t, x, u)
    loop._rhs, loop._out = crhs, cout
    try:
        sc = SCENARIOS[scenario]
        simulate(loop=loop, t_final=sc.t_final, command=sc.command,
                 disturbance=sc.disturbance, breakpoints=sc.breakpoints)
    finally:
        del loop._rhs, loop._out
    return counts


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--quick", action="store_true",
                    help="one scenario only, no dt = 0.001 s comparison")
    ap.add_argument("--no-reproduce", action="store_true")
    args = ap.parse_args()

    print(f"machine: {platform.processor() or platform.machine()}, "
          f"{os.cpu_count()} cores, Python {platform.python_version()}, "
          f"control {ct.__version__}, numpy {np.__version__}, backend "
          f"{'numba' if compiled().module.HAVE_NUMBA else 'python'}")
    t0 = time.perf_counter()
    run_scenario("nominal", "ndobc", t_final=0.02)       # load kernels
    run_scenario("nominal", "baseline", t_final=0.02)
    for c in ("ndobc", "baseline"):      # compile the fused loop's calls
        run_fused("nominal", c, t_final=0.02)
    print(f"first use (generated code and compiled kernels, from the disk "
          f"cache if present): "
          f"{time.perf_counter() - t0:.2f} s\n")

    runs = RUNS[:2] if args.quick else RUNS
    print(f"{'run':24s} {'wall [s]':>9s} {'fused [s]':>9s} {'ratio':>6s} "
          f"{'rhs evals':>9s} {'out evals':>9s} {'loop rhs':>9s} "
          f"{'plant':>6s} {'ndo':>6s} {'ctrl':>6s} {'intercon':>8s} "
          f"{'rest':>6s}")
    print(f"{'':24s} {'':>9s} {'':>9s} {'':>6s} {'':>9s} {'':>9s} "
          f"{'[us]':>9s} {'[us]':>6s} {'[us]':>6s} {'[us]':>6s} {'[us]':>8s} "
          f"{'[s]':>6s}")
    for scenario, controller in runs:
        sc = SCENARIOS[scenario]
        loop = closed_loop(controller, sc.perturbations)
        wall, resp = median_time(lambda loop=loop, sc=sc: simulate(
            loop=loop, t_final=sc.t_final, command=sc.command,
            disturbance=sc.disturbance, breakpoints=sc.breakpoints),
            args.repeat)
        fused, fresp = median_time(
            lambda s=scenario, c=controller: run_fused(s, c), args.repeat)
        diff = np.abs(np.asarray(fresp.outputs[:9])
                      - np.asarray(resp.outputs[:9])).max()
        assert diff == 0.0, f"fused loop differs by {diff}"
        counts = count_evaluations(loop, scenario)
        cost = per_call_costs(loop, resp)
        rest = wall - (counts["rhs"] * cost["loop._rhs"]
                       + counts["out"] * cost["loop._out"]) * 1e-6
        print(f"{scenario + ' / ' + controller:24s} {wall:9.2f} {fused:9.2f} "
              f"{wall / fused:6.2f} {counts['rhs']:9d} {counts['out']:9d} "
              f"{cost['loop._rhs']:9.2f} {cost.get('plant', 0):6.2f} "
              f"{cost.get('ndo', 0):6.2f} {cost.get('controller', 0):6.2f} "
              f"{cost['interconnect']:8.2f} {rest:6.2f}")
    print("\n'rest': python-control's input interpolation, solve_ivp and the "
          "RK4 steps (wall - evaluations x their cost).")

    # the batch engine (ahvctl.simulate_batch) beside the interconnect path
    batch_numbers(runs, args.repeat)

    # plain-Python reference (pre-optimisation) vs default
    sc = SCENARIOS["disturbance"]
    ref = closed_loop("ndobc", backend="python", schedule=False)
    wall_ref, rref = median_time(lambda: simulate(
        loop=ref, t_final=sc.t_final, disturbance=sc.disturbance,
        breakpoints=sc.breakpoints), 1)
    wall_new, rnew = median_time(lambda: simulate(
        t_final=sc.t_final, disturbance=sc.disturbance,
        breakpoints=sc.breakpoints), args.repeat)
    d = np.abs(np.asarray(rnew.outputs) - np.asarray(rref.outputs)).max()
    print(f"\ndisturbance / ndobc: plain-Python reference with python-"
          f"control's iterating interconnect {wall_ref:.2f} s, default "
          f"{wall_new:.2f} s: {wall_ref / wall_new:.1f}x faster; largest "
          f"difference of any output {d:.3g}")

    if not args.quick:
        print("\naccuracy of dt = 0.01 s against dt = 0.001 s (150 s runs):")
        names = ("V", "gamma", "h", "alpha", "q", "beta", "beta_dot")
        units = ("ft/s", "rad", "ft", "rad", "rad/s", "-", "1/s")
        for scenario in ("disturbance", "case2"):
            a = run_scenario(scenario, "ndobc", dt=0.01)
            b = run_scenario(scenario, "ndobc", dt=0.001)
            dev = np.abs(np.asarray(a.outputs[:7])
                         - np.asarray(b.outputs[:7])[:, ::10]).max(axis=1)
            print(f"  {scenario:12s} " + ", ".join(
                f"{n} {v:.2g} {u}" for n, v, u in zip(names, dev, units)))

    if not args.no_reproduce:
        times = []
        for _ in range(args.repeat):
            with tempfile.TemporaryDirectory() as tmp:
                t0 = time.perf_counter()
                subprocess.run([sys.executable, "-m", "ahvctl.cli",
                                "reproduce", "--out", tmp], check=True,
                               capture_output=True)
                times.append(time.perf_counter() - t0)
        print(f"\nahvctl reproduce (whole command, 6 runs + figures): median "
              f"{statistics.median(times):.1f} s of {len(times)} "
              f"({', '.join(f'{t:.1f}' for t in times)})")



def batch_numbers(runs, repeat):
    """One 150 s run on the batch engine against simulate(), Monte Carlo
    runs per second on one core, and the 384-run corner sweep (100 s) with
    either engine."""
    from ahvctl.constants import PERTURBATION_NAMES
    from ahvctl.model import perturbation_dict
    from ahvctl.sim.batch import simulate_batch

    print(f"\n{'batch engine':24s} {'simulate':>9s} {'batch':>9s} "
          f"{'ratio':>6s}  (150 s runs, one core; same trajectories)")
    for scenario, controller in runs:
        d = perturbation_dict(SCENARIOS[scenario].perturbations)
        P = np.array([[d[k] for k in PERTURBATION_NAMES]])
        simulate_batch(scenario, controller, P, t_final=0.02)
        wall, resp = median_time(
            lambda s=scenario, c=controller: run_scenario(s, c), repeat)
        bwall, b = median_time(
            lambda s=scenario, c=controller, P=P: simulate_batch(s, c, P),
            max(repeat, 7))
        same = np.array_equal(np.asarray(resp.states).T, b.loop_states[0])
        print(f"{scenario + ' / ' + controller:24s} {wall:9.3f} {bwall:9.3f} "
              f"{wall / bwall:6.1f}  {'bit-identical' if same else 'DIFFERS'}")
    sampled_numbers(repeat)
    montecarlo_rate()
    sweep_numbers()


def sampled_numbers(repeat, n=10):
    """The sampled-data loop on the batch engine against the continuous
    loop on it (150 s case II runs of NDOBC, n perturbed samples a call,
    one core): per-run times and their ratio."""
    import warnings

    from ahvctl import ActuatorLimits, LoopSpec, SensorNoise
    from ahvctl.sim.batch import simulate_batch

    P = np.random.default_rng(0).uniform(-0.25, 0.25, (n, 7))
    hw = dict(actuators=ActuatorLimits(), sensors=SensorNoise())
    pairs = {"implicit NDO, Ts 0.01 s": (LoopSpec(),
                                         LoopSpec(sample_time=0.01)),
             "explicit NDO": (LoopSpec(),
                              LoopSpec(sample_time=0.01, observer="explicit")),
             "actuators + noise + delay": (LoopSpec(**hw), LoopSpec(
                 sample_time=0.01, delay=True, **hw))}
    print(f"\n{'batch engine, 150 s case II':28s} {'continuous [ms]':>15s} "
          f"{'sampled [ms]':>12s} {'ratio':>6s}  (the continuous loop one "
          "sample at a time)")
    lanes = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for name, specs in pairs.items():
            times = []
            for spec in specs:
                simulate_batch("case2", spec, P[:1], t_final=0.02)  # set-up
                with _lanes_off():
                    wall, _ = median_time(lambda spec=spec: simulate_batch(
                        "case2", spec, P), max(repeat, 5))
                times.append(wall / n)
                if spec == specs[0] and spec.actuators is None:
                    wall, _ = median_time(lambda spec=spec: simulate_batch(
                        "case2", spec, P), max(repeat, 5))
                    lanes[name] = (wall / n, times[0], times)
            print(f"{name:28s} {times[0] * 1e3:15.2f} {times[1] * 1e3:12.2f} "
                  f"{times[1] / times[0]:6.2f}")
    for name, (lane, one, times) in lanes.items():
        print(f"{name:28s} continuous with the lanes: {lane * 1e3:.2f} ms a "
              f"run ({one / lane:.2f}x faster than one at a time); sampled/"
              f"lanes {times[1] / lane:.2f}")


class _lanes_off:
    """AHVCTL_LANES=0 inside: every sample one at a time."""

    def __enter__(self):
        self._was = os.environ.get("AHVCTL_LANES")
        os.environ["AHVCTL_LANES"] = "0"

    def __exit__(self, *exc):
        if self._was is None:
            del os.environ["AHVCTL_LANES"]
        else:
            os.environ["AHVCTL_LANES"] = self._was


def montecarlo_rate(n=40):
    """Runs per second of ``ahvctl montecarlo``'s tasks (100 s, commands
    only, the first n samples of seed 0) in this process: one core."""
    from ahvctl import LoopSpec
    from ahvctl.studies.montecarlo import _task, sample_perturbations

    from ahvctl.studies.montecarlo import BLOCK

    P = sample_perturbations(n, seed=0)
    total = 0.0
    for c in ("ndobc", "baseline", "naive"):
        spec = LoopSpec(controller=c)
        _task(([0], P[:1], c, "nominal", 100.0, 0.01, spec, None))  # set-up
        t0 = time.perf_counter()
        for i in range(0, n, BLOCK):
            idx = list(range(i, min(i + BLOCK, n)))
            _task((idx, P[idx], c, "nominal", 100.0, 0.01, spec, None))
        dt = (time.perf_counter() - t0) / n
        total += dt
        print(f"montecarlo task, {c:8s}: {dt * 1e3:6.1f} ms per 100 s run "
              f"({BLOCK} samples a task)")
    print(f"montecarlo, three controllers: {3 / total:.0f} runs/s on one "
          f"core (30,000 runs: {30000 * total / 3:.0f} s of one core)")


def sweep_numbers():
    """The 384-run corner sweep (100 s) with either engine."""
    from ahvctl.studies.sweep import box_corners, run_sweep

    corners = box_corners()
    for engine in ("batch", "interconnect"):
        t0 = time.perf_counter()
        run_sweep(corners, ("ndobc", "baseline", "naive"), t_final=100.0,
                  engine=engine)
        print(f"128-corner sweep x 3 controllers, 100 s, {os.cpu_count()} "
              f"processes, engine {engine}: {time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()
