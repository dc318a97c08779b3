"""The AHV model, written once, and what derives from it.

* :mod:`~ahvctl.model.equations` -- the equations of motion (one pure
  function, evaluated with sympy or floats), the constants vector and its
  perturbations, the thrust branches, the envelope, the symbolic model
  f, g, p, h;
* :mod:`~ahvctl.model.generate` -- Python source of the right side and the
  Lie derivatives, printed from the symbolic model (sympy);
* :mod:`~ahvctl.model.codegen` -- the generated module, cached on disk
  and compiled with numba;
* :mod:`~ahvctl.model.numeric` -- the generated model evaluated on floats
  (nominal right side, Lie terms, lumped disturbance).

``from ahvctl.model import X`` gives the names of ``equations`` and
``numeric``.
"""

from ..tools.decoupling import decoupling_singular  # noqa: F401
from .equations import *  # noqa: F401,F403
from .equations import __all__ as _eq_all
from .numeric import *  # noqa: F401,F403
from .numeric import __all__ as _num_all

__all__ = list(_eq_all) + list(_num_all) + ["decoupling_singular"]
