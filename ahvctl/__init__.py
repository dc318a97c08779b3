"""ahvctl: NDO-based robust flight control of an airbreathing hypersonic vehicle.

A python-control toolbox for the design of J. Yang, S. Li, C. Sun, L. Guo,
"Nonlinear-Disturbance-Observer-Based Robust Flight Control for Airbreathing
Hypersonic Vehicles", IEEE TAES 49(2), 2013.

Modules
-------
constants     nominal constants and the paper's gains, with units and source
model         the symbolic nominal model (the only place the physics is written)
lie           Lie derivatives and relative degrees of control-affine models
codegen       fast numeric functions generated from the model
plant         the plant block (``ct.nlsys``)
trim          level-flight trim with ``ct.find_operating_point``
linear        linearisation at trim, modes, controllability
solvers       fixed-step RK4 for ``ct.input_output_response``
observer      the finite-time NDO block (eq. 15)
controllers   baseline NDI, NDOBC and naive compensation blocks (eq. 18)
loop          the Fig. 1 interconnect
simulate      runs from trim
errors        SimulationError, EnvelopeError
"""

from .constants import (
    CRUISE,
    DISTURBANCE_NAMES,
    INPUT_NAMES,
    NOMINAL,
    OUTPUT_NAMES,
    PERTURBATION_NAMES,
    STATE_NAMES,
)
from .lie import (
    SingularDecouplingError,
    classify_disturbance,
    disturbance_relative_degree,
    input_relative_degree,
    lie_derivative,
)
from .linear import (
    controllability_rank,
    linearize_scaled,
    name_modes,
    open_loop_linearization,
)
from .model import equations_of_motion, symbolic_model
from .observer import observer_system, remark3_initial_state
from .plant import plant_system
from .simulate import simulate
from .solvers import RK4
from .trim import Trim, TrimError, trim

__version__ = "0.1.0"

__all__ = [
    "CRUISE",
    "DISTURBANCE_NAMES",
    "INPUT_NAMES",
    "NOMINAL",
    "OUTPUT_NAMES",
    "PERTURBATION_NAMES",
    "RK4",
    "STATE_NAMES",
    "SingularDecouplingError",
    "Trim",
    "TrimError",
    "classify_disturbance",
    "controllability_rank",
    "disturbance_relative_degree",
    "equations_of_motion",
    "input_relative_degree",
    "lie_derivative",
    "linearize_scaled",
    "name_modes",
    "open_loop_linearization",
    "plant_system",
    "symbolic_model",
    "trim",
]
