"""fig1_loop.py - the closed loop of the paper's Fig. 1, built and run.

This example builds the loop of Yang, Li, Sun & Guo (2013), Fig. 1, from its
three python-control blocks -- the AHV plant, the finite-time disturbance
observer (eq. 15) and the composite NDOBC law (eq. 18) -- prints how they
are wired, and runs a short disturbed simulation from the Mach 15 trim:

* t = 0: commands V = 15,180 ft/s and h = 112,000 ft (raw steps);
* t = 5 s: constant disturbances d1 = -5 ft/s^2 and d3 = 30 ft/s.

The baseline NDI is run beside it.  The plot shows the tracking of both and
the observer's estimates against the true lumped disturbance.

Run:  python examples/fig1_loop.py [--t-final S] [--out FILE.png]
"""

import argparse
import os

import matplotlib.pyplot as plt
import numpy as np

import ahvctl
from ahvctl.analysis.linear import lumped_disturbance_map
from ahvctl.constants import DEFAULT_COMMAND
from ahvctl.sim.loop import DIAGRAM, closed_loop
from ahvctl.sim.simulate import simulate

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--t-final", type=float, default=60.0)
parser.add_argument("--out", default=None, help="save the figure here")
args = parser.parse_args()

# --- Build ---------------------------------------------------------------
loop = closed_loop("ndobc")
print(DIAGRAM)
print(loop)             # python-control lists blocks, signals, connections
print(f"\nstates: {loop.nstates} (plant 7 + observer 18), "
      f"inputs: {', '.join(loop.input_labels)}")


# --- Simulate ------------------------------------------------------------
def disturbance(T):
    """d(t) on the grid T: d1 = -5 ft/s^2 and d3 = 30 ft/s from t = 5 s."""
    d = np.zeros((6, len(T)))
    d[0] = np.where(T >= 5.0, -5.0, 0.0)
    d[2] = np.where(T >= 5.0, 30.0, 0.0)
    return d


runs = {name: simulate(name, t_final=args.t_final, disturbance=disturbance)
        for name in ("ndobc", "baseline")}


yr_V, yr_h = DEFAULT_COMMAND          # the paper's commands
for name, r in runs.items():
    print(f"{name:9s} end errors: V {r.outputs['V'][-1] - yr_V:+9.4f} ft/s, "
          f"h {r.outputs['h'][-1] - yr_h:+9.3f} ft")

# --- Plot ----------------------------------------------------------------
t = runs["ndobc"].time
w_true = lumped_disturbance_map() @ disturbance(t)
fig, ax = plt.subplots(2, 2, figsize=(10, 6), sharex=True)
for name, style in (("ndobc", "-"), ("baseline", "--")):
    r = runs[name]
    ax[0, 0].plot(t, r.outputs["V"], style, label=name)
    ax[0, 1].plot(t, r.outputs["h"], style, label=name)
ax[0, 0].axhline(yr_V, ls="-.", c="k", lw=0.8, label="command")
ax[0, 1].axhline(yr_h, ls="-.", c="k", lw=0.8, label="command")
for k, (i, unit) in enumerate(((1, "ft/s$^2$"), (3, "ft/s"))):
    a = ax[1, k]
    a.plot(t, w_true[i - 1], "k-", lw=2, alpha=0.4, label=f"$w_{i}$")
    a.plot(t, runs["ndobc"].outputs[f"w_hat{i}"], "C0-", label=rf"$\hat w_{i}$")
    a.set_ylabel(f"$w_{i}$ [{unit}]")
    a.legend()
ax[0, 0].set_ylabel("V [ft/s]")
ax[0, 1].set_ylabel("h [ft]")
ax[0, 0].legend()
for a in ax[1]:
    a.set_xlabel("time [s]")
fig.suptitle(f"Fig. 1 loop (ahvctl {ahvctl.__version__}): NDOBC vs baseline")
fig.tight_layout()
if args.out:
    fig.savefig(args.out, dpi=120)
if "AHVCTL_TEST_EXAMPLES" not in os.environ and not args.out:
    plt.show()
