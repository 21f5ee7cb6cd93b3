"""Who drives each team in the play tool: keyboard players, policies or scripted bots."""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING

from .controllers import (
    BotController, Controller, IdleController, MapFrameController, PolicyController, PolicyFactory, describe,
    make_policy,
)
from .env import TankEnv
from .scenario import TEAM_NAMES

if TYPE_CHECKING:  # the keyboard module loads pygame: only keyboard players need it
    from .keyboard import HumanPlayer

MODES = ("pvp", "pvb", "bvb")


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
) -> tuple[dict[str, Controller], list[HumanPlayer]]:
    """One controller per agent of ``env``, and the keyboard players among them.

    A team of ``keyboard_teams(mode, human_team)`` is played from the keyboard (its unselected
    tanks follow ``teammates``: "bot" or "idle"); a team in ``policies`` (team -> (factory,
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
        if team in on_keyboard:
            scheme = SOLO if mode == "pvb" else (PLAYER_ONE, PLAYER_TWO)[team_id]
            others = BotController(difficulty, bot_seed) if teammates == "bot" else IdleController()
            human = HumanPlayer(scheme, team_id, agents, others)
            humans.append(human)
            controllers.update(dict.fromkeys(agents, human))
        elif team in policies:
            factory, name = policies[team]
            for agent in agents:
                policy = make_policy(factory, f"policy:{name}", agent, env.observation_space(agent),
                                     env.action_space(agent))
                controllers[agent] = PolicyController(policy, name=f"policy:{name}")
        else:
            controllers.update(dict.fromkeys(agents, BotController(difficulty, bot_seed)))
    if env.mirror_blue:  # policies read the mirrored view; the keyboard and the bot steer by the map
        for agent, controller in controllers.items():
            if agent.startswith(f"{TEAM_NAMES[1]}_") and not isinstance(controller, PolicyController):
                controllers[agent] = MapFrameController(controller)
    return controllers, humans


def team_driver(controllers: Mapping[str, Controller], team: str) -> str:
    """How a team is driven, for the legend: "keyboard:player 1", "bot:easy", "policy:..."."""
    names = {describe(c) for a, c in controllers.items() if a.startswith(f"{team}_")}
    return ", ".join(sorted(names))
