"""An interconnected system that evaluates each block once per call.

``ct.InterconnectedSystem`` finds its internal signals by iteration: each
right-hand-side call evaluates every block's output with the internal inputs
at zero, then again until no signal changes (three passes for the Fig. 1
loop, so the controller runs three times, once on a meaningless all-zero
state).  :class:`ScheduledInterconnect` is the same system -- same blocks,
maps, signal names and parameters, built by ``ct.interconnect`` -- with the
evaluation order worked out once:

1. blocks whose outputs are their states (``outfcn=None``) need no
   evaluation: their outputs are slices of the state;
2. the remaining blocks with outputs are evaluated once each, in an order
   in which every block's inputs are known (topological order of the
   connection graph);
3. the dynamic blocks' right sides are evaluated with the inputs so found.

The arithmetic of every block and of the connection maps is unchanged, so
the results are identical to python-control's (a test checks it bit for
bit); an algebraic loop among direct-feedthrough blocks is reported when the
schedule is built.
"""

from __future__ import annotations

import control as ct
import numpy as np

__all__ = ["ScheduledInterconnect", "scheduled"]


class ScheduledInterconnect(ct.InterconnectedSystem):
    """``ct.InterconnectedSystem`` with a precomputed evaluation order.

    Build it with :func:`scheduled` from a system returned by
    ``ct.interconnect``.
    """

    def _build_schedule(self) -> None:
        nsys = len(self.syslist)
        state_at, input_at, output_at = [], [], []
        xi = ui = yi = 0
        for sys in self.syslist:
            state_at.append(slice(xi, xi + sys.nstates))
            input_at.append(slice(ui, ui + sys.ninputs))
            output_at.append(slice(yi, yi + sys.noutputs))
            xi, ui, yi = xi + sys.nstates, ui + sys.ninputs, yi + sys.noutputs
        self._noutputs_total = yi
        # full signal vector: [outputs of every block, external inputs]
        full_map = np.hstack([self.connect_map, self.input_map])
        from_state = [sys.outfcn is None and sys.nstates > 0
                      for sys in self.syslist]
        # which blocks each block's inputs come from
        deps = []
        for k in range(nsys):
            rows = full_map[input_at[k]]
            deps.append({j for j in range(nsys) if np.any(
                rows[:, output_at[j]] != 0)})
        order, known = [], {j for j in range(nsys) if from_state[j]}
        pending = [k for k in range(nsys)
                   if not from_state[k] and self.syslist[k].noutputs]
        while pending:
            ready = [k for k in pending if deps[k] - {k} <= known
                     and k not in deps[k]]
            if not ready:
                names = ", ".join(self.syslist[k].name for k in pending)
                raise RuntimeError(
                    f"algebraic loop among direct-feedthrough blocks: {names}")
            for k in ready:
                order.append(k)
                known.add(k)
                pending.remove(k)
        self._copy_outputs = [(state_at[k], output_at[k],
                               self.syslist[k].noutputs)
                              for k in range(nsys) if from_state[k]]
        self._static_steps = [(self.syslist[k], state_at[k], output_at[k],
                               *_gather(full_map[input_at[k]]))
                              for k in order]
        self._dynamic_steps = [(sys, state_at[k], *_gather(full_map[input_at[k]]))
                               for k, sys in enumerate(self.syslist)
                               if sys.nstates > 0]
        self._full_map = full_map

    def _signals(self, t, x, u) -> np.ndarray:
        """The full signal vector [block outputs, external inputs]."""
        # zeros, not empty: rows of not-yet-known blocks multiply them by 0
        y = np.zeros(self._noutputs_total + self.ninputs)
        y[self._noutputs_total:] = u
        for xs, ys, n in self._copy_outputs:
            y[ys] = x[xs][:n]
        # sys.outfcn(...) is what sys._out(...) evaluates, minus a wrapper
        for sys, xs, ys, select, idx in self._static_steps:
            y[ys] = sys.outfcn(t, x[xs], y[idx] if select else idx @ y,
                               sys._current_params)
        return y

    def _rhs(self, t, x, u):
        if type(x) is not np.ndarray:
            x = np.asarray(x, dtype=float).reshape(-1)
        y = self._signals(t, x, u)
        xdot = np.empty(self.nstates)
        for sys, xs, select, idx in self._dynamic_steps:
            xdot[xs] = sys.updfcn(t, x[xs], y[idx] if select else idx @ y,
                                  sys._current_params)
        return xdot

    def _out(self, t, x, u):
        x = np.asarray(x, dtype=float).reshape(-1)
        y = self._signals(t, x, np.asarray(u, dtype=float).reshape(-1))
        ulist = self._full_map @ y
        # python-control's output map reads [block outputs, block inputs]
        return self.output_map @ np.concatenate(
            [y[:self._noutputs_total], ulist])


def _gather(rows: np.ndarray) -> tuple[bool, np.ndarray]:
    """How to form a block's inputs from the signal vector.

    ``(True, index)`` when every row selects one signal with gain 1 (plain
    wiring: ``y[index]`` gives the same values as ``rows @ y``), else
    ``(False, rows)`` for the matrix product.
    """
    nonzero = rows != 0
    if np.all(nonzero.sum(axis=1) == 1) and np.all(rows[nonzero] == 1):
        return True, np.argmax(nonzero, axis=1)
    return False, rows


def scheduled(sys: ct.InterconnectedSystem) -> ScheduledInterconnect:
    """The same interconnected system, evaluated by schedule.

    Parameters
    ----------
    sys : control.InterconnectedSystem
        As returned by ``ct.interconnect``.

    Returns
    -------
    ScheduledInterconnect
        Shares the blocks and maps of ``sys``.

    Raises
    ------
    RuntimeError
        If direct-feedthrough blocks form an algebraic loop.
    """
    fast = ScheduledInterconnect.__new__(ScheduledInterconnect)
    fast.__dict__.update(sys.__dict__)
    fast._build_schedule()
    return fast
