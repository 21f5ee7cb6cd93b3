"""Helpers shared by the tank tests: build a game from a text map."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np
import pytest

from tank.game import Game
from tank.rules import DEFAULT_UNITS, UnitType
from tank.workbook import load_scenario, write_scenario

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
# a game in a window is recorded by default (tank.play): the tests' games go to a folder of their own
os.environ["TANK_GAMES_DIR"] = tempfile.mkdtemp(prefix="tank-test-games-")

# text map characters -> workbook codes ('r' / 'b' are bases)
_CODES = {"r": "RB", "b": "BB"}


def scenario_from_text(tmp_path: Path, text: str, rules: dict | None = None, **units: dict):
    """Write and load a scenario whose map is ``text`` (one line per row); ``units`` override
    attributes of unit rows, e.g. ``tank={"hp": 5}``."""
    grid = [[_CODES.get(ch, ch) for ch in line] for line in text.strip("\n").splitlines()]
    unit_types = dict(DEFAULT_UNITS)
    for name, changes in units.items():
        base = unit_types.get(name) or DEFAULT_UNITS[name.split("_")[-1]]
        unit_types[name] = UnitType(**{**base.__dict__, "name": name, **changes})
    path = tmp_path / f"scenario_{abs(hash((text, str(rules), str(units))))}.xlsx"
    write_scenario(path, grid, units=unit_types, rules=rules)
    return load_scenario(path)


@pytest.fixture
def make_scenario(tmp_path):
    """``make_scenario(text, rules=None, **units)`` -> a loaded Scenario on that map."""
    return lambda text, rules=None, **units: scenario_from_text(tmp_path, text, rules, **units)


@pytest.fixture
def make_game(tmp_path):
    """``make_game(text, rules=None, **units)`` -> a reset Game on that map."""

    def make(text: str, rules: dict | None = None, seed: int = 0, **units) -> Game:
        game = Game(scenario_from_text(tmp_path, text, rules, **units))
        game.reset(np.random.default_rng(seed))
        return game

    return make
