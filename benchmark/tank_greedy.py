"""A scripted greedy scorer for tank_scoring against uniformly random play.

    python benchmark/tank_greedy.py [--episodes 20]

Each tank drives to its nearest active scoring point, reading only its own observation
(through the env's ``observation_layout``, never the game): the point slots' relative
positions give the target, the image's stone, brick and friendly-unit channels next to the
tank say which way is blocked, it shoots a brick in its way, and when its position did not
change since its last step (a team-mate wanted the same tile) it takes a random free way. Episode k uses seed k and the env's default
length (500 steps). Prints the mean episode team return (the sum over the agents of each
agent's return) with a 95 % t confidence interval, for the greedy and the random policy.

``greedy_scorer_factory`` has the play tool's policy-factory signature, so it also works as
``python -m tank.play --task scoring --mode bvb --red-policy benchmark.tank_greedy:greedy_scorer_factory``
(run from the repository root).
"""

from __future__ import annotations

import argparse
import statistics
from collections.abc import Callable
from typing import Any

import numpy as np

from tank import scoring_v0
from tank.controllers import random_policy
from tank.observation import SLOT_WIDTH
from tank.views import IMAGE_CHANNELS, WINDOW

CENTRE = WINDOW // 2
# per direction (up, right, down, left): the joystick action and the image tile next to the tank
STICKS = ((0.0, 1.0), (1.0, 0.0), (0.0, -1.0), (-1.0, 0.0))
NEIGHBOURS = ((CENTRE - 1, CENTRE), (CENTRE, CENTRE + 1), (CENTRE + 1, CENTRE), (CENTRE, CENTRE - 1))
STONE, BRICK, FRIENDS = (IMAGE_CHANNELS.index(name) for name in ("stone", "brick", "friendly_units"))
ALIVE, ROW, COL, REL_ROW, REL_COL = 0, 2, 3, 4, 5  # feature columns (tank.FEATURE_NAMES)


def greedy_scorer_factory(agent: str, observation_space: Any, action_space: Any,
                          layout: Any = None) -> Callable[[np.ndarray], np.ndarray]:
    """Policy factory: ``policy(observation)`` drives toward the nearest active scoring point.

    ``layout``: the env's ``observation_layout`` (default: the shipped scoring map's)."""
    layout = layout or scoring_v0.parallel_env().observation_layout
    if observation_space.shape != (layout.size,):
        raise ValueError(f"greedy_scorer_factory is for tank_scoring observations of size {layout.size}, "
                         f"got space shape {observation_space.shape} for agent {agent!r}")
    first_point = layout.slot_offset("points") // SLOT_WIDTH
    n_points = dict(layout.slots)["points"]
    own = layout.slot_offset("friendly_tanks") // SLOT_WIDTH
    rng = np.random.default_rng(sum(agent.encode()))
    last_position = [None]

    def policy(observation: np.ndarray) -> np.ndarray:
        features, image = layout.split(observation)
        features = features[: first_point + n_points]  # a status slot (rule observe_status) is not a point
        position = (features[own, ROW], features[own, COL])
        stuck, last_position[0] = position == last_position[0], position
        free = [d for d, (row, col) in enumerate(NEIGHBOURS) if not (image[STONE, row, col] or image[FRIENDS, row, col])]
        if stuck and free:
            return np.array([*STICKS[free[int(rng.integers(len(free)))]], 1.0], np.float32)
        points = features[first_point:]
        points = points[points[:, ALIVE] > 0]
        if not len(points):
            return np.array([0.0, 0.0, -1.0], np.float32)
        # the map is square, so normalised row and column offsets are on the same scale
        nearest = points[np.argmin(np.abs(points[:, REL_ROW]) + np.abs(points[:, REL_COL]))]
        d_row, d_col = nearest[REL_ROW], nearest[REL_COL]
        toward = [(abs(d_row), 2 if d_row > 0 else 0), (abs(d_col), 1 if d_col > 0 else 3)]
        choices = [direction for delta, direction in sorted(toward, reverse=True) if delta > 0]
        for direction in choices:
            if direction not in free:
                continue  # stone or a team-mate: try the other axis
            row, col = NEIGHBOURS[direction]
            shoot = 1.0 if image[BRICK, row, col] else -1.0  # a brick in the way: shoot it out
            return np.array([*STICKS[direction], shoot], np.float32)
        way = free[int(rng.integers(len(free)))] if free else (choices or [0])[0]
        return np.array([*STICKS[way], 1.0], np.float32)

    return policy


def team_returns(factory, episodes: int) -> list[float]:
    """The team return of each episode (seeds 0 .. episodes - 1) with every tank driven by ``factory``."""
    totals = []
    for seed in range(episodes):
        env = scoring_v0.parallel_env()
        policies = {a: factory(a, env.observation_space(a), env.action_space(a)) for a in env.possible_agents}
        observations, _ = env.reset(seed=seed)
        total = 0.0
        while env.agents:
            actions = {agent: policies[agent](observations[agent]) for agent in env.agents}
            observations, rewards, *_ = env.step(actions)
            total += sum(rewards.values())
        totals.append(total)
    return totals


def mean_with_ci(values: list[float]) -> tuple[float, float]:
    """Mean and the half-width of its 95 % t confidence interval."""
    from scipy import stats

    n = len(values)
    return statistics.mean(values), stats.t.ppf(0.975, n - 1) * statistics.stdev(values) / n**0.5


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=20)
    args = parser.parse_args()
    for name, factory in (("greedy scorer", greedy_scorer_factory), ("random", random_policy)):
        mean, half = mean_with_ci(team_returns(factory, args.episodes))
        print(f"{name:14s} team return {mean:8.2f} +- {half:.2f} (95 % CI, {args.episodes} episodes)")


if __name__ == "__main__":
    main()
