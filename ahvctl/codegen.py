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
import os
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import sympy as sp
from sympy.printing.pycode import PythonCodePrinter

from . import lie, model
from .constants import DISTURBANCE_NAMES, INPUT_NAMES, STATE_NAMES

__all__ = [
    "LIE_LAYOUT",
    "CompiledModel",
    "compiled",
    "generate_source",
    "lie_expressions",
]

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
                     outputs: list[sp.Expr]) -> str:
    printer = _Printer({"fully_qualified_modules": False,
                        "standard": "python3"})
    replacements, reduced = sp.cse(outputs, symbols=sp.numbered_symbols("t"),
                                   optimizations="basic")
    args = ", ".join(arg for arg, _ in groups)
    lines = [f"def {name}({args}):"]
    for arg, symbols in groups:
        lines.append(f"    {', '.join(map(str, symbols))}, = {arg}")
    for sym, expr in replacements:
        lines.append(f"    {sym} = {printer.doprint(expr)}")
    body = ",\n        ".join(printer.doprint(e) for e in reduced)
    lines.append(f"    return (\n        {body},\n    )")
    return "\n".join(lines) + "\n"


def generate_source() -> str:
    """Python source of the generated functions (slow: runs sympy)."""
    M = model.symbolic_model()
    lie_exprs = lie_expressions()
    lie_flat = (list(lie_exprs["z"]) + list(lie_exprs["B"])
                + list(lie_exprs["A"]) + list(lie_exprs["Lp"]))
    header = ('"""Generated by ahvctl.codegen from ahvctl.model: '
              'do not edit."""\nfrom math import sin, cos, tan, sqrt\n\n')
    return header + "\n\n".join([
        _function_source("rhs", [("x", M.x), ("u", M.u), ("d", M.d),
                                 ("c", M.c)], list(M.F)),
        _function_source("lie_terms", [("x", M.x), ("c", M.c)], lie_flat),
    ])


@dataclass(frozen=True)
class CompiledModel:
    """Generated numeric functions of the model (see module docstring)."""

    rhs: Callable
    lie_terms: Callable
    source: str


def _cache_key() -> str:
    here = Path(__file__).resolve().parent
    h = hashlib.sha256(sp.__version__.encode())
    for name in ("model.py", "codegen.py", "lie.py", "constants.py"):
        h.update((here / name).read_bytes())
    return h.hexdigest()[:20]


def _cache_dir() -> Path:
    root = os.environ.get("XDG_CACHE_HOME") or os.path.join(
        os.path.expanduser("~"), ".cache")
    return Path(root) / "ahvctl"


def _load_or_generate() -> str:
    if os.environ.get("AHVCTL_NO_CACHE"):
        return generate_source()
    path = _cache_dir() / f"generated_{_cache_key()}.py"
    try:
        return path.read_text()
    except OSError:
        pass
    source = generate_source()
    try:    # atomic write, so that parallel processes never see half a file
        path.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile("w", dir=path.parent, delete=False,
                                         suffix=".tmp") as fh:
            fh.write(source)
        os.replace(fh.name, path)
    except OSError:     # read-only home: just do without the cache
        pass
    return source


@cache
def compiled() -> CompiledModel:
    """The generated functions, built once per process."""
    source = _load_or_generate()
    namespace: dict = {}
    exec(compile(source, "<ahvctl.generated>", "exec"), namespace)  # noqa: S102 - our own generated code
    return CompiledModel(rhs=namespace["rhs"],
                         lie_terms=namespace["lie_terms"], source=source)


# Names exported for introspection / tests.
_ARG_NAMES = {"x": STATE_NAMES, "u": INPUT_NAMES, "d": DISTURBANCE_NAMES,
              "c": model.CONSTANT_NAMES}
