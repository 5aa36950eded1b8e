"""The ``latentctl`` command line. Each subcommand is a thin layer over the Python API; its parser and its
handler sit together in the module of its command group:

- ``datasets``: info, generate, inspect
- ``learning``: train, evaluate, sweep, robustify, export, bench
- ``stabilisation``: stabilise, table, ablate, reproduce
- ``locomotion``: walk, simulate

Errors a user can fix (bad arguments, unknown robot, missing files) print one line and exit with code 2.
"""

from __future__ import annotations

import argparse
import sys
from typing import Callable, Sequence

from latentctl.cli import datasets, learning, locomotion, stabilisation

GROUPS = (datasets, learning, stabilisation, locomotion)


def build_parser() -> argparse.ArgumentParser:
    from latentctl import __version__

    parser = argparse.ArgumentParser(prog="latentctl", description=__doc__.split("\n")[0],
                                     epilog="Errors a user can fix print one line and exit with code 2.")
    parser.add_argument("--version", action="version", version=f"latentctl {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    for group in GROUPS:
        group.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    func: Callable[[argparse.Namespace], int] = args.func
    try:
        return func(args)
    except (ValueError, OSError) as e:  # bad input, or a file that cannot be read or written: one line
        print(f"latentctl {args.command}: error: {e}", file=sys.stderr)
        return 2
