"""Code generation from the symbolic model (needs sympy; run on a cache miss).

:func:`generate_source` derives the plant's right side and the controllers'
Lie derivatives from :func:`ahvctl.model.symbolic_model` and prints them as
Python, in three flavours from one ``sympy.cse``: plain floats (the
reference), float64 arrays (compiled by numba) and float64 arrays holding
LANES samples at once (the batch engine's lanes), with the constants that describe
their layout (:func:`layout_source`), followed by the kernels of
``ahvctl/blocks/kernels.py``.  :mod:`ahvctl.model.codegen` caches the result.
"""

from __future__ import annotations

import re
from functools import lru_cache

import sympy as sp
from sympy.printing.pycode import PythonCodePrinter

from ..constants import (
    DISTURBANCE_NAMES,
    STATE_NAMES,
    THRUST_SWITCH_BETA,
    XBAR_INDEX,
)
from ..tools import lie
from . import equations as model
from .equations import ENVELOPE_STATES
from .sources import KERNEL_SOURCES, KERNELS_MARKER, PACKAGE

__all__ = ["lie_terms", "generate_source", "check_unique_names",
           "function_source", "state_calls", "x_calls_source"]


def lie_terms() -> tuple[dict[str, sp.Matrix], tuple[int, ...]]:
    """The controllers' Lie derivatives of the nominal model, symbolically.

    The input relative degrees rho_i of the outputs are derived
    (:func:`ahvctl.tools.lie.input_relative_degree`), not assumed.

    Returns
    -------
    (dict, tuple)
        ``z`` (sum rho_i), ``B`` (m), ``A`` (m x m) and ``Lp``
        (sum rho_i x 6), functions of the state and model-constant symbols;
        and the degrees (rho_1, ..., rho_m).
    """
    M = model.symbolic_model()
    x, f, g, p = M.x, M.f, M.g, M.p
    degrees = lie.input_relative_degree(f, g, M.h, x).degrees
    chains = [lie.relative_degree_chain(h_i, f, x, rho)
              for h_i, rho in zip(M.h, degrees)]
    tops = [lie.lie_derivative(chain[-1], f, x) for chain in chains]
    z = [e for chain in chains for e in chain]
    A = sp.Matrix.vstack(*[lie.lie_derivative(chain[-1], g, x)
                           for chain in chains])
    Lp = sp.Matrix.vstack(*[lie.lie_derivative(e, p, x) for e in z])
    return ({"z": sp.Matrix(z), "B": sp.Matrix(tops), "A": A, "Lp": Lp},
            tuple(degrees))


def layout_source(degrees: tuple[int, ...], nw: int) -> str:
    """Constants describing the flat output of ``lie_terms`` (emitted
    with the generated code, so that its readers never assume it)."""
    m, nz = len(degrees), sum(degrees)
    starts = tuple(sum(degrees[:i]) for i in range(m))
    sizes = {"z": nz, "B": m, "A": m * m, "Lp": nz * nw}
    bounds, k = {}, 0
    for name, n in sizes.items():
        bounds[name] = (k, k + n)
        k += n
    env_index = tuple(STATE_NAMES.index(n) for n in ENVELOPE_STATES)
    return f"""
#: Input relative degrees (rho_1, ..., rho_m) of the outputs, derived by
#: ahvctl.tools.lie.input_relative_degree.
RELATIVE_DEGREES = {degrees!r}
#: Flat lie_terms output: name -> (start, stop).  z: the linearising
#: coordinates [h_1, Lf h_1, ..., Lf^(rho_1-1) h_1, h_2, ...]; B: Lf^rho_i h_i;
#: A: the decoupling matrix, row-major; Lp: L_p of each entry of z (rows in
#: the order of z, {nw} columns).
LIE_LAYOUT = {bounds!r}
#: Length of the flat lie_terms output.
N_LIE = {k}
LIE_Z, LIE_B, LIE_A, LIE_LP = {bounds["z"][0]}, {bounds["B"][0]}, \
    {bounds["A"][0]}, {bounds["Lp"][0]}
#: First entry of each output's chain in z (also of its gains c_i0 ...).
CHAIN_START = {starts!r}
N_W = {nw}
#: Rows of xbar (the observed states) in x.
XBAR_INDEX = {tuple(XBAR_INDEX)!r}
#: Thrust branch switch (beta), ahvctl.constants.THRUST_SWITCH_BETA.
THRUST_SWITCH = {THRUST_SWITCH_BETA!r}
#: States checked against the envelope, as indices into x
#: (ahvctl.model.ENVELOPE_STATES).
ENVELOPE_INDEX = {env_index!r}
"""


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


@lru_cache(maxsize=8)
def _cse(outputs: tuple) -> tuple[list, list]:
    """``sympy.cse`` of a function's outputs (once per generation: both
    flavours and the search for the state's calls print the same one)."""
    return sp.cse(list(outputs), symbols=sp.numbered_symbols("t"),
                  optimizations="basic")


def _function_source(name: str, groups: list[tuple[str, tuple]],
                     outputs: list[sp.Expr], flavor: str = "list",
                     x_calls: tuple[str, ...] = (),
                     shared: tuple[str, ...] = ()) -> str:
    """Source of one generated function.

    ``flavor='list'``: arguments are sequences of floats (unpacked), the
    result a tuple -- fastest in plain CPython.  ``flavor='array'``:
    arguments are float64 arrays (indexed), the form numba compiles, in
    two functions: ``<name>_to(..., xc, out)`` writes the result into
    ``out`` (the fused loop's preallocated buffers: no allocation per
    call) and takes the values of the ``x_calls`` (functions of the state
    alone, e.g. ``sin(gamma)``, printed as in the list flavour) from
    ``xc``, computed once per state by ``x_calls_to`` for every function
    evaluated there; ``<name>_a(...)`` computes them and returns the result
    in a new array.  ``flavor='lanes'``: ``<name>_lanes(..., xc, out)``,
    the array flavour for LANES samples at once (see :func:`_lanes_source`;
    the groups named in ``shared`` are the same for every sample).  All
    flavours print the same ``sympy.cse`` output, so they perform the same
    floating-point operations in the same order (a call's value does not
    depend on where it is computed).  The
    ``_to`` functions are inlined into their callers (numba passes each
    array argument as seven words: the call cost the fused loop ~10 %).
    """
    printer = _Printer({"fully_qualified_modules": False,
                        "standard": "python3"})
    replacements, reduced = _cse(tuple(outputs))
    if flavor == "lanes":
        return _lanes_source(name, groups, replacements, reduced, printer,
                             x_calls, shared)
    args = ", ".join(arg for arg, _ in groups)
    x_arg = groups[0][0]
    lines = []
    if flavor == "array":
        lines += ["@_jit", f"def {name}_a({args}):",
                  "    xc = np.empty(N_XC)", f"    x_calls_to({x_arg}, xc)",
                  f"    out = np.empty({len(reduced)})",
                  f"    {name}_to({args}, xc, out)", "    return out", "", "",
                  "@_jit_inline", f"def {name}_to({args}, xc, out):"]
    else:
        lines.append(f"def {name}({args}):")

    def text(expr):
        code = printer.doprint(expr)
        if flavor == "array":
            for k, call in enumerate(x_calls):
                code = re.sub(r"(?<![\w.])" + re.escape(call), f"xc[{k}]",
                              code)
        return code
    for arg, symbols in groups:
        if flavor == "array":
            lines += [f"    {sym} = {arg}[{k}]" for k, sym in enumerate(symbols)]
        else:
            lines.append(f"    {', '.join(map(str, symbols))}, = {arg}")
    for sym, expr in replacements:
        lines.append(f"    {sym} = {text(expr)}")
    if flavor == "array":
        lines += [f"    out[{k}] = {text(e)}" for k, e in enumerate(reduced)]
    else:
        body = ",\n        ".join(printer.doprint(e) for e in reduced)
        lines.append(f"    return (\n        {body},\n    )")
    return "\n".join(lines) + "\n"


#: Samples a lane kernel evaluates at once (``*_lanes``): four float64
#: lanes fill the 256-bit vector registers of AVX2.
LANES = 4

_NAME = re.compile(r"\b[A-Za-z_]\w*\b")
_XC = re.compile(r"\bxc\[(\d+)\]")


def _lane_text(code: str, names: set, lane: int, lanes: int) -> str:
    """The printed ``code`` of one sample for lane ``lane``: each name of
    ``names`` suffixed with the lane, ``xc[k]`` read from its lane."""
    code = _XC.sub(lambda m: f"xc[{int(m.group(1)) * lanes + lane}]", code)
    return _NAME.sub(lambda m: (f"{m.group(0)}_{lane}"
                                if m.group(0) in names else m.group(0)),
                     code)


def _lanes_source(name, groups, replacements, reduced, printer, x_calls,
                  shared, lanes: int = LANES) -> str:
    """``<name>_lanes(args, xc, out)``: the array flavour of ``name`` for
    ``lanes`` samples at once.  Every argument but those of ``shared``,
    and ``xc`` and ``out``, holds its entries lane-minor (entry i of lane
    k at ``i * lanes + k``: a structure of arrays across the samples);
    each statement of the one-sample code is printed once a lane, the
    copies side by side, with the same text (so the same operations in
    the same order) on the lane's own names.  That is the form LLVM's SLP
    vectoriser packs into vector instructions: each lane's result equals
    the one-sample function's bit for bit (no fast-math: packed IEEE
    arithmetic rounds as scalar arithmetic does)."""
    args = ", ".join(arg for arg, _ in groups)
    lines = ["@_jit_inline_lanes", f"def {name}_lanes({args}, xc, out):"]
    own = {str(sym) for arg, syms in groups if arg not in shared
           for sym in syms} | {str(sym) for sym, _ in replacements}

    def text(expr):
        code = printer.doprint(expr)
        for k, call in enumerate(x_calls):
            code = re.sub(r"(?<![\w.])" + re.escape(call), f"xc[{k}]", code)
        return code
    for arg, symbols in groups:
        for k, sym in enumerate(symbols):
            if arg in shared:
                lines.append(f"    {sym} = {arg}[{k}]")
            else:
                lines += [f"    {sym}_{j} = {arg}[{k * lanes + j}]"
                          for j in range(lanes)]
    for sym, expr in replacements:
        code = text(expr)
        lines += [f"    {sym}_{j} = {_lane_text(code, own, j, lanes)}"
                  for j in range(lanes)]
    for k, e in enumerate(reduced):
        code = text(e)
        lines += [f"    out[{k * lanes + j}] = "
                  f"{_lane_text(code, own, j, lanes)}" for j in range(lanes)]
    return "\n".join(lines) + "\n"


def _state_calls(functions, x: tuple) -> tuple[str, ...]:
    """The calls of the generated functions whose arguments are states
    (``sin(gamma)``...), printed, in the order of the states."""
    printer = _Printer({"fully_qualified_modules": False,
                        "standard": "python3"})
    states = set(x)
    found = set()
    for outputs in functions:
        replacements, reduced = _cse(tuple(outputs))
        for e in [e for _, e in replacements] + list(reduced):
            for call in e.atoms(sp.Function):
                if call.args and all(a in states for a in call.args):
                    found.add(call)
    order = {s: k for k, s in enumerate(x)}
    return tuple(printer.doprint(c) for c in sorted(
        found, key=lambda c: ([order[a] for a in c.args],
                              type(c).__name__)))


def _x_calls_source(x_calls: tuple[str, ...], x: tuple) -> str:
    """``x_calls_to(x, xc)``: the state's calls, once for every function
    evaluated at it."""
    lines = ["#: Calls of functions of the state alone in rhs and lie_terms "
             "(xc of rhs_to, lie_terms_to).",
             f"X_CALLS = {x_calls!r}", f"N_XC = {len(x_calls)}", "", "",
             "@_jit_inline", "def x_calls_to(x, xc):"]
    lines += [f"    {sym} = x[{k}]" for k, sym in enumerate(x)
              if any(re.search(rf"\b{sym}\b", c) for c in x_calls)]
    lines += [f"    xc[{k}] = {c}" for k, c in enumerate(x_calls)]
    if not x_calls:
        lines.append("    pass")
    return "\n".join(lines) + "\n"


def _x_calls_lanes_source(x_calls: tuple[str, ...], x: tuple,
                          lanes: int = LANES) -> str:
    """``x_calls_lanes(x, xc)``: x_calls_to for ``lanes`` samples, x and xc
    lane-minor (as the ``*_lanes`` functions read them)."""
    used = [(k, str(sym)) for k, sym in enumerate(x)
            if any(re.search(rf"\b{sym}\b", c) for c in x_calls)]
    names = {sym for _, sym in used}
    lines = ["#: Samples of the lane kernels (*_lanes).", f"LANES = {lanes}",
             "", "", "@_jit_inline_lanes", "def x_calls_lanes(x, xc):"]
    for k, sym in used:
        lines += [f"    {sym}_{j} = x[{k * lanes + j}]" for j in range(lanes)]
    for k, c in enumerate(x_calls):
        lines += [f"    xc[{k * lanes + j}] = {_lane_text(c, names, j, lanes)}"
                  for j in range(lanes)]
    if not x_calls:
        lines.append("    pass")
    return "\n".join(lines) + "\n"


#: The generated modules' numba decorators (plain functions without numba);
#: ahvctl.design.generate's modules use it too.
JIT_PREAMBLE = '''try:
    from numba import njit as _njit
    HAVE_NUMBA = True
    # numba can cache compiled code only for functions defined in a file
    _jit = _njit(cache="__file__" in globals(), nogil=True)
    # small helpers of the fused loop, inlined into their callers
    _jit_inline = _njit(cache="__file__" in globals(), nogil=True,
                        inline="always")
    # functions that allocate nothing, compiled without numba's reference
    # counting: it would incref every array argument on entry and decref
    # it on return, which costs the fused loop more than its arithmetic
    # (the caller holds the arrays, so the callee need not)
    _jit_noref = _njit(cache="__file__" in globals(), nogil=True,
                       _nrt=False)
    # the batch engine's lane kernels (and the helpers inlined into them,
    # which keep their own error model): as _jit_noref and _jit_inline,
    # with numpy's error model (a float division by zero gives inf or nan
    # instead of raising ZeroDivisionError): without the divisor tests
    # their arithmetic is straight-line code the SLP vectoriser packs
    _jit_lanes = _njit(cache="__file__" in globals(), nogil=True,
                       _nrt=False, error_model="numpy")
    _jit_inline_lanes = _njit(cache="__file__" in globals(), nogil=True,
                              inline="always", error_model="numpy")
except ImportError:   # pragma: no cover - numba is optional
    HAVE_NUMBA = False

    def _jit(f):
        return f

    _jit_inline = _jit_noref = _jit_lanes = _jit_inline_lanes = _jit

'''

_HEADER = '''"""Generated by ahvctl.model.codegen from ahvctl.model: do not edit.

rhs, lie_terms: plain-Python reference (sequences of floats in, tuple out).
rhs_a, lie_terms_a (new arrays), rhs_to, lie_terms_to (into a given array) and
the kernels below them: the same arithmetic on float64 arrays, compiled with
numba when it is installed (see ahvctl/blocks/kernels.py).
"""
from math import copysign, cos, sin, sqrt, tan

import numpy as np

''' + JIT_PREAMBLE


def _law_finish_unrolled_source(degrees: tuple[int, ...], nw: int,
                                lanes: int = LANES) -> str:
    """``law_finish_unrolled(lt, yr, w, wo, ws, wl, gains, weights, rtol,
    res)``: ahvctl.blocks.kernels.law_finish_lanes for exactly ``lanes``
    samples, every statement printed once a lane with the indices into
    the Lie terms as numbers and the sums in local names (no index
    arithmetic, no stores between a lane's loads: straight-line code the
    SLP vectoriser packs).  The rows of ``weights`` are read once into a
    flag and two weights a row of z; the rows' terms are then taken in
    the order of z, which is law_finish_lanes' order when the rows of
    ``weights`` are distinct and ascending
    (ahvctl.sim.batch.lanes_apply keeps the others from the lanes).
    Each lane's operations are law_finish_lanes' in their order; the
    decoupled inputs are computed for every lane and kept where the
    matrix is regular (res[0:2] keeps r_1, r_2 where it is singular).
    Returns the singular lanes as bits."""
    m, nz = len(degrees), sum(degrees)
    starts = [sum(degrees[:i]) for i in range(m)]
    lie_b, lie_a = nz, nz + m
    lie_lp = nz + m + m * m
    L = lanes
    o = ["@_jit_inline_lanes",
         "def law_finish_unrolled(lt, yr, w, wo, ws, wl, gains, weights, "
         "rtol, res):"]
    for z in range(nz):
        o += [f"    has_{z} = False", f"    wa_{z} = 0.0", f"    wb_{z} = 0.0"]
    o += ["    for n in range(weights.shape[0]):",
          "        z = int(weights[n, 0])"]
    for z in range(nz):
        o += [f"        {'if' if z == 0 else 'elif'} z == {z}:",
              f"            has_{z} = True",
              f"            wa_{z} = weights[n, 1]",
              f"            wb_{z} = weights[n, 2]"]
    # r_i = -B_i - sum_k c_ik (z_k - yr_i [k = 0])
    for i in range(m):
        z = starts[i]
        o += [f"    r{i}_{k} = (-lt[{(lie_b + i) * L + k}] - gains[{z}] "
              f"* (lt[{z * L + k}] - yr[{i}]))" for k in range(L)]
        for n in range(1, degrees[i]):
            o += [f"    r{i}_{k} -= gains[{z + n}] * lt[{(z + n) * L + k}]"
                  for k in range(L)]
    for j in range(nw):
        o += [f"    w{j}_{k} = w[wo * ws + {k} * wl + {j} * ws]"
              for k in range(L)]
    for z in range(nz):
        b = (lie_lp + nw * z) * L
        o.append(f"    if has_{z}:")
        for k in range(L):
            terms = " + ".join(f"lt[{b + j * L + k}] * w{j}_{k}"
                               for j in range(nw))
            o.append(f"        lpw_{k} = {terms}")
        o += [f"        r0_{k} -= wa_{z} * lpw_{k}" for k in range(L)]
        o += [f"        r1_{k} -= wb_{z} * lpw_{k}" for k in range(L)]
    # u = A^-1 [r1, r2] (decoupled_to)
    for k in range(L):
        o += [f"    a11_{k} = lt[{lie_a * L + k}]",
              f"    a12_{k} = lt[{(lie_a + 1) * L + k}]",
              f"    a21_{k} = lt[{(lie_a + 2) * L + k}]",
              f"    a22_{k} = lt[{(lie_a + 3) * L + k}]"]
    o += [f"    det_{k} = a11_{k} * a22_{k} - a12_{k} * a21_{k}"
          for k in range(L)]
    o += [f"    ok_{k} = abs(det_{k}) > rtol * (sqrt(a11_{k} * a11_{k} + "
          f"a12_{k} * a12_{k}) * sqrt(a21_{k} * a21_{k} + a22_{k} * a22_{k}))"
          for k in range(L)]
    o += [f"    u0_{k} = (a22_{k} * r0_{k} - a12_{k} * r1_{k}) / det_{k}"
          for k in range(L)]
    o += [f"    u1_{k} = (a11_{k} * r1_{k} - a21_{k} * r0_{k}) / det_{k}"
          for k in range(L)]
    o += [f"    res[{k}] = u0_{k} if ok_{k} else r0_{k}" for k in range(L)]
    o += [f"    res[{L + k}] = u1_{k} if ok_{k} else r1_{k}"
          for k in range(L)]
    o += [f"    res[{3 * L + k}] = det_{k}" for k in range(L)]
    o.append("    singular = 0")
    for k in range(L):
        o += [f"    if not ok_{k}:", f"        singular |= {1 << k}"]
    o.append("    return singular")
    return "\n".join(o) + "\n"


def generate_source() -> str:
    """Python source of the generated functions (slow: runs sympy)."""
    M = model.symbolic_model()
    exprs, degrees = lie_terms()
    lie_flat = (list(exprs["z"]) + list(exprs["B"]) + list(exprs["A"])
                + list(exprs["Lp"]))
    x_calls = _state_calls([list(M.F), lie_flat], tuple(M.x))
    parts = [layout_source(degrees, len(DISTURBANCE_NAMES)),
             _x_calls_source(x_calls, tuple(M.x))]
    parts.append(_x_calls_lanes_source(x_calls, tuple(M.x)))
    for flavor in ("list", "array", "lanes"):
        # lanes: the disturbance is the scenario's, the same for all samples
        parts.append(_function_source(
            "rhs", [("x", M.x), ("u", M.u), ("d", M.d), ("c", M.c)],
            list(M.F), flavor, x_calls, shared=("d",)))
        parts.append(_function_source(
            "lie_terms", [("x", M.x), ("c", M.c)], lie_flat, flavor,
            x_calls))
    parts.append(_law_finish_unrolled_source(degrees,
                                             len(DISTURBANCE_NAMES)))
    kernels = []
    for name in KERNEL_SOURCES:
        text = (PACKAGE / name).read_text()
        kernels.append(text[text.index(KERNELS_MARKER):])
    source = _HEADER + "\n\n".join(parts) + "\n\n" + "\n\n".join(kernels)
    check_unique_names(source)
    return source


def check_unique_names(source: str) -> None:
    """Refuse a generated module in which a top-level name is defined twice
    (two kernel sources defining one function: numba would bind every
    caller to the last definition).

    Raises
    ------
    ahvctl.errors.AhvctlError
        Naming the names defined more than once.
    """
    import ast

    from ..errors import AhvctlError

    seen, twice = set(), []
    for node in ast.parse(source).body:
        if isinstance(node, (ast.FunctionDef, ast.ClassDef)):
            names = [node.name]
        elif isinstance(node, ast.Assign):
            names = [n.id for t in node.targets for n in ast.walk(t)
                     if isinstance(n, ast.Name)]
        else:
            continue
        for n in names:
            if n in seen and not n.startswith("_jit"):
                twice.append(n)
            seen.add(n)
    if twice:
        raise AhvctlError(f"the kernel sources {', '.join(KERNEL_SOURCES)} "
                         f"define {', '.join(sorted(set(twice)))} more than "
                         "once; rename one")


# The printers of the generated functions, for generators of other models
# (ahvctl.design prints a model of its own with them, so that the AHV
# given to it as a sympy model prints to the very code above).
function_source = _function_source
state_calls = _state_calls
x_calls_source = _x_calls_source
