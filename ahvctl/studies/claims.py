"""The paper's Section V claims, measured on the six runs and judged.

:func:`measure_claims` reads the numbers the claims are judged on off the
runs (:class:`ClaimMeasurements`: :class:`Window` errors over the windows
of each study); :func:`claim_verdicts`, a pure function of those numbers,
sets each claim in the paper's words (:data:`PAPER_WORDS`) beside its
measurement and verdict, against :data:`CLAIM_THRESHOLDS`;
:func:`claims_table` is the two in turn, :func:`claims_markdown` its
table as ``claims.md`` writes it.  :func:`undisclosed_facts` lists what
the runs show that the paper's figures do not.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

from ..sim.scenarios import PAPER_CONTROLLERS, PAPER_STUDIES, SCENARIOS

__all__ = ["PAPER_WORDS", "CLAIM_THRESHOLDS", "Window", "ClaimMeasurements",
           "measure_claims", "claim_verdicts", "claims_table",
           "claims_markdown", "undisclosed_facts"]


def _window_error(resp, command, t0, t1):
    """The errors over t0 <= t <= t1 as a :class:`Window` (None if the run
    ends before t1)."""
    t = np.asarray(resp.time)
    if t[-1] < t1 - 1e-9:
        return None
    sel = (t >= t0 - 1e-9) & (t <= t1 + 1e-9)
    eV = np.asarray(resp.outputs["V"])[sel] - command[0]
    eh = np.asarray(resp.outputs["h"])[sel] - command[1]
    return Window.of(eV, eh)


#: The paper's words (Section V), quoted in the claims table.
PAPER_WORDS = MappingProxyType({
    "recovery": "response curves of the variables under the proposed NDOBC "
                "method are overlapped with those under the baseline "
                "control method during the first 50 s",
    "fig2": "the baseline controller results in undesirable control "
            "performance, while the resultant NDOBC obtains fine external "
            "disturbance rejection properties",
    "case1": "the baseline controller method leads to a poor tracking "
             "performance, while the outputs under the NDOBC are able to "
             "track their commands timely and without any steady state "
             "errors",
    "case2": "the baseline controller results in a very poor tracking "
             "performance. All the variables under the baseline controller "
             "tend to be unstable [...] the proposed NDOBC method achieves "
             "excellent robust tracking performance",
})

#: Thresholds of the verdicts (:func:`claim_verdicts`).
#:
#: ``recovery``  largest NDOBC - baseline difference (any state or control,
#:               t < 50 s) that still counts as "overlapped": Remark 3 says
#:               bit for bit, so 0.
#: ``offset``    "without steady-state error" / "rejects the disturbance":
#:               NDOBC's offset (mean error over the window), in V and in h,
#:               below this fraction of the baseline's, or negligible.
#: ``negligible``  fraction of the command step (120 ft/s, 2,000 ft) below
#:               which an offset counts as no offset (for NDOBC: tracked;
#:               for the baseline: no degradation in that output).
#: ``settled``   the case II baseline "settles" (is not unstable) if h
#:               changes by less than this fraction of its offset over the
#:               second half of the run.
CLAIM_THRESHOLDS = MappingProxyType({
    "recovery": 0.0, "offset": 0.01, "negligible": 0.001, "settled": 0.01})


@dataclass(frozen=True)
class Window:
    """Tracking errors over a window: offsets (means) and oscillation
    amplitudes (half the peak-to-peak range) of e_V [ft/s] and e_h [ft]."""

    offset_V: float
    offset_h: float
    osc_V: float
    osc_h: float

    @classmethod
    def of(cls, eV, eh) -> Window:
        return cls(float(np.mean(eV)), float(np.mean(eh)),
                   float(np.ptp(eV) / 2), float(np.ptp(eh) / 2))

    def text(self) -> str:
        return (f"e_V {self.offset_V:+.3g} ± {self.osc_V:.2g} ft/s, "
                f"e_h {self.offset_h:+.4g} ± {self.osc_h:.2g} ft")


@dataclass(frozen=True)
class ClaimMeasurements:
    """The numbers of the six runs that the Section V claims are judged on.

    Each window entry is a pair ``(NDOBC, baseline)`` of :class:`Window`
    (None where the run ends before the window does).

    Attributes
    ----------
    recovery_diff : float
        Fig. 2 run, t < 50 s: largest ``|NDOBC - baseline|`` of any state or
        control.
    constant : (Window, Window)
        Fig. 2 run, 90-100 s (d1, d3, d6 constant).
    sinusoid : (Window, Window)
        Fig. 2 run, 130-150 s (d2, d5 sinusoidal, d4 constant).
    case1, case2 : (Window, Window)
        Cases I and II, the last 10 s of the run.
    case2_drift : float
        ``|h(end) - h(middle)|`` of the case II baseline [ft].
    step : (float, float)
        The command steps in V [ft/s] and h [ft] (for "negligible").
    """

    recovery_diff: float
    constant: tuple
    sinusoid: tuple
    case1: tuple
    case2: tuple
    case2_drift: float
    step: tuple = (120.0, 2000.0)


def measure_claims(runs: dict) -> ClaimMeasurements:
    """Read :class:`ClaimMeasurements` off the six runs.

    Parameters
    ----------
    runs : dict
        ``{(scenario, controller): TimeResponseData}`` for the six runs of
        :data:`PAPER_STUDIES` x :data:`PAPER_CONTROLLERS`.
    """
    from ..constants import CRUISE

    cmd = SCENARIOS["disturbance"].command
    a, b = runs["disturbance", "ndobc"], runs["disturbance", "baseline"]
    t = np.asarray(a.time)
    before = t < 50.0
    diff = float(np.abs(np.asarray(a.outputs[:9])[:, before]
                        - np.asarray(b.outputs[:9])[:, before]).max())
    constant = tuple(_window_error(r, cmd, 90.0, 100.0) for r in (a, b))
    sinusoid = tuple(_window_error(r, cmd, 130.0, 150.0) for r in (a, b))
    cases = {}
    for case in ("case1", "case2"):
        n, bl = runs[case, "ndobc"], runs[case, "baseline"]
        tn = float(np.asarray(n.time)[-1])
        cases[case] = tuple(_window_error(r, SCENARIOS[case].command,
                                          tn - 10.0, tn) for r in (n, bl))
    h = np.asarray(runs["case2", "baseline"].outputs["h"])
    drift = float(abs(h[-1] - h[len(h) // 2]))
    return ClaimMeasurements(
        recovery_diff=diff, constant=constant, sinusoid=sinusoid,
        case1=cases["case1"], case2=cases["case2"], case2_drift=drift,
        step=(abs(cmd[0] - CRUISE["V"]), abs(cmd[1] - CRUISE["h"])))


def _rejects(m, en, eb, thresholds) -> tuple[bool, list[str]]:
    """Whether NDOBC removes the offsets the baseline leaves (V and h), and
    the outputs where the baseline's offset is negligible."""
    ok, negligible = True, []
    for out, step in (("V", m.step[0]), ("h", m.step[1])):
        ob, on = abs(getattr(eb, f"offset_{out}")), abs(
            getattr(en, f"offset_{out}"))
        if ob < thresholds["negligible"] * step:
            negligible.append(out)
        # NDOBC's offset: below the resolution, or a small part of the
        # baseline's
        ok &= (on < thresholds["negligible"] * step
               or on < thresholds["offset"] * ob)
    return ok, negligible


def _offset_text(m, w, out) -> str:
    value = abs(getattr(w, f"offset_{out}"))
    unit, step = {"V": ("ft/s", m.step[0]), "h": ("ft", m.step[1])}[out]
    return f"{value:.3g} {unit}, {100 * value / step:.2g} % of the step"


def claim_verdicts(m: ClaimMeasurements, thresholds=CLAIM_THRESHOLDS
                   ) -> list[tuple[str, str, str]]:
    """Each Section V claim, in the paper's words, beside its measurement
    and verdict.

    A pure function of the measured numbers (see :data:`CLAIM_THRESHOLDS`
    for what each verdict compares).  Each verdict starts with ``holds``,
    ``differs`` or ``n/a``, then says what the numbers show.

    Returns
    -------
    list of (claim, measured, verdict)
    """
    rows = []
    W = PAPER_WORDS

    def measured(label, pair):
        en, eb = pair
        if en is None or eb is None:
            return f"{label}: n/a (horizon too short)"
        return f"{label}: NDOBC {en.text()}; baseline {eb.text()}"

    rows.append((f"Fig. 2, t < 50 s: \"{W['recovery']}\" (nominal "
                 "performance recovery)",
                 "largest difference of any state or control: "
                 f"{m.recovery_diff:.3g}",
                 "holds" if m.recovery_diff <= thresholds["recovery"]
                 else "differs"))

    no_offset = ("differs: the baseline leaves no offset either (below "
                 f"{100 * thresholds['negligible']:g} % of the step in V "
                 "and h)")
    en, eb = m.constant
    if en is None or eb is None:
        verdict = "n/a"
    else:
        ok, negligible = _rejects(m, en, eb, thresholds)
        verdict = (no_offset if len(negligible) == 2 else
                   "holds: NDOBC removes the offsets in V and h" if ok
                   else "differs")
    rows.append((f"Fig. 2, 50-100 s (d1, d3, d6 constant): \"{W['fig2']}\"",
                 measured("90-100 s", m.constant), verdict))

    en, eb = m.sinusoid
    if en is None or eb is None:
        verdict = "n/a"
    elif max(en.osc_V, en.osc_h, eb.osc_V, eb.osc_h) <= 0:
        verdict = "n/a (no oscillation measured)"
    elif len(_rejects(m, en, eb, thresholds)[1]) == 2:
        verdict = no_offset
    else:
        ok, _ = _rejects(m, en, eb, thresholds)
        rV = eb.osc_V / en.osc_V if en.osc_V else math.inf
        rh = eb.osc_h / en.osc_h if en.osc_h else math.inf
        verdict = (
            (f"holds for the offsets; a bounded oscillation of "
             f"±{en.osc_h:.2g} ft, ±{en.osc_V:.2g} ft/s remains under NDOBC "
             f"(the baseline's: {rh:.2g}x in h, {rV:.2g}x in V, around its "
             f"offsets), left by the mismatched d2 sinusoid: Gamma "
             "decouples a mismatched disturbance only at zero frequency "
             "(eq. 24; ahvctl ablation)") if ok else "differs")
    rows.append((f"Fig. 2, after 100 s (d2, d5 sinusoidal, d4 constant): "
                 f"\"{W['fig2']}\"", measured("130-150 s", m.sinusoid),
                 verdict))

    for case in ("case1", "case2"):
        en, eb = getattr(m, case)
        fig = SCENARIOS[case].figure.replace("fig", "Fig. ")
        ok, negligible = _rejects(m, en, eb, thresholds)
        if len(negligible) == 2:
            rows.append((f"{fig} ({case}): \"{W[case]}\"",
                         measured("last 10 s", (en, eb)), no_offset))
            continue
        milder = ""
        if negligible:
            kept = [o for o in ("V", "h") if o not in negligible]
            milder = "".join(
                [f"; the baseline leaves an offset only in "
                 f"{' and '.join(kept) or 'neither output'}"]
                + [f" ({_offset_text(m, eb, o)})" for o in kept]
                + [f"; in {o} it tracks ({_offset_text(m, eb, o)})"
                   for o in negligible]
                + [": a milder degradation than the paper describes"])
        rows.append((f"{fig} ({case}): \"{W[case]}\"",
                     measured("last 10 s", (en, eb)),
                     ("holds: NDOBC tracks without steady-state error, the "
                      "baseline does not" + milder) if ok else "differs"))

    e1, e2 = abs(m.case1[1].offset_h), abs(m.case2[1].offset_h)
    if e2 <= e1:
        verdict = "differs"
    elif m.case2_drift < thresholds["settled"] * e2:
        verdict = ("holds for 'very poor' (case II is the hardest); "
                   "differs for 'tend to be unstable': the baseline settles "
                   "to an offset (docs/reproduction.md, case II table)")
    else:
        verdict = ("holds for 'very poor'; 'tend to be unstable': not "
                   "settled within the horizon")
    rows.append((f"Fig. 4: \"{W['case2']}\" (baseline)",
                 f"baseline h offset case II {e2:.3g} ft vs case I "
                 f"{e1:.3g} ft; h changes by {m.case2_drift:.3g} ft over "
                 "the second half of the run", verdict))
    return rows


def _pair_order(pair):
    """(study, controller) in the paper's order (unknown ones last)."""
    s, c = pair
    return (PAPER_STUDIES.index(s) if s in PAPER_STUDIES else 99,
            PAPER_CONTROLLERS.index(c) if c in PAPER_CONTROLLERS else 99, s, c)


def undisclosed_facts(runs: dict) -> list[str]:
    """Facts of the six runs that the paper's figures do not show: where
    beta crosses the thrust curve's kink (beta = 1, where the control law
    jumps), negative throttle commands, the largest throttle command."""
    facts = []
    crossings = []
    runs = {k: runs[k] for k in sorted(runs, key=_pair_order)}
    for (name, c), r in runs.items():
        beta = np.asarray(r.outputs["beta"])
        up = np.flatnonzero(beta >= 1.0)
        if up.size:
            crossings.append(f"{name}/{c} at {r.time[up[0]]:.2f} s")
    if crossings:
        facts.append("beta crosses the thrust curve's kink (beta = 1, where "
                     "dC_T/dbeta drops 7.7-fold and the control law jumps) "
                     "in " + ", ".join(crossings))
    for (name, c), r in runs.items():
        bc = np.asarray(r.outputs["beta_c"])
        if bc.min() < 0:
            facts.append(f"{name}/{c}: beta_c goes negative (negative "
                         f"thrust command) down to {bc.min():.3g}, in "
                         f"{np.mean(bc < 0):.1%} of the samples")
    name, c = max(runs, key=lambda k: np.asarray(runs[k].outputs["beta_c"])
                  .max())
    facts.append(f"the largest throttle command is beta_c = "
                 f"{np.asarray(runs[name, c].outputs['beta_c']).max():.3g} "
                 f"({name}/{c}); no actuator limit is applied (the paper "
                 "states none; see docs/implementation.md for limited "
                 "actuators)")
    return facts


def claims_table(runs: dict) -> list[tuple[str, str, str]]:
    """Each Section V claim beside what the runs measure.

    :func:`claim_verdicts` of :func:`measure_claims`.

    Parameters
    ----------
    runs : dict
        ``{(scenario, controller): TimeResponseData}`` for the six runs.

    Returns
    -------
    list of (claim, measured, verdict)
    """
    return claim_verdicts(measure_claims(runs))


def claims_markdown(rows) -> str:
    """The rows of :func:`claims_table` as a markdown table."""
    out = ["| paper's claim | measured by ahvctl | verdict |",
           "|---|---|---|"]
    def cell(text):
        return text.replace("|", "\\|")
    out += [f"| {cell(c)} | {cell(m)} | {cell(v)} |" for c, m, v in rows]
    return "\n".join(out) + "\n"
