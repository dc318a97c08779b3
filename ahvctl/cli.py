"""The ``ahvctl`` command line.

::

    ahvctl trim [--V FT_S] [--h FT] [--json]
    ahvctl linearize [--V FT_S] [--h FT] [--json]
    ahvctl reproduce --out DIR [--controllers LIST] [--t-final S] [--dt S] [--jobs J]
    ahvctl simulate --scenario NAME --controller {ndobc,baseline,naive,
                    ndobc-command,ndobc-robust}
                    [--t-final S] [--dt S] [--out FILE.csv] [--plot FILE.png]
    ahvctl margins [--controller LIST] [--actuators {ideal,limited}]
                   [--observer-input {actual,command,model}]
                   [--ldo-poles P[,P...]] [--json] [--plot FILE]
    ahvctl ablation [--controllers LIST] [--t-final S] [--dt S] [--jobs J]
                    --out DIR
    ahvctl montecarlo --samples N [--distribution D] [--bound B] [--seed S]
                      [--scenario NAME] [--controllers LIST] [--t-final S]
                      [--random-fault KIND:LO..HI@T0..T1]
                      [--jobs J] [--scheduler ADDRESS] [--resume] --out DIR
    ahvctl sweep [--corners] [--samples N] [--seed S] [--scenario NAME] [--engine E]
                 [--controllers LIST] [--t-final S] [--jobs J]
                 [--scheduler ADDRESS] [--resume | --plots-only] --out DIR
    ahvctl compare [--controllers LIST] [--measures LIST] [--samples N]
                   [--quick] [--jobs J] [--resume] --out DIR
    ahvctl tune [--designs LIST] [--samples N] [--front LIST]
                [--no-simulated] [--jobs J] [--resume] --out DIR

``reproduce``, ``simulate``, ``sweep`` and ``montecarlo`` also take
``--actuators``, ``--noise-seed``, ``--sensor-lag``, ``--fault`` and the
sampled-data options ``--sample-time TS [--observer
{implicit,explicit,continuous}] [--computation-delay]``.

Bad arguments exit with status 2 and a one-line message on stderr (from
argparse); a command that fails (no trim, a diverging run, an unwritable
``--out``, an unreachable scheduler) exits with status 1 and a one-line
``ahvctl: error: ...`` message.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
import warnings
from pathlib import Path

import numpy as np

from .constants import (
    CRUISE,
    DEFAULT_DT,
    INPUT_NAMES,
    INPUT_UNITS,
    STATE_NAMES,
    W_HAT,
)
from .errors import AhvctlError, ChoiceError, InputError, check_choices

__all__ = ["build_parser", "main"]


class _Parser(argparse.ArgumentParser):
    """ArgumentParser whose errors are one line (no usage dump)."""

    def error(self, message):  # pragma: no cover - exercised via main()
        self.exit(2, f"ahvctl: error: {message}\n")


def _finite_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"not a finite number: {text!r}")
    return value


def _positive_float(text: str) -> float:
    value = _finite_float(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be positive: {text!r}")
    return value


def _int_at_least(lowest: int):
    """An argparse type: an integer >= lowest."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"not an integer: {text!r}") from None
        if value < lowest:
            raise argparse.ArgumentTypeError(
                f"must be at least {lowest}: {text!r}")
        return value
    return parse


_positive_int = _int_at_least(1)
_nonnegative_int = _int_at_least(0)


def _ldo_poles(text: str):
    """``--ldo-poles``: one positive number, or six."""
    try:
        vals = [float(v) for v in text.split(",")]
    except ValueError:
        vals = []
    if len(vals) not in (1, 6) or not all(math.isfinite(v) and v > 0
                                          for v in vals):
        raise argparse.ArgumentTypeError(
            f"{text!r}: give one positive number of rad/s, or six "
            "(V, gamma, h, alpha, q, beta_dot), comma-separated")
    return vals[0] if len(vals) == 1 else tuple(vals)


def _choices(text: str, what: str, valid) -> list[str]:
    """A comma-separated list of names, each one of ``valid`` (an
    argparse error naming the unknown ones and the valid ones)."""
    names = [n.strip() for n in text.split(",") if n.strip()]
    try:
        return check_choices(what, names, tuple(valid))
    except ChoiceError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _controller_list(text: str) -> list[str]:
    from .sim.loop import CONTROLLERS
    from .sim.variants import loop_names

    valid = tuple(CONTROLLERS) + tuple(   # the controllers, then variants
        n for n in loop_names(blocks=False) if n not in CONTROLLERS)
    return _choices(text, "controller", valid)


def _reproduce_controller_list(text: str) -> list[str]:
    from .sim.variants import loop_names

    names = _choices(text, "controller", loop_names())
    if not names or len(set(names)) != len(names):
        raise argparse.ArgumentTypeError(
            f"{text!r}: give each loop once, at least one of "
            f"{', '.join(loop_names())}")
    return names


def _add_run_options(p: argparse.ArgumentParser, default_t: str) -> None:
    p.add_argument("--t-final", type=_positive_float, default=None,
                   metavar="S", help=f"horizon [s] (default {default_t})")
    p.add_argument("--dt", type=_positive_float, default=DEFAULT_DT,
                   metavar="S", help="RK4 step and output spacing [s] "
                   f"(default {DEFAULT_DT:g})")


def _add_loop_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--actuators", choices=["ideal", "limited"],
                   default="ideal",
                   help="ideal (the paper's) or limited actuators "
                        "(ahvctl.ActuatorLimits defaults; default ideal)")
    p.add_argument("--noise-seed", type=_nonnegative_int, default=None,
                   metavar="N", help="add sensor noise (ahvctl.SensorNoise "
                   "defaults) from this seed (default: no noise)")
    p.add_argument("--sensor-lag", type=_positive_float, default=None,
                   metavar="TAU", help="a first-order lag of time constant "
                   "TAU [s] on every measured state (ahvctl.SensorLag; "
                   "default: none)")
    p.add_argument("--fault", type=_fault, action="append", default=None,
                   metavar="KIND:VALUE@T", dest="faults",
                   help="a fault from time T [s] on (ahvctl.Fault), "
                   "repeatable: elevator-loss:0.5@60, elevator-stuck@60, "
                   "elevator-bias:0.01@60, throttle-loss:0.5@60+10 (a 10 s "
                   "ramp), throttle-stuck@60, sensor-bias:alpha=0.01@60, "
                   "sensor-drift:h=0.5@60, sensor-freeze:q@60 (default: "
                   "none)")


def _random_fault(text: str):
    from .studies.random_faults import RandomFault
    try:
        return RandomFault.parse(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _fault(text: str):
    from .blocks.faults import Fault
    try:
        return Fault.parse(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _add_sampling_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--sample-time", type=_positive_float, default=None,
                   metavar="TS", help="run the sampled-data loop: discrete "
                   "controller and observer at this sample time [s], a whole "
                   "multiple of --dt (default: the continuous loop)")
    p.add_argument("--observer", choices=["implicit", "explicit",
                                          "continuous"], default=None,
                   help="with --sample-time: the discrete NDO (default "
                        "implicit)")
    p.add_argument("--computation-delay", action="store_true",
                   help="with --sample-time: apply each control one sample "
                        "late")


def _sampling_options(args, t_final: float | None = None) -> dict:
    """``sample_time=, observer=, delay=`` for simulate() (empty without
    --sample-time, which --observer and --computation-delay need); the
    sample time checked against --dt (and the horizon, if given)."""
    if args.sample_time is None:
        if args.observer is not None or args.computation_delay:
            raise InputError("--observer and --computation-delay choose the "
                             "discrete blocks of the sampled-data loop: give "
                             "--sample-time TS too")
        return {}
    from .blocks.discrete import check_sample_time
    check_sample_time(args.sample_time, args.dt, t_final)
    return {"sample_time": args.sample_time,
            "observer": args.observer or "implicit",
            "delay": args.computation_delay}


def _loop_options(args) -> dict:
    """``actuators=``, ``sensors=`` (and ``sensor_lag=`` if given) for
    simulate() and the studies, from the CLI options."""
    from .blocks.actuators import ActuatorLimits, SensorNoise
    from .blocks.sensor_lag import SensorLag
    out = {"actuators": ActuatorLimits() if args.actuators == "limited"
           else None,
           "sensors": None if args.noise_seed is None
           else SensorNoise(seed=args.noise_seed)}
    if getattr(args, "sensor_lag", None) is not None:
        out["sensor_lag"] = SensorLag(args.sensor_lag)
    if getattr(args, "faults", None):
        out["faults"] = tuple(args.faults)
    return out


def _add_flight_condition(p: argparse.ArgumentParser) -> None:
    p.add_argument("--V", type=_finite_float, default=CRUISE["V"],
                   metavar="FT_S", help=f"airspeed [ft/s] (default "
                   f"{CRUISE['V']:g})")
    p.add_argument("--h", type=_finite_float, default=CRUISE["h"],
                   metavar="FT", help=f"altitude [ft] (default {CRUISE['h']:g})")
    p.add_argument("--json", action="store_true",
                   help="print one JSON object instead of a table")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``ahvctl`` command."""
    parser = _Parser(
        prog="ahvctl",
        description="NDO-based robust flight control of an airbreathing "
                    "hypersonic vehicle (Yang, Li, Sun & Guo 2013).")
    sub = parser.add_subparsers(dest="command", required=True,
                                parser_class=_Parser)
    p = sub.add_parser("trim", help="level-flight trim of the plant")
    _add_flight_condition(p)
    p = sub.add_parser("linearize",
                       help="open-loop linearisation at trim: A, B, modes")
    _add_flight_condition(p)

    from .sim.loop import CONTROLLERS
    from .sim.variants import loop_names
    from .sim.scenarios import SCENARIOS

    p = sub.add_parser("reproduce",
                       help="the paper's six runs: Figs. 2-4, observer "
                            "figure, metrics.csv/json")
    p.add_argument("--out", required=True, metavar="DIR",
                   help="output directory")
    _add_run_options(p, "150")
    p.add_argument("--jobs", type=_positive_int, default=None, metavar="J",
                   help="worker processes (default: all cores)")
    p.add_argument("--resume", action="store_true",
                   help="continue an interrupted reproduction in --out")
    p.add_argument("--controllers", default="ndobc,baseline",
                   type=_reproduce_controller_list, metavar="LIST",
                   help="comma-separated named loops drawn in each figure "
                   "(default ndobc,baseline, the paper's; claims.md needs "
                   "both)")
    _add_loop_options(p)
    _add_sampling_options(p)
    p = sub.add_parser("simulate", help="one run of one scenario")
    p.add_argument("--scenario", required=True, choices=list(SCENARIOS))
    p.add_argument("--controller", default="ndobc",
                   choices=list(CONTROLLERS) + [   # then the variants
                       n for n in loop_names() if n not in CONTROLLERS])
    _add_run_options(p, "the scenario's, 150")
    _add_loop_options(p)
    _add_sampling_options(p)
    p.add_argument("--out", metavar="FILE.csv", help="write the run as CSV")
    p.add_argument("--plot", metavar="FILE.png", help="write a figure")

    p = sub.add_parser("sweep", help="robustness over the uncertainty box: "
                                     "corners and/or space-filling samples")
    p.add_argument("--corners", action="store_true",
                   help="all 2^7 = 128 corners of |Delta| <= 0.25")
    p.add_argument("--samples", type=_positive_int, default=0, metavar="N",
                   help="N Latin-hypercube samples of the box")
    p.add_argument("--seed", type=_nonnegative_int, default=0, metavar="S")
    p.add_argument("--scenario", default="nominal",
                   choices=["nominal", "disturbance"],
                   help="commands only, or with the Fig. 2 disturbances")
    p.add_argument("--controllers", default="ndobc,baseline,naive",
                   type=_controller_list, metavar="LIST",
                   help="comma-separated (default ndobc,baseline,naive)")
    p.add_argument("--t-final", type=_positive_float, default=100.0,
                   metavar="S", help="horizon [s] (default 100)")
    p.add_argument("--dt", type=_positive_float, default=DEFAULT_DT,
                   metavar="S")
    p.add_argument("--jobs", type=_positive_int, default=None, metavar="J",
                   help="local worker processes (default: all cores)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run on this Dask distributed scheduler instead")
    p.add_argument("--engine", choices=["batch", "interconnect"],
                   default=None,
                   help="compiled batch engine (default) or one "
                        "simulate() per run; identical rows (also for the "
                        "sampled-data loop)")
    p.add_argument("--resume", action="store_true",
                   help="continue the sweep in --out (same options)")
    p.add_argument("--plots-only", action="store_true",
                   help="only redraw the figures and the summary from the "
                        "files in --out")
    _add_loop_options(p)
    _add_sampling_options(p)
    p.add_argument("--out", required=True, metavar="DIR")

    p = sub.add_parser("margins", help="stability margins at trim, loop at "
                       "a time (linear)")
    p.add_argument("--controller", default="baseline,ndobc-ldo",
                   metavar="LIST",
                   help="comma-separated: baseline, ndobc-ldo (NDOBC with "
                        "a linear disturbance observer; default both)")
    p.add_argument("--actuators", choices=["ideal", "limited"],
                   default="ideal",
                   help="include the elevator actuator's dynamics")
    p.add_argument("--sensor-lag", type=_positive_float, default=None,
                   metavar="TAU", help="a first-order lag of time constant "
                   "TAU [s] on every measured state (default: none)")
    p.add_argument("--observer-input", choices=["actual", "command", "model"],
                   default="actual",
                   help="what ndobc-ldo's observer reads: the plant's input "
                        "after the break point, the commands, or the "
                        "commands through the controller's actuator model")
    p.add_argument("--ldo-poles", type=_ldo_poles, default=5.0,
                   metavar="P[,P...]",
                   help="ndobc-ldo's observer error poles: a double pole at "
                        "-P rad/s, one P or six (V, gamma, h, alpha, q, "
                        "beta_dot; default 5)")
    p.add_argument("--json", action="store_true",
                   help="print one JSON object")
    p.add_argument("--plot", metavar="FILE.png",
                   help="Nichols charts of the broken loops")

    p = sub.add_parser("ablation", help="each component of the Fig. 2 "
                       "disturbance alone: residuals and linear predictions")
    p.add_argument("--controllers", default="ndobc,baseline",
                   type=_controller_list, metavar="LIST",
                   help="comma-separated (default ndobc,baseline)")
    p.add_argument("--t-final", type=_positive_float, default=150.0,
                   metavar="S", help="horizon [s] (default 150); must "
                   "exceed 120 s: the last components start at 100 s and "
                   "the errors are measured over the final 20 s")
    p.add_argument("--dt", type=_positive_float, default=DEFAULT_DT,
                   metavar="S")
    p.add_argument("--jobs", type=_positive_int, default=None, metavar="J")
    p.add_argument("--out", required=True, metavar="DIR")

    p = sub.add_parser("montecarlo", help="Monte Carlo over the uncertainty "
                       "box: probability of failure, sensitivities")
    p.add_argument("--samples", type=_positive_int, required=True,
                   metavar="N")
    p.add_argument("--distribution", choices=["uniform", "normal"],
                   default="uniform",
                   help="uniform in +-B, or normal (sigma B/3) truncated "
                        "to +-B (default uniform)")
    p.add_argument("--bound", type=_finite_float, default=0.25, metavar="B",
                   help="half-width of the box, in (0, 1) (default 0.25)")
    p.add_argument("--seed", type=_nonnegative_int, default=0, metavar="S")
    p.add_argument("--scenario", default="nominal",
                   choices=["nominal", "disturbance"])
    p.add_argument("--controllers", default="ndobc,baseline,naive",
                   type=_controller_list, metavar="LIST")
    p.add_argument("--t-final", type=_positive_float, default=100.0,
                   metavar="S", help="horizon [s] (default 100)")
    p.add_argument("--dt", type=_positive_float, default=DEFAULT_DT,
                   metavar="S")
    p.add_argument("--jobs", type=_positive_int, default=None, metavar="J")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS")
    p.add_argument("--resume", action="store_true",
                   help="continue the study in --out (same options)")
    p.add_argument("--random-fault", type=_random_fault, action="append",
                   default=None, metavar="KIND:LO..HI@T0..T1",
                   dest="random_faults",
                   help="a fault drawn for each sample, value and time "
                   "uniform in the ranges, the same for every controller "
                   "(repeatable; e.g. elevator-loss:0.2..0.8@20..80, "
                   "throttle-stuck@30..90, sensor-bias:alpha=-0.01..0.01@60;"
                   " ahvctl.studies.random_faults)")
    _add_loop_options(p)
    _add_sampling_options(p)
    p.add_argument("--out", required=True, metavar="DIR")

    sub.add_parser("compile", help="generate and compile every kernel now "
                   "(the first use of each engine otherwise pays it; "
                   "cached across runs)")

    p = sub.add_parser("faults", help="a fault-tolerance map: every fault "
                       "kind over a severity grid, per controller")
    p.add_argument("--scenario", default="nominal",
                   choices=["nominal", "disturbance", "case1", "case2"])
    p.add_argument("--controllers", default="baseline,ndobc,ndobc-command",
                   type=_fault_controller_list, metavar="LIST",
                   help="comma-separated; a controller with an observer "
                   "also as <name>-command, its NDO reading the commands "
                   "(default baseline,ndobc,ndobc-command)")
    p.add_argument("--kinds", default=None, type=_fault_kind_list,
                   metavar="LIST", help="fault kinds (default all)")
    p.add_argument("--fault-time", type=_finite_float, default=60.0,
                   metavar="T", help="time of the faults [s] (default 60; "
                   "the stuck surface and engine: several times)")
    p.add_argument("--actuators", choices=["ideal", "limited"],
                   default="limited", help="limited (default: the NDO's "
                   "input then matters) or the paper's ideal actuators")
    p.add_argument("--t-final", type=_positive_float, default=150.0,
                   metavar="S", help="horizon [s] (default 150)")
    p.add_argument("--dt", type=_positive_float, default=DEFAULT_DT,
                   metavar="S")
    p.add_argument("--jobs", type=_positive_int, default=None, metavar="J")
    p.add_argument("--resume", action="store_true",
                   help="continue the study in --out (same options)")
    p.add_argument("--out", required=True, metavar="DIR")

    p = sub.add_parser("compare", help="every controller in one table: the "
                       "paper's scenarios, Monte Carlo, margins, digital, "
                       "noise, limited actuators, effectiveness losses")
    p.add_argument("--controllers", default=None,
                   type=_compare_controller_list, metavar="LIST",
                   help="comma-separated named loops (default every "
                   "registered controller, ndobc-command, ndobc-robust, "
                   "ndobc-partial and ndobc-ldo)")
    p.add_argument("--measures", default=None, type=_measure_list,
                   metavar="LIST", help="a subset of scenarios, montecarlo, "
                   "margins, digital, noise, actuators, faults (default all)")
    p.add_argument("--samples", type=_positive_int, default=None,
                   metavar="N", help="Monte Carlo samples (default 2000; "
                   "200 with --quick)")
    p.add_argument("--quick", action="store_true",
                   help="200 samples and fewer bisection steps")
    p.add_argument("--jobs", type=_positive_int, default=None, metavar="J")
    p.add_argument("--resume", action="store_true",
                   help="continue the comparison in --out (same options)")
    p.add_argument("--out", required=True, metavar="DIR")

    p = sub.add_parser("tune", help="the robust design against the margin "
                       "guideline, windup, rejection, P(fail) and noise, "
                       "and the front of the NDO's throttle-channel gain")
    p.add_argument("--designs", default="ndobc,ndobc-command,ndobc-robust,"
                   "ndobc-partial", type=_design_list, metavar="LIST",
                   help="named loops (default ndobc,ndobc-command,"
                        "ndobc-robust,ndobc-partial)")
    p.add_argument("--samples", type=_positive_int, default=256, metavar="N",
                   help="samples of the +-25 %% box for P(fail) (default 256)")
    p.add_argument("--front", default="1,2,5,10,20", type=_number_list,
                   metavar="LIST", help="the NDO's L6 values of the front "
                   "(default 1,2,5,10,20; 'none': no front)")
    p.add_argument("--no-simulated", action="store_true",
                   help="leave out the designs' simulated margins (slow)")
    p.add_argument("--jobs", type=_positive_int, default=1, metavar="J",
                   help="worker processes (default 1)")
    p.add_argument("--resume", action="store_true",
                   help="continue the study in --out (same options)")
    p.add_argument("--out", required=True, metavar="DIR")
    return parser


def _design_list(text: str) -> list[str]:
    """tune's designs: named loops, also those the batch engine does not
    run (ndobc-partial), but not ndobc-ldo (its observer is a block)."""
    from .sim.variants import LDO_VARIANT, loop_names

    names = [n.strip() for n in text.split(",") if n.strip()]
    try:
        return check_choices("design", names, [
            n for n in loop_names() if n != LDO_VARIANT])
    except ChoiceError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _compare_controller_list(text: str) -> list[str]:
    from .sim.variants import loop_names
    return _choices(text, "controller", loop_names())


def _measure_list(text: str) -> list[str]:
    from .studies.compare import MEASURES
    return _choices(text, "measurement", MEASURES)


def _fault_controller_list(text: str) -> list[str]:
    from .studies.faults import fault_controllers
    return _choices(text, "controller", fault_controllers())


def _fault_kind_list(text: str) -> list[str]:
    from .blocks.faults import FAULT_KINDS
    return _choices(text, "fault kind", FAULT_KINDS)


def _cmd_compile(args) -> int:
    import warnings

    from .model.codegen import compiled
    from .sim.batch import simulate_batch
    from .sim.scenarios import run_scenario
    from .sim.spec import LoopSpec

    steps = [("generated model code", lambda: compiled()),
             ("the blocks' kernels (simulate)",
              lambda: run_scenario("nominal", "ndobc", t_final=0.02)),
             ("the rival controllers' kernel (simulate)",
              lambda: run_scenario("nominal", "eso", t_final=0.02)),
             ("the batch engine's fused loop",
              lambda: simulate_batch("nominal", "ndobc", np.zeros((1, 7)),
                                     t_final=0.02)),
             ("its sampled-data loop",
              lambda: simulate_batch("nominal", LoopSpec(sample_time=0.01),
                                     np.zeros((1, 7)), t_final=0.02)),
             ("its lanes (four samples at once)",
              lambda: simulate_batch(
                  "nominal", "ndobc",
                  np.zeros((compiled().module.LANES, 7)), t_final=0.02))]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for what, step in steps:
            t0 = time.perf_counter()
            step()
            print(f"{what}: {time.perf_counter() - t0:.1f} s", flush=True)
    print(f"cached in {compiled().module.__file__}")
    return 0


def _cmd_faults(args) -> int:
    from .blocks.actuators import ActuatorLimits
    from .studies.faults import run_faults

    t0 = time.perf_counter()
    print(f"ahvctl faults: {args.scenario}, controllers "
          f"{', '.join(args.controllers)}, {args.actuators} actuators -> "
          f"{args.out}", flush=True)
    rows = run_faults(args.out, scenario=args.scenario,
                      controllers=args.controllers, t_final=args.t_final,
                      dt=args.dt, t_fault=args.fault_time, kinds=args.kinds,
                      actuators=ActuatorLimits() if args.actuators ==
                      "limited" else None, jobs=args.jobs,
                      resume=args.resume)
    failed = {c: sum(r["status"] != "ok" for r in rows
                     if r["controller"] == c) for c in args.controllers}
    runs = {c: sum(r["controller"] == c for r in rows)
            for c in args.controllers}
    for c in args.controllers:
        print(f"  {c:16s} {runs[c]:4d} runs, {failed[c]:3d} failed")
    print(f"wrote faults.csv summary.json report.md faults_<kind>.png to "
          f"{args.out} ({time.perf_counter() - t0:.0f} s)")
    return 0


def _cmd_compare(args) -> int:
    from .studies.compare import MEASURES, CompareConfig, run_compare

    t0 = time.perf_counter()
    config = CompareConfig.quick() if args.quick else CompareConfig()
    if args.samples is not None:
        from dataclasses import replace
        config = replace(config, samples=args.samples)
    seconds: dict = {}
    by_controller: dict = {}

    def progress(controller, measure, part, s):
        wall, cpu = seconds.get(measure, (0.0, 0.0))
        seconds[measure] = (wall + s[0], cpu + s[1])
        by_controller[controller] = by_controller.get(controller, 0.0) + s[1]
    rows = run_compare(args.out, args.controllers,
                       measures=args.measures or MEASURES, config=config,
                       jobs=args.jobs, resume=args.resume, progress=progress)
    print(f"ahvctl compare: {len(rows)} controllers "
          f"({', '.join(r['controller'] for r in rows)}) -> {args.out}")
    for m, (wall, cpu) in seconds.items():
        print(f"  {m:11s} {wall:7.1f} s in workers, {cpu:7.1f} s of CPU")
    for c, cpu in by_controller.items():
        print(f"  {c:16s} {cpu:7.1f} s of CPU")
    if seconds:
        cpu = sum(c for _, c in seconds.values())
        print(f"  all        {cpu:7.1f} s of CPU ({cpu / 2:.0f} s on 2 "
              "idle cores)")
    print(f"wrote measures.csv compare.csv compare.md summary.json "
          f"compare.png ({time.perf_counter() - t0:.0f} s)")
    return 0


def _cmd_trim(args) -> int:
    from .blocks.trim import trim

    tp = trim(args.V, args.h)
    if args.json:
        print(json.dumps({"states": tp.states, "inputs": tp.inputs,
                          "residual": tp.residual}))
        return 0
    from .constants import STATE_UNITS

    print(f"Level-flight trim at V = {args.V:g} ft/s, h = {args.h:g} ft")
    for name, value in tp.states.items():
        print(f"  {name:9s} = {value:14.8g}  {STATE_UNITS[name]}")
    for name, value in tp.inputs.items():
        print(f"  {name:9s} = {value:14.8g}  {INPUT_UNITS[name]}")
    print(f"  largest |state derivative| at trim: {tp.residual:.3g}")
    return 0


def _cmd_linearize(args) -> int:
    from .analysis.linear import (
        controllability_rank,
        name_modes,
        open_loop_linearization,
    )
    from .blocks.trim import trim

    lin = open_loop_linearization(trim(args.V, args.h))
    iu = [lin.input_labels.index(n) for n in INPUT_NAMES]
    A, B = lin.A, lin.B[:, iu]
    modes = name_modes(A)
    if args.json:
        print(json.dumps({
            "states": list(lin.state_labels),
            "inputs": [lin.input_labels[i] for i in iu],
            "A": A.tolist(), "B": B.tolist(),
            "eigenvalues": [[m.eigenvalue.real, m.eigenvalue.imag]
                            for m in modes],
            "modes": [m.name for m in modes],
        }))
        return 0
    with np.printoptions(precision=5, linewidth=120, suppress=False):
        print("States:", ", ".join(lin.state_labels))
        print("A =\n", A, sep="")
        print("B (delta_e, beta_c) =\n", B, sep="")
    print("Eigenvalues:")
    for m in modes:
        lam = m.eigenvalue
        print(f"  {m.name:13s} {lam.real:+.6g} {lam.imag:+.6g}j   "
              f"wn = {m.wn:.4g} rad/s  zeta = {m.zeta:+.3g}")
    print(f"Controllability rank from (delta_e, beta_c): "
          f"{controllability_rank(lin)} of {lin.nstates}")
    return 0


def _cmd_reproduce(args) -> int:
    from .sim.prepare import time_grid
    from .sim.scenarios import SCENARIOS
    from .studies.reproduce import PAPER_STUDIES, metrics_table, reproduce

    for name in PAPER_STUDIES:      # check the grid before running anything
        time_grid(args.t_final or SCENARIOS[name].t_final, args.dt)
        sampling = _sampling_options(args, args.t_final
                                     or SCENARIOS[name].t_final)
    t0 = time.perf_counter()
    names = args.controllers
    shown = ("NDOBC/baseline" if names == ["ndobc", "baseline"]
             else "/".join(names))
    print(f"ahvctl reproduce: {3 * len(names)} runs (3 studies x {shown}), "
          f"dt = {args.dt:g} s -> {args.out}", flush=True)
    metrics = reproduce(args.out, t_final=args.t_final, dt=args.dt,
                        jobs=args.jobs,
                        progress=lambda line: print("  " + line, flush=True),
                        resume=args.resume, sampling=sampling or None,
                        controllers=tuple(names), **_loop_options(args))
    print(metrics_table(metrics))
    paper = "ndobc" in names and "baseline" in names
    print("wrote fig2.png fig3.png fig4.png "
          + ("fig2_observer.png " if "ndobc" in names else "")
          + "metrics.csv metrics.json " + ("claims.md " if paper else "")
          + f"to {args.out}"
          + ("" if paper else " (claims.md compares ndobc with baseline: "
             "give both for it)"))
    print(f"total time {time.perf_counter() - t0:.1f} s")
    return 0


#: CSV columns of ``ahvctl simulate --out``.
CSV_COLUMNS = ("time",) + STATE_NAMES + INPUT_NAMES + W_HAT + (
    "delta_e_cmd", "beta_c_cmd")


def _cmd_simulate(args) -> int:
    from .sim.metrics import run_metrics
    from .sim.prepare import time_grid
    from .sim.variants import named_spec
    from .sim.scenarios import get_scenario, run_scenario

    sc = get_scenario(args.scenario)
    time_grid(args.t_final or sc.t_final, args.dt)
    t0 = time.perf_counter()
    loop = _loop_options(args)
    resp = run_scenario(sc, spec=named_spec(args.controller, **loop,
                                            **_sampling_options(args)),
                        t_final=args.t_final, dt=args.dt)
    wall = time.perf_counter() - t0
    if args.out:
        data = np.vstack([resp.time] + [resp.outputs[c]
                                        for c in CSV_COLUMNS[1:]]).T
        np.savetxt(args.out, data, delimiter=",", header=",".join(CSV_COLUMNS),
                   comments="", fmt="%.10g")
    if args.plot:
        import matplotlib
        matplotlib.use("Agg")
        from .studies.plots import response_figure
        response_figure(resp, sc.command,
                        f"{sc.title}: {args.controller}").savefig(args.plot,
                                                                  dpi=110)
    m = run_metrics(resp, sc.command, scenario=sc.name,
                    controller=args.controller, actuators=loop["actuators"])
    print(f"{sc.name} / {args.controller}: {resp.time[-1]:g} s simulated in "
          f"{wall:.1f} s; end error V {m.end_error_V:+.4f} ft/s, "
          f"h {m.end_error_h:+.3f} ft")
    return 0


def _cmd_margins(args) -> int:
    from .analysis.margins import (
        GUIDELINE,
        LINEAR_CONTROLLERS,
        margins_figure,
        margins_table,
    )
    from .blocks.actuators import ActuatorLimits
    from .blocks.sensor_lag import SensorLag
    from .sim.spec import LoopSpec

    ctrls = check_choices(
        "controller", [c.strip() for c in args.controller.split(",")
                       if c.strip()], LINEAR_CONTROLLERS,
        note=" (the paper's finite-time NDO has no linearisation)")
    spec = LoopSpec(
        actuators=ActuatorLimits() if args.actuators == "limited" else None,
        sensor_lag=None if args.sensor_lag is None
        else SensorLag(args.sensor_lag), observer_input=args.observer_input)
    table = margins_table(ctrls, spec=spec, ldo_poles=args.ldo_poles)
    if args.json:
        print(json.dumps(table, indent=2, default=float))
    else:
        print(f"{'controller':10s} {'break point':17s} {'GM low':>7s} "
              f"{'GM high':>7s} {'PM':>7s} {'w_gc':>6s} {'delay':>6s} "
              f"{'disk a':>6s}   [dB, dB, deg, rad/s, s]; guideline "
              f"{GUIDELINE['gain_margin_db']:g} dB / "
              f"{GUIDELINE['phase_margin_deg']:g} deg")
        for c, rows in table.items():
            for point, m in rows.items():
                if point.startswith("inputs"):
                    print(f"{c:10s} {point:17s} disk margin alpha "
                          f"{m['disk_margin_alpha']:.3g} "
                          f"({m['disk_gain_margin_db']:.2f} dB, "
                          f"{m['disk_phase_margin_deg']:.1f} deg; "
                          f"{m['method']})")
                    continue
                print(f"{c:10s} {point:17s} {m['gain_margin_db_low']:7.2f} "
                      f"{m['gain_margin_db_high']:7.2f} "
                      f"{m['phase_margin_deg']:7.2f} "
                      f"{m['gain_crossover_rad_s']:6.3g} "
                      f"{m['delay_margin_s']:6.3g} "
                      f"{m['disk_margin_alpha']:6.3g}")
    if args.plot:
        margins_figure(ctrls, args.plot, spec=spec, ldo_poles=args.ldo_poles)
    return 0


def _cmd_ablation(args) -> int:
    from .studies.ablation import run_ablation

    rows = run_ablation(args.out, args.controllers, t_final=args.t_final,
                        dt=args.dt, jobs=args.jobs)
    print(f"{'component':10s} {'controller':10s} {'|e_V| meas':>11s} "
          f"{'predicted':>10s} {'|e_h| meas':>11s} {'predicted':>10s}  "
          f"(largest over the last 20 s; prediction: linearised loop)")
    for r in rows:
        print(f"{r['component']:10s} {r['controller']:10s} "
              f"{r['max_err_V']:11.4g} {r['predicted_V']:10.4g} "
              f"{r['max_err_h']:11.4g} {r['predicted_h']:10.4g}")
    print(f"wrote ablation.csv ablation.png to {args.out}")
    return 0


def _cmd_montecarlo(args) -> int:
    from .studies.montecarlo import run_montecarlo

    from .sim.prepare import time_grid
    time_grid(args.t_final, args.dt)
    sampling = _sampling_options(args, args.t_final)    # before any file
    t0 = time.perf_counter()
    n = args.samples * len(args.controllers)
    print(f"ahvctl montecarlo: {args.samples} {args.distribution} samples "
          f"(bound {args.bound:g}, seed {args.seed}) x "
          f"{len(args.controllers)} controllers = {n} runs of "
          f"{args.t_final:g} s -> {args.out}", flush=True)
    run_montecarlo(args.out, args.samples, distribution=args.distribution,
                   bound=args.bound, seed=args.seed, scenario=args.scenario,
                   controllers=args.controllers, t_final=args.t_final,
                   dt=args.dt, jobs=args.jobs, scheduler=args.scheduler,
                   resume=args.resume, sampling=sampling or None,
                   random_faults=tuple(args.random_faults or ()),
                   **_loop_options(args))
    summary = json.loads((Path(args.out) / "summary.json").read_text())
    print(f"{'controller':10s} {'runs':>6s} {'failed':>6s} {'P(fail)':>8s} "
          f"{'95 % interval':>17s} {'median |e_h|':>12s} {'99 % |e_h|':>11s}")
    for c, e in summary["controllers"].items():
        q = e["abs_end_error_h_quantiles"]
        lo, hi = e["p_fail_95"]

        def f(v):
            return "-" if v is None else f"{v:.3g}"
        print(f"{c:10s} {e['runs']:6d} {e['failures']:6d} {e['p_fail']:8.4f} "
              f"  [{lo:.4f}, {hi:.4f}] {f(q['50']):>12s} {f(q['99']):>11s}")
    for c, e in summary["controllers"].items():
        for name, b in e.get("by_fault", {}).items():
            print(f"{c:10s} P(fail) by {name}: " + "  ".join(
                f"[{lo:.3g}, {hi:.3g}) {'-' if p is None else f'{p:.3f}'}"
                for lo, hi, p in zip(b["edges"], b["edges"][1:],
                                     b["p_fail"])))
    extra = " faults.png" if args.random_faults else ""
    print(f"wrote montecarlo.csv summary.json pfail.png failures.png "
          f"end_errors.png{extra} in {args.out} "
          f"({time.perf_counter() - t0:.0f} s)")
    return 0


def _cmd_sweep(args) -> int:
    from .sim.prepare import time_grid
    from .studies.sweep import (
        box_corners,
        box_samples,
        load_sweep,
        run_sweep_study,
        summary_table,
        sweep_figures,
        text_progress,
    )

    out = Path(args.out)
    if args.plots_only:
        if not (out / "sweep.csv").exists():
            raise InputError(f"no sweep.csv in {out} to plot")
        result, wall = load_sweep(out), None
        _note_partial_sweep(out, len(result.records))
    else:
        if not args.corners and not args.samples:
            raise InputError("nothing to run: give --corners and/or "
                             "--samples N")
        time_grid(args.t_final, args.dt)
        sampling = _sampling_options(args, args.t_final)   # before any file
        parts = ([box_corners()] if args.corners else []) + (
            [box_samples(args.samples, args.seed)] if args.samples else [])
        deltas = np.vstack(parts)
        n = len(deltas) * len(args.controllers)
        where = args.scheduler or \
            f"{min(args.jobs or os.cpu_count() or 1, n)} local processes"
        print(f"ahvctl sweep: {len(deltas)} samples x "
              f"{len(args.controllers)} controllers = {n} runs of "
              f"{args.t_final:g} s ({args.scenario}) on {where}", flush=True)
        loop = _loop_options(args)
        config = {"command": "sweep", "corners": args.corners,
                  "samples": args.samples, "seed": args.seed,
                  "scenario": args.scenario,
                  "controllers": list(args.controllers),
                  "t_final": args.t_final, "dt": args.dt,
                  "actuators": args.actuators, "noise_seed": args.noise_seed,
                  **({"sensor_lag": args.sensor_lag} if args.sensor_lag
                     else {}),
                  **({"faults": [f.label() for f in args.faults]}
                     if args.faults else {})}
        if sampling:
            config["sampling"] = sampling
        t0 = time.perf_counter()
        result = run_sweep_study(
            out, deltas, args.controllers, scenario=args.scenario,
            t_final=args.t_final, dt=args.dt, jobs=args.jobs,
            scheduler=args.scheduler, progress=text_progress(),
            engine=args.engine or "batch",
            resume=args.resume, config=config, sampling=sampling or None,
            **loop)
        wall = time.perf_counter() - t0
    figs = sweep_figures(result, out)
    print(f"{'controller':10s} {'runs':>5s} {'failed':>6s} "
          f"{'worst |eV|':>11s} {'median |eV|':>11s} {'worst |eh|':>11s} "
          f"{'median |eh|':>11s}  worst sample")
    for r in summary_table(result):
        print(f"{r['controller']:10s} {r['runs']:5d} {r['failures']:6d} "
              f"{r['worst_V']:11.4g} {r['median_V']:11.4g} "
              f"{r['worst_h']:11.4g} {r['median_h']:11.4g}  "
              f"{r['worst_sample']}")
    took = "" if wall is None else f"; sweep took {wall:.1f} s"
    print(f"wrote sweep.csv {' '.join(figs)} to {out}{took}")
    return 0


def _note_partial_sweep(out: Path, rows: int) -> None:
    """Say so when ``sweep.csv`` holds fewer runs than its recorded
    configuration asks for (an interrupted sweep)."""
    try:
        config = json.loads((out / "sweep.csv.config.json").read_text())
        samples = 128 * bool(config.get("corners")) + int(
            config.get("samples") or 0)
        total = samples * len(config["controllers"])
    except (OSError, ValueError, KeyError, TypeError):
        return
    if rows < total:
        print(f"ahvctl: warning: {out / 'sweep.csv'} holds {rows} of the "
              f"sweep's {total} runs (an interrupted sweep: the figures show "
              "those; finish it with the same command and --resume)",
              file=sys.stderr)


def _number_list(text: str) -> tuple:
    """A comma-separated list of positive numbers ('none': empty)."""
    if text.strip().lower() == "none":
        return ()
    try:
        vals = tuple(float(v) for v in text.split(","))
    except ValueError:
        vals = ()
    if not vals or not all(math.isfinite(v) and v > 0 for v in vals):
        raise argparse.ArgumentTypeError(
            f"{text!r}: give positive numbers, comma-separated, or 'none'")
    return vals


def _cmd_tune(args) -> int:
    from .studies.robust import run_tune

    t0 = time.perf_counter()
    rows = run_tune(args.out, args.designs, samples=args.samples,
                    simulated=not args.no_simulated, front=args.front,
                    jobs=args.jobs, resume=args.resume)
    print(f"ahvctl tune: {len(rows)} results in "
          f"{time.perf_counter() - t0:.0f} s -> {args.out}/report.md, "
          "tune.csv, front.csv, front.png")
    return 0


_COMMANDS = {"trim": _cmd_trim, "linearize": _cmd_linearize,
             "reproduce": _cmd_reproduce, "simulate": _cmd_simulate,
             "sweep": _cmd_sweep, "montecarlo": _cmd_montecarlo,
             "ablation": _cmd_ablation, "margins": _cmd_margins,
             "faults": _cmd_faults, "compile": _cmd_compile,
             "compare": _cmd_compare, "tune": _cmd_tune}


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``ahvctl`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    from .tools.runner import StudyInterrupted
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("default")
            return _COMMANDS[args.command](args)
    except StudyInterrupted as exc:
        out = getattr(args, "out", None)
        print(f"ahvctl: {exc}; the finished runs are in {out}; continue with "
              f"the same command and --resume", file=sys.stderr)
        return exc.exit_status
    except KeyboardInterrupt:           # outside a study's guarded stages
        note = (f"; the finished runs are in {args.out}; continue with the "
                "same command and --resume" if getattr(args, "resume", None)
                is not None else "")
        print(f"ahvctl: stopped by SIGINT{note}", file=sys.stderr)
        return 130
    except (AhvctlError, ValueError, RuntimeError, OSError) as exc:
        # OSError: an unreachable Dask scheduler, an unwritable --out
        print(f"ahvctl: error: {exc}".splitlines()[0], file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
