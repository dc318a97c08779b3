"""The ahvctl command line: outputs and errors."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from ahvctl.cli import main


def run(*args):
    return subprocess.run([sys.executable, "-m", "ahvctl.cli", *args],
                          capture_output=True, text=True, timeout=120,
                          check=False)


def run_main(args, capsys):
    """(exit status, stderr) of ``main(args)`` in this process: the code
    ``python -m ahvctl.cli`` runs (argparse's errors exit via SystemExit;
    an exception escaping main fails the test, as a traceback would)."""
    try:
        status = main(list(args))
    except SystemExit as exc:
        status = exc.code
    return status, capsys.readouterr().err


def test_trim_json(capsys):
    assert main(["trim", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) == {"states", "inputs", "residual"}
    assert list(out["states"]) == ["V", "gamma", "h", "alpha", "q", "beta",
                                   "beta_dot"]
    assert list(out["inputs"]) == ["delta_e", "beta_c"]
    assert out["residual"] < 1e-10
    assert out["states"]["V"] == 15060.0


def test_trim_table_and_condition(capsys):
    assert main(["trim", "--V", "14500", "--h", "108000"]) == 0
    text = capsys.readouterr().out
    assert "V = 14500 ft/s" in text and "alpha" in text


def test_linearize_json(capsys):
    assert main(["linearize", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    A, B = np.array(out["A"]), np.array(out["B"])
    assert A.shape == (7, 7) and B.shape == (7, 2)
    assert out["inputs"] == ["delta_e", "beta_c"]
    ev = np.array(out["eigenvalues"])
    assert ev.shape == (7, 2)
    np.testing.assert_allclose(np.sort_complex(ev[:, 0] + 1j * ev[:, 1]),
                               np.sort_complex(np.linalg.eigvals(A)), atol=1e-9)


@pytest.mark.parametrize("args, match", [
    (["trim", "--V", "abc"], "not a number"),
    (["trim", "--V", "nan"], "not a finite number"),
    (["trim", "--V", "1e9"], "outside the model's envelope"),
    (["frobnicate"], "invalid choice"),
])
def test_bad_arguments_one_line_nonzero(args, match, capsys):
    status, err = run_main(args, capsys)
    assert status not in (0, None)
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and match in lines[0], err


@pytest.mark.parametrize("args, status, match", [
    (["trim", "--V", "abc"], 2, "not a number"),
    (["trim", "--V", "1e9"], 1, "outside the model's envelope"),
])
def test_the_module_entry_point(args, status, match):
    """``python -m ahvctl.cli`` in a subprocess: its exit status and a
    one-line error, for an argparse error and for an error of a command."""
    res = run(*args)
    assert res.returncode == status
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and match in lines[0], res.stderr


def test_compile_compiles_every_engine(capsys):
    """``ahvctl compile`` loads (or compiles) every kernel and says what
    each took and where they are cached."""
    assert main(["compile"]) == 0
    out = capsys.readouterr().out
    for what in ("generated model code", "the blocks' kernels",
                 "the batch engine's fused loop", "its sampled-data loop",
                 "its lanes",
                 "cached in "):
        assert what in out, out
