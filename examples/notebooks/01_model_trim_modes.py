# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # Lesson 1 — the model, its trim and its open-loop modes
#
# The longitudinal model of the airbreathing hypersonic vehicle (Yang, Li,
# Sun & Guo 2013, eqs. 1–6) has seven states: speed $V$, flight-path angle
# $\gamma$, altitude $h$, angle of attack $\alpha$, pitch rate $q$ and the
# engine's throttle state $\beta$, $\dot\beta$. In `ahvctl` it is written
# once, as one pure function, and everything else is generated from it.
#
# In this lesson you will: trim the vehicle in level flight at Mach 15,
# linearise it there with python-control, and name its modes.

# %%
import numpy as np

import ahvctl
from ahvctl.model import CONSTANT_NAMES, constants_vector, equations_of_motion

# %% [markdown]
# ## The equations, evaluated by hand
# `equations_of_motion(x, u, d, c)` is plain Python: evaluate it at a point
# with `math` functions and you get the seven derivatives.

# %%
x = [15060.0, 0.0, 110000.0, 0.03, 0.0, 0.2, 0.0]   # V, gamma, h, alpha, q, beta, beta_dot
u = [0.0, 0.2]                                      # delta_e [rad], beta_c
c = dict(zip(CONSTANT_NAMES, constants_vector()))
print([f"{v:.4g}" for v in equations_of_motion(x, u, [0.0] * 6, c)])

# %% [markdown]
# ## Trim
# `ahvctl.trim()` solves $\dot V = \dot\gamma = \dot q = \ddot\beta = 0$ in
# level flight with `ct.find_operating_point`.

# %%
tp = ahvctl.trim()
print(tp.states)
print(tp.inputs, "residual", tp.residual)

# %% [markdown]
# **Exercise.** Trim at 14,500 ft/s and 108,000 ft. Which way does $\alpha$
# move, and why (think of the lift needed at a lower dynamic pressure)?

# %%
print(ahvctl.trim(14500.0, 108000.0).states["alpha"])

# %% [markdown]
# ## Linearisation and modes
# `open_loop_linearization` calls `ct.linearize` with per-state scaling
# (the states span nine orders of magnitude); `name_modes` names each
# eigenvalue by its mode shape.

# %%
lin = ahvctl.open_loop_linearization(tp)
for m in ahvctl.name_modes(lin.A):
    print(f"{m.name:13s} {m.eigenvalue:.4g}  wn {m.wn:.3g} rad/s  zeta {m.zeta:+.3g}")

# %% [markdown]
# The short-period pole at about $+0.71$ rad/s: the airframe is
# statically unstable. A check against an independent fact: the engine
# pair must be the roots of $s^2 + 2\zeta\omega_n s + \omega_n^2$ with
# $\zeta = 0.7$, $\omega_n = 5$.

# %%
engine = sorted(np.roots([1, 2 * 0.7 * 5, 25]), key=lambda z: z.imag)
found = sorted([m.eigenvalue for m in ahvctl.name_modes(lin.A) if m.name == "engine"],
               key=lambda z: z.imag)
print(engine, found)
assert np.allclose(engine, found, atol=1e-6)
