"""Fuzz the command line with random argv built from each subcommand's own argparse options:
whatever it is given, rtemu exits 0, 1 (bad input: one line naming the file or argument;
or a negative verdict) or 2 (usage error), and never prints a traceback (issue 13)."""

from __future__ import annotations

import argparse
import contextlib
import io
import shutil
import warnings
from pathlib import Path

import pytest
from fuzz_support import Tally, fuzz_settings, one_line_error
from hypothesis import given
from hypothesis import strategies as st

from rtemu.cli import build_parser, main
from rtemu.engine.run import Emulation
from rtemu.resources import dbc_path
from rtemu.scenario import load_scenario, with_overrides

#: subcommands left out: `paper` runs the paper's whole experiment (minutes)
SKIP = {("paper",)}
#: the longest emulated or identified stretch a fuzzed command may ask for (keeps it bounded)
MAX_SECONDS = 0.02


def _commands(parser: argparse.ArgumentParser, prefix: tuple[str, ...] = ()):
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if prefix:
        yield prefix, parser
    for action in subs:
        for name, sub in action.choices.items():
            yield from _commands(sub, (*prefix, name))


COMMANDS = {p: sp for p, sp in _commands(build_parser()) if p not in SKIP}


@pytest.fixture(scope="module")
def pool(tmp_path_factory) -> dict[str, list[str]]:
    """Paths and words the arguments are drawn from: real run outputs, damaged copies,
    missing and odd paths."""
    root = tmp_path_factory.mktemp("fuzz-cli")
    run = root / "run"
    Emulation(with_overrides(load_scenario("paper-1ms"), duration_s=0.02), out=run).run()
    bad = root / "bad"
    shutil.copytree(run, bad)
    (bad / "jobs.csv").write_bytes((run / "jobs.csv").read_bytes()[:-7])
    (bad / "frames.log").write_text("(x) vcan0 123#00\n")
    (root / "garbage.toml").write_text("name = [\n")
    (root / "data.csv").write_text("t_s,q1,u1\n0,0,0\n0.005,0.1,1\n0.01,0.2,1\n")
    (root / "empty").write_text("")
    shutil.copytree(run, root / "out-run")  # an output may replace it; the inputs stay
    outs = [str(root / "out-new"), str(root / "o.html"), str(root / "x.blf"),
            str(root / "out-run"), str(root / "empty"), str(root), "", "-", "rel-out", "x.dbc"]
    paths = [str(run), str(bad), str(run / "frames.log"), str(bad / "frames.log"),
             str(run / "summary.json"), str(run / "jobs.csv"), str(root / "garbage.toml"),
             str(root / "data.csv"), str(root / "empty"), str(root / "missing"), str(root),
             "/dev/null", "", "-", "paper-1ms", "host-only", "paper-6joint", "can-1mbit",
             "no-such-scenario", str(dbc_path()), str(root / "x.blf")]
    numbers = ["0", "1", "-1", "2", "3", "7", "0.001", "0.01", "0.5", "1e9", "1e-12", "nan",
               "inf", "-0", "abc", "", "1000000", "99999999999999999999", "0x10"]
    return {"path": paths, "out": outs, "number": numbers, "root": [str(root)],
            "word": ["virtual", "socketcan", "rtemu", "nope", "vcan0", "fuzz-cli", "host",
                     "dsp1", "j1", "compute", "bus", "i386-387@33MHz", "upd77230", "z80",
                     "0:10", ":", "a:b", "é", "--help"]}


_PATHY = ("file", "run_dir", "scenario", "out", "dbc", "data", "path")


def _value(action: argparse.Action, pool: dict, draw) -> str:
    if action.choices and not isinstance(action.choices, dict) and draw(st.integers(0, 4)):
        return str(draw(st.sampled_from(sorted(map(str, action.choices)))))
    kind = ("out" if action.dest == "out" else "path" if any(k in action.dest for k in _PATHY)
            else "number" if action.type not in (None, str) else "word")
    return draw(st.sampled_from(pool[kind]) | st.text(max_size=8))


def _argv(command: tuple[str, ...], parser: argparse.ArgumentParser, pool: dict, draw
          ) -> list[str]:
    argv = list(command)
    options = [a for a in parser._actions if a.option_strings
               and not isinstance(a, (argparse._HelpAction, argparse._VersionAction))]
    for action in draw(st.lists(st.sampled_from(options), max_size=4)) if options else []:
        argv.append(draw(st.sampled_from(action.option_strings)))
        n = action.nargs
        count = 0 if n == 0 else draw(st.integers(1, 2)) if n in ("+", "*") else \
            n if isinstance(n, int) else 1
        argv += [_value(action, pool, draw) for _ in range(count)]
    for action in parser._actions:
        if not action.option_strings and not isinstance(action, argparse._SubParsersAction):
            if action.nargs != "?" or draw(st.booleans()):
                argv.append(_value(action, pool, draw))
    if draw(st.integers(0, 9)) == 0:  # an unknown option now and then
        argv.insert(draw(st.integers(len(command), len(argv))), "--" + draw(
            st.text("abcdefgh-", min_size=1, max_size=6)))
    return _bounded(command, argv, pool)


def _bounded(command: tuple[str, ...], argv: list[str], pool: dict) -> list[str]:
    """Keep a fuzzed command cheap: emulated/identified time at most MAX_SECONDS, outputs
    under the pool's directory, no figures."""
    out = argv[:]
    for i, tok in enumerate(out[:-1]):
        if tok == "--duration":
            try:
                if float(out[i + 1]) > MAX_SECONDS:
                    out[i + 1] = str(MAX_SECONDS)
            except ValueError:
                pass
    if command[0] in ("run", "ident") and "--duration" not in out:
        out += ["--duration", str(MAX_SECONDS)]
    if command[0] == "run" and "--quiet" not in out:
        out.append("--quiet")
    if command[0] == "ident" and "--no-plots" not in out:
        out.append("--no-plots")
    if command[0] in ("run", "ident") and "--out" not in out:
        out += ["--out", str(Path(pool["root"][0]) / "out-default")]
    return out


def _cli(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(argv)
        except SystemExit as exc:  # argparse: usage errors (2), --help and --version (0)
            code = exc.code if isinstance(exc.code, int) else 2
    return code, out.getvalue(), err.getvalue()


VERDICT_WORDS = ("MISSES", "DOES NOT FIT", "misses", "NO")


def test_fuzz_cli(pool: dict, monkeypatch) -> None:
    tally = Tally("command line")
    monkeypatch.chdir(pool["root"][0])  # relative outputs land in the fuzzer's directory

    @fuzz_settings(60)
    @given(st.data())
    def one(data: st.DataObject) -> None:
        command = data.draw(st.sampled_from(sorted(COMMANDS)))
        argv = _argv(command, COMMANDS[command], pool, data.draw)
        tally.input(*argv)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            code, out, err = _cli(argv)
        assert "Traceback" not in err + out, (argv, err)
        assert code in (0, 1, 2), f"{argv}: exit {code}: {err}"
        tally.outcome(f"exit {code}")
        if code == 1 and "error:" in err:
            line = one_line_error(err, prefix=f"rtemu {command[0]}")
            named = [t for t in argv[len(command):]
                     if t and (repr(t) in line or (len(t) > 1 and t in line))]
            assert named or "expected" in line, (argv, line)
        elif code == 1:  # a negative verdict, said on stdout
            assert any(w in out for w in VERDICT_WORDS), (argv, out, err)

    one()
    tally.report()
    assert len(tally.seen) >= fuzz_settings(60).max_examples // 2
