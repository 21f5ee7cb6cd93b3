"""benchmark/edited_maps.py: the committed edited workbooks are what the script writes."""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np
import pytest

from tank.env import shipped_scenario
from tank.workbook import load_scenario

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "benchmark" / "scenarios"


@pytest.fixture(scope="module")
def written(tmp_path_factory) -> Path:
    """The script's output in a folder of its own."""
    out = tmp_path_factory.mktemp("edited")
    sys.path.insert(0, str(ROOT / "benchmark"))
    try:
        import edited_maps

        edited_maps.main(["--out", str(out)])
        names = sorted(edited_maps.EDITS)
    finally:
        sys.path.remove(str(ROOT / "benchmark"))
        sys.modules.pop("edited_maps", None)
    assert sorted(path.name for path in out.iterdir()) == names
    assert names == sorted(path.name for path in SCENARIOS.glob("*.xlsx"))  # none committed by hand
    return out


def assert_same_scenario(a, b) -> None:
    assert a.name == b.name
    np.testing.assert_array_equal(a.terrain, b.terrain)
    assert (a.spawns, a.bases, a.point_candidates) == (b.spawns, b.bases, b.point_candidates)
    assert a.units == b.units
    assert a.rules == b.rules


@pytest.mark.parametrize("name", sorted(path.name for path in SCENARIOS.glob("*.xlsx")))
def test_the_committed_workbook_is_the_scripts_output(written, name):
    assert_same_scenario(load_scenario(SCENARIOS / name), load_scenario(written / name))


def test_the_open_maps_differ_from_the_shipped_map_only_where_edited(written):
    shipped = load_scenario(shipped_scenario("people_battle.xlsx"))
    opened = load_scenario(written / "people_battle_open.xlsx")
    stronger = load_scenario(written / "people_battle_open_base10.xlsx")
    changed = np.argwhere(shipped.terrain != opened.terrain)
    assert sorted(map(tuple, changed.tolist())) == [(0, 8), (30, 8)]
    assert opened.terrain[0, 8] == opened.terrain[0, 0]  # floor, like the open corner
    np.testing.assert_array_equal(stronger.terrain, opened.terrain)
    assert opened.units == shipped.units
    for side in ("red", "blue"):
        assert stronger.units[f"{side}_base"].hp == 10
        assert stronger.units[f"{side}_tank"] == shipped.units[f"{side}_tank"]
    assert stronger.rules == shipped.rules


def test_the_respawn_map_is_the_shipped_map_with_returns(written):
    shipped = load_scenario(shipped_scenario("people_battle.xlsx"))
    respawn = load_scenario(written / "people_battle_respawn.xlsx")
    np.testing.assert_array_equal(respawn.terrain, shipped.terrain)
    assert (respawn.spawns, respawn.bases, respawn.units) == (shipped.spawns, shipped.bases, shipped.units)
    assert shipped.rules.respawn_delay == 0
    assert respawn.rules == dataclasses.replace(shipped.rules, respawn_delay=20)


def test_the_guard_map_is_the_respawn_map_with_a_reward_for_the_own_base(written):
    respawn = load_scenario(written / "people_battle_respawn.xlsx")
    guard = load_scenario(written / "people_battle_respawn_guard.xlsx")
    np.testing.assert_array_equal(guard.terrain, respawn.terrain)
    assert (guard.spawns, guard.bases, guard.units) == (respawn.spawns, respawn.bases, respawn.units)
    assert respawn.rules.reward_base_damage_taken == 0.0
    assert guard.rules == dataclasses.replace(respawn.rules, reward_base_damage_taken=-1.0)
