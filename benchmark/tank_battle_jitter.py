"""A battle team's win, draw and loss rates against each bot, with start states that vary.

    python benchmark/tank_battle_jitter.py CHECKPOINT... --jitter 0 2 [--episodes 100] [--seed 20000] [--bots bot:hard]

On the shipped battle map the spawn cells are fixed and the hard bot draws random numbers only
when no enemy is in sight, so a deterministic team meets it in nearly the same game from every
start state: a win rate over many episodes measures one game (docs/results.md). The scenario rule
``spawn_jitter`` starts each tank on a random free tile at most that many tiles from its spawn
cell; this script evaluates each checkpoint's deterministic team on its training map (the shipped
one, or its run's ``--scenario``) with each ``--jitter`` value, ``--episodes`` episodes (one per env
copy, seeds from ``--seed``) per bot. To choose among a run's checkpoints, use other seeds than the
final measure's (e.g. ``--seed 30000``). Each line also says how the games ended, per winner: the
outcome's reason (``base_destroyed``, ``tanks_destroyed``, ``time_up``) and the mean episode length.
"""

from __future__ import annotations

import argparse
from collections import defaultdict

import numpy as np
import torch

from cleanrl_marl.checkpoints import load_checkpoint
from cleanrl_marl.envs import tank_task
from cleanrl_marl.evaluation import INFERENCE_THREADS, make_eval_env, outcome_rates, rollout
from cleanrl_marl.opponents import BOT_OPPONENTS
from tank.env import shipped_scenario
from tank.workbook import load_scenario


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoints", nargs="+", help="tank battle checkpoints (.cleanrl_model)")
    parser.add_argument("--jitter", type=int, nargs="+", default=[0, 2], help="spawn_jitter values (tiles)")
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--seed", type=int, default=20_000)
    parser.add_argument("--bots", nargs="+", default=list(BOT_OPPONENTS), choices=BOT_OPPONENTS)
    args = parser.parse_args()
    torch.set_num_threads(INFERENCE_THREADS)
    for path in args.checkpoints:
        checkpoint = load_checkpoint(path)
        for jitter in args.jitter:
            trained_on = checkpoint.training_scenario() or shipped_scenario(tank_task(checkpoint.env_id).scenario)
            scenario = load_scenario(trained_on).replace_rules(spawn_jitter=jitter)
            for bot in args.bots:
                envs = make_eval_env(checkpoint, args.episodes, scenario=scenario, opponent=bot)  # its mask as trained
                episodes = rollout(checkpoint.policy(), envs, seed=args.seed)
                envs.close()
                rates = outcome_rates(episodes.outcomes)
                print(f"{path}: spawn_jitter {jitter}, {bot}: " + ", ".join(f"{k} {v:.2f}" for k, v in rates.items())
                      + "; " + how_they_ended(episodes), flush=True)


def how_they_ended(episodes) -> str:
    """Per winner, how its games ended and their mean length: ``red by base_destroyed 75 (41.1 steps), ...``."""
    lengths = defaultdict(list)  # (winner, reason) -> episode lengths, in order of first appearance
    for outcome, length in zip(episodes.outcomes, episodes.length):
        lengths[outcome["winner"], outcome["reason"]].append(length)
    most_first = sorted(lengths.items(), key=lambda item: -len(item[1]))
    return ", ".join(f"{winner} by {reason} {len(ends)} ({np.mean(ends):.1f} steps)" for (winner, reason), ends in most_first)


if __name__ == "__main__":
    main()
