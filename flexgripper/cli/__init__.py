"""The ``flexgripper`` command: one subcommand per job.

Every subcommand prints SI units, takes ``--json`` where its output is figures, and turns
bad input into one clear message naming what is wrong (exit status 2).
"""

from __future__ import annotations

import argparse
import sys

from ..errors import InputError
from ..interrupts import as_interrupts
from . import analyze as _analyze
from . import hinge as _hinge
from . import identify as _identify
from . import mechanism as _mechanism
from . import run as _run
from . import simulate as _simulate
from . import stack as _stack
from . import validate as _validate

__all__ = ["main", "build_parser"]

_COMMANDS = (_run, _hinge, _mechanism, _simulate, _identify, _analyze, _validate,
             _stack)

EPILOG = """\
examples:
  flexgripper run --open-loop --force-step 0.05 --duration 0.1 --record runs/step
  flexgripper hinge right_circular --radius 0.5e-3 --thickness 5e-5 --width 5e-4 --compare
  flexgripper hinge corner_filleted --length 0.97e-3 --radius 1e-4 --thickness 1e-4 --json
  flexgripper static gripper          (the installed config/gripper.yaml)
  flexgripper modes gripper --count 5
  flexgripper draw gripper -o gripper.png --force 0.1
  flexgripper export gripper -o gripper.npz
  flexgripper simulate gripper --force-step 0.05 --duration 0.02 --dt 1e-5 -o step.csv --plot step.png
  flexgripper identify gripper --experiment prbs --order 2 --dt 1e-4 -o tf.yaml --plot bode.png
  flexgripper validate gripper --levels 1,2,4 --plot validation
  flexgripper analyze runs/flexgripper_20261213_133250 --identify --resimulate --plot runs/plots

Units are SI everywhere (m, N, rad, s, Pa). 'flexgripper COMMAND --help' explains each.
"""


def build_parser() -> argparse.ArgumentParser:
    from .. import __version__

    parser = argparse.ArgumentParser(
        prog="flexgripper",
        description="Compliant micro-gripper: flexure hinges, mechanism, real-time "
                    "simulation, identification, control and recording.",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"flexgripper {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for module in _COMMANDS:
        module.add_parser(sub)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "command", None):
        parser.print_help()
        return 2
    try:
        with as_interrupts():
            return int(args.run(args) or 0)
    except InputError as exc:
        print(f"flexgripper {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"flexgripper {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0
