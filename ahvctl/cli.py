"""The ``ahvctl`` command line.

::

    ahvctl trim [--V FT_S] [--h FT] [--json]
    ahvctl linearize [--V FT_S] [--h FT] [--json]

Bad arguments exit with status 2 and a one-line message on stderr.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import warnings

import numpy as np

__all__ = ["build_parser", "main"]


class _Parser(argparse.ArgumentParser):
    """ArgumentParser whose errors are one line (no usage dump)."""

    def error(self, message):  # pragma: no cover - exercised via main()
        self.exit(2, f"ahvctl: error: {message}\n")


def _finite_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"not a finite number: {text!r}")
    return value


def _add_flight_condition(p: argparse.ArgumentParser) -> None:
    from .constants import CRUISE

    p.add_argument("--V", type=_finite_float, default=CRUISE["V"],
                   metavar="FT_S", help="airspeed [ft/s] (default 15060)")
    p.add_argument("--h", type=_finite_float, default=CRUISE["h"],
                   metavar="FT", help="altitude [ft] (default 110000)")
    p.add_argument("--json", action="store_true",
                   help="print one JSON object instead of a table")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``ahvctl`` command."""
    parser = _Parser(
        prog="ahvctl",
        description="NDO-based robust flight control of an airbreathing "
                    "hypersonic vehicle (Yang, Li, Sun & Guo 2013).")
    sub = parser.add_subparsers(dest="command", required=True,
                                parser_class=_Parser)
    p = sub.add_parser("trim", help="level-flight trim of the plant")
    _add_flight_condition(p)
    p = sub.add_parser("linearize",
                       help="open-loop linearisation at trim: A, B, modes")
    _add_flight_condition(p)
    return parser


def _cmd_trim(args) -> int:
    from .trim import trim

    tp = trim(args.V, args.h)
    if args.json:
        print(json.dumps({"states": tp.states, "inputs": tp.inputs,
                          "residual": tp.residual}))
        return 0
    from .constants import INPUT_UNITS, STATE_UNITS

    print(f"Level-flight trim at V = {args.V:g} ft/s, h = {args.h:g} ft")
    for name, value in tp.states.items():
        print(f"  {name:9s} = {value:14.8g}  {STATE_UNITS[name]}")
    for name, value in tp.inputs.items():
        print(f"  {name:9s} = {value:14.8g}  {INPUT_UNITS[name]}")
    print(f"  largest |state derivative| at trim: {tp.residual:.3g}")
    return 0


def _cmd_linearize(args) -> int:
    from .linear import controllability_rank, name_modes, open_loop_linearization
    from .trim import trim

    lin = open_loop_linearization(trim(args.V, args.h))
    iu = [lin.input_labels.index(n) for n in ("delta_e", "beta_c")]
    A, B = lin.A, lin.B[:, iu]
    modes = name_modes(A)
    if args.json:
        print(json.dumps({
            "states": list(lin.state_labels),
            "inputs": [lin.input_labels[i] for i in iu],
            "A": A.tolist(), "B": B.tolist(),
            "eigenvalues": [[m.eigenvalue.real, m.eigenvalue.imag]
                            for m in modes],
            "modes": [m.name for m in modes],
        }))
        return 0
    with np.printoptions(precision=5, linewidth=120, suppress=False):
        print("States:", ", ".join(lin.state_labels))
        print("A =\n", A, sep="")
        print("B (delta_e, beta_c) =\n", B, sep="")
    print("Eigenvalues:")
    for m in modes:
        lam = m.eigenvalue
        print(f"  {m.name:13s} {lam.real:+.6g} {lam.imag:+.6g}j   "
              f"wn = {m.wn:.4g} rad/s  zeta = {m.zeta:+.3g}")
    print(f"Controllability rank from (delta_e, beta_c): "
          f"{controllability_rank(lin)} of {lin.nstates}")
    return 0


_COMMANDS = {"trim": _cmd_trim, "linearize": _cmd_linearize}


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``ahvctl`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("default")
            return _COMMANDS[args.command](args)
    except (ValueError, RuntimeError) as exc:
        print(f"ahvctl: error: {exc}".splitlines()[0], file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
