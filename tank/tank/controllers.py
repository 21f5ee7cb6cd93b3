"""Who drives a tank: a scripted bot or any policy callable (the keyboard player: tank.keyboard).

`run_episode` in tank.episode takes ``controllers: dict[agent, Controller]``. A Controller
sees the agent's name, its observation and the live game, and returns the float32
action [move_x, move_y, shoot]. A `Policy` is the simpler learned-agent form, a
callable from the observation alone; `PolicyController` wraps it.

Trained cleanrl-marl agents plug in here: a *policy factory* ``factory(agent,
observation_space, action_space) -> Policy`` named on the command line as
``--red-policy package.module:factory`` (see `load_policy_factory`). A factory that cannot be
called so, one that returns no callable, and a policy whose action the env would refuse raise
`PolicyError` naming the policy and the agent.
"""

from __future__ import annotations

import importlib
import inspect
from collections.abc import Callable
from typing import Any, Protocol, runtime_checkable

import numpy as np

from .env import TankEnv


@runtime_checkable
class Policy(Protocol):
    """A per-agent policy: observation -> action (3,), float in [-1, 1]."""

    def __call__(self, observation: np.ndarray) -> np.ndarray: ...


@runtime_checkable
class Controller(Protocol):
    """Chooses one agent's action each step."""

    def act(self, agent: str, observation: np.ndarray, game: Any) -> np.ndarray: ...


PolicyFactory = Callable[[str, Any, Any], Policy]


class PolicyError(ValueError):
    """A policy factory or a policy that does not keep its contract; the message names it and the agent."""


def _checked_action(action: Any, agent: str, who: str) -> np.ndarray:
    """``action`` as the float32 (3,) array the env takes (a batch of one, (1, 3), is flattened),
    or PolicyError naming ``who``, ``agent`` and what is wrong (the env's own check of an action)."""
    try:
        flat = np.asarray(action).reshape(-1) if np.ndim(action) > 1 else action
    except Exception:  # what numpy cannot read, the env's check below names
        flat = action
    try:
        return TankEnv.check_action(agent, flat)
    except ValueError as error:
        raise PolicyError(f"{who} for {agent!r} returned a bad action: {error}") from None


class PolicyController:
    """Drives an agent with a `Policy` callable on its observation."""

    def __init__(self, policy: Policy, name: str = "policy") -> None:
        if not callable(policy):
            raise PolicyError(f"{name}: the policy is a {type(policy).__name__}, not a callable "
                              f"policy(observation) -> action")
        self.policy = policy
        self.name = name

    def act(self, agent: str, observation: np.ndarray, game: Any) -> np.ndarray:
        return _checked_action(self.policy(observation), agent, self.name)


class BotController:
    """Drives an agent with the built-in scripted bot (tank.bots.ScriptedBot)."""

    def __init__(self, difficulty: str = "easy", seed: int | None = None) -> None:
        from .bots import ScriptedBot

        self.difficulty = difficulty
        self.bot = ScriptedBot(difficulty=difficulty, seed=seed)
        self.name = f"bot:{difficulty}"

    def act(self, agent: str, observation: np.ndarray, game: Any) -> np.ndarray:
        return _checked_action(self.bot.act(game, tank_index(game, agent)), agent, self.name)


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
    """Import ``"package.module:function"``, a factory(agent, observation_space, action_space) -> Policy;
    PolicyError naming ``spec`` when it cannot (a bad spec, a module that does not import, no
    such function, one that does not take those three arguments)."""
    if not isinstance(spec, str):
        raise PolicyError(f"policy {spec!r}: expected the text 'package.module:function', got {type(spec).__name__}")
    module_name, sep, attribute = spec.partition(":")
    if not sep or not module_name.strip() or not attribute.strip():
        raise PolicyError(f"policy {spec!r}: expected 'package.module:function'")
    try:
        module = importlib.import_module(module_name)
    except ImportError as error:
        raise PolicyError(f"policy {spec!r}: cannot import module {module_name!r} ({error})") from error
    except Exception as error:  # the module itself fails: a syntax error, an exception at import
        raise PolicyError(f"policy {spec!r}: importing module {module_name!r} failed "
                          f"({type(error).__name__}: {error})") from error
    if not hasattr(module, attribute):
        raise PolicyError(f"policy {spec!r}: module {module_name!r} has no {attribute!r}")
    factory = getattr(module, attribute)
    check_policy_factory(factory, f"policy {spec!r}")
    return factory


def check_policy_factory(factory: Any, name: str) -> None:
    """PolicyError naming ``name`` unless ``factory`` can be called as
    factory(agent, observation_space, action_space)."""
    if not callable(factory):
        raise PolicyError(f"{name}: {type(factory).__name__} {factory!r:.60} is not callable; a policy factory is "
                          f"factory(agent, observation_space, action_space) -> policy")
    try:
        signature = inspect.signature(factory)
    except (TypeError, ValueError):  # some builtins have none: the call will tell
        return
    try:
        signature.bind("agent", None, None)
    except TypeError as error:
        raise PolicyError(f"{name}: the factory cannot be called as factory(agent, observation_space, "
                          f"action_space) ({error})") from None


def make_policy(factory: PolicyFactory, name: str, agent: str, observation_space: Any, action_space: Any) -> Policy:
    """``factory(agent, observation_space, action_space)``, checked: PolicyError naming the policy
    ``name`` and ``agent`` when the factory cannot be called so or returns no callable policy."""
    check_policy_factory(factory, name)
    policy = factory(agent, observation_space, action_space)
    if not callable(policy):
        raise PolicyError(f"{name}: the factory returned a {type(policy).__name__} for {agent!r}, not a callable "
                          f"policy(observation) -> action")
    return policy


def random_policy(agent: str, observation_space: Any, action_space: Any) -> Policy:
    """Example policy factory: uniform random actions (``--blue-policy tank.controllers:random_policy``)."""
    seed = sum(agent.encode())  # distinct, repeatable per agent
    rng = np.random.default_rng(seed)

    def policy(observation: np.ndarray) -> np.ndarray:
        return rng.uniform(-1.0, 1.0, size=3).astype(np.float32)

    return policy
