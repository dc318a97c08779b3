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
# # Lesson 4 — swap the observer, and look at the margins
#
# The Fig. 1 loop is python-control blocks wired by signal name. Here you
# replace the paper's finite-time NDO by a linear disturbance observer,
# compare the two in the Fig. 2 disturbance study, and compute the
# stability margins of the loop at trim — which only the linear observer
# has.

# %%
# %matplotlib inline
import matplotlib.pyplot as plt
import numpy as np

import ahvctl
from ahvctl.analysis.margins import linear_observer_system, loop_margins
from ahvctl.sim.scenarios import SCENARIOS, true_lumped_disturbance

# %% [markdown]
# ## A linear disturbance observer in the loop
# `linear_observer_system()` has the NDO's signal names (states `w_hat<i>`,
# `xbar_hat_<state>`), so `closed_loop(observer=...)` takes it and
# `simulate` starts it per Remark 3.

# %%
sc = SCENARIOS["disturbance"]
kw = dict(t_final=120.0, command=sc.command, disturbance=sc.disturbance,
          breakpoints=sc.breakpoints)
ldo_loop = ahvctl.closed_loop("ndobc", observer=linear_observer_system())
runs = {
    "finite-time NDO": ahvctl.simulate("ndobc", **kw),
    "linear DO": ahvctl.simulate(loop=ldo_loop, **kw),
}
for name, r in runs.items():
    last = r.time >= 100
    print(f"{name:16s} 100-120 s: max |e_h| "
          f"{np.abs(r.outputs['h'][last] - sc.command[1]).max():8.3f} ft")

# %% [markdown]
# What the two observers see: their estimates of the lumped disturbance
# against the true one (the external disturbances as the nominal model
# sees them). Left, the altitude channel when $d_3 = 30$ ft/s steps in at
# 50 s; right, the pitch channel under the sinusoid $d_5$ from 100 s.

# %%
w = true_lumped_disturbance(runs["finite-time NDO"],
                            disturbance=sc.disturbance)
t = runs["finite-time NDO"].time
fig, ax = plt.subplots(1, 2, figsize=(9, 3.5))
for k, (i, unit, window) in enumerate(((2, "ft/s", (49.5, 53.0)),
                                       (4, "rad/s²", (99.0, 120.0)))):
    ax[k].plot(t, w[i], "k", lw=3, alpha=0.3, label="true w")
    for name, r in runs.items():
        ax[k].plot(r.time, r.outputs[f"w_hat{i + 1}"], label=name)
    ax[k].set_xlim(*window)
    ax[k].set_xlabel("time [s]")
    ax[k].set_ylabel(f"w{i + 1} [{unit}]")
ax[0].legend(loc="lower right")
fig.tight_layout()

# %% [markdown]
# Both remove the constant disturbances; the finite-time NDO converges
# exactly in finite time, the linear one asymptotically.
#
# ## Margins at trim
# Break the loop at the elevator and at the throttle, one at a time:

# %%
for point in ("input delta_e", "input beta_c"):
    for c in ("baseline", "ndobc-ldo"):
        m = loop_margins(point, c)
        print(f"{c:10s} {point:14s} "
              f"GM [{m.gain_margin_db_low:6.2f}, "
              f"{m.gain_margin_db_high:6.2f}] dB  "
              f"PM {m.phase_margin_deg:6.1f} deg  "
              f"delay {m.delay_margin_s:.3f} s")

# %% [markdown]
# **The throttle loop** tolerates only +0.29 dB: exact linearisation inverts
# the engine with high gain. Compare with the 6 dB / 45° guideline
# (docs/margins.md). **Exercise:** rerun with
# `loop_margins(point, c, actuators=ahvctl.ActuatorLimits())`: what does a
# 20 rad/s elevator actuator cost in delay margin?
