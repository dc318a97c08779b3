"""Run the closed loop from trim with ``ct.input_output_response``.

:func:`simulate` builds (or takes) a Fig. 1 loop, starts the plant at the
nominal trim and the observer per Remark 3, and integrates with the
fixed-step :class:`~ahvctl.tools.solvers.RK4` (dt = 0.01 s by default; both the
step and the method stay selectable), splitting steps at the thrust-branch
switch and at declared disturbance jumps.  Commands and disturbances are
sampled (on the output grid, plus points around each jump) and passed as
the loop's inputs ``yr_V, yr_h, d1..d6``; python-control interpolates them
linearly between samples.
"""

from __future__ import annotations

from typing import Callable

import control as ct
import numpy as np

from ..blocks.actuators import check_trim_within
from ..blocks.trim import trim
from ..constants import DEFAULT_COMMAND, DEFAULT_DT, STATE_NAMES
from ..errors import EnvelopeError, InputError, LoopSpecError, SimulationError
from ..tools.solvers import RK4
from .loop import closed_loop
from .prepare import (
    check_step,
    initial_state,
    input_at,
    loop_events,
    loop_inputs,
    rk4_stops,
    rk4_switches,
    sample_signal,
    switch_times,
    time_grid,
    with_estimates,
)
from .sampled import simulate_sampled
from .spec import LoopSpec, spec_from

__all__ = ["simulate", "SimulationError", "EnvelopeError", "time_grid",
           "DEFAULT_COMMAND", "sample_signal", "initial_state"]

def simulate(controller="ndobc", *, spec: LoopSpec | None = None,
             t_final: float = 150.0, dt: float = DEFAULT_DT,
             command=DEFAULT_COMMAND, disturbance: Callable | None = None,
             perturbations=None, x0=None,
             loop: ct.InterconnectedSystem | None = None, method=RK4,
             solve_ivp_kwargs: dict | None = None, params: dict | None = None,
             resolve_switches: bool = True, breakpoints=(),
             **settings) -> ct.TimeResponseData:
    """Simulate the closed loop of Fig. 1 from trim.

    Parameters
    ----------
    controller : {'ndobc', 'baseline', 'naive'}, control.NonlinearIOSystem or LoopSpec
        Which loop to build (see :class:`~ahvctl.sim.spec.LoopSpec`), or
        the loop's whole specification.
    spec : LoopSpec, optional
        The loop's specification (instead of ``controller`` and the
        settings below).
    t_final : float
        Horizon [s].
    dt : float
        Output grid spacing [s], and the step of the default RK4 method.
    command : (V, h) or callable
        Commands [ft/s, ft]: constants (raw steps at t = 0, as in the
        paper) or a callable ``t -> (yr_V, yr_h)``.
    disturbance : callable, optional
        ``t -> (d1, ..., d6)``; vectorised callables (``T -> (6, len(T))``)
        are used as such.  Default: none.
    perturbations : optional
        Plant perturbations (see :func:`ahvctl.model.perturbation_dict`).
        As in the paper, the run starts from the *nominal* trim: the
        perturbed plant starts out of equilibrium.
    x0 : array_like (7,), optional
        Initial plant state (default: the nominal cruise trim).
    loop : control.InterconnectedSystem, optional
        A loop from :func:`ahvctl.sim.loop.closed_loop` (or a compatible one) to
        use instead of building one.
    method : scipy OdeSolver class or str
        Integration method (default :class:`~ahvctl.tools.solvers.RK4`).
    solve_ivp_kwargs : dict, optional
        Extra keywords for ``solve_ivp``; for RK4 the step defaults to dt.
    params : dict, optional
        Parameter overrides passed to ``ct.input_output_response``.
    resolve_switches : bool
        Split RK4 steps where beta crosses the thrust-branch switch (beta =
        1), where the control law jumps (its Lie derivatives contain
        dC_T/dbeta), so that no step straddles it (see
        :class:`~ahvctl.tools.solvers.RK4`, ``switches``); with ``breakpoints``,
        jumps of the disturbance too.  Default True: without it a fixed step
        resolves these discontinuities only to O(dt) (0.11 ft/s in V at
        dt = 0.01 s in the paper's runs; with it, 0.03 ft/s against a
        dt = 0.001 s run).  Ignored for methods other than RK4.
    breakpoints : sequence of float
        Times [s] where the disturbance jumps (e.g. ``(50, 100)`` for the
        paper's Fig. 2 study); used with ``resolve_switches``.  The inputs
        are then sampled with each jump as a ramp of 2e-7 s placed
        ``JUMP_SHIFT`` = 1e-5 s after the breakpoint (python-control
        interpolates inputs linearly between samples), and the RK4 steps
        are split there; outputs stay on the regular grid.
    **settings
        The fields of :class:`~ahvctl.sim.spec.LoopSpec`, a shorthand that
        builds the spec (refused with a prebuilt ``loop``):

        ``actuators`` (ActuatorLimits), ``sensors`` (SensorNoise),
        ``sensor_lag`` (SensorLag), ``faults`` (a list of
        :class:`ahvctl.Fault`: the loop then also outputs
        ``delta_e_eff, beta_c_eff``, what the plant receives),
        ``observer_input`` ({'actual', 'command'}), ``gains``,
        ``ndo_lambda``, ``ndo_L``, ``observer`` -- blocks off by default;
        an elevator actuator starts at the nominal trim's delta_e, at
        rest, a sensor lag at the plant's initial state.

        ``sample_time`` (float): run the sampled-data loop instead
        (:mod:`ahvctl.sim.sampled`): the controller and observer are
        discrete blocks at this sample time [s] (a whole multiple of
        ``dt`` dividing ``t_final``) with a zero-order hold; the plant
        stays continuous.  python-control's ``input_output_response``
        cannot mix time bases, so this runs
        :func:`ahvctl.sim.sampled.simulate_sampled`.  Default None: the
        continuous loop above, unchanged.  With it, ``observer``
        ({'implicit', 'explicit', 'continuous'}, default ``'implicit'``)
        and ``delay`` (one sample of computation delay).

    Returns
    -------
    control.TimeResponseData
        Outputs: the plant state, ``delta_e, beta_c``, ``w_hat1..6`` (zero
        for a loop without observer) and ``delta_e_cmd, beta_c_cmd`` (equal
        to ``delta_e, beta_c`` without actuators), followed by any further
        outputs of the loop; states of the loop; inputs ``yr_V, yr_h,
        d1..d6``.

    Raises
    ------
    ValueError
        Bad horizon, step, command, disturbance or controller name; a trim
        outside the actuator limits.
    SimulationError
        If the run diverges (the message gives the time).
    EnvelopeError
        If the state leaves the model's envelope (a ``SimulationError``; the
        controller checks V, h and alpha on every call).
    ahvctl.tools.lie.SingularDecouplingError
        If A(x) becomes singular (the message gives time and state).

    See Also
    --------
    ahvctl.closed_loop : The loop this runs, built from the same settings.
    ahvctl.LoopSpec : The loop's settings, described once.
    ahvctl.run_scenario : One of the paper's studies (commands,
        disturbances, horizon as data).
    ahvctl.simulate_batch : Many perturbed plants at once, each run bit for
        bit the one this gives.

    Examples
    --------
    Two seconds of the paper's NDOBC loop from the Mach 15 trim, with the
    paper's command steps (V +120 ft/s, h +2,000 ft, raw steps at t = 0);
    the outputs are read by name:

    >>> import ahvctl
    >>> resp = ahvctl.simulate("ndobc", t_final=2.0)
    >>> resp.outputs["h"].shape             # 0, 0.01, ..., 2 s
    (201,)
    >>> print(f"h(2 s) = {resp.outputs['h'][-1]:.1f} ft")
    h(2 s) = 110052.2 ft

    Without disturbances the baseline NDI gives the same run (the paper's
    nominal performance recovery):

    >>> base = ahvctl.simulate("baseline", t_final=2.0)
    >>> print(f"h(2 s) = {base.outputs['h'][-1]:.1f} ft")
    h(2 s) = 110052.2 ft

    A disturbance is a function of the time grid: here d3 = 30 ft/s from
    t = 1 s (a jump: give its time in ``breakpoints``).  The observer's
    estimate ``w_hat3`` converges to it:

    >>> import numpy as np
    >>> def d(T):
    ...     out = np.zeros((6, len(T)))
    ...     out[2] = np.where(T >= 1.0, 30.0, 0.0)
    ...     return out
    >>> resp = ahvctl.simulate("ndobc", t_final=3.0, disturbance=d,
    ...                        breakpoints=(1.0,))
    >>> print(f"w_hat3(3 s) = {resp.outputs['w_hat3'][-1]:.2f} ft/s")
    w_hat3(3 s) = 30.00 ft/s
    """
    if loop is not None:
        if spec is not None or not isinstance(controller, str) or any(
                v not in (None, False, "actual") for k, v in settings.items()
                if k != "sample_time"):
            raise LoopSpecError("with a prebuilt loop, give the loop's "
                                "settings to its builder, not to simulate()")
        spec = getattr(loop, "spec", None)
        sampled = hasattr(loop, "sample_time")     # a SampledLoop
        if settings.get("sample_time") is not None and not sampled:
            raise LoopSpecError("with sample_time, loop must be a "
                                "SampledLoop (ahvctl.sampled_loop), not a "
                                "continuous interconnect")
    else:
        spec = spec_from(controller, spec, **settings)
        sampled = spec.sampled
    if sampled:
        if method is not RK4 or solve_ivp_kwargs:
            raise LoopSpecError("the sampled-data loop integrates the plant "
                                "with ahvctl.RK4; method and "
                                "solve_ivp_kwargs do not apply")
        if loop is not None:
            return simulate_sampled(
                loop=loop, sample_time=settings.get("sample_time"),
                t_final=t_final, dt=dt, command=command,
                disturbance=disturbance, perturbations=perturbations, x0=x0,
                params=params, resolve_switches=resolve_switches,
                breakpoints=breakpoints)
        return simulate_sampled(
            spec=spec, t_final=t_final, dt=dt, command=command,
            disturbance=disturbance, perturbations=perturbations, x0=x0,
            params=params, resolve_switches=resolve_switches,
            breakpoints=breakpoints)
    T = time_grid(t_final, dt)
    if loop is None:
        loop = closed_loop(spec, perturbations)
    elif perturbations is not None:
        raise LoopSpecError("give perturbations to closed_loop() when "
                            "passing a prebuilt loop")
    check_step(spec, dt)
    nominal = trim()                # the paper's start (and actuators')
    if spec is not None and spec.actuators is not None:
        check_trim_within(spec.actuators, *nominal.u)
    T_in, U, jumps = loop_inputs(T, command, disturbance, breakpoints,
                                 resolve_switches and method is RK4)
    x_plant = nominal.x if x0 is None else np.asarray(x0, dtype=float)
    if x_plant.shape != (7,) or not np.all(np.isfinite(x_plant)):
        raise InputError(f"x0 must be 7 finite plant states "
                         f"({', '.join(STATE_NAMES)}), got {x_plant}")
    X0 = initial_state(loop, x_plant, nominal.u)
    kwargs = dict(solve_ivp_kwargs or {})
    if method is RK4:
        kwargs.setdefault("dt", dt)
        if resolve_switches:
            kwargs["switches"] = rk4_switches(
                loop.state_labels, switch_times(jumps, loop, T[-1]))
        stops = rk4_stops(loop, T[-1], lambda t: input_at(T_in, U, t))
        if stops:
            kwargs["stops"] = stops
        failures = kwargs.setdefault("failures", [])
    elif loop_events(loop, T[-1])[1]:
        raise LoopSpecError(f"{loop.name} has blocks that hold a value from "
                            "a given time (a stuck surface, a frozen "
                            "sensor): they need method=ahvctl.RK4, which "
                            "ends a step there")
    try:
        resp = ct.input_output_response(
            loop, T_in, U, X0, params=params, solve_ivp_method=method,
            solve_ivp_kwargs=kwargs, t_eval=T)
    except RuntimeError as exc:
        if method is RK4 and failures:     # RK4 says where it failed
            t_fail, _, msg = failures[-1]
            raise SimulationError(f"{loop.name}: {msg}", t=t_fail) from None
        if "solve_ivp failed" in str(exc):  # another method: its message
            msg = str(exc).replace("solve_ivp failed: ", "")
            raise SimulationError(f"{loop.name}: {msg}") from None
        raise
    return with_estimates(resp, loop)


