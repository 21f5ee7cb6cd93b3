"""Scenario workbooks: one .xlsx file = one map, its unit types and its rules.

A workbook has three sheets (any further sheet, such as ``legend``, is ignored):

* ``map``: one cell per tile, starting at A1; the map reaches the last row and column that
  hold a value (formatting alone does not make it bigger).
  Tile codes are listed in :data:`TILE_CODES` (case-insensitive; a blank cell is empty).
* ``units``: a header row ``unit | hp | move_interval | fire_cooldown | bullet_speed |
  bullet_damage`` and one row per unit type (``tank``, ``base``; optional per-team
  overrides ``red_tank``, ``blue_tank``, ``red_base``, ``blue_base``).
* ``rules``: a header row ``rule | value | description`` and one row per rule
  (:data:`RULES`); a rule left out takes its default.

:func:`load_scenario` reads and validates a workbook; every problem raises
:class:`ScenarioError` naming the sheet and cell.
"""

from __future__ import annotations

import dataclasses
import math
import unicodedata
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

EMPTY, BRICK, STONE = 0, 1, 2
TEAM_NAMES = ("red", "blue")
MIN_MAP_SIZE = 5
MAX_MAP_SIZE = 200  # tiles per side: the state and the start map grow with the area

# code -> (meaning, description); codes are matched case-insensitively.
TILE_CODES: dict[str, str] = {
    ".": "empty tile (a blank cell is empty too)",
    "W": "brick wall: stops tanks and bullets, destroyed by one bullet",
    "S": "stone wall: stops tanks and bullets, never destroyed",
    "P": "scoring-point candidate position (empty tile otherwise)",
    "R": "red tank spawn (one red tank starts here)",
    "B": "blue tank spawn (one blue tank starts here)",
    "RB": "red base (at most one)",
    "BB": "blue base (at most one)",
}
_TERRAIN_OF_CODE = {".": EMPTY, "W": BRICK, "S": STONE}
_SPAWN_CODES = {"R": 0, "B": 1}
_BASE_CODES = {"RB": 0, "BB": 1}


class ScenarioError(ValueError):
    """A scenario that cannot be used: the message names the file, sheet and cell of a workbook,
    or the field of a Scenario, Rules or UnitType made in code."""


def _checked(value: Any, kind: type, what: str, minimum: float | None, maximum: float | None, where: str) -> Any:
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
            value = _checked(getattr(self, column), kind, column, minimum, maximum, f"UnitType {self.name!r}")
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
_UNIT_ROWS = ("tank", "base") + tuple(f"{t}_{k}" for t in TEAM_NAMES for k in ("tank", "base"))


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
    reward_win: float = _rule(5.0, "reward to every live tank of the winning team at the end", *_R)
    reward_loss: float = _rule(-5.0, "reward to every live tank of the losing team at the end", *_R)
    reward_draw: float = _rule(
        0.0, "reward to every live tank at a draw (both teams lost at once, or time up with two teams)", *_R
    )
    win_destroy_tanks: bool = _rule(True, "1: a team wins when every enemy tank is destroyed")
    win_destroy_base: bool = _rule(True, "1: a team wins when the enemy base is destroyed")
    friendly_fire: bool = _rule(False, "1: bullets damage own-team tanks and base (0: they are stopped harmlessly)")
    bullets_collide: bool = _rule(True, "1: bullets of opposing teams that meet destroy each other")
    shared_reward: bool = _rule(False, "1: every tank receives the sum of its team's rewards instead of its own")
    spawn_jitter: int = _rule(
        0, "each tank starts on a tile drawn at random among the free tiles at most this many tiles (Manhattan) "
        "from its spawn cell; 0: on the cell", 0, MAX_MAP_SIZE,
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
            object.__setattr__(self, key, _checked(getattr(self, key), rule.type, key, rule.minimum, rule.maximum,
                                                   "Rules"))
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


@dataclass(frozen=True)
class Scenario:
    """A validated scenario: the map, where units start, unit types and rules.

    It checks itself where it is made or replaced (by :func:`load_scenario`, or in code): the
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
        problem = _teams_problem(spawns, bases)
        if problem:
            raise ScenarioError(f"{where}: {problem}")
        if not isinstance(self.units, dict) or set(self.units) != set(_TEAM_UNITS):
            raise ScenarioError(f"{where}: units must be a dict with the keys {list(_TEAM_UNITS)}, got "
                                f"{list(self.units) if isinstance(self.units, dict) else self.units!r}")
        for key, unit in self.units.items():
            if not isinstance(unit, UnitType):
                raise ScenarioError(f"{where}: units[{key!r}] must be a tank.scenario.UnitType, got {unit!r}")
        if not isinstance(self.rules, Rules):
            raise ScenarioError(f"{where}: rules must be a tank.scenario.Rules, got {type(self.rules).__name__}")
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
    problem = _map_size_problem(*array.shape)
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


def _map_size_problem(height: int, width: int) -> str | None:
    if height < MIN_MAP_SIZE or width < MIN_MAP_SIZE:
        return f"map is {height}x{width} tiles, the minimum is {MIN_MAP_SIZE}x{MIN_MAP_SIZE}"
    if height > MAX_MAP_SIZE or width > MAX_MAP_SIZE:
        return f"map is {height}x{width} tiles, the maximum is {MAX_MAP_SIZE}x{MAX_MAP_SIZE}"
    return None


def _teams_problem(spawns: tuple, bases: tuple) -> str | None:
    """Why these spawns and bases make no game (the same words for a workbook and for code)."""
    if not spawns[0]:
        return "no red tank spawn (code 'R'); red needs at least one tank"
    for team in (0, 1):
        if bases[team] is not None and not spawns[team]:
            return f"{TEAM_NAMES[team]} base but no {TEAM_NAMES[team]} tank spawn (code '{'RB'[team]}')"
    return None


def _describe(character: str) -> str:
    """``'x'``, or for a character that is not plain ASCII ``'Ｒ' (U+FF32 FULLWIDTH LATIN CAPITAL LETTER R)``."""
    if character.isascii() and character.isprintable():
        return repr(character)
    return f"{character!r} (U+{ord(character):04X} {unicodedata.name(character, 'unnamed')})"


def _looks_like(given: str, wanted: str) -> bool:
    """Whether one character passes for another: the same letter in another case or width
    (fullwidth Ｒ), or a letter of another script that is drawn alike (Cyrillic Р, В, Ѕ)."""
    return unicodedata.normalize("NFKC", given).upper() == wanted.upper() or _LOOKALIKES.get(given) == wanted.upper()


# Cyrillic and Greek capitals drawn like the Latin letters of the tile codes
_LOOKALIKES = {"\u0420": "P", "\u03a1": "P", "\u0412": "B", "\u0392": "B", "\u0405": "S", "\u0417": "S",
               "\u051c": "W", "\u0440": "P", "\u0455": "S", "\u0432": "B", "\u00b7": "."}


def near_miss(given: str, known) -> str:
    """``"; it looks like 'x' but ..."`` naming the one character by which ``given`` differs
    from a ``known`` name (another character, an extra one, a missing one), or "" if none is that close.

    One-character names (tile codes) count as near only for a look-alike character: any other
    single character differs from every code by one character.
    """
    # a look-alike character first ('ВB' is 'BB'), then an extra or missing one ('R\u200b' is 'R'), then any other
    swaps = []
    for name in known:
        if len(name) == len(given):
            diffs = [i for i, (a, b) in enumerate(zip(given, name)) if a != b]
            if len(diffs) == 1:
                i = diffs[0]
                alike = _looks_like(given[i], name[i])
                if alike or len(name) > 1:
                    swaps.append((not alike, name, i))
    swaps.sort(key=lambda swap: swap[0])

    def swapped(name: str, i: int) -> str:
        return f"; it looks like {name!r} but character {i + 1} is {_describe(given[i])}, not {_describe(name[i])}"

    if swaps and not swaps[0][0]:  # a look-alike character
        return swapped(*swaps[0][1:])
    for name in known:
        if len(given) == len(name) + 1:
            for i in range(len(given)):
                if given[:i] + given[i + 1:] == name:
                    return f"; it looks like {name!r} with an extra character {i + 1}, {_describe(given[i])}"
        elif len(given) + 1 == len(name) and len(given) > 1:
            for i in range(len(name)):
                if name[:i] + name[i + 1:] == given:
                    return f"; it looks like {name!r} without its character {i + 1}, {_describe(name[i])}"
    if swaps:  # any other character
        return swapped(*swaps[0][1:])
    return ""


def _cell_name(row: int, col: int) -> str:
    from openpyxl.utils import get_column_letter

    return f"{get_column_letter(col)}{row}"


def _where(path: str, sheet: str, row: int | None = None, col: int | None = None) -> str:
    place = f"{path}: sheet '{sheet}'"
    return place if row is None else f"{place} cell {_cell_name(row, col)}"


READ_SHEETS = ("map", "units", "rules")


def _sheet_hint(found: list[str], wanted: str) -> str:
    """``"; sheet 'Units' looks like 'units' but ..."`` for a found sheet one character off ``wanted``."""
    for title in found:
        hint = near_miss(title, (wanted,))
        if hint:
            return f"; sheet {title!r}{hint[len('; it'):]}"  # "; sheet 'Units' looks like 'units' but ..."
    return ""


def _refuse_formulas_without_values(path: Path, workbook) -> None:
    """Raise for a formula cell with no saved result: ``data_only`` reading sees it as blank.

    Programs that write workbooks without computing them (openpyxl itself, pandas) save
    formulas without results; a spreadsheet program saves both.
    """
    import openpyxl

    formulas = openpyxl.load_workbook(path, read_only=True, data_only=False)
    try:
        for title in READ_SHEETS:
            values = workbook[title]
            for row in formulas[title].iter_rows():
                for cell in row:
                    if getattr(cell, "data_type", None) == "f" and values.cell(cell.row, cell.column).value is None:
                        raise ScenarioError(
                            f"{_where(str(path), title, cell.row, cell.column)}: formula {cell.value!r} has no "
                            "saved value (the workbook was written by a program that does not compute formulas); "
                            "open and save it in a spreadsheet program, or write the value itself"
                        )
    finally:
        formulas.close()


def _is_blank(value: Any) -> bool:
    return value is None or isinstance(value, str) and not value.strip()


def _used_range(sheet) -> tuple[int, int]:
    """(rows, columns) up to the last cell that holds a value; openpyxl's ``max_row`` and
    ``max_column`` also count cells that are only formatted."""
    height = width = 0
    for r, row in enumerate(sheet.iter_rows(values_only=True), start=1):
        filled = [c for c, value in enumerate(row, start=1) if not _is_blank(value)]
        if filled:
            height, width = r, max(width, filled[-1])
    return height, width


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario workbook.

    Raises :class:`ScenarioError` (naming the sheet and cell) for a missing sheet, an
    unknown tile code, two bases for one team, a team without a spawn, a non-numeric or
    out-of-range unit attribute or rule, a map smaller than 5x5, and similar problems.
    """
    import openpyxl

    path = Path(path)
    if path.is_dir():
        raise ScenarioError(f"{path}: is a directory, not a scenario workbook (.xlsx file)")
    if not path.is_file():
        raise ScenarioError(f"{path}: no such scenario file")
    try:
        workbook = openpyxl.load_workbook(path, read_only=False, data_only=True)
    except Exception as error:  # openpyxl raises many types for a non-workbook file
        raise ScenarioError(f"{path}: not a readable .xlsx workbook ({error})") from error
    name = str(path)
    for sheet in READ_SHEETS:
        if sheet not in workbook.sheetnames:
            raise ScenarioError(f"{name}: missing sheet '{sheet}' (found {workbook.sheetnames}){_sheet_hint(workbook.sheetnames, sheet)}")
    _refuse_formulas_without_values(path, workbook)
    terrain, spawns, bases, points = _read_map(workbook["map"], name)
    units = _read_units(workbook["units"], name, bases)
    rules = _read_rules(workbook["rules"], name, len(points))
    return Scenario(path.stem, terrain, spawns, bases, points, units, rules)


def _read_map(sheet, path: str):
    height, width = _used_range(sheet)
    problem = _map_size_problem(height, width)
    if problem:
        raise ScenarioError(f"{_where(path, 'map')}: {problem}")
    terrain = np.zeros((height, width), dtype=np.int8)
    spawns: list[list[tuple[int, int]]] = [[], []]
    bases: list[tuple[int, int] | None] = [None, None]
    base_cells: list[str | None] = [None, None]
    points = []
    for r, row in enumerate(sheet.iter_rows(min_row=1, max_row=height, max_col=width, values_only=True)):
        for c, value in enumerate(row):
            code = "." if value is None else str(value).strip().upper()
            code = code or "."
            if code in _TERRAIN_OF_CODE:
                terrain[r, c] = _TERRAIN_OF_CODE[code]
            elif code == "P":
                points.append((r, c))
            elif code in _SPAWN_CODES:
                spawns[_SPAWN_CODES[code]].append((r, c))
            elif code in _BASE_CODES:
                team = _BASE_CODES[code]
                if bases[team] is not None:
                    raise ScenarioError(
                        f"{_where(path, 'map', r + 1, c + 1)}: second {TEAM_NAMES[team]} base "
                        f"(the first is at {base_cells[team]}); a team has at most one base"
                    )
                bases[team] = (r, c)
                base_cells[team] = _cell_name(r + 1, c + 1)
            else:
                raise ScenarioError(
                    f"{_where(path, 'map', r + 1, c + 1)}: unknown tile code {value!r}{near_miss(code, TILE_CODES)} "
                    f"(known: {', '.join(TILE_CODES)}; blank = empty)"
                )
    problem = _teams_problem(spawns, bases)
    if problem:
        team = next((t for t in (0, 1) if bases[t] is not None and not spawns[t]), None) if spawns[0] else None
        cell = "" if team is None else f" cell {base_cells[team]}"
        raise ScenarioError(f"{_where(path, 'map')}{cell}: {problem}")
    return terrain, tuple(tuple(s) for s in spawns), tuple(bases), tuple(points)


def _header(sheet, path: str, required: tuple[str, ...]) -> dict[str, int]:
    """Column index (1-based) of each header name in row 1; raise if one is missing."""
    header: dict[str, int] = {}
    for c, cell in enumerate(next(sheet.iter_rows(min_row=1, max_row=1, values_only=True), ()), start=1):
        if _is_blank(cell):
            continue
        name = str(cell).strip().lower()
        if name in header:
            raise ScenarioError(
                f"{_where(path, sheet.title, 1, c)}: second column '{name}' (the first is "
                f"{_cell_name(1, header[name])}); a header names each column once"
            )
        header[name] = c
    for column in required:
        if column not in header:
            raise ScenarioError(
                f"{_where(path, sheet.title)} row 1: missing column '{column}' in the header row "
                f"(expected {', '.join(required)})"
            )
    return header


def _keyed_rows(sheet, path: str, header: dict[str, int], key_column: str, known, what: str):
    """Yield ``(row number, key, row values)`` for the non-blank rows of a sheet keyed by its
    first column; an unknown or repeated key is an error naming the cell."""
    seen: set[str] = set()
    c = header[key_column]
    for r, row in enumerate(sheet.iter_rows(min_row=2, values_only=True), start=2):
        key = row[c - 1] if len(row) >= c else None
        if _is_blank(key):
            continue
        key = str(key).strip().lower()
        if key not in known:
            raise ScenarioError(
                f"{_where(path, sheet.title, r, c)}: unknown {what} {key!r}{near_miss(key, known)} "
                f"(known: {', '.join(known)})"
            )
        if key in seen:
            raise ScenarioError(f"{_where(path, sheet.title, r, c)}: {what} {key!r} listed twice")
        seen.add(key)
        yield r, key, row


def _read_units(sheet, path: str, bases) -> dict[str, UnitType]:
    header = _header(sheet, path, ("unit",) + tuple(UNIT_COLUMNS))
    found: dict[str, UnitType] = {}
    for r, unit, row in _keyed_rows(sheet, path, header, "unit", _UNIT_ROWS, "unit type"):
        values = {}
        for column, (kind, minimum, maximum, _) in UNIT_COLUMNS.items():
            c = header[column]
            value = row[c - 1] if len(row) >= c else None
            values[column] = _checked(value, kind, f"{unit} {column}", minimum, maximum, _where(path, "units", r, c))
        found[unit] = UnitType(unit, **values)
    if "tank" not in found:
        raise ScenarioError(f"{_where(path, 'units')}: no row for unit type 'tank'")
    if "base" not in found and any(b is not None for b in bases):
        raise ScenarioError(f"{_where(path, 'units')}: the map has a base but there is no row for unit type 'base'")
    units = {}
    for team in TEAM_NAMES:
        for kind in ("tank", "base"):
            unit = found.get(f"{team}_{kind}") or found.get(kind) or DEFAULT_UNITS[kind]
            units[f"{team}_{kind}"] = dataclasses.replace(unit, name=f"{team}_{kind}")
    return units


def _read_rules(sheet, path: str, n_candidates: int) -> Rules:
    header = _header(sheet, path, ("rule", "value"))
    values: dict[str, Any] = {}
    rows: dict[str, int] = {}
    for r, key, row in _keyed_rows(sheet, path, header, "rule", tuple(RULES), "rule"):
        c = header["value"]
        rule = RULES[key]
        value = row[c - 1] if len(row) >= c else None
        values[key] = _checked(value, rule.type, key, rule.minimum, rule.maximum, _where(path, "rules", r, c))
        rows[key] = r
    rules = Rules(**values)
    problem = points_problem(rules.active_points, n_candidates)
    if problem:
        if "active_points" in rows:
            where = _where(path, "rules", rows["active_points"], header["value"])
        else:
            where = _where(path, "rules")
        raise ScenarioError(f"{where}: {problem}")
    return rules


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


def write_scenario(
    path: str | Path,
    map_codes: list[list[str]],
    units: dict[str, UnitType] | None = None,
    rules: dict[str, Any] | None = None,
) -> None:
    """Write a scenario workbook from a grid of tile codes, unit types and rule values.

    Rules not given are written with their defaults, so the sheet lists every rule.
    """
    import openpyxl
    from openpyxl.styles import Font
    from openpyxl.utils import get_column_letter

    units = units or DEFAULT_UNITS
    rules = dict(rules or {})
    unknown = set(rules) - set(RULES)
    if unknown:
        raise ValueError(f"unknown rules {sorted(unknown)} (known: {', '.join(RULES)})")
    workbook = openpyxl.Workbook()
    sheet = workbook.active
    sheet.title = "map"
    for r, row in enumerate(map_codes, start=1):
        for c, code in enumerate(row, start=1):
            sheet.cell(r, c, code)
    for c in range(1, len(map_codes[0]) + 1):
        sheet.column_dimensions[get_column_letter(c)].width = 4

    unit_sheet = workbook.create_sheet("units")
    unit_sheet.append(["unit", *UNIT_COLUMNS])
    for unit in units.values():
        unit_sheet.append([unit.name] + [getattr(unit, column) for column in UNIT_COLUMNS])

    rule_sheet = workbook.create_sheet("rules")
    rule_sheet.append(["rule", "value", "description"])
    for key, rule in RULES.items():
        value = rules.get(key, rule.default)
        rule_sheet.append([key, int(value) if rule.type is bool else value, rule.description])
    rule_sheet.column_dimensions["A"].width = 24
    rule_sheet.column_dimensions["C"].width = 90

    legend = workbook.create_sheet("legend")
    legend.append(["code", "meaning (this sheet is not read)"])
    for code, meaning in TILE_CODES.items():
        legend.append([code, meaning])
    legend.append([])
    legend.append(["unit column", "meaning"])
    for column, (*_, description) in UNIT_COLUMNS.items():
        legend.append([column, description])
    for sheet_ in (unit_sheet, rule_sheet, legend):
        for cell in sheet_[1]:
            cell.font = Font(bold=True)
    workbook.save(path)


def template_map(height: int = 13, width: int = 13) -> list[list[str]]:
    """A map grid with a stone border, one red spawn and one blue spawn."""
    if height < MIN_MAP_SIZE or width < MIN_MAP_SIZE:
        raise ValueError(f"a map must be at least {MIN_MAP_SIZE}x{MIN_MAP_SIZE}, got {height}x{width}")
    grid = [["S" if r in (0, height - 1) or c in (0, width - 1) else "." for c in range(width)] for r in range(height)]
    grid[1][1] = "R"
    grid[height - 2][width - 2] = "B"
    return grid


def write_template(path: str | Path, height: int = 13, width: int = 13) -> None:
    """Write a blank but valid scenario workbook to edit: every sheet, every rule, defaults."""
    write_scenario(path, template_map(height, width))
