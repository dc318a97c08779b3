"""The closed loop of the paper's Fig. 1, built with ``ct.interconnect``.

::

{DIAGRAM}

Blocks are wired by signal name.  The baseline loop (``controller=
'baseline'``) has no observer: the controller has no ``w_hat`` inputs.

Parameters of the blocks have distinct names (plant ``D_*``, observer
``ndo_*``, controller ``c1k, c2k``): python-control merges them into one
dictionary that every block sees, and distinct names are what keeps the
plant's perturbations out of the observer and controller, which use the
nominal model by construction.
"""

from __future__ import annotations

import textwrap

import control as ct

from ..blocks.actuators import (
    COMMANDED,
    MEASURED,
    ActuatorLimits,
    SensorNoise,
    elevator_system,
    engine_limit_system,
    sensor_system,
)
from ..blocks.controllers import Gains, controller_system
from ..blocks.observer import observer_system
from ..blocks.plant import plant_system
from ..constants import (
    COMMAND_NAMES,
    DISTURBANCE_NAMES,
    INPUT_NAMES,
    NDO_L,
    NDO_LAMBDA,
    STATE_NAMES,
    W_HAT,
)
from ..errors import check_choice
from ..tools.interconnect import scheduled

__all__ = ["closed_loop", "loop_with_estimate_input", "CONTROLLERS", "LOOP_INPUTS",
           "DIAGRAM", "OBSERVER_INPUTS"]

#: Controller names accepted by :func:`closed_loop` -> compensation.
CONTROLLERS = {"ndobc": "full", "baseline": "none", "naive": "naive"}
#: What the NDO reads as the control input, with actuators.
OBSERVER_INPUTS = ("actual", "command")
#: External inputs of the closed loop, in order.
LOOP_INPUTS = COMMAND_NAMES + DISTURBANCE_NAMES
#: The loop as drawn in the module docstring.
DIAGRAM = """\
                 d1..d6
                    |
                    v
    yr_V, yr_h  +------------+  delta_e, beta_c  +---------+  V, gamma, h,
    ----------->| controller |------------------>|  plant  |--alpha, q, ---+--> x
                |  (eq. 18)  |         |         | (eq. 1-6)|  beta, beta_dot
                +------------+         |         +---------+               |
                      ^                |                                   |
                      | w_hat1..6      v                                   |
                      |            +--------+                              |
                      +------------|  ndo   |<-----------------------------+
                                   |(eq. 15)|        (and x to the controller)
                                   +--------+"""
if __doc__:         # python -OO strips docstrings
    __doc__ = __doc__.replace("{DIAGRAM}", textwrap.indent(DIAGRAM, "    "))


def closed_loop(controller="ndobc", perturbations=None, *,
                gains: Gains | None = None, ndo_lambda=NDO_LAMBDA,
                ndo_L=NDO_L, name: str | None = None,
                backend: str | None = None, schedule: bool = True,
                actuators: ActuatorLimits | None = None,
                sensors: SensorNoise | None = None,
                observer_input: str = "actual",
                observer: ct.NonlinearIOSystem | None = None,
                ) -> ct.InterconnectedSystem:
    """The closed loop of Fig. 1, optionally with actuators and sensors.

    ::

        yr --> controller --(delta_e_cmd)--> elevator --(delta_e)--+
                  ^   ^    (beta_c_cmd)--> engine_limit --(beta_c)-+--> plant
                  |   |                                            |     |
                  |   +--- w_hat --- ndo <-- x_meas, u (actual or  |     x
                  +------------------ x_meas <-- sensors <---------|-----+

    Without ``actuators`` the controller's outputs are the plant inputs
    ``delta_e, beta_c``; without ``sensors`` the controller and the NDO read
    the true state.  Blocks keep their documented signal names: the builder
    renames a copy's outputs to ``delta_e_cmd, beta_c_cmd`` and its state
    inputs to ``V_meas ...`` where the loop needs it.

    Parameters
    ----------
    controller : {'ndobc', 'baseline', 'naive'} or control.NonlinearIOSystem
        ``'ndobc'``: the paper's composite law with the NDO; ``'baseline'``:
        nonlinear dynamic inversion without observer; ``'naive'``: the NDO
        with compensation only where the disturbance meets the input.  Or a
        block of one's own with inputs ``V ... beta_dot, yr_V, yr_h`` (and
        ``w_hat1..6`` to get the NDO) and outputs ``delta_e, beta_c``.
    perturbations : optional
        Plant perturbations (see :func:`ahvctl.model.perturbation_dict`).
    gains : Gains, optional
        Controller gains (default: the paper's).
    ndo_lambda, ndo_L : optional
        Observer gains (default: the paper's).
    name : str, optional
        System name (default ``'ahv_<controller>'``).
    backend : {'numba', 'python'}, optional
        Implementation of the blocks' inner loops (default: numba if
        installed; ``'python'`` is the plain-Python reference).
    schedule : bool
        Evaluate each block once per call in a precomputed order
        (:func:`ahvctl.tools.interconnect.scheduled`, the default) instead of
        python-control's iteration; the results are identical.
    actuators : ActuatorLimits, optional
        Add the elevator actuator and the throttle-command limit
        (:mod:`ahvctl.blocks.actuators`).  Default: the paper's ideal actuators.
    sensors : SensorNoise, optional
        Add the sensor block: the controller and the NDO read the measured
        state.  Default: they read the true state.
    observer_input : {'actual', 'command'}
        With actuators: the NDO reads the actual surface position and
        throttle command after the limit (``'actual'``, assumed measured)
        or the controller's commands (``'command'``: actuator lag and
        saturation then become part of the estimated disturbance).
    observer : control.NonlinearIOSystem, optional
        An observer of one's own in place of the NDO (inputs ``V ...
        beta_dot, delta_e, beta_c``, outputs including ``w_hat1..6``).

    Returns
    -------
    control.InterconnectedSystem
        Inputs ``yr_V, yr_h, d1..d6``; outputs the true plant state
        (``V ... beta_dot``), ``delta_e, beta_c``, with actuators
        ``delta_e_cmd, beta_c_cmd, delta_e_rate``, and with an observer
        ``w_hat1..6``, ``xbar_hat_*`` and ``w_dot_hat1..6``.
        States: the plant's 7 (``plant_V`` ...), the observer's 18, then
        the elevator's 2 (``elevator_delta_e``, ``elevator_delta_e_r``).

    Raises
    ------
    ValueError
        Unknown controller or observer input, a controller block without
        the outputs ``delta_e, beta_c``.
    """
    check_choice("observer_input", observer_input, OBSERVER_INPUTS)
    if isinstance(controller, str):
        compensation = CONTROLLERS[check_choice("controller", controller,
                                                CONTROLLERS)]
        ctrl = controller_system(compensation, gains, backend=backend)
        label = controller
    else:
        ctrl, label = controller, controller.name
        compensation = block_compensation(ctrl)
    blocks = [plant_system(perturbations, backend=backend)]
    outputs = list(STATE_NAMES + INPUT_NAMES)
    measured = dict(zip(STATE_NAMES, MEASURED)) if sensors else {}
    commanded = dict(zip(INPUT_NAMES, COMMANDED)) if actuators else {}
    if compensation != "none":
        ndo = observer or observer_system(ndo_lambda, ndo_L, backend=backend)
        seen = dict(measured)
        if observer_input == "command":
            seen.update(commanded)
        blocks.append(_renamed(ndo, inputs=seen))
    blocks.append(_renamed(ctrl, inputs=measured, outputs=commanded))
    if actuators:
        blocks += [elevator_system(actuators), engine_limit_system(actuators)]
        outputs += list(COMMANDED) + ["delta_e_rate"]
    if sensors:
        blocks.append(sensor_system(sensors))
    if compensation != "none":
        outputs += [n for n in blocks[1].output_labels if n not in outputs]
    loop = ct.interconnect(
        blocks, inputs=list(LOOP_INPUTS), outputs=outputs,
        name=name or f"ahv_{label}")
    return scheduled(loop) if schedule else loop


def block_compensation(ctrl) -> str:
    """``'full'`` for a controller block of one's own that reads w_hat1..6,
    else ``'none'``; a ValueError if it lacks the outputs delta_e, beta_c."""
    missing = set(INPUT_NAMES) - set(ctrl.output_labels)
    if missing:
        raise ValueError(f"controller block {ctrl.name!r} has no "
                         f"output(s) {sorted(missing)}; its outputs must "
                         f"include {', '.join(INPUT_NAMES)}")
    return "full" if set(W_HAT) <= set(ctrl.input_labels) else "none"


def _renamed(block, inputs=None, outputs=None):
    """A copy of ``block`` with signals renamed (``{old: new}``), or the
    block itself when nothing is renamed."""
    ins = {k: v for k, v in (inputs or {}).items() if k in block.input_labels}
    outs = {k: v for k, v in (outputs or {}).items()
            if k in block.output_labels}
    if not ins and not outs:
        return block
    copy = block.copy(name=block.name)
    copy.update_names(
        inputs=[ins.get(n, n) for n in block.input_labels],
        outputs=[outs.get(n, n) for n in block.output_labels])
    return copy


def loop_with_estimate_input(compensation: str = "full", perturbations=None,
                             *, gains: Gains | None = None,
                             name: str = "ahv_open_estimate",
                             backend: str | None = None
                             ) -> ct.InterconnectedSystem:
    """Plant and a compensating controller with ``w_hat`` as an input.

    The observer's right side is not differentiable at zero estimation error
    (fractional powers), so the loop with the NDO has no linearisation at
    trim.  Cutting the loop at ``w_hat`` gives a smooth system for linear
    analysis: feeding it ``w_hat = 0`` is the baseline, ``w_hat = w`` is
    perfect compensation.

    Returns
    -------
    control.InterconnectedSystem
        Inputs ``yr_V, yr_h, d1..d6, w_hat1..6``; outputs the plant state and
        ``delta_e, beta_c``.
    """
    if compensation == "none":
        raise ValueError("a loop with a w_hat input needs compensation "
                         "'full' or 'naive'")
    blocks = [plant_system(perturbations, backend=backend),
              controller_system(compensation, gains, backend=backend)]
    return scheduled(ct.interconnect(
        blocks, inputs=list(LOOP_INPUTS + W_HAT),
        outputs=list(STATE_NAMES + INPUT_NAMES), name=name))
