"""relative_degree.py - matched or mismatched? The paper's Definitions 1-2.

The input relative degree (IRD) of an output counts how often it must be
differentiated before a control appears; the disturbance relative degree
(DRD) does the same for the disturbance.  A disturbance is *mismatched*
when some DRD is lower than some IRD: it reaches the output before the
control can act against it, so plain input-channel cancellation (the
"naive" compensation) cannot remove it.

This script classifies the paper's illustrative pair (eq. 10) and the AHV
model itself, computing everything from the sympy models with
``ahvctl.tools.lie``; the decoupling matrix is checked at the Mach 15 trim.

Run:  python examples/relative_degree.py
"""

import numpy as np
import sympy as sp

import ahvctl
from ahvctl.tools import lie

# --- The paper's eq. (10) pair ------------------------------------------
x1, x2 = sp.symbols("x1 x2", real=True)
X = [x1, x2]
pairs = {
    "(10a) x1' = atan(x2) + w, x2' = u": (
        sp.Matrix([sp.atan(x2), 0]), sp.Matrix([0, 1]), sp.Matrix([1, 0])),
    "(10b) x1' = atan(x2), x2' = u + w": (
        sp.Matrix([sp.atan(x2), 0]), sp.Matrix([0, 1]), sp.Matrix([0, 1])),
}
for label, (f, g, p) in pairs.items():
    c = lie.classify_disturbance(f, g, p, [x1], X, point={x2: 0.0})
    print(f"{label:36s} IRD {c.input_degrees}, DRD {c.disturbance_degrees}: "
          f"{c.kind}")

# --- The AHV -------------------------------------------------------------
M = ahvctl.symbolic_model()
tp = ahvctl.trim()
point = {**dict(zip(M.x, tp.x)),
         **dict(zip(M.c, ahvctl.model.constants_vector()))}
ird = lie.input_relative_degree(M.f, M.g, M.h, M.x, point=point)
c = lie.classify_disturbance(M.f, M.g, M.p, M.h, M.x, point=point)
A = np.array(sp.Matrix(ird.decoupling_matrix).subs(point), dtype=float)
print(f"\nAHV, outputs (V, h): IRD {ird.degrees}, DRD "
      f"{c.disturbance_degrees}: {c.kind}")
print(f"  {ird.degrees[0]} + {ird.degrees[1]} = {sum(ird.degrees)} = n: "
      "input-output linearisation leaves no zero dynamics")
with np.printoptions(precision=4):
    print(f"  decoupling matrix A(x) at trim:\n{A}\n  det = "
          f"{np.linalg.det(A):.4g} (nonsingular)")
