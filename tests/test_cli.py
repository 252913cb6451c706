"""The command-line skeleton: help, version, subcommand discovery."""

from __future__ import annotations

import subprocess
import sys

import pytest

from rtemu import __version__
from rtemu.cli import build_parser, main


def test_version(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main(["--version"])
    assert info.value.code == 0
    assert capsys.readouterr().out.strip() == f"rtemu {__version__}"


def test_help_lists_subcommands(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        main(["--help"])
    out = capsys.readouterr().out
    assert "commands" in out
    parser = build_parser()
    assert parser.prog == "rtemu"


def test_no_command_prints_help_and_fails(capsys: pytest.CaptureFixture[str]) -> None:
    assert main([]) == 2
    assert "usage: rtemu" in capsys.readouterr().out


def test_console_script_runs() -> None:
    got = subprocess.run(
        [sys.executable, "-m", "rtemu", "--version"], capture_output=True, text=True, check=True
    )
    assert got.stdout.strip() == f"rtemu {__version__}"


def test_help_does_not_import_numba() -> None:
    code = (
        "import sys; from rtemu.cli import build_parser; build_parser();"
        " print('numba' in sys.modules)"
    )
    got = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert got.stdout.strip() == "False"


def test_closed_pipe_is_quiet() -> None:
    # `rtemu bus decode LOG | head`: when the reader leaves, rtemu stops without an error.
    script = (
        "import argparse, sys\n"
        "import rtemu.cli as cli\n"
        "def flood(args):\n"
        "    for i in range(10**6): print('frame', i)\n"
        "    return 0\n"
        "parser = argparse.ArgumentParser()\n"
        "parser.set_defaults(func=flood, command='flood')\n"
        "cli.build_parser = lambda: parser\n"
        "sys.exit(cli.main([]))\n"
    )
    proc = subprocess.Popen(
        [sys.executable, "-c", script], stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )
    assert proc.stdout is not None and proc.stderr is not None
    head = proc.stdout.read(20)
    proc.stdout.close()  # the reader leaves, as `head` does
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=60) == 0
    assert head.startswith(b"frame 0")
    assert "Broken pipe" not in err and "Traceback" not in err
