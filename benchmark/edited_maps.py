"""Write the edited copies of shipped workbooks that docs/results.md's experiments train on.

    python benchmark/edited_maps.py [--out benchmark/scenarios]

Each edit is made as a person makes it in a spreadsheet: open a shipped workbook, overwrite cells,
save under a new name; the other sheets stay as shipped. The script checks each result with
``load_scenario`` (the check the env makes) and prints it. Rows and columns below are 0-based.

- ``scoring_edited.xlsx`` (issue 17's "maps a user edits"): ``scoring.xlsx`` with row 10 turned
  into a stone wall across the map with two one-tile gaps (columns 4 and 15), so every way between
  the top and bottom halves goes through a gap, and the three red spawns moved from the middle
  (row 7) to the bottom left (row 17, columns 4, 6 and 8), below the wall and far from most points.

- ``people_battle_edited.xlsx``: ``people_battle.xlsx`` with the middle stretch (columns 7-13) of
  the two long brick walls across the map (rows 12 and 18, mirror images of each other) turned to
  stone, so that no tank shoots its way through the middle and every route between the halves
  goes round by the walls' gaps (columns 6 and 14) or the sides.

- ``people_battle_open.xlsx``: ``people_battle.xlsx`` with the stone tile west of each base's brick
  ring (row 0 and row 30, column 8) turned to floor, so that each base can be shot at from a second
  side, through one brick, as well as from the corridor below it.

- ``people_battle_open_base10.xlsx``: ``people_battle_open.xlsx``'s edit, and on the ``units``
  sheet the base's ``hp`` raised from 6 to 10, so that a base under fire holds long enough for a
  tank at home to answer.

- ``people_battle_respawn.xlsx``: ``people_battle.xlsx`` with the rule ``respawn_delay`` set to 20 on
  the ``rules`` sheet: a destroyed tank returns to its spawn cell 20 steps (5 s in the play window)
  later, so a game is no longer ended by shooting the attackers down (a team still loses when all
  its tanks are down at once) and a tank shot on the way in comes back next to its own base.

- ``people_battle_respawn_guard.xlsx``: ``people_battle_respawn.xlsx``'s edit, and the rule
  ``reward_base_damage_taken`` set to -1 on the ``rules`` sheet: every tank of a team loses 1 per HP
  an enemy shoots off its own base (a base of 6 HP destroyed: 6 a tank, beside the loss's 5), so a
  team learns of a rush on its base while it happens, not only from the loss at the end.

(``battle_lines.xlsx``, ``battle.xlsx`` with ``observe_lines`` 1, was written here for the battle runs
of 2026-12-22; it is deleted since, as the shipped ``battle.xlsx`` has had that rule since then.)
"""

from __future__ import annotations

import argparse
from pathlib import Path

import openpyxl

from tank.env import shipped_scenario
from tank.workbook import load_scenario
from tank.scenario_cli import summary

WALL_ROW, WALL_GAPS = 10, (4, 15)
OLD_SPAWN_ROW, NEW_SPAWNS = 7, ((17, 4), (17, 6), (17, 8))


def wall_and_moved_spawns(workbook: openpyxl.Workbook) -> None:
    """``scoring_edited``'s edit of the ``map`` sheet (openpyxl cells are 1-based)."""
    sheet = workbook["map"]
    for col in range(sheet.max_column):
        cell = sheet.cell(WALL_ROW + 1, col + 1)
        if cell.value == ".":  # the row's bricks and stones stay
            cell.value = "." if col in WALL_GAPS else "S"
    for col in range(sheet.max_column):
        if sheet.cell(OLD_SPAWN_ROW + 1, col + 1).value == "R":
            sheet.cell(OLD_SPAWN_ROW + 1, col + 1).value = "."
    for row, col in NEW_SPAWNS:
        if sheet.cell(row + 1, col + 1).value != ".":
            raise SystemExit(f"the new spawn {row},{col} is not an empty tile of scoring.xlsx")
        sheet.cell(row + 1, col + 1).value = "R"


STONE_ROWS, STONE_COLUMNS = (12, 18), range(7, 14)


def stone_middle_walls(workbook: openpyxl.Workbook) -> None:
    """``people_battle_edited``'s edit of the ``map`` sheet."""
    sheet = workbook["map"]
    for row in STONE_ROWS:
        for col in STONE_COLUMNS:
            cell = sheet.cell(row + 1, col + 1)
            if cell.value != "W":
                raise SystemExit(f"tile {row},{col} of people_battle.xlsx is {cell.value!r}, not a brick")
            cell.value = "S"


OPENED_TILES = ((0, 8), (30, 8))


def open_base_west_sides(workbook: openpyxl.Workbook) -> None:
    """``people_battle_open``'s edit of the ``map`` sheet."""
    sheet = workbook["map"]
    for row, col in OPENED_TILES:
        cell = sheet.cell(row + 1, col + 1)
        if cell.value != "S":
            raise SystemExit(f"tile {row},{col} of people_battle.xlsx is {cell.value!r}, not a stone")
        cell.value = "."


def set_cell(workbook: openpyxl.Workbook, sheet_name: str, row_key: str, column: str, value) -> None:
    """Overwrite the ``column`` cell of the row whose first cell reads ``row_key`` on sheet ``sheet_name``."""
    sheet = workbook[sheet_name]
    header = [cell.value for cell in sheet[1]]
    for row in sheet.iter_rows(min_row=2):
        if row[0].value == row_key:
            row[header.index(column)].value = value
            return
    raise SystemExit(f"the {sheet_name} sheet has no {row_key} row")


BASE_HP = 10


def open_base_west_sides_stronger_base(workbook: openpyxl.Workbook) -> None:
    """``people_battle_open_base10``'s edit: the open map's, and the base's hp on ``units``."""
    open_base_west_sides(workbook)
    set_cell(workbook, "units", "base", "hp", BASE_HP)


RESPAWN_DELAY = 20


def respawn_after_a_delay(workbook: openpyxl.Workbook) -> None:
    """``people_battle_respawn``'s edit of the ``rules`` sheet."""
    set_cell(workbook, "rules", "respawn_delay", "value", RESPAWN_DELAY)


BASE_DAMAGE_TAKEN = -1.0


def respawn_and_feel_the_base(workbook: openpyxl.Workbook) -> None:
    """``people_battle_respawn_guard``'s edit of the ``rules`` sheet: the respawn map's, and a team's
    reward for damage to its own base."""
    respawn_after_a_delay(workbook)
    set_cell(workbook, "rules", "reward_base_damage_taken", "value", BASE_DAMAGE_TAKEN)


EDITS = {
    "scoring_edited.xlsx": ("scoring.xlsx", wall_and_moved_spawns),
    "people_battle_edited.xlsx": ("people_battle.xlsx", stone_middle_walls),
    "people_battle_open.xlsx": ("people_battle.xlsx", open_base_west_sides),
    "people_battle_open_base10.xlsx": ("people_battle.xlsx", open_base_west_sides_stronger_base),
    "people_battle_respawn.xlsx": ("people_battle.xlsx", respawn_after_a_delay),
    "people_battle_respawn_guard.xlsx": ("people_battle.xlsx", respawn_and_feel_the_base),
}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "scenarios")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    for name, (shipped, edit) in EDITS.items():
        workbook = openpyxl.load_workbook(shipped_scenario(shipped))
        edit(workbook)
        workbook.save(args.out / name)
        scenario = load_scenario(args.out / name)
        print(f"wrote {args.out / name}: {summary(scenario)}")


if __name__ == "__main__":
    main()
