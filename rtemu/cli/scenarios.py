"""``rtemu scenarios``: list the shipped scenarios, one line each."""

from __future__ import annotations

import argparse


def add_subparser(subparsers) -> None:
    """Register ``rtemu scenarios``."""
    parser = subparsers.add_parser(
        "scenarios",
        help="list the shipped scenarios",
        description="List the shipped scenarios (run one with `rtemu run NAME`).",
    )
    parser.add_argument("--paths", action="store_true", help="also show each file's path")
    parser.set_defaults(func=_do_scenarios, command="scenarios")


def _do_scenarios(args: argparse.Namespace) -> int:
    from rtemu.resources import scenario_dir
    from rtemu.scenario import DEFAULT_SCENARIO, load_scenario, scenario_names

    names = scenario_names()
    width = max((len(n) for n in names), default=0)
    for name in names:
        # the shipped file itself: a file of that name in the current directory is not it
        s = load_scenario(scenario_dir() / f"{name}.toml", check_deps=False)
        mark = " (default)" if name == DEFAULT_SCENARIO else ""
        line = f"{name:<{width}}  {s.description}{mark}"
        if args.paths:
            line += f"  [{s.path}]"
        print(line)
    return 0
