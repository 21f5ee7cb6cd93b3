"""The PettingZoo ParallelEnv of the tank game, shared by the scoring and battle tasks."""

from __future__ import annotations

import dataclasses
import os
import warnings
from importlib import resources
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from pettingzoo import ParallelEnv
from pettingzoo.utils.conversions import parallel_to_aec_wrapper
from pettingzoo.utils.wrappers import OrderEnforcingWrapper

from .bots import DEFAULT_DIFFICULTY, DIFFICULTIES, ScriptedBot
from .game import Game, checked_seed, masked_move
from .observation import ObservationBuilder, observation_bounds
from .scenario import TEAM_NAMES, Scenario
from .tasks import Task
from .workbook import load_scenario

ACTION_SHAPE = (3,)


class MoveMaskedBox(spaces.Box):
    """The tank action space, ``Box(-1, 1, (3,))``, whose ``sample(mask)`` takes the move mask
    of ``infos[agent]["action_mask"]`` (up, right, down, left; 1 = free) and zeroes the move
    component pointing into a blocked direction. PettingZoo's test helpers pass that mask."""

    def sample(self, mask: Any = None, probability: Any = None) -> np.ndarray:
        """A uniform random action; with ``mask`` (4 values, 1 = free), no move into a blocked direction."""
        action = super().sample(probability=probability)
        if mask is None:
            return action
        mask = np.asarray(mask)
        if mask.shape != (4,) or not np.isin(mask, (0, 1)).all():
            raise ValueError(
                f"sample(mask=...): mask must be 4 values of 0 or 1 (up, right, down, left; 1 = free), "
                f"got {mask.tolist()!r} of shape {mask.shape}"
            )
        action[0], action[1] = masked_move(action[0], action[1], mask)
        return action


class TankEnv(ParallelEnv):
    """Tanks on a tile map, as a PettingZoo ParallelEnv.

    Args:
        scenario: path of a scenario workbook, or a loaded :class:`Scenario`.
        controlled_teams: team names whose tanks are agents; the other team's tanks are
            driven by the built-in :class:`ScriptedBot`.
        bot_difficulty: the scripted bot of the bot-driven tanks, one of ``tank.bots.DIFFICULTIES``
            (``"easy"``, ``"hard"``, ``"rush"``, ``"defend"``).
        apply_action_mask: True to zero the move component that points into a wall, base or
            the map edge before the game sees the action (the paper's action mask).
        mirror_blue: True to show blue agents the map upside down (``ObservationBuilder.mirror``: their
            observations and action masks), to turn their ``move_y`` around, and to number blue's
            tanks in the reading order of that view (bottom row first), so that on a map mirrored
            top to bottom (battle.xlsx) ``blue_k`` starts where ``red_k`` does in its own view and a
            team trained as red plays blue (self-play). Red's observations list blue's tanks in
            that order too, whoever drives them.
        max_cycles: episode length in steps; overrides the rules sheet's ``max_steps``.
        render_mode: ``None``, ``"human"`` or ``"rgb_array"``.
        task_name: the ``metadata["name"]``.
    """

    metadata = {
        "name": "tank_v0",
        "render_modes": ["human", "rgb_array"],
        "render_fps": 8,
        "is_parallelizable": True,
    }

    def __init__(
        self,
        scenario: str | Path | Scenario,
        *,
        controlled_teams: tuple[str, ...] | list[str] | str = ("red",),
        bot_difficulty: str = DEFAULT_DIFFICULTY,
        apply_action_mask: bool = False,
        mirror_blue: bool = False,
        max_cycles: int | None = None,
        render_mode: str | None = None,
        task_name: str = "tank_v0",
    ):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        if bot_difficulty not in DIFFICULTIES:
            raise ValueError(f"bot_difficulty must be one of {DIFFICULTIES}, got {bot_difficulty!r}")
        for name, flag in (("apply_action_mask", apply_action_mask), ("mirror_blue", mirror_blue)):
            if not isinstance(flag, (bool, np.bool_)):
                raise TypeError(f"{name} must be True or False, got {flag!r}")
        if isinstance(scenario, (str, os.PathLike)):
            scenario = load_scenario(scenario)
        elif not isinstance(scenario, Scenario):
            raise TypeError(
                f"scenario must be the path of a scenario workbook or a tank.Scenario, "
                f"got {type(scenario).__name__} {scenario!r}"
            )
        if max_cycles is not None:
            if isinstance(max_cycles, bool) or not isinstance(max_cycles, (int, np.integer)) or max_cycles < 1:
                raise ValueError(f"max_cycles must be a positive whole number, got {max_cycles!r}")
            scenario = scenario.replace_rules(max_steps=int(max_cycles))
        if mirror_blue:  # blue's tanks numbered in its own view's reading order: blue_k mirrors red_k
            bottom_up = sorted(scenario.spawns[1], key=lambda tile: (scenario.height - 1 - tile[0], tile[1]))
            scenario = dataclasses.replace(scenario, spawns=(scenario.spawns[0], tuple(bottom_up)))
        self.scenario = scenario
        self.metadata = {**TankEnv.metadata, "name": task_name}
        self.render_mode = render_mode
        self.apply_action_mask = bool(apply_action_mask)
        self.mirror_blue = bool(mirror_blue)
        self.bot_difficulty = bot_difficulty
        self.controlled_teams = self._team_ids(controlled_teams)

        self.game = Game(scenario)
        self._observations = ObservationBuilder(scenario)
        self.observation_layout = self._observations.layout
        # tank names and order follow Game: red tanks, then blue, in map reading order
        tanks = [(f"{TEAM_NAMES[team]}_{k}", team) for team in (0, 1) for k in range(len(scenario.spawns[team]))]
        controlled = [i for i, (_, team) in enumerate(tanks) if team in self.controlled_teams]
        self._index = {tanks[i][0]: i for i in controlled}
        self.possible_agents = list(self._index)
        self._bot_tanks = [i for i in range(len(tanks)) if i not in controlled]
        self._mirrored_tanks = frozenset(i for i in controlled if mirror_blue and tanks[i][1] == 1)
        self._observation_space = spaces.Box(*observation_bounds(scenario), dtype=np.float32)
        self._action_space = MoveMaskedBox(-1.0, 1.0, ACTION_SHAPE, np.float32)
        self.state_space = spaces.Box(-1.0, 1.0, (self._observations.state_size,), np.float32)
        self._commands = [[0.0, 0.0, 0.0] for _ in range(self.game.n_tanks)]  # rows of dead tanks are ignored
        self._rows_cache: dict[tuple[str, ...], tuple[list[int], bool]] = {}
        self._agent_sets: dict[tuple[str, ...], frozenset[str]] = {}
        self._bot: ScriptedBot | None = None
        self._renderer = None
        self._warned_departed = False  # warned this episode about actions for agents that left
        self.agents: list[str] = []

    def __getstate__(self) -> dict[str, Any]:
        # a copy gets its own window or canvas when it first renders (pygame surfaces do not pickle)
        return {**self.__dict__, "_renderer": None}

    def _team_ids(self, teams: Any) -> tuple[int, ...]:
        if isinstance(teams, str):
            teams = (teams,)
        ids = []
        for team in teams:
            if team not in TEAM_NAMES:
                raise ValueError(f"controlled_teams: unknown team {team!r} (teams are {TEAM_NAMES})")
            if not self.scenario.spawns[TEAM_NAMES.index(team)]:
                raise ValueError(f"controlled_teams: team {team!r} has no tanks in scenario {self.scenario.name!r}")
            ids.append(TEAM_NAMES.index(team))
        if not ids:
            raise ValueError("controlled_teams must name at least one team")
        return tuple(sorted(set(ids)))

    # ------------------------------------------------------------------ spaces
    def _check_agent(self, agent: str) -> None:
        if agent not in self._index:
            raise ValueError(f"unknown agent {agent!r}; this env's agents are {self.possible_agents}")

    def observation_space(self, agent: str) -> spaces.Box:
        self._check_agent(agent)
        return self._observation_space

    def action_space(self, agent: str) -> MoveMaskedBox:
        self._check_agent(agent)
        return self._action_space

    # ------------------------------------------------------------------ episode
    def reset(self, seed: int | None = None, options: dict | None = None):
        seed = checked_seed(seed, "reset(seed=...)")
        if seed is not None or not hasattr(self, "_np_random"):
            self._np_random, _ = seeding.np_random(seed)
        game = self.game
        game.reset(self._np_random)
        self._bot = ScriptedBot(self.bot_difficulty, seed=int(self._np_random.integers(2**32)))
        self.agents = list(self.possible_agents)
        self._warned_departed = False
        rows, _ = self._rows_of(self.agents)
        observations = dict(zip(self.agents, self._observe(rows)))
        infos = {agent: {"action_mask": mask} for agent, mask in zip(self.agents, self._move_masks(rows))}
        if self.render_mode == "human":
            self.render()
        return observations, infos

    def step(self, actions: dict[str, Any]):
        if not self.agents:
            raise RuntimeError("step() called with no live agents: call reset() (first, or after the episode's end)")
        game, agents = self.game, self.agents
        rows, first_tanks = self._rows_of(agents)
        commands = self._tank_commands(actions, agents, rows)
        tank_rewards = game.step(commands)

        over, truncated = game.over, game.truncated
        observations = dict(zip(agents, self._observe(rows)))
        if first_tanks:  # the agents are tanks 0, 1, ...: rewards line up
            rewards = dict(zip(agents, tank_rewards))
        else:
            rewards = {agent: tank_rewards[i] for agent, i in zip(agents, rows)}
        if game.tank_destroyed and not game.rules.respawn_delay:
            tanks = game.tanks
            terminations = {agent: over or not tanks[i].alive for agent, i in zip(agents, rows)}
            truncations = {agent: truncated and not terminations[agent] for agent in agents}
        else:  # every agent's tank is alive or will return (the dead left env.agents when they died)
            terminations = dict.fromkeys(agents, over)
            truncations = dict.fromkeys(agents, truncated and not over)
        infos = {agent: {"action_mask": mask} for agent, mask in zip(agents, self._move_masks(rows))}
        if self.apply_action_mask:  # what the game carried out, for learners that store it
            for agent, i in zip(agents, rows):
                move_x, move_y, shoot = commands[i]
                executed = (move_x, -move_y, shoot) if i in self._mirrored_tanks else commands[i]
                infos[agent]["executed_action"] = np.array(executed, dtype=np.float32)
        if over or truncated or game.tank_destroyed:
            self.agents = [agent for agent in agents if not (terminations[agent] or truncations[agent])]
            if not self.agents:
                outcome = self.outcome()
                for info in infos.values():
                    info["outcome"] = dict(outcome)
        if self.render_mode == "human":
            self.render()
        return observations, rewards, terminations, truncations, infos

    def outcome(self) -> dict[str, str | None]:
        """How the episode ended: ``{"winner": "red" | "blue" | "draw" | None, "reason": str}``,
        also in ``infos[agent]["outcome"]`` at the last step. ``reason``: ``"tanks_destroyed"``,
        ``"base_destroyed"``, ``"time_up"``, or ``"agents_destroyed"`` (every agent's tank is gone
        while the game is undecided); None while the episode runs. ``winner`` is None where no
        two teams play (scoring)."""
        game = self.game
        if not hasattr(self, "_np_random"):
            raise RuntimeError("outcome() called before reset(): there is no episode yet")
        if game.end_reason is not None:
            reason = game.end_reason
        elif not self.agents:
            reason = "agents_destroyed"
        else:
            return {"winner": None, "reason": None}
        winner = None if game.winner is None else ("draw" if game.winner == -1 else TEAM_NAMES[game.winner])
        return {"winner": winner, "reason": reason}

    def _observe(self, rows: list[int]) -> np.ndarray:
        """Observations of tanks ``rows``, the mirrored ones (``mirror_blue``) upside down."""
        observations = self._observations.observe(self.game, rows)
        if self._mirrored_tanks:
            flipped = [j for j, i in enumerate(rows) if i in self._mirrored_tanks]
            observations[flipped] = self._observations.mirror(observations[flipped])
        return observations

    def _move_masks(self, rows: list[int]) -> np.ndarray:
        """Move masks (up, right, down, left) of tanks ``rows``, the mirrored ones with up and down swapped."""
        masks = self.game.move_masks(rows)
        if self._mirrored_tanks:
            for j, i in enumerate(rows):
                if i in self._mirrored_tanks:
                    masks[j, [0, 2]] = masks[j, [2, 0]]
        return masks

    def _rows_of(self, agents: list[str]) -> tuple[list[int], bool]:
        """Tank indices of ``agents``, and whether they are tanks 0, 1, ... in order (cached:
        the agent list changes only when tanks die)."""
        key = tuple(agents)
        cached = self._rows_cache.get(key)
        if cached is None:
            rows = [self._index[agent] for agent in agents]
            cached = self._rows_cache[key] = (rows, rows == list(range(len(rows))))
        return cached

    def _agent_set(self, agents: list[str]) -> frozenset[str]:
        """``frozenset(agents)``, cached like :meth:`_rows_of`."""
        key = tuple(agents)
        agent_set = self._agent_sets.get(key)
        if agent_set is None:
            agent_set = self._agent_sets[key] = frozenset(agents)
        return agent_set

    def _tank_commands(self, actions: dict[str, Any], agents: list[str], rows: list[int]) -> list[list[float]]:
        """Every tank's ``[move_x, move_y, shoot]`` as python floats, in tank order (the one form
        an action has from here to the rules): the agents' checked actions, masked with
        ``apply_action_mask``, and the bot's decisions."""
        agent_actions = self._agent_actions(actions, agents)
        game = self.game
        if len(rows) == game.n_tanks:
            commands = agent_actions  # every tank is a live agent, in tank order
        else:
            commands = self._commands
            for i, action in zip(rows, agent_actions):
                commands[i] = action
        if self._mirrored_tanks:  # up in a mirrored view is down on the map
            for i in self._mirrored_tanks.intersection(rows):
                commands[i][1] = -commands[i][1]
        if self.apply_action_mask:
            for i in rows:
                move_x, move_y, shoot = commands[i]
                commands[i] = [*masked_move(move_x, move_y, game.free_directions(game.tanks[i])), shoot]
        if self._bot_tanks:
            for i, command in zip(self._bot_tanks, self._bot.commands(game, self._bot_tanks)):
                commands[i] = command
        return commands

    def _agent_actions(self, actions: dict[str, Any], agents: list[str]) -> list[list[float]]:
        """The agents' actions as lists of three python floats (float32 values), in ``agents``
        order; raise naming the agent on bad input (:meth:`check_action`)."""
        if not isinstance(actions, dict):
            raise TypeError(f"actions must be a dict agent -> action, got {type(actions).__name__}")
        if actions.keys() != self._agent_set(agents):
            self._check_agent_names(actions)
        commands = []
        for agent in agents:  # the usual case, float32 arrays of shape (3,), skips the full check
            value = actions[agent]
            if value.__class__ is not np.ndarray or value.dtype is not _FLOAT32 or value.shape != ACTION_SHAPE:
                return [self.check_action(agent, actions[agent]).tolist() for agent in agents]
            command = value.tolist()
            move_x, move_y, shoot = command  # python comparisons beat numpy on a few values; one
            # with NaN is False, so this also refuses NaN (and the infinities)
            if not (-1.0 <= move_x <= 1.0 and -1.0 <= move_y <= 1.0 and -1.0 <= shoot <= 1.0):
                self.check_action(agent, value)
            commands.append(command)
        return commands

    @staticmethod
    def check_action(agent: str, action: Any) -> np.ndarray:
        """``action`` as a float32 (3,) array; raise ``ValueError`` naming ``agent`` unless it is
        three real numbers in [-1, 1].

        Anything numpy reads as such an array is an action (python lists, numpy arrays of any
        real dtype, a CPU torch tensor without grad); booleans are not numbers here (a bool array
        or a bool among the values is refused), nor are strings or complex numbers.
        """
        try:
            array = np.asarray(action)
        except Exception as error:  # e.g. a torch tensor that requires grad or lives on a GPU
            raise ValueError(
                f"action of agent {agent!r} cannot be read as a numeric array ({type(error).__name__}: {error})"
            ) from None
        if array.dtype.kind == "b" or (
            isinstance(action, (list, tuple)) and any(isinstance(x, (bool, np.bool_)) for x in action)
        ):
            raise ValueError(f"action of agent {agent!r} holds booleans, not numbers: {action!r}")
        if array.dtype.kind not in _REAL_KINDS:
            raise ValueError(f"action of agent {agent!r} must be real numbers, got {action!r} (dtype {array.dtype})")
        if array.shape != ACTION_SHAPE:
            raise ValueError(f"action of agent {agent!r} must have shape {ACTION_SHAPE}, got {array.shape}")
        if not np.isfinite(array).all():
            raise ValueError(f"action of agent {agent!r} is not finite: {array}")
        if np.abs(array).max() > 1.0:
            raise ValueError(f"action of agent {agent!r} is outside the action space [-1, 1]: {array}")
        return array.astype(np.float32)

    def _check_agent_names(self, actions: dict[str, Any]) -> None:
        """Raise for a name that is no agent of this env or a live agent without an action; warn
        (once per episode) about actions for agents that left, which the step ignores."""
        for agent in actions:
            if agent not in self._index:
                raise ValueError(f"action for unknown agent {agent!r}; this env's agents are {self.possible_agents}")
        missing = [agent for agent in self.agents if agent not in actions]
        if missing:
            raise ValueError(f"missing actions for agents {missing}; every agent in env.agents must act")
        if not self._warned_departed:
            self._warned_departed = True
            departed = [agent for agent in actions if agent not in self.agents]
            warnings.warn(
                f"ignoring actions for agents {departed}, which have left this episode (tanks destroyed); "
                "only agents in env.agents act (warned once per episode)",
                stacklevel=5,  # the caller of step()
            )

    def state(self) -> np.ndarray:
        """The whole map and every unit (see :meth:`ObservationBuilder.state`)."""
        if not hasattr(self, "_np_random"):  # set by the first reset()
            raise RuntimeError("state() called before reset(): there is no game yet")
        return self._observations.state(self.game)

    # ------------------------------------------------------------------ rendering
    def render(self):
        if self.render_mode is None:
            gymnasium.logger.warn("render() called without a render_mode; pass render_mode='human' or 'rgb_array'")
            return None
        if not hasattr(self, "_np_random"):  # set by the first reset()
            raise RuntimeError("render() called before reset(): there is no game to draw yet")
        if self._renderer is None:
            from .rendering import Renderer  # pygame is imported only when rendering

            self._renderer = Renderer()
        if self.render_mode == "rgb_array":
            return self._renderer.draw(self.game)
        self._renderer.show(self.game, self.metadata["render_fps"])
        return None

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


_REAL_KINDS = "fiu"  # numpy dtype kinds of real numbers: float, signed and unsigned integer
_FLOAT32 = np.dtype(np.float32)  # the actions' dtype; an identity test is the cheapest dtype check


def shipped_scenario(file_name: str) -> Path:
    """Path of a scenario workbook shipped in ``tank/scenarios``."""
    return Path(str(resources.files("tank") / "scenarios" / file_name))


def make_task(task: Task):
    """The PettingZoo factories of a task module: ``(parallel_env, raw_env, env)``.

    ``parallel_env(**kwargs)`` builds a :class:`TankEnv` on the task's shipped scenario
    (or ``scenario=`` a path) with the task's agents and default opponent for unset options;
    ``raw_env`` is its AEC form and ``env`` the AEC form with PettingZoo's order-enforcing
    wrapper. ``raw_env`` claims the task's module, where pickle finds it.
    """
    defaults: dict[str, Any] = {"controlled_teams": task.controlled_teams}
    if task.default_opponent is not None:
        defaults["bot_difficulty"] = task.default_opponent
    task_name = task.env_name

    def parallel_env(scenario: str | Path | Scenario | None = None, **kwargs: Any) -> TankEnv:
        options = {**defaults, **kwargs}
        if scenario is None:
            scenario = shipped_scenario(task.scenario)
        return TankEnv(scenario, task_name=task_name, **options)

    class raw_env(parallel_to_aec_wrapper):  # noqa: N801 (PettingZoo's name)
        """The AEC form of the task (``parallel_to_aec`` of its parallel env)."""

        def __init__(self, **kwargs: Any):
            super().__init__(parallel_env(**kwargs))

        def step(self, action: Any) -> None:
            # refuse a bad action now: the parallel env sees the actions only after the last
            # agent's turn, and a stored bad action would fail every later step
            agent = self.agent_selection
            if not (self.terminations[agent] or self.truncations[agent]):
                self.env.check_action(agent, action)
            super().step(action)

    def env(**kwargs: Any) -> OrderEnforcingWrapper:
        return OrderEnforcingWrapper(raw_env(**kwargs))

    parallel_env.__doc__ = f"The {task_name} task as a PettingZoo ParallelEnv; options: see TankEnv."
    env.__doc__ = f"The {task_name} task as a PettingZoo AEC env; options: see TankEnv."
    raw_env.__name__ = raw_env.__qualname__ = "raw_env"
    raw_env.__module__ = task.module
    return parallel_env, raw_env, env
