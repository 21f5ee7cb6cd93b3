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

import struct
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .game import Game
from .rules import STALL_STEPS
from .scenario import Scenario
from .views import IMAGE_CHANNELS, N_LAYERS, WINDOW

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
_ZERO_SLOT = (0.0,) * SLOT_WIDTH
_FIRST_LINE_BIT = STATUS_NAMES.index("enemy_line_up")  # then right, down, left: the directions' order
_INDEX_CACHE_SIZE = 4096  # gather indices kept per builder, one per (observers, point orders)
_ONE_HOT = ((1.0, 0.0, 0.0, 0.0), (0.0, 1.0, 0.0, 0.0), (0.0, 0.0, 1.0, 0.0), (0.0, 0.0, 0.0, 1.0))  # per facing


@lru_cache(maxsize=None)
def _float32_packer(count: int) -> struct.Struct:
    """Packs ``count`` python floats as float32 into a buffer (a numpy array): a few times cheaper than
    numpy's conversion of a python list, which looks at every element's type first."""
    return struct.Struct(f"={count}f")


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


def observation_bounds(scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) of every number an observation of ``scenario`` can hold, float32 (size,).

    All are in [-1, 1] but the rule ``observe_stall``'s reading, which goes on growing while a tank stands
    (policies stuck in one state see it change): at most ``max_steps / STALL_STEPS``, a tank that never moved.
    """
    layout = observation_layout(scenario)
    low, high = np.full(layout.size, -1.0, np.float32), np.ones(layout.size, np.float32)
    if scenario.rules.observe_stall:  # (the rule needs observe_status: the reading sits in the status slot)
        high[layout.slot_offset("status") + STATUS_NAMES.index("stalled")] = scenario.rules.max_steps / STALL_STEPS
    return low, high


class ObservationBuilder:
    """Builds observations and states of a :class:`Game` with few numpy operations per step.

    Everything an observation's features hold is first written into one flat float32 table:

    * a slot-wide row of absolute features (FEATURE_NAMES, relative columns 0) for each base and
      active point, then a zero row: written only when a base is hit or a point collected;
    * a row per tank, then, for the k observers of the step, their status slots (rule
      ``observe_status``) and their positions relative to every tank, base and point (the rel_row
      of every observer, then the rel_col): written every step, from one python list in one write.

    An observation's features are then one gather from the table, by an index array that depends
    only on the observers and their point orders (cached), and its image is a slice of the game's
    padded layers. Each numpy call costs more than the few numbers it handles here, so the step's
    numbers are made in python: a relative position is the difference of two python floats that
    hold float32 positions, which is exact, so it equals numpy's float32 subtraction.
    """

    def __init__(self, scenario: Scenario):
        self.layout = observation_layout(scenario)
        self.scenario = scenario
        self.n_tanks = sum(len(s) for s in scenario.spawns)
        self.n_points = scenario.rules.active_points
        # table rows: the bases of team 0 and 1, the active points, the zero row, the tanks
        self._base_row, self._point_row = 0, 2
        self._zero_row = self._point_row + self.n_points
        self._tank_row = self._zero_row + 1
        self._has_bases = any(b is not None for b in scenario.bases)
        # the rows that have a position to be relative to: tanks, the bases (if the map has any), points
        self._positioned_rows = (list(range(self._tank_row, self._tank_row + self.n_tanks))
                                 + [self._base_row, self._base_row + 1] * self._has_bases
                                 + list(range(self._point_row, self._zero_row)))
        self._observe_status = scenario.rules.observe_status
        self._observe_stall = scenario.rules.observe_stall
        self._observe_lines = scenario.rules.observe_lines
        # after the rows, for the k observers of a step (in the order observe() is given them): their
        # status slots (STATUS_WIDTH numbers each), then the rel_row of every positioned row for each
        # observer in turn, then their rel_col the same way
        self._tanks_start = self._tank_row * SLOT_WIDTH  # where each step's one write starts
        self._observers_start = (self._tank_row + self.n_tanks) * SLOT_WIDTH
        self._status_width = STATUS_WIDTH if self._observe_status else 0
        n_relative = 2 * len(self._positioned_rows)  # per observer
        self._table = np.zeros(self._observers_start + self.n_tanks * (self._status_width + n_relative),
                               dtype=np.float32)
        self._slot_rows = np.stack([self._slot_rows_of(i) for i in range(self.n_tanks)])
        # the row and col feature of each tile, the float32 that the table holds, as python floats (the
        # difference of two float32 in [0, 1] is exact in a python float)
        inv_row, inv_col = 1.0 / max(scenario.height - 1, 1), 1.0 / max(scenario.width - 1, 1)
        self._row_position = (np.arange(scenario.height) * inv_row).astype(np.float32).tolist()
        self._col_position = (np.arange(scenario.width) * inv_col).astype(np.float32).tolist()
        # per observer list (and point orders): the gather index of the observations' features
        self._index_cache: dict[tuple, np.ndarray] = {}
        # layout numbers as plain attributes: observe() runs every step
        self._n_slots, self._n_features = self.layout.n_slots, self.layout.n_features
        self._size, self._image_shape = self.layout.size, self.layout.image_shape
        self._first_point_slot = self.layout.slot_offset("points") // SLOT_WIDTH if self.n_points else None
        self._ordered_points: list[tuple[int, int]] | None = None  # the points _order_at was made for
        self._order_at: dict[tuple[int, int], tuple[int, ...]] = {}  # observer's tile -> point order
        self._ordered_tables: dict | None = None  # the game.point_distance_tables _order_at was made from
        self._point_tables: list[list[list[int]]] = []  # game.point_distance_table of each ordered point
        self._fixed_key: list | None = None  # the base HPs and points that the table's rows hold
        self._fixed_positions: tuple[list, list] = ([], [])  # the positions of the base and point rows
        # tanks, bases, points (not the zero row), then the layers
        self.state_size = (self.n_tanks + self._zero_row) * SLOT_WIDTH + N_LAYERS * scenario.height * scenario.width

    def _slot_rows_of(self, index: int) -> np.ndarray:
        """Table rows that fill the slots of tank ``index``'s observation, in slot order (the status slot:
        the zero row; _feature_index points it at the observer's status numbers)."""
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
                rows += [self._tank_row + i for i in own] + [self._zero_row] * (count - len(own))
            elif kind == "enemy_tanks":
                enemy = team_rows[1 - team]
                rows += [self._tank_row + i for i in enemy] + [self._zero_row] * (count - len(enemy))
            elif kind == "points":
                rows += range(self._point_row, self._point_row + count)
            elif kind == "status":
                rows.append(self._zero_row)
        return np.array(rows, dtype=np.intp)

    def _feature_index(self, slot_rows: np.ndarray) -> np.ndarray:
        """The gather index (k, n_features) into the table of the k observers whose slots hold ``slot_rows``
        (k, n_slots): each slot's row, with its rel_row and rel_col from the observer's relative positions;
        the status slot from the observer's status numbers."""
        k = len(slot_rows)
        index = slot_rows[:, :, None] * SLOT_WIDTH + np.arange(SLOT_WIDTH)  # (k, n_slots, SLOT_WIDTH)
        statuses = self._observers_start + self._status_width * np.arange(k)
        n_positioned = len(self._positioned_rows)
        rel_rows = self._observers_start + self._status_width * k + n_positioned * np.arange(k)
        rel_cols = rel_rows + n_positioned * k
        where = {row: n for n, row in enumerate(self._positioned_rows)}
        zero = self._zero_row * SLOT_WIDTH
        for slot in range(self._n_slots - self._observe_status):
            rows = slot_rows[:, slot]
            present = rows != self._zero_row
            offsets = np.array([where.get(row, 0) for row in rows])
            index[:, slot, 4] = np.where(present, rel_rows + offsets, zero)
            index[:, slot, 5] = np.where(present, rel_cols + offsets, zero)
        if self._observe_status:  # the last slot: the observer's status numbers, then zeros
            index[:, -1, :] = zero
            index[:, -1, :STATUS_WIDTH] = statuses[:, None] + np.arange(STATUS_WIDTH)
        return index.reshape(k, -1)

    def _fixed_positions_of(self, game: Game) -> tuple[list, list]:
        """The positions of the base and point rows (rows, cols; None for a destroyed base), with the base,
        point and zero rows written into the table when they changed (a base hit, a point collected)."""
        key = [base.hp for base in game.bases] + game.points  # a list: cheaper to build than a tuple of tuples
        if key != self._fixed_key:
            self._fixed_key = key
            row_position, col_position = self._row_position, self._col_position
            bases, base_rows, base_cols = [_ZERO_SLOT, _ZERO_SLOT], [None, None], [None, None]
            for base in game.bases:
                if base.alive:
                    r, c = row_position[base.row], col_position[base.col]
                    bases[base.team] = (1.0, base.hp / base.max_hp, r, c) + _ZERO_SLOT[4:]
                    base_rows[base.team], base_cols[base.team] = r, c
            values = [*bases[0], *bases[1]]
            point_rows, point_cols = [], []
            for pr, pc in game.points:
                r, c = row_position[pr], col_position[pc]
                values += (1.0, 0.0, r, c) + _ZERO_SLOT[4:]
                point_rows.append(r)
                point_cols.append(c)
            self._table[: len(values)] = values  # the zero row after them stays zero
            if self._has_bases:
                self._fixed_positions = (base_rows + point_rows, base_cols + point_cols)
            else:
                self._fixed_positions = (point_rows, point_cols)
        return self._fixed_positions

    def _fill_table(self, game: Game, indices: list[int]) -> None:
        """Write the table's rows as ``game`` stands, and the status and relative positions of the observers
        ``indices``."""
        row_position, col_position = self._row_position, self._col_position
        tanks = game.tanks
        # one flat python list, packed into the table in one write: cheaper than a numpy operation per column
        values: list[float] = []
        rows: list[float | None] = []  # positions of the positioned rows, None where a unit is destroyed
        cols: list[float | None] = []
        for t in tanks:
            if t.alive:
                r, c = row_position[t.row], col_position[t.col]
                values += (1.0, t.hp / t.max_hp, r, c, 0.0, 0.0, *_ONE_HOT[t.facing],
                           t.cooldown / t.unit.fire_cooldown)
            else:
                r = c = None
                values += _ZERO_SLOT
            rows.append(r)
            cols.append(c)
        fixed_rows, fixed_cols = self._fixed_positions_of(game)
        rows += fixed_rows
        cols += fixed_cols
        everyone_alive = None not in rows
        if self._observe_status:  # the observers' status slots, and their own positions, in one pass
            own_rows, own_cols = self._add_status_values(game, indices, values)
        else:
            own_rows = [row_position[tanks[i].row] for i in indices]
            own_cols = [col_position[tanks[i].col] for i in indices]
        # the observers' relative positions (a destroyed observer: from where it died), one comprehension
        # for all of them: comprehensions cost more to start than per number
        if everyone_alive:
            values += [r - own for own in own_rows for r in rows]
            values += [c - own for own in own_cols for c in cols]
        else:  # a destroyed unit's slot is all zeros
            values += [0.0 if r is None else r - own for own in own_rows for r in rows]
            values += [0.0 if c is None else c - own for own in own_cols for c in cols]
        _float32_packer(len(values)).pack_into(self._table, self._tanks_start * self._table.itemsize, *values)

    def observe(self, game: Game, indices: list[int]) -> np.ndarray:
        """Observations of tanks ``indices``: float32 (len(indices), layout.size), a fresh array."""
        self._fill_table(game, indices)
        key = tuple(indices)
        if self._first_point_slot is not None:
            key = (key, self._point_orders(game, indices))
        feature_index = self._index_cache.get(key)
        if feature_index is None:
            slot_rows = self._slot_rows[list(indices)]
            if self._first_point_slot is not None:
                point_slots = slice(self._first_point_slot, self._first_point_slot + self.n_points)
                slot_rows[:, point_slots] = self._point_row + np.array(key[1], dtype=np.intp)
            if len(self._index_cache) >= _INDEX_CACHE_SIZE:  # many points: many orders
                self._index_cache.clear()
            feature_index = self._index_cache[key] = self._feature_index(slot_rows)
        k, n_features = len(indices), self._n_features
        out = np.empty((k, self._size), dtype=np.float32)
        out[:, :n_features] = self._table.take(feature_index)
        images = out[:, n_features:].reshape(k, *self._image_shape)
        tanks, views = game.tanks, game.views
        for j, index in enumerate(indices):
            tank = tanks[index]
            # views are padded by PAD = WINDOW // 2, so the window centred on the tank starts at (row, col)
            images[j] = views[tank.team, :, tank.row : tank.row + WINDOW, tank.col : tank.col + WINDOW]
        return out

    def _add_status_values(self, game: Game, indices: list[int], values: list[float]) -> tuple[list, list]:
        """Append the status slots (:data:`STATUS_NAMES`) of the observers ``indices`` to ``values``, one after
        the other, and return the observers' own positions (rows, cols): one pass over them (a pass costs
        more to start than each observer in it)."""
        time_left = (game.max_steps - game.step_count) / game.max_steps
        row_position, col_position, tanks = self._row_position, self._col_position, game.tanks
        sides_by_tile, width, now = game.blocked_sides_by_tile, game.width, game.step_count
        observe_stall = self._observe_stall
        start = len(values)
        own_rows, own_cols = [], []
        for i in indices:
            tank = tanks[i]
            own_rows.append(row_position[tank.row])
            own_cols.append(col_position[tank.col])
            values += sides_by_tile[tank.row * width + tank.col]
            # rule observe_stall: the steps since the tank last changed tile, in STALL_STEPS; the enemy_line_*
            # bits: set below where there are any (mostly none)
            values += (time_left, (now - tank.moved_at) / STALL_STEPS if observe_stall else 0.0, 0.0, 0.0, 0.0, 0.0)
        if self._observe_lines:
            for j, ways in enumerate(game.enemy_lines(indices)):
                for way in ways:
                    values[start + STATUS_WIDTH * j + _FIRST_LINE_BIT + way] = 1.0
        return own_rows, own_cols

    def mirror(self, observations: np.ndarray) -> np.ndarray:
        """``observations`` (k, layout.size) as a tank would see the map upside down (rows reversed), in
        place, and returned: row -> 1 - row and rel_row -> -rel_row for present units, face_up and
        face_down swapped, blocked_up and blocked_down (and enemy_line_up and enemy_line_down) swapped, the
        image's rows reversed. On a map
        mirrored top to bottom (battle.xlsx) a blue tank's mirrored observation reads as a red tank's."""
        k, n_slots = len(observations), self._n_slots
        features = observations[:, : self._n_features].reshape(k, n_slots, SLOT_WIDTH)
        units = features[:, : n_slots - 1] if self._observe_status else features
        units[:, :, 2] = units[:, :, 0] - units[:, :, 2]  # alive (1) - row; absent units are all zeros
        units[:, :, 4] = -units[:, :, 4]
        units[:, :, [6, 8]] = units[:, :, [8, 6]]
        if self._observe_status:  # blocked_up / blocked_down and enemy_line_up / enemy_line_down
            features[:, -1, [0, 2, 6, 8]] = features[:, -1, [2, 0, 8, 6]]
        images = observations[:, self._n_features :].reshape(k, *self._image_shape)
        images[...] = images[:, :, ::-1].copy()
        return observations

    def _point_orders(self, game: Game, indices: list[int]) -> tuple[tuple[int, ...], ...]:
        """For each observer, the indices into ``game.points`` nearest first (``game.point_distance``:
        Manhattan or path distance in tiles; a tie keeps the order of ``game.points``). Points are
        interchangeable, and with a fixed order a policy would first have to learn which of its slots
        holds the nearest point."""
        points, tanks, distance_tables = game.points, game.tanks, game.point_distance_tables
        # points move only when collected, the distances only when a base falls: orders per tile until then
        if points != self._ordered_points or distance_tables is not self._ordered_tables:
            self._ordered_points, self._ordered_tables, self._order_at = list(points), distance_tables, {}
            self._point_tables = [distance_tables[point] for point in points]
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
        self._fill_table(game, [])
        p = game.pad
        table = self._table
        tanks, bases_and_points = table[self._tanks_start : self._observers_start], table[: self._zero_row * SLOT_WIDTH]
        return np.concatenate((tanks, bases_and_points, game.layers[:, p:-p, p:-p].ravel()))
