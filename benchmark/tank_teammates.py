"""A team with one of its tanks handed to a weaker player: how much of its strength is left.

    python benchmark/tank_teammates.py                                  # the shipped battle team, tank 0
    python benchmark/tank_teammates.py --tanks 0 1 2 --games 100
    python benchmark/tank_teammates.py --team runs/x/matd3.cleanrl_model --stand-in bot:hard --tasks people_battle

In pvai a person steers one tank of a team whose other tanks a trained team drives. Here the easy bot
stands in for the person (``--stand-in``): the team (``--team``, a league player: a checkpoint file or
``pretrained:battle``) plays red with its tank k driven by the stand-in, against each of ``--opponents``
as blue, ``--games`` games per row from env seed ``--first-seed`` + k (start states that no training,
selection or other measure uses: see ``cleanrl_marl.league.FIRST_SEED``). The first row of every
opponent is the full team. Games are played as the league plays them (``cleanrl_marl.league``: both
teams agents of the env, blue's view mirrored, each tank by its own controller through
``tank.episode.run_episode``), so the table repeats exactly.
"""

from __future__ import annotations

import argparse
from collections import Counter
from typing import Any

import torch

from cleanrl_marl.evaluation import INFERENCE_THREADS
from cleanrl_marl.league import TEAMS, Player, check_fits, make_league_env, parse_player
from tank.episode import run_episode

FIRST_SEED = 70_000


def play_row(env: Any, team: Player, stand_in: Player | None, tank: int | None, opponent: Player, games: int,
             first_seed: int) -> Counter:
    """Red's wins / draws / losses ("red", "draw", "blue") over ``games`` games of ``team`` (its tank ``tank``
    driven by ``stand_in``; all its own with ``tank`` None) against ``opponent``."""
    outcomes: Counter = Counter()
    for seed in range(first_seed, first_seed + games):
        controllers = {**team.controllers(env, TEAMS[0], 2 * seed), **opponent.controllers(env, TEAMS[1], 2 * seed + 1)}
        if tank is not None:
            agent = f"{TEAMS[0]}_{tank}"
            controllers[agent] = stand_in.controllers(env, TEAMS[0], 2 * seed)[agent]
        outcomes[run_episode(env, controllers, seed=seed).winner] += 1
    return outcomes


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--team", default="pretrained:battle", help="the team measured (a league player)")
    parser.add_argument("--stand-in", default="bot:easy", help="who drives the handed-over tank (a league player)")
    parser.add_argument("--tanks", type=int, nargs="+", default=[0], help="the tanks handed over, one row each")
    parser.add_argument("--opponents", nargs="+", default=["bot:easy", "bot:hard"], help="blue, one block each")
    parser.add_argument("--tasks", nargs="+", default=["battle", "people_battle"], help="the maps (tank tasks)")
    parser.add_argument("--games", type=int, default=100, help="games per row")
    parser.add_argument("--first-seed", type=int, default=FIRST_SEED, help="env seed of the first game")
    args = parser.parse_args()
    torch.set_num_threads(INFERENCE_THREADS)
    team, stand_in = parse_player(args.team), parse_player(args.stand_in)
    opponents = [parse_player(name) for name in args.opponents]
    print(f"{args.team} as red, one tank driven by {args.stand_in}; {args.games} games a row from seed "
          f"{args.first_seed}\n")
    print("| map | blue | red's tank driven by the stand-in | red wins | draws | red losses |")
    print("|---|---|---|---|---|---|")
    for task in args.tasks:
        env = make_league_env(task)
        for player in (team, stand_in, *opponents):
            check_fits(player, env, task)
        for opponent in opponents:
            for tank in (None, *args.tanks):
                outcomes = play_row(env, team, stand_in, tank, opponent, args.games, args.first_seed)
                who = "none (the full team)" if tank is None else f"{TEAMS[0]}_{tank}"
                print(f"| {task} | {opponent.name} | {who} | {outcomes['red']} | {outcomes['draw']} | "
                      f"{outcomes['blue']} |", flush=True)
        env.close()


if __name__ == "__main__":
    main()
