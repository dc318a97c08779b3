"""linear_analysis.py - the loop at trim with linear tools.

Exact input-output linearisation turns the (V, h) dynamics into two chains
of integrators closed by the gains c_ik; linearising the *nonlinear*
baseline loop at the Mach 15 trim with ``ct.linearize`` must therefore give
exactly the roots of the paper's eq. (19) polynomials

    s^3 + c12 s^2 + c11 s + c10         (velocity)
    s^4 + c23 s^3 + c22 s^2 + c21 s + c20   (altitude)

This script prints them side by side, the open-loop modes, and the linear
analysis that makes sense for the NDO design.  The observer itself has no
linearisation at trim: its fractional powers |e|^(2/3), |e|^(1/2) and sign(e)
are not differentiable at zero error.  Cutting the loop at w_hat instead
gives, for each external disturbance d_i, the steady-state (DC) gain to V
and h with no compensation (the baseline) and with perfect compensation
(w_hat = w), which eq. (23) says must be zero; the naive compensation
(only where the disturbance meets the input) is shown for contrast.

Run:  python examples/linear_analysis.py
"""

import numpy as np

import ahvctl
from ahvctl.analysis.linear import (
    dc_gains,
    eigenvalue_table,
    eq23_residuals,
    name_modes,
)
from ahvctl.blocks.controllers import Gains, check_gains
from ahvctl.constants import DEFAULT_COMMAND

tp = ahvctl.trim()
print(f"Trim: alpha = {tp.states['alpha']:.6f} rad, beta = "
      f"{tp.states['beta']:.6f}, delta_e = {tp.inputs['delta_e']:.6f} rad\n")

print("Open-loop modes at trim")
for m in name_modes(ahvctl.open_loop_linearization(tp).A):
    print(f"  {m.name:13s} {m.eigenvalue.real:+11.6f} {m.eigenvalue.imag:+10.6f}j")

gains = check_gains(Gains())         # raises HurwitzError if not Hurwitz
print("\nBaseline closed loop (ct.linearize at trim) vs eq. (19) roots")
print(f"  {'eigenvalue':>26s}  {'polynomial root':>26s}  polynomial  |diff|")
for ev, root, label in eigenvalue_table(gains, tp):
    print(f"  {ev.real:+12.8f} {ev.imag:+12.8f}j  {root.real:+12.8f} "
          f"{root.imag:+12.8f}j  {label:10s}  {abs(ev - root):.1e}")

np.set_printoptions(precision=4, suppress=False, linewidth=110)
labels = [f"d{i}" for i in range(1, 7)]
for comp in ("full", "naive"):
    g = dc_gains(comp, tp)
    if comp == "full":
        print("\nDC gain from d_i to (V [ft/s], h [ft]), no compensation:")
        print("        " + "".join(f"{lb:>12s}" for lb in labels))
        for row, name in zip(g["uncompensated"], ("V", "h")):
            print(f"  {name:4s}  " + "".join(f"{v:12.4g}" for v in row))
    print(f"\nDC gain with perfect estimate, {comp} compensation:")
    print("        " + "".join(f"{lb:>12s}" for lb in labels))
    for row, name in zip(g["compensated"], ("V", "h")):
        print(f"  {name:4s}  " + "".join(f"{v:12.4g}" for v in row))

Dres, Rres = eq23_residuals(tp.x, DEFAULT_COMMAND, gains)
print(f"\neq. (23) at trim: max |C Abar^-1 D(x)| = {np.abs(Dres).max():.2e}, "
      f"max |C Abar^-1 R(yr) + yr| = {np.abs(Rres).max():.2e} ft")
