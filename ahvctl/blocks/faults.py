"""Faults in flight: a surface, the engine or a sensor that fails.

A fault changes what the vehicle receives or what the controller reads,
from a given time on; the controller and the observer are not told (no
fault detection is modelled): they see a fault only through its effect on
the measured state.  That is what a disturbance observer is for, and the
study :mod:`ahvctl.studies.faults` measures which faults it absorbs.

Kinds (:data:`FAULT_KINDS`), each from its time ``t`` on:

* ``elevator-loss``: the surface produces ``k delta_e`` (effectiveness
  ``value = k`` in [0, 1]; optionally ramped);
* ``elevator-stuck``: the surface stays where it was at ``t`` (``value``
  None), or at the angle ``value`` [rad], whatever the command;
* ``elevator-bias``: a constant offset ``value`` [rad] on the surface
  (optionally ramped);
* ``throttle-loss``: the engine receives ``k beta_c`` (``value = k`` in
  [0, 1]; optionally ramped);
* ``throttle-stuck``: beta_c frozen at its value at ``t`` (or at
  ``value``);
* ``sensor-bias``: an offset ``value`` (the state's unit) on the reading
  of ``state`` (optionally ramped);
* ``sensor-drift``: an offset growing at ``value`` per second on
  ``state``;
* ``sensor-freeze``: the reading of ``state`` holds its value at ``t`` (a
  dropped-out sensor).

Where they act.  Surface and engine faults sit between what the loop
knows and the plant: the controller's output (with actuators, the
actuators' output) is what the observer reads as the "actual" input; the
plant receives the faulted ``delta_e_eff, beta_c_eff``.  Sensor faults act
on the reading last, after the sensor block and the sensor lag: what the
controller and the observer read.

The blocks and their signals::

    # --------------------------------------------------------------------------
    # Block ``actuator_faults``  (ct.NonlinearIOSystem, continuous time, one
    #                             state per stuck surface or engine)
    #
    #   states   hold<i> [rad or -]: the value fault i holds (set at its time)
    #   inputs   delta_e [rad], beta_c [-]: what the surface and engine would
    #            produce without the faults
    #   outputs  delta_e_eff [rad], beta_c_eff [-]: what the vehicle receives
    #   params   none (the faults are the block's own)
    # --------------------------------------------------------------------------
    # Block ``sensor_faults``  (ct.NonlinearIOSystem, continuous time, one
    #                           state per frozen sensor)
    #
    #   states   hold<i> [the state's unit]: the reading fault i holds
    #   inputs   the readings V ... beta_dot before the faults (the true state,
    #            or the sensor block's / the sensor lag's outputs)
    #   outputs  V_meas, ..., beta_dot_meas: what the controller reads
    #   params   none
    # --------------------------------------------------------------------------

Timing.  A fault that jumps (a step of loss or bias, a surface stuck at a
given angle) takes effect :data:`~ahvctl.constants.JUMP_SHIFT` = 1e-5 s
after its time, as a disturbance jump does: off the output grid, and the
RK4 steps are split around it (its onset is a switch time the block
declares).  A ramp or a drift starts at ``t`` itself (it is continuous
there).  A hold (stuck where it was, frozen) keeps the value its signal
has at ``t``: the block declares a reset at ``t``
(:func:`ahvctl.tools.declarations.declare_events`), at which the engines
end an RK4 step and set the hold state; the signal is continuous there.
With several faults on one signal they act in the order given (a hold
keeps the value the faults before it leave).

The profile of every kind is one kernel (:func:`fault_value_k`, below the
``kernels`` marker), which the blocks here call as plain Python and the
batch engine compiles into its fused loop: the same arithmetic in both.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import control as ct
import numpy as np

from ..constants import INPUT_NAMES, JUMP_SHIFT, STATE_NAMES, STATE_UNITS
from ..errors import ChoiceError, InputError, check_choice
from ..tools.declarations import declare_events, declare_feedthrough, \
    declare_start
from .actuators import MEASURED

__all__ = ["Fault", "FAULT_KINDS", "FAULT_SYNTAX", "EFFECTIVE",
           "actuator_fault_system", "sensor_fault_system", "fault_table",
           "fault_times", "fault_value_k", "FAULT_COLUMNS"]

#: The plant's inputs with surface or engine faults (the fault block's
#: outputs).
EFFECTIVE = ("delta_e_eff", "beta_c_eff")


@dataclass(frozen=True)
class _Kind:
    target: str             # 'elevator', 'throttle' or 'sensor'
    code: int               # the kernel's code (K_*, below)
    value: str              # 'required', 'optional' (None: hold) or 'none'
    ramp: bool              # may be ramped
    meaning: str


#: The fault kinds: what each does (see the module docstring).
FAULT_KINDS = {
    "elevator-loss": _Kind("elevator", 0, "required", True,
                           "effectiveness k in [0, 1]"),
    "elevator-stuck": _Kind("elevator", 1, "optional", False,
                            "stuck where it was, or at an angle [rad]"),
    "elevator-bias": _Kind("elevator", 3, "required", True,
                           "offset [rad]"),
    "throttle-loss": _Kind("throttle", 0, "required", True,
                           "effectiveness k in [0, 1]"),
    "throttle-stuck": _Kind("throttle", 1, "optional", False,
                            "stuck where it was, or at a value"),
    "sensor-bias": _Kind("sensor", 3, "required", True,
                         "offset in the state's unit"),
    "sensor-drift": _Kind("sensor", 4, "required", False,
                          "offset growing per second"),
    "sensor-freeze": _Kind("sensor", 2, "none", False,
                           "reading held at its value at t"),
}
#: The text form of a fault (``Fault.parse``, the CLI's ``--fault``).
FAULT_SYNTAX = ("KIND[:VALUE][@T[+RAMP]], sensor faults KIND:STATE[=VALUE]"
                "[@T[+RAMP]] (e.g. elevator-loss:0.5@60, elevator-stuck@60, "
                "sensor-bias:alpha=0.01@60+5, sensor-freeze:h@60)")


def _number(what: str, value) -> float:
    if isinstance(value, bool) or not isinstance(
            value, (int, float, np.integer, np.floating)):
        raise InputError(f"Fault {what} must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise InputError(f"Fault {what} must be finite, got {value!r}")
    return value


@dataclass(frozen=True)
class Fault:
    """A fault from time ``t`` on (kinds in :data:`FAULT_KINDS`).

    Parameters
    ----------
    kind : str
        One of :data:`FAULT_KINDS`.
    value : float, optional
        Effectiveness k in [0, 1] (``*-loss``); offset (``elevator-bias``
        [rad], ``sensor-bias`` [the state's unit]); rate of the offset per
        second (``sensor-drift``); the angle or value a stuck surface or
        engine holds (``*-stuck``; None: where it was at ``t``); none for
        ``sensor-freeze``.
    t : float
        Time of the fault [s], >= 0 (default 0).
    state : str, optional
        The measured state of a sensor fault (one of STATE_NAMES).
    ramp : float
        Duration [s] over which a loss or bias grows from nothing to its
        full value (default 0: a step).

    Raises
    ------
    ValueError
        An unknown kind or state, a missing or misplaced value, state or
        ramp, a value out of range, a time or ramp that is negative or not
        finite.

    See Also
    --------
    ahvctl.FAULT_KINDS : The kinds, with what their value means.
    ahvctl.LoopSpec : ``faults=`` of a loop.
    ahvctl.simulate : Runs a loop with faults (``faults=[...]``).

    Examples
    --------
    Half the elevator's effectiveness from t = 1 s; the text form is the
    one of ``--fault`` on the command line:

    >>> import ahvctl
    >>> f = ahvctl.Fault("elevator-loss", 0.5, t=1.0)
    >>> f.label()
    'elevator-loss:0.5@1'
    >>> ahvctl.Fault.parse("sensor-bias:alpha=0.01@60")
    Fault(kind='sensor-bias', value=0.01, t=60.0, state='alpha', ramp=0.0)

    In a run the loop also outputs what the plant receives:

    >>> resp = ahvctl.simulate("ndobc", t_final=2.0, faults=[f])
    >>> de, de_eff = resp.outputs["delta_e"][-1], resp.outputs["delta_e_eff"][-1]
    >>> print(f"{de_eff / de:.2f}")
    0.50
    """

    kind: str
    value: float | None = None
    t: float = 0.0
    state: str | None = None
    ramp: float = 0.0

    def __post_init__(self):
        check_choice("fault kind", self.kind, tuple(FAULT_KINDS))
        spec = FAULT_KINDS[self.kind]
        t = _number("time t", self.t)
        if t < 0:
            raise InputError(f"Fault time t must be >= 0 s, got {t:g}")
        object.__setattr__(self, "t", t)
        ramp = _number("ramp", self.ramp)
        if ramp < 0:
            raise InputError(f"Fault ramp must be >= 0 s, got {ramp:g}")
        if ramp and not spec.ramp:
            raise InputError(f"a {self.kind} fault cannot be ramped (ramps: "
                             + ", ".join(k for k, s in FAULT_KINDS.items()
                                         if s.ramp) + ")")
        object.__setattr__(self, "ramp", ramp)
        if spec.target == "sensor":
            if self.state is None:
                raise InputError(f"a {self.kind} fault needs state= (one of "
                                 f"{', '.join(STATE_NAMES)})")
            check_choice("fault state", self.state, STATE_NAMES)
        elif self.state is not None:
            raise InputError(f"a {self.kind} fault acts on the "
                             f"{spec.target}, not on a state: drop "
                             f"state={self.state!r}")
        v = self.value
        if spec.value == "none":
            if v is not None:
                raise InputError(f"a {self.kind} fault takes no value "
                                 f"(got {v!r})")
        elif v is None:
            if spec.value == "required":
                raise InputError(f"a {self.kind} fault needs a value "
                                 f"({spec.meaning})")
        else:
            v = _number("value", v)
            if spec.code == 0 and not 0.0 <= v <= 1.0:
                raise InputError(f"{self.kind}: the effectiveness k = {v:g} "
                                 "must lie in [0, 1]")
            object.__setattr__(self, "value", v)

    # -- derived facts ---------------------------------------------------
    @property
    def target(self) -> str:
        """``'elevator'``, ``'throttle'`` or ``'sensor'``."""
        return FAULT_KINDS[self.kind].target

    @property
    def holds(self) -> bool:
        """Whether the fault holds its signal's value at ``t`` (a state of
        its block, set by a reset)."""
        return _code(self) == K_HOLD

    @property
    def onset(self) -> float:
        """The time from which the fault acts [s]: ``t`` for holds, ramps
        and drifts, ``t + JUMP_SHIFT`` for a fault that jumps."""
        jumps = _code(self) in (K_LOSS, K_SET, K_BIAS) and not self.ramp
        return self.t + JUMP_SHIFT if jumps else self.t

    @property
    def jumps(self) -> bool:
        """Whether the signal jumps at the onset (an RK4 switch there)."""
        return self.onset != self.t

    def label(self) -> str:
        """The fault in its text form (:meth:`parse` reads it back to an
        equal fault: numbers are written with every digit they need)."""
        head = self.kind
        if self.state is not None:
            head += f":{self.state}"
            if self.value is not None:
                head += f"={_text(self.value)}"
        elif self.value is not None:
            head += f":{_text(self.value)}"
        tail = f"@{_text(self.t)}" + (f"+{_text(self.ramp)}" if self.ramp
                                      else "")
        return head + tail

    @classmethod
    def parse(cls, text: str) -> Fault:
        """A fault from its text form (:data:`FAULT_SYNTAX`).

        Raises
        ------
        ValueError
            One line naming the syntax and the valid kinds.
        """
        if not isinstance(text, str):
            raise InputError(f"a fault is written {FAULT_SYNTAX}; got "
                             f"{text!r}")
        m = re.fullmatch(r"\s*([a-z-]+)(?::([^@]*))?(?:@(" + _NUMBER + r")"
                         r"(?:\+(.*))?)?\s*", text)
        kinds = ", ".join(FAULT_KINDS)
        if m is None or m.group(1) not in FAULT_KINDS:
            raise ChoiceError(f"bad fault {text!r}: write {FAULT_SYNTAX}; "
                              f"kinds: {kinds}", "fault kind",
                              m.group(1) if m else text, tuple(FAULT_KINDS))
        kind, arg, t, ramp = m.groups()
        try:
            state = value = None
            if FAULT_KINDS[kind].target == "sensor" and arg is not None:
                state, _, val = arg.partition("=")
                value = float(val) if val else None
            elif arg is not None and arg != "":
                value = float(arg)
            return cls(kind, value, t=float(t) if t else 0.0,
                       state=state or None,
                       ramp=float(ramp) if ramp else 0.0)
        except ValueError as exc:
            raise InputError(f"bad fault {text!r} ({exc}): write "
                             f"{FAULT_SYNTAX}; kinds: {kinds}") from None


#: A number in a fault's text form (its exponent's sign is not a ramp).
_NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?|[^+]*"


def _text(value: float) -> str:
    """A number as short as it reads back exactly."""
    short = f"{value:g}"
    return short if float(short) == value else repr(float(value))


def _code(fault: Fault) -> int:
    spec = FAULT_KINDS[fault.kind]
    if spec.code == K_SET and fault.value is None:
        return K_HOLD
    return spec.code


def _target_code(fault: Fault) -> int:
    if fault.target == "elevator":
        return 0
    if fault.target == "throttle":
        return 1
    return 2 + STATE_NAMES.index(fault.state)


#: Columns of a fault table (:func:`fault_table`).
FAULT_COLUMNS = ("target", "code", "value", "onset", "ramp", "hold")


def fault_table(faults, hold_at=None) -> np.ndarray:
    """The faults as the kernel reads them: one row per fault, columns
    :data:`FAULT_COLUMNS` (target: 0 elevator, 1 throttle, 2 + j the
    reading of state j; code: K_*; hold: the index of its hold state in
    the state vector the kernel is given, ``hold_at[i]`` for fault i, or
    -1)."""
    rows = []
    for i, f in enumerate(faults):
        hold = -1 if hold_at is None else hold_at.get(i, -1)
        rows.append((_target_code(f), _code(f),
                     0.0 if f.value is None else f.value, f.onset, f.ramp,
                     hold))
    return np.array(rows, dtype=float).reshape(len(rows), len(FAULT_COLUMNS))


def fault_times(faults, t_final: float):
    """``(switches, stops)``: the onsets inside ``(0, t_final)`` of the
    faults that jump (RK4 switch times) and the times in ``[0, t_final)``
    of the holds (where a step ends and the hold is set), each sorted."""
    switches = sorted({f.onset for f in faults
                       if f.jumps and 0.0 < f.onset < t_final})
    stops = sorted({f.t for f in faults if f.holds and f.t < t_final})
    return switches, stops


def _fault_block(faults, targets, inputs, outputs, name, start):
    """A fault block for ``faults`` (those of ``targets``), banner above."""
    mine = [f for f in faults if _target_code(f) in targets]
    holds = {i: k for k, i in enumerate(i for i, f in enumerate(mine)
                                        if f.holds)}
    table = fault_table(mine, holds)
    n = len(mine)
    index = {tc: j for j, tc in enumerate(targets)}

    def update(t, x, u, params):
        return np.zeros(len(holds))

    def output(t, x, u, params):
        return np.array([fault_value_k(t, float(u[j]), tc, table, x, n)
                         for tc, j in index.items()])

    block = ct.nlsys(update if holds else None, output, name=name,
                     states=[f"hold{k}" for k in range(len(holds))]
                     if holds else None,
                     inputs=list(inputs), outputs=list(outputs))
    declare_feedthrough(block, np.eye(len(outputs), len(inputs),
                                      dtype=bool))
    if holds:
        def reset_for(i, k, tc):
            def reset(t, x, u):
                x = np.array(x, dtype=float)
                x[k] = fault_value_k(t, float(u[index[tc]]), tc, table, x, i)
                return x
            reset.hold = k          # which hold state it sets
            return reset
        declare_events(
            block, switches=[f.onset for f in mine if f.jumps],
            resets=[(mine[i].t, reset_for(i, k, _target_code(mine[i])))
                    for i, k in holds.items()])

        def first(x_plant, u_trim):
            return np.array([start(x_plant, u_trim)[index[_target_code(
                mine[i])]] for i in holds])
        declare_start(block, first)
    else:
        declare_events(block, switches=[f.onset for f in mine if f.jumps])
    block.faults = tuple(mine)
    return block


def actuator_fault_system(faults, name: str = "actuator_faults"
                          ) -> ct.NonlinearIOSystem:
    """The block of the surface and engine faults in ``faults`` (banner in
    the module docstring); hold states start at the trim input."""
    return _fault_block(faults, (0, 1), INPUT_NAMES, EFFECTIVE, name,
                        lambda x_plant, u_trim: np.asarray(u_trim, float))


def sensor_fault_system(faults, inputs=STATE_NAMES,
                        name: str = "sensor_faults") -> ct.NonlinearIOSystem:
    """The block of the sensor faults in ``faults``: inputs the readings
    before them (named ``inputs``), outputs ``V_meas ...``; hold states
    start at the plant's initial state."""
    return _fault_block(faults, tuple(range(2, 2 + len(STATE_NAMES))),
                        inputs, MEASURED, name,
                        lambda x_plant, u_trim: np.asarray(x_plant, float))


def units(fault: Fault) -> str:
    """The unit of a fault's value."""
    if fault.kind.endswith("-loss"):
        return "-"
    if fault.target == "elevator":
        return "rad"
    if fault.target == "throttle":
        return "-"
    unit = STATE_UNITS[fault.state]
    return f"{unit}/s" if fault.kind == "sensor-drift" else unit


def _jit(f):            # in the generated module: numba.njit and its forms
    return f


_jit_inline = _jit_noref = _jit


# --- kernels ---
# The fault profiles (from ahvctl/blocks/faults.py).
# Kernel codes of a fault table's ``code`` column.
K_LOSS, K_SET, K_HOLD, K_BIAS, K_DRIFT = 0, 1, 2, 3, 4


@_jit_inline
def fault_value_k(t, v, target, table, x, upto):
    """Signal ``v`` of ``target`` after faults 0 .. upto-1 of ``table``
    (:data:`FAULT_COLUMNS`) at time t; ``x``: the states the hold column
    indexes.  A fault acts for t > its onset."""
    for i in range(upto):
        if table[i, 0] != target:
            continue
        t_on = table[i, 3]
        if not t > t_on:
            continue
        code = table[i, 1]
        value = table[i, 2]
        if code == K_HOLD:
            v = x[int(table[i, 5])]
        elif code == K_SET:
            v = value
        elif code == K_DRIFT:
            v = v + value * (t - t_on)
        else:
            ramp = table[i, 4]
            full = ramp <= 0.0 or t >= t_on + ramp
            s = 1.0 if full else (t - t_on) / ramp
            if code == K_LOSS:
                v = v * (value if full else 1.0 + (value - 1.0) * s)
            else:
                v = v + (value if full else value * s)
    return v
