"""The files the generated module is made from (no imports: read by
:mod:`ahvctl.model.codegen` for the cache key without loading sympy)."""

from pathlib import Path

__all__ = ["KERNELS_MARKER", "PACKAGE", "KERNEL_SOURCES", "SOURCES"]

#: Line of each kernel source after which its kernels are copied.
KERNELS_MARKER = "# --- kernels ---"
#: The package's root directory.
PACKAGE = Path(__file__).resolve().parent.parent
#: Files (relative to the package) whose kernels are copied into the
#: generated module, in order: the maths library's pow written out (for
#: the lanes), the blocks' kernels, the fault profiles, the implicit NDO's
#: step, the rival controllers' laws, then the fused loop of the batch
#: engine, which calls them, and its lanes.  They are read as text, not
#: imported: numba's disk cache tracks only the file a function is
#: defined in (see ahvctl/blocks/kernels.py).
KERNEL_SOURCES = ("tools/pow_kernel.py", "blocks/kernels.py",
                  "blocks/faults.py", "blocks/discrete.py",
                  "blocks/rival_kernels.py", "sim/fused.py", "sim/lanes.py")
#: Files whose text determines the generated module (its cache key).
SOURCES = ("model/equations.py", "model/codegen.py", "model/generate.py",
           "tools/lie.py", "constants.py") + KERNEL_SOURCES
