"""Who drives the other team of tank battle: a scripted bot, or frozen trained teams (self-play).

    --opponent bot:easy             the env's scripted bot, easy (without --opponent: the task's
                                    own bot, default_opponent(), from tank.tasks)
    --opponent bot:hard             the hard bot
    --opponent bot:rush             the rusher (bot:defend: the defender), bots that play as people do
    --opponent pool:DIR             a team from the checkpoints in DIR, a random one each episode
                                    (pool:FILE.cleanrl_model: always that one)
    --opponent bot:easy,bot:hard    several: the env copies take them in turn (copy k plays the
                                    (k mod n)-th), so a run trains against a mix
    --opponent "bot:easy bot:hard@60000 bot:hard,pool:self@120000"
                                    a curriculum: stages separated by spaces, each later one from
                                    the env step after its @ (summed over the env copies, as
                                    --total-timesteps); pool:self is the run's own checkpoints

The learning team is red. A pool opponent drives blue with the checkpoints' actors and shows
blue the map upside down (tank's ``mirror_blue``), so a team trained as red plays blue on the
mirrored battle map. A pool reads only weights-only cleanrl-marl checkpoints
(:func:`cleanrl_marl.checkpoints.load_checkpoint`) and looks at DIR again at every episode start,
so a run can play against its own past checkpoints (``--checkpoint-interval``) as it writes them.
In a curriculum each env copy counts its own steps and changes opponent at its first episode start
after the stage's step; the envs of a stage are made when it begins (``pool:self`` has checkpoints
by then). The tank package itself never imports torch: the frozen actors run here, in the env layer.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np
import torch

from cleanrl_marl.flags import close_match
from cleanrl_marl.checkpoints import Checkpoint, CheckpointError, load_checkpoint
from tank.bots import DIFFICULTIES, LEVELS
from tank.tasks import Task

BOT_OPPONENTS = tuple(f"bot:{level}" for level in LEVELS)  # the levels: what every evaluation plays
NAMED_BOTS = tuple(f"bot:{kind}" for kind in DIFFICULTIES)  # every bot --opponent takes (rush, defend too)
CONTROLLED_TEAM, OPPONENT_TEAM = "red", "blue"
OWN_CHECKPOINTS = "self"  # pool:self, the training run's own checkpoints folder


def default_opponent(task: Task) -> str:
    """Who drives blue without ``--opponent`` on ``task`` (a ``tank.tasks.Task`` with an opponent team), as an
    ``--opponent`` value: the task's own bot."""
    if task.default_opponent is None:
        raise ValueError(f"task {task.name!r} has no opponent team")
    return f"bot:{task.default_opponent}"


@dataclass(frozen=True)
class Opponent:
    """One opponent of ``--opponent``: ``kind`` "bot" (``value`` a difficulty) or "pool" (``value`` a folder)."""

    kind: str
    value: str

    def __str__(self) -> str:
        return f"{self.kind}:{self.value}"


SELF_POOL = Opponent("pool", OWN_CHECKPOINTS)


class OpponentError(ValueError):
    """An ``--opponent`` value that cannot be played: ``value`` (the flag's whole value, or the pool in question) and
    ``problem``; reads ``--opponent VALUE: PROBLEM``. A caller that took the value from elsewhere (a checkpoint's
    training opponent) can say so, from the same two parts."""

    def __init__(self, value: str, problem: str):
        self.value, self.problem = value, problem
        super().__init__(f"--opponent {value!r}: {problem}")


def parse_opponents(text: str, flag_value: str | None = None) -> list[Opponent]:
    """The opponents of one stage (comma-separated ``bot:easy``, ``bot:hard``, ``pool:DIR``, ``pool:self``);
    a bad value raises :class:`OpponentError` (``flag_value``: the whole ``--opponent`` value)."""
    flag_value = text if flag_value is None else flag_value
    opponents = []
    for part in text.split(","):
        kind, _, value = part.strip().partition(":")
        if kind == "bot" and value in DIFFICULTIES:
            opponents.append(Opponent(kind, value))
        elif kind == "pool" and value:
            if value != OWN_CHECKPOINTS and not Path(value).exists():
                raise OpponentError(flag_value, f"pool folder {value!r} does not exist")
            opponents.append(Opponent(kind, value))
        else:
            valid = ", ".join([*NAMED_BOTS, "pool:DIR", f"pool:{OWN_CHECKPOINTS}"])
            raise OpponentError(flag_value, f"unknown opponent {part.strip()!r}"
                                            f"{close_match(part.strip(), NAMED_BOTS)}; valid: {valid}, several separated by commas")
    return opponents


@dataclass(frozen=True)
class Stage:
    """One stage of an ``--opponent`` curriculum: ``opponents`` from env step ``start`` (summed over copies) on."""

    start: int
    opponents: tuple[Opponent, ...]

    def __str__(self) -> str:  # the stage alone, as an --opponent value
        return ",".join(map(str, self.opponents))

    @property
    def plays_itself(self) -> bool:
        return SELF_POOL in self.opponents


def parse_schedule(text: str) -> list[Stage]:
    """The stages of an ``--opponent`` value: ``OPPONENTS`` (from step 0), then ``OPPONENTS@STEP`` ...,
    separated by spaces, at increasing steps; a bad value raises :class:`OpponentError`."""
    if not text.strip():
        raise OpponentError(text, "empty: give bot:easy, bot:hard, pool:DIR or pool:self (or leave the flag out)")
    stages: list[Stage] = []
    for i, part in enumerate(text.split()):
        opponents, at, step = part.rpartition("@") if "@" in part else (part, "", "")
        if i == 0 and at:
            raise OpponentError(text, f"the first stage starts at step 0; write it without @{step}")
        if i > 0 and not (at and step.isdigit()):
            raise OpponentError(text, f"{part!r}: every later stage needs @STEP (env steps), e.g. bot:hard@60000")
        stage = Stage(int(step) if at else 0, tuple(parse_opponents(opponents, text)))
        if stages and stage.start <= stages[-1].start:
            raise OpponentError(text, f"the stages must start at increasing steps ({part!r})")
        stages.append(stage)
    return stages


def check_schedule(text: str, checkpoint_interval: int, num_envs: int) -> None:
    """A training run's ``--opponent`` against its other flags: ``pool:self`` needs ``--checkpoint-interval``,
    and a checkpoint written before its stage starts (at ``checkpoint_interval + num_envs`` or later)."""
    for stage in parse_schedule(text):
        if not stage.plays_itself:
            continue
        if checkpoint_interval <= 0:
            raise OpponentError(text, "pool:self plays the run's own checkpoints; give --checkpoint-interval")
        if stage.start < checkpoint_interval + num_envs:
            raise OpponentError(text, f"the pool:self stage starts at step {stage.start}, before the first "
                                      f"checkpoint is written (--checkpoint-interval {checkpoint_interval}); put it "
                                      f"in a later stage, from {checkpoint_interval + num_envs} on (OPPONENTS@STEP)")


def last_stage(text: str) -> str | None:
    """The opponents a run trained on last (its curriculum's last stage, without ``pool:self``, which
    only the run itself can resolve), as an ``--opponent`` value; None where nothing is left."""
    others = [str(o) for o in parse_schedule(text)[-1].opponents if o != SELF_POOL]
    return ",".join(others) or None


class CheckpointPool:
    """The frozen teams in a folder: every ``*.cleanrl_model`` in it (and below), loaded weights-only
    (``folder`` may also be one checkpoint file: a pool of one).

    ``draw(rng)`` looks at the folder again when its files changed and returns one team's actors,
    uniformly at random. Each checkpoint must have been trained on ``env_id`` with agents of
    ``observation_sizes`` and ``action_sizes`` (the opponent team's): a :class:`CheckpointError` otherwise,
    naming the file.
    """

    def __init__(self, folder: str | Path, env_id: str, observation_sizes: list[int], action_sizes: list[int]):
        self.folder = Path(folder)
        self.env_id, self.observation_sizes, self.action_sizes = env_id, observation_sizes, action_sizes
        self._teams: dict[Path, list[Any]] = {}
        self._seen: frozenset[tuple[str, float]] = frozenset()
        self.refresh()
        if not self._teams:
            raise OpponentError(f"pool:{folder}", f"no checkpoints (*.cleanrl_model) in {self.folder}")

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
            self._teams[path] = self._checked(load_checkpoint(path))

    def _checked(self, checkpoint: Checkpoint) -> list[Any]:
        if checkpoint.env_id != self.env_id:
            raise CheckpointError(checkpoint.path, f"in pool {self.folder}: trained on {checkpoint.env_id!r}, "
                                                   f"not {self.env_id!r}")
        checkpoint.check_fits(f"this env's {OPPONENT_TEAM} team", self.observation_sizes, self.action_sizes)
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
        self.render_mode = env.render_mode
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


class ScheduledOpponentEnv:
    """One env copy whose opponent follows a curriculum: at each episode start it plays the env of the
    latest stage whose ``starts`` entry (in this copy's own env steps) it has reached.

    A stage's env is made (from ``makers``) when the stage begins and seeded from this copy's seed, so
    runs repeat under a seed. Everything else (agents, spaces, rendering) is the current env's.
    """

    def __init__(self, makers: list[Callable[[], Any]], starts: list[int]):
        self._makers, self._starts = makers, starts
        self._stage, self._steps = 0, 0
        self._rng = np.random.default_rng()
        self.env = makers[0]()

    def __getattr__(self, name: str) -> Any:  # only for names this class lacks: the current env's
        if name == "env":  # not set yet (during __init__, or on a copy being built)
            raise AttributeError(name)
        return getattr(self.env, name)

    def reset(self, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        stage = max(i for i, start in enumerate(self._starts) if start <= self._steps)
        if stage != self._stage:
            self.env.close()
            self._stage, self.env = stage, self._makers[stage]()
            if seed is None:  # a new env, never seeded: seed it from this copy's seed
                seed = int(self._rng.integers(2**31))
        return self.env.reset(seed=seed, options=options)

    def step(self, actions: dict[str, Any]):
        self._steps += 1
        return self.env.step(actions)


def opponent_env_makers(opponent: str, num_envs: int, parallel_env: Any, env_id: str, kwargs: dict[str, Any],
                        own_checkpoints: str | None = None) -> list[Callable[[], Any]]:
    """The env factories for the ``--opponent`` value ``opponent`` (copy k takes the (k mod n)-th):
    ``parallel_env(**kwargs)`` with a bot's difficulty, or a :class:`FrozenOpponentEnv` over both teams (one :class:`CheckpointPool`
    per folder, shared, loaded when first needed; ``pool:self`` is ``own_checkpoints``); with several
    stages, a :class:`ScheduledOpponentEnv` over them (each stage's start divided among the copies)."""
    pools: dict[str, CheckpointPool] = {}
    two_teams = {**kwargs, "controlled_teams": (CONTROLLED_TEAM, OPPONENT_TEAM), "mirror_blue": True}

    def pool(folder: str) -> CheckpointPool:
        if folder not in pools:
            probe = parallel_env(**two_teams)
            blue = [agent for agent in probe.possible_agents if agent.startswith(OPPONENT_TEAM + "_")]
            pools[folder] = CheckpointPool(folder, env_id, [int(np.prod(probe.observation_space(a).shape)) for a in blue],
                                           [int(probe.action_space(a).shape[0]) for a in blue])
            probe.close()
        return pools[folder]

    def maker(one: Opponent) -> Callable[[], Any]:
        if one.kind == "bot":
            return lambda: parallel_env(**kwargs, bot_difficulty=one.value)
        folder = one.value
        if folder == OWN_CHECKPOINTS:  # loaded when its stage begins: the run writes its checkpoints first
            if own_checkpoints is None:
                raise OpponentError(opponent, "pool:self plays the run's own checkpoints, which only a "
                                                    "training script knows; name the folder (pool:DIR)")
            folder = own_checkpoints
        else:
            pool(folder)  # a folder named on the command line is checked now, not when its stage begins
        return lambda: FrozenOpponentEnv(parallel_env(**two_teams), pool(folder))

    stages = parse_schedule(opponent)
    per_stage = [[maker(one) for one in stage.opponents] for stage in stages]  # copy k: the (k mod n)-th
    if len(stages) == 1:
        return per_stage[0]
    starts = [math.ceil(stage.start / num_envs) for stage in stages]  # in each copy's own steps
    return [lambda k=k: ScheduledOpponentEnv([makers[k % len(makers)] for makers in per_stage], starts)
            for k in range(num_envs)]
