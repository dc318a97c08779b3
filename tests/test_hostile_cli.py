"""Hostile values at the command line (hypothesis, derandomized: the same
examples every run), through ``ahvctl.cli.main`` in this process: only a
clean exit comes back (argparse's status 2 with one line, ahvctl's status 1
with a last line ``ahvctl: error: ...``, or 0), never a traceback.

Every command starts from a valid, tiny invocation (horizons of 0.02 s,
one sample, one controller) and gets one to three of its options set to
hostile values: non-numbers, negatives, zero, NaN, infinities,
subnormals, huge numbers, unknown names, malformed ``--fault`` strings,
unwritable paths.  Values that would pass validation and run long (a
horizon of hours, a step of nanoseconds, thousands of samples, hundreds of
worker processes) are not drawn: absurd ones are (the memory estimate
refuses them), merely large ones are left to the studies' own tests.
"""

from __future__ import annotations

import contextlib
import io

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ahvctl.cli import main

pytestmark = pytest.mark.filterwarnings("ignore")

SETTINGS = dict(deadline=None, derandomize=True, database=None,
                suppress_health_check=list(HealthCheck))

#: Strings that no option should take badly.
NOISE = st.sampled_from([
    "", " ", "abc", "nan", "NaN", "-nan", "inf", "-inf", "Infinity",
    "1e309", "-1e309", "-1", "-0", "0", "0.0", "1e-320", "5e-324", "1e300",
    "-1e300", "1e12", "0x10", "1_000", "1,5", "\u00bd", "\u0663", "-", "+",
    "None", "True", "[1]", "1e", ".", "2**64", "18446744073709551617",
    "-9223372036854775809", "\x00", "\u00e9", "ndobc,", ",", "NDOBC",
    "all", "--bogus", "-x"])


def _floats(keep):
    """Any float (NaN, infinities, subnormals included) for which
    ``keep(x)``, as text, or a NOISE string."""
    return st.one_of(NOISE, st.floats(allow_nan=True, allow_infinity=True,
                                      allow_subnormal=True)
                     .filter(keep).map(repr))


def _cheap_horizon(x):
    # a valid horizon runs: keep it tiny; absurd ones are refused by the
    # memory estimate
    return not (0.05 < x < 1e12)


def _cheap_step(x):
    # on a 0.02 s horizon a step below 1e-4 s passes the memory estimate
    # with millions of steps; below 1e-15 s it is refused
    return not (1e-15 < x < 1e-4)


def _ints(keep):
    return st.one_of(NOISE, st.integers(-2**70, 2**70).filter(keep).map(str),
                     st.sampled_from(["1.0", "1e3", "2.5", "0b11", "+1"]))


HORIZON = _floats(_cheap_horizon)
STEP = _floats(_cheap_step)
ANY_FLOAT = _floats(lambda x: True)
SAMPLES = _ints(lambda n: n <= 2 or n >= 10**12)
SEED = _ints(lambda n: n < 0 or n >= 2**32)
JOBS = _ints(lambda n: n < 1)
NAME = st.one_of(NOISE, st.text(max_size=8), st.sampled_from([
    "ndobc,ndobc", "ndobc,,baseline", " ndobc", "baseline,naive,bogus",
    "Nominal", "nominal ", "case1", "disturbance,nominal", "limited,ideal",
    "ideal ", "lhs", "sobol", "normal ", "uniform,normal", "implicit!",
    "elevator-loss,", "sensor-bias,bogus", "ndobc-ldo", "ndobc-command"]))
# addresses refused before a Dask client is made (one that parses would
# be tried, and an unreachable one takes Dask's connect timeout)
SCHEDULER = st.sampled_from(["abc", "1e300", "-1", "\x00", "ndobc,", "[1]",
                             "tcp://", "tcp://x", "tcp://:", "tls://x",
                             "tcp://h:99999", "tcp://h:1:2", "foo://x:1",
                             "a:b"])
OUT_PATHS = st.sampled_from(["/dev/null/x", "/proc/ahvctl-x", "@file",
                             "@file/sub", "a\x00b", "x" * 300])
# KIND[:VALUE][@T[+RAMP]], sensor faults KIND:STATE[=VALUE][@T[+RAMP]]
FAULT_KIND = st.sampled_from([
    "elevator-loss", "elevator-stuck", "elevator-bias", "throttle-loss",
    "throttle-stuck", "sensor-bias", "sensor-drift", "sensor-freeze",
    "Elevator-Loss", "elevator", "loss", "", "-", "sensor-bias:alpha"])
FAULT_NUMBER = st.one_of(
    NOISE, st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.sampled_from(["0.5", "0.01", "1", "0", "2", "60"]))
FAULT_STATE = st.sampled_from(["alpha", "h", "q", "V", "zz", "", "=",
                               "alpha=", "h=1=2"])
FAULT = st.one_of(
    NOISE,
    st.tuples(FAULT_KIND,
              st.one_of(st.just(""), FAULT_NUMBER.map(lambda v: ":" + v),
                        st.tuples(FAULT_STATE, FAULT_NUMBER).map(
                            lambda p: f":{p[0]}={p[1]}")),
              st.one_of(st.just(""), FAULT_NUMBER.map(lambda v: "@" + v)),
              st.one_of(st.just(""), FAULT_NUMBER.map(lambda v: "+" + v)),
              st.sampled_from(["", "@1", ":", "@", "+", " "])
              ).map("".join))

LOOP = {"--actuators": NAME, "--noise-seed": SEED, "--sensor-lag": ANY_FLOAT,
        "--fault": FAULT}
SAMPLED = {"--sample-time": ANY_FLOAT, "--observer": NAME,
           "--computation-delay": None}
STUDY = {"--jobs": JOBS, "--resume": None, "--out": OUT_PATHS}

def _not_a_margins_list(text):
    names = {n.strip() for n in text.split(",") if n.strip()}
    return not names or not names <= {"baseline", "ndobc-ldo"}


#: Per command: a valid, tiny invocation and its options' hostile values
#: (None: a flag).
COMMANDS = {
    "simulate": (["simulate", "--scenario", "nominal", "--t-final", "0.02"],
                 {"--scenario": NAME, "--controller": NAME,
                  "--t-final": HORIZON, "--dt": STEP, "--out": OUT_PATHS,
                  "--plot": OUT_PATHS, **LOOP, **SAMPLED}),
    "sweep": (["sweep", "--samples", "1", "--t-final", "0.02",
               "--controllers", "ndobc", "--jobs", "1", "--out", "@out"],
              {"--samples": SAMPLES, "--seed": SEED, "--scenario": NAME,
               "--controllers": NAME, "--t-final": HORIZON, "--dt": STEP,
               "--engine": NAME, "--scheduler": SCHEDULER, "--plots-only": None,
               **STUDY, **LOOP, **SAMPLED}),
    "montecarlo": (["montecarlo", "--samples", "1", "--t-final", "0.02",
                    "--controllers", "ndobc", "--jobs", "1", "--out",
                    "@out"],
                   {"--samples": SAMPLES, "--distribution": NAME,
                    "--bound": ANY_FLOAT, "--seed": SEED, "--scenario": NAME,
                    "--controllers": NAME, "--t-final": HORIZON,
                    "--dt": STEP, "--scheduler": SCHEDULER, **STUDY,
                    **LOOP}),
    # a valid margins table takes seconds: only values refused before it
    # is computed (a lag whose linearisation fails at once included)
    "margins": (["margins", "--controller", "baseline"],
                {"--controller": NAME.filter(_not_a_margins_list),
                 "--actuators": NAME,
                 "--sensor-lag": _floats(lambda x: not (1e-200 < x < 1e11))}),
    "faults": (["faults", "--t-final", "0.02", "--fault-time", "0.01",
                "--kinds", "elevator-loss", "--controllers", "baseline",
                "--jobs", "1", "--out", "@out"],
               {"--scenario": NAME, "--controllers": NAME, "--kinds": NAME,
                "--fault-time": ANY_FLOAT, "--actuators": NAME,
                "--t-final": HORIZON, "--dt": STEP, **STUDY}),
    "reproduce": (["reproduce", "--t-final", "0.02", "--jobs", "1", "--out",
                   "@out"],
                  {"--t-final": HORIZON, "--dt": STEP, **STUDY, **LOOP,
                   **SAMPLED}),
}


def _argv(base, changes, here):
    """``base`` with ``changes`` (option, value) appended (the last value
    of an option wins; --fault adds); @out / @file: a fresh directory /
    an existing file under ``here``."""
    import tempfile

    fresh = tempfile.mkdtemp(dir=here)

    def place(text):
        if text.startswith("@out"):
            return f"{fresh}/out"
        if text.startswith("@file"):
            path = f"{fresh}/file"
            open(path, "w").close()
            return path + text[len("@file"):]
        return text
    argv = [place(a) for a in base]
    for option, value in changes:
        argv += [option] if value is None else [option, place(value)]
    return argv


def _clean_exit(argv):
    from hypothesis import event

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            status = main(argv)
        except SystemExit as exc:           # argparse
            status = exc.code
            event(f"argparse exit {status}")
            lines = err.getvalue().splitlines()
            if status != 0:                 # 0: --help
                assert status == 2, (argv, status)
                assert len(lines) == 1, (argv, lines)
                assert lines[0].startswith("ahvctl: error: "), (argv, lines)
            return
    text = err.getvalue()
    event(f"main returned {status}")
    assert status in (0, 1), (argv, status, text[-800:])
    assert "Traceback" not in text, (argv, text[-800:])
    if status == 1:
        last = text.strip().splitlines()[-1]
        assert last.startswith("ahvctl: error: "), (argv, text[-800:])


def _changes(options):
    names = sorted(options)
    return st.lists(st.sampled_from(names).flatmap(
        lambda o: st.just((o, None)) if options[o] is None
        else options[o].map(lambda v, o=o: (o, v))), min_size=1, max_size=3)


def _command_test(name, examples):
    base, options = COMMANDS[name]

    @settings(max_examples=examples, **SETTINGS)
    @given(changes=_changes(options))
    def test(changes, tmp_path_factory):
        _clean_exit(_argv(base, changes, tmp_path_factory.getbasetemp()))
    test.__name__ = f"test_hostile_{name}"
    test.__doc__ = f"ahvctl {name} with hostile option values."
    return test


test_hostile_simulate = _command_test("simulate", 80)
test_hostile_sweep = _command_test("sweep", 40)
test_hostile_montecarlo = _command_test("montecarlo", 40)
test_hostile_margins = _command_test("margins", 40)
test_hostile_faults = _command_test("faults", 40)
test_hostile_reproduce = _command_test("reproduce", 12)


WORDS = st.one_of(NOISE, st.text(max_size=6), st.sampled_from(
    sorted(COMMANDS) + ["trim", "linearize", "ablation", "--help", "-h",
                        "--V", "--h", "--json", "--t-final", "--samples"]))


@settings(max_examples=60, **SETTINGS)
@given(argv=st.lists(WORDS, max_size=4).filter(
    lambda a: a != ["margins"] and "--out" not in a))
def test_hostile_words(argv):
    """Any few words, commands and options or not (no --out: the words
    are no paths to write to; not a bare margins, which computes)."""
    _clean_exit(argv)

