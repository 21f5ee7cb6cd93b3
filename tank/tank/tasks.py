"""The tasks the package ships, one record each: what every tool needs to know about a task.

``TASKS[name]`` is the one owner of a task's facts (its env name, its shipped scenario, who
its agents are, who drives the other team by default); the task modules (``tank.scoring_v0``,
``tank.battle_v0``, ``tank.people_battle_v0``), the env, ``python -m tank.play`` and the training
scripts read them here.
"""

from __future__ import annotations

from dataclasses import dataclass

from .bots import DEFAULT_DIFFICULTY


@dataclass(frozen=True)
class Task:
    """One shipped task.

    Attributes:
        name: the short name (``--task`` of ``python -m tank.play``).
        env_name: the env's ``metadata["name"]``.
        module: the task module with PettingZoo's ``parallel_env`` / ``env`` / ``raw_env``.
        scenario: file name of the shipped scenario workbook (in ``tank/scenarios``).
        controlled_teams: team names whose tanks are agents unless asked otherwise.
        default_opponent: the built-in bot's level that drives the other team unless asked
            otherwise; None where the task has no opponent.
    """

    name: str
    env_name: str
    module: str
    scenario: str
    controlled_teams: tuple[str, ...]
    default_opponent: str | None


TASKS: dict[str, Task] = {
    task.name: task
    for task in (
        Task("scoring", "tank_scoring_v0", "tank.scoring_v0", "scoring.xlsx", ("red",), None),
        Task("battle", "tank_battle_v0", "tank.battle_v0", "battle.xlsx", ("red",), DEFAULT_DIFFICULTY),
        Task("people_battle", "tank_people_battle_v0", "tank.people_battle_v0", "people_battle.xlsx", ("red",),
             DEFAULT_DIFFICULTY),
    )
}
