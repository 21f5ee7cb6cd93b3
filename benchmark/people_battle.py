"""Scripted matches on the people's battle map: who wins, how long a game lasts, how rounds end.

    python benchmark/people_battle.py                      # the shipped people_battle.xlsx
    python benchmark/people_battle.py --candidate lanes    # one of the maps tried on the way (CANDIDATES)
    python benchmark/people_battle.py --scenario MAP.xlsx --games 30

Every ordered pair of the scripted bots (``tank.bots.DIFFICULTIES``: easy, hard, rush, defend) plays
``--games`` games, the first as red, the second as blue (the env's own bot; red is driven by the same
``ScriptedBot`` through ``tank.controllers.BotController``); game k of every pair starts from env seed
``--first-seed`` + k, whose spawn jitter (rule ``spawn_jitter``) varies the start. The table gives red's
wins, draws and blue's wins, the median game length in steps and in seconds at ``--fps`` (steps per
second; default the play window's speed with people playing, ``tank.play.HUMAN_FPS``), and how the
games ended. Below it: the goals of the people's battle (docs/tank.md, "Bots that play as people
do"), measured. The games are seeded throughout: the table repeats exactly.
"""

from __future__ import annotations

import argparse
import itertools
import tempfile
import time
from collections import Counter
from pathlib import Path

import numpy as np

from tank.bots import DIFFICULTIES
from tank.controllers import BotController
from tank.env import TankEnv, shipped_scenario
from tank.episode import run_episode
from tank.play import HUMAN_FPS
from tank.scenarios import build_scenarios
from tank.workbook import load_scenario

REASONS = ("base_destroyed", "tanks_destroyed", "time_up")

# the maps tried before the shipped one, in the order tried (docs/tank.md holds the table of each): each
# is (text map, rules, unit changes), as tank/tank/scenarios/build_scenarios.py writes them
_LANES_TOP = """
B.......SWbWS.......B
........SWWWS........
..........B..........
SSSSSS..WW.WW..SSSSSS
.....S.........S.....
.....S..SSSSS..S.....
..W..S....W....S..W..
..W.......W.......W..
..W..SSS..W..SSS..W..
.....S.........S.....
SSS..S..WWWWW..S..SSS
.........S.S.........
..WW.....S.S.....WW..
.SSSS...........SSSS.
.....WW.......WW.....
"""
_PEOPLE = build_scenarios.mirrored(build_scenarios.PEOPLE_BATTLE_TOP)
# the people's maze without its two rows nearest the middle: 27 rows
_SHORT_MAZE = build_scenarios.mirrored("\n".join(build_scenarios.PEOPLE_BATTLE_TOP.strip("\n").splitlines()[:-2]))
_RULES = build_scenarios.PEOPLE_BATTLE_RULES  # battle's, with rounds of 600 steps
_STURDY = {"tank": {"hp": 5.0}, "base": {"hp": 15.0}}
_SLOW_FIRE = {"tank": {"hp": 5.0, "fire_cooldown": 8}, "base": {"hp": 15.0}}
CANDIDATES: dict[str, tuple[str, dict, dict]] = {
    "battle": (build_scenarios.mirrored(build_scenarios.BATTLE_TOP), build_scenarios.SCENARIOS["battle"][1], {}),
    "lanes": (build_scenarios.mirrored(_LANES_TOP), _RULES, _STURDY),
    "maze27": (_SHORT_MAZE, _RULES, _STURDY),
    "maze27_slow_fire": (_SHORT_MAZE, _RULES, _SLOW_FIRE),
    "maze31_base15": (_PEOPLE, _RULES, _SLOW_FIRE),
    "maze31_base6": (_PEOPLE, _RULES, {"tank": {"hp": 5.0, "fire_cooldown": 8}, "base": {"hp": 6.0}}),
    "maze31_hp6": (_PEOPLE, _RULES, {"tank": {"hp": 6.0, "fire_cooldown": 8}, "base": {"hp": 6.0}}),
}


def match(env: TankEnv, red: str, seed: int) -> tuple[str, str, int]:
    """One game of ``env`` (its own bot drives blue), the ``red`` bot driving red, from env seed ``seed``:
    (winner, reason, steps)."""
    red_bot = BotController(red, seed=seed)
    result = run_episode(env, dict.fromkeys(env.possible_agents, red_bot), seed=seed)
    return result.winner, result.reason, result.steps


def table(scenario, games: int, first_seed: int) -> dict[tuple[str, str], dict]:
    """``(red, blue)`` -> {"wins": Counter of winners, "ends": Counter of reasons, "steps": list} per pair."""
    results = {}
    for red, blue in itertools.product(DIFFICULTIES, DIFFICULTIES):
        env = TankEnv(scenario, controlled_teams=("red",), bot_difficulty=blue)
        wins, ends, steps = Counter(), Counter(), []
        for k in range(games):
            winner, reason, length = match(env, red, first_seed + k)
            wins[winner] += 1
            ends[reason] += 1
            steps.append(length)
        results[red, blue] = {"wins": wins, "ends": ends, "steps": steps}
    return results


def print_table(results: dict, fps: float) -> None:
    print(f"| red | blue | red wins / draws / blue wins | median steps | median s at {fps:g} steps/s | "
          "base destroyed / tanks destroyed / time up |")
    print("|---|---|---|---|---|---|")
    for (red, blue), r in results.items():
        wins, ends, median = r["wins"], r["ends"], float(np.median(r["steps"]))
        print(f"| {red} | {blue} | {wins['red']} / {wins['draw']} / {wins['blue']} | {median:.0f} | "
              f"{median / fps:.0f} | {' / '.join(str(ends[reason]) for reason in REASONS)} |")


def share(results: dict, kind: str, against: str) -> tuple[int, int]:
    """(games ``kind`` won, games played) against ``against``, ``kind`` as red and as blue."""
    won = results[kind, against]["wins"]["red"] + results[against, kind]["wins"]["blue"]
    return won, sum(results[kind, against]["wins"].values()) + sum(results[against, kind]["wins"].values())


def print_goals(results: dict, fps: float) -> None:
    """The people's battle's goals, measured (docs/tank.md)."""
    rush, played = share(results, "rush", "defend")
    defend, _ = share(results, "defend", "rush")
    print(f"rush against defend: rush wins {rush} of {played}, defend {defend} (goal: the defender wins a fair share)")
    rush_easy, played = share(results, "rush", "easy")
    print(f"rush against easy: rush wins {rush_easy} of {played} (goal: mostly)")
    # the games a person's stand-ins (the other bots) play against the hard bot, either side
    hard_games = [s for (red, blue), r in results.items() if (red == "hard") != (blue == "hard") for s in r["steps"]]
    median = float(np.median(hard_games))
    print(f"easy, rush and defend against the hard bot: median game {median:.0f} steps, {median / fps:.0f} s at "
          f"{fps:g} steps/s (goal: at least 30 s)")
    red = sum(r["wins"]["red"] for r in results.values())
    blue = sum(r["wins"]["blue"] for r in results.values())
    print(f"sides, over every pair (each pair plays both ways round): red wins {red}, blue wins {blue} "
          "(goal: about even)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--scenario", type=Path, help="a scenario workbook (default: the shipped people_battle.xlsx)")
    where.add_argument("--candidate", choices=sorted(CANDIDATES), help="a map tried before the shipped one")
    parser.add_argument("--games", type=int, default=100, help="games per ordered pair (default 100)")
    parser.add_argument("--first-seed", type=int, default=20_000,
                        help="env seed of each pair's first game (default 20000: seeds that chose nothing)")
    parser.add_argument("--fps", type=float, default=HUMAN_FPS,
                        help=f"steps per second for the lengths in seconds (default {HUMAN_FPS}: the play "
                             "window's speed with people playing, tank.play.HUMAN_FPS)")
    args = parser.parse_args()
    if args.candidate is not None:
        path = Path(tempfile.mkdtemp()) / f"{args.candidate}.xlsx"
        build_scenarios.write(path, *CANDIDATES[args.candidate])
    else:
        path = args.scenario or shipped_scenario("people_battle.xlsx")
    scenario = load_scenario(path)
    print(f"{args.candidate or path}: {args.games} games per pair from seed {args.first_seed}; "
          f"seconds at {args.fps:g} steps/s")
    start = time.perf_counter()
    results = table(scenario, args.games, args.first_seed)
    print_table(results, args.fps)
    print_goals(results, args.fps)
    print(f"({time.perf_counter() - start:.0f} s)")


if __name__ == "__main__":
    main()
