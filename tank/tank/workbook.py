"""Scenario workbooks (.xlsx): one file = one map, its unit types and its rules.

A workbook has three sheets (any further sheet, such as ``legend``, is ignored):

* ``map``: one cell per tile, starting at A1; the map reaches the last row and column that
  hold a value (formatting alone does not make it bigger).
  Tile codes are listed in :data:`TILE_CODES` (case-insensitive; a blank cell is empty).
* ``units``: a header row ``unit | hp | move_interval | fire_cooldown | bullet_speed |
  bullet_damage`` and one row per unit type (``tank``, ``base``; optional per-team
  overrides ``red_tank``, ``blue_tank``, ``red_base``, ``blue_base``).
* ``rules``: a header row ``rule | value | description`` and one row per rule
  (:data:`tank.rules.RULES`); a rule left out takes its default.

:func:`load_scenario` reads and validates a workbook; every problem raises
:class:`ScenarioError` naming the sheet and cell. It reads the cells a map can hold
(:data:`READ_AREA`) and refuses a value outside them, naming its cell; it never walks a
sheet's used range, which one formatted cell far away makes millions of cells large.
:func:`write_scenario` and :func:`write_template` write workbooks.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np

from .lookalikes import near_miss
from .rules import (
    DEFAULT_UNITS, MAX_MAP_SIZE, MIN_MAP_SIZE, RULES, UNIT_COLUMNS, Rules, ScenarioError, UnitType, checked_value,
)
from .scenario import BRICK, EMPTY, STONE, TEAM_NAMES, Scenario, map_size_problem, points_problem, teams_problem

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
_UNIT_ROWS = ("tank", "base") + tuple(f"{t}_{k}" for t in TEAM_NAMES for k in ("tank", "base"))


def _cell_name(row: int, col: int) -> str:
    from openpyxl.utils import get_column_letter

    return f"{get_column_letter(col)}{row}"


def _where(path: str, sheet: str, row: int | None = None, col: int | None = None) -> str:
    place = f"{path}: sheet '{sheet}'"
    return place if row is None else f"{place} cell {_cell_name(row, col)}"


READ_SHEETS = ("map", "units", "rules")
READ_AREA = MAX_MAP_SIZE  # rows and columns read of each sheet: the largest map (the other sheets are smaller)


def _sheet_hint(found: list[str], wanted: str) -> str:
    """``"; sheet 'Units' looks like 'units' but ..."`` for a found sheet one character off ``wanted``."""
    for title in found:
        hint = near_miss(title, (wanted,))
        if hint:
            return f"; sheet {title!r}{hint[len('; it'):]}"  # "; sheet 'Units' looks like 'units' but ..."
    return ""


def _is_blank(value: Any) -> bool:
    return value is None or isinstance(value, str) and not value.strip()


def _read_grid(sheet, path: str) -> tuple[list[list], list[tuple[int, int, str]]]:
    """The values of the sheet's :data:`READ_AREA` as written, ``grid[r - 1]`` for row r (each row cut at
    its last stored cell), and the formula cells there (row, column, formula); a value or formula outside
    the area raises naming its cell (formatting alone is no value).

    The rows are read as the file stores them: openpyxl fills the rows between with empty ones, which cost
    nothing to skip, and, with the sheet's dimension reset, pads each row only to its own last cell, never
    to the sheet's used range (which one formatted cell far away makes a million rows and 16,384 columns).
    """
    sheet.reset_dimensions()
    grid: list[list] = []
    formulas: list[tuple[int, int, str]] = []
    for r, row in enumerate(sheet.iter_rows(), start=1):
        if not row:
            continue
        values = [cell.value for cell in row]
        outside = values if r > READ_AREA else values[READ_AREA:]
        if outside.count(None) != len(outside):
            first = len(values) - len(outside)
            for c, value in enumerate(outside, start=first + 1):
                if not _is_blank(value):
                    raise ScenarioError(f"{_where(path, sheet.title, r, c)}: {_outside(sheet.title, value)}")
        if r <= READ_AREA:
            grid += [[] for _ in range(r - 1 - len(grid))]
            grid.append(values[:READ_AREA])
            formulas += [(r, cell.column, cell.value) for cell in row[:READ_AREA] if cell.data_type == "f"]
    return grid, formulas


def _outside(title: str, value: Any) -> str:
    area = f"A1:{_cell_name(READ_AREA, READ_AREA)}"
    if title == "map":
        return f"{value!r} is outside the largest map, {MAX_MAP_SIZE}x{MAX_MAP_SIZE} tiles ({area})"
    return f"{value!r} is outside {area}, the cells of a scenario sheet that are read; move or clear it"


def _read_saved_values(path: Path, grids: dict[str, list[list]], formulas: dict[str, list]) -> None:
    """Put each formula's saved result into ``grids``; raise for a formula with none.

    Programs that write workbooks without computing them (openpyxl itself, pandas) save
    formulas without results; a spreadsheet program saves both.
    """
    workbook = _open(path, data_only=True)
    try:
        for title, cells in formulas.items():
            if not cells:
                continue
            # every formula is inside the read area: the rows below it are not parsed
            saved = list(workbook[title].iter_rows(max_row=READ_AREA, max_col=READ_AREA, values_only=True))
            for r, c, formula in cells:
                value = saved[r - 1][c - 1] if r <= len(saved) else None
                if value is None:
                    raise ScenarioError(
                        f"{_where(str(path), title, r, c)}: formula {formula!r} has no saved value (the "
                        "workbook was written by a program that does not compute formulas); open and save it "
                        "in a spreadsheet program, or write the value itself"
                    )
                grids[title][r - 1][c - 1] = value
    finally:
        workbook.close()


def _open(path: Path, data_only: bool):
    """The workbook, read-only: its sheets are read row by row, as the file stores them."""
    import openpyxl

    try:
        return openpyxl.load_workbook(path, read_only=True, data_only=data_only)
    except Exception as error:  # openpyxl raises many types for a non-workbook file
        raise ScenarioError(f"{path}: not a readable .xlsx workbook ({error})") from error


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario workbook.

    Raises :class:`ScenarioError` (naming the sheet and cell) for a missing sheet, an
    unknown tile code, two bases for one team, a team without a spawn, a non-numeric or
    out-of-range unit attribute or rule, a map smaller than 5x5, a value outside the cells
    a map can hold, and similar problems.
    """
    path = Path(path)
    if path.is_dir():
        raise ScenarioError(f"{path}: is a directory, not a scenario workbook (.xlsx file)")
    if not path.is_file():
        raise ScenarioError(f"{path}: no such scenario file")
    name = str(path)
    workbook = _open(path, data_only=False)  # formulas as written; their saved results are read after
    grids: dict[str, list[list]] = {}
    formulas: dict[str, list] = {}
    try:
        for sheet in READ_SHEETS:
            if sheet not in workbook.sheetnames:
                raise ScenarioError(f"{name}: missing sheet '{sheet}' (found {workbook.sheetnames})"
                                    f"{_sheet_hint(workbook.sheetnames, sheet)}")
        for sheet in READ_SHEETS:
            try:
                grids[sheet], formulas[sheet] = _read_grid(workbook[sheet], name)
            except ScenarioError:
                raise
            except Exception as error:  # a damaged sheet shows only when it is read
                raise ScenarioError(f"{_where(name, sheet)}: not readable ({error})") from error
    finally:
        workbook.close()
    if any(formulas.values()):
        _read_saved_values(path, grids, formulas)
    terrain, spawns, bases, points = _read_map(grids["map"], name)
    units = _read_units(grids["units"], name, bases)
    rules = _read_rules(grids["rules"], name, len(points))
    return Scenario(path.stem, terrain, spawns, bases, points, units, rules)


def _used_range(grid: list[list]) -> tuple[int, int]:
    """(rows, columns) up to the last cell that holds a value; openpyxl's ``max_row`` and
    ``max_column`` also count cells that are only formatted."""
    height = width = 0
    for r, row in enumerate(grid, start=1):
        filled = [c for c, value in enumerate(row, start=1) if not _is_blank(value)]
        if filled:
            height, width = r, max(width, filled[-1])
    return height, width


def _read_map(grid: list[list], path: str):
    height, width = _used_range(grid)
    problem = map_size_problem(height, width)
    if problem:
        raise ScenarioError(f"{_where(path, 'map')}: {problem}")
    terrain = np.zeros((height, width), dtype=np.int8)
    spawns: list[list[tuple[int, int]]] = [[], []]
    bases: list[tuple[int, int] | None] = [None, None]
    base_cells: list[str | None] = [None, None]
    points = []
    for r, row in enumerate(grid[:height]):
        for c, value in enumerate(row[:width] + [None] * (width - len(row))):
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
    problem = teams_problem(spawns, bases)
    if problem:
        team = next((t for t in (0, 1) if bases[t] is not None and not spawns[t]), None) if spawns[0] else None
        cell = "" if team is None else f" cell {base_cells[team]}"
        raise ScenarioError(f"{_where(path, 'map')}{cell}: {problem}")
    return terrain, tuple(tuple(s) for s in spawns), tuple(bases), tuple(points)


def _header(grid: list[list], path: str, title: str, required: tuple[str, ...]) -> dict[str, int]:
    """Column index (1-based) of each header name in row 1; raise if one is missing."""
    header: dict[str, int] = {}
    for c, cell in enumerate(grid[0] if grid else (), start=1):
        if _is_blank(cell):
            continue
        name = str(cell).strip().lower()
        if name in header:
            raise ScenarioError(
                f"{_where(path, title, 1, c)}: second column '{name}' (the first is "
                f"{_cell_name(1, header[name])}); a header names each column once"
            )
        header[name] = c
    for column in required:
        if column not in header:
            raise ScenarioError(
                f"{_where(path, title)} row 1: missing column '{column}' in the header row "
                f"(expected {', '.join(required)})"
            )
    return header


def _keyed_rows(grid: list[list], path: str, title: str, header: dict[str, int], key_column: str, known,
                what: str):
    """Yield ``(row number, key, row values)`` for the non-blank rows of sheet ``title`` keyed by its
    first column; an unknown or repeated key is an error naming the cell."""
    seen: set[str] = set()
    c = header[key_column]
    for r, row in enumerate(grid[1:], start=2):
        key = row[c - 1] if len(row) >= c else None
        if _is_blank(key):
            continue
        key = str(key).strip().lower()
        if key not in known:
            raise ScenarioError(
                f"{_where(path, title, r, c)}: unknown {what} {key!r}{near_miss(key, known)} "
                f"(known: {', '.join(known)})"
            )
        if key in seen:
            raise ScenarioError(f"{_where(path, title, r, c)}: {what} {key!r} listed twice")
        seen.add(key)
        yield r, key, row


def _read_units(grid: list[list], path: str, bases) -> dict[str, UnitType]:
    header = _header(grid, path, "units", ("unit",) + tuple(UNIT_COLUMNS))
    found: dict[str, UnitType] = {}
    for r, unit, row in _keyed_rows(grid, path, "units", header, "unit", _UNIT_ROWS, "unit type"):
        values = {}
        for column, (kind, minimum, maximum, _) in UNIT_COLUMNS.items():
            c = header[column]
            value = row[c - 1] if len(row) >= c else None
            values[column] = checked_value(value, kind, f"{unit} {column}", minimum, maximum,
                                           _where(path, "units", r, c))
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


def _read_rules(grid: list[list], path: str, n_candidates: int) -> Rules:
    header = _header(grid, path, "rules", ("rule", "value"))
    values: dict[str, Any] = {}
    rows: dict[str, int] = {}
    for r, key, row in _keyed_rows(grid, path, "rules", header, "rule", tuple(RULES), "rule"):
        c = header["value"]
        rule = RULES[key]
        value = row[c - 1] if len(row) >= c else None
        values[key] = checked_value(value, rule.type, key, rule.minimum, rule.maximum, _where(path, "rules", r, c))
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
