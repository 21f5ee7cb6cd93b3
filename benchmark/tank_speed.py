"""Environment speed: tank scoring (3 tanks) and battle (3 v 3) against mpe2's simple_spread_v4.

Steps per second of ParallelEnv.step with observations built, random actions (drawn in
advance, so the sampler is not timed), no rendering; resets are included. Every env is run
in the same process, interleaved over several rounds, and reported as a ratio to mpe2
(these machines are noisy, so only the ratios mean much).

    python benchmark/tank_speed.py [--seconds 0.5] [--rounds 8] [--profile scoring|battle]
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import statistics
import time

import numpy as np


def make_envs():
    from mpe2 import simple_spread_v4

    from tank import battle_v0, scoring_v0

    return {
        "mpe2 simple_spread_v4 (N=3)": lambda: simple_spread_v4.parallel_env(N=3, continuous_actions=True),
        "tank scoring (3 tanks)": lambda: scoring_v0.parallel_env(),
        "tank battle (3 v 3 easy bot)": lambda: battle_v0.parallel_env(bot_difficulty="easy"),
        "tank battle (3 v 3 hard bot)": lambda: battle_v0.parallel_env(bot_difficulty="hard"),
        "tank battle (3 v 3 both teams agents)": lambda: battle_v0.parallel_env(controlled_teams=("red", "blue")),
    }


def steps_per_second(env, seconds: float, seed: int = 0) -> float:
    """Run random play for about ``seconds`` and return env steps per second."""
    rng = np.random.default_rng(seed)
    space = env.action_space(env.possible_agents[0])
    table = rng.uniform(space.low, space.high, (4096, len(env.possible_agents), *space.shape)).astype(space.dtype)
    agent_slot = {agent: k for k, agent in enumerate(env.possible_agents)}
    env.reset(seed=seed)
    steps, start = 0, time.perf_counter()
    deadline = start + seconds
    while True:
        for _ in range(200):
            if not env.agents:
                env.reset()
            row = table[steps % len(table)]
            env.step({agent: row[agent_slot[agent]] for agent in env.agents})
            steps += 1
        if time.perf_counter() >= deadline:
            return steps / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=0.5, help="seconds per env per round")
    parser.add_argument("--rounds", type=int, default=8, help="interleaved rounds (medians are reported)")
    parser.add_argument("--profile", choices=["scoring", "battle"], help="also print a cProfile of this task")
    args = parser.parse_args()

    factories = make_envs()
    envs = {name: make() for name, make in factories.items()}
    reference = "mpe2 simple_spread_v4 (N=3)"
    rates: dict[str, list[float]] = {name: [] for name in envs}
    for _ in range(args.rounds):  # short interleaved rounds: load changes hit every env alike
        for name, env in envs.items():
            rates[name].append(steps_per_second(env, args.seconds))
    print(f"{'environment':40s} {'steps/s':>10s} {'x mpe2':>8s}   (median over {args.rounds} rounds; ratio per round)")
    for name, values in rates.items():
        ratio = statistics.median(v / r for v, r in zip(values, rates[reference]))
        print(f"{name:40s} {statistics.median(values):10.0f} {ratio:8.2f}")

    if args.profile:
        name = "tank scoring (3 tanks)" if args.profile == "scoring" else "tank battle (3 v 3 easy bot)"
        profiler = cProfile.Profile()
        profiler.enable()
        steps_per_second(factories[name](), args.seconds)
        profiler.disable()
        pstats.Stats(profiler).sort_stats("tottime").print_stats(15)


if __name__ == "__main__":
    main()
