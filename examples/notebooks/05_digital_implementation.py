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
# # Lesson 5 — the NDO on a flight computer
#
# A digital controller samples the state every $T_s$ seconds and holds its
# commands in between. Here you build the paper's observer as a
# discrete-time python-control block, see why the textbook (forward Euler)
# discretisation of its sign term chatters while the implicit one does
# not, and run the sampled-data loop of case II.

# %%
# %matplotlib inline
import control as ct
import matplotlib.pyplot as plt
import numpy as np

import ahvctl
from ahvctl.blocks.observer import remark3_initial_state
from ahvctl.constants import W_HAT, XBAR_NAMES

# %% [markdown]
# ## Two discrete observers, one constant disturbance
# `discrete_observer_system(method, Ts)` is an ordinary discrete
# `ct.nlsys` (`dt = Ts`), so python-control's own
# `input_output_response` simulates it. Feed it a constant, off-trim
# state and input: then $\dot{\bar x} = 0 = F + w$, and the lumped
# disturbance it must find is the constant $w = -F(x, u)$.

# %%
Ts = 0.01
trim = ahvctl.trim()
x = trim.x + np.array([20.0, 1e-3, 0.0, 2e-3, 1e-3, 0.0, 0.0])
u = trim.u + np.array([0.01, 0.05])
T = np.arange(600) * Ts
U = np.repeat(np.concatenate([x, u])[:, None], len(T), axis=1)

F = ahvctl.blocks.discrete.known_part(list(x), list(u))
w_true = -F[XBAR_NAMES.index("q")]
estimates = {}
for method in ("explicit", "implicit"):
    ndo = ahvctl.discrete_observer_system(method, Ts)
    resp = ct.input_output_response(
        ndo, T, U, remark3_initial_state(x, ndo.state_labels))
    estimates[method] = resp.outputs[W_HAT.index("w_hat5")]

fig, ax = plt.subplots(figsize=(8, 3))
for method, w5 in estimates.items():
    ax.semilogy(T, np.abs(w5 - w_true) + 1e-18, label=method)
ax.set_xlabel("time [s]")
ax.set_ylabel("|w_hat5 - w5| (q channel)")
ax.legend()
for method, w5 in estimates.items():
    print(f"{method:8s}: peak-to-peak over the last second "
          f"{np.ptp(w5[-100:]):.2e}")

# %% [markdown]
# Forward Euler makes $z_2$ jump by $\pm T_s k_2$ every sample, so the
# estimate never settles; the implicit step resolves the set-valued
# $\mathrm{Sign}(0) = [-1, 1]$ and is exact to rounding once converged.
#
# **Try it:** change `Ts` to 0.02 or 0.05. How does the explicit
# chattering scale? (Hint: the sign term enters $\hat w$ through
# $T_s^2 k_2$.)

# %% [markdown]
# ## The sampled-data loop, case II
# `simulate(..., sample_time=Ts, observer=...)` runs the discrete
# controller and observer against the continuous plant with a zero-order
# hold (the continuous loop stays the default). Forty seconds of case II:

# %%
runs = {obs: ahvctl.simulate("ndobc", t_final=40.0, perturbations=-0.25,
                             sample_time=Ts, observer=obs)
        for obs in ("explicit", "implicit")}
fig, ax = plt.subplots(2, 1, figsize=(8, 5))
window = (runs["implicit"].time >= 35.0) & (runs["implicit"].time <= 36.0)
for obs, r in runs.items():
    ax[0].plot(r.time, r.outputs["h"] - 112000.0, label=obs)
    de = np.degrees(r.outputs["delta_e"][window])
    ax[1].step(r.time[window], de - de.mean(), where="post", label=obs)
ax[0].set_ylabel("h error [ft]")
ax[0].set_xlabel("time [s]")
ax[1].set_ylabel("delta_e - its mean [deg]")
ax[1].set_xlabel("time [s] (one second, 100 samples)")
ax[0].legend()
fig.tight_layout()
for obs, r in runs.items():
    last = r.time >= 30.0
    print(f"{obs:8s}: h error at 40 s {r.outputs['h'][-1] - 112000.0:+.3g} ft,"
          f" delta_e p-p over the last 10 s "
          f"{np.ptp(r.outputs['delta_e'][last]):.2e} rad")

# %% [markdown]
# The explicit observer's chattering goes straight into the elevator
# command; the implicit one's does not. docs/digital.md has the whole
# comparison (sample times from 0.001 to 0.5 s, the Fig. 2 disturbances,
# sensor noise), made by `examples/digital_implementation.py`.
#
# **Try it:** add `delay=True` (one sample of computation time), or
# `actuators=ahvctl.ActuatorLimits()`, and find the largest `Ts` at which
# the loop still settles.
