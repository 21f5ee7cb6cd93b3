"""Who drives each team in the play tool: keyboard players, policies or scripted bots."""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from .bots import DIFFICULTIES
from .controllers import (
    BotController, Controller, IdleController, MapFrameController, PolicyController, PolicyFactory, describe,
    make_policy,
)
from .env import TankEnv
from .scenario import TEAM_NAMES

if TYPE_CHECKING:  # the keyboard module loads pygame: only keyboard players need it
    from .keyboard import HumanPlayer

MODES = ("pvp", "pvb", "bvb")
TEAMMATE_BOTS = tuple(f"bot:{kind}" for kind in DIFFICULTIES)


def keyboard_teams(mode: str, human_team: str = "red") -> list[str]:
    """The teams a mode gives to the keyboard: both in pvp, ``human_team`` in pvb, none in bvb."""
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    return {"pvp": list(TEAM_NAMES), "pvb": [human_team], "bvb": []}[mode]


def build_controllers(
    env: TankEnv,
    *,
    mode: str = "pvb",
    human_team: str = "red",
    difficulty: str = "easy",
    teammates: str = "bot",
    seed: int | None = None,
    policies: Mapping[str, tuple[PolicyFactory, str]] | None = None,
    teammate_policy: tuple[PolicyFactory, str] | None = None,
) -> tuple[dict[str, Controller], list[HumanPlayer]]:
    """One controller per agent of ``env``, and the keyboard players among them.

    A team of ``keyboard_teams(mode, human_team)`` is played from the keyboard (its unselected
    tanks follow ``teammates``: "bot" (the bot of ``difficulty``), "bot:KIND" or "idle"; or, given
    ``teammate_policy`` (factory, name), one policy per tank from it); a team in ``policies`` (team -> (factory,
    name for records)) is driven by ``factory(agent, observation_space, action_space)``, one
    policy per tank; every other team by the scripted bot of ``difficulty``, seeded from
    ``seed``. A team may not be both on the keyboard and in ``policies``.
    """
    from .keyboard import PLAYER_ONE, PLAYER_TWO, SOLO, HumanPlayer

    policies = policies or {}
    on_keyboard = keyboard_teams(mode, human_team)
    for team in policies:
        if team in on_keyboard:
            raise ValueError(f"policy for {team}: the {team} team is played from the keyboard in mode {mode!r}")
    controllers: dict[str, Controller] = {}
    humans: list[HumanPlayer] = []
    for team_id in env.game.teams_present:
        team = TEAM_NAMES[team_id]
        agents = [a for a in env.possible_agents if a.startswith(f"{team}_")]
        bot_seed = None if seed is None else seed * 2 + 1 + team_id
        mirrored = env.mirror_blue and team == TEAM_NAMES[1]
        if team in on_keyboard:
            scheme = SOLO if mode == "pvb" else (PLAYER_ONE, PLAYER_TWO)[team_id]
            if teammate_policy is not None:
                others: Controller = TeamPolicies(_policy_controllers(env, agents, *teammate_policy),
                                                  f"policy:{teammate_policy[1]}")
            elif teammates == "idle":
                others = IdleController()
            else:
                bot = BotController(teammate_difficulty(teammates, difficulty), bot_seed)
                others = MapFrameController(bot) if mirrored else bot
            human = HumanPlayer(scheme, team_id, agents, others)
            humans.append(human)
            controllers.update(dict.fromkeys(agents, KeysInMapFrame(human) if mirrored else human))
        elif team in policies:
            controllers.update(_policy_controllers(env, agents, *policies[team]))
        else:
            controllers.update(dict.fromkeys(agents, BotController(difficulty, bot_seed)))
    if env.mirror_blue:  # policies read the mirrored view; the keyboard and the bot steer by the map
        for agent, controller in controllers.items():
            if agent.startswith(f"{TEAM_NAMES[1]}_") and not isinstance(controller, (PolicyController, KeysInMapFrame)):
                controllers[agent] = MapFrameController(controller)
    return controllers, humans


def teammate_difficulty(teammates: str, difficulty: str) -> str:
    """The bot kind of a keyboard team's other tanks: ``bot:KIND``'s KIND, or ``difficulty`` for plain "bot"."""
    kind = teammates.partition(":")[2] if teammates.startswith("bot:") else difficulty
    if teammates not in ("bot", *TEAMMATE_BOTS) or kind not in DIFFICULTIES:
        raise ValueError(f"--teammates {teammates}: one of bot, idle, {', '.join(TEAMMATE_BOTS)}")
    return kind


def _policy_controllers(env: TankEnv, agents: list[str], factory: PolicyFactory, name: str) -> dict[str, Controller]:
    """A PolicyController per agent, each with its own policy from ``factory``."""
    return {agent: PolicyController(make_policy(factory, f"policy:{name}", agent, env.observation_space(agent),
                                                env.action_space(agent)), name=f"policy:{name}")
            for agent in agents}


class TeamPolicies:
    """A keyboard team's other tanks, each driven by its own controller (one policy per tank)."""

    def __init__(self, controllers: Mapping[str, Controller], name: str) -> None:
        self.controllers, self.name = dict(controllers), name

    def act(self, agent: str, observation: np.ndarray, game: Any) -> np.ndarray:
        return self.controllers[agent].act(agent, observation, game)


class KeysInMapFrame:
    """A keyboard team on the mirrored side (``mirror_blue``): the selected tank's keys steer by the map
    (:class:`MapFrameController`); the other tanks' controllers, already in their own frame (a bot through
    the mirror, a policy on its mirrored view), act as they are."""

    def __init__(self, human: HumanPlayer) -> None:
        self.human, self.keys = human, MapFrameController(human)
        self.name = human.name

    def act(self, agent: str, observation: np.ndarray, game: Any) -> np.ndarray:
        controller = self.keys if agent == self.human.selected else self.human.teammates
        return controller.act(agent, observation, game)


def team_driver(controllers: Mapping[str, Controller], team: str) -> str:
    """How a team is driven, for the legend: "keyboard:player 1", "bot:easy", "policy:..."."""
    names = {describe(c) for a, c in controllers.items() if a.startswith(f"{team}_")}
    return ", ".join(sorted(names))
