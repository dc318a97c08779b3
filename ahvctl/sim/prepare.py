"""Run preparation shared by every engine: the time grid, the sampled
inputs, the initial state (Remark 3), the switch list, the output order.

:func:`ahvctl.simulate` (``ct.input_output_response`` over the
interconnect), the sampled-data simulator and the batch engine all prepare
a run here, so that they start from the same state and read the same
input samples.
"""

from __future__ import annotations

import math

import control as ct
import numpy as np

from ..blocks.actuators import COMMANDED
from ..blocks.observer import plant_state_of, remark3_initial_state
from ..constants import INPUT_NAMES, JUMP_SHIFT, STATE_NAMES, W_HAT
from ..errors import InputError, LoopSpecError
from ..model.equations import thrust_switch
from ..tools.declarations import events_of, start_of
from ..tools.interconnect import block_inputs
from ..tools.memory import MemoryEstimateError, check_memory, run_bytes

__all__ = ["time_grid", "sample_signal", "loop_inputs", "initial_state",
           "plant_state_index", "rk4_switches", "check_step",
           "output_order", "with_estimates", "RK4_REAL_STABILITY",
           "HEAD_OUTPUTS", "JUMP_SHIFT", "JUMP_EPS", "loop_events",
           "switch_times", "rk4_stops", "input_at", "stage_times",
           "check_on_grid"]

#: With ``resolve_switches``: a disturbance jump at a breakpoint b is placed
#: at b + JUMP_SHIFT, as a ramp of 2 * JUMP_EPS (well inside the RK4 switch
#: margin of 1e-6 s, and off the output grid).
JUMP_EPS = 1e-7


def time_grid(t_final: float, dt: float) -> np.ndarray:
    """Output grid ``0, dt, ..., t_final``, checking that dt divides it.

    Raises
    ------
    ValueError
        If ``t_final`` or ``dt`` is not positive and finite, ``dt`` exceeds
        ``t_final`` or does not divide it into a whole number of steps.
    """
    for name, value in (("t_final", t_final), ("dt", dt)):
        if not (isinstance(value, (int, float, np.floating))
                and math.isfinite(value) and value > 0):
            raise InputError(f"{name} must be a positive finite number of "
                             f"seconds, got {value!r}")
    ratio = t_final / dt
    reduce = "shorten the horizon (--t-final) or lengthen the step (--dt)"
    if not math.isfinite(ratio):
        raise MemoryEstimateError(f"a run of {t_final:g} s at dt = {dt:g} s "
                                  f"has too many steps to hold; {reduce}")
    check_memory(run_bytes(ratio + 1), f"a run of {t_final:g} s at dt = "
                 f"{dt:g} s ({ratio + 1:.3g} output points)", reduce)
    n = round(ratio)
    if n < 1 or abs(n * dt - t_final) > 1e-9 * t_final:
        raise InputError(
            f"dt = {dt:g} s does not divide the horizon t_final = "
            f"{t_final:g} s into whole steps (t_final/dt = {t_final / dt:g})")
    return np.linspace(0.0, float(t_final), n + 1)


def sample_signal(signal, T: np.ndarray, size: int, name: str) -> np.ndarray:
    """Sample a constant, a sequence or a callable of time on the grid T.

    Returns an array of shape ``(size, len(T))``; raises ``ValueError`` for
    wrong shapes or non-finite values (naming ``name``).
    """
    if signal is None:
        return np.zeros((size, len(T)))
    if callable(signal):
        out = None
        try:        # vectorised callables first: one call on the whole grid
            out = np.asarray(signal(T), dtype=float)
        except Exception:       # noqa: BLE001 - try point by point below
            out = None
        if out is None or out.shape != (size, len(T)):
            first = np.asarray(signal(float(T[0])), dtype=float)
            if first.shape != (size,):
                raise InputError(
                    f"{name} must give {size} values per time, got "
                    f"{first.tolist()} at t = {T[0]:g} s")
            out = np.array([signal(float(t)) for t in T], dtype=float).T
    else:
        out = np.asarray(signal, dtype=float)
        if out.shape == (size,):
            out = np.repeat(out[:, None], len(T), axis=1)
    if out.shape != (size, len(T)):
        raise InputError(f"{name} must give {size} values per time, got an "
                         f"array of shape {out.shape}")
    if not np.all(np.isfinite(out)):
        k = int(np.argwhere(~np.isfinite(out))[0][1])
        raise InputError(f"{name} is not finite at t = {T[k]:g} s: "
                         f"{out[:, k].tolist()}")
    return out


def loop_inputs(T: np.ndarray, command, disturbance, breakpoints=(),
                resolve_jumps: bool = True):
    """The loop's input samples, as :func:`simulate` passes them.

    Returns
    -------
    (T_in, U, jumps)
        Sample times (the grid ``T``, plus ``jump -+ JUMP_EPS`` around each
        resolved jump), the inputs ``yr_V, yr_h, d1..d6`` on them (8 x
        len(T_in)), and the jump times (breakpoints + ``JUMP_SHIFT`` inside
        the horizon; empty unless ``resolve_jumps``).
    """
    T_in, jumps = T, []
    if resolve_jumps:
        jumps = sorted(float(b) + JUMP_SHIFT for b in breakpoints
                       if 0.0 < float(b) + JUMP_SHIFT < T[-1])
        if jumps:
            T_in = np.union1d(T, np.concatenate(
                [np.array(jumps) - JUMP_EPS, np.array(jumps) + JUMP_EPS]))
    shifted = disturbance
    if jumps and callable(disturbance):
        def shifted(t, d=disturbance):
            return d(np.asarray(t) - JUMP_SHIFT)
    U = np.vstack([sample_signal(command, T_in, 2, "command"),
                   sample_signal(shifted, T_in, 6, "disturbance")])
    return T_in, U, jumps


def stage_times(T: np.ndarray, dt: float) -> np.ndarray:
    """Where the sampled-data simulator samples the disturbance: at the
    start (+1e-9 dt), middle and end (-1e-9 dt) of each step of the grid
    T, so that a jump on the grid is taken from the side of the step
    (3 (len(T) - 1) times, in step order)."""
    n = len(T) - 1
    eps = 1e-9 * dt
    stage_t = np.empty(3 * n)
    stage_t[0::3] = T[:-1] + eps
    stage_t[1::3] = 0.5 * (T[:-1] + T[1:])
    stage_t[2::3] = T[1:] - eps
    return stage_t


def check_on_grid(breakpoints, dt: float) -> None:
    """Refuse a disturbance jump off the plant's step grid (the
    sampled-data simulator resolves jumps only at step boundaries)."""
    for b in breakpoints:
        k = round(float(b) / dt)
        if abs(k * dt - float(b)) > 1e-9 * max(1.0, abs(float(b))):
            raise InputError(f"disturbance jump at t = {b:g} s is not on the "
                             f"plant's step grid (dt = {dt:g} s); the "
                             "sampled-data simulator resolves jumps only "
                             "at step boundaries")


def plant_state_index(labels, name: str) -> int | None:
    """Index of the loop state holding the plant's ``name`` (not estimates)."""
    return next((k for k, lb in enumerate(labels)
                 if "xbar_hat_" not in lb and plant_state_of(lb) == name), None)


def initial_state(loop, x_plant, u_trim=None) -> np.ndarray:
    """Initial state of a loop (or of one part of a sampled loop).

    By state name: the plant at ``x_plant`` and observers per Remark 3
    (:func:`ahvctl.blocks.observer.remark3_initial_state`); with
    ``u_trim``, states named ``<block>_delta_e`` / ``<block>_beta_c`` (an
    actuator's position, a held or delayed command; their other states at
    zero) at the trim input; then every block that declared its start
    (:func:`ahvctl.tools.declarations.declare_start`) as it declared.
    """
    labels = list(loop.state_labels)
    X0 = remark3_initial_state(x_plant, labels)
    if u_trim is not None:
        for k, label in enumerate(labels):
            if "xbar_hat_" in label:
                continue
            if label.endswith("_delta_e"):
                X0[k] = u_trim[0]
            elif label.endswith("_beta_c"):
                X0[k] = u_trim[1]
    k = 0
    for block in getattr(loop, "syslist", ()):
        start = start_of(block)
        if start is not None:
            X0[k:k + block.nstates] = start(x_plant, u_trim)
        k += block.nstates
    return X0


#: RK4 is stable on s' = -s / tau for dt / tau below this (the real-axis
#: end of its stability region).
RK4_REAL_STABILITY = 2.785


def check_step(spec, dt: float) -> None:
    """Refuse a step with which RK4 cannot integrate a block of the spec:
    a sensor lag faster than the step (the integration would diverge).

    Raises
    ------
    LoopSpecError
        Naming the lag's time constant and the largest step that works.
    """
    lag = getattr(spec, "sensor_lag", None)
    if lag is None:
        return
    tau = min(lag._taus.values())
    if dt > RK4_REAL_STABILITY * tau:
        raise LoopSpecError(
            f"the sensor lag's time constant {tau:g} s is too short for the "
            f"RK4 step dt = {dt:g} s (RK4 is unstable on it for dt > "
            f"{RK4_REAL_STABILITY:g} tau): use dt <= "
            f"{RK4_REAL_STABILITY * tau:.3g} s, or a slower lag")


def rk4_switches(state_labels, jumps=()) -> list:
    """Switching functions for :class:`ahvctl.tools.solvers.RK4`: the
    thrust-branch switch of the plant's beta (if the loop has one), then
    ``t - t_j`` for each disturbance jump."""
    k = plant_state_index(state_labels, "beta")
    return ([] if k is None else [lambda t, y, k=k: thrust_switch(y[k])]) + [
        lambda t, y, tj=tj: t - tj for tj in jumps]


def loop_events(loop, t_final: float):
    """The time events the blocks of ``loop`` declared
    (:func:`ahvctl.tools.declarations.declare_events`) inside a run of
    ``t_final`` seconds.

    Returns
    -------
    (switches, resets)
        The switch times in ``(0, t_final)``, sorted, each once; the
        resets ``(t, block index, state slice, reset)`` with t in
        ``[0, t_final)``, in time order (at one time: in block order, then
        as declared).
    """
    switches, resets = set(), []
    k = 0
    for i, block in enumerate(getattr(loop, "syslist", ())):
        ev = events_of(block)
        switches.update(t for t in ev.switches if 0.0 < t < t_final)
        resets += [(t, i, slice(k, k + block.nstates), fn)
                   for t, fn in ev.resets if 0.0 <= t < t_final]
        k += block.nstates
    return sorted(switches), sorted(resets, key=lambda r: r[0])


def switch_times(jumps, loop, t_final: float) -> list:
    """The times of the RK4 switches ``t - t_j`` of a run: the disturbance
    jumps, then the switch times the loop's blocks declared."""
    return list(jumps) + loop_events(loop, t_final)[0]


def input_at(T_in, U, t):
    """python-control's interpolation of the input samples at t (as the
    ``ufun`` of ``ct.input_output_response``)."""
    idx = np.clip(np.searchsorted(T_in, t, side="left"), 1, len(T_in) - 1)
    f = (t - T_in[idx - 1]) / (T_in[idx] - T_in[idx - 1])
    return U[..., idx - 1] * (1. - f) + U[..., idx] * f


def rk4_stops(loop, t_final: float, u_at) -> list:
    """The resets of the loop's blocks as :class:`ahvctl.tools.solvers.RK4`
    stops ``(t, reset(t, y) -> y)``; ``u_at(t)``: the loop's external
    inputs at t."""
    def stop_for(i, xs, fn):
        def stop(t, y):
            y = np.array(y, dtype=float)
            y[xs] = fn(t, y[xs], block_inputs(loop, t, y, u_at(t), i))
            return y
        return stop
    return [(t, stop_for(i, xs, fn))
            for t, i, xs, fn in loop_events(loop, t_final)[1]]


#: The outputs every engine returns first, in this order.
HEAD_OUTPUTS = STATE_NAMES + INPUT_NAMES + W_HAT + COMMANDED


def output_order(rows: dict, n: int, exclude=()) -> tuple[list, np.ndarray]:
    """Outputs of a run in the order every engine returns them.

    Parameters
    ----------
    rows : dict of str -> ndarray (n,)
        The loop's outputs by name (further outputs in this order).
    n : int
        Length of the time grid.
    exclude : iterable of str
        Names left out of the further outputs.

    Returns
    -------
    (labels, array)
        :data:`HEAD_OUTPUTS` (``w_hat1..6`` zero for a loop without
        observer; ``delta_e_cmd, beta_c_cmd`` equal to ``delta_e, beta_c``
        without actuators), then the loop's further outputs.
    """
    head = list(HEAD_OUTPUTS)
    skip = set(head) | set(exclude)
    extra = [k for k in rows if k not in skip]
    alias = dict(zip(COMMANDED, INPUT_NAMES))
    zero = np.zeros(n)
    out = [rows[k] if k in rows else rows.get(alias.get(k), zero)
           for k in head + extra]
    return head + extra, np.vstack(out)


def with_estimates(resp: ct.TimeResponseData, loop) -> ct.TimeResponseData:
    """A response of ``loop`` with its outputs in :func:`output_order`."""
    rows = {k: resp.outputs[i] for i, k in enumerate(resp.output_labels)}
    labels, Y = output_order(rows, len(resp.time))
    return ct.TimeResponseData(
        resp.time, Y, resp.states, resp.inputs,
        output_labels=labels, state_labels=resp.state_labels,
        input_labels=list(resp.input_labels), sysname=loop.name,
        title=f"ahvctl simulation of {loop.name}", return_x=True)
