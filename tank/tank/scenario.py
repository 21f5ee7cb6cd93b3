"""A scenario: the map, where units start, unit types and rules, checked wherever it comes from.

:class:`Scenario` validates itself where it is made or replaced, whether by the workbook reader
(:func:`tank.workbook.load_scenario`) or in code; the reader shares the checks below so that a
workbook and code get the same words, the workbook's naming the sheet and cell. The rules and
unit types, with their bounds, are in :mod:`tank.rules`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from .lookalikes import near_miss
from .rules import MAX_MAP_SIZE, MIN_MAP_SIZE, RULES, Rules, ScenarioError, UnitType

EMPTY, BRICK, STONE = 0, 1, 2
TEAM_NAMES = ("red", "blue")


@dataclass(frozen=True)
class Scenario:
    """A validated scenario: the map, where units start, unit types and rules.

    It checks itself where it is made or replaced (by :func:`tank.workbook.load_scenario`, or in code): the
    workbook's rules with the workbook's messages, naming the field (``spawns[0][1]``) where
    the workbook names the cell. A bad one raises :class:`ScenarioError`.
    """

    name: str
    terrain: np.ndarray  # int8 (height, width): EMPTY, BRICK, STONE; read-only
    spawns: tuple[tuple[tuple[int, int], ...], ...]  # per team: tank start tiles in reading order
    bases: tuple[tuple[int, int] | None, ...]  # per team: base tile or None
    point_candidates: tuple[tuple[int, int], ...]
    units: dict[str, UnitType]  # "red_tank", "blue_tank", "red_base", "blue_base"
    rules: Rules

    def __post_init__(self) -> None:
        if not isinstance(self.name, str):
            raise ScenarioError(f"Scenario: name must be text, got {self.name!r}")
        where = f"Scenario {self.name!r}"
        terrain = _checked_terrain(self.terrain, where)
        height, width = terrain.shape
        taken: dict[tuple[int, int], str] = {}  # tile -> the field that put something there

        def tile(value: Any, field: str) -> tuple[int, int]:
            try:
                r, c = value
            except (TypeError, ValueError):
                raise ScenarioError(f"{where}: {field} must be a (row, column) pair, got {value!r}") from None
            if not all(isinstance(x, (int, np.integer)) and not isinstance(x, (bool, np.bool_)) for x in (r, c)):
                raise ScenarioError(f"{where}: {field} must be a pair of whole numbers, got {value!r}")
            if not (0 <= r < height and 0 <= c < width):
                raise ScenarioError(f"{where}: {field} {value!r} is off the {height}x{width} map")
            if terrain[r, c] != EMPTY:
                kind = "brick" if terrain[r, c] == BRICK else "stone"
                raise ScenarioError(f"{where}: {field} {value!r} is on a {kind} tile; units and points need an empty tile")
            if (r, c) in taken:
                raise ScenarioError(f"{where}: {field} {value!r} is the tile of {taken[(r, c)]}; one thing per tile")
            taken[(int(r), int(c))] = field
            return int(r), int(c)

        spawns, bases = _per_team(self.spawns, "spawns", where), _per_team(self.bases, "bases", where)
        spawns = tuple(tuple(tile(t, f"spawns[{team}][{k}]") for k, t in enumerate(_sequence(s, f"spawns[{team}]", where)))
                       for team, s in enumerate(spawns))
        bases = tuple(None if b is None else tile(b, f"bases[{team}]") for team, b in enumerate(bases))
        points = tuple(tile(t, f"point_candidates[{k}]")
                       for k, t in enumerate(_sequence(self.point_candidates, "point_candidates", where)))
        problem = teams_problem(spawns, bases)
        if problem:
            raise ScenarioError(f"{where}: {problem}")
        if not isinstance(self.units, dict) or set(self.units) != set(_TEAM_UNITS):
            raise ScenarioError(f"{where}: units must be a dict with the keys {list(_TEAM_UNITS)}, got "
                                f"{list(self.units) if isinstance(self.units, dict) else self.units!r}")
        for key, unit in self.units.items():
            if not isinstance(unit, UnitType):
                raise ScenarioError(f"{where}: units[{key!r}] must be a tank.rules.UnitType, got {unit!r}")
        if not isinstance(self.rules, Rules):
            raise ScenarioError(f"{where}: rules must be a tank.rules.Rules, got {type(self.rules).__name__}")
        problem = points_problem(self.rules.active_points, len(points))
        if problem:
            raise ScenarioError(f"{where}: rules.{problem}")
        for name, value in (("terrain", terrain), ("spawns", spawns), ("bases", bases), ("point_candidates", points)):
            object.__setattr__(self, name, value)

    @property
    def height(self) -> int:
        return int(self.terrain.shape[0])

    @property
    def width(self) -> int:
        return int(self.terrain.shape[1])

    def tank_type(self, team: int) -> UnitType:
        return self.units[f"{TEAM_NAMES[team]}_tank"]

    def base_type(self, team: int) -> UnitType:
        return self.units[f"{TEAM_NAMES[team]}_base"]

    def replace_rules(self, **changes: Any) -> Scenario:
        """A copy with some rules changed (e.g. ``max_steps``), checked as any Scenario is."""
        for key in changes:
            if key not in RULES:
                raise ScenarioError(f"replace_rules: unknown rule {key!r}{near_miss(key, RULES)} (known: {', '.join(RULES)})")
        return dataclasses.replace(self, rules=dataclasses.replace(self.rules, **changes))


_TEAM_UNITS = tuple(f"{team}_{kind}" for team in TEAM_NAMES for kind in ("tank", "base"))


def _checked_terrain(terrain: Any, where: str) -> np.ndarray:
    """``terrain`` as a read-only int8 (height, width) copy of EMPTY, BRICK and STONE codes."""
    array = np.asarray(terrain)
    if array.ndim != 2 or array.dtype.kind not in "iu":
        raise ScenarioError(f"{where}: terrain must be a 2-D array of whole numbers, got {array.dtype}{array.shape}")
    problem = map_size_problem(*array.shape)
    if problem:
        raise ScenarioError(f"{where}: terrain: {problem}")
    bad = ~np.isin(array, (EMPTY, BRICK, STONE))
    if bad.any():
        r, c = (int(x) for x in np.argwhere(bad)[0])
        raise ScenarioError(f"{where}: terrain[{r}, {c}] is {array[r, c]}; tiles are {EMPTY} (empty), "
                            f"{BRICK} (brick) or {STONE} (stone)")
    array = array.astype(np.int8)  # a copy: a later edit of the caller's array cannot bypass the checks
    array.setflags(write=False)
    return array


def _per_team(value: Any, field: str, where: str) -> tuple:
    value = _sequence(value, field, where)
    if len(value) != len(TEAM_NAMES):
        raise ScenarioError(f"{where}: {field} must have one entry per team {TEAM_NAMES}, got {len(value)}")
    return value


def _sequence(value: Any, field: str, where: str) -> tuple:
    if isinstance(value, (str, bytes, dict)) or not hasattr(value, "__len__"):
        raise ScenarioError(f"{where}: {field} must be a tuple or list, got {value!r}")
    return tuple(value)


def map_size_problem(height: int, width: int) -> str | None:
    """Why a map of ``height`` x ``width`` tiles is too small or too large, or None."""
    if height < MIN_MAP_SIZE or width < MIN_MAP_SIZE:
        return f"map is {height}x{width} tiles, the minimum is {MIN_MAP_SIZE}x{MIN_MAP_SIZE}"
    if height > MAX_MAP_SIZE or width > MAX_MAP_SIZE:
        return f"map is {height}x{width} tiles, the maximum is {MAX_MAP_SIZE}x{MAX_MAP_SIZE}"
    return None


def teams_problem(spawns: tuple, bases: tuple) -> str | None:
    """Why these spawns and bases make no game (the same words for a workbook and for code)."""
    if not spawns[0]:
        return "no red tank spawn (code 'R'); red needs at least one tank"
    for team in (0, 1):
        if bases[team] is not None and not spawns[team]:
            return f"{TEAM_NAMES[team]} base but no {TEAM_NAMES[team]} tank spawn (code '{'RB'[team]}')"
    return None


def points_problem(active_points: int, n_candidates: int) -> str | None:
    """Why ``active_points`` cannot work with ``n_candidates`` point cells, or None.

    A collected point moves to another candidate; with a point on every candidate there is
    none, the point would stay and a tank on it would collect it at every step.
    """
    if active_points and active_points >= n_candidates:
        return (
            f"active_points is {active_points} but the map has {n_candidates} point candidates (code 'P'); "
            "it must be fewer, so that a collected point can move to a free candidate"
        )
    return None
