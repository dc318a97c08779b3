"""profile_batch.py - what limits the batch engine's fused loop.

A 150 s NDOBC run of the paper's case II at dt = 0.01 s is 15,000 RK4
steps, 60,000 evaluations of the loop's right side.  This script

1. times the compiled fused loop alone (``run_loop_k`` called directly,
   no Python around it) and one ``simulate_batch`` run;
2. samples where a run's time goes, by function of the compiled code,
   with ``perf`` (Linux; skipped with a message where it is missing): it
   compiles the generated module afresh in a temporary numba cache (about
   a minute: only freshly compiled code keeps its object file, from which
   the functions' addresses are written into perf's map file
   /tmp/perf-PID.map), runs the loop, and reports the shares of the
   compiled functions and of the maths library.  ``_law_k`` is the control
   law with its Lie terms (eq. 18: one compiled copy, called at every
   stage); ``rk4_advance_k`` the RK4 steps of a run (one call), with the
   plant, the NDO, the interpolation of the inputs, the loop's signals
   and the output rows inlined into it; ``_run_loop_impl`` the run's
   bookkeeping;
3. counts the instructions of each compiled function (its assembly):
   scalar divisions and square roots (tens of cycles each, not
   pipelined like multiplications), other floating-point arithmetic,
   calls, branches, and packed (vector) instructions.

The working set of a run (state, stages, work arrays, constants: a few
kilobytes) stays in the L1 cache, so memory bandwidth is not a limit;
the numbers say whether arithmetic or calls and branches are.

With ``--lanes`` it times and samples the lanes (``run_lanes_k``, four
samples of the Monte Carlo box a call) instead.

Run:  python benchmarks/profile_batch.py [--repeat N] [--runs N] [--no-perf]
      [--lanes]

Timings vary with the machine and its load; the shares are the numbers
to compare.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from collections import Counter

import numpy as np

#: Functions of the fused loop and of its lanes reported by name (the
#: rest: "other").
FUNCTIONS = ("_law_k", "rk4_advance_k", "_run_loop_impl", "_theta_at_k",
             "_reset_k", "loop_signals_call", "_spacing_k", "_lanes_impl",
             "_lie_terms_lanes_k", "_rhs_lanes_k", "_x_calls_lanes_k",
             "_lanes_law_k", "_ndo_lanes_k")


def _capture(scenario="case2", controller="ndobc", t_final=150.0):
    """The prepared fused run of simulate_batch (what run_loop_k gets)."""
    from ahvctl.sim import batch
    from ahvctl.sim.batch import simulate_batch

    batch._RUNS.clear()
    simulate_batch(scenario, controller, np.zeros((1, 7)), t_final=t_final)
    (run,) = batch._RUNS.values()
    return run


def _run_args(run):
    """run_loop_k's arguments for the nominal plant (as _Run._call)."""
    from ahvctl.model.equations import branch_constants
    from ahvctl.sim import batch

    lo, hi = (np.array(c) for c in branch_constants(np.zeros(7)))
    bufs = run._buffers(1, len(run.T))
    a = run.arrays
    return (run.T_in, run.U, run.T, run.X0, a["cfg"], lo, hi, a["c_lo"],
            a["c_hi"], a["k0"], a["k1"], a["k2"], a["gains"], a["weights"],
            a["envelope"], batch.SINGULAR_RTOL, a["act"], run.noise_table,
            a["ts"], a["bias"], a["lag"], a["faults"], a["stops"], run.dt,
            run.jumps, run.beta_index, batch._MARGIN, bufs[0][0], bufs[1][0],
            np.zeros(4), np.zeros(len(run.X0)))


def _lanes_args(run):
    """run_lanes_k's arguments for LANES samples of the Monte Carlo box
    (as _Run._call_lanes)."""
    from ahvctl.model.codegen import compiled
    from ahvctl.model.equations import branch_constants
    from ahvctl.sim import batch
    from ahvctl.studies.montecarlo import sample_perturbations

    L = compiled().module.LANES
    consts = [branch_constants(p)
              for p in sample_perturbations(L, "uniform", 0.25, 0)]
    lo = np.array([c[0] for c in consts])
    hi = np.array([c[1] for c in consts])
    bufs = run._buffers(L, len(run.T))
    a = run.arrays
    return (run.T_in, run.U, run.T, run.X0, a["cfg"], lo, hi, a["c_lo"],
            a["c_hi"], a["k0"], a["k1"], a["k2"], a["gains"], a["weights"],
            a["envelope"], batch.SINGULAR_RTOL, a["act"], run.noise_table,
            a["ts"], a["bias"], a["lag"], a["faults"], a["stops"], run.dt,
            run.jumps, run.beta_index, batch._MARGIN, bufs[0], bufs[1],
            np.zeros((L, 4)), np.zeros((L, len(run.X0))), L,
            np.zeros(L, dtype=np.int64), batch.pow_port_exact())


def _median(fn, repeat):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def _libraries(dispatcher):
    """The code libraries of a compiled function and of all it links."""
    root = next(iter(dispatcher.overloads.values())).library
    libs, todo = [], [root]
    while todo:
        lib = todo.pop()
        if any(lib is x for x in libs):
            continue
        libs.append(lib)
        todo.extend(getattr(lib, "_linking_libraries", []))
    return libs


def _short(symbol: str) -> str:
    for name in FUNCTIONS:
        if re.search(rf"\d{name}B", symbol) or symbol.endswith(name):
            return name
    return symbol


def _function_map(dispatcher, workdir):
    """[(address, size, name)] of the compiled functions (freshly compiled
    code only: code loaded from numba's cache has no object file)."""
    rows = []
    for k, lib in enumerate(_libraries(dispatcher)):
        try:
            obj = lib._get_compiled_object()
        except Exception:        # noqa: BLE001 - loaded from the cache
            continue
        path = os.path.join(workdir, f"lib{k}.o")
        with open(path, "wb") as f:
            f.write(obj)
        nm = subprocess.run(["nm", "--defined-only", "-S", path],
                            capture_output=True, text=True).stdout
        for line in nm.splitlines():
            parts = line.split()
            if len(parts) != 4 or parts[2] not in "tT":
                continue
            try:
                addr = lib.get_pointer_to_function(parts[3])
            except Exception:    # noqa: BLE001 - not an entry point
                continue
            if addr:
                rows.append((addr, int(parts[1], 16), _short(parts[3])))
    return sorted(rows)


def _instruction_mix(dispatcher) -> dict:
    """Counts of instruction kinds in the assembly of each named function
    (static counts: what the code contains, not how often it runs).  A
    library's assembly repeats the functions it links: each compiled
    function (symbol) is counted once; a name's specialisations add up."""
    per_symbol = {}
    for lib in _libraries(dispatcher):
        try:
            asm = lib.get_asm_str()
        except Exception:        # noqa: BLE001 - loaded from the cache
            continue
        symbol, counts = None, None
        for line in asm.splitlines():
            m = re.match(r"^([\w.$]+):", line)
            if m and not m.group(1).startswith("."):
                symbol = m.group(1)
                counts = (Counter() if _short(symbol) in FUNCTIONS
                          and symbol not in per_symbol else None)
                if counts is not None:
                    per_symbol[symbol] = counts
                continue
            if counts is None:
                continue
            ins = line.strip().split(None, 1)[0] if line.strip() else ""
            if not ins or ins.startswith((".", "#")):
                continue
            counts["all"] += 1
            if re.match(r"v?div[sp]d", ins):
                counts["div"] += 1
            elif re.match(r"v?sqrt[sp]d", ins):
                counts["sqrt"] += 1
            elif re.match(r"v?(mul|add|sub|fmadd\w*|fmsub\w*|fnmadd\w*|"
                          r"fnmsub\w*|min|max)[sp]d", ins):
                counts["fp arith"] += 1
            elif ins.startswith("call"):
                counts["call"] += 1
            elif ins.startswith("j"):
                counts["branch"] += 1
            if re.match(r"v?\w+pd$", ins):
                counts["packed"] += 1
    out = {}
    for symbol, counts in per_symbol.items():
        out.setdefault(_short(symbol), Counter()).update(counts)
        out.setdefault(_short(symbol), Counter())["versions"] += 1
    return out


def _child(runs: int, lanes: bool = False) -> int:
    """Under perf: write the map of the compiled functions, run the loop
    (``lanes``: run_lanes_k, LANES samples a call)."""
    import numba

    from ahvctl.model.codegen import compiled

    m = compiled().module
    run = _capture()
    fn, args = m.run_loop_k, _run_args(run)
    if lanes:       # as batch._vectorised
        numba.config.SLP_VECTORIZE = 1
        fn, args = m.run_lanes_k, _lanes_args(run)
        runs = max(1, runs // m.LANES)
    fn(*args)
    with tempfile.TemporaryDirectory() as tmp:
        rows = _function_map(fn, tmp)
    with open(f"/tmp/perf-{os.getpid()}.map", "w") as f:
        for addr, size, name in rows:
            f.write(f"{addr:x} {size:x} {name}\n")
    mix = _instruction_mix(fn)
    print("instructions in the compiled code (static counts):")
    keys = ("versions", "all", "div", "sqrt", "fp arith", "packed", "call",
            "branch")
    print(f"  {'function':<18}" + "".join(f"{k:>10}" for k in keys))
    for name in FUNCTIONS:
        if name in mix:
            print(f"  {name:<18}" + "".join(f"{mix[name][k]:10d}"
                                             for k in keys))
    for _ in range(runs):
        fn(*args)
    return 0


def _perf_profile(runs: int, lanes: bool = False) -> None:
    if shutil.which("perf") is None:
        print("\nperf is not installed: no profile by function")
        return
    with tempfile.TemporaryDirectory() as tmp:
        data = os.path.join(tmp, "perf.data")
        env = dict(os.environ, NUMBA_CACHE_DIR=os.path.join(tmp, "numba"))
        print("\ncompiling afresh and sampling with perf (about a minute) ...",
              flush=True)
        rec = subprocess.run(
            ["perf", "record", "-F", "2000", "-o", data, sys.executable,
             __file__, "--child", str(runs)] + (["--lanes"] if lanes else []),
            env=env, capture_output=True, text=True)
        if rec.returncode != 0:
            print("perf record failed:", rec.stderr.strip()[-400:])
            return
        print(rec.stdout)
        rep = subprocess.run(
            ["perf", "report", "-i", data, "--no-children", "--sort",
             "dso,sym", "--stdio"], capture_output=True, text=True).stdout
    shares = Counter()
    for line in rep.splitlines():
        m = re.match(r"\s*([\d.]+)%\s+(\S.*?)\s+\[\.\]\s+(\S+)", line)
        if not m:
            continue
        pct, dso, sym = float(m.group(1)), m.group(2), m.group(3)
        if sym in FUNCTIONS:
            shares[sym] += pct
        elif "libm" in dso:
            shares[f"libm {sym.split('@')[0]}"] += pct
    total = sum(shares.values())
    if not total:
        print("no samples in the compiled loop (perf could not resolve it)")
        return
    print("where a run's time goes (perf samples in the compiled loop and "
          "the maths library):")
    for name, pct in shares.most_common():
        print(f"  {name:<28}{pct / total:6.1%}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--runs", type=int, default=400,
                    help="runs sampled by perf (default 400)")
    ap.add_argument("--no-perf", action="store_true")
    ap.add_argument("--lanes", action="store_true",
                    help="the lanes (run_lanes_k: LANES samples of the "
                    "Monte Carlo box a call) instead of run_loop_k")
    ap.add_argument("--child", type=int, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child is not None:
        return _child(args.child, args.lanes)

    import platform

    import numba

    from ahvctl.model.codegen import compiled
    from ahvctl.sim.batch import simulate_batch

    m = compiled().module
    run = _capture()
    steps = int(round(run.T[-1] / run.dt))
    evals = 4 * steps
    print(f"python {platform.python_version()}, numba {numba.__version__}, "
          f"{os.cpu_count()} cores")
    print(f"case II, NDOBC, 150 s at dt = {run.dt}: {steps} RK4 steps, "
          f"{evals} right-side evaluations (a few more where steps split)")
    m.run_loop_k(*_run_args(run))
    t_run = _median(lambda: m.run_loop_k(*_run_args(run)), args.repeat)
    wall = _median(lambda: simulate_batch("case2", "ndobc", np.zeros((1, 7))),
                   args.repeat)
    print(f"run_loop_k alone: {t_run * 1e3:.2f} ms a run "
          f"({t_run / evals * 1e9:.0f} ns an evaluation); simulate_batch, "
          f"one run: {wall * 1e3:.2f} ms")
    src = open(m.__file__).read()
    for fn in ("rhs_to", "lie_terms_to"):
        start = src.index(f"def {fn}(")
        body = src[start:src.find("\ndef ", start + 1)]
        divs = len(re.findall(r"/\(?[A-Za-z_]", body))
        muls = len(re.findall(r"(?<!\*)\*(?!\*)", body))
        print(f"generated {fn}: {body.count(chr(10))} lines, {muls} "
              f"multiplications, {divs} divisions by a variable")
    if args.lanes:
        import ahvctl.sim.batch as batch
        la = _lanes_args(run)
        with batch._vectorised():
            m.run_lanes_k(*la)
        t_l = _median(lambda: m.run_lanes_k(*la), args.repeat) / m.LANES
        print(f"run_lanes_k: {t_l * 1e3:.2f} ms a run ({m.LANES} runs a "
              f"call; {t_l / evals * 1e9:.0f} ns an evaluation): "
              f"{t_run / t_l:.2f} times faster than run_loop_k")
    if not args.no_perf:
        _perf_profile(args.runs, args.lanes)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
