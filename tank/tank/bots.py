"""Scripted bots that drive tanks not controlled from outside (and "bot" players in the play tool).

* ``easy``: wanders (keeps a random direction for a while, picks a new one when blocked)
  and fires, half of the time, when an enemy is straight ahead with no wall between.
* ``hard``: fires whenever an enemy is in line with no wall between (turning to it);
  otherwise heads for the nearest enemy tank or base, shooting bricks out of its way.
"""

from __future__ import annotations

import numpy as np

from .game import COL_STEP, DOWN, LEFT, RIGHT, ROW_STEP, UP, Game, Tank, checked_seed
from .scenario import BRICK

DIFFICULTIES = ("easy", "hard")
# joystick action [move_x, move_y] for each facing; move_y > 0 is up
_STICK = {UP: (0.0, 1.0), RIGHT: (1.0, 0.0), DOWN: (0.0, -1.0), LEFT: (-1.0, 0.0)}
_IDLE = (0.0, 0.0, 0.0)


class ScriptedBot:
    """A rule-based tank driver: ``bot.act(game, tank_index)`` -> float32 (3,) action."""

    def __init__(self, difficulty: str = "easy", seed: int | None = None):
        if difficulty not in DIFFICULTIES:
            raise ValueError(f"unknown bot difficulty {difficulty!r} (known: {', '.join(DIFFICULTIES)})")
        self.difficulty = difficulty
        self.rng = np.random.default_rng(checked_seed(seed, "ScriptedBot(seed=...)"))
        self._heading: dict[int, int] = {}

    def act(self, game: Game, tank_index: int) -> np.ndarray:
        """The action of tank ``tank_index`` (indexes ``game.tanks``) this step."""
        return np.array(self.command(game, tank_index), dtype=np.float32)

    def command(self, game: Game, tank_index: int) -> tuple[float, float, float]:
        """:meth:`act` as a python tuple (what the env hands to :meth:`Game.step` without numpy)."""
        return self.commands(game, [tank_index])[0]

    def commands(self, game: Game, indices: list[int]) -> list[tuple[float, float, float]]:
        """:meth:`command` of each tank of ``indices``, in that order (the order of the random draws): the
        enemy tiles are listed once per team, not once per tank."""
        enemies_of: dict[int, list[tuple[int, int]]] = {}  # team -> tiles of its live enemies
        out = []
        for index in indices:
            tank = game.tanks[index]
            if not tank.alive:
                out.append(_IDLE)
                continue
            enemies = enemies_of.get(tank.team)
            if enemies is None:
                enemies = enemies_of[tank.team] = _enemies(game, tank.team)
            if self.difficulty == "easy":
                direction, shoot = self._wander(game, tank, enemies)
            else:
                direction, shoot = self._hunt(game, tank, enemies)
            x, y = _STICK[direction]
            out.append((x, y, 1.0 if shoot else -1.0))
        return out

    def _wander(self, game: Game, tank: Tank, enemies: list[tuple[int, int]]) -> tuple[int, bool]:
        heading = self._heading.get(tank.index, tank.facing)
        if not _free(game, tank, heading) or self.rng.random() < 0.1:
            heading = int(self.rng.integers(4))
        self._heading[tank.index] = heading
        # the shot leaves after the turn to heading
        sighted = _enemy_in_line(game, tank, enemies) == heading
        return heading, sighted and self.rng.random() < 0.5

    def _hunt(self, game: Game, tank: Tank, enemies: list[tuple[int, int]]) -> tuple[int, bool]:
        line = _enemy_in_line(game, tank, enemies)
        if line is not None:
            return line, True
        target = _nearest(tank, enemies)
        if target is None:
            return int(self.rng.integers(4)), False
        dr, dc = target[0] - tank.row, target[1] - tank.col
        vertical = (abs(dr), DOWN if dr > 0 else UP)
        horizontal = (abs(dc), RIGHT if dc > 0 else LEFT)
        # the longer axis first (the vertical one on a tie)
        by_distance = (vertical, horizontal) if vertical[0] >= horizontal[0] else (horizontal, vertical)
        preferred = [direction for delta, direction in by_distance if delta]
        for direction in preferred:
            ahead = _ahead(game, tank, direction)
            if ahead == BRICK:
                return direction, True  # shoot the brick out of the way
            if _free(game, tank, direction):
                return direction, False
        return int(self.rng.integers(4)), self.rng.random() < 0.2


def _ahead(game: Game, tank: Tank, direction: int) -> int | None:
    """Terrain code of the next tile in ``direction``, None off the map."""
    r, c = tank.row + ROW_STEP[direction], tank.col + COL_STEP[direction]
    if 0 <= r < game.height and 0 <= c < game.width:
        return game.terrain_rows[r][c]
    return None


def _free(game: Game, tank: Tank, direction: int) -> bool:
    return bool(game.free_directions(tank)[direction])


def _enemies(game: Game, team: int) -> list[tuple[int, int]]:
    """Tiles of ``team``'s live enemy tanks, then of its live enemy base."""
    enemies = [(other.row, other.col) for other in game.live_tanks if other.team != team]
    enemies += [(base.row, base.col) for base in game.bases if base.alive and base.team != team]
    return enemies


def _nearest(tank: Tank, tiles: list[tuple[int, int]]) -> tuple[int, int] | None:
    """The first of ``tiles`` at the smallest Manhattan distance from ``tank``, None if there are none."""
    row, col = tank.row, tank.col
    nearest, nearest_distance = None, None
    for tile in tiles:  # a loop, not min(key=...): one call fewer per tile
        distance = abs(tile[0] - row) + abs(tile[1] - col)
        if nearest_distance is None or distance < nearest_distance:
            nearest, nearest_distance = tile, distance
    return nearest


def _enemy_in_line(game: Game, tank: Tank, enemies: list[tuple[int, int]]) -> int | None:
    """Direction of the first of ``enemies`` on a :meth:`Game.clear_line` from ``tank``, or None."""
    row, col = tank.row, tank.col
    for r, c in enemies:
        if r == row or c == col:  # clear_line's own first test, without the call for the many that fail it
            direction = game.clear_line(tank, r, c)
            if direction is not None:
                return direction
    return None
