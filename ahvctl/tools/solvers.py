"""Fixed-step ODE solvers for :func:`scipy.integrate.solve_ivp`.

The closed loop simulated in this package contains a finite-time disturbance
observer whose right-hand side has ``sign()`` terms, i.e. it is discontinuous
in the state.  Adaptive embedded methods such as RK45 keep rejecting steps at
every switching instant and shrink the step size towards zero, so a
simulation grinds to a halt.  The classical fourth-order Runge--Kutta method
with a fixed step (``dt = 0.01`` s) is stable for this loop, accurate for its
smooth parts and has a predictable cost: exactly four right-hand-side
evaluations per step, which matters because evaluating the closed loop is
what a run costs (docs/performance.md has the measured figures).

:class:`RK4` is an :class:`scipy.integrate.OdeSolver` subclass, so it can be
handed to SciPy and python-control directly:

.. code-block:: python

    from scipy.integrate import solve_ivp
    import control as ct
    from ahvctl.tools.solvers import RK4

    sol = solve_ivp(f, (0.0, 10.0), y0, method=RK4, dt=0.01)
    resp = ct.input_output_response(sys, T, U, X0, solve_ivp_method=RK4,
                                    solve_ivp_kwargs={'dt': 0.01})

Steps land on the grid ``t0 + k*dt`` (computed by multiplication, not by
accumulating ``dt``), and the last step is shortened so that the integration
ends exactly at ``t_bound``.  Dense output (used by ``solve_ivp`` whenever
``t_eval`` is given, which python-control always does) is the third-order
continuous extension of RK4 built from the four stages of the step, so it
costs no additional right-hand-side evaluations.
"""

from __future__ import annotations

import cmath
from collections.abc import Callable, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.integrate import DenseOutput, OdeSolver
from scipy.integrate._ivp.common import warn_extraneous

from ..errors import InputError, diverged

__all__ = ["DEFAULT_DT", "RK4"]

#: Default step size of :class:`RK4` in units of the time variable (s):
#: The step when none is given [s] (ahvctl's run default,
#: :data:`ahvctl.constants.DEFAULT_DT`, is the same).
DEFAULT_DT: float = 0.01

# A remaining interval shorter than this fraction of ``dt`` (plus a few ulps
# of the time scale) is merged into the current step instead of producing a
# sliver step caused by rounding of ``t0 + k*dt`` or ``t_bound``.
_MERGE_RTOL = 1e-9

# A switch crossed again within this many steps of its last split is not
# resolved again (the solution slides along it: nothing to locate).
_CHATTER_STEPS = 10
# Dense output snaps to the step end points within this fraction of the step.
_SNAP = 1e-12


def _validate_dt(dt: object, name: str) -> float:
    """Return `dt` as a float, raising :class:`~ahvctl.errors.InputError`
    (a ValueError) unless positive and finite."""
    try:
        value = float(dt)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise InputError(
            f"`{name}` (the RK4 step size dt) must be a real number, got {dt!r}."
        ) from None
    if not (np.isfinite(value) and value > 0.0):
        raise InputError(
            f"`{name}` (the RK4 step size dt) must be positive and finite, got {dt!r}."
        )
    return value


class RK4(OdeSolver):
    """Classical fixed-step fourth-order Runge--Kutta method.

    Integrates ``dy/dt = fun(t, y)`` with the classical RK4 tableau and a
    constant step size `dt`.  Step ``k`` ends at ``t0 + k*dt`` (in the
    direction of integration); the last step is shortened to end exactly at
    `t_bound`.  Each step costs exactly four evaluations of `fun`; no step
    size control, error estimate or extra evaluation for dense output is
    performed.

    Parameters
    ----------
    fun : callable
        Right-hand side ``fun(t, y)`` returning an array of shape ``(n,)``
        (or ``(n, k)`` if `vectorized`).
    t0 : float
        Initial time.
    y0 : array_like, shape (n,)
        Initial state.
    t_bound : float
        Final time; it may be smaller than `t0` (backward integration).
    vectorized : bool, optional
        Whether `fun` is vectorized (see :class:`scipy.integrate.OdeSolver`).
        Only the single-column form is used.  Default False.
    dt : float, optional
        Step size, positive and finite.  Default :data:`DEFAULT_DT`.
    first_step : float, optional
        Alias of `dt`, accepted for compatibility with the adaptive SciPy
        solvers.  Giving both `dt` and `first_step` with different values is
        an error.
    switches : sequence of callables, optional
        Switching functions ``g(t, y) -> float`` whose sign changes where
        the right-hand side is discontinuous (for the AHV loop: ``beta - 1``
        at the thrust-branch switch, ``t - t_jump`` at a disturbance jump).
        A step over which some ``g`` changes sign is redone as three
        sub-steps: up to where the step's interpolant gives
        ``g = +switch_margin`` (old side), a sliver across the switch, and
        from ``g = -switch_margin`` to the step's end (new side); so no
        full-size step samples both sides.  A switch crossed again within
        10 steps of its last split is not split again (the solution slides
        along it).  Steps stay on the ``t0 + k*dt`` grid.  Default: none.
    switch_margin : float, optional
        Half-width (in units of ``g``) of the sliver across a switch;
        positive.  Default 1e-6.
    stops : sequence of (float, callable), optional
        ``(t_s, reset)``: a step ends exactly at ``t_s`` (one that would
        pass it is cut there; the rest of it follows, off the grid) and
        the state becomes ``reset(t_s, y)`` after it; a stop at ``t0``
        resets the initial state.  For states set at a time (a hold that
        keeps a signal's value from then on).  Stops at one time are
        applied in the order given.  Default: none.
    failures : list, optional
        A failing step appends ``(t, t_new, message)`` to it (the step's
        start and end, and the message ``solve_ivp`` reports), so that a
        caller learns where the integration failed without parsing text.
    **extraneous
        Other options (e.g. ``rtol``, ``atol``, ``max_step``) have no effect;
        a warning is issued for them, as SciPy's own solvers do.

    Attributes
    ----------
    dt : float
        Step size.
    n : int
        Number of equations.
    status : str
        ``'running'``, ``'finished'`` or ``'failed'``.
    t_bound : float
        Boundary time.
    direction : float
        Integration direction: +1 or -1.
    t : float
        Current time.
    y : ndarray
        Current state.
    t_old : float
        Previous time.  None if no steps were made yet.
    step_size : float
        Size of the last successful step.  None if no steps were made yet.
    nfev : int
        Number of evaluations of the right-hand side (four per step).
    njev : int
        Number of Jacobian evaluations (always 0).
    nlu : int
        Number of LU decompositions (always 0).

    Notes
    -----
    The solver fails (``status == 'failed'``, so that ``solve_ivp`` returns
    ``success=False``) if a step produces a state that is not finite.  The
    state and time are then left at the last finite values.

    Arrays returned by `fun` are scaled into new arrays before `fun` is
    called again, so `fun` may return a reused buffer.

    Examples
    --------
    >>> import numpy as np
    >>> from scipy.integrate import solve_ivp
    >>> from ahvctl.tools.solvers import RK4
    >>> sol = solve_ivp(lambda t, y: -y, (0.0, 1.0), [1.0], method=RK4, dt=0.01)
    >>> sol.nfev
    400
    >>> bool(abs(sol.y[0, -1] - np.exp(-1.0)) < 1e-10)
    True
    """

    def __init__(
        self,
        fun: Callable[[float, NDArray], ArrayLike],
        t0: float,
        y0: ArrayLike,
        t_bound: float,
        vectorized: bool = False,
        dt: float | None = None,
        first_step: float | None = None,
        switches: Sequence[Callable[[float, NDArray], float]] = (),
        switch_margin: float = 1e-6,
        stops: Sequence[tuple[float, Callable]] = (),
        failures: list | None = None,
        **extraneous: object,
    ) -> None:
        warn_extraneous(extraneous)
        self._failures = failures
        self._switches = tuple(switches)
        if not (np.isfinite(switch_margin) and switch_margin > 0):
            raise InputError(f"`switch_margin` must be positive and finite, "
                             f"got {switch_margin!r}")
        self._margin = float(switch_margin)
        self._last_split: dict[int, int] = {}  # switch -> step of last split
        # (end time, ends on the grid, check switches) of the sub-steps of
        # a split step, in time order
        self._pending: list[tuple[float, bool, bool]] = []
        if dt is None:
            dt = DEFAULT_DT if first_step is None else first_step
            name = "dt" if first_step is None else "first_step"
            self.dt = _validate_dt(dt, name)
        else:
            self.dt = _validate_dt(dt, "dt")
            if (
                first_step is not None
                and _validate_dt(first_step, "first_step") != self.dt
            ):
                raise InputError(
                    "`dt` and its alias `first_step` were both given with "
                    f"different values ({dt!r} and {first_step!r}); give one."
                )
        super().__init__(fun, t0, y0, t_bound, vectorized, support_complex=True)
        t0 = float(t0)
        self._t0 = t0
        self._hs = self.direction * self.dt  # signed nominal step
        self._k = 0  # number of completed steps
        self._merge_tol = _MERGE_RTOL * self.dt + 16.0 * np.finfo(float).eps * max(
            abs(t0), abs(float(t_bound))
        )
        self._y_old: NDArray | None = None
        self._stages: tuple[NDArray, ...] = ()  # scaled stages of the last step
        # stops ahead, in time order (a stable sort: one time, given order)
        d = self.direction
        self._stops = sorted(((float(ts), fn) for ts, fn in stops
                              if d * (float(ts) - t0) >= 0
                              and d * (float(t_bound) - float(ts)) > 0),
                             key=lambda s: d * s[0])
        while self._stops and self._stops[0][0] == t0:
            self.y = np.asarray(self._stops.pop(0)[1](t0, self.y),
                                dtype=self.y.dtype)

    def _attempt(self, t: float, y: NDArray, t_new: float):
        """One RK4 step from (t, y) to t_new: (y_new, stages) or a message."""
        fun = self.fun
        h = t_new - t
        h2 = 0.5 * h
        t_mid = t + h2

        # Each stage is scaled by the factor it enters the next stage with,
        # which also copies it out of the array returned by ``fun`` (that
        # may be a reused buffer): H1 = h/2*k1, H2 = h/2*k2, K3 = h*k3,
        # K4 = h*k4.
        point = y
        try:
            H1 = h2 * fun(t, point)
            point = y + H1
            H2 = h2 * fun(t_mid, point)
            point = y + H2
            K3 = h * fun(t_mid, point)
            point = y + K3
            K4 = h * fun(t_new, point)
        except (ArithmeticError, ValueError) as exc:
            # A diverging state makes plain-float model code overflow
            # (OverflowError, ZeroDivisionError) or leave a math function's
            # domain at a non-finite stage state (cos(inf)); other errors
            # (ahvctl's own, such as a singular decoupling matrix, or a
            # ValueError at a finite state) propagate unchanged.
            if not diverged(exc, point):
                raise
            return (
                f"RK4 right-hand side failed ({type(exc).__name__}: {exc}) "
                f"in the step from t={t:.10g} to t={t_new:.10g}; the "
                "solution diverged."
            )

        # y_new = y + (h/6)*(k1 + 2*k2 + 2*k3 + k4)
        #       = y + (H1 + 2*H2 + K3 + K4/2) / 3
        y_new = H2 * 2.0
        y_new += H1
        y_new += K3
        y_new += K4 * 0.5
        y_new *= 1.0 / 3.0
        y_new += y

        # A finite sum implies finite entries; the elementwise test only runs
        # when the sum is not finite (it can overflow for huge finite states).
        if not cmath.isfinite(y_new.sum()) and not np.isfinite(y_new).all():
            return (
                f"RK4 state became non-finite (NaN or Inf) in the step from "
                f"t={t:.10g} to t={t_new:.10g}; the solution diverged."
            )
        return y_new, (H1, H2, K3, K4)

    def _switch_points(self, t, y, t_new, y_new, stages):
        """Sub-step ends around the first switch crossed in (t, t_new).

        For a switching function g that changes sign over the step, the
        times where the step's dense output has g = +-margin on either side
        of the crossing (found by bisection on the interpolant): the step is
        then redone as [t, t_a] (old side), [t_a, t_b] (a sliver across the
        switch) and [t_b, t_new] (new side), so that no stage of a full-size
        step sees the other side of the discontinuity.
        """
        h = t_new - t
        dense = None
        best = None
        for n, g in enumerate(self._switches):
            if 0 < self._k - self._last_split.get(n, -_CHATTER_STEPS) \
                    < _CHATTER_STEPS:
                continue        # crossed again at once: a sliding motion
            s0, s1 = float(g(t, y)), float(g(t_new, y_new))
            if not (s0 * s1 < 0.0) or abs(s0) <= self._margin:
                continue
            if dense is None:
                dense = RK4DenseOutput(t, t_new, y, y_new, *stages)
            sign = 1.0 if s0 > 0 else -1.0

            def theta_at(level, g=g, sign=sign, dense=dense):
                lo, hi = 0.0, 1.0        # g - level: sign at lo, -sign at hi
                for _ in range(60):
                    mid = 0.5 * (lo + hi)
                    tm = t + mid * h
                    if sign * (float(g(tm, dense._point(tm))) - level) > 0:
                        lo = mid
                    else:
                        hi = mid
                return lo, hi
            ta = theta_at(sign * self._margin)[0]
            tb = theta_at(-sign * self._margin)[1]
            if best is None or ta < best[0]:
                best = (ta, tb, n)
        if best is None:
            return None, None
        ta, tb, n = best
        self._last_split[n] = self._k
        # keep only ends that make progress in floating point
        tiny = 1e-9 * self.dt + 8 * np.spacing(abs(t) + abs(t_new))

        def inside(p):
            return p if (self.direction * (p - t) > tiny
                         and self.direction * (t_new - p) > tiny) else None
        return inside(t + ta * h), inside(t + tb * h)

    def _step_impl(self) -> tuple[bool, str | None]:
        t = self.t
        y = self.y
        if self._pending:                 # the rest of a step split at a switch
            t_new, on_grid, check = self._pending.pop(0)
        else:
            t_new = self._t0 + (self._k + 1) * self._hs
            if self.direction * (self.t_bound - t_new) <= self._merge_tol:
                t_new = self.t_bound
            on_grid, check = True, bool(self._switches)
        if self._stops:
            ts = self._stops[0][0]
            if self.direction * (t_new - ts) > self._merge_tol:
                # the step would pass a stop: end it there, the rest after
                self._pending.insert(0, (t_new, on_grid, check))
                t_new, on_grid, check = ts, False, bool(self._switches)
        for _ in range(12):
            result = self._attempt(t, y, t_new)
            if isinstance(result, str):
                if self._failures is not None:
                    self._failures.append((float(t), float(t_new), result))
                return False, result
            y_new, stages = result
            if not check:
                break
            t_a, t_b = self._switch_points(t, y, t_new, y_new, stages)
            if t_a is None and t_b is None:
                break
            # Redo as [t, t_a] (checked again: the straddling step's
            # interpolant locates the switch only roughly), a sliver
            # [t_a, t_b] across it, and the rest of the original step.
            rest = [(t_b, False, False)] if t_a is not None and t_b is not None \
                else []
            self._pending[:0] = rest + [(t_new, on_grid, True)]
            if t_a is not None:
                t_new, on_grid, check = t_a, False, True
            else:                           # already at the switch: sliver
                t_new, on_grid, check = t_b, False, False
        if on_grid:
            self._k += 1
        self._y_old = y
        self._stages = stages
        self.t = t_new
        while self._stops and \
                self.direction * (t_new - self._stops[0][0]) >= -self._merge_tol:
            y_new = np.asarray(self._stops.pop(0)[1](t_new, y_new),
                               dtype=y_new.dtype)
        self.y = y_new
        return True, None

    def _dense_output_impl(self) -> RK4DenseOutput:
        return RK4DenseOutput(self.t_old, self.t, self._y_old, self.y, *self._stages)


class RK4DenseOutput(DenseOutput):
    """Continuous extension of one classical RK4 step.

    With ``theta = (t - t_old) / h`` and the stages ``k_i`` of the step,

    ``y(theta) = y_old + h*(b1*k1 + b2*k2 + b3*k3 + b4*k4)``

    where ``b1 = theta - 3 theta**2/2 + 2 theta**3/3``,
    ``b2 = b3 = theta**2 - 2 theta**3/3`` and
    ``b4 = -theta**2/2 + 2 theta**3/3`` (Hairer, Norsett & Wanner, *Solving
    Ordinary Differential Equations I*, Sec. II.6).  At ``theta = 1`` the
    weights are the RK4 weights (1/6, 1/3, 1/3, 1/6), so the interpolant
    passes through ``y_new``.  It is of order 3 (local error O(h**4)) and
    needs no extra evaluation of the right-hand side.  Times within a
    relative ``1e-12`` of a step size from an end of the step return
    ``y_old`` or ``y_new`` bit for bit (this also makes evaluation on the
    step grid cheap).

    Parameters
    ----------
    t_old, t : float
        Start and end of the step.
    y_old, y_new : ndarray, shape (n,)
        State at `t_old` and `t`.
    H1, H2, K3, K4 : ndarray, shape (n,)
        Scaled stages ``h/2*k1``, ``h/2*k2``, ``h*k3`` and ``h*k4``.
    """

    def __init__(
        self,
        t_old: float,
        t: float,
        y_old: NDArray,
        y_new: NDArray,
        H1: NDArray,
        H2: NDArray,
        K3: NDArray,
        K4: NDArray,
    ) -> None:
        super().__init__(t_old, t)
        self.h = t - t_old
        self.y_old = y_old
        self.y_new = y_new
        self._stages = (H1, H2, K3, K4)
        self._Q: NDArray | None = None

    def _point(self, t: float) -> NDArray:
        """Interpolate at a single time, returning a new array of shape (n,)."""
        x = (t - self.t_old) / self.h
        if abs(x - 1.0) <= _SNAP:
            return self.y_new.copy()
        if abs(x) <= _SNAP:
            return self.y_old.copy()
        H1, H2, K3, K4 = self._stages
        x2 = x * x
        x3 = x2 * x * (2.0 / 3.0)
        b2 = x2 - x3  # = b3
        # h*k1 = 2*H1, h*k2 = 2*H2
        y = H1 * (2.0 * (x - 1.5 * x2 + x3))
        y += H2 * (2.0 * b2)
        y += K3 * b2
        y += K4 * (x3 - 0.5 * x2)
        y += self.y_old
        return y

    def _coefficients(self) -> NDArray:
        """Q with ``y(theta) - y_old = Q @ [theta, theta**2, theta**3]``."""
        if self._Q is None:
            H1, H2, K3, K4 = self._stages
            K1 = 2.0 * H1
            K23 = 2.0 * H2 + K3
            Q = np.empty((K1.size, 3), dtype=np.result_type(K1, K23, K4))
            Q[:, 0] = K1
            Q[:, 1] = K23 - 1.5 * K1 - 0.5 * K4
            Q[:, 2] = (K1 - K23 + K4) * (2.0 / 3.0)
            self._Q = Q
        return self._Q

    def _call_impl(self, t: NDArray) -> NDArray:
        if t.ndim == 0:
            return self._point(float(t))
        if t.size == 1:
            # The usual case in solve_ivp with t_eval on the step grid.
            return self._point(float(t[0]))[:, None]
        x = (t - self.t_old) / self.h
        P = np.empty((3, x.size))
        P[0] = x
        np.multiply(x, x, out=P[1])
        np.multiply(P[1], x, out=P[2])
        y = self._coefficients() @ P
        y += self.y_old[:, None]
        end = np.abs(x - 1.0) <= _SNAP
        if end.any():
            y[:, end] = self.y_new[:, None]
        start = np.abs(x) <= _SNAP
        if start.any():
            y[:, start] = self.y_old[:, None]
        return y
