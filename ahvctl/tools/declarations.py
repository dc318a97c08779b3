"""What a block declares about itself for the loops that use it.

* which outputs depend directly on which inputs (:func:`declare_feedthrough`,
  read by :func:`feedthrough`): a scheduler orders the blocks by it;
* how its states start (:func:`declare_start`, read by :func:`start_of`):
  a run's initial state is assembled from it;
* where in time it changes abruptly (:func:`declare_events`, read by
  :func:`events_of`): times at which its output jumps (the RK4 steps are
  split there) and resets of its states at given times (an RK4 step ends
  there and the state is set).

A block declares them where it is built; loop builders and engines read
them.  The declarations live here, below both, so that a block knows
nothing of the loops it is used in.
"""

from __future__ import annotations

from dataclasses import dataclass

import control as ct
import numpy as np

__all__ = ["declare_feedthrough", "feedthrough", "block_feedthrough",
           "FEEDTHROUGH_ATTRIBUTE", "declare_start", "start_of",
           "START_ATTRIBUTE", "declare_events", "events_of", "Events",
           "EVENTS_ATTRIBUTE"]

#: Attribute that :func:`declare_feedthrough` sets on a block.
FEEDTHROUGH_ATTRIBUTE = "ahvctl_feedthrough"
#: Attribute that :func:`declare_start` sets on a block.
START_ATTRIBUTE = "ahvctl_start"
#: Attribute that :func:`declare_events` sets on a block.
EVENTS_ATTRIBUTE = "ahvctl_events"


@dataclass(frozen=True)
class Events:
    """What a block declared about its time events (:func:`declare_events`).

    Attributes
    ----------
    switches : tuple of float
        Times [s] at which an output jumps.
    resets : tuple of (float, callable)
        ``(t, reset)``: at time t the block's state becomes
        ``reset(t, x, u)`` (its state and inputs at t).
    """

    switches: tuple = ()
    resets: tuple = ()


def declare_events(sys, switches=(), resets=()):
    """Declare a block's time events.

    Parameters
    ----------
    sys : control.InputOutputSystem
        The block (modified in place and returned).
    switches : sequence of float
        Times [s] at which the block's output jumps (as a disturbance
        input that jumps): an engine splits its steps there.
    resets : sequence of (float, callable)
        ``(t, reset)``: at time ``t`` the block's state is set to
        ``reset(t, x, u) -> array (nstates,)`` from its state ``x`` and
        inputs ``u`` at t; an engine ends a step exactly at t and applies
        it (at the start of a run for ``t`` at the start).  The block's
        output must be continuous at t.
    """
    setattr(sys, EVENTS_ATTRIBUTE, Events(
        tuple(float(t) for t in switches),
        tuple((float(t), fn) for t, fn in resets)))
    return sys


def events_of(sys) -> Events:
    """The events a block declared (none by default)."""
    return getattr(sys, EVENTS_ATTRIBUTE, None) or Events()


def declare_start(sys, start):
    """Declare how a block's states start.

    Parameters
    ----------
    sys : control.InputOutputSystem
        The block (modified in place and returned).
    start : callable
        ``start(x_plant, u_trim) -> array (nstates,)``: the block's initial
        state for a run whose plant starts at ``x_plant`` with the trim
        input ``u_trim``.
    """
    setattr(sys, START_ATTRIBUTE, start)
    return sys


def start_of(sys):
    """The start function a block declared, or None."""
    return getattr(sys, START_ATTRIBUTE, None)


def declare_feedthrough(sys, direct) -> ct.InputOutputSystem:
    """Declare which outputs of a block depend directly on which inputs.

    Parameters
    ----------
    sys : control.InputOutputSystem
        The block (modified in place and returned).
    direct : bool or array_like of bool, shape (noutputs, ninputs)
        ``True`` where output i may depend on input j at the same instant
        (not only through the state).  ``False``: every output is a
        function of the state (and time) alone, e.g. an actuator whose
        output is its position.

    Returns
    -------
    control.InputOutputSystem
        ``sys``.

    Notes
    -----
    A wrong declaration gives wrong results: a block declared ``False``
    whose output does read its inputs is evaluated before they are known.
    Declare only what the output function guarantees.
    """
    matrix = np.array(np.broadcast_to(np.asarray(direct, dtype=bool),
                                      (sys.noutputs, sys.ninputs)))
    setattr(sys, FEEDTHROUGH_ATTRIBUTE, matrix)
    return sys


def feedthrough(sys) -> np.ndarray | None:
    """Direct-feedthrough pattern of a block, from facts.

    Returns
    -------
    ndarray of bool, shape (noutputs, ninputs), or None
        ``True`` where output i may depend on input j directly.  ``None``
        when nothing is known (a foreign ``nlsys`` with an output
        function): callers must assume every output depends on every input.
    """
    declared = getattr(sys, FEEDTHROUGH_ATTRIBUTE, None)
    if declared is not None:
        return declared
    if isinstance(sys, ct.StateSpace):
        return np.asarray(sys.D) != 0
    if isinstance(sys, ct.InterconnectedSystem):
        return _interconnect_feedthrough(sys)
    if isinstance(sys, ct.NonlinearIOSystem) and sys.outfcn is None:
        return np.zeros((sys.noutputs, sys.ninputs), dtype=bool)
    return None


def block_feedthrough(sys) -> np.ndarray:
    """:func:`feedthrough`, every output on every input where unknown."""
    ft = feedthrough(sys)
    return (np.ones((sys.noutputs, sys.ninputs), dtype=bool) if ft is None
            else ft)


def _interconnect_feedthrough(sys: ct.InterconnectedSystem) -> np.ndarray:
    """Outputs of an interconnect reachable from its inputs without a state."""
    conn = sys.connect_map != 0
    inp = sys.input_map != 0
    ny = conn.shape[1]
    blocks = np.zeros((ny, conn.shape[0]), dtype=bool)     # y <- ulist
    yi = ui = 0
    for block in sys.syslist:
        blocks[yi:yi + block.noutputs, ui:ui + block.ninputs] = \
            block_feedthrough(block)
        yi, ui = yi + block.noutputs, ui + block.ninputs
    reach_y = np.zeros((ny, inp.shape[1]), dtype=bool)     # y <- external u
    for _ in range(ny + 1):     # boolean closure: settles in <= ny passes
        reach_u = (conn.astype(int) @ reach_y + inp) > 0
        new = (blocks.astype(int) @ reach_u) > 0
        if np.array_equal(new, reach_y):
            break
        reach_y = new
    out = sys.output_map != 0
    return ((out[:, :ny].astype(int) @ reach_y
             + out[:, ny:].astype(int) @ reach_u) > 0)
