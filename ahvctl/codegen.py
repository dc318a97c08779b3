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
    h = hashlib.sha256(_sympy_version().encode())
    for name in ("model.py", "codegen.py", "_generate.py", "lie.py",
                 "constants.py", "_kernels.py"):
        h.update((here / name).read_bytes())
    return h.hexdigest()[:20]


def _sympy_version() -> str:
    from importlib.metadata import PackageNotFoundError, version
    try:
        return version("sympy")
    except PackageNotFoundError:    # pragma: no cover
        return "unknown"


def generate_source() -> str:
    """Python source of the generated module (slow: runs sympy)."""
    from ._generate import generate_source as _generate
    return _generate()


def lie_expressions():
    """The controllers' Lie derivatives, symbolically (see ``_generate``)."""
    from ._generate import lie_expressions as _lie
    return _lie()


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
