"""custom_observer.py - swap in your own disturbance observer.

The Fig. 1 loop is three python-control blocks wired by signal name, so a
different observer is one more ``ct.nlsys`` with the same signals.  This
script replaces the paper's finite-time NDO (eq. 15) by a *linear*
disturbance observer, channel by channel on xbar = [V, gamma, h, alpha, q,
beta_dot]:

    xbar_hat' = fbar(x) + gbar(x) u + w_hat + l1 (xbar - xbar_hat)
    w_hat'    = l2 (xbar - xbar_hat)

(estimation error poles at s^2 + l1 s + l2, here a double pole at -5 rad/s),
keeps the paper's plant and NDOBC law, joins them with ``ct.interconnect``
and runs the Fig. 2 disturbance study with both observers.  Its states are
named ``w_hat<i>`` and ``xbar_hat_<state>``, so ``ahvctl.simulate`` starts it
per Remark 3 (xbar_hat = xbar, w_hat = 0) like the NDO.

Run:  python examples/custom_observer.py [--t-final S] [--out FILE.png]
"""

import argparse
import os

import control as ct
import matplotlib.pyplot as plt
import numpy as np

import ahvctl
from ahvctl.constants import (
    COMMAND_NAMES,
    DISTURBANCE_NAMES,
    INPUT_NAMES,
    STATE_NAMES,
    W_HAT,
    XBAR_HAT,
    XBAR_INDEX,
)
from ahvctl.model import branch_constants, branch_index
from ahvctl.model.codegen import compiled
from ahvctl.sim.scenarios import SCENARIOS

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--t-final", type=float, default=150.0)
parser.add_argument("--out", default=None, help="save the figure here")
args = parser.parse_args()

# --- The new block: a linear disturbance observer ------------------------
rhs = compiled().rhs                      # the model's generated right side
NOMINAL = branch_constants()              # nominal constants, both branches
ROWS = list(XBAR_INDEX)                   # xbar in x


def ldo_update(t, z, u, params):
    """z = [w_hat (6), xbar_hat (6)]; u = [plant state (7), delta_e, beta_c]."""
    x, uc = u[:7].tolist(), u[7:9].tolist()
    F = rhs(x, uc, [0.0] * 6, NOMINAL[branch_index(x[5])])
    w_hat, xbar_hat = z[:6], z[6:]
    e = np.array([x[j] for j in ROWS]) - xbar_hat
    l1, l2 = params["ldo_l1"], params["ldo_l2"]
    return np.concatenate([l2 * e, np.array([F[j] for j in ROWS]) + w_hat
                           + l1 * e])


ldo = ct.nlsys(ldo_update, None, name="ldo", states=list(W_HAT + XBAR_HAT),
               inputs=list(STATE_NAMES + INPUT_NAMES),
               outputs=list(W_HAT + XBAR_HAT),
               params={"ldo_l1": 10.0, "ldo_l2": 25.0})   # (s + 5)^2

# --- Fig. 1 with the new observer ------------------------------------------
loop = ct.interconnect(
    [ahvctl.plant_system(), ldo, ahvctl.controller_system("full")],
    inputs=list(COMMAND_NAMES + DISTURBANCE_NAMES),
    outputs=list(STATE_NAMES + INPUT_NAMES + W_HAT), name="ahv_ldo")
loop = ahvctl.scheduled(loop)             # optional: evaluate blocks once
print(loop)

# --- Simulate both observers ---------------------------------------------
sc = SCENARIOS["disturbance"]
kw = dict(t_final=args.t_final, command=sc.command,
          disturbance=sc.disturbance, breakpoints=sc.breakpoints)
runs = {"finite-time NDO (paper)": ahvctl.simulate("ndobc", **kw),
        "linear DO": ahvctl.simulate(loop=loop, **kw)}


for name, r in runs.items():
    last = r.time >= r.time[-1] - 20
    print(f"{name:24s} last 20 s: max |e_V| = "
          f"{np.abs(r.outputs['V'][last] - sc.command[0]).max():7.3f} ft/s, "
          f"max |e_h| = {np.abs(r.outputs['h'][last] - sc.command[1]).max():8.2f} ft")

# --- Plot ----------------------------------------------------------------
fig, ax = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
for (name, r), style in zip(runs.items(), ("-", "--")):
    ax[0].plot(r.time, r.outputs["V"], style, label=name)
    ax[1].plot(r.time, r.outputs["h"], style, label=name)
ax[0].axhline(sc.command[0], c="k", ls="-.", lw=0.8)
ax[1].axhline(sc.command[1], c="k", ls="-.", lw=0.8)
ax[0].set_ylabel("V [ft/s]")
ax[1].set_ylabel("h [ft]")
ax[1].set_xlabel("time [s]")
ax[0].legend()
fig.suptitle("NDOBC with the paper's observer and with a linear one")
fig.tight_layout()
if args.out:
    fig.savefig(args.out, dpi=110)
if "AHVCTL_TEST_EXAMPLES" not in os.environ and not args.out:
    plt.show()
