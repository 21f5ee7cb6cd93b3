"""Per-tank observations and the global state.

An observation is one flat float32 vector ``[unit features..., image...]``:

* unit features: fixed slots of :data:`SLOT_WIDTH` numbers each (:data:`FEATURE_NAMES`), in
  the order friendly base, own tank, the other friendly tanks, enemy base, enemy tanks,
  active scoring points, nearest first (see :class:`ObservationLayout` for which slots a
  scenario has). Absent or destroyed units are all zeros. Positions are divided by (height - 1) or
  (width - 1); relative positions are unit minus own tank.
* image: 6 binary channels x 25 x 25 tiles centred on the tank, channel-major
  (:data:`IMAGE_CHANNELS`); tiles off the map count as stone.

``ObservationLayout.split`` turns a (batch of) observation(s) back into features and image.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .scenario import BRICK, STALL_STEPS, STONE, Scenario

if TYPE_CHECKING:  # game.py imports this module (ViewUpkeep)
    from .game import Bullet, Game

FEATURE_NAMES = (
    "alive", "hp", "row", "col", "rel_row", "rel_col",
    "face_up", "face_right", "face_down", "face_left", "cooldown",
)
SLOT_WIDTH = len(FEATURE_NAMES)
STATUS_NAMES = (  # the own-status slot (rule observe_status; stalled: observe_stall; enemy_line_*: observe_lines),
    # padded with zeros
    "blocked_up", "blocked_right", "blocked_down", "blocked_left", "time_left", "stalled",
    "enemy_line_up", "enemy_line_right", "enemy_line_down", "enemy_line_left",
)
STATUS_WIDTH = len(STATUS_NAMES)
IMAGE_CHANNELS = ("stone", "brick", "friendly_units", "enemy_units", "friendly_bullets", "enemy_bullets")
WINDOW = 25
_ZERO_SLOT = (0.0,) * SLOT_WIDTH
_ROWS_CACHE_SIZE = 4096  # slot-row arrays kept per builder, one per (observers, point orders)
_ONE_HOT = ((1.0, 0.0, 0.0, 0.0), (0.0, 1.0, 0.0, 0.0), (0.0, 0.0, 1.0, 0.0), (0.0, 0.0, 0.0, 1.0))  # per facing
# channels of Game.views[team] (IMAGE_CHANNELS): stone, brick, friendly units, enemy units, friendly bullets,
# enemy bullets; the unit and bullet layers of team t are + 0 in its own view, + 1 in the other team's
STONE_LAYER, BRICK_LAYER, UNIT_LAYER, BULLET_LAYER = 0, 1, 2, 4
N_LAYERS = len(IMAGE_CHANNELS)


class ViewUpkeep:
    """Keeps ``Game.views`` in step with the game: the game says what moved or fell, this writes it.

    ``Game.views`` is float32 (2, N_LAYERS, height + 2 pad, width + 2 pad): ``views[t]`` the layers
    as team ``t`` sees them (friendly channels first, so no observation reorders channels), padded by
    ``pad`` (half the observation window) so that a window centred on any tile is a plain slice.

    The views array is the game's, passed to every call: an object that kept it, or a flat view of it,
    would be copied (``copy.deepcopy``, pickle) as an array of its own and drift apart from the game's.
    Flat views are made where they are written (``views.ravel()``, not ``reshape(-1)``: on a C-contiguous
    array both return a view, and ravel is about four times cheaper, which counts in code that runs every
    step); a cell is written as one int index of the flat array.
    """

    def __init__(self, scenario: Scenario, pad: int):
        self.scenario, self.pad = scenario, pad
        self.padded_width = scenario.width + 2 * pad
        size = (scenario.height + 2 * pad) * self.padded_width  # cells per layer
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

    def clear_unit(self, views: np.ndarray, team: int, row: int, col: int) -> None:
        """``team``'s tank or base on tile (row, col) was destroyed."""
        self._mark_unit(views, team, row, col, 0.0)

    def clear_brick(self, views: np.ndarray, row: int, col: int) -> None:
        """The brick on tile (row, col) was shot away."""
        views[:, BRICK_LAYER, row + self.pad, col + self.pad] = 0.0

    def draw_bullets(self, views: np.ndarray, bullets: list[Bullet]) -> None:
        """The bullet layers redrawn: the last cells cleared, every live bullet's tile marked."""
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


@dataclass(frozen=True)
class ObservationLayout:
    """Where things are in an observation vector of one scenario."""

    slots: tuple[tuple[str, int], ...]  # (slot kind, number of slots) in order
    image_shape: tuple[int, int, int] = (len(IMAGE_CHANNELS), WINDOW, WINDOW)

    @property
    def n_slots(self) -> int:
        return sum(count for _, count in self.slots)

    @property
    def n_features(self) -> int:
        """Length of the unit-feature part (it starts at index 0)."""
        return self.n_slots * SLOT_WIDTH

    @property
    def image_offset(self) -> int:
        """Index where the flattened image starts."""
        return self.n_features

    @property
    def size(self) -> int:
        return self.n_features + int(np.prod(self.image_shape))

    def slot_offset(self, kind: str) -> int:
        """Index of the first feature of the first slot of ``kind`` (e.g. "enemy_tanks")."""
        offset = 0
        for name, count in self.slots:
            if name == kind:
                return offset
            offset += count * SLOT_WIDTH
        raise KeyError(f"no slot kind {kind!r} in this layout (have {[name for name, _ in self.slots]})")

    def split(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(features (..., n_slots, SLOT_WIDTH), image (..., 6, 25, 25)) views of ``obs`` (..., size)."""
        obs = np.asarray(obs)
        lead = obs.shape[:-1]
        features = obs[..., : self.n_features].reshape(*lead, self.n_slots, SLOT_WIDTH)
        image = obs[..., self.n_features :].reshape(*lead, *self.image_shape)
        return features, image


def observation_layout(scenario: Scenario) -> ObservationLayout:
    """The observation layout of ``scenario``.

    Tank slots: every team gets max(team sizes) slots, so red and blue observations have
    the same size; enemy slots exist only when both teams have tanks. Base slots (friendly
    and enemy) exist when the map has any base. Point slots: ``active_points``. With the rule
    ``observe_status`` one last slot holds the observer's own status (:data:`STATUS_NAMES`).
    """
    team_size = max(len(s) for s in scenario.spawns)
    has_bases = any(b is not None for b in scenario.bases)
    two_teams = all(scenario.spawns)
    slots = [
        ("friendly_base", int(has_bases)),
        ("friendly_tanks", team_size),
        ("enemy_base", int(has_bases and two_teams)),
        ("enemy_tanks", team_size if two_teams else 0),
        ("points", scenario.rules.active_points),
        ("status", int(scenario.rules.observe_status)),
    ]
    return ObservationLayout(tuple((name, count) for name, count in slots if count))


class ObservationBuilder:
    """Builds observations and states of a :class:`Game` with few numpy operations per step.

    Each step, one table of absolute unit features is filled (rows: tanks, bases, points,
    one zero row); an observation gathers its slots from that table by a fixed index
    array per tank, subtracts its own position, and slices its image from the game's
    padded layers.
    """

    def __init__(self, scenario: Scenario):
        self.layout = observation_layout(scenario)
        self.scenario = scenario
        self.n_tanks = sum(len(s) for s in scenario.spawns)
        self.n_points = scenario.rules.active_points
        self._base_row = self.n_tanks  # rows n_tanks, n_tanks+1: base of team 0, 1
        self._point_row = self.n_tanks + 2
        self._zero_row = self._point_row + self.n_points
        self._table = np.zeros((self._zero_row + 1, SLOT_WIDTH), dtype=np.float32)
        self._slot_rows = np.stack([self._slot_rows_of(i) for i in range(self.n_tanks)])
        self._n_tank_values = self.n_tanks * SLOT_WIDTH  # table rows 0 .. n_tanks - 1, flattened
        self._inv_row = 1.0 / max(scenario.height - 1, 1)
        self._inv_col = 1.0 / max(scenario.width - 1, 1)
        # per observer list: (table rows of its slots, whether any slot is always empty)
        self._rows_cache: dict[tuple[int, ...], tuple[np.ndarray, bool]] = {}
        # layout numbers as plain attributes: observe() runs every step
        self._n_slots, self._n_features = self.layout.n_slots, self.layout.n_features
        self._size, self._image_shape = self.layout.size, self.layout.image_shape
        self._own_slot = self.layout.slot_offset("friendly_tanks") // SLOT_WIDTH
        self._first_point_slot = self.layout.slot_offset("points") // SLOT_WIDTH if self.n_points else None
        self._status_offset = self.layout.slot_offset("status") if scenario.rules.observe_status else None
        self._observe_stall = scenario.rules.observe_stall
        self._observe_lines = scenario.rules.observe_lines
        self._n_unit_slots = self._n_slots - (self._status_offset is not None)
        self._ordered_points: list[tuple[int, int]] | None = None  # the points _order_at was made for
        self._order_at: dict[tuple[int, int], tuple[int, ...]] = {}  # observer's tile -> point order
        self._point_tables: list[list[list[int]]] = []  # game.point_distance_table of each ordered point
        self._points: tuple[tuple[int, int], ...] | None = None  # the points the table holds
        self._base_hp: list[float] | None = None  # the base HPs the table holds
        self.state_size = self._zero_row * SLOT_WIDTH + N_LAYERS * scenario.height * scenario.width

    def _slot_rows_of(self, index: int) -> np.ndarray:
        """Table rows that fill the slots of tank ``index``'s observation, in slot order."""
        spawns = self.scenario.spawns
        team = 0 if index < len(spawns[0]) else 1
        team_rows = [list(range(len(spawns[0]))), list(range(len(spawns[0]), self.n_tanks))]
        rows: list[int] = []
        for kind, count in self.layout.slots:
            if kind == "friendly_base":
                rows.append(self._base_row + team)
            elif kind == "enemy_base":
                rows.append(self._base_row + 1 - team)
            elif kind == "friendly_tanks":
                own = [index] + [i for i in team_rows[team] if i != index]
                rows += own + [self._zero_row] * (count - len(own))
            elif kind == "enemy_tanks":
                enemy = team_rows[1 - team]
                rows += enemy + [self._zero_row] * (count - len(enemy))
            elif kind == "points":
                rows += range(self._point_row, self._point_row + count)
            elif kind == "status":  # filled per observer in observe()
                rows.append(self._zero_row)
        return np.array(rows, dtype=np.intp)

    def _fill_table(self, game: Game) -> None:
        inv_row, inv_col = self._inv_row, self._inv_col
        table = self._table
        alive = True  # every tank and base (points always are)
        # one conversion from a flat python list is cheaper than a numpy operation per column
        values: list[float] = []
        for t in game.tanks:
            if t.alive:
                values += (1.0, t.hp / t.max_hp, t.row * inv_row, t.col * inv_col, 0.0, 0.0, *_ONE_HOT[t.facing],
                           t.cooldown / t.unit.fire_cooldown)
            else:
                values += _ZERO_SLOT
                alive = False
        # the tank rows lead the table: fill them through a flat view made here (a stored view
        # would not survive a copy; ravel() is the cheapest way to make one)
        table.ravel()[: self._n_tank_values] = values
        if game.bases:
            base_hp = [base.hp for base in game.bases]  # bases never move: their rows change with HP only
            if base_hp != self._base_hp:
                self._base_hp = base_hp
                bases = [_ZERO_SLOT, _ZERO_SLOT]
                for base in game.bases:
                    if base.alive:
                        hp = base.hp / base.max_hp
                        bases[base.team] = (1.0, hp, base.row * inv_row, base.col * inv_col) + _ZERO_SLOT[4:]
                table[self._base_row : self._base_row + 2] = bases
            alive = alive and all(base_hp)  # a base is destroyed at 0 HP
        points = tuple(game.points)
        if points and points != self._points:  # points move only when collected
            self._points = points
            table[self._point_row : self._zero_row] = [
                (1.0, 0.0, r * inv_row, c * inv_col) + _ZERO_SLOT[4:] for r, c in points
            ]
        self._units_alive = alive  # then no slot needs zeroing for the dead

    def observe(self, game: Game, indices: list[int]) -> np.ndarray:
        """Observations of tanks ``indices``: float32 (len(indices), layout.size), a fresh array."""
        self._fill_table(game)
        key = tuple(indices)
        orders = None
        if self._first_point_slot is not None:
            orders = self._point_orders(game, indices)
            key = (key, orders)
        cached = self._rows_cache.get(key)
        if cached is None:
            rows = self._slot_rows[list(indices)]
            if orders is not None:
                point_slots = slice(self._first_point_slot, self._first_point_slot + self.n_points)
                rows[:, point_slots] = self._point_row + np.array(orders, dtype=np.intp)
            if len(self._rows_cache) >= _ROWS_CACHE_SIZE:  # many points: many orders
                self._rows_cache.clear()
            # an empty unit slot (the status slot is written whole below, its relative columns too)
            unit_rows = rows[:, : self._n_unit_slots]
            cached = self._rows_cache[key] = (rows, bool((unit_rows == self._zero_row).any()))
        rows, has_empty_slot = cached
        k, n_features = len(indices), self._n_features
        # the slots are worked on in a small array of their own and then copied into ``out``:
        # numpy is faster on a fresh contiguous array than on strided views of ``out``
        features = self._table.take(rows, axis=0)  # (k, n_slots, SLOT_WIDTH)
        # relative positions: unit minus own tank (a destroyed tank: where it died); absent units stay 0
        tanks = game.tanks
        everyone_alive = self._units_alive
        if everyone_alive or all(tanks[i].alive for i in indices):
            own = features[:, self._own_slot : self._own_slot + 1, 2:4]
        else:
            own = np.array([(tanks[i].row * self._inv_row, tanks[i].col * self._inv_col) for i in indices],
                           dtype=np.float32)[:, None, :]
        # assigned from a temporary, not computed with out=: a ufunc checks an out= array that
        # shares memory with its inputs slowly
        relative = features[:, :, 4:6]
        relative[...] = features[:, :, 2:4] - own
        if has_empty_slot or not everyone_alive:  # zero the relative position of absent units (alive = 0)
            relative[...] = relative * features[:, :, :1]
        if self._status_offset is not None:  # the last slot, over the zero row it was gathered from: one write
            features[:, -1, :STATUS_WIDTH] = self._status_rows(game, indices)
        out = np.empty((k, self._size), dtype=np.float32)
        out[:, :n_features] = features.reshape(k, n_features)
        images = out[:, n_features:].reshape(k, *self._image_shape)
        views = game.views
        for j, index in enumerate(indices):
            tank = tanks[index]
            # views are padded by WINDOW // 2, so the window centred on the tank starts at (row, col)
            images[j] = views[tank.team, :, tank.row : tank.row + WINDOW, tank.col : tank.col + WINDOW]
        return out

    def _status_rows(self, game: Game, indices: list[int]) -> list[list[float]]:
        """The status slot (:data:`STATUS_NAMES`) of each observer of ``indices``, as python lists: built in
        python and written in one numpy assignment, cheaper at a few tanks than a numpy operation per column."""
        tanks, time_left = game.tanks, (game.max_steps - game.step_count) / game.max_steps
        stalls = game.stalled_steps(indices) if self._observe_stall else None
        lines = game.enemy_lines(indices) if self._observe_lines else None
        rows = []
        for j, index in enumerate(indices):
            up, right, down, left = game.free_directions(tanks[index])  # blocked: 1 where not free
            stalled = stalls[j] / STALL_STEPS if stalls is not None else 0.0
            row = [1 - up, 1 - right, 1 - down, 1 - left, time_left, stalled, 0.0, 0.0, 0.0, 0.0]
            if lines is not None:
                for way in lines[j]:  # mostly none
                    row[6 + way] = 1.0
            rows.append(row)
        return rows

    def mirror(self, observations: np.ndarray) -> np.ndarray:
        """``observations`` (k, layout.size) as a tank would see the map upside down (rows reversed), in
        place, and returned: row -> 1 - row and rel_row -> -rel_row for present units, face_up and
        face_down swapped, blocked_up and blocked_down (and enemy_line_up and enemy_line_down) swapped, the
        image's rows reversed. On a map
        mirrored top to bottom (battle.xlsx) a blue tank's mirrored observation reads as a red tank's."""
        k, n_slots = len(observations), self._n_slots
        features = observations[:, : self._n_features].reshape(k, n_slots, SLOT_WIDTH)
        units = features[:, : n_slots - 1] if self._status_offset is not None else features
        units[:, :, 2] = units[:, :, 0] - units[:, :, 2]  # alive (1) - row; absent units are all zeros
        units[:, :, 4] = -units[:, :, 4]
        units[:, :, [6, 8]] = units[:, :, [8, 6]]
        if self._status_offset is not None:  # blocked_up / blocked_down and enemy_line_up / enemy_line_down
            features[:, -1, [0, 2, 6, 8]] = features[:, -1, [2, 0, 8, 6]]
        images = observations[:, self._n_features :].reshape(k, *self._image_shape)
        images[...] = images[:, :, ::-1].copy()
        return observations

    def _point_orders(self, game: Game, indices: list[int]) -> tuple[tuple[int, ...], ...]:
        """For each observer, the indices into ``game.points`` nearest first (``game.point_distance``:
        Manhattan or path distance in tiles; a tie keeps the order of ``game.points``). Points are
        interchangeable, and with a fixed order a policy would first have to learn which of its slots
        holds the nearest point."""
        points, tanks = game.points, game.tanks
        if points != self._ordered_points:  # points move only when collected: orders per tile until then
            self._ordered_points, self._order_at = list(points), {}
            self._point_tables = [game.point_distance_table(point) for point in points]
        order_at, tables, orders = self._order_at, self._point_tables, []
        for index in indices:
            tile = (tanks[index].row, tanks[index].col)
            order = order_at.get(tile)
            if order is None:
                distances = [table[tile[0]][tile[1]] for table in tables]
                order = order_at[tile] = tuple(sorted(range(len(points)), key=distances.__getitem__))
            orders.append(order)
        return tuple(orders)

    def state(self, game: Game) -> np.ndarray:
        """Global state: absolute features of every tank, base and point, then the 6 full-map
        layers (stone, brick, red units, blue units, red bullets, blue bullets), flattened."""
        self._fill_table(game)
        p = game.pad
        return np.concatenate((self._table[: self._zero_row].ravel(), game.layers[:, p:-p, p:-p].ravel()))
