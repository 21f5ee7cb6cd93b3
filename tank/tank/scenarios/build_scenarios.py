"""Rebuild the shipped scenario workbooks from the text maps below.

    python tank/tank/scenarios/build_scenarios.py        # writes the .xlsx files next to this script

Map characters: '.' empty, 'W' brick, 'S' stone, 'P' point candidate, 'R' / 'B' red / blue
tank spawn, 'r' / 'b' red / blue base (written as the workbook codes RB / BB).
"""

from __future__ import annotations

from pathlib import Path

from tank.scenario import write_scenario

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
}


def main() -> None:
    here = Path(__file__).resolve().parent
    for name, (text, rules) in SCENARIOS.items():
        write_scenario(here / f"{name}.xlsx", grid(text), rules=rules)
        print(f"wrote {here / f'{name}.xlsx'}")


if __name__ == "__main__":
    main()
