"""The rules sheet and the unit types: every rule's default, bounds and meaning, and the bounds
of every value a scenario holds (unit attributes, rules, the map's size).

:class:`Rules` and :class:`UnitType` check their values where they are made, whatever made
them (a workbook, the template, code), with the same messages; a bad value raises
:class:`ScenarioError`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

MIN_MAP_SIZE = 5
MAX_MAP_SIZE = 200  # tiles per side: the state and the start map grow with the area


class ScenarioError(ValueError):
    """A scenario that cannot be used: the message names the file, sheet and cell of a workbook,
    or the field of a Scenario, Rules or UnitType made in code."""


def checked_value(value: Any, kind: type, what: str, minimum: float | None, maximum: float | None,
                  where: str) -> Any:
    """``value`` as ``kind`` (bool, int or float) within the bounds; raise :class:`ScenarioError`
    saying ``where`` (a workbook cell, or the class in code) and ``what`` (the rule or column).

    The one check of a rule or unit value, whatever made the scenario: a number (or text that
    reads as one), finite; a whole number for ``int``; 0 or 1 (or True or False) for a switch;
    a bool is no number.
    """
    is_bool = isinstance(value, (bool, np.bool_))
    if kind is bool and is_bool:
        return bool(value)
    if is_bool or value is None or isinstance(value, str) and not value.strip():
        raise ScenarioError(f"{where}: {what} must be {'0 or 1' if kind is bool else 'a number'}, got {value!r}")
    try:
        number = float(value)
    except (TypeError, ValueError, OverflowError):
        raise ScenarioError(f"{where}: {what} must be a number, got {value!r}") from None
    if not math.isfinite(number):
        raise ScenarioError(f"{where}: {what} must be finite, got {value!r}")
    if kind is bool:
        if number not in (0.0, 1.0):
            raise ScenarioError(f"{where}: {what} must be 0 or 1, got {value!r}")
        return bool(number)
    if minimum is not None and number < minimum:
        raise ScenarioError(f"{where}: {what} must be at least {minimum:g}, got {value!r}")
    if maximum is not None and number > maximum:
        raise ScenarioError(f"{where}: {what} must be at most {maximum:g}, got {value!r}")
    if kind is int:
        if number != int(number):
            raise ScenarioError(f"{where}: {what} must be a whole number, got {value!r}")
        return int(number)
    return number


@dataclass(frozen=True)
class UnitType:
    """Attributes of one unit type (the paper's "unit editing"), checked where it is made
    (:data:`UNIT_COLUMNS`: a bad value raises :class:`ScenarioError` naming the field)."""

    name: str
    hp: float
    move_interval: int  # steps between one-tile moves (1 = a tile every step)
    fire_cooldown: int  # steps between shots (1 = a shot every step)
    bullet_speed: int  # tiles per step
    bullet_damage: float

    def __post_init__(self) -> None:
        if not isinstance(self.name, str):
            raise ScenarioError(f"UnitType: name must be text, got {self.name!r}")
        for column, (kind, minimum, maximum, _) in UNIT_COLUMNS.items():
            value = checked_value(getattr(self, column), kind, column, minimum, maximum, f"UnitType {self.name!r}")
            object.__setattr__(self, column, value)


HP_LIMIT = 1e6  # bounds of hp and bullet_damage: with REWARD_LIMIT, every reward stays finite
STEP_LIMIT = 1_000_000  # bound of the whole-number columns and of max_steps
# column -> (python type, minimum, maximum, description)
UNIT_COLUMNS: dict[str, tuple[type, float, float | None, str]] = {
    "hp": (float, 1e-9, HP_LIMIT, "hit points; the unit is destroyed when they reach 0"),
    "move_interval": (int, 1, STEP_LIMIT, "steps between one-tile moves (1 = a tile every step); ignored for bases"),
    "fire_cooldown": (int, 1, STEP_LIMIT, "steps between shots (1 = a shot every step); ignored for bases"),
    # no upper bound needed: the game flies a bullet at most the map's longest side per step
    "bullet_speed": (int, 1, None, "tiles a bullet flies per step; ignored for bases"),
    "bullet_damage": (float, 0.0, HP_LIMIT, "HP a bullet of this tank removes; ignored for bases"),
}
DEFAULT_UNITS: dict[str, UnitType] = {
    "tank": UnitType("tank", hp=3.0, move_interval=1, fire_cooldown=4, bullet_speed=2, bullet_damage=1.0),
    "base": UnitType("base", hp=5.0, move_interval=1, fire_cooldown=1, bullet_speed=1, bullet_damage=0.0),
}


_KIND_NAMES = {bool: "0 or 1", int: "whole number", float: "number"}


@dataclass(frozen=True)
class Rule:
    """One rule of the rules sheet: its default (whose type, bool, int or float, is the rule's),
    the bounds of its value (None: no bound; switches have none) and its meaning."""

    default: Any
    description: str
    minimum: float | None = None
    maximum: float | None = None

    @property
    def type(self) -> type:
        return type(self.default)

    def allowed(self) -> str:
        """The values the rule takes, in words (the docs table's "allowed" column)."""
        if self.type is bool:
            return "0 or 1"
        low = "" if self.minimum is None else f"{_plain(self.minimum)} <= "
        high = "" if self.maximum is None else f" <= {_plain(self.maximum)}"
        return f"{low}{_KIND_NAMES[self.type]}{high}"


def _plain(number: float) -> str:
    """``1000000`` as "1,000,000", ``0.5`` as "0.5"."""
    return f"{int(number):,}" if number == int(number) else f"{number:g}"


def _rule(default: Any, description: str, minimum: float | None = None, maximum: float | None = None) -> Any:
    """A field of :class:`Rules`: the rule's default, meaning and bounds, kept in its metadata."""
    return dataclasses.field(default=default, metadata={"rule": Rule(default, description, minimum, maximum)})


# Bounds keep every reward and the state finite (a reward is at most REWARD_LIMIT x HP_LIMIT per
# event) and a step fast (observation slots grow with active_points, the map with MAX_MAP_SIZE).
REWARD_LIMIT = 1e6
STALL_STEPS = 20  # rule observe_stall's unit: 20 steps standing read as 1.0 (and it goes on growing)
MAX_ACTIVE_POINTS = 100
_R = (-REWARD_LIMIT, REWARD_LIMIT)


@dataclass(frozen=True)
class Rules:
    """The rules sheet (the paper's "rule editing"). Each field is one rule, written once: its
    default, meaning and bounds (:func:`_rule`); the workbook loader, the template writer and
    the docs table (:func:`rules_table`) read them from here through :data:`RULES`.

    To add a rule, add one field here (its default's type, bool, int or float, is the rule's
    type) and read it where the game uses it; then paste ``python -m tank.scenario_cli rules``
    into docs/tank.md (a test checks that the docs table matches).

    Values are checked where a ``Rules`` is made (workbook, template or code), with the
    workbook's messages: a bad value raises :class:`ScenarioError` naming the field.
    """

    max_steps: int = _rule(500, "episode length in steps (truncation)", 1, STEP_LIMIT)
    active_points: int = _rule(
        0, "scoring points on the map at once (0 = no points; fewer than the map's P cells)", 0, MAX_ACTIVE_POINTS
    )
    reward_point: float = _rule(2.0, "reward to a tank that touches a scoring point", *_R)
    reward_point_distance: float = _rule(
        0.1, "reward per tile that a tank's distance to the nearest point shrinks (negative when it grows)", *_R
    )
    reward_base_distance: float = _rule(
        0.0, "reward per tile that a tank's distance to the enemy base shrinks (negative when it grows; 0 = none)",
        *_R,
    )
    reward_damage: float = _rule(0.1, "reward to the shooter per HP of damage to an enemy tank", *_R)
    reward_kill: float = _rule(1.0, "reward to the shooter for destroying an enemy tank", *_R)
    reward_base_damage: float = _rule(0.2, "reward to the shooter per HP of damage to the enemy base", *_R)
    reward_base_destroyed: float = _rule(2.0, "reward to the shooter for destroying the enemy base", *_R)
    reward_damage_taken: float = _rule(-0.1, "reward to a tank per HP it loses (friendly fire included)", *_R)
    reward_death: float = _rule(-1.0, "reward to a tank when it is destroyed", *_R)
    reward_base_damage_taken: float = _rule(
        0.0, "reward to every tank of a team still in the game (live, or waiting to return) per HP of damage an "
        "enemy does to its own base (negative: a team feels an attack on its base before the loss; 0 = none)", *_R,
    )
    reward_win: float = _rule(
        5.0, "reward at the end to every tank of the winning team still in the game (live, or waiting to return)",
        *_R,
    )
    reward_loss: float = _rule(
        -5.0, "reward at the end to every tank of the losing team still in the game (live, or waiting to return)",
        *_R,
    )
    reward_draw: float = _rule(
        0.0, "reward to every tank still in the game at a draw (both teams lost at once, or time up with two teams)",
        *_R,
    )
    win_destroy_tanks: bool = _rule(
        True, "1: a team wins when every enemy tank is destroyed (with respawn_delay: all of them at once)"
    )
    win_destroy_base: bool = _rule(True, "1: a team wins when the enemy base is destroyed")
    friendly_fire: bool = _rule(False, "1: bullets damage own-team tanks and base (0: they are stopped harmlessly)")
    bullets_collide: bool = _rule(True, "1: bullets of opposing teams that meet destroy each other")
    shared_reward: bool = _rule(False, "1: every tank receives the sum of its team's rewards instead of its own")
    spawn_jitter: int = _rule(
        0, "each tank starts on a tile drawn at random among the free tiles at most this many tiles (Manhattan) "
        "from its spawn cell; 0: on the cell", 0, MAX_MAP_SIZE,
    )
    respawn_delay: int = _rule(
        0, "steps after which a destroyed tank returns to its spawn cell at full HP (while a tank holds the cell, "
        "the first step it is free); it stays an agent while it waits, its actions ignored; 0: a destroyed tank "
        "is out for the rest of the episode", 0, STEP_LIMIT,
    )
    path_distance: bool = _rule(
        False, "1: a tank's distance to a point or the enemy base (shaping, nearest-first slots) is the shortest "
        "path around stone walls and bases; 0: the Manhattan distance"
    )
    observe_status: bool = _rule(
        False, "1: each observation ends with a status slot: the 4 blocked-direction bits and the fraction of "
        "the episode left"
    )
    observe_stall: bool = _rule(
        False, "1: the status slot (observe_status 1) also holds the steps since the tank last moved to another "
        f"tile, over {STALL_STEPS}; it grows while the tank stands, so a policy stuck in one state sees it change"
    )
    observe_lines: bool = _rule(
        False, "1: the status slot (observe_status 1) also holds 4 bits (up, right, down, left): an enemy tank or "
        "base in that direction in the tank's row or column with no wall between (what the hard bot fires on)"
    )

    def __post_init__(self) -> None:
        for key, rule in RULES.items():
            object.__setattr__(self, key, checked_value(getattr(self, key), rule.type, key, rule.minimum,
                                                        rule.maximum, "Rules"))
        for rule, what in (("observe_stall", "the stall count is"), ("observe_lines", "the enemy-line bits are")):
            if getattr(self, rule) and not self.observe_status:
                raise ScenarioError(f"Rules: {rule} is 1 but observe_status is 0: {what} written in the status "
                                    "slot, which observe_status 1 adds")


RULES: dict[str, Rule] = {f.name: f.metadata["rule"] for f in dataclasses.fields(Rules)}
"""Every rule by name, in the rules sheet's order: read from the fields of :class:`Rules`."""


def rules_table() -> str:
    """The rules as a markdown table (docs/tank.md holds a copy; ``python -m tank.scenario_cli rules``)."""
    lines = ["| rule | default | allowed | meaning |", "|---|---|---|---|"]
    for key, rule in RULES.items():
        default = int(rule.default) if rule.type is bool else rule.default
        lines.append(f"| `{key}` | {default} | {rule.allowed()} | {rule.description} |")
    return "\n".join(lines) + "\n"
