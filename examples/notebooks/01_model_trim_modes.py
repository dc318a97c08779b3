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
# %matplotlib inline
import matplotlib.pyplot as plt
import numpy as np

import ahvctl
from ahvctl.model import CONSTANT_NAMES, constants_vector, equations_of_motion

# %% [markdown]
# ## The equations, evaluated by hand
# `equations_of_motion(x, u, d, c)` is plain Python: evaluate it at a point
# with `math` functions and you get the seven derivatives.

# %%
# V, gamma, h, alpha, q, beta, beta_dot
x = [15060.0, 0.0, 110000.0, 0.03, 0.0, 0.2, 0.0]
u = [0.0, 0.2]                  # delta_e [rad], beta_c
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
modes = ahvctl.name_modes(lin.A)
for m in modes:
    print(f"{m.name:13s} {m.eigenvalue:.4g}  "
          f"wn {m.wn:.3g} rad/s  zeta {m.zeta:+.3g}")

# %% [markdown]
# ## The pole map
# The same eigenvalues in the complex plane. They span four orders of
# magnitude, so the real axis is linear only near zero (a symmetric-log
# scale); a pole right of the imaginary axis is unstable.

# %%
fig, ax = plt.subplots(figsize=(8, 3.5))
for m in modes:
    s = m.eigenvalue
    ax.plot(s.real, s.imag, "x", ms=10, mew=2,
            color="C3" if s.real > 1e-9 else "C0")
    if s.imag >= 0:
        ax.annotate(m.name, (s.real, s.imag), textcoords="offset points",
                    xytext=(6, 6))
ax.axvline(0.0, color="k", lw=0.8)
ax.axhline(0.0, color="k", lw=0.5)
ax.set_xscale("symlog", linthresh=1e-3)
ax.set_xlabel("real part [1/s]")
ax.set_ylabel("imaginary part [rad/s]")
ax.set_title("Open-loop poles at the Mach 15 trim (red: unstable)")
fig.tight_layout()

# %% [markdown]
# The short-period pole at about $+0.71$ rad/s: the airframe is
# statically unstable. A check against an independent fact: the engine
# pair must be the roots of $s^2 + 2\zeta\omega_n s + \omega_n^2$ with
# $\zeta = 0.7$, $\omega_n = 5$.

# %%
engine = sorted(np.roots([1, 2 * 0.7 * 5, 25]), key=lambda z: z.imag)
found = sorted([m.eigenvalue for m in modes if m.name == "engine"],
               key=lambda z: z.imag)
print(engine, found)
assert np.allclose(engine, found, atol=1e-6)
