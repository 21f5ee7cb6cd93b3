"""Command-line tool for scenario workbooks.

    python -m tank.scenario_cli validate FILE [FILE ...]   # check workbooks, print a summary
    python -m tank.scenario_cli template FILE [--height H --width W]   # write a blank scenario
    python -m tank.scenario_cli rules                      # the rules sheet's rules as a markdown table

(also installed as the ``tank-scenario`` command). ``validate`` exits with status 1 and
the error (sheet and cell) when a workbook is malformed.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .rules import ScenarioError, rules_table
from .scenario import TEAM_NAMES, Scenario
from .workbook import load_scenario, write_template


def summary(scenario: Scenario) -> str:
    """One-line description of a valid scenario."""
    teams = ", ".join(
        f"{TEAM_NAMES[t]}: {len(scenario.spawns[t])} tank{'s' if len(scenario.spawns[t]) != 1 else ''}"
        f"{' + base' if scenario.bases[t] else ''}"
        for t in (0, 1)
        if scenario.spawns[t]
    )
    points = ""
    if scenario.rules.active_points:
        points = f", {scenario.rules.active_points} of {len(scenario.point_candidates)} points active"
    return f"{scenario.height}x{scenario.width} map, {teams}{points}, {scenario.rules.max_steps} steps"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m tank.scenario_cli", description=__doc__.split("\n\n")[0])
    commands = parser.add_subparsers(dest="command", required=True)
    validate = commands.add_parser("validate", help="check scenario workbooks")
    validate.add_argument("files", nargs="+", type=Path)
    template = commands.add_parser("template", help="write a blank scenario workbook")
    template.add_argument("file", type=Path)
    template.add_argument("--height", type=int, default=13, help="map rows (default 13)")
    template.add_argument("--width", type=int, default=13, help="map columns (default 13)")
    template.add_argument("--force", action="store_true", help="overwrite an existing file")
    commands.add_parser("rules", help="print every rule (default, allowed values, meaning) as a markdown table")
    args = parser.parse_args(argv)

    if args.command == "rules":
        print(rules_table(), end="")
        return 0

    if args.command == "validate":
        failed = False
        for path in args.files:
            try:
                print(f"{path}: OK, {summary(load_scenario(path))}")
            except ScenarioError as error:
                print(f"error: {error}", file=sys.stderr)
                failed = True
        return 1 if failed else 0
    if args.file.exists() and not args.force:
        print(f"error: {args.file} exists (pass --force to overwrite)", file=sys.stderr)
        return 1
    try:
        write_template(args.file, args.height, args.width)
    except ValueError as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    print(f"wrote {args.file}: edit the map, units and rules sheets, then run validate")
    return 0


if __name__ == "__main__":
    sys.exit(main())
