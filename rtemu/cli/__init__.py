"""The ``rtemu`` command: one module per subcommand, found in this package at start-up.

Each subcommand module (any module here whose name does not start with ``_``) defines
``add_subparser(subparsers)``, which registers its parser and sets ``func`` to a private
``_do_<cmd>(args) -> int``. Modules import their heavy dependencies (numba, matplotlib) inside
``_do_<cmd>``, so ``rtemu --help`` stays fast and nothing happens at import time.
"""

from __future__ import annotations

import argparse
import importlib
import os
import pkgutil
import sys
from collections.abc import Sequence

from rtemu import __version__
from rtemu.errors import RtemuError


def build_parser() -> argparse.ArgumentParser:
    """Build the top-level parser with every subcommand module's parser attached."""
    parser = argparse.ArgumentParser(
        prog="rtemu",
        description=(
            "Real-time controller emulator with a DSP cost model: does an adaptive "
            "controller, on given hardware, meet its sampling deadline?"
        ),
    )
    parser.add_argument("--version", action="version", version=f"rtemu {__version__}")
    subparsers = parser.add_subparsers(title="commands", metavar="COMMAND")
    for info in sorted(pkgutil.iter_modules(__path__), key=lambda i: i.name):
        if info.name.startswith("_"):
            continue
        module = importlib.import_module(f"{__name__}.{info.name}")
        module.add_subparser(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``rtemu`` command line; return the process exit status.

    Parameters
    ----------
    argv : sequence of str, optional
        Arguments without the program name; ``sys.argv[1:]`` when omitted.

    Returns
    -------
    int
        0 on success, 1 when a run finished with a negative verdict (as the subcommand
        decides), 2 on a usage or input error, 130 when interrupted.
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    func = getattr(args, "func", None)
    if func is None:
        parser.print_help()
        return 2
    try:
        return int(func(args) or 0)
    except BrokenPipeError:
        # `rtemu bus decode LOG | head`: the reader left; stop quietly, as Unix tools do.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0
    except KeyboardInterrupt:
        print("rtemu: interrupted", file=sys.stderr)
        return 130
    except (RtemuError, ValueError, OSError) as exc:
        print(f"rtemu {args.command}: error: {exc}", file=sys.stderr)
        return 2
