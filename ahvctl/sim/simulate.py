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

import re
from typing import Callable

import control as ct
import numpy as np

from ..blocks.actuators import check_trim_within
from ..blocks.trim import trim
from ..constants import DEFAULT_COMMAND, DEFAULT_DT, STATE_NAMES
from ..errors import EnvelopeError, SimulationError, check_choice
from ..model.equations import thrust_switch
from ..tools.solvers import RK4
from .loop import CONTROLLERS, closed_loop
from .prepare import (
    initial_state, loop_inputs, plant_state_index, sample_signal, time_grid,
    with_estimates,
)
from .sampled import simulate_sampled

__all__ = ["simulate", "SimulationError", "EnvelopeError", "time_grid",
           "DEFAULT_COMMAND", "sample_signal", "initial_state"]

def simulate(controller: str = "ndobc", *, t_final: float = 150.0,
             dt: float = DEFAULT_DT, command=DEFAULT_COMMAND,
             disturbance: Callable | None = None, perturbations=None,
             x0=None, loop: ct.InterconnectedSystem | None = None,
             method=RK4, solve_ivp_kwargs: dict | None = None,
             params: dict | None = None, resolve_switches: bool = True,
             breakpoints=(), actuators=None, sensors=None,
             observer_input: str = "actual", sample_time: float | None = None,
             observer: str | None = None,
             delay: bool = False) -> ct.TimeResponseData:
    """Simulate the closed loop of Fig. 1 from trim.

    Parameters
    ----------
    controller : {'ndobc', 'baseline', 'naive'}
        Which loop to build (ignored if ``loop`` is given).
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
    actuators : ActuatorLimits, optional
    sensors : SensorNoise, optional
    observer_input : {'actual', 'command'}
        Passed to :func:`ahvctl.sim.loop.closed_loop` (ignored if ``loop`` is
        given): actuator and sensor blocks, off by default.  An elevator
        actuator starts at the nominal trim's delta_e, at rest.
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
    sample_time : float, optional
        Run the sampled-data loop instead (:mod:`ahvctl.sim.sampled`): the
        controller and observer are discrete blocks at this sample time
        [s] (a whole multiple of ``dt`` dividing ``t_final``) with a
        zero-order hold; the plant stays continuous.  python-control's
        ``input_output_response`` cannot mix time bases, so this runs
        :func:`ahvctl.sim.sampled.simulate_sampled`.  Default None: the
        continuous loop above, unchanged.
    observer : {'implicit', 'explicit', 'continuous'}, optional
        With ``sample_time``: the discrete observer (default
        ``'implicit'``).
    delay : bool
        With ``sample_time``: one sample of computation delay.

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
    """
    if sample_time is None and loop is not None and \
            hasattr(loop, "sample_time"):
        sample_time = loop.sample_time      # a SampledLoop: its own Ts
    if sample_time is not None:
        if method is not RK4 or solve_ivp_kwargs:
            raise ValueError("the sampled-data loop integrates the plant with "
                             "ahvctl.RK4; method and solve_ivp_kwargs do not "
                             "apply")
        if loop is not None and not hasattr(loop, "sample_time"):
            raise ValueError("with sample_time, loop must be a SampledLoop "
                             "(ahvctl.sim.sampled.sampled_loop), not a "
                             "continuous interconnect")
        return simulate_sampled(
            controller, sample_time=sample_time, observer=observer,
            delay=delay, t_final=t_final, dt=dt, command=command,
            disturbance=disturbance, perturbations=perturbations, x0=x0,
            loop=loop, params=params, resolve_switches=resolve_switches,
            breakpoints=breakpoints, actuators=actuators, sensors=sensors,
            observer_input=observer_input)
    if observer is not None or delay:
        raise ValueError("observer= and delay= choose the discrete blocks of "
                         "the sampled-data loop: give sample_time too "
                         f"(got observer={observer!r}, delay={delay!r})")
    T = time_grid(t_final, dt)
    if loop is None:
        check_choice("controller", controller, CONTROLLERS)
        loop = closed_loop(controller, perturbations, actuators=actuators,
                           sensors=sensors, observer_input=observer_input)
    elif perturbations is not None:
        raise ValueError("give perturbations to closed_loop() when passing "
                         "a prebuilt loop")
    nominal = trim()                # the paper's start (and actuators')
    if actuators is not None:
        check_trim_within(actuators, *nominal.u)
    T_in, U, jumps = loop_inputs(T, command, disturbance, breakpoints,
                                 resolve_switches and method is RK4)
    x_plant = nominal.x if x0 is None else np.asarray(x0, dtype=float)
    if x_plant.shape != (7,) or not np.all(np.isfinite(x_plant)):
        raise ValueError(f"x0 must be 7 finite plant states "
                         f"({', '.join(STATE_NAMES)}), got {x_plant}")
    X0 = initial_state(loop, x_plant, nominal.u)
    kwargs = dict(solve_ivp_kwargs or {})
    if method is RK4:
        kwargs.setdefault("dt", dt)
        if resolve_switches:
            k = plant_state_index(loop.state_labels, "beta")
            kwargs["switches"] = (
                [] if k is None else
                [lambda t, y, k=k: thrust_switch(y[k])]) + [
                lambda t, y, tj=tj: t - tj for tj in jumps]
    try:
        resp = ct.input_output_response(
            loop, T_in, U, X0, params=params, solve_ivp_method=method,
            solve_ivp_kwargs=kwargs, t_eval=T)
    except RuntimeError as exc:
        if "solve_ivp failed" in str(exc):
            msg = str(exc).replace("solve_ivp failed: ", "")
            found = re.search(r"from t=([-+0-9.eE]+)", msg)
            raise SimulationError(f"{loop.name}: {msg}",
                                  t=float(found.group(1)) if found else None
                                  ) from None
        raise
    return with_estimates(resp, loop)


