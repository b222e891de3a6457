"""Command-line entry point: argparse subcommands, errors mapped to exit codes.

Each subcommand lives in ``rodsim.commands.<name>`` with ``register(subparsers)``
adding its parser and ``main(args) -> int`` doing the work. Command modules import
their heavy dependencies inside ``main`` so that ``rodsim --help`` stays fast.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

from rodsim import __version__
from rodsim.blas_threads import VARIABLES, pools_started_single
from rodsim.errors import InputError, SimulationError

# One BLAS thread unless the user says otherwise: rodsim's dense work is on small matrices
# (modal systems, 3m x 3m exponentials), where two OpenBLAS threads contending for two
# cores made a 24 x 24 expm 33 times slower here (1.13 ms against 0.034 ms); the large
# sparse solves already limit BLAS to one thread. Set before numpy loads to take effect.
for _variable in VARIABLES:
    os.environ.setdefault(_variable, "1")
pools_started_single()

COMMANDS = ("build", "modes", "run", "render", "export", "compare")

EXIT_OK, EXIT_INTERNAL, EXIT_INPUT = 0, 1, 2


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="rodsim",
        description="Simulate thin elastic rods by modal warping: "
        "build a rod graph, compute its modes, run a scenario, render it.",
        epilog="Run 'rodsim CMD --help' for the options of each command. "
        "Exit codes: 0 success, 1 internal error, 2 bad input.",
    )
    parser.add_argument("--version", action="version", version=f"rodsim {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="CMD", required=True)
    for name in COMMANDS:
        importlib.import_module(f"rodsim.commands.{name}").register(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run one subcommand; returns the process exit code."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exit_:  # argparse exits 2 on usage errors, 0 on --help
        return int(exit_.code or 0)
    try:
        return int(args.handler(args) or EXIT_OK)
    except InputError as error:
        print(f"rodsim {args.command}: error: {error}", file=sys.stderr)
        return EXIT_INPUT
    except SimulationError as error:
        print(f"rodsim {args.command}: simulation failed: {error}", file=sys.stderr)
        return EXIT_INTERNAL
    except KeyboardInterrupt:
        print(f"rodsim {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # stdout closed early (| head): the work is done, stay quiet
        import contextlib
        import os

        with contextlib.suppress(OSError, AttributeError, ValueError):  # no flush error at exit
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141
    except OSError as error:  # the system refused (disk full, I/O error): one line, no trace
        if error.errno is None:
            raise
        where = f"{error.filename}: " if error.filename else ""
        print(f"rodsim {args.command}: system error: {where}{error.strerror}; nothing was "
              "written", file=sys.stderr)
        return EXIT_INTERNAL


if __name__ == "__main__":
    sys.exit(main())
