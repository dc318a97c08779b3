"""Figures in the style of the paper's Figs. 2-4.

Eight panels -- V, h, delta_e, beta_c, gamma, alpha, q, beta against time --
with NDOBC solid, the baseline dashed and the command dash-dotted.  Angles
are shown in degrees.
"""

from __future__ import annotations

import numpy as np

__all__ = ["paper_figure", "observer_figure", "response_figure", "PANELS"]

_DEG = 180.0 / np.pi
#: (signal, axis label, scale) of the eight panels, in the paper's order.
PANELS = (
    ("V", "V [ft/s]", 1.0),
    ("h", "h [ft]", 1.0),
    ("delta_e", r"$\delta_e$ [deg]", _DEG),
    ("beta_c", r"$\beta_c$ [-]", 1.0),
    ("gamma", r"$\gamma$ [deg]", _DEG),
    ("alpha", r"$\alpha$ [deg]", _DEG),
    ("q", "q [deg/s]", _DEG),
    ("beta", r"$\beta$ [-]", 1.0),
)
_STYLE = {"ndobc": dict(ls="-", c="C0", label="NDOBC"),
          "baseline": dict(ls="--", c="C3", label="baseline"),
          "naive": dict(ls=":", c="C2", label="naive compensation")}


def _sig(resp, name):
    return np.asarray(resp.outputs[name])


def paper_figure(runs: dict, command=None, title: str = "", fig=None):
    """Eight-panel comparison figure.

    Parameters
    ----------
    runs : dict
        ``{controller name: TimeResponseData}``.
    command : (float, float), optional
        Commanded V, h (drawn dash-dotted).
    title : str
        Figure title.
    fig : matplotlib.figure.Figure, optional
        Draw into this (empty) figure instead of a new 11 x 11 in one
        (e.g. a ``matplotlib.figure.Figure()`` made in a worker thread).

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib.pyplot as plt

    if fig is None:
        fig = plt.figure(figsize=(11, 11))
    axes = fig.subplots(4, 2, sharex=True)
    for ax, (name, label, scale) in zip(axes.flat, PANELS):
        for ctrl, resp in runs.items():
            style = _STYLE.get(ctrl, dict(ls="-", label=ctrl))
            ax.plot(resp.time, scale * _sig(resp, name), lw=1.2, **style)
        if command is not None and name in ("V", "h"):
            ax.axhline(command[0 if name == "V" else 1], c="k", ls="-.",
                       lw=0.9, label="command")
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    axes[0, 0].legend(loc="lower right", fontsize=8)
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    if title:
        fig.suptitle(title)
    # fixed margins: tight_layout costs more than the drawing itself
    fig.subplots_adjust(left=0.08, right=0.98, bottom=0.05, top=0.95,
                        hspace=0.12, wspace=0.22)
    return fig


def observer_figure(resp, w_true: np.ndarray, title: str = "", fig=None):
    """Each lumped disturbance w_i against the NDO estimate w_hat_i.

    Parameters
    ----------
    resp : control.TimeResponseData
        An NDOBC run.
    w_true : ndarray (6, len(resp.time))
        The true lumped disturbance (see
        :func:`ahvctl.sim.scenarios.true_lumped_disturbance`).
    title : str
        Figure title.
    fig : matplotlib.figure.Figure, optional
        Draw into this (empty) figure instead of a new one.

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib.pyplot as plt

    units = ("ft/s$^2$", "rad/s", "ft/s", "rad/s", "rad/s$^2$", "1/s$^2$")
    if fig is None:
        fig = plt.figure(figsize=(11, 8))
    axes = fig.subplots(3, 2, sharex=True)
    for i, ax in enumerate(axes.flat):
        ax.plot(resp.time, w_true[i], c="0.5", lw=2.5, label=f"$w_{i + 1}$")
        ax.plot(resp.time, _sig(resp, f"w_hat{i + 1}"), c="C0", lw=1,
                label=rf"$\hat w_{i + 1}$")
        ax.set_ylabel(f"$w_{i + 1}$ [{units[i]}]")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    if title:
        fig.suptitle(title)
    fig.subplots_adjust(left=0.08, right=0.98, bottom=0.07, top=0.93,
                        hspace=0.12, wspace=0.22)
    return fig


def response_figure(resp, command=None, title: str = ""):
    """Eight panels for a single run (``ahvctl simulate --plot``)."""
    name = (resp.sysname or "run").replace("ahv_", "")
    return paper_figure({name: resp}, command, title)
