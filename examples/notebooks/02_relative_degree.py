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
# # Lesson 2 — relative degree, and why the disturbances are mismatched
#
# The paper writes the model as $\dot x = f(x) + g(x)u + p\,w$,
# $y = h(x) = [V, h]$ (eq. 12). The *input relative degree* $\rho_i$ of an
# output is the number of times it must be differentiated before the input
# appears (Definition 1); the *disturbance relative degree* $\nu_i$ the same
# for $w$ (Definition 2). If $\nu_i < \rho_i$ the disturbance acts on the
# output "before" the input can: it is **mismatched**, and no control law can
# cancel it at the point where it enters.

# %%
import textwrap

import sympy as sp

from ahvctl.tools import lie
from ahvctl.model import symbolic_model

M = symbolic_model()
print(M.x)

# %% [markdown]
# ## A small example first
# For $\dot x_1 = x_2 + w$, $\dot x_2 = u$, $y = x_1$: the input needs two
# derivatives, the disturbance one — mismatched.

# %%
x1, x2 = sp.symbols("x1 x2")
f = sp.Matrix([x2, 0])
g = sp.Matrix([0, 1])
p = sp.Matrix([1, 0])
print(lie.input_relative_degree(f, g, [x1], [x1, x2]).degrees,
      lie.disturbance_relative_degree(f, p, [x1], [x1, x2]))

# %% [markdown]
# ## The vehicle
# The same functions on the AHV model (symbolic; a few seconds):

# %%
ird = lie.input_relative_degree(M.f, M.g, M.h, M.x)
print("input relative degrees of (V, h):", ird.degrees)
cls = lie.classify_disturbance(M.f, M.g, M.p, M.h, M.x)
print(cls.kind)
print(textwrap.fill(cls.reason, 78))

# %% [markdown]
# $\rho = (3, 4)$ but the disturbances reach $V$ and $h$ after one
# derivative: mismatched. This is why the paper needs the gain $\Gamma(x)$
# of eq. (18) instead of simply subtracting $\hat w$ at the input.
#
# **Exercise.** Which disturbance components reach $h$ at each level
# $L_p L_f^k h$, $k = 0 \ldots 3$? The generated Lie terms hold the rows
# of $L_p$ for every entry of the linearising coordinates $z$; evaluate
# them at trim (numerically: symbolic simplification of the deeper
# levels takes minutes).

# %%
# %matplotlib inline
import matplotlib.pyplot as plt
import numpy as np

import ahvctl
from ahvctl.model import branch_constants
from ahvctl.model.codegen import compiled, lie_layout

tp = ahvctl.trim()
T = np.array(compiled().lie_terms(tp.x.tolist(), branch_constants()[0]))
Lp = T[lie_layout()["Lp"]].reshape(7, 6)
for k in range(4):                      # z[3 + k] = L_f^k h
    row = Lp[3 + k]
    big = np.abs(row) > 1e-9 * np.abs(row).max()
    print(f"L_p L_f^{k} h: w components {[j + 1 for j in range(6) if big[j]]}")

# %% [markdown]
# ## Where w enters, as a picture
# Each row of $L_p$ is one level $L_f^k y$ of the linearising coordinates
# $z$ (three for $V$, four for $h$); a coloured cell says that component
# $w_j$ of the disturbance appears in that derivative of the output. Both
# outputs see $w$ already at their first derivative ($k = 0$), while the
# input appears only in the last one: the disturbance is mismatched.

# %%
rows = [f"$L_f^{k} V$" for k in range(3)] + [f"$L_f^{k} h$" for k in range(4)]
mag = np.abs(Lp) / np.abs(Lp).max(axis=1, keepdims=True)   # per row
with np.errstate(divide="ignore"):
    shown = np.log10(np.where(mag > 1e-9, mag, np.nan))
fig, ax = plt.subplots(figsize=(6.5, 4))
im = ax.imshow(shown, cmap="viridis", vmin=-9, vmax=0)
ax.set_xticks(range(6), [f"$w_{j + 1}$" for j in range(6)])
ax.set_yticks(range(7), [f"$L_p$ of {r}" for r in rows])
ax.axhline(2.5, color="k", lw=1.5)     # V above, h below
fig.colorbar(im, ax=ax, label="log10 |entry| / row's largest (blank: 0)")
ax.set_title("Which disturbance reaches which derivative (at trim)")
fig.tight_layout()
