"""Rebuild the shipped scenario workbooks from the text maps below.

    python tank/tank/scenarios/build_scenarios.py              # writes every .xlsx file next to this script
    python tank/tank/scenarios/build_scenarios.py people_battle   # only people_battle.xlsx

Map characters: '.' empty, 'W' brick, 'S' stone, 'P' point candidate, 'R' / 'B' red / blue
tank spawn, 'r' / 'b' red / blue base (written as the workbook codes RB / BB).
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

from tank.rules import DEFAULT_UNITS, UnitType
from tank.workbook import write_scenario

_CODES = {"r": "RB", "b": "BB"}

SCORING = """
P.......WW.........P
.SS.............SS..
.S....P.....W....S..
.....WWW...WW.......
..P.......S.....P...
......SS..S.........
..W.........WWW.....
..W...R.R.R.........
.........P.....S....
.SSS.........W.S....
.............W......
.....WW.............
..P.....S.....SSS...
........S.......P...
...WW.......WW......
.........P..........
..S.....WWW......S..
..S..............S..
.SS....W.....W...SS.
P...................
"""

# battle: the bottom half mirrors the top half (red at the bottom, blue at the top)
BATTLE_TOP = """
B........WbW........B
.........WWW.........
..........B..........
.SS..WWW.....WWW..SS.
.SS..W.........W..SS.
.....W...SSS...W.....
..WW.............WW..
..W....WW...WW....W..
S.......W...W.......S
SS..WW.........WW..SS
....W....SSS....W....
"""

DUEL = """
...WWbWW.....
....WBW......
.............
.SS.W...W.SS.
.S.........S.
...W..S..W...
.W..SSSSS..W.
...W..S..W...
.S.........S.
.SS.W...W.SS.
.............
......WRW....
.....WWrWW...
"""

MAZE = """
R.......W......P
.SSSSS..W.SSSSS.
.S...P..W.....S.
.S.WWWWWWWWWW.S.
.S.W........W...
...W.SSSSSS.W.P.
P..W.S....S.W...
.R.W.S.PP.S.W.S.
...W.S....S.W.S.
.S.W.SSSS.S.W.S.
.S.W......S.W...
.S.WWWWW..S.WW..
.S......P.......
.SSSSSS..SSSSS..
..R....P.......P
..........W....P
"""

SKIRMISH = """
B.............B
...............
..SS..W.W..SS..
..S....W....S..
.......W.......
..W..S...S..W..
.WW..S.W.S..WW.
.......W.......
.WW..S.W.S..WW.
..W..S...S..W..
.......W.......
..S....W....S..
..SS..W.W..SS..
...............
R.............R
"""


# the people's battle (docs/tank.md, "Bots that play as people do"): a brick maze two rows taller than
# battle, each base in a stone-sided brick ring, mirrored top to bottom like battle
PEOPLE_BATTLE_TOP = """
B.......SWbWS.......B
........SWWWS........
..........B..........
.WWWW.WWW...WWW.WWWW.
.W......W.W.W......W.
.W.WWWW.W.W.W.WWWW.W.
...W......W......W...
WW.W.SS.WWWWW.SS.W.WW
...W....W...W....W...
.WWWWW..W.S.W..WWWWW.
.W.....WW...WW.....W.
.W.SWW.........WWS.W.
...WWW.WWWWWWW.WWW...
.S.................S.
..WW..S..WWW..S..WW..
..W....W.....W....W..
"""


def grid(text: str) -> list[list[str]]:
    """Rows of workbook tile codes from a text map; all rows must have the same length."""
    rows = [line for line in text.strip("\n").splitlines()]
    if len({len(row) for row in rows}) != 1:
        raise ValueError(f"ragged map: row lengths {[len(row) for row in rows]}")
    return [[_CODES.get(ch, ch) for ch in row] for row in rows]


def mirrored(top: str) -> str:
    """The full map whose bottom half is the top half upside down with the teams swapped."""
    rows = top.strip("\n").splitlines()
    swap = str.maketrans({"B": "R", "b": "r"})
    return "\n".join(rows + [row.translate(swap) for row in reversed(rows[:-1])])


# the paper's scoring task: 3 tanks, 500 steps, 10 candidates, 3 active, +2 per point
PAPER_SCORING_RULES = {"max_steps": 500, "active_points": 3, "reward_point": 2.0, "reward_point_distance": 0.1}
# what lets a deterministic policy navigate (docs/tank.md, "Navigation rules"): shaping on the path
# around stone walls, and the blocked directions and time left in the observation
NAVIGATION_RULES = {"path_distance": 1, "observe_status": 1}
# the scoring maps also count each tank's steps standing (docs/tank.md): a deterministic policy pushing
# into a wall sees its input change and tries another way (Fig. 12, docs/results.md); not yet measured
# on battle, so battle.xlsx (and the battle team that ships) go without it
STALL_RULES = {"observe_stall": 1}
PAPER_BATTLE_RULES = {"max_steps": 500}
ATTACK_RULES = {"reward_base_distance": 0.1, "spawn_jitter": 2}
# battle also marks the enemies in line with each tank (docs/tank.md): the hard bot fires along those
# lines, and with the bits the battle recipe beats it more often (docs/results.md, "Enemy-line bits")
LINE_RULES = {"observe_lines": 1}
# the people's battle, chosen by benchmark/people_battle.py (docs/tank.md, "Bots that play as people do"):
# battle's rules with rounds of 600 steps (150 s at the play window's 4 steps/s); tanks of 8 HP that fire
# every 8 steps, so that a fight lasts long enough for a person to see it and step aside, and bases of
# 6 HP, so that a rush that gets a line on one wins about a third of its games against defenders
PEOPLE_BATTLE_RULES = {**PAPER_BATTLE_RULES, **NAVIGATION_RULES, **ATTACK_RULES, **LINE_RULES, "max_steps": 600}
PEOPLE_BATTLE_UNITS = {"tank": {"hp": 8.0, "fire_cooldown": 8}, "base": {"hp": 6.0}}

SCENARIOS = {
    "scoring": (SCORING, {**PAPER_SCORING_RULES, **NAVIGATION_RULES, **STALL_RULES}),
    # the paper's reading of the scoring task: Manhattan shaping, no status slot (the Fig. 12 runs before them)
    "scoring_paper": (SCORING, PAPER_SCORING_RULES),
    # the paper's battle task, 3 v 3 with a base each, with the navigation rules, shaping toward the
    # enemy base and the enemy-line bits (what lets a team learn to attack: docs/tank.md, "Navigation rules")
    "battle": (mirrored(BATTLE_TOP), {**PAPER_BATTLE_RULES, **NAVIGATION_RULES, **ATTACK_RULES, **LINE_RULES}),
    # the paper's reading of the battle task (the battle runs before the navigation rules)
    "battle_paper": (mirrored(BATTLE_TOP), PAPER_BATTLE_RULES),
    "duel": (DUEL, {"max_steps": 300}),
    "maze_scoring": (MAZE, {"max_steps": 500, "active_points": 3, **NAVIGATION_RULES, **STALL_RULES}),
    # no bases: a team wins only by destroying every enemy tank
    "skirmish": (SKIRMISH, {"max_steps": 400, "win_destroy_base": 0}),
    # a battle for people to play: longer, and a rush is not a sure win (map, rules and units above)
    "people_battle": (mirrored(PEOPLE_BATTLE_TOP), PEOPLE_BATTLE_RULES, PEOPLE_BATTLE_UNITS),
}
"""name -> (text map, rules, and optionally unit changes: :func:`unit_types`) of every shipped workbook."""


def unit_types(changes: dict[str, dict]) -> dict[str, UnitType]:
    """The default unit types (the units sheet's rows ``tank`` and ``base``, both teams') with ``changes``:
    row -> attribute -> value."""
    return {kind: dataclasses.replace(unit, **changes.get(kind, {})) for kind, unit in DEFAULT_UNITS.items()}


def write(path: str | Path, text: str, rules: dict, units: dict[str, dict] | None = None) -> None:
    """Write the workbook of a text map with these rules and unit changes (:func:`unit_types`; None: none)."""
    write_scenario(path, grid(text), units=unit_types(units or {}), rules=rules)


def main(names: list[str] | None = None) -> None:
    """Write the workbooks ``names`` (default: every one of :data:`SCENARIOS`) next to this script."""
    here = Path(__file__).resolve().parent
    for name in names or SCENARIOS:
        if name not in SCENARIOS:
            raise SystemExit(f"unknown scenario {name!r} (known: {', '.join(SCENARIOS)})")
        write(here / f"{name}.xlsx", *SCENARIOS[name])
        print(f"wrote {here / f'{name}.xlsx'}")


if __name__ == "__main__":
    main(sys.argv[1:])
