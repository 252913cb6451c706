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
