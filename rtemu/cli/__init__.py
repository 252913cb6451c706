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
from pathlib import Path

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
        epilog=EXIT_TEXT,
    )
    parser.add_argument("--version", action="version", version=f"rtemu {__version__}")
    subparsers = parser.add_subparsers(title="commands", metavar="COMMAND")
    for info in sorted(pkgutil.iter_modules(__path__), key=lambda i: i.name):
        if info.name.startswith("_"):
            continue
        module = importlib.import_module(f"{__name__}.{info.name}")
        module.add_subparser(subparsers)
    _refuse_empty_paths(parser)
    return parser


def _nonempty_path(text: str) -> Path:
    # argparse type for every Path argument: '' would silently mean the current directory
    if not text:
        raise argparse.ArgumentTypeError("expected a path, found an empty string")
    return Path(text)


def _refuse_empty_paths(parser: argparse.ArgumentParser) -> None:
    """Give every ``type=Path`` argument of every subcommand :func:`_nonempty_path`."""
    for action in parser._actions:
        if action.type is Path:
            action.type = _nonempty_path
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                _refuse_empty_paths(sub)


#: exit statuses of every subcommand (``rtemu --help`` lists them)
EXIT_OK, EXIT_INPUT, EXIT_USAGE, EXIT_FAILED, EXIT_INTERRUPTED = 0, 1, 2, 3, 130
EXIT_TEXT = ("exit status: 0 success (a run that finished and meets its deadline); 1 bad "
             "input (one line names the file or argument, the key, expected and found) or a "
             "negative verdict (misses, does not fit); 2 usage error; 3 a run that failed (no "
             "verdict) or an internal error; 130 interrupted")


def _note(message, category, filename, lineno, file=None, line=None) -> None:
    # rtemu's notes (a cut last record ignored, ...) as one line each, no source line
    print(f"rtemu: note: {message}", file=sys.stderr)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``rtemu`` command line; return the process exit status.

    Parameters
    ----------
    argv : sequence of str, optional
        Arguments without the program name; ``sys.argv[1:]`` when omitted.

    Returns
    -------
    int
        0 on success; 1 on bad input (one line naming the file or argument, the key, what was
        expected and found) or when a run finished with a negative verdict (as the subcommand
        decides); 2 on a usage error; 3 when a run failed or on an internal error (one line,
        no traceback; ``RTEMU_TRACEBACK=1`` shows it); 130 when interrupted.
    """
    import warnings

    from rtemu.errors import RtemuWarning

    parser = build_parser()
    args = parser.parse_args(argv)
    func = getattr(args, "func", None)
    if func is None:
        parser.print_help()
        return EXIT_USAGE
    command = getattr(args, "command", "")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("always", RtemuWarning)
            warnings.showwarning = _note
            return int(func(args) or 0)
    except BrokenPipeError:
        # `rtemu bus decode LOG | head`: the reader left; stop quietly, as Unix tools do.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return EXIT_OK
    except KeyboardInterrupt:
        print("rtemu: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except (RtemuError, ValueError, OSError) as exc:
        print(f"rtemu {command}: error: {_one_line(exc)}", file=sys.stderr)
        return EXIT_INPUT
    except Exception as exc:  # a bug: one line that says so, not a traceback
        if os.environ.get("RTEMU_TRACEBACK"):
            raise
        print(f"rtemu {command}: internal error (a bug; please report it with the command "
              f"line; RTEMU_TRACEBACK=1 shows the traceback): {type(exc).__name__}: "
              f"{_one_line(exc)}", file=sys.stderr)
        return EXIT_FAILED


def _one_line(exc: BaseException) -> str:
    if isinstance(exc, OSError) and not isinstance(exc, RtemuError) and exc.filename:
        # the operating system's refusal of a path, said the way rtemu's own errors are
        return (f"{str(exc.filename)!r}: expected a file path that can be used here, found: "
                f"{exc.strerror or exc}")
    return " ".join(str(exc).split()) or type(exc).__name__
