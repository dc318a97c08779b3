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
# # Lesson 3 — design your own gains
#
# The gains $c_{ik}$ of the paper's law are yours to choose. Exact
# linearisation turns the closed loop into two chains of
# integrators, closed by the gains of eq. (18):
# $V/y_{r,V} = c_{10}/(s^3 + c_{12}s^2 + c_{11}s + c_{10})$ and
# $h/y_{r,h} = c_{20}/(s^4 + c_{23}s^3 + c_{22}s^2 + c_{21}s + c_{20})$.
# So choosing the gains is pole placement. Here you place the poles, check
# them against `ct.linearize` of the *nonlinear* loop, and simulate.

# %%
# %matplotlib inline
import matplotlib.pyplot as plt
import numpy as np

import ahvctl
from ahvctl.blocks.controllers import Gains

# %% [markdown]
# ## Poles → gains
# Pick closed-loop poles for each channel; `np.poly` gives the polynomial.

# %%
v_poles = [-0.6, -0.7, -0.8]
h_poles = [-0.5, -0.6, -0.7, -0.8]
cv, ch = np.poly(v_poles).tolist(), np.poly(h_poles).tolist()
mine = Gains(c10=cv[3], c11=cv[2], c12=cv[1],
             c20=ch[4], c21=ch[3], c22=ch[2], c23=ch[1])
ahvctl.check_gains(mine)        # raises HurwitzError for unstable choices
print(mine)

# %% [markdown]
# ## The nonlinear loop's eigenvalues are your poles
# `eigenvalue_table` linearises the baseline loop (plant + NDI) with
# `ct.linearize` and matches its eigenvalues to the roots you chose.

# %%
table = ahvctl.eigenvalue_table(mine)
for ev, root, chan in table:
    print(f"{chan:8s} root {root.real:+.3f}   "
          f"eigenvalue {ev.real:+.6f}{ev.imag:+.1e}j")
assert max(abs(ev - root) for ev, root, _ in table) < 1e-5

# %% [markdown]
# **Exercise.** Try a pole at $+0.1$: what does `check_gains` say?

# %%
try:
    ahvctl.check_gains(Gains(c10=-0.1))
except ahvctl.HurwitzError as exc:
    print("refused:", exc)

# %% [markdown]
# ## Simulate: your gains against the paper's
# A 40 s run with the paper's commands; the faster poles settle sooner.

# %%
from ahvctl.sim.metrics import run_metrics

runs = {}
for name, gains in (("paper", Gains()), ("mine", mine)):
    loop = ahvctl.closed_loop("baseline", gains=gains)
    runs[name] = r = ahvctl.simulate(loop=loop, t_final=40.0)
    m = run_metrics(r, (15180.0, 112000.0))
    print(f"{name:6s} settle V {m.settle_V:5.1f} s, "
          f"settle h {m.settle_h:5.1f} s, "
          f"peak |delta_e| {m.peak_abs_delta_e:.3f} rad")

# %% [markdown]
# The step responses: the commands are raw steps of +120 ft/s and
# +2,000 ft at t = 0, and the linearised loop follows the reference model
# your poles define.

# %%
fig, ax = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
for name, r in runs.items():
    ax[0].plot(r.time, r.outputs["V"], label=f"{name} gains")
    ax[1].plot(r.time, r.outputs["h"], label=f"{name} gains")
    ax[2].plot(r.time, np.degrees(r.outputs["delta_e"]))
ax[0].axhline(15180.0, color="k", ls=":", lw=0.8)
ax[1].axhline(112000.0, color="k", ls=":", lw=0.8)
ax[0].set_ylabel("V [ft/s]")
ax[1].set_ylabel("h [ft]")
ax[2].set_ylabel("delta_e [deg]")
ax[2].set_xlabel("time [s]")
ax[0].legend()
fig.tight_layout()
