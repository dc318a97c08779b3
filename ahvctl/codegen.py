"""Fast numeric functions generated from the symbolic model.

:func:`compiled` derives, once per process, everything the simulation's
inner loop needs from :func:`ahvctl.model.symbolic_model`, and turns it into
plain Python functions over floats (common subexpressions eliminated with
``sympy.cse``, ``math`` functions, no numpy inside):

``rhs(x, u, d, c) -> tuple of 7``
    ``F(x, u, d; c)``, the right side of the model.  The plant calls it with
    perturbed constants, the observer with nominal constants and ``d = 0``:
    one code path, so that with no disturbance the observer's model term is
    bit-for-bit the plant's right side (Remark 3).
``lie_terms(x, c) -> tuple of 55``
    The Lie derivatives the controllers of eq. (18) need, laid out as
    :data:`LIE_LAYOUT` describes.

Arguments are lists of Python floats (``ndarray.tolist()``), in the orders
of ``STATE_NAMES``, ``INPUT_NAMES``, ``DISTURBANCE_NAMES`` and
``CONSTANT_NAMES``.

The generated source is kept on :class:`CompiledModel` (``.source``) so that
it can be read, and it is cached on disk (keyed by a hash of the model and
generator sources and the sympy version) because deriving ``L_f^4 h`` takes
a few seconds.  Set ``AHVCTL_NO_CACHE=1`` to bypass the cache.
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import sys
import tempfile
import types
from collections.abc import Callable
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import sympy as sp
from sympy.printing.pycode import PythonCodePrinter

from . import lie, model
from .constants import THRUST_SWITCH_BETA

__all__ = ["CompiledModel", "compiled", "LIE_LAYOUT", "lie_expressions",
           "generate_source", "BACKENDS", "resolve_backend"]

#: Implementations of the blocks' inner loop: ``'numba'`` (the generated
#: array kernels compiled with numba) and ``'python'`` (the plain-Python
#: reference).
BACKENDS = ("numba", "python")

#: Slices of the flat ``lie_terms`` output.
#:
#: ``z``   (7)    linearising coordinates [h1, Lf h1, Lf^2 h1, h2, Lf h2,
#:                Lf^2 h2, Lf^3 h2]
#: ``B``   (2)    [Lf^3 h1, Lf^4 h2]
#: ``A``   (4)    decoupling matrix, row-major: [Lg Lf^2 h1 ; Lg Lf^3 h2]
#: ``Lp``  (42)   7x6 row-major: L_p of each entry of ``z`` (rows in the
#:                order of ``z``): L_p h1, L_p Lf h1, L_p Lf^2 h1, L_p h2, ...
LIE_LAYOUT = {"z": slice(0, 7), "B": slice(7, 9), "A": slice(9, 13),
              "Lp": slice(13, 55)}


def lie_expressions() -> dict[str, sp.Matrix]:
    """The controllers' Lie derivatives of the nominal model, symbolically.

    Returns
    -------
    dict
        ``z`` (7x1), ``B`` (2x1), ``A`` (2x2), ``Lp`` (7x6), functions of the
        state and model-constant symbols.
    """
    M = model.symbolic_model()
    x, f, g, p = M.x, M.f, M.g, M.p
    chains = []
    tops = []
    for h_i, rho in ((M.h[0], 3), (M.h[1], 4)):
        chain = [h_i]
        for _ in range(rho):
            chain.append(lie.lie_derivative(chain[-1], f, x))
        chains.append(chain[:rho])      # z_i = [h_i, ..., Lf^(rho-1) h_i]
        tops.append(chain[rho])         # Lf^rho h_i
    z = [e for chain in chains for e in chain]
    A = sp.Matrix.vstack(*[lie.lie_derivative(chain[-1], g, x)
                           for chain in chains])
    Lp = sp.Matrix.vstack(*[lie.lie_derivative(e, p, x) for e in z])
    return {"z": sp.Matrix(z), "B": sp.Matrix(tops), "A": A, "Lp": Lp}


class _Printer(PythonCodePrinter):
    """Python printer for float code: bare math names, (x*x) for squares."""

    def _print_Pow(self, expr, rational=False):
        base, exp = expr.as_base_exp()
        if exp.is_Integer and 2 <= int(exp) <= 4:
            b = self.parenthesize(base, sp.printing.precedence.PRECEDENCE["Mul"])
            # parenthesised: the Mul printer puts it after a "/" unbracketed
            return "(" + "*".join([b] * int(exp)) + ")"
        if exp.is_Integer and -4 <= int(exp) <= -1:
            b = self.parenthesize(base, sp.printing.precedence.PRECEDENCE["Mul"])
            return "1/(" + "*".join([b] * -int(exp)) + ")"
        return super()._print_Pow(expr, rational=rational)

    def _print_known_func(self, expr):
        # math.sin(...) -> sin(...): names are imported into the namespace.
        known = self.known_functions[expr.__class__.__name__]
        name = known.split(".")[-1]
        return "{}({})".format(name, ", ".join(map(self._print, expr.args)))


def _function_source(name: str, groups: list[tuple[str, tuple]],
                     outputs: list[sp.Expr], flavor: str = "list") -> str:
    """Source of one generated function.

    ``flavor='list'``: arguments are sequences of floats (unpacked), the
    result a tuple -- fastest in plain CPython.  ``flavor='array'``:
    arguments are float64 arrays (indexed), the result a new array --
    the form numba compiles.  Both print the same ``sympy.cse`` output, so
    they perform the same floating-point operations in the same order.
    """
    printer = _Printer({"fully_qualified_modules": False,
                        "standard": "python3"})
    replacements, reduced = sp.cse(outputs, symbols=sp.numbered_symbols("t"),
                                   optimizations="basic")
    args = ", ".join(arg for arg, _ in groups)
    lines = ["@_jit"] if flavor == "array" else []
    lines.append(f"def {name}({args}):")
    for arg, symbols in groups:
        if flavor == "array":
            lines += [f"    {sym} = {arg}[{k}]" for k, sym in enumerate(symbols)]
        else:
            lines.append(f"    {', '.join(map(str, symbols))}, = {arg}")
    for sym, expr in replacements:
        lines.append(f"    {sym} = {printer.doprint(expr)}")
    if flavor == "array":
        lines.append(f"    out = np.empty({len(reduced)})")
        lines += [f"    out[{k}] = {printer.doprint(e)}"
                  for k, e in enumerate(reduced)]
        lines.append("    return out")
    else:
        body = ",\n        ".join(printer.doprint(e) for e in reduced)
        lines.append(f"    return (\n        {body},\n    )")
    return "\n".join(lines) + "\n"


_HEADER = '''"""Generated by ahvctl.codegen from ahvctl.model: do not edit.

rhs, lie_terms: plain-Python reference (sequences of floats in, tuple out).
rhs_a, lie_terms_a and the kernels below them: the same arithmetic on float64
arrays, compiled with numba when it is installed (see ahvctl/_kernels.py).
"""
from math import copysign, cos, sin, sqrt, tan

import numpy as np

try:
    from numba import njit as _njit
    HAVE_NUMBA = True
    # numba can cache compiled code only for functions defined in a file
    _jit = _njit(cache="__file__" in globals(), nogil=True)
except ImportError:   # pragma: no cover - numba is optional
    HAVE_NUMBA = False

    def _jit(f):
        return f

'''


def generate_source() -> str:
    """Python source of the generated functions (slow: runs sympy)."""
    M = model.symbolic_model()
    lie_exprs = lie_expressions()
    lie_flat = (list(lie_exprs["z"]) + list(lie_exprs["B"])
                + list(lie_exprs["A"]) + list(lie_exprs["Lp"]))
    parts = []
    for flavor, suffix in (("list", ""), ("array", "_a")):
        parts.append(_function_source(
            "rhs" + suffix, [("x", M.x), ("u", M.u), ("d", M.d), ("c", M.c)],
            list(M.F), flavor))
        parts.append(_function_source(
            "lie_terms" + suffix, [("x", M.x), ("c", M.c)], lie_flat, flavor))
    kernels = (Path(__file__).resolve().parent / "_kernels.py").read_text()
    kernels = kernels[kernels.index("# --- kernels ---"):]
    kernels = kernels.replace("THRUST_SWITCH = 1.0",
                              f"THRUST_SWITCH = {THRUST_SWITCH_BETA!r}")
    return _HEADER + "\n\n".join(parts) + "\n\n" + kernels


@dataclass(frozen=True)
class CompiledModel:
    """Generated numeric functions of the model (see module docstring).

    ``rhs`` and ``lie_terms`` are the plain-Python reference; ``module`` is
    the whole generated module, with the array versions and the kernels
    (numba-compiled when ``module.HAVE_NUMBA``).
    """

    rhs: Callable
    lie_terms: Callable
    source: str
    module: types.ModuleType


def _cache_key() -> str:
    here = Path(__file__).resolve().parent
    h = hashlib.sha256(sp.__version__.encode())
    for name in ("model.py", "codegen.py", "lie.py", "constants.py",
                 "_kernels.py"):
        h.update((here / name).read_bytes())
    return h.hexdigest()[:20]


def _cache_dir() -> Path:
    root = os.environ.get("XDG_CACHE_HOME") or os.path.join(
        os.path.expanduser("~"), ".cache")
    return Path(root) / "ahvctl"


def _write_atomic(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.NamedTemporaryFile("w", dir=path.parent, delete=False,
                                     suffix=".tmp") as fh:
        fh.write(text)
    os.replace(fh.name, path)


def _load_module() -> types.ModuleType:
    """Import the generated module from the cache (writing it first).

    A file-backed module lets numba cache its compiled code next to it.
    Without a writable cache (or with ``AHVCTL_NO_CACHE=1``) the source is
    generated and executed in memory.
    """
    name = f"ahvctl_generated_{_cache_key()}"
    if not os.environ.get("AHVCTL_NO_CACHE"):
        path = _cache_dir() / f"{name}.py"
        try:
            if not path.exists():
                _write_atomic(path, generate_source())
            spec = importlib.util.spec_from_file_location(name, path)
            module = importlib.util.module_from_spec(spec)
            sys.modules[name] = module      # numba's cache looks it up
            spec.loader.exec_module(module)
            return module
        except OSError:     # read-only home: do without the cache
            pass
    module = types.ModuleType(name)
    module.__dict__["__source__"] = generate_source()
    exec(compile(module.__source__, f"<{name}>", "exec"),  # noqa: S102
         module.__dict__)
    return module


@cache
def compiled() -> CompiledModel:
    """The generated functions, built once per process."""
    module = _load_module()
    source = getattr(module, "__source__", None)
    if source is None:
        source = Path(module.__file__).read_text()
    return CompiledModel(rhs=module.rhs, lie_terms=module.lie_terms,
                         source=source, module=module)


def resolve_backend(backend: str | None = None) -> str:
    """The backend to use: the one asked for, or the default.

    The default is ``'numba'`` when numba is installed, else ``'python'``;
    the environment variable ``AHVCTL_BACKEND`` overrides it.

    Raises
    ------
    ValueError
        For an unknown name, or ``'numba'`` without numba installed.
    """
    if backend is None:
        backend = os.environ.get("AHVCTL_BACKEND") or (
            "numba" if compiled().module.HAVE_NUMBA else "python")
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; valid: "
                         f"{', '.join(BACKENDS)}")
    if backend == "numba" and not compiled().module.HAVE_NUMBA:
        raise ValueError("backend 'numba' needs numba (pip install numba); "
                         "use backend='python'")
    return backend
