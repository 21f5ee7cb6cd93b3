"""Scenario workbooks: the shipped ones load, the template is valid, malformed ones fail
with errors that name the sheet and cell, and the CLI works."""

from __future__ import annotations

import dataclasses
import re
import time
import zipfile
from pathlib import Path

import numpy as np
import openpyxl
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import tank
from tank.rules import MAX_MAP_SIZE, RULES, Rules, ScenarioError, rules_table
from tank.scenario import BRICK, STONE
from tank.scenario_cli import main as cli
from tank.workbook import load_scenario, template_map, write_scenario, write_template

SCENARIO_DIR = Path(tank.__file__).parent / "scenarios"
SHIPPED = sorted(SCENARIO_DIR.glob("*.xlsx"))


def test_shipped_scenarios_load():
    names = {path.stem for path in SHIPPED}
    assert {"scoring", "battle"} <= names and len(names) >= 4
    for path in SHIPPED:
        scenario = load_scenario(path)
        assert scenario.spawns[0], path


def test_paper_scoring_scenario_matches_the_paper():
    scenario = load_scenario(SCENARIO_DIR / "scoring_paper.xlsx")
    assert len(scenario.spawns[0]) == 3 and not scenario.spawns[1]
    assert len(scenario.point_candidates) == 10
    assert scenario.rules.active_points == 3
    assert scenario.rules.max_steps == 500
    assert scenario.rules.reward_point == 2.0
    assert not scenario.rules.path_distance and not scenario.rules.observe_status


def test_shipped_scoring_scenario_is_the_paper_s_with_the_navigation_and_stall_rules():
    paper, scoring = (load_scenario(SCENARIO_DIR / f"{name}.xlsx") for name in ("scoring_paper", "scoring"))
    np.testing.assert_array_equal(scoring.terrain, paper.terrain)
    assert scoring.spawns == paper.spawns and scoring.point_candidates == paper.point_candidates
    assert scoring.rules == dataclasses.replace(paper.rules, path_distance=True, observe_status=True, observe_stall=True)


def test_paper_battle_scenario_has_two_teams_with_bases():
    scenario = load_scenario(SCENARIO_DIR / "battle.xlsx")
    assert [len(s) for s in scenario.spawns] == [3, 3]
    assert all(base is not None for base in scenario.bases)


def test_shipped_battle_scenario_is_the_paper_s_with_the_navigation_attack_and_line_rules():
    paper, battle = (load_scenario(SCENARIO_DIR / f"{name}.xlsx") for name in ("battle_paper", "battle"))
    np.testing.assert_array_equal(battle.terrain, paper.terrain)
    assert battle.spawns == paper.spawns and battle.bases == paper.bases
    assert battle.rules == dataclasses.replace(paper.rules, path_distance=True, observe_status=True, observe_lines=True,
                                               reward_base_distance=0.1, spawn_jitter=2)


def test_the_people_s_battle_is_battle_s_rules_on_a_longer_mirrored_map_with_sturdier_tanks():
    battle, people = (load_scenario(SCENARIO_DIR / f"{name}.xlsx") for name in ("battle", "people_battle"))
    assert people.rules == dataclasses.replace(battle.rules, max_steps=600)
    assert people.height > battle.height and [len(s) for s in people.spawns] == [3, 3]
    np.testing.assert_array_equal(people.terrain, people.terrain[::-1])  # mirrored top to bottom

    def upside_down(tiles):
        return sorted((people.height - 1 - r, c) for r, c in tiles)

    assert upside_down(people.spawns[1]) == sorted(people.spawns[0])
    assert upside_down([people.bases[1]]) == [people.bases[0]]
    for team in ("red", "blue"):
        tank, base = people.units[f"{team}_tank"], people.units[f"{team}_base"]
        assert (tank.hp, tank.fire_cooldown, base.hp) == (8.0, 8, 6.0)
        assert (tank.move_interval, tank.bullet_speed, tank.bullet_damage) == (1, 2, 1.0)  # as on battle


def test_shipped_workbooks_match_their_generator(tmp_path, monkeypatch):
    """The committed .xlsx files are what build_scenarios.py writes (so they can be rebuilt)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("build_scenarios", SCENARIO_DIR / "build_scenarios.py")
    builder = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(builder)
    assert set(builder.SCENARIOS) == {path.stem for path in SHIPPED}
    for name, spec in builder.SCENARIOS.items():
        rebuilt = tmp_path / f"{name}.xlsx"
        builder.write(rebuilt, *spec)
        a, b = load_scenario(rebuilt), load_scenario(SCENARIO_DIR / f"{name}.xlsx")
        assert np.array_equal(a.terrain, b.terrain) and a.spawns == b.spawns and a.bases == b.bases
        assert a.point_candidates == b.point_candidates and a.rules == b.rules and a.units == b.units


def test_tile_codes_are_read(tmp_path):
    grid = template_map(6, 7)
    grid[2][2], grid[2][3], grid[3][3], grid[1][4] = "w", " s ", "P", "RB"
    grid[4][2] = None
    path = tmp_path / "codes.xlsx"
    write_scenario(path, grid)
    scenario = load_scenario(path)
    assert scenario.terrain[2, 2] == BRICK and scenario.terrain[2, 3] == STONE and scenario.terrain[4, 2] == 0
    assert scenario.point_candidates == ((3, 3),)
    assert scenario.bases == ((1, 4), None)
    assert scenario.spawns == (((1, 1),), ((4, 5),))


def test_template_is_valid_and_cli_writes_it(tmp_path, capsys):
    path = tmp_path / "template.xlsx"
    assert cli(["template", str(path), "--height", "9", "--width", "11"]) == 0
    scenario = load_scenario(path)
    assert (scenario.height, scenario.width) == (9, 11)
    assert cli(["template", str(path)]) == 1  # refuses to overwrite
    assert cli(["validate", str(path)]) == 0
    assert "OK" in capsys.readouterr().out


def test_units_and_rules_sheets_are_data(tmp_path):
    path = tmp_path / "edit.xlsx"
    write_template(path)
    workbook = openpyxl.load_workbook(path)
    units = workbook["units"]
    units.append(["blue_tank", 7, 2, 3, 1, 2.5])
    rules = workbook["rules"]
    for row in rules.iter_rows(min_row=2):
        if row[0].value == "max_steps":
            row[1].value = 77
        if row[0].value == "friendly_fire":
            row[1].value = 1
    workbook.save(path)
    scenario = load_scenario(path)
    assert scenario.rules.max_steps == 77 and scenario.rules.friendly_fire is True
    assert scenario.tank_type(1).hp == 7 and scenario.tank_type(1).move_interval == 2
    assert scenario.tank_type(0).hp == 3  # red keeps the generic "tank" row


def _broken(tmp_path, edit) -> Path:
    """A template workbook changed by ``edit(workbook)``."""
    path = tmp_path / "broken.xlsx"
    write_template(path, 8, 8)
    workbook = openpyxl.load_workbook(path)
    edit(workbook)
    workbook.save(path)
    return path


def _set_all(sheet, **cells):
    """An edit that writes ``cells`` (e.g. ``C4="Q"``) into ``sheet``."""

    def edit(workbook):
        for cell, value in cells.items():
            workbook[sheet][cell] = value

    return edit


def _set(sheet, cell, value):
    return _set_all(sheet, **{cell: value})


def _set_rule(key, value):
    def edit(workbook):
        for row in workbook["rules"].iter_rows(min_row=2):
            if row[0].value == key:
                row[1].value = value

    return edit


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda wb: wb.remove(wb["units"]), r"missing sheet 'units'"),
        (lambda wb: wb.remove(wb["map"]), r"missing sheet 'map'"),
        (_set("map", "C4", "Q"), r"sheet 'map' cell C4: unknown tile code 'Q'"),
        (_set_all("map", C3="BB", E6="bb"), r"sheet 'map' cell E6: second blue base.*C3"),
        (_set("map", "B2", "."), r"sheet 'map'.*no red tank spawn"),
        (_set_all("map", G7=".", D4="BB"), r"sheet 'map' cell D4: blue base but no blue tank"),
        (_set("units", "B2", "lots"), r"sheet 'units' cell B2: tank hp must be a number, got 'lots'"),
        (_set("units", "B2", -1), r"sheet 'units' cell B2: tank hp must be at least"),
        (_set("units", "C2", 1.5), r"sheet 'units' cell C2: tank move_interval must be a whole number"),
        (_set("units", "A2", "plane"), r"sheet 'units' cell A2: unknown unit type 'plane'"),
        (_set("units", "B1", "health"), r"sheet 'units' row 1: missing column 'hp'"),
        (_set_rule("max_steps", "many"), r"sheet 'rules' cell B2: max_steps must be a number"),
        (_set_rule("friendly_fire", 2), r"sheet 'rules' cell B\d+: friendly_fire must be 0 or 1"),
        (_set_rule("active_points", 2), r"sheet 'rules' cell B\d+: active_points is 2 but the map has 0 point"),
        # a point on every candidate could never move away: a tank on it would score every step
        (lambda wb: (_set_all("map", C3="P", D3="p")(wb), _set_rule("active_points", 2)(wb)),
         r"sheet 'rules' cell B\d+: active_points is 2 but the map has 2 point candidates.*must be fewer"),
        (_set("units", "G1", "hp"), r"sheet 'units' cell G1: second column 'hp' \(the first is B1\)"),
        (_set("rules", "D1", "Value"), r"sheet 'rules' cell D1: second column 'value' \(the first is B1\)"),
        (_set("map", "C4", "=A1"), r"sheet 'map' cell C4: formula '=A1' has no saved value"),
        (_set("units", "E2", "=1+1"), r"sheet 'units' cell E2: formula '=1\+1' has no saved value"),
        (_set("rules", "A5", "gravity"), r"sheet 'rules' cell A5: unknown rule 'gravity'"),
    ],
)
def test_malformed_workbook_names_sheet_and_cell(tmp_path, edit, message):
    path = _broken(tmp_path, edit)
    with pytest.raises(ScenarioError, match=message):
        load_scenario(path)
    assert cli(["validate", str(path)]) == 1


def test_formatted_empty_cells_do_not_grow_the_map(tmp_path):
    from openpyxl.styles import PatternFill

    def format_far_cells(workbook):
        workbook["map"]["AD60"].fill = PatternFill("solid", fgColor="FFFF00")
        workbook["map"]["J9"] = "   "  # only spaces: blank
        workbook["map"]["K3"].number_format = "0.00"

    workbook_path = _broken(tmp_path, format_far_cells)
    assert openpyxl.load_workbook(workbook_path)["map"].max_row == 60  # what openpyxl calls the used range
    scenario = load_scenario(workbook_path)
    assert (scenario.height, scenario.width) == (8, 8)
    assert scenario.spawns == (((1, 1),), ((6, 6),))


def _battle_with(tmp_path, sheet: str, cell: str, value=None, bold: bool = False) -> Path:
    """The shipped battle map with ``value`` (or only a bold font) in ``cell`` of ``sheet``."""
    from openpyxl.styles import Font

    workbook = openpyxl.load_workbook(SCENARIO_DIR / "battle.xlsx")
    if bold:
        workbook[sheet][cell].font = Font(bold=True)
    else:
        workbook[sheet][cell] = value
    path = tmp_path / "far.xlsx"
    workbook.save(path)
    return path


@pytest.mark.parametrize("sheet", ["map", "units", "rules"])
def test_a_far_cell_is_refused_in_a_moment_naming_it(tmp_path, sheet):
    # XFD1048576, the last cell of a sheet: the reader never walks the used range up to it
    for cell in ("XFD1048576", "A1048576", "XFD1"):
        path = _battle_with(tmp_path, sheet, cell, "S")
        start = time.perf_counter()
        with pytest.raises(ScenarioError, match=rf"sheet '{sheet}' cell {cell}: 'S' is outside .*A1:GR200"):
            load_scenario(path)
        assert time.perf_counter() - start < 1.0, cell


@pytest.mark.parametrize("sheet", ["map", "units", "rules"])
def test_a_far_formatted_cell_is_no_value(tmp_path, sheet):
    path = _battle_with(tmp_path, sheet, "XFD1048576", bold=True)
    start = time.perf_counter()
    scenario = load_scenario(path)
    assert time.perf_counter() - start < 1.0
    shipped = load_scenario(SCENARIO_DIR / "battle.xlsx")
    assert np.array_equal(scenario.terrain, shipped.terrain) and scenario.rules == shipped.rules


def test_the_map_reaches_the_largest_size_and_no_further(tmp_path):
    assert MAX_MAP_SIZE == 200  # GR is column 200
    for cell, shape, tile in (("GR1", (21, 200), (0, 199)), ("A200", (200, 21), (199, 0))):
        scenario = load_scenario(_battle_with(tmp_path, "map", cell, "S"))  # the 21x21 map, one stone further
        assert scenario.terrain.shape == shape and scenario.terrain[tile] == STONE
    for cell in ("GS1", "A201"):
        with pytest.raises(ScenarioError, match=rf"sheet 'map' cell {cell}: 'S' is outside the largest map, 200x200"):
            load_scenario(_battle_with(tmp_path, "map", cell, "S"))


def test_a_formula_s_saved_value_is_read(tmp_path):
    path = _broken(tmp_path, _set("units", "E2", "=1+2"))  # the tank's bullet_speed
    # what a spreadsheet program saves: the formula and its result (openpyxl writes no result)
    with zipfile.ZipFile(path) as archive:
        parts = {name: archive.read(name) for name in archive.namelist()}
    units = "xl/worksheets/sheet2.xml"
    parts[units], found = re.subn(rb'(<c r="E2"><f>1\+2</f>)<v\s*/>', rb"\1<v>3</v>", parts[units])
    assert found == 1
    with zipfile.ZipFile(path, "w") as archive:
        for name, data in parts.items():
            archive.writestr(name, data)
    assert load_scenario(path).tank_type(0).bullet_speed == 3


def test_map_too_small(tmp_path):
    path = tmp_path / "small.xlsx"
    write_scenario(path, [["R", ".", "."], [".", ".", "."], [".", ".", "B"]])
    with pytest.raises(ScenarioError, match=r"sheet 'map'.*3x3 tiles, the minimum is 5x5"):
        load_scenario(path)


def test_not_a_workbook(tmp_path):
    path = tmp_path / "junk.xlsx"
    path.write_text("not a spreadsheet")
    with pytest.raises(ScenarioError, match="not a readable .xlsx"):
        load_scenario(path)
    with pytest.raises(ScenarioError, match="no such scenario file"):
        load_scenario(tmp_path / "missing.xlsx")


@settings(max_examples=25, deadline=None)
@given(
    height=st.integers(5, 9),
    width=st.integers(5, 9),
    data=st.data(),
)
def test_map_round_trip(tmp_path_factory, height, width, data):
    """Any valid grid written to a workbook loads back as the same terrain, spawns, bases and points."""
    codes = data.draw(st.lists(st.sampled_from([".", "W", "S", "P", "B", "w", " s", None]),
                               min_size=height * width, max_size=height * width))
    grid = [codes[r * width:(r + 1) * width] for r in range(height)]
    grid[0][0] = "R"
    grid[-1][-1] = "."  # the used range ends at the last non-blank row and column
    path = tmp_path_factory.mktemp("round_trip") / "map.xlsx"
    write_scenario(path, grid)
    scenario = load_scenario(path)
    code = [[(c or ".").strip().upper() for c in row] for row in grid]
    assert (scenario.height, scenario.width) == (height, width)
    assert np.array_equal(scenario.terrain == BRICK, np.array(code) == "W")
    assert np.array_equal(scenario.terrain == STONE, np.array(code) == "S")
    assert scenario.spawns[0] == ((0, 0),)
    assert scenario.spawns[1] == tuple((r, c) for r in range(height) for c in range(width) if code[r][c] == "B")
    assert scenario.point_candidates == tuple((r, c) for r in range(height) for c in range(width) if code[r][c] == "P")


# ---------------------------------------------------------------- each rule written once
def test_every_rule_is_one_field_of_rules_with_its_default():
    assert list(RULES) == [f.name for f in dataclasses.fields(Rules)]
    defaults = Rules()
    for key, rule in RULES.items():
        assert getattr(defaults, key) == rule.default and type(getattr(defaults, key)) is rule.type, key
        assert rule.description, key
        assert rule.type is bool or (rule.minimum is not None and rule.maximum is not None), f"{key} has no bounds"


def test_the_template_lists_every_rule_with_its_default_and_description(tmp_path):
    write_template(tmp_path / "t.xlsx")
    rows = list(openpyxl.load_workbook(tmp_path / "t.xlsx")["rules"].iter_rows(min_row=2, values_only=True))
    assert [row[0] for row in rows] == list(RULES)
    for key, value, description in rows:
        rule = RULES[key]
        assert value == (int(rule.default) if rule.type is bool else rule.default) and description == rule.description
    assert load_scenario(tmp_path / "t.xlsx").rules == Rules()


def test_the_docs_rules_table_is_the_generated_one():
    docs = Path(__file__).resolve().parents[2] / "docs" / "tank.md"
    if not docs.is_file():
        pytest.skip("docs/tank.md is not beside this tank package (installed alone)")
    assert rules_table() in docs.read_text(), "docs/tank.md's rules table is stale: paste `python -m tank.scenario_cli rules`"


def test_the_cli_prints_the_rules_table(capsys):
    assert cli(["rules"]) == 0
    assert capsys.readouterr().out == rules_table()
