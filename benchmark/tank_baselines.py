"""Random and greedy-scorer teams on tank_scoring, under the scripts' evaluation protocol.

    python benchmark/tank_baselines.py [--seeds 1 2 3] [--scenario my_map.xlsx] [--action-mask]

The same envs as a training run's evaluations (``make_env("tank_scoring", 20)``: as the tank
training default, without the paper's action mask unless ``--action-mask``; 20 episodes of 500
steps, one per env copy, reset with ``seed + 10000``) and the same statistic (``evaluation.rollout``: the mean team return, the sum over the three tanks). Prints the
mean over the seeds' evaluations with a 95 % t interval over all 20 x len(seeds) episodes, for a
uniformly random team and for benchmark/tank_greedy.py's greedy scorer.
"""

from __future__ import annotations

import argparse

import gymnasium
import numpy as np
from scipy import stats

from cleanrl_marl.envs import make_env
from cleanrl_marl.evaluation import rollout
from tank_greedy import greedy_scorer_factory  # noqa: E402 (benchmark/ is the script's folder)


def greedy_team(envs):
    """A joint policy for ``rollout``: one greedy scorer per tank and env copy (each remembers its last step)."""
    space = gymnasium.spaces.Box(-1.0, 1.0, (envs.observation_sizes[0],), np.float32)
    layout = envs.observation_layouts[0]
    scorers = [[greedy_scorer_factory(agent, space, None, layout) for _ in range(envs.num_envs)] for agent in envs.agents]

    def policy(observations):
        return [np.stack([scorer(obs) for scorer, obs in zip(per_agent, per_copy)]).astype(np.float32)
                for per_agent, per_copy in zip(scorers, observations)]

    return policy


def random_team(envs, rng):
    def policy(observations):
        return [rng.uniform(-1.0, 1.0, size=(envs.num_envs, size)).astype(np.float32) for size in envs.action_sizes]

    return policy


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3], help="training seeds whose eval envs to use")
    parser.add_argument("--scenario", help="a scoring workbook instead of the shipped map")
    parser.add_argument("--action-mask", action="store_true", help="apply the paper's mask, as a run with --action-mask")
    args = parser.parse_args()
    envs = make_env("tank_scoring", 20, scenario=args.scenario, action_mask=args.action_mask)
    results = {"random": [], "greedy scorer": []}
    for seed in args.seeds:
        rng = np.random.default_rng(seed)
        results["random"] += rollout(random_team(envs, rng), envs, seed=seed + 10_000).team_return.tolist()
        results["greedy scorer"] += rollout(greedy_team(envs), envs, seed=seed + 10_000).team_return.tolist()
    for name, returns in results.items():
        returns = np.array(returns)
        half = stats.t.ppf(0.975, len(returns) - 1) * returns.std(ddof=1) / np.sqrt(len(returns))
        print(f"{name:14s} mean eval team return {returns.mean():7.2f} +- {half:.2f} (95 % CI, {len(returns)} episodes)")


if __name__ == "__main__":
    main()
