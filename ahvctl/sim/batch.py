"""A compiled batch engine: many runs of the same blocks, fused and compiled.

:func:`simulate` runs the Fig. 1 loop through ``ct.input_output_response``;
about two thirds of a run's time is python-control's own bookkeeping (input
interpolation, solve_ivp's step loop).  :func:`simulate_batch` runs the
*same* blocks -- the generated plant, observer, control-law and actuator
kernels of :mod:`ahvctl.blocks.kernels`, compiled with numba -- in a fused loop
compiled alongside them (``run_loop_k``), which reproduces, operation for
operation, what ``ct.input_output_response`` does with
:class:`ahvctl.tools.solvers.RK4` over the scheduled interconnect: the same
input samples (:func:`ahvctl.sim.prepare.loop_inputs`), the same linear
interpolation of them, the same steps and splitting at the thrust-branch
switch and the disturbance jumps, the same initial state.  Its trajectories
equal :func:`simulate`'s (tests/test_batch.py: bit for bit when both
run on the same machine; the guarantee is 1e-9 relative).

Covered: every named controller (``ndobc``, ``baseline``, ``naive`` and
the rivals ``ndi-integral``, ``eso``, ``smc``, ``lqi`` of
:mod:`ahvctl.blocks.rivals`, their states in the fused loop's state) with
the paper's or other gains, ideal or limited actuators
(:class:`~ahvctl.blocks.actuators.ActuatorLimits`), with or without sensor noise
(:class:`~ahvctl.blocks.actuators.SensorNoise`), a sensor lag, faults
(:class:`ahvctl.Fault`: their holds reset at RK4 stops, as
:class:`ahvctl.tools.solvers.RK4` does), either observer input -- every
loop ``ahvctl sweep`` offers -- with RK4 steps split at switches or not.
Not covered (a clear error): blocks of one's own, other integration methods.
Failures are results, not exceptions: ``status`` is ``'ok'``,
``'envelope'``, ``'singular'``, ``'diverged'`` or ``'non-finite'``, with
the time and the same message :func:`simulate` would raise.
"""

from __future__ import annotations

import math
import os
import warnings
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field

import control as ct
import numpy as np

from ..blocks.actuators import (
    ActuatorLimits,
    BandLimitedNoise,
    check_trim_within,
)
from ..blocks.controllers import GAIN_NAMES, Gains, control_law, law_coefficients
from ..blocks.discrete import check_sample_time
from ..blocks.faults import fault_table, fault_value_k
from ..blocks.observer import ndo_gains
from ..blocks.trim import trim
from ..constants import (
    DEFAULT_DT,
    NDO_STATES,
    PAPER_PERTURBATION_BOUND,
    PERTURBATION_NAMES,
    SINGULAR_RTOL,
    STATE_NAMES,
    W_HAT,
)
from ..errors import (
    EnvelopeError,
    InputError,
    SingularDecouplingError,
    UnsupportedBlockError,
)
from ..model.codegen import compiled
from ..model.equations import branch_constants, envelope_bounds
from ..tools.memory import check_memory, run_bytes
from ..tools.runner import end_with_parent, worker_count
from .loop import closed_loop, state_layout
from .prepare import (
    check_step,
    initial_state,
    input_at,
    loop_events,
    loop_inputs,
    plant_state_index,
    switch_times,
    time_grid,
)
from .scenarios import get_scenario
from .spec import CONTROLLER_KINDS, CONTROLLERS, LoopSpec, spec_from

__all__ = ["simulate_batch", "BatchResult", "RunView", "STATUSES",
           "refuse_unsupported"]

#: Outcomes of a run.
STATUSES = ("ok", "envelope", "singular", "diverged", "non-finite")
_STATUS = {0: "ok", 1: "envelope", 2: "singular", 3: "diverged"}
#: Switch margin of :class:`ahvctl.tools.solvers.RK4` (its default).
_MARGIN = 1e-6


@dataclass
class BatchResult:
    """Runs of one loop configuration over many perturbed plants.

    Attributes
    ----------
    time : ndarray (m,)
        Output grid [s].
    states : ndarray (n, m, 7)
        Plant states (order STATE_NAMES); NaN after a failure.
    inputs : ndarray (n, m, 2)
        ``delta_e, beta_c`` after the actuators (what the plant receives
        without faults).
    commands : ndarray (n, m, 2)
        Controller outputs ``delta_e_cmd, beta_c_cmd`` (= inputs with ideal
        actuators).
    effective : ndarray (n, m, 2)
        What the plant receives, ``delta_e_eff, beta_c_eff`` (= inputs
        without surface or engine faults).
    loop_states : ndarray (n, m, nx)
        Every state of the loop, labels ``state_labels``.
    status : ndarray (n,) of str
        ``'ok'``, ``'envelope'``, ``'singular'``, ``'diverged'``,
        ``'non-finite'``.
    t_fail : ndarray (n,)
        Time of the failure [s] (NaN when ok), as simulate() reports it.
    messages : list of str
        The error simulate() raises ('' when ok).
    perturbations : ndarray (n, 7)
    """

    time: np.ndarray
    states: np.ndarray
    inputs: np.ndarray
    commands: np.ndarray
    loop_states: np.ndarray
    status: np.ndarray
    t_fail: np.ndarray
    messages: list
    perturbations: np.ndarray
    state_labels: list
    name: str = ""
    actuators: ActuatorLimits | None = None
    effective: np.ndarray | None = None
    faulty_inputs: bool = False
    estimates: np.ndarray | None = None
    _rate: np.ndarray | None = field(default=None, repr=False)

    def _rows(self, i: int) -> dict:
        """Run ``i``'s outputs by name, in simulate()'s order (views)."""
        X = self.loop_states[i].T
        labels = self.state_labels
        rows = {n: X[k] for k, n in enumerate(STATE_NAMES)}
        rows.update(delta_e=self.inputs[i, :, 0], beta_c=self.inputs[i, :, 1])
        zero = np.zeros(len(self.time))
        for n in W_HAT:
            rows[n] = zero
        if self.estimates is not None:      # the sampled loop's, as held
            if any(lb.startswith("ndo_") for lb in labels):
                for k, n in enumerate(NDO_STATES):
                    rows[n] = self.estimates[i, :, k]
        else:
            for k, lb in enumerate(labels):
                if lb.startswith("ndo_"):
                    rows[lb[4:]] = X[k]
        rows.update(delta_e_cmd=self.commands[i, :, 0],
                    beta_c_cmd=self.commands[i, :, 1])
        if self.actuators is not None:
            rows["delta_e_rate"] = self._rate[i]
        if self.faulty_inputs:
            rows.update(delta_e_eff=self.effective[i, :, 0],
                        beta_c_eff=self.effective[i, :, 1])
        return rows

    def response(self, i: int) -> ct.TimeResponseData:
        """Run ``i`` as simulate() returns it (outputs by name: the plant
        state, ``delta_e, beta_c``, ``w_hat1..6``, ``delta_e_cmd,
        beta_c_cmd`` and the loop's further outputs)."""
        rows = self._rows(i)
        names = list(rows)
        return ct.TimeResponseData(
            self.time, np.vstack([rows[n] for n in names]),
            self.loop_states[i].T, None, output_labels=names,
            state_labels=list(self.state_labels), sysname=self.name,
            title=f"ahvctl batch run {i} of {self.name}", return_x=True,
            issiso=False)

    def view(self, i: int, names=None) -> RunView:
        """Run ``i`` with the outputs of :meth:`response` (or only those
        in ``names``), without copying them into a ``TimeResponseData``
        (for the metrics of many runs)."""
        rows = self._rows(i)
        if names is not None:
            rows = {n: rows[n] for n in names}
        return RunView(self.time, _Outputs(rows))


class _Outputs:
    """Outputs by name (``outputs['V']``); ``np.asarray`` stacks them in
    order, as ``TimeResponseData.outputs``."""

    def __init__(self, rows: dict):
        self._rows = rows

    def __getitem__(self, name):
        return self._rows[name]

    def __array__(self, dtype=None, copy=None):
        out = np.vstack(list(self._rows.values()))
        return out if dtype is None else out.astype(dtype, copy=False)


@dataclass
class RunView:
    """The ``time`` and ``outputs`` of a run (see BatchResult.view): what
    :func:`ahvctl.sim.metrics.run_metrics` reads of a response."""

    time: np.ndarray
    outputs: _Outputs


#: What the batch engine runs beyond the plant and a named controller
#: (:meth:`ahvctl.sim.spec.LoopSpec.parts`), and the blocks its fused loop
#: has kernels for (:func:`ahvctl.sim.loop.state_layout` names).
SUPPORTED_PARTS = frozenset({
    "actuators", "sensors", "sensor_lag", "faults", "sampling",
    "computation delay", "observer 'implicit'", "observer 'explicit'",
    "observer 'continuous'", "engine model", "elevator lead"})
#: The parts of SUPPORTED_PARTS the sampled-data batch loop does not run.
CONTINUOUS_ONLY_PARTS = frozenset({"engine model", "elevator lead"})
KERNEL_BLOCKS = frozenset({"plant", "ndo", "controller", "elevator",
                           "engine_limit", "sensors", "sensor_lag",
                           "actuator_faults", "sensor_faults",
                           "elevator_model", "engine_limit_model",
                           "engine_model", "elevator_lead"})


def refuse_unsupported(spec, hint: str = "") -> None:
    """Refuse, by name, a part of ``spec`` the batch engine does not run
    (:data:`SUPPORTED_PARTS`; sampled, also :data:`CONTINUOUS_ONLY_PARTS`):
    an UnsupportedBlockError (what a study calls before its first run;
    ``hint``, e.g. ``" (use engine 'interconnect')"``, follows the
    engine's name in the message)."""
    spec.refuse("batch engine" + hint, SUPPORTED_PARTS)
    if spec.sampled:
        spec.refuse("batch engine's sampled-data loop" + hint,
                    SUPPORTED_PARTS - CONTINUOUS_ONLY_PARTS)


def _check_blocks(loop) -> None:
    """Refuse a loop with a block the fused loop has no kernel for."""
    unknown = [b.name for b in loop.syslist if b.name not in KERNEL_BLOCKS]
    if unknown:
        raise UnsupportedBlockError(
            f"the batch engine has no kernel for the block(s) "
            f"{', '.join(map(repr, unknown))} of {loop.name}; it runs "
            f"{', '.join(sorted(KERNEL_BLOCKS))} (run this loop with "
            "simulate())")


def simulate_batch(scenario, controller="ndobc", perturbations=None, *,
                   spec: LoopSpec | None = None,
                   t_final: float | None = None, dt: float = DEFAULT_DT,
                   resolve_switches: bool = True, jobs: int | None = 1,
                   **settings) -> BatchResult:
    """Run one scenario and controller over many perturbed plants.

    Parameters
    ----------
    scenario : str or Scenario
        Commands, disturbances, breakpoints and horizon (its own
        perturbations are replaced by ``perturbations``).
    controller : str or LoopSpec
        A named controller (:data:`ahvctl.sim.spec.CONTROLLER_KINDS`), or
        the loop's whole specification.
    perturbations : array_like (n, 7) or (7,)
        Relative perturbations, columns in the order of
        :data:`~ahvctl.constants.PERTURBATION_NAMES`.
    spec : LoopSpec, optional
        The loop (instead of ``controller`` and the settings).  The engine
        runs the named controllers with the paper's NDO, actuators,
        sensor noise, a sensor lag and faults (:data:`SUPPORTED_PARTS`); it refuses
        any other part of a spec by name (blocks of one's own, the sampled
        loop: run those with :func:`ahvctl.simulate`).
    t_final, dt : float
        Horizon (default the scenario's) and RK4 step [s].
    **settings
        The fields of :class:`~ahvctl.sim.spec.LoopSpec` as a shorthand
        (``actuators``, ``sensors``, ``sensor_lag``, ``faults``,
        ``observer_input``, ``gains``, ``ndo_lambda``, ``ndo_L``).
    resolve_switches : bool
        As for :func:`ahvctl.simulate`.
    jobs : int, optional
        Worker processes (default 1: in this process; None: all cores).

    Returns
    -------
    BatchResult

    Raises
    ------
    LoopSpecError
        Unknown controller or observer input, settings of the wrong type.
    UnsupportedBlockError
        A part of the spec the engine does not run (named).
    ValueError
        A perturbation array of the wrong shape or with non-finite values,
        a bad horizon or step, a trim outside the actuator limits.
    """
    spec = spec_from(controller, spec, **settings)
    refuse_unsupported(spec)
    worker_count(jobs, 1, "simulate_batch")       # refuse a bad jobs early
    if perturbations is None:
        raise InputError("perturbations: give an (n, 7) array (zeros for "
                         "the nominal plant)")
    sc = get_scenario(scenario)
    P = np.atleast_2d(np.asarray(perturbations, dtype=float))
    if P.ndim != 2 or P.shape[1] != len(PERTURBATION_NAMES):
        raise InputError(f"perturbations must be an (n, 7) array, columns "
                         f"{', '.join(PERTURBATION_NAMES)}; got shape "
                         f"{P.shape}")
    if not np.all(np.isfinite(P)):
        raise InputError("perturbations must be finite")
    tf = sc.t_final if t_final is None else t_final
    check_step(spec, dt)
    key = repr((sc, spec, float(tf), float(dt), bool(resolve_switches)))
    run = _RUNS.get(key)
    if run is None and spec.sampled:
        T = time_grid(tf, dt)
        check_sample_time(spec.sample_time, dt, tf)
        run = _SampledRun.build_sampled(spec, sc, T, dt, resolve_switches)
        _RUNS[key] = run
    if run is None:         # the same study's next samples reuse it
        T = time_grid(tf, dt)
        T_in, U, jumps = loop_inputs(T, sc.command, sc.disturbance,
                                     sc.breakpoints, resolve_switches)
        loop = closed_loop(spec, backend="numba")
        _check_blocks(loop)
        if resolve_switches:
            jumps = switch_times(jumps, loop, T[-1])
        tp = trim()
        if spec.actuators is not None:
            check_trim_within(spec.actuators, *tp.u)
        run = _Run.build(loop, spec, T, T_in, U, jumps, dt,
                         initial_state(loop, tp.x, tp.u), resolve_switches)
        if len(_RUNS) > 32:
            _RUNS.clear()
        _RUNS[key] = run
    T = run.T
    check_memory(len(P) * run_bytes(len(T)), f"{len(P)} runs of {len(T)} "
                 "output points", "give fewer perturbations per call, a "
                 "shorter horizon or a longer step")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")      # one warning for all, below
        for row in P:                        # validate (and warm the cache)
            branch_constants(row)
    outside = np.abs(P) > PAPER_PERTURBATION_BOUND + 1e-12
    if outside.any():
        first = int(np.argmax(outside.any(axis=1)))
        warnings.warn(
            f"{int(outside.any(axis=1).sum())} of the {len(P)} "
            f"perturbations lie outside the paper's box |Delta| <= "
            f"{PAPER_PERTURBATION_BOUND} (the first: row {first}, "
            + ", ".join(f"{PERTURBATION_NAMES[j]} = {P[first, j]:g}"
                        for j in np.flatnonzero(outside[first])) + ")",
            UserWarning, stacklevel=2)
    jobs = worker_count(jobs, len(P), "simulate_batch")
    if jobs == 1:
        parts = [run.run(P)]
    else:
        chunks = np.array_split(np.arange(len(P)), jobs)
        with ProcessPoolExecutor(max_workers=jobs, initializer=end_with_parent,
                                 initargs=(os.getpid(),)) as pool:
            parts = list(pool.map(run.run, [P[c] for c in chunks]))
    if len(parts) == 1:
        bufs, status, t_fail, messages = parts[0]
    else:
        bufs = [np.concatenate([p[0][k] for p in parts])
                for k in range(len(parts[0][0]))]
        status = np.concatenate([p[1] for p in parts])
        t_fail = np.concatenate([p[2] for p in parts])
        messages = [m for p in parts for m in p[3]]
    Y, Uo = bufs[0], bufs[1]
    estimates = None
    if len(bufs) > 2:               # the sampled loop: discrete states too
        Y = np.concatenate([Y, bufs[2]], axis=2)
        estimates = bufs[3]
    rate = None
    if spec.actuators is not None:
        e = run.layout["elevator"].start
        rate = _surface_rates(Y[:, :, e], Y[:, :, e + 1], spec.actuators)
    plant = run.layout["plant"]
    return BatchResult(
        time=T, states=Y[:, :, plant], inputs=Uo[:, :, :2],
        commands=Uo[:, :, 2:4], loop_states=Y, status=status, t_fail=t_fail,
        messages=messages, perturbations=P,
        state_labels=list(run.state_labels), name=run.name,
        actuators=spec.actuators, effective=Uo[:, :, 4:6],
        faulty_inputs="actuator_faults" in run.block_names,
        estimates=estimates, _rate=rate)


def _surface_rates(delta, r, limits):
    """The elevator's rate output (actuators._surface_rate), vectorised:
    clip(r, +-R), zero against a stop (NaN after a failure stays NaN)."""
    P, R = limits.delta_e_max, limits.delta_e_rate_max
    rate = np.clip(r, -R, R)
    stop = ((delta >= P) & (rate > 0.0)) | ((delta <= -P) & (rate < 0.0))
    return np.where(stop, 0.0, rate)


#: Prepared runs, by configuration (per process).
_RUNS: dict = {}

#: The entries of the fused loop's ``cfg`` the lanes run
#: (:mod:`ahvctl.sim.lanes`): the continuous NDO and its offset.
_LANE_CFG = ("CFG_NDO", "CFG_NDO_AT")


def lanes_apply(arrays: dict) -> bool:
    """Whether the lanes (:mod:`ahvctl.sim.lanes`) run a loop of the fused
    loop's ``arrays``: the continuous loop of eq. (18) with the NDO or
    none, ideal actuators, exact measurements, no faults -- every entry
    of ``cfg`` but the NDO's zero, no stops -- and the rows of the law's
    weights distinct and ascending (law_finish_unrolled's order; every
    named controller's are) -- unless the environment
    variable ``AHVCTL_LANES=0`` turns them off (the runs are the same bit
    for bit either way; tests/test_lanes.py)."""
    from . import fused

    if os.environ.get("AHVCTL_LANES", "1") == "0":
        return False
    cfg = arrays["cfg"].copy()
    for name in _LANE_CFG:
        cfg[getattr(fused, name)] = 0
    rows = arrays["weights"][:, 0] if len(arrays["weights"]) else np.zeros(0)
    return (not cfg.any() and len(arrays["stops"]) == 0
            and len(arrays["faults"]) == 0
            and bool(np.all(np.diff(rows) > 0)))


def pow_check_arguments() -> np.ndarray:
    """The arguments :func:`pow_port_exact` checks: 20,000 random bit
    patterns over the positive normal floats, 20,000 log-uniform in
    [1e-16, 1e6] (the observer's errors), the 4,001 floats nearest 1,
    and the ends of every one of pow_k's 128 table intervals."""
    rng = np.random.default_rng(20130917)
    bits = rng.integers(0x0010000000000000, 0x7ff0000000000000, 20000,
                        dtype=np.int64)
    near_one = 1.0 + np.arange(-2000, 2001) * 2.0 ** -52
    # the intervals of z (pow_k's log) start at 0x3fe6955500000000 + i << 45
    starts = (0x3fe6955500000000 + (np.arange(128, dtype=np.int64) << 45))
    edges = np.concatenate([starts - 1, starts]).view(np.float64)
    return np.concatenate([bits.view(np.float64),
                           10.0 ** rng.uniform(-16, 6, 20000), near_one,
                           edges])


_POW_EXACT: list = []


def pow_port_exact() -> bool:
    """Whether the maths library's pow written out
    (:func:`ahvctl.tools.pow_kernel.pow_k`, for the lanes' observer) gives
    this machine's library's results bit for bit on
    :func:`pow_check_arguments`, for y = 2/3 (checked once a process:
    glibc's x86-64 build with FMA, which it was written from; the lanes
    call the library where this is False).  ``AHVCTL_POW=library``
    makes it False."""
    if os.environ.get("AHVCTL_POW", "") == "library":
        return False
    if not _POW_EXACT:
        mod = compiled().module
        with _vectorised():
            bad = mod.pow_mismatches_k(pow_check_arguments(), 2.0 / 3.0)
        _POW_EXACT.append(bad == 0)
    return _POW_EXACT[0]


class _vectorised:
    """numba's SLP vectoriser on while a call compiles the lanes (numba
    leaves it off by default; it changes no result: without fast-math,
    packed IEEE arithmetic rounds as scalar arithmetic does)."""

    def __enter__(self):
        import numba

        self._was = numba.config.SLP_VECTORIZE
        numba.config.SLP_VECTORIZE = 1

    def __exit__(self, *exc):
        import numba

        numba.config.SLP_VECTORIZE = self._was
        return False


@dataclass
class _Run:
    """Everything a worker needs to run samples of one loop (picklable)."""

    name: str
    spec: LoopSpec
    compensation: str
    gvals: tuple
    arrays: dict
    T: np.ndarray
    T_in: np.ndarray
    U: np.ndarray
    X0: np.ndarray
    noise_table: np.ndarray
    jumps: np.ndarray
    beta_index: int
    dt: float
    layout: dict
    state_labels: list = field(default_factory=list)
    block_names: tuple = ()

    @classmethod
    def build(cls, loop, spec, T, T_in, U, jumps, dt, X0, resolve_switches):
        """The fused loop's arrays for ``loop`` (built from ``spec``): its
        flags from the spec, its state offsets from the named layout."""
        from . import fused  # binds the compiled kernels: not at import

        cm = compiled()
        kind = CONTROLLER_KINDS[spec.controller]
        compensation = kind.compensation
        base = spec.gains if isinstance(spec.gains, Gains) else getattr(
            spec.gains, "base", None)
        gvals = tuple(float(getattr(base or Gains(), k)) for k in GAIN_NAMES)
        _, weights = law_coefficients(gvals, compensation,
                                       cm.relative_degrees)
        law_gains = np.array(gvals)
        if kind.kernel:         # a rival: its parameters, not the c_ik
            from ..blocks.rivals import rival_parameters
            law_gains = rival_parameters(spec.controller, spec.gains)
        k0, k1, k2 = (np.array(k) for k in ndo_gains(spec.ndo_lambda,
                                                      spec.ndo_L))
        c_lo, c_hi = (np.array(c) for c in branch_constants())
        actuators, sensors = spec.actuators, spec.sensors
        if actuators is not None:
            a = actuators
            act = np.array([a.delta_e_wn, a.delta_e_zeta, a.delta_e_max,
                            a.delta_e_rate_max, a.beta_c_min, a.beta_c_max,
                            0.0, 0.0, 0.0])
        else:
            act = np.zeros(9)
        # partial inversion: the lead's K, the engine model's zeta and wn
        engine = {b.name: b for b in loop.syslist}.get("engine_model")
        act[fused.ACT_LEAD] = spec.elevator_lead
        if engine is not None:
            act[fused.ACT_ENGINE] = engine.params["eng_zeta"]
            act[fused.ACT_ENGINE + 1] = engine.params["eng_wn"]
        if sensors is not None:
            src = BandLimitedNoise(sensors.std_vector, sensors.seed,
                                   sensors.sample_time)
            n = int(math.ceil(T[-1] / sensors.sample_time)) + 2
            table = np.array([src.sample(k) for k in range(n)])
            bias, ts = sensors.bias_vector, float(sensors.sample_time)
        else:
            table, bias, ts = np.zeros((1, 7)), np.zeros(7), 1.0
        lag = (spec.sensor_lag.tau_vector if spec.sensor_lag is not None
               else np.zeros(7))
        layout = state_layout(loop)
        if layout["plant"] != slice(0, 7):
            raise UnsupportedBlockError(
                f"{loop.name}: the fused loop needs the plant's states "
                f"first, got {layout['plant']}")
        cfg = np.zeros(fused.N_CFG, dtype=np.int64)
        cfg[fused.CFG_NDO] = "ndo" in layout       # a continuous NDO
        cfg[fused.CFG_ACT] = actuators is not None
        cfg[fused.CFG_NOISE] = sensors is not None
        cfg[fused.CFG_NDO_CMD] = (spec.observer_input == "command"
                                  and actuators is not None)
        cfg[fused.CFG_LAG] = spec.sensor_lag is not None
        cfg[fused.CFG_MODEL] = "elevator_model" in layout
        cfg[fused.CFG_ENGINE] = "engine_model" in layout
        cfg[fused.CFG_LEAD] = any(b.name == "elevator_lead"
                                  for b in loop.syslist)
        for flag, block in ((fused.CFG_NDO_AT, "ndo"),
                            (fused.CFG_ELEVATOR_AT, "elevator"),
                            (fused.CFG_LAG_AT, "sensor_lag"),
                            (fused.CFG_MODEL_AT, "elevator_model"),
                            (fused.CFG_ENGINE_AT, "engine_model")):
            if block in layout:
                cfg[flag] = layout[block].start
        faults, stops = _fault_arrays(loop, spec, layout, T[-1])
        cfg[fused.CFG_FAULTS] = len(spec.faults) > 0
        cfg[fused.CFG_SENSOR_FAULTS] = any(f.target == "sensor"
                                           for f in spec.faults)
        if kind.kernel and any(b.name == "controller" for b in loop.syslist):
            cfg[fused.CFG_RIVAL] = kind.kernel
            if "controller" in layout:
                cfg[fused.CFG_RIVAL_AT] = layout["controller"].start
        beta = plant_state_index(loop.state_labels, "beta")
        arrays = dict(cfg=cfg, c_lo=c_lo, c_hi=c_hi, k0=k0, k1=k1, k2=k2,
                      gains=law_gains,
                      weights=np.array(weights, dtype=float).reshape(-1, 3),
                      envelope=envelope_bounds(), act=act, bias=bias, ts=ts,
                      lag=np.asarray(lag, dtype=float), faults=faults,
                      stops=stops)
        return cls(name=loop.name, spec=spec, compensation=compensation,
                   gvals=gvals, arrays=arrays, T=T,
                   T_in=np.asarray(T_in, dtype=float),
                   U=np.ascontiguousarray(U), X0=np.asarray(X0, dtype=float),
                   noise_table=table, jumps=np.array(jumps, dtype=float),
                   beta_index=-1 if (beta is None or not resolve_switches)
                   else int(beta), dt=float(dt), layout=layout,
                   state_labels=list(loop.state_labels),
                   block_names=tuple(b.name for b in loop.syslist))

    def _buffers(self, n: int, m: int) -> list:
        """The arrays the kernel fills, per run: the loop's states and the
        plant's inputs, commands and effective inputs."""
        return [np.empty((n, m, len(self.X0))), np.empty((n, m, 6))]

    def _call(self, lo, hi, bufs, progress, fail_y) -> int:
        """One run of the fused loop into ``bufs`` (this run's rows of
        :meth:`_buffers`) with the plant's constants ``lo, hi``."""
        a = self.arrays
        return compiled().module.run_loop_k(
            self.T_in, self.U, self.T, self.X0, a["cfg"], lo, hi,
            a["c_lo"], a["c_hi"], a["k0"], a["k1"], a["k2"], a["gains"],
            a["weights"], a["envelope"], SINGULAR_RTOL, a["act"],
            self.noise_table, a["ts"], a["bias"], a["lag"], a["faults"],
            a["stops"], self.dt, self.jumps, self.beta_index, _MARGIN,
            bufs[0], bufs[1], progress, fail_y)

    def _blank(self, bufs, rows: int) -> None:
        """No outputs after a failure (the states from row ``rows`` on)."""
        bufs[0][rows:] = np.nan
        bufs[1][:] = np.nan

    def lanes(self) -> bool:
        """Whether :func:`ahvctl.sim.lanes.run_lanes_k` runs this loop's
        samples (see :func:`lanes_apply`)."""
        return lanes_apply(self.arrays)

    def _call_lanes(self, consts, bufs, progress, fail_y) -> np.ndarray:
        """LANES runs of the fused loop at once (ahvctl.sim.lanes): the
        plant constants ``consts`` (a (lo, hi) pair per sample, at most
        LANES), the results in the leading rows of ``bufs``, ``progress``
        and ``fail_y``.  Returns each run's status."""
        a, mod = self.arrays, compiled().module
        L, n = mod.LANES, len(consts)
        pad = consts + [consts[0]] * (L - n)        # idle lanes
        lo = np.array([c[0] for c in pad])
        hi = np.array([c[1] for c in pad])
        Y, Uo = bufs[0], bufs[1]
        if n < L:       # a last, partial group: buffers of LANES rows
            Y = np.empty((L,) + Y.shape[1:])
            Uo = np.empty((L,) + Uo.shape[1:])
        prog, fy = np.zeros((L, 4)), np.zeros((L, len(self.X0)))
        status = np.zeros(L, dtype=np.int64)
        with _vectorised():
            mod.run_lanes_k(
                self.T_in, self.U, self.T, self.X0, a["cfg"], lo, hi,
                a["c_lo"], a["c_hi"], a["k0"], a["k1"], a["k2"], a["gains"],
                a["weights"], a["envelope"], SINGULAR_RTOL, a["act"],
                self.noise_table, a["ts"], a["bias"], a["lag"], a["faults"],
                a["stops"], self.dt, self.jumps, self.beta_index, _MARGIN,
                Y, Uo, prog, fy, n, status, pow_port_exact())
        if n < L:
            bufs[0][:] = Y[:n]
            bufs[1][:] = Uo[:n]
        progress[:] = prog[:n]
        fail_y[:] = fy[:n]
        return status[:n]

    def run(self, P: np.ndarray):
        n, m, nx = len(P), len(self.T), len(self.X0)
        # every row is written when a run is ok, its failure below says
        # which are NaN otherwise
        bufs = self._buffers(n, m)
        status = np.empty(n, dtype=object)
        t_fail = np.full(n, np.nan)
        messages = []
        progress, fail_y = np.zeros((n, 4)), np.zeros((n, nx))
        codes, errors = np.full(n, -1, dtype=np.int64), [None] * n
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            consts = [tuple(np.array(c) for c in branch_constants(row))
                      for row in P]
            if self.lanes():    # full groups (a group costs ~3 runs)
                L = compiled().module.LANES
                for g in range(0, n - n % L, L):
                    sl = slice(g, g + L)
                    try:
                        codes[sl] = self._call_lanes(
                            consts[sl], [b[sl] for b in bufs], progress[sl],
                            fail_y[sl])
                    except (ArithmeticError, ValueError):
                        codes[sl] = -1      # one at a time: whose error
            for i in range(n):
                lo, hi = consts[i]
                mine = [b[i] for b in bufs]     # the kernel writes into them
                if codes[i] < 0:
                    progress[i], fail_y[i] = 0.0, 0.0
                    try:
                        codes[i] = self._call(lo, hi, mine, progress[i],
                                              fail_y[i])
                    except (ArithmeticError, ValueError) as exc:
                        codes[i], errors[i] = 3, exc
                st, tf, msg = self._outcome(int(codes[i]), errors[i],
                                            progress[i], fail_y[i])
                if st == "ok" and not all(np.all(np.isfinite(b))
                                          for b in mine):
                    bad = ~np.logical_and.reduce(
                        [np.all(np.isfinite(b), axis=1) for b in mine])
                    st, tf, msg = ("non-finite",
                                   float(self.T[np.argmax(bad)]),
                                   "non-finite signal")
                if st != "ok":
                    self._blank(mine, int(progress[i, 0]))
                status[i], t_fail[i] = st, tf
                messages.append(msg)
        return bufs, status.astype(str), t_fail, messages

    def _outcome(self, code, error, progress, fail_y):
        """(status, t_fail, message) as simulate() would report them."""
        if code == 0:
            return "ok", math.nan, ""
        if code in (1, 2):
            t = float(progress[1])
            return _STATUS[code], t, self._law_error(t, fail_y)
        t = float(progress[2])               # RK4 reports the step start
        what = (f"RK4 right-hand side failed ({type(error).__name__}: "
                f"{error})" if error is not None else
                "RK4 state became non-finite (NaN or Inf)")
        return "diverged", t, (
            f"{self.name}: {what} in the step from t={progress[2]:.10g} to "
            f"t={progress[3]:.10g}; the solution diverged.")

    def _law_error(self, t, y):
        """The message of the error simulate() raises: the reference law
        evaluated on the failing stage's inputs."""
        x = y[self.layout["plant"]]
        sensors, lag = self.spec.sensors, self.spec.sensor_lag
        if sensors is not None:
            src = BandLimitedNoise(sensors.std_vector, sensors.seed,
                                   sensors.sample_time)
            x = (x + sensors.bias_vector) + src(t)
        if lag is not None:
            x = x.copy()
            lagged = [STATE_NAMES.index(n) for n in lag.states]
            x[lagged] = y[self.layout["sensor_lag"]]
        ftab = self.arrays["faults"]
        if any(f.target == "sensor" for f in self.spec.faults):
            x = np.array([fault_value_k(t, float(x[j]), 2.0 + j, ftab, y,
                                        len(ftab)) for j in range(7)])
        yr = input_at(self.T_in, self.U, t)[:2]
        w_hat = (None if self.compensation == "none" else
                 y[self.layout["ndo"]][:6].tolist() if "ndo" in self.layout
                 else [0.0] * 6)
        try:
            control_law(t, x.tolist(), (float(yr[0]), float(yr[1])), w_hat,
                        self.gvals, self.compensation)
        except (EnvelopeError, SingularDecouplingError) as exc:
            return str(exc)
        return "control law failed"          # pragma: no cover


@dataclass
class _SampledRun(_Run):
    """A run of the sampled-data loop (ahvctl.sim.sampled): the continuous
    part's arrays (:meth:`_Run.build` of it, in held mode), the discrete
    part's start and flags, the commands on the grid, the disturbance's
    stage table."""

    per: int = 1
    Ts: float = 0.0
    yr: np.ndarray | None = None
    D: np.ndarray | None = None
    xd0: np.ndarray | None = None
    held0: np.ndarray | None = None
    scfg: np.ndarray | None = None
    sstops: np.ndarray | None = None

    @classmethod
    def build_sampled(cls, spec, sc, T, dt, resolve_switches):
        from . import fused
        from .loop import sampled_loop
        from .prepare import check_on_grid, sample_signal, stage_times

        loop = sampled_loop(spec, backend="numba")
        Ts = loop.sample_time
        per = round(Ts / dt)
        cont, disc = loop.continuous, loop.discrete
        _check_blocks(cont)
        unknown = [b.name for b in disc.syslist
                   if b.name not in ("ndo", "controller")]
        if unknown:
            raise UnsupportedBlockError(
                f"the batch engine has no kernel for the discrete block(s) "
                f"{', '.join(map(repr, unknown))} of {loop.name}")
        check_on_grid(sc.breakpoints, dt)   # as simulate_sampled
        tp = trim()
        if spec.actuators is not None:
            check_trim_within(spec.actuators, *tp.u)
        yr = np.ascontiguousarray(sample_signal(sc.command, T, 2,
                                                "command").T)
        D = np.zeros((3 * (len(T) - 1), 8))
        D[:, :6] = sample_signal(sc.disturbance, stage_times(T, dt), 6,
                                 "disturbance").T
        D[:, 6] = np.repeat(T[:-1], 3)
        D[:, 7] = dt
        jumps = switch_times((), cont, T[-1]) if resolve_switches else []
        U = np.vstack([yr.T, np.zeros((6, len(T)))])   # the law's message
        base = _Run.build(cont, spec, T, T, U, jumps, dt,
                          initial_state(cont, tp.x, tp.u), resolve_switches)
        base.arrays["cfg"][fused.CFG_HELD] = 1
        # resets at sample instants (after the sample's hold) and between
        stops = base.arrays["stops"]
        on = [abs(round(t / Ts) * Ts - t) <= 1e-9 * dt for t in stops[:, 0]]
        on = np.array(on, dtype=bool).reshape(len(stops))
        sstops = np.column_stack([np.round(stops[on, 0] / Ts) * per,
                                  stops[on, 1]]).reshape(-1, 2)
        base.arrays["stops"] = np.ascontiguousarray(stops[~on])
        method = (spec.observer_method
                  if CONTROLLERS[spec.controller] != "none" else None)
        scfg = np.zeros(fused.N_SCFG, dtype=np.int64)
        scfg[fused.SCFG_METHOD] = {None: fused.M_NONE,
                                   "explicit": fused.M_EXPLICIT,
                                   "implicit": fused.M_IMPLICIT,
                                   "continuous": fused.M_CONTINUOUS}[method]
        scfg[fused.SCFG_DELAY] = spec.delay
        scfg[fused.SCFG_NDO_ACTUAL] = (spec.actuators is not None
                                       and spec.observer_input
                                       in ("actual", "model"))
        layout_d = state_layout(disc)
        kind = CONTROLLER_KINDS[spec.controller]
        n_rival = 0
        if kind.kernel:
            from ..blocks.rivals import rival_state_names
            n_rival = len(rival_state_names(spec.controller))
            scfg[fused.SCFG_RIVAL] = kind.kernel
            scfg[fused.SCFG_RIVAL_N] = n_rival
        if "controller" in layout_d:
            scfg[fused.SCFG_DELAY_AT] = layout_d["controller"].start + n_rival
            scfg[fused.SCFG_RIVAL_AT] = layout_d["controller"].start
        fields_ = {f: getattr(base, f) for f in base.__dataclass_fields__}
        fields_.update(name=loop.name,
                       state_labels=list(cont.state_labels)
                       + list(disc.state_labels))
        held0 = (np.array(tp.u, dtype=float) if len(loop.held) == 2
                 else np.zeros(len(loop.held)))
        return cls(**fields_, per=per, Ts=Ts, yr=yr, D=D,
                   xd0=np.asarray(initial_state(disc, tp.x, tp.u),
                                  dtype=float),
                   held0=held0, scfg=scfg,
                   sstops=np.ascontiguousarray(sstops, dtype=float))

    def lanes(self) -> bool:
        """The sampled-data loop runs one sample at a time."""
        return False

    def _buffers(self, n: int, m: int) -> list:
        """Continuous states, inputs (and held commands), discrete states,
        the observer's outputs."""
        return [np.empty((n, m, len(self.X0))), np.empty((n, m, 6)),
                np.empty((n, m, len(self.xd0))), np.empty((n, m, 18))]

    def _call(self, lo, hi, bufs, progress, fail_y) -> int:
        a = self.arrays
        return compiled().module.run_sampled_k(
            self.T, self.per, self.yr, self.D, self.X0, self.xd0,
            self.held0, a["cfg"], self.scfg, lo, hi, a["c_lo"], a["c_hi"],
            a["k0"], a["k1"], a["k2"], a["gains"], a["weights"],
            a["envelope"], SINGULAR_RTOL, a["act"], self.noise_table,
            a["ts"], a["bias"], a["lag"], a["faults"], a["stops"],
            self.sstops, self.dt, self.Ts, self.jumps, self.beta_index,
            _MARGIN, bufs[0], bufs[2], bufs[1], bufs[3], progress, fail_y)

    def _blank(self, bufs, rows: int) -> None:
        for b in bufs:
            b[rows:] = np.nan


def _fault_arrays(loop, spec, layout, t_final):
    """The fault table of the fused loop (hold columns indexing the loop's
    state) and its stops (time, fault row), in the order of the loop's
    resets (:func:`ahvctl.sim.prepare.loop_events`, as RK4 applies
    them)."""
    rows = {id(f): i for i, f in enumerate(spec.faults)}
    hold_at, owner = {}, {}
    for block in loop.syslist:
        mine = getattr(block, "faults", None)
        if mine is None or block.name not in layout:
            continue
        start = layout[block.name].start
        k = 0
        for f in mine:
            if f.holds:
                hold_at[rows[id(f)]] = start + k
                owner[(block.name, k)] = rows[id(f)]
                k += 1
    table = fault_table(spec.faults, hold_at)
    stops = [(t, owner[(loop.syslist[i].name, fn.hold)])
             for t, i, _, fn in loop_events(loop, t_final)[1]]
    return table, np.array(stops, dtype=float).reshape(len(stops), 2)
