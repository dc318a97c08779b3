"""digital_implementation.py - the paper's NDOBC on a flight computer.

A digital controller samples the state every Ts seconds and holds its
commands in between.  This script runs the sampled-data loop of
``ahvctl.sim.sampled`` (discrete controller and NDO, zero-order hold,
continuous plant) with three observers:

* ``explicit``: forward Euler of eq. (15), the textbook discretisation;
* ``implicit``: the implicit discretisation with w_hat = z1 + Ts/2 z2
  (a proper implicit discretisation in R. Seeber's sense: no chattering,
  no bias);
* ``continuous``: today's continuous NDO, integrated with the plant by RK4
  at dt = min(Ts, 0.01 s) and sampled by the controller;

at Ts = 0.001 ... 0.05 s in case II (every perturbation -25 %) and in the
Fig. 2 disturbance study, then scans Ts upwards for the largest sample time
each stays stable at, and shows with sensor noise what the observer's gains
L_i trade (noise against convergence).  It prints the Markdown tables of
docs/digital.md and draws w_hat and delta_e, explicit against implicit.

Chattering is measured as the peak-to-peak, over the last 20 s, of the
sample-to-sample residual ``y_k - (y_(k-1) + y_(k+1))/2`` (what a smooth
signal leaves is O(Ts^2 y''), a period-2 oscillation keeps its full
amplitude); for case II, whose steady state is constant, also the plain
peak-to-peak.

Run:  python examples/digital_implementation.py [--out DIR] [--t-final S]
      [--jobs J] [--only N]
"""

import argparse
import os
import warnings
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from ahvctl import SensorNoise
from ahvctl.constants import NDO_L, W_HAT
from ahvctl.errors import SimulationError
from ahvctl.sim.scenarios import SCENARIOS, run_scenario, true_lumped_disturbance

OBSERVERS = ("explicit", "implicit", "continuous")
SAMPLE_TIMES = (0.001, 0.005, 0.01, 0.02, 0.05)
SCAN = (0.1, 0.2, 0.3, 0.4, 0.5)
L_SCALES = (0.1, 1.0, 10.0)


def chatter(y):
    """Peak-to-peak of the sample-to-sample residual (module docstring)."""
    return float(np.ptp(y[1:-1] - 0.5 * (y[:-2] + y[2:]))) if len(y) > 2 \
        else float("nan")


def run(case):
    """One run -> a dict of measured numbers (or its failure)."""
    study, obs, Ts, noise, L_scale, t_final = case
    sc = SCENARIOS[study]
    kw = dict(sample_time=Ts, observer=obs, dt=min(Ts, 0.01),
              t_final=t_final or sc.t_final)
    if noise:
        kw["sensors"] = SensorNoise(seed=1)
    if L_scale != 1.0:
        # the observer's gains enter through the loop's parameters
        kw["params"] = {"ndo_L": tuple(L_scale * v for v in NDO_L)}
    out = dict(study=study, observer=obs, Ts=Ts, noise=noise, L_scale=L_scale)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            r = run_scenario(study, "ndobc", **kw)
    except SimulationError as exc:      # singular decoupling too
        return dict(out, failed=f"{type(exc).__name__} at t = {exc.t} s"
                    if getattr(exc, "t", None) is not None else str(exc))
    t = r.time
    V = r.outputs[r.output_labels.index("V")] - sc.command[0]
    h = r.outputs[r.output_labels.index("h")] - sc.command[1]
    last = t >= t[-1] - 20.0
    W = np.vstack([r.outputs[r.output_labels.index(n)] for n in W_HAT])
    de = r.outputs[r.output_labels.index("delta_e")]
    # compare signals per sample (held outputs repeat between samples)
    per = max(1, round(Ts / (t[1] - t[0])))
    ks = np.nonzero(last)[0][::per]
    window = (t >= 140.0) & (t <= 141.0)
    w = true_lumped_disturbance(r, sc.perturbations, sc.disturbance)
    rms = np.sqrt(np.mean((W[:, last] - w[:, last]) ** 2, axis=1))
    scale = np.sqrt(np.mean(w[:, last] ** 2, axis=1))
    seen = scale > 1e-9                 # channels with a disturbance
    w_err = float(np.max(rms[seen] / scale[seen])) if seen.any() \
        else float("nan")
    outside = np.nonzero((np.abs(h) >= 10.0) | (np.abs(V) >= 1.0))[0]
    settle = (0.0 if not len(outside) else None
              if outside[-1] + 1 >= len(t) else float(t[outside[-1] + 1]))
    return dict(
        out, failed="", end_V=float(V[-1]), end_h=float(h[-1]),
        overshoot_h=float(max(h.max(), 0.0)), settle=settle, w_err=w_err,
        osc_V=float(np.ptp(V[last])),
        osc_h=float(np.ptp(h[last])),
        rms_h=float(np.sqrt(np.mean(h[last] ** 2))),
        w_chatter=max(chatter(W[i, ks]) for i in range(6)),
        w_ptp=float(np.ptp(W[:, ks], axis=1).max()),
        de_chatter=chatter(de[ks]), de_ptp=float(np.ptp(de[ks])),
        stable=bool(np.ptp(V[last]) < 1.0 and np.ptp(h[last]) < 10.0),
        trace=(t[window], W[2, window], de[window]) if window.any() else None)


def cases(t_final, only):
    main = [(s, o, Ts, False, 1.0, t_final) for s in ("case2", "disturbance")
            for Ts in SAMPLE_TIMES for o in OBSERVERS]
    scan = [("case2", o, Ts, False, 1.0, t_final) for o in OBSERVERS
            for Ts in SCAN]
    noise = [("disturbance", o, 0.01, n, k, t_final) for o in OBSERVERS
             for k in L_SCALES for n in (False, True)]
    parts = {"main": main, "scan": scan, "noise": noise}
    if only:        # quick check: the first `only` runs of each part
        parts = {k: v[:only] for k, v in parts.items()}
    return parts


def fmt(x, spec=".3g"):
    return "fails" if x is None else format(x, spec)


def _settle(r):
    return "never" if r["settle"] is None else f"{r['settle']:.1f}"


def tables(res):
    lines = []
    for study in ("case2", "disturbance"):
        rows = [r for r in res["main"] if r["study"] == study]
        if not rows:
            continue
        lines += [f"\n{SCENARIOS[study].title} (NDOBC, 150 s):\n",
                  "| Ts [s] | observer | end V err [ft/s] | end h err [ft] | "
                  "h overshoot [ft] | h p-p last 20 s [ft] | w_hat chatter | "
                  "w_hat p-p | delta_e chatter [rad] |",
                  "|---|---|---|---|---|---|---|---|---|"]
        for r in rows:
            if r["failed"]:
                lines.append(f"| {r['Ts']:g} | {r['observer']} | "
                             f"{r['failed']} |||||||")
                continue
            lines.append(
                f"| {r['Ts']:g} | {r['observer']} | {r['end_V']:+.3g} | "
                f"{r['end_h']:+.3g} | {r['overshoot_h']:.3g} | "
                f"{r['osc_h']:.3g} | {r['w_chatter']:.2g} | {r['w_ptp']:.2g} | "
                f"{r['de_chatter']:.2g} |")
    scan = [r for r in res["main"] if r["study"] == "case2"] + res["scan"]
    if scan:
        lines += ["\nLargest stable sample time (case II; stable: the run "
                  "stays in the envelope and settles, p-p over the last 20 s "
                  "below 1 ft/s in V and 10 ft in h; Ts: "
                  + ", ".join(f"{t:g}" for t in SAMPLE_TIMES + SCAN) + " s):\n",
                  "| observer | largest stable Ts [s] | its end h err [ft] | "
                  "settles (10 ft, 1 ft/s) at [s] | first unstable Ts [s] | "
                  "how it fails |", "|---|---|---|---|---|---|"]
        for obs in OBSERVERS:
            rows = sorted((r for r in scan if r["observer"] == obs),
                          key=lambda r: r["Ts"])
            if not rows:
                continue
            good = [r for r in rows if not r["failed"] and r["stable"]]
            bad = [r for r in rows if r["failed"] or not r["stable"]]
            best = good[-1] if good else None
            first_bad = bad[0] if bad else None
            how = ("" if first_bad is None else first_bad["failed"]
                   or f"does not settle: p-p {first_bad['osc_h']:.3g} ft "
                      f"in h, {first_bad['osc_V']:.3g} ft/s in V")
            lines.append(
                f"| {obs} | {best['Ts'] if best else 'none'} | "
                f"{best['end_h'] if best else float('nan'):+.3g} | "
                f"{_settle(best) if best else ''} | "
                f"{first_bad['Ts'] if first_bad else '> 0.5'} | {how} |")
    if res["noise"]:
        lines += ["\nWhat the NDO's gains L_i trade: the Fig. 2 disturbance "
                  "study, Ts = 0.01 s, L_i scaled; estimation error = the "
                  "largest over the six channels of RMS(w_hat_i - w_i) / "
                  "RMS(w_i) over the last 20 s; noise: ahvctl.SensorNoise"
                  "(seed=1):\n",
                  "| L scale | observer | estimation error | h RMS [ft] | "
                  "estimation error, noise | h RMS [ft], noise | delta_e "
                  "p-p [rad], noise |", "|---|---|---|---|---|---|---|"]
        by = {(r["L_scale"], r["observer"], r["noise"]): r
              for r in res["noise"]}
        for k in L_SCALES:
            for obs in OBSERVERS:
                if all((k, obs, n) not in by for n in (False, True)):
                    continue
                cells = []
                for noisy in (False, True):
                    r = by.get((k, obs, noisy))
                    if r is None or r["failed"]:
                        cells.append((r or {}).get("failed", "-") + " |"
                                     + " |" * noisy)
                        continue
                    cells.append(f"{r['w_err']:.3g} | {r['rms_h']:.3g} |"
                                 + (f" {r['de_ptp']:.3g} |" if noisy else ""))
                lines.append(f"| {k:g} | {obs} | " + " ".join(cells))
    return "\n".join(lines)


def figure(res, out):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True)
    for r in res["main"]:
        if (r["study"], r["Ts"]) != ("case2", 0.01) or r["failed"] \
                or r["trace"] is None or r["observer"] == "continuous":
            continue
        t, w3, de = r["trace"]
        style = dict(explicit=dict(color="C3", lw=0.9),
                     implicit=dict(color="C0", lw=1.6))[r["observer"]]
        ax[0].step(t, w3, where="post", label=r["observer"], **style)
        ax[1].step(t, np.degrees(de), where="post", **style)
    ax[0].set_ylabel("w_hat3 (h channel) [ft/s]")
    ax[1].set_ylabel("delta_e [deg]")
    ax[1].set_xlabel("time [s]")
    if ax[0].get_legend_handles_labels()[0]:
        ax[0].legend(loc="center right")
    ax[0].set_title("Case II, Ts = 0.01 s: explicit (forward Euler) NDO "
                    "chatters, implicit does not")
    fig.tight_layout()
    path = os.path.join(out, "digital_chattering.png")
    fig.savefig(path, dpi=110)
    return path


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=None, help="directory for the figure")
    ap.add_argument("--t-final", type=float, default=None,
                    help="horizon [s] (default: the scenarios' 150 s)")
    ap.add_argument("--jobs", type=int, default=os.cpu_count())
    ap.add_argument("--only", type=int, default=0, metavar="N",
                    help="quick check: only the first N runs of each part")
    args = ap.parse_args()
    parts = cases(args.t_final, args.only)
    flat = [(k, c) for k, v in parts.items() for c in v]
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        done = list(pool.map(run, [c for _, c in flat]))
    res = {k: [] for k in parts}
    for (k, _), r in zip(flat, done):
        res[k].append(r)
    print(tables(res))
    if args.out:
        print(f"\nfigure: {figure(res, args.out)}")


if __name__ == "__main__":
    main()
