"""The run store of a reproduction: each finished run on disk as it finishes.

A store is a directory of ``<scenario>_<controller>.npz`` files
(:func:`save_run`, written atomically; :func:`load_run` reads one back as
``ct.TimeResponseData``) and ``config.json``, the options the runs were
made with (:func:`open_store`, through the configuration check of
:mod:`ahvctl.tools.runner` that the studies' result files use too).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ..tools.runner import check_config, record_config

__all__ = ["run_path", "save_run", "load_run", "open_store"]


def run_path(store: Path, pair) -> Path:
    """Where the run of a (scenario, controller) pair is stored."""
    return store / f"{pair[0]}_{pair[1]}.npz"


def save_run(path: Path, resp) -> None:
    """Write a run (TimeResponseData) to ``path`` atomically (.npz); the
    temporary file is removed if writing fails."""
    tmp = path.with_suffix(".tmp.npz")
    try:
        np.savez(tmp, time=resp.time, outputs=np.asarray(resp.outputs),
                 states=np.asarray(resp.states),
                 inputs=np.asarray(resp.inputs),
                 output_labels=np.array(resp.output_labels),
                 state_labels=np.array(resp.state_labels),
                 input_labels=np.array(resp.input_labels),
                 sysname=np.array(resp.sysname or ""))
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def load_run(path: Path):
    """A run written by :func:`save_run`, as ``ct.TimeResponseData``."""
    import control as ct
    with np.load(path) as z:
        return ct.TimeResponseData(
            z["time"], z["outputs"], z["states"], z["inputs"],
            output_labels=list(z["output_labels"]),
            state_labels=list(z["state_labels"]),
            input_labels=list(z["input_labels"]),
            sysname=str(z["sysname"]), return_x=True)


def open_store(store: Path, config: dict, resume: bool) -> None:
    """Record the runs' configuration in ``store/config.json``; on resume
    it must be the one recorded there (a
    :class:`~ahvctl.tools.runner.ConfigMismatch` otherwise); without
    resume, runs left by an earlier reproduction are removed."""
    store = Path(store)
    store.mkdir(parents=True, exist_ok=True)
    path = store / "config.json"
    if resume:
        check_config(path, config, store)
    else:
        for old_run in store.glob("*.npz"):
            old_run.unlink()            # a fresh reproduction
    record_config(path, config)
