"""Who drives a tank: a scripted bot or any policy callable (the keyboard player: tank.keyboard).

`run_episode` in tank.play takes ``controllers: dict[agent, Controller]``. A Controller
sees the agent's name, its observation and the live game, and returns the float32
action [move_x, move_y, shoot]. A `Policy` is the simpler learned-agent form, a
callable from the observation alone; `PolicyController` wraps it.

Trained cleanrl-marl agents plug in here: a *policy factory* ``factory(agent,
observation_space, action_space) -> Policy`` named on the command line as
``--red-policy package.module:factory`` (see `load_policy_factory`).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any, Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class Policy(Protocol):
    """A per-agent policy: observation -> action (3,), float in [-1, 1]."""

    def __call__(self, observation: np.ndarray) -> np.ndarray: ...


@runtime_checkable
class Controller(Protocol):
    """Chooses one agent's action each step."""

    def act(self, agent: str, observation: np.ndarray, game: Any) -> np.ndarray: ...


PolicyFactory = Callable[[str, Any, Any], Policy]


def _checked_action(action: Any, who: str) -> np.ndarray:
    action = np.asarray(action, dtype=np.float32).reshape(-1)
    if action.shape != (3,):
        raise ValueError(f"{who} returned an action of shape {action.shape}, expected (3,) [move_x, move_y, shoot]")
    if not np.all(np.isfinite(action)):
        raise ValueError(f"{who} returned a non-finite action {action.tolist()}")
    return action


class PolicyController:
    """Drives an agent with a `Policy` callable on its observation."""

    def __init__(self, policy: Policy, name: str = "policy") -> None:
        self.policy = policy
        self.name = name

    def act(self, agent: str, observation: np.ndarray, game: Any) -> np.ndarray:
        return _checked_action(self.policy(observation), f"{self.name} for {agent!r}")


class BotController:
    """Drives an agent with the built-in scripted bot (tank.bots.ScriptedBot)."""

    def __init__(self, difficulty: str = "easy", seed: int | None = None) -> None:
        from .bots import ScriptedBot

        self.difficulty = difficulty
        self.bot = ScriptedBot(difficulty=difficulty, seed=seed)
        self.name = f"bot:{difficulty}"

    def act(self, agent: str, observation: np.ndarray, game: Any) -> np.ndarray:
        return _checked_action(self.bot.act(game, tank_index(game, agent)), f"{self.name} for {agent!r}")


class IdleController:
    """Stands still and never fires (e.g. a human team's unselected tanks, if so chosen)."""

    name = "idle"

    def act(self, agent: str, observation: np.ndarray, game: Any) -> np.ndarray:
        return np.array([0.0, 0.0, -1.0], dtype=np.float32)


class MapFrameController:
    """Wraps a controller that steers by the map (the keyboard, the scripted bot) for an agent whose
    view is mirrored (``TankEnv(mirror_blue=True)``): its ``move_y`` turned around, so that the
    tank still moves where the controller means on the map."""

    def __init__(self, inner: Controller) -> None:
        self.inner = inner
        self.name = describe(inner)

    def act(self, agent: str, observation: np.ndarray, game: Any) -> np.ndarray:
        action = np.array(self.inner.act(agent, observation, game), dtype=np.float32)
        action[1] = -action[1]
        return action


def describe(controller: Controller) -> str:
    """A short name for records and the legend: "bot:easy", "keyboard:player 1", "policy:..."."""
    return getattr(controller, "name", type(controller).__name__)


def tank_index(game: Any, agent: str) -> int:
    """Index of ``agent``'s tank in ``game.tanks``."""
    for i, tank in enumerate(game.tanks):
        if tank.agent == agent:
            return i
    raise KeyError(f"no tank for agent {agent!r} in the game; tanks are {[t.agent for t in game.tanks]}")


def load_policy_factory(spec: str) -> PolicyFactory:
    """Import ``"package.module:function"``, a factory(agent, observation_space, action_space) -> Policy."""
    module_name, sep, attribute = spec.partition(":")
    if not sep or not module_name or not attribute:
        raise ValueError(f"policy {spec!r}: expected 'package.module:function'")
    try:
        module = importlib.import_module(module_name)
    except ImportError as error:
        raise ValueError(f"policy {spec!r}: cannot import module {module_name!r} ({error})") from error
    factory = getattr(module, attribute, None)
    if not callable(factory):
        raise ValueError(f"policy {spec!r}: module {module_name!r} has no callable {attribute!r}")
    return factory


def random_policy(agent: str, observation_space: Any, action_space: Any) -> Policy:
    """Example policy factory: uniform random actions (``--blue-policy tank.controllers:random_policy``)."""
    seed = sum(agent.encode())  # distinct, repeatable per agent
    rng = np.random.default_rng(seed)

    def policy(observation: np.ndarray) -> np.ndarray:
        return rng.uniform(-1.0, 1.0, size=3).astype(np.float32)

    return policy
