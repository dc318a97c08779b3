"""An interconnected system that evaluates each block once per call.

``ct.InterconnectedSystem`` finds its internal signals by iteration: each
right-hand-side call evaluates every block's output with the internal inputs
at zero, then again until no signal changes (three passes for the Fig. 1
loop, so the controller runs three times, once on a meaningless all-zero
state).  :func:`scheduled` returns the same system -- same blocks, maps,
signal names and parameters -- whose internal signals are found by an
evaluation order worked out once:

1. blocks whose outputs are their states (an ``nlsys`` with
   ``outfcn=None``) need no evaluation: their outputs are slices of the
   state;
2. the other blocks with outputs are evaluated once each, in an order in
   which every input that an output depends on *directly* is already known
   (a topological order of the direct-feedthrough graph);
3. the dynamic blocks' right sides are evaluated with the inputs so found.

Direct feedthrough is decided from facts, per block (:func:`feedthrough`):
``D != 0`` of a ``ct.StateSpace``, per channel; none for an ``nlsys``
without output function; a declaration (:func:`declare_feedthrough`), which
ahvctl's own blocks carry; the closure of the inner graph for a nested
interconnect.  A foreign ``nlsys`` with an output function is assumed to
depend on all its inputs.  If no order exists under these facts (a cycle
through blocks that may be direct feedthrough: a true algebraic loop, or
one that a declaration would resolve), the system falls back to
python-control's own iteration, with one ``ScheduleFallbackWarning`` when it
is built: python-control then solves, or reports, the loop as it always
does.  No false algebraic loop is ever raised.

The arithmetic of every block and of the connection maps is python-control's
(plain one-to-one wiring is gathered by index, which gives the same values
as the matrix product; other rows use the same two products
``connect_map @ y + input_map @ u``), so trajectories agree with
``ct.InterconnectedSystem`` bit for bit (tests/test_interconnect.py).

The schedule is rebuilt when the maps change, by ``set_connect_map``,
``set_input_map``, ``set_output_map`` or in place (checked each time the
parameters are set, i.e. at the start of every ``input_output_response``,
``dynamics`` or ``output`` call).

A linear interconnect (python-control's ``LinearICSystem``, a
``ct.StateSpace``) keeps its type: :func:`scheduled` returns a
:class:`ScheduledLinearInterconnect`, which is both a scheduled interconnect
and python-control's ``LinearICSystem`` -- the same ``A, B, C, D``, the same
printed form, usable wherever a ``ct.StateSpace`` is.

Reliance on python-control internals
------------------------------------
Checked against python-control 0.10.2; ``pyproject.toml`` bounds the
dependency to that range (:data:`PYTHON_CONTROL_RANGE`).
:func:`check_internals` verifies them when a schedule is built, and its
message names the installed version and the checked range;
tests/test_interconnect.py fails if they change:

* ``InterconnectedSystem.syslist``, ``connect_map`` (block inputs x block
  outputs), ``input_map`` (block inputs x system inputs) and
  ``output_map`` (system outputs x [block outputs, block inputs]);
* the private evaluation methods ``_rhs(t, x, u)``, ``_out(t, x, u)`` and
  ``_update_params(params)`` (which sets each block's
  ``_current_params``), and ``_compute_static_io``, whose answer this
  module reproduces;
* ``ct.input_output_response`` calling ``sys._update_params(params)`` once
  and then ``sys._rhs`` / ``sys._out``; and ``InterconnectedSystem``
  holding ``updfcn``/``outfcn`` closures that call ``self._rhs`` /
  ``self._out`` (rebound here to the scheduled system, so that a scheduled
  loop nested in another interconnect is evaluated by its own schedule).

``ahvctl.sim.sampled`` calls the same three methods (``_update_params``
once per run, then ``_rhs`` / ``_out`` at every step) on the scheduled
systems of a sampled loop, where the public ``dynamics`` / ``output`` would
set the parameters again at every call.  Elsewhere ahvctl evaluates systems
through the public ``dynamics`` / ``output``.
"""

from __future__ import annotations

import copy
import warnings

import control as ct
import numpy as np
from packaging.specifiers import SpecifierSet
from packaging.version import Version

from ..errors import ScheduleFallbackWarning, wrong_type
from .declarations import (  # noqa: F401 - re-exported
    FEEDTHROUGH_ATTRIBUTE,
    declare_feedthrough,
    feedthrough,
)
from .declarations import block_feedthrough as _block_feedthrough

__all__ = ["ScheduledInterconnect", "ScheduledLinearInterconnect",
           "scheduled", "block_inputs", "declare_feedthrough", "feedthrough",
           "check_internals", "python_control_checked",
           "FEEDTHROUGH_ATTRIBUTE", "CHECKED_PYTHON_CONTROL",
           "PYTHON_CONTROL_RANGE"]

#: python-control version whose internals this module was checked against.
CHECKED_PYTHON_CONTROL = "0.10.2"
#: The versions ``pyproject.toml`` accepts (``control>=0.10.2,<0.11``): the
#: release line of :data:`CHECKED_PYTHON_CONTROL`.
PYTHON_CONTROL_RANGE = ">=0.10.2,<0.11"

_NLSYS_RHS = ct.NonlinearIOSystem._rhs
_NLSYS_OUT = ct.NonlinearIOSystem._out


def python_control_checked(version: str | None = None) -> bool:
    """Whether a python-control version (default: the installed one) lies
    in :data:`PYTHON_CONTROL_RANGE`, compared as versions (``0.10.10``
    after ``0.10.2``), not as strings."""
    return Version(ct.__version__ if version is None else version) in \
        SpecifierSet(PYTHON_CONTROL_RANGE)


def check_internals(sys: ct.InterconnectedSystem) -> None:
    """Check the python-control internals this module relies on.

    Raises
    ------
    RuntimeError
        Naming what is missing or has changed shape, the installed version
        and the versions this module was checked against
        (:data:`CHECKED_PYTHON_CONTROL`, :data:`PYTHON_CONTROL_RANGE`).
    """
    def fail(what):
        where = ("inside" if python_control_checked() else "outside")
        raise RuntimeError(
            f"python-control {ct.__version__} ({where} the range "
            f"{PYTHON_CONTROL_RANGE} that ahvctl requires): {what}; "
            "ahvctl.tools.interconnect was checked against python-control "
            f"{CHECKED_PYTHON_CONTROL}: use schedule=False (python-control's "
            "own iteration) or update ahvctl")
    for name in ("syslist", "connect_map", "input_map", "output_map"):
        if not hasattr(sys, name):
            fail(f"InterconnectedSystem has no attribute {name!r}")
    for name in ("_rhs", "_out", "_update_params", "_compute_static_io"):
        if not callable(getattr(ct.InterconnectedSystem, name, None)):
            fail(f"InterconnectedSystem has no method {name!r}")
    nu = sum(s.ninputs for s in sys.syslist)
    ny = sum(s.noutputs for s in sys.syslist)
    for name, shape in (("connect_map", (nu, ny)),
                        ("input_map", (nu, sys.ninputs)),
                        ("output_map", (sys.noutputs, ny + nu))):
        if np.shape(getattr(sys, name)) != shape:
            fail(f"{name} has shape {np.shape(getattr(sys, name))}, "
                 f"expected {shape}")
    for block in sys.syslist:
        if not hasattr(block, "_current_params"):
            fail(f"block {block.name!r} has no _current_params")


class ScheduledInterconnect(ct.InterconnectedSystem):
    """``ct.InterconnectedSystem`` with a precomputed evaluation order.

    Build it with :func:`scheduled` from a system returned by
    ``ct.interconnect``.  ``schedule_order`` lists the blocks evaluated
    for outputs, in order; it is ``None`` when the system falls back to
    python-control's iteration.
    """

    schedule_order: list[str] | None

    # --- python-control's map setters: keep the schedule in step --------
    def set_connect_map(self, connect_map):
        super().set_connect_map(connect_map)
        self._build_schedule()

    def set_input_map(self, input_map):
        super().set_input_map(input_map)
        self._build_schedule()

    def set_output_map(self, output_map):
        super().set_output_map(output_map)
        self._build_schedule()

    def _update_params(self, params):
        super()._update_params(params)
        if not self._maps_unchanged():     # maps edited in place
            self._build_schedule()

    def _maps_unchanged(self) -> bool:
        snap = self._snapshot
        return (np.array_equal(snap[0], self.connect_map)
                and np.array_equal(snap[1], self.input_map)
                and np.array_equal(snap[2], self.output_map))

    def _bind(self) -> None:
        """Closures like python-control's, over this system (not a clone's
        original), so an outer interconnect reaches the schedule."""
        def updfcn(t, x, u, params):
            self._update_params(params)
            return self._rhs(t, x, u)

        def outfcn(t, x, u, params):
            self._update_params(params)
            return self._out(t, x, u)
        self.updfcn, self.outfcn = updfcn, outfcn

    # --- the schedule ----------------------------------------------------
    def _build_schedule(self) -> None:
        check_internals(self)
        self._snapshot = (self.connect_map.copy(), self.input_map.copy(),
                          self.output_map.copy())
        blocks = self.syslist
        state_at, input_at, output_at = [], [], []
        xi = ui = yi = 0
        for sys in blocks:
            state_at.append(slice(xi, xi + sys.nstates))
            input_at.append(slice(ui, ui + sys.ninputs))
            output_at.append(slice(yi, yi + sys.noutputs))
            xi, ui, yi = xi + sys.nstates, ui + sys.ninputs, yi + sys.noutputs
        self._ny = yi
        conn, inp = self.connect_map, self.input_map
        is_slice = [_outputs_are_state(sys) for sys in blocks]
        # block k must follow block j if an input of k on which an output
        # of k depends directly is wired to an output of j
        deps = []
        for k, sys in enumerate(blocks):
            direct_in = _block_feedthrough(sys).any(axis=0)
            rows = conn[input_at[k]][direct_in]
            deps.append({j for j in range(len(blocks))
                         if np.any(rows[:, output_at[j]] != 0)})
        order = _topological_order(
            [k for k in range(len(blocks)) if not is_slice[k]
             and blocks[k].noutputs], deps)
        if order is None:
            cycle = [blocks[k].name for k in _on_cycles(deps)]
            warnings.warn(
                f"{self.name}: no evaluation order for the blocks "
                f"{', '.join(cycle)} (outputs that may depend directly on "
                "inputs form a cycle); using python-control's iteration. "
                "If a block's output depends on its state only, declare it "
                "with ahvctl.tools.interconnect.declare_feedthrough(block, False).",
                ScheduleFallbackWarning, stacklevel=3)
            self.schedule_order = None
            return
        self.schedule_order = [blocks[k].name for k in order]
        gather = [_gather(conn[input_at[k]], inp[input_at[k]])
                  for k in range(len(blocks))]
        self._copy_outputs = [(state_at[k], output_at[k], blocks[k].noutputs)
                              for k in range(len(blocks)) if is_slice[k]
                              and blocks[k].noutputs]
        self._static_steps = [(blocks[k], _out_function(blocks[k]),
                               state_at[k], output_at[k], *gather[k])
                              for k in order]
        # the right side needs only the blocks whose outputs reach a
        # dynamic block's inputs (directly or through needed blocks); the
        # others (e.g. a nested loop whose outputs feed nothing) are
        # evaluated for the system's outputs alone
        def read_by(readers):
            return {j for k in readers for j in range(len(blocks))
                    if np.any(conn[input_at[k], output_at[j]] != 0)}
        needed = read_by(k for k, sys in enumerate(blocks) if sys.nstates)
        while not read_by(needed) <= needed:
            needed |= read_by(needed)
        self._rhs_static_steps = [step for k, step in zip(order,
                                                           self._static_steps)
                                  if k in needed]
        self._dynamic_steps = [(sys, _rhs_function(sys), state_at[k],
                                *gather[k])
                               for k, sys in enumerate(blocks)
                               if sys.nstates > 0]

    def _signals(self, t, x, u, steps=None) -> np.ndarray:
        """The signal vector [block outputs, external inputs] (outputs of
        the blocks in ``steps`` only; default all)."""
        # zeros: not-yet-evaluated outputs are read only with gain 0 or by
        # outputs that do not depend on them (python-control's first pass
        # sees zeros there too)
        y = np.zeros(self._ny + self.ninputs)
        y[self._ny:] = u
        for xs, ys, n in self._copy_outputs:
            y[ys] = x[xs][:n]
        for sys, out, xs, ys, select, idx, conn, inp in (
                self._static_steps if steps is None else steps):
            y[ys] = out(sys, t, x[xs], y[idx] if select
                        else conn @ y[:self._ny] + inp @ u)
        return y

    def _rhs(self, t, x, u):
        if self.schedule_order is None:
            return super()._rhs(t, x, u)
        if type(x) is not np.ndarray:
            x = np.array(x, dtype=float, ndmin=1)
        if type(u) is not np.ndarray:
            u = np.array(u, dtype=float, ndmin=1)
        y = self._signals(t, x, u, self._rhs_static_steps)
        xdot = np.zeros(self.nstates)
        for sys, rhs, xs, select, idx, conn, inp in self._dynamic_steps:
            xdot[xs] = rhs(sys, t, x[xs], y[idx] if select
                           else conn @ y[:self._ny] + inp @ u)
        return xdot

    def _out(self, t, x, u):
        if self.schedule_order is None:
            return super()._out(t, x, u)
        x = np.array(x, dtype=float, ndmin=1)
        u = np.array(u, dtype=float, ndmin=1)
        y = self._signals(t, x, u)[:self._ny]
        # python-control's final step: internal inputs, then the output map
        # over [block outputs, block inputs]
        ulist = self.connect_map @ y + np.dot(self.input_map, u)
        return self.output_map @ np.concatenate([y, ulist])


def block_inputs(sys: ct.InterconnectedSystem, t, x, u, block: int
                 ) -> np.ndarray:
    """The inputs of block number ``block`` of an interconnect at (t, x, u)
    -- the values its functions are called with (the same products
    ``connect_map @ y + input_map @ u`` as python-control's
    ``_compute_static_io``; by the schedule for a scheduled system)."""
    x = np.array(x, dtype=float, ndmin=1)
    u = np.array(u, dtype=float, ndmin=1)
    if isinstance(sys, ScheduledInterconnect) and \
            sys.schedule_order is not None:
        y = sys._signals(t, x, u)[:sys._ny]
        ulist = sys.connect_map @ y + np.dot(sys.input_map, u)
    else:
        ulist = sys._compute_static_io(t, x, u)[1]
    lo = sum(b.ninputs for b in sys.syslist[:block])
    return ulist[lo:lo + sys.syslist[block].ninputs]


class ScheduledLinearInterconnect(ScheduledInterconnect, ct.LinearICSystem):
    """A scheduled linear interconnect: still python-control's
    ``LinearICSystem`` (a ``ct.StateSpace`` with the same ``A, B, C, D``,
    printed as python-control prints it), evaluated by schedule in
    ``ct.input_output_response`` (where python-control iterates)."""


def _outputs_are_state(sys) -> bool:
    """Whether a block's outputs are the leading entries of its state."""
    return (type(sys)._out is _NLSYS_OUT and sys.outfcn is None
            and sys.nstates >= sys.noutputs)


def _out_function(sys):
    """``f(sys, t, x, u)`` giving the block's output as ``sys._out`` does."""
    if type(sys)._out is _NLSYS_OUT and sys.outfcn is not None:
        # what NonlinearIOSystem._out evaluates, minus the array wrapper
        return lambda s, t, x, u: s.outfcn(t, x, u, s._current_params)
    return lambda s, t, x, u: s._out(t, x, u)


def _rhs_function(sys):
    """``f(sys, t, x, u)`` giving the block's state derivative."""
    if type(sys)._rhs is _NLSYS_RHS:
        return lambda s, t, x, u: s.updfcn(t, x, u, s._current_params)
    return lambda s, t, x, u: s._rhs(t, x, u)   # e.g. a nested interconnect


def _gather(conn_rows: np.ndarray, inp_rows: np.ndarray):
    """How to form a block's inputs from the signal vector [y, u].

    ``(True, index, None, None)`` when every input is one signal with gain
    1 (plain wiring: ``s[index]`` equals python-control's
    ``connect_map @ y + input_map @ u`` for those rows), else
    ``(False, None, conn_rows, inp_rows)`` for the same two products.
    """
    rows = np.hstack([conn_rows, inp_rows])
    nonzero = rows != 0
    if np.all(nonzero.sum(axis=1) == 1) and np.all(rows[nonzero] == 1):
        return True, np.argmax(nonzero, axis=1), None, None
    return False, None, np.ascontiguousarray(conn_rows), \
        np.ascontiguousarray(inp_rows)


def _topological_order(nodes: list[int], deps: list[set]) -> list[int] | None:
    """Nodes in an order where each follows its dependencies (stable), or
    None if they form a cycle.  Dependencies outside ``nodes`` are known."""
    pending = list(nodes)
    known = set(range(len(deps))) - set(nodes)
    order = []
    while pending:
        ready = [k for k in pending if deps[k] <= known]
        if not ready:
            return None
        for k in ready:
            order.append(k)
            known.add(k)
            pending.remove(k)
    return order


def _on_cycles(deps: list[set]) -> list[int]:
    """Nodes that lie on a dependency cycle (for the message)."""
    def reaches(a, b):
        seen, todo = set(), [a]
        while todo:
            n = todo.pop()
            for m in deps[n]:
                if m == b:
                    return True
                if m not in seen:
                    seen.add(m)
                    todo.append(m)
        return False
    return [k for k in range(len(deps)) if reaches(k, k)]


def scheduled(sys: ct.InterconnectedSystem) -> ScheduledInterconnect:
    """The same interconnected system, evaluated by schedule.

    Parameters
    ----------
    sys : control.InterconnectedSystem
        As returned by ``ct.interconnect`` (or a scheduled one).

    Returns
    -------
    ScheduledInterconnect
        Shares the blocks of ``sys`` and copies its maps; its
        ``ct.input_output_response`` equals that of ``sys``.  It falls
        back to python-control's iteration (with a
        ``ScheduleFallbackWarning``) where no evaluation order can be
        proved.  For a linear interconnect (a ``ct.StateSpace``), a
        :class:`ScheduledLinearInterconnect`: a ``ct.StateSpace`` still.

    Raises
    ------
    ahvctl.errors.InputTypeError
        If ``sys`` is not an interconnected system (a ``TypeError``).
    RuntimeError
        If python-control's internals differ from those this module relies
        on (see :func:`check_internals`).
    """
    if not isinstance(sys, ct.InterconnectedSystem):
        raise wrong_type("sys", sys, "a ct.InterconnectedSystem (from "
                         "ct.interconnect)", function="scheduled")
    fast = copy.copy(sys)
    fast.__class__ = (ScheduledLinearInterconnect
                      if isinstance(sys, ct.StateSpace)
                      else ScheduledInterconnect)
    fast.syslist = list(sys.syslist)
    for name in ("connect_map", "input_map", "output_map"):
        setattr(fast, name, np.array(getattr(sys, name), dtype=float))
    fast._bind()
    fast._build_schedule()
    return fast
