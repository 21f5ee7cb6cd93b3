"""The game's padded occupancy layers as each team sees them (``Game.views``), kept in step with the game.

``Game.views`` is float32 (2, N_LAYERS, height + 2 PAD, width + 2 PAD): ``views[t]`` holds the layers
(:data:`IMAGE_CHANNELS`) as team ``t`` sees them, friendly channels first, so no observation reorders
channels. The border of :data:`PAD` tiles, half the observation window, counts as stone, so that the
window centred on any tile is a plain slice; the observations (``tank.observation``) read them.
"""

from __future__ import annotations

import numpy as np

from .scenario import BRICK, STONE, Scenario

IMAGE_CHANNELS = ("stone", "brick", "friendly_units", "enemy_units", "friendly_bullets", "enemy_bullets")
N_LAYERS = len(IMAGE_CHANNELS)
# the layers of IMAGE_CHANNELS: the unit and bullet layers of team t are + 0 in its own view, + 1 in the other's
STONE_LAYER, BRICK_LAYER, UNIT_LAYER, BULLET_LAYER = 0, 1, 2, 4
WINDOW = 25  # tiles per side of an observation's image, centred on the tank
PAD = WINDOW // 2  # the views' border: the window centred on a tile of the map's edge stays inside them


class ViewUpkeep:
    """Keeps ``Game.views`` in step with the game: the game says what moved or fell, this writes it.

    The views array is the game's, passed to every call: an object that kept it, or a flat view of it,
    would be copied (``copy.deepcopy``, pickle) as an array of its own and drift apart from the game's.
    Flat views are made where they are written (``views.ravel()``, not ``reshape(-1)``: on a C-contiguous
    array both return a view, and ravel is about four times cheaper, which counts in code that runs every
    step); a cell is written as one int index of the flat array.
    """

    def __init__(self, scenario: Scenario):
        self.scenario, self.pad = scenario, PAD
        self.padded_width = scenario.width + 2 * PAD
        size = (scenario.height + 2 * PAD) * self.padded_width  # cells per layer
        # flat offsets of team t's (unit or bullet) layer in (red view, blue view) of views.ravel()
        self.unit_offsets = [((UNIT_LAYER + t) * size, (N_LAYERS + UNIT_LAYER + 1 - t) * size) for t in (0, 1)]
        self.bullet_offsets = [((BULLET_LAYER + t) * size, (N_LAYERS + BULLET_LAYER + 1 - t) * size) for t in (0, 1)]
        self._start = self._start_views()  # the views at every episode's start, built once
        self.bullet_cells: list[tuple[int, int]] = []  # the flat cells the bullets were drawn on

    def _start_views(self) -> np.ndarray:
        sc, p = self.scenario, self.pad
        views = np.zeros((2, N_LAYERS, sc.height + 2 * p, sc.width + 2 * p), dtype=np.float32)
        views[:, STONE_LAYER] = 1.0  # off the map counts as stone
        views[:, STONE_LAYER, p:-p, p:-p] = sc.terrain == STONE
        views[:, BRICK_LAYER, p:-p, p:-p] = sc.terrain == BRICK
        for team in (0, 1):
            for r, c in sc.spawns[team]:
                self._mark_unit(views, team, r, c, 1.0)
        for team, where in enumerate(sc.bases):
            if where is not None:
                self._mark_unit(views, team, where[0], where[1], 1.0)
        return views

    def reset(self) -> np.ndarray:
        """A new views array: the map, the tanks at their spawns and the bases, no bullets."""
        self.bullet_cells = []
        return self._start.copy()

    def _mark_unit(self, views: np.ndarray, team: int, row: int, col: int, value: float) -> None:
        p = self.pad
        views[0, UNIT_LAYER + team, row + p, col + p] = value
        views[1, UNIT_LAYER + 1 - team, row + p, col + p] = value

    def move_unit(self, views: np.ndarray, team: int, row: int, col: int, new_row: int, new_col: int) -> None:
        """``team``'s tank moved from tile (row, col) to (new_row, new_col): its mark in both views."""
        flat, width, p = views.ravel(), self.padded_width, self.pad
        red, blue = self.unit_offsets[team]
        old, new = (row + p) * width + col + p, (new_row + p) * width + new_col + p
        flat[red + old] = flat[blue + old] = 0.0
        flat[red + new] = flat[blue + new] = 1.0

    def place_unit(self, views: np.ndarray, team: int, row: int, col: int) -> None:
        """``team``'s destroyed tank returned on tile (row, col) (rule ``respawn_delay``)."""
        self._mark_unit(views, team, row, col, 1.0)

    def clear_unit(self, views: np.ndarray, team: int, row: int, col: int) -> None:
        """``team``'s tank or base on tile (row, col) was destroyed."""
        self._mark_unit(views, team, row, col, 0.0)

    def clear_brick(self, views: np.ndarray, row: int, col: int) -> None:
        """The brick on tile (row, col) was shot away."""
        views[:, BRICK_LAYER, row + self.pad, col + self.pad] = 0.0

    def draw_bullets(self, views: np.ndarray, bullets: list) -> None:
        """The bullet layers redrawn: the last cells cleared, the tile of every bullet of ``bullets``
        (``Game.bullets``: each with its team, row and col) marked."""
        flat, p, width, offsets = views.ravel(), self.pad, self.padded_width, self.bullet_offsets
        for red_cell, blue_cell in self.bullet_cells:
            flat[red_cell] = flat[blue_cell] = 0.0
        cells = []
        for b in bullets:
            red, blue = offsets[b.team]
            cell = (b.row + p) * width + b.col + p
            flat[red + cell] = flat[blue + cell] = 1.0
            cells.append((red + cell, blue + cell))
        self.bullet_cells = cells
