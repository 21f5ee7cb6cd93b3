"""Who drives the other team of tank battle: a scripted bot, or frozen trained teams (self-play).

    --opponent bot:easy             the env's scripted bot, easy (tank_battle's default)
    --opponent bot:hard             the hard bot
    --opponent pool:DIR             a team from the checkpoints in DIR, a random one each episode
                                    (pool:FILE.cleanrl_model: always that one)
    --opponent bot:easy,bot:hard    several: the env copies take them in turn (copy k plays the
                                    (k mod n)-th), so a run trains against a mix

The learning team is red. A pool opponent drives blue with the checkpoints' actors and shows
blue the map upside down (tank's ``mirror_blue``), so a team trained as red plays blue on the
mirrored battle map. A pool reads only weights-only cleanrl-marl checkpoints
(:func:`cleanrl_marl.evaluation.load_checkpoint`) and looks at DIR again at every episode start,
so a run can play against its own past checkpoints (``--checkpoint-interval``) as it writes them.
The tank package itself never imports torch: the frozen actors run here, in the env layer.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from cleanrl_marl.evaluation import Checkpoint, load_checkpoint
from tank.bots import DIFFICULTIES

BOT_OPPONENTS = tuple(f"bot:{difficulty}" for difficulty in DIFFICULTIES)
DEFAULT_OPPONENT = "bot:easy"  # who drives blue without --opponent: tank.battle_v0's own bot
CONTROLLED_TEAM, OPPONENT_TEAM = "red", "blue"


@dataclass(frozen=True)
class Opponent:
    """One opponent of ``--opponent``: ``kind`` "bot" (``value`` a difficulty) or "pool" (``value`` a folder)."""

    kind: str
    value: str

    def __str__(self) -> str:
        return f"{self.kind}:{self.value}"


def parse_opponents(text: str) -> list[Opponent]:
    """The opponents of an ``--opponent`` value (comma-separated ``bot:easy``, ``bot:hard``, ``pool:DIR``);
    a bad value raises ``ValueError`` naming the flag and what it accepts."""
    opponents = []
    for part in text.split(","):
        kind, _, value = part.strip().partition(":")
        if kind == "bot" and value in DIFFICULTIES:
            opponents.append(Opponent(kind, value))
        elif kind == "pool" and value:
            if not Path(value).exists():
                raise ValueError(f"--opponent {text!r}: pool folder {value!r} does not exist")
            opponents.append(Opponent(kind, value))
        else:
            raise ValueError(f"--opponent {text!r}: {part.strip()!r} is not one of bot:easy, bot:hard, pool:DIR "
                             "(several separated by commas)")
    return opponents


class CheckpointPool:
    """The frozen teams in a folder: every ``*.cleanrl_model`` in it (and below), loaded weights-only
    (``folder`` may also be one checkpoint file: a pool of one).

    ``draw(rng)`` looks at the folder again when its files changed and returns one team's actors,
    uniformly at random. Each checkpoint must have been trained on ``env_id`` with ``team_size``
    agents of ``observation_size``: a clear error otherwise, naming the file.
    """

    def __init__(self, folder: str | Path, env_id: str, team_size: int, observation_size: int):
        self.folder = Path(folder)
        self.env_id, self.team_size, self.observation_size = env_id, team_size, observation_size
        self._teams: dict[Path, list[Any]] = {}
        self._seen: frozenset[tuple[str, float]] = frozenset()
        self.refresh()
        if not self._teams:
            raise ValueError(f"--opponent pool:{folder}: no checkpoints (*.cleanrl_model) in {self.folder}")

    def refresh(self) -> None:
        """Load the checkpoints that appeared (or changed) since the last look; forget removed ones."""
        files = [self.folder] if self.folder.is_file() else sorted(self.folder.rglob("*.cleanrl_model"))
        seen = frozenset((str(path), path.stat().st_mtime) for path in files)
        if seen == self._seen:
            return
        new = {path for path, _ in seen - self._seen}
        self._seen, present = seen, set(files)
        self._teams = {path: actors for path, actors in self._teams.items() if path in present}
        for name in sorted(new):
            path = Path(name)
            self._teams[path] = self._checked(path, load_checkpoint(path))

    def _checked(self, path: Path, checkpoint: Checkpoint) -> list[Any]:
        env_id = checkpoint.args.get("env")
        if env_id != self.env_id:
            raise ValueError(f"--opponent pool: {path} was trained on {env_id!r}, not {self.env_id!r}")
        sizes = checkpoint.info["observation_sizes"]
        if len(sizes) != self.team_size or any(size != self.observation_size for size in sizes):
            raise ValueError(f"--opponent pool: {path} has {len(sizes)} agents of observation sizes {sizes}; "
                             f"this env's opponent team is {self.team_size} tanks of {self.observation_size}")
        return checkpoint.actors

    def draw(self, rng: np.random.Generator) -> list[Any]:
        """One team's actors (one per tank, in tank order), uniformly from the pool."""
        self.refresh()
        paths = sorted(self._teams)
        return self._teams[paths[int(rng.integers(len(paths)))]]


class FrozenOpponentEnv:
    """A two-team tank ParallelEnv whose blue team is driven by a pool's frozen actors.

    It speaks for red alone (``possible_agents``: red's tanks), so a learner sees an ordinary
    one-team env; at every reset it draws the blue team from the pool. ``env`` must control both
    teams, with ``mirror_blue=True``.
    """

    def __init__(self, env: Any, pool: CheckpointPool):
        self.env, self.pool = env, pool
        self.possible_agents = [a for a in env.possible_agents if a.startswith(CONTROLLED_TEAM + "_")]
        self._opponents = [a for a in env.possible_agents if a.startswith(OPPONENT_TEAM + "_")]
        self.observation_layout = env.observation_layout
        self.metadata = env.metadata
        self.agents: list[str] = []
        self._rng = np.random.default_rng()
        self._actors: list[Any] = []
        self._observations: dict[str, np.ndarray] = {}

    def observation_space(self, agent: str):
        return self.env.observation_space(agent)

    def action_space(self, agent: str):
        return self.env.action_space(agent)

    def reset(self, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        observations, infos = self.env.reset(seed=seed, options=options)
        self._actors = self.pool.draw(self._rng)
        return self._split(observations, infos)

    def step(self, actions: dict[str, Any]):
        actions = dict(actions)
        with torch.no_grad():  # blue_k is driven by the frozen team's actor k
            for k, agent in enumerate(self._opponents):
                if agent in self.env.agents:
                    actions[agent] = self._actors[k](torch.as_tensor(self._observations[agent])[None])[0].numpy()
        observations, rewards, terminations, truncations, infos = self.env.step(actions)
        mine = [agent for agent in observations if agent in self.possible_agents]
        split_obs, split_infos = self._split(observations, infos)
        if not self.agents and self.env.agents:  # red is gone, blue plays on: the episode ends for red here
            for agent in mine:
                split_infos[agent].setdefault("outcome", {"winner": None, "reason": "agents_destroyed"})
        return (split_obs, {a: rewards[a] for a in mine}, {a: terminations[a] for a in mine},
                {a: truncations[a] for a in mine}, split_infos)

    def _split(self, observations: dict, infos: dict) -> tuple[dict, dict]:
        """Red's observations and infos; blue's observations kept for its next action."""
        self._observations = observations
        self.agents = [agent for agent in self.env.agents if agent in self.possible_agents]
        mine = [agent for agent in observations if agent in self.possible_agents]
        return {a: observations[a] for a in mine}, {a: infos[a] for a in mine}

    def render(self):
        return self.env.render()

    def close(self) -> None:
        self.env.close()

    def state(self) -> np.ndarray:
        return self.env.state()


def opponent_env_makers(opponents: list[Opponent], parallel_env: Any, env_id: str,
                        kwargs: dict[str, Any]) -> list[Any]:
    """One env factory per opponent: ``parallel_env(**kwargs)`` with the bot's difficulty, or a
    :class:`FrozenOpponentEnv` over both teams (one :class:`CheckpointPool` per folder, shared)."""
    makers, pools = [], {}
    two_teams = {**kwargs, "controlled_teams": (CONTROLLED_TEAM, OPPONENT_TEAM), "mirror_blue": True}
    for opponent in opponents:
        if opponent.kind == "bot":
            makers.append(lambda difficulty=opponent.value: parallel_env(**kwargs, bot_difficulty=difficulty))
            continue
        if opponent.value not in pools:
            probe = parallel_env(**two_teams)
            blue = [agent for agent in probe.possible_agents if agent.startswith(OPPONENT_TEAM + "_")]
            pools[opponent.value] = CheckpointPool(opponent.value, env_id, len(blue),
                                                   int(probe.observation_space(blue[0]).shape[0]))
        makers.append(lambda pool=pools[opponent.value]: FrozenOpponentEnv(parallel_env(**two_teams), pool))
    return makers
