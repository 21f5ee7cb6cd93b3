"""The tank game rules: movement, shooting, bullets, damage, bricks, scoring points, outcome.

Everything is tile based. One call of :meth:`Game.step` is one environment step:

1. every live tank turns to its commanded direction and, if its move timer allows,
   moves one tile (moves are simultaneous: a tank never enters a tile that holds a tank
   at the start of the step, and of two tanks that want the same tile one, drawn at
   random, moves);
2. a tank standing on an active scoring point collects it (the point respawns);
3. tanks that fire (and are not cooling down) create a bullet on their own tile; the
   fire and move timers count down;
4. every bullet flies ``bullet_speed`` tiles, one tile at a time, and stops at the first
   stone, brick (which it destroys), tank or base; opposing bullets that meet destroy
   each other (rule ``bullets_collide``);
5. with the rule ``respawn_delay``, a tank destroyed that many steps ago returns to its
   spawn cell at full HP;
6. the step counter advances and the outcome is checked.

The game keeps, besides the unit objects, padded binary occupancy layers as each team
sees them (``views``), which the observations slice; :class:`tank.views.ViewUpkeep`
keeps them in step with the game.

Copies (``copy.deepcopy``, pickle) must step exactly like the original, so no attribute
is a numpy view of another: a copy would turn the view into an array of its own and the
two would drift apart.
"""

from __future__ import annotations

from collections.abc import Iterator
from operator import itemgetter

import numpy as np

from .scenario import BRICK, EMPTY, STONE, TEAM_NAMES, Scenario
from .views import PAD, ViewUpkeep

UP, RIGHT, DOWN, LEFT = 0, 1, 2, 3
ROW_STEP = (-1, 0, 1, 0)  # per facing
COL_STEP = (0, 1, 0, -1)
DEAD_ZONE = 0.3


def action_direction(move_x: float, move_y: float) -> int | None:
    """The move direction of a joystick action, or None inside the dead zone.

    The axis with the larger absolute value wins (a tie goes to the horizontal axis);
    move_y > 0 is up.
    """
    ax, ay = abs(move_x), abs(move_y)
    if ax < DEAD_ZONE and ay < DEAD_ZONE:
        return None
    if ax >= ay:
        return RIGHT if move_x > 0 else LEFT
    return UP if move_y > 0 else DOWN


class Tank:
    """A tank (read-only for everything outside :class:`Game`)."""

    __slots__ = (
        "index", "agent", "team", "row", "col", "facing", "hp", "max_hp", "alive",
        "cooldown", "move_wait", "unit", "moved_at", "spawn", "respawn_wait",
    )

    def __init__(self, index, agent, team, row, col, facing, unit):
        self.index, self.agent, self.team = index, agent, team
        self.row, self.col, self.facing = row, col, facing
        self.unit = unit
        self.hp = self.max_hp = float(unit.hp)
        self.alive = True
        self.cooldown = 0  # steps until it may fire again (0 = ready)
        self.move_wait = 0  # steps until it may move again (0 = may move)
        self.moved_at = 0  # the game's step count when it last changed tile (its start counts as one; observe_stall)
        self.spawn = (row, col)  # its spawn cell, where it returns under the rule respawn_delay
        self.respawn_wait = 0  # steps until a destroyed tank returns (rule respawn_delay; 0 while it is alive)

    @property
    def in_game(self) -> bool:
        """Live, or destroyed and waiting to return (rule respawn_delay): end and base rewards reach it."""
        return self.alive or self.respawn_wait > 0

    def __repr__(self):
        return f"Tank({self.agent} at {self.row},{self.col} facing {self.facing} hp {self.hp})"


class Base:
    """A team's base: immobile, destroyed when its HP reaches 0."""

    __slots__ = ("team", "row", "col", "hp", "max_hp", "alive")

    def __init__(self, team, row, col, unit):
        self.team, self.row, self.col = team, row, col
        self.hp = self.max_hp = float(unit.hp)
        self.alive = True

    def __repr__(self):
        return f"Base({TEAM_NAMES[self.team]} at {self.row},{self.col} hp {self.hp})"


class Bullet:
    """A bullet in flight."""

    __slots__ = (
        "team", "owner", "row", "col", "facing", "row_step", "col_step", "speed", "damage", "alive",
        "prev_row", "prev_col",
    )

    def __init__(self, tank: Tank):
        self.team, self.owner = tank.team, tank.index
        self.row, self.col, self.facing = tank.row, tank.col, tank.facing
        self.row_step, self.col_step = ROW_STEP[tank.facing], COL_STEP[tank.facing]  # per tile flown
        self.prev_row, self.prev_col = tank.row, tank.col
        self.speed, self.damage = tank.unit.bullet_speed, tank.unit.bullet_damage
        self.alive = True

    def __repr__(self):
        return f"Bullet({TEAM_NAMES[self.team]} at {self.row},{self.col} facing {self.facing})"


class Game:
    """The live game of one scenario. Call :meth:`reset` before :meth:`step`.

    ``pad`` is the width of the border around ``views`` (:data:`tank.views.PAD`, half the
    observation window), so that a window centred on any tile is a plain slice. ``views[t]``
    holds the layers as team ``t`` sees them (friendly channels first), so no observation
    reorders channels; ``layers`` is ``views[0]``: absolute channels (red, blue), used by ``state()``.
    """

    team_names = TEAM_NAMES

    def __init__(self, scenario: Scenario):
        self.scenario = scenario
        self.rules = scenario.rules
        self.height, self.width = scenario.height, scenario.width
        self.max_steps = scenario.rules.max_steps
        self.pad = PAD
        self.teams_present = tuple(team for team in (0, 1) if scenario.spawns[team])
        self.n_tanks = sum(len(s) for s in scenario.spawns)
        # a bullet leaves the map within max(height, width) tiles, so faster ones fly no further:
        # capping the sub-steps keeps a huge bullet_speed from making one step take seconds
        self._longest_flight = max(self.height, self.width)
        speeds = {min(scenario.tank_type(team).bullet_speed, self._longest_flight) for team in self.teams_present}
        self._bullet_speed = speeds.pop() if len(speeds) == 1 else 0  # sub-steps per step when all tanks agree
        self._base_tiles = {where for where in scenario.bases if where is not None}
        self._view_upkeep = ViewUpkeep(scenario)
        self._n_red = len(scenario.spawns[0])  # tanks are red's, then blue's
        self._start = self._start_map()
        # the distance tables with every base standing, the start of every episode (built once)
        self._start_distances = self._distance_tables(self._base_tiles)
        # the tables by the set of bases still standing: a few sets at most, each measured once per game object
        self._distances_by_standing = {frozenset(self._base_tiles): self._start_distances}
        self._distance_arrays, self._distance_rows, self._enemy_base_rows = self._start_distances
        self.rng = np.random.default_rng()

    def _distance_tables(self, standing_bases) -> tuple[dict, dict, list]:
        """The distance (tiles) from every tile to every point candidate, as arrays and as ``[row][col]``
        lists, and ``[team]``: the same distance to that team's enemy base (rule ``reward_base_distance``;
        None without it or without that base). Manhattan, or with the rule ``path_distance`` the path
        around stone walls and the bases of ``standing_bases`` (their tiles): a fallen base's ruin is
        passable, so the tables change when a base falls, and only then."""
        sc = self.scenario
        if self.rules.path_distance:
            def measure(point):
                return path_distances(sc, point, standing_bases)
        else:
            def measure(point):
                return _manhattan_distances(sc, point)
        arrays = {point: measure(point) for point in sc.point_candidates}
        rows = {point: table.tolist() for point, table in arrays.items()}
        enemy_bases = [sc.bases[1 - team] if self.rules.reward_base_distance else None for team in (0, 1)]
        enemy_base_rows = [None if base is None else measure(base).tolist() for base in enemy_bases]
        return arrays, rows, enemy_base_rows

    # ------------------------------------------------------------------ reset
    def reset(self, rng: np.random.Generator) -> None:
        """Put every unit at its start and choose the first active points with ``rng``."""
        sc = self.scenario
        self.rng = rng
        self.step_count = 0
        self.scores = [0.0, 0.0]
        self.winner: int | None = None  # team id, -1 for a draw, None while undecided
        self.end_reason: str | None = None  # "tanks_destroyed", "base_destroyed", "time_up"; None while it runs
        self.over = False
        terrain, blocked, tank_at, mask_table, sides_table = self._start  # copied: the game changes them
        # Hot per-tile lookups use nested python lists: reading one element of a list is several
        # times faster than of a numpy array. ``terrain_rows`` ([row][col]) is the map's one
        # record of walls; ``terrain`` is a numpy copy of it, built on request.
        self.terrain_rows = terrain.tolist()
        self.blocked = [row[:] for row in blocked]
        self.tank_at = [row[:] for row in tank_at]
        self.views = self._view_upkeep.reset()
        self._mask_table = mask_table.copy()
        # per tile (row * width + col): 1 where a wall, base or the map edge blocks the way up, right, down,
        # left (read-only outside Game; the observations' status slot reads it)
        self.blocked_sides_by_tile = list(sides_table)

        self.tanks: list[Tank] = []
        for team in (0, 1):
            for k, (r, c) in enumerate(sc.spawns[team]):
                agent = f"{TEAM_NAMES[team]}_{k}"
                self.tanks.append(Tank(len(self.tanks), agent, team, r, c, self._start_facing(r), sc.tank_type(team)))
        self.bases: list[Base] = [
            Base(team, where[0], where[1], sc.base_type(team))
            for team, where in enumerate(sc.bases)
            if where is not None
        ]
        if self.rules.spawn_jitter:
            self._jitter_starts(rng)
        self._distance_arrays, self._distance_rows, self._enemy_base_rows = self._start_distances
        self.live_tanks = list(self.tanks)  # read-only outside; rebuilt after a step in which a tank died
        self._live_per_team = [sum(t.team == team for t in self.tanks) for team in (0, 1)]
        self._base_lost = [False, False]
        self.tank_destroyed = False  # a tank was destroyed during the last step
        self._waiting: list[Tank] = []  # destroyed tanks that will return (rule respawn_delay); each to its own cell
        self.bullets: list[Bullet] = []
        n_active = self.rules.active_points
        chosen = rng.choice(len(sc.point_candidates), size=n_active, replace=False) if n_active else []
        self.points: list[tuple[int, int]] = [sc.point_candidates[i] for i in chosen]
        self._measure_point_distances()
        self._point_distance = [self._nearest_point_distance(t) for t in self.tanks]
        self._base_distance = [self.enemy_base_distance(t) for t in self.tanks]

    def _start_facing(self, row: int) -> int:
        """The facing of a tank that starts (or returns) on ``row``: toward the middle of the map."""
        return UP if row >= self.height / 2 else DOWN

    def _jitter_starts(self, rng: np.random.Generator) -> None:
        """Rule ``spawn_jitter``: each tank, in tank order, moves from its spawn cell to a tile drawn
        uniformly among the tiles at most that far (Manhattan) that no wall, base or tank holds (its
        own cell included), so the start states vary although the spawn cells are fixed."""
        radius = self.rules.spawn_jitter
        for tank in self.tanks:
            r0, c0 = tank.row, tank.col
            free = [(r, c)
                    for r in range(max(0, r0 - radius), min(self.height, r0 + radius + 1))
                    for c in range(max(0, c0 - radius), min(self.width, c0 + radius + 1))
                    if abs(r - r0) + abs(c - c0) <= radius and not self.blocked[r + 1][c + 1]
                    and self.tank_at[r][c] in (-1, tank.index)]
            r, c = free[int(rng.integers(len(free)))]
            self.tank_at[r0][c0], self.tank_at[r][c] = -1, tank.index
            self._view_upkeep.move_unit(self.views, tank.team, r0, c0, r, c)
            tank.row, tank.col = r, c

    def _start_map(self) -> tuple:
        """The map at the start of every episode (it depends on the scenario only), built once:
        (terrain, blocked, tank_at, move-mask table, blocked-sides table)."""
        sc = self.scenario
        terrain = sc.terrain.copy()
        tank_at = [[-1] * self.width for _ in range(self.height)]  # tank index or -1, [row][col]
        # blocked: off-map, brick, stone or a live base, [row + 1][col + 1] (padded by one tile)
        edge = [1] * (self.width + 2)
        blocked = [edge] + [[1] + [int(v != EMPTY) for v in row] + [1] for row in terrain.tolist()] + [list(edge)]
        for index, (r, c) in enumerate(tile for team in (0, 1) for tile in sc.spawns[team]):
            tank_at[r][c] = index
        for where in sc.bases:
            if where is not None:
                blocked[where[0] + 1][where[1] + 1] = 1
        # the blocked sides of every tile (row * width + col), and the move masks (one minus them, numpy, for
        # move_masks' gather): both kept in step with ``blocked`` by _set_blocked
        sides = [_blocked_sides_at(blocked, r, c) for r in range(self.height) for c in range(self.width)]
        return terrain, blocked, tank_at, 1 - np.array(sides, dtype=np.int8), sides

    @property
    def terrain(self) -> np.ndarray:
        """int8 (height, width): EMPTY, BRICK or STONE per tile, a fresh array (bricks fall during play)."""
        return np.array(self.terrain_rows, dtype=np.int8)

    @property
    def layers(self) -> np.ndarray:
        """``views[0]``: the padded layers with absolute channels (red, blue), as ``state()`` reads them."""
        return self.views[0]

    # ------------------------------------------------------------------ queries
    def move_mask(self, index: int) -> np.ndarray:
        """int8 (4,): 1 where tank ``index`` may move (up, right, down, left), 0 where a wall,
        base or the map edge blocks it. Other tanks do not count (they move)."""
        return np.array(self.free_directions(self.tanks[index]), dtype=np.int8)

    def move_masks(self, indices: list[int]) -> np.ndarray:
        """int8 (len(indices), 4): :meth:`move_mask` of several tanks, a fresh array (one gather
        from the per-tile mask table)."""
        width, tanks = self.width, self.tanks
        return self._mask_table.take([tanks[i].row * width + tanks[i].col for i in indices], axis=0)

    def clear_line(self, tank: Tank, row: int, col: int) -> int | None:
        """The direction from ``tank`` to tile (row, col) when that tile is in the tank's row or column with
        only empty terrain between (a shot that way reaches it unless a unit or bullet is in the way), else
        None. What the hard bot fires on, and rule ``observe_lines``' bits."""
        if row == tank.row:
            lo, hi = sorted((col, tank.col))
            if not any(self.terrain_rows[row][lo + 1 : hi]):
                return RIGHT if col > tank.col else LEFT
        elif col == tank.col:
            lo, hi = sorted((row, tank.row))
            if not any(map(itemgetter(col), self.terrain_rows[lo + 1 : hi])):  # column col, lazily: stops at a wall
                return DOWN if row > tank.row else UP
        return None

    def enemy_lines(self, indices: list[int]) -> list[list[int]]:
        """For each tank of ``indices``, the directions (``UP``, ``RIGHT``, ``DOWN``, ``LEFT``) in which a live
        enemy tank or the live enemy base is on a :meth:`clear_line` (rule ``observe_lines``); mostly empty."""
        targets: tuple[list, list] = ([], [])  # per team: the tiles of its live enemies
        for other in self.live_tanks:
            targets[1 - other.team].append((other.row, other.col))
        for base in self.bases:
            if base.alive:
                targets[1 - base.team].append((base.row, base.col))
        return [list(self.lines_to(self.tanks[i], targets[self.tanks[i].team])) for i in indices]

    def lines_to(self, tank: Tank, tiles: list[tuple[int, int]]) -> Iterator[int]:
        """The directions from ``tank`` of those of ``tiles`` on a :meth:`clear_line`, in ``tiles``' order, lazily
        (``next`` gives the first without looking further)."""
        row, col = tank.row, tank.col
        for r, c in tiles:
            if r == row or c == col:  # clear_line's own first test, without the call for the many that fail it
                way = self.clear_line(tank, r, c)
                if way is not None:
                    yield way

    def free_directions(self, tank: Tank) -> tuple[int, int, int, int]:
        """:meth:`move_mask` of ``tank`` as a python tuple (up, right, down, left)."""
        up, right, down, left = self.blocked_sides_by_tile[tank.row * self.width + tank.col]
        return 1 - up, 1 - right, 1 - down, 1 - left

    def _nearest_point_distance(self, tank: Tank) -> int:
        return self._point_distances()[tank.row][tank.col]

    def point_distance(self, point: tuple[int, int], row: int, col: int) -> int:
        """Distance in tiles from (row, col) to the point candidate ``point``: Manhattan, or with the
        rule ``path_distance`` the shortest path around stone walls and standing bases (bricks and the
        ruin of a base count as passable: a tank shoots through bricks and drives over ruins);
        ``height * width`` where no such path exists."""
        return self._distance_rows[point][row][col]

    def point_distance_table(self, point: tuple[int, int]) -> list[list[int]]:
        """:meth:`point_distance` to ``point`` from every tile, ``[row][col]`` (shared: do not change it)."""
        return self._distance_rows[point]

    @property
    def point_distance_tables(self) -> dict[tuple[int, int], list[list[int]]]:
        """:meth:`point_distance_table` of every point candidate; a new dict whenever the distances change
        (a base fell, under the rule ``path_distance``), so a reader may keep it and compare it by identity."""
        return self._distance_rows

    def _follow_fallen_bases(self) -> None:
        """Rule ``path_distance``: a base fell, and paths may now cross its ruin. The distance tables are
        measured again around the bases still standing, and so are the distances that the next step's
        shaping starts from: a tank is shaped only for its own moves, never for a change of the map."""
        standing = frozenset((base.row, base.col) for base in self.bases if base.alive)
        if standing not in self._distances_by_standing:
            self._distances_by_standing[standing] = self._distance_tables(standing)
        self._distance_arrays, self._distance_rows, self._enemy_base_rows = self._distances_by_standing[standing]
        self._measure_point_distances()
        self._point_distance = [self._nearest_point_distance(t) for t in self.tanks]
        self._base_distance = [self.enemy_base_distance(t) for t in self.tanks]

    def _point_distances(self) -> list[list[int]]:
        """``[row][col]``: :meth:`point_distance` to the nearest active point, 0 without points.
        Points move only when collected, so the table is rebuilt only when ``points`` changed."""
        if self.points != self._measured_points:
            self._measure_point_distances()
        return self._distance_to_points

    def _measure_point_distances(self) -> None:
        self._measured_points = list(self.points)
        if not self.points:
            self._distance_to_points = [[0] * self.width for _ in range(self.height)]
            return
        self._distance_to_points = np.minimum.reduce([self._distance_arrays[p] for p in self.points]).tolist()

    def _set_blocked(self, r: int, c: int, value: int) -> None:
        """Mark tile (r, c) as blocking tanks (1) or not (0), and update its neighbours' move masks."""
        self.blocked[r + 1][c + 1] = value
        for direction in (UP, RIGHT, DOWN, LEFT):
            nr, nc = r + ROW_STEP[direction], c + COL_STEP[direction]
            if 0 <= nr < self.height and 0 <= nc < self.width:
                self._update_mask(nr, nc)

    def _update_mask(self, r: int, c: int) -> None:
        sides = self.blocked_sides_by_tile[r * self.width + c] = _blocked_sides_at(self.blocked, r, c)
        self._mask_table[r * self.width + c] = [1 - side for side in sides]

    # ------------------------------------------------------------------ step
    def step(self, actions: np.ndarray | list) -> list[float]:
        """Advance one step. ``actions``: every tank's ``[move_x, move_y, shoot]`` as python
        floats (what :class:`tank.env.TankEnv` sends), or a float (n_tanks, 3) array; rows of
        dead tanks are ignored.

        Returns the reward of every tank (a list indexed like ``tanks``), following the rules sheet.
        """
        if self.over or self.step_count >= self.max_steps:
            raise RuntimeError("the episode is over; call reset()")
        if isinstance(actions, np.ndarray):
            actions = actions.tolist()  # python floats: much faster to read one by one than numpy scalars
        self._rewards = rewards = [0.0] * self.n_tanks
        self.tank_destroyed = False
        live = self.live_tanks
        self._move(live, actions)
        if self.points:
            self._collect_points(live)
        if self.rules.reward_base_distance:
            self._shape_toward_enemy_bases(live)
        fired = []
        for tank in live:
            if actions[tank.index][2] > 0 and tank.cooldown == 0:
                fired.append(Bullet(tank))
                tank.cooldown = tank.unit.fire_cooldown
            # timers count down at the end of the step: a shot now means cooldown - 1 left
            if tank.cooldown:
                tank.cooldown -= 1
            if tank.move_wait:
                tank.move_wait -= 1
        base_fell = False
        if self.bullets or fired:
            self._fly_bullets(fired)
            self._view_upkeep.draw_bullets(self.views, self.bullets)  # they move every step
            base_fell = self._base_fell
        returned = self._return_waiting_tanks() if self._waiting else False
        if self.tank_destroyed or returned:
            self.live_tanks = [tank for tank in self.tanks if tank.alive]
            self._live_per_team = [sum(t.team == team for t in self.live_tanks) for team in (0, 1)]
        if self.tank_destroyed and self.rules.respawn_delay:  # they start to wait after this step
            self._waiting += [tank for tank in live if not tank.alive]
        self.step_count += 1
        self._check_outcome()
        # a base fell: the distances change, unless nothing reads them again (the game is over, and no
        # point slots are sorted by them in the last observation); a base's fall usually ends the game
        if base_fell and self.rules.path_distance and not (self.over and not self.points):
            self._follow_fallen_bases()
        if any(rewards):
            red = blue = 0.0  # added in tank order (not sum(): from Python 3.12 it rounds differently)
            for reward in rewards[: self._n_red]:
                red += reward
            for reward in rewards[self._n_red :]:
                blue += reward
            team_sums = [red, blue]
            self.scores[0] += team_sums[0]
            self.scores[1] += team_sums[1]
            if self.rules.shared_reward:
                rewards = [team_sums[tank.team] for tank in self.tanks]
        return rewards

    @property
    def truncated(self) -> bool:
        """True when the step limit ended an undecided episode."""
        return not self.over and self.step_count >= self.max_steps

    def _move(self, live: list[Tank], actions: list) -> None:
        claims: dict[tuple[int, int], list[Tank]] = {}  # tile -> the tanks that want it
        for tank in live:
            move_x, move_y, _ = actions[tank.index]
            direction = action_direction(move_x, move_y)
            if direction is None:
                continue
            tank.facing = direction
            if tank.move_wait:
                continue
            r, c = tank.row + ROW_STEP[direction], tank.col + COL_STEP[direction]
            if self.blocked[r + 1][c + 1] or self.tank_at[r][c] >= 0:
                continue
            claims.setdefault((r, c), []).append(tank)
        for (r, c), claimants in claims.items():
            # a contested tile goes to one claimant at random: if neither moved, two deterministic
            # policies that want the same tile would wait for each other for the rest of the episode
            tank = claimants[0] if len(claimants) == 1 else claimants[int(self.rng.integers(len(claimants)))]
            self.tank_at[tank.row][tank.col] = -1
            self.tank_at[r][c] = tank.index
            self._view_upkeep.move_unit(self.views, tank.team, tank.row, tank.col, r, c)
            tank.row, tank.col = r, c
            tank.move_wait = tank.unit.move_interval
            tank.moved_at = self.step_count + 1  # the count once this step is done: 0 steps stalled then

    def _collect_points(self, live: list[Tank]) -> None:
        rules, rewards, points, distances = self.rules, self._rewards, self.points, self._point_distances()
        previous = self._point_distance
        collected = []
        for tank in live:
            here = (tank.row, tank.col)
            if here in points:
                rewards[tank.index] += rules.reward_point
                collected.append(here)
            # shaping against the points active during this step (a collected point counts as reached)
            distance = distances[tank.row][tank.col]
            rewards[tank.index] += rules.reward_point_distance * (previous[tank.index] - distance)
            previous[tank.index] = distance
        for here in collected:
            self._respawn_point(here)
        if collected:  # distances for the next step's shaping are measured to the new points
            for tank in live:
                self._point_distance[tank.index] = self._nearest_point_distance(tank)

    def enemy_base_distance(self, tank: Tank) -> int:
        """Distance in tiles (as :meth:`point_distance` measures it) from ``tank`` to its enemy base; 0
        without the rule ``reward_base_distance`` or without an enemy base."""
        rows = self._enemy_base_rows[tank.team]
        return 0 if rows is None else rows[tank.row][tank.col]

    def _shape_toward_enemy_bases(self, live: list[Tank]) -> None:
        rewards, previous, per_tile = self._rewards, self._base_distance, self.rules.reward_base_distance
        for tank in live:
            rows = self._enemy_base_rows[tank.team]  # enemy_base_distance's table, read without its call
            if rows is not None:  # no enemy base: the distance stays 0
                distance = rows[tank.row][tank.col]
                rewards[tank.index] += per_tile * (previous[tank.index] - distance)
                previous[tank.index] = distance

    def _return_waiting_tanks(self) -> bool:
        """Rule ``respawn_delay``: a destroyed tank's wait counts down by one a step; when it is over the tank
        returns to its spawn cell, or waits a step more while a tank holds the cell. True if one returned."""
        waiting = []
        for tank in self._waiting:
            if tank.respawn_wait > 1:
                tank.respawn_wait -= 1
                waiting.append(tank)
            elif self.tank_at[tank.spawn[0]][tank.spawn[1]] >= 0:
                waiting.append(tank)
            else:
                self._place_at_spawn(tank)
        returned = len(waiting) < len(self._waiting)
        self._waiting = waiting
        return returned

    def _place_at_spawn(self, tank: Tank) -> None:
        """Put a destroyed tank back on its spawn cell as it started: full HP, ready to move and fire."""
        r, c = tank.spawn
        tank.row, tank.col, tank.facing = r, c, self._start_facing(r)
        tank.hp, tank.alive, tank.respawn_wait, tank.cooldown, tank.move_wait = tank.max_hp, True, 0, 0, 0
        tank.moved_at = self.step_count + 1  # like a move: 0 steps stalled once this step is done
        self.tank_at[r][c] = tank.index
        self._view_upkeep.place_unit(self.views, tank.team, r, c)
        # shaping counts a tank's own moves only, not its return: the next step's distances start here
        self._point_distance[tank.index] = self._nearest_point_distance(tank)
        self._base_distance[tank.index] = self.enemy_base_distance(tank)

    def _respawn_point(self, here: tuple[int, int]) -> None:
        """Move the collected point ``here`` to another candidate: free of points and tanks if possible."""
        candidates = self.scenario.point_candidates
        others = [q for q in candidates if q != here and q not in self.points]
        free = [q for q in others if self.tank_at[q[0]][q[1]] < 0]
        pool = free or others  # never empty: a Scenario has more candidates than points (points_problem)
        self.points[self.points.index(here)] = pool[int(self.rng.integers(len(pool)))]

    def _fly_bullets(self, fired: list[Bullet]) -> None:
        # Walls and units hit during one sub-step are removed only after it, so that bullets
        # arriving together at a brick or tank are all stopped, whatever their list order.
        self._wrecks: list[tuple[int, int]] = []
        self._base_fell = False
        terrain, tank_at, base_tiles = self.terrain_rows, self.tank_at, self._base_tiles
        for b in self.bullets:  # a tank may have driven onto a bullet already in flight
            # _hit_at only where something can stop the bullet (most tiles are empty)
            if terrain[b.row][b.col] or tank_at[b.row][b.col] >= 0 or (b.row, b.col) in base_tiles:
                self._hit_at(b)
        if self._wrecks:
            self._clear_wrecks()
        bullets = [b for b in self.bullets if b.alive] + fired
        height, width = self.height, self.width
        collide = self.rules.bullets_collide and len(self.teams_present) == 2 and len({b.team for b in bullets}) == 2
        sub_steps = self._bullet_speed or min(max((b.speed for b in bullets), default=0), self._longest_flight)
        for sub in range(sub_steps):
            for b in bullets:
                b.prev_row, b.prev_col = b.row, b.col
                if not b.alive or b.speed <= sub:
                    continue
                b.row += b.row_step
                b.col += b.col_step
                if 0 <= b.row < height and 0 <= b.col < width:
                    if terrain[b.row][b.col] or tank_at[b.row][b.col] >= 0 or (b.row, b.col) in base_tiles:
                        self._hit_at(b)
                else:
                    b.alive = False
            if self._wrecks:
                self._clear_wrecks()
            if collide:
                self._collide_bullets(bullets)
        self.bullets = [b for b in bullets if b.alive]

    def _clear_wrecks(self) -> None:
        """Remove the bricks, tanks and bases destroyed in the last sub-step from the map."""
        upkeep = self._view_upkeep
        for r, c in self._wrecks:
            if self.terrain_rows[r][c] == BRICK:
                self.terrain_rows[r][c] = EMPTY
                self._set_blocked(r, c, 0)
                upkeep.clear_brick(self.views, r, c)
            elif self.tank_at[r][c] >= 0:
                tank = self.tanks[self.tank_at[r][c]]
                self.tank_at[r][c] = -1
                upkeep.clear_unit(self.views, tank.team, r, c)
            else:
                for base in self.bases:
                    if base.row == r and base.col == c:
                        self._set_blocked(r, c, 0)  # the ruin is passable
                        upkeep.clear_unit(self.views, base.team, r, c)
                        self._base_fell = True
        self._wrecks = []

    @staticmethod
    def _collide_bullets(bullets: list[Bullet]) -> None:
        """Opposing bullets on the same tile, or that swapped tiles this sub-step, destroy each other."""
        flying = [b for b in bullets if b.alive]
        for i, a in enumerate(flying):
            for b in flying[i + 1:]:
                if a.team == b.team or not (a.alive and b.alive):
                    continue
                same = a.row == b.row and a.col == b.col
                swapped = a.row == b.prev_row and a.col == b.prev_col and b.row == a.prev_row and b.col == a.prev_col
                if same or swapped:
                    a.alive = b.alive = False

    def _hit_at(self, b: Bullet) -> None:
        """Stop bullet ``b`` if its tile holds a wall, tank or base, applying the damage."""
        r, c = b.row, b.col
        terrain = self.terrain_rows[r][c]
        if terrain == STONE:
            b.alive = False
        elif terrain == BRICK:
            b.alive = False
            self._wrecks.append((r, c))
        elif self.tank_at[r][c] >= 0:
            b.alive = False
            self._damage_tank(self.tanks[self.tank_at[r][c]], b)
        else:
            for base in self.bases:
                if base.row == r and base.col == c and (base.alive or (r, c) in self._wrecks):
                    b.alive = False
                    self._damage_base(base, b)

    def _damage_tank(self, target: Tank, b: Bullet) -> None:
        enemy = target.team != b.team
        if not target.alive or not (enemy or self.rules.friendly_fire):
            return  # a wreck, or a friendly tank: the bullet just stops
        rules, rewards = self.rules, self._rewards
        damage = min(b.damage, target.hp)  # HP never goes below 0
        target.hp -= damage
        rewards[target.index] += rules.reward_damage_taken * damage
        if enemy:
            rewards[b.owner] += rules.reward_damage * damage
        if target.hp <= 0:
            target.hp = 0.0
            target.alive = False
            target.respawn_wait = rules.respawn_delay
            self.tank_destroyed = True
            self._wrecks.append((target.row, target.col))
            rewards[target.index] += rules.reward_death
            if enemy:
                rewards[b.owner] += rules.reward_kill

    def _damage_base(self, base: Base, b: Bullet) -> None:
        enemy = base.team != b.team
        if not base.alive or not (enemy or self.rules.friendly_fire):
            return
        damage = min(b.damage, base.hp)
        base.hp -= damage
        if enemy:
            self._rewards[b.owner] += self.rules.reward_base_damage * damage
            if self.rules.reward_base_damage_taken:
                for tank in self.tanks:
                    if tank.team == base.team and tank.in_game:
                        self._rewards[tank.index] += self.rules.reward_base_damage_taken * damage
        if base.hp <= 0:
            base.hp = 0.0
            base.alive = False
            self._base_lost[base.team] = True
            self._wrecks.append((base.row, base.col))
            if enemy:
                self._rewards[b.owner] += self.rules.reward_base_destroyed

    def _loss_reason(self, team: int) -> str | None:
        """Why ``team`` has lost ("base_destroyed" or "tanks_destroyed"), None if it has not."""
        rules = self.rules
        if rules.win_destroy_base and self._base_lost[team]:
            return "base_destroyed"
        if rules.win_destroy_tanks and not self._live_per_team[team]:
            return "tanks_destroyed"
        return None

    def _check_outcome(self) -> None:
        rules, rewards = self.rules, self._rewards
        if len(self.teams_present) == 2:
            red_lost, blue_lost = self._loss_reason(0), self._loss_reason(1)  # a reason (truthy) or None
            if red_lost or blue_lost:
                self.over = True
                self.winner = -1 if red_lost and blue_lost else (1 if red_lost else 0)
                # both lost at once: a base destroyed is the one named
                self.end_reason = "base_destroyed" if "base_destroyed" in (red_lost, blue_lost) else "tanks_destroyed"
            elif self.step_count >= self.max_steps:
                self.winner = -1  # time is up: a draw
            if self.winner is not None:
                for tank in self.tanks:
                    if tank.in_game:
                        if self.winner == -1:
                            rewards[tank.index] += rules.reward_draw
                        else:
                            rewards[tank.index] += rules.reward_win if tank.team == self.winner else rules.reward_loss
        if not self.live_tanks and not self._waiting and not self.over:
            self.over = True
            self.end_reason = "tanks_destroyed"
        elif self.step_count >= self.max_steps and not self.over:
            self.end_reason = "time_up"


def _blocked_sides_at(blocked: list[list[int]], row: int, col: int) -> tuple[int, int, int, int]:
    """1 where ``blocked`` (``Game.blocked``: padded by one tile) blocks the way out of tile (row, col) up,
    right, down and left, 0 where it is free."""
    r, c = row + 1, col + 1
    return blocked[r - 1][c], blocked[r][c + 1], blocked[r + 1][c], blocked[r][c - 1]


def _manhattan_distances(scenario: Scenario, point: tuple[int, int]) -> np.ndarray:
    """int64 (height, width): Manhattan distance in tiles from every tile to ``point``."""
    rows, cols = np.arange(scenario.height)[:, None], np.arange(scenario.width)[None, :]
    return np.abs(rows - point[0]) + np.abs(cols - point[1])


def path_distances(scenario: Scenario, point: tuple[int, int], bases) -> np.ndarray:
    """int64 (height, width): length in tiles of the shortest 4-neighbour path from every tile to
    ``point`` that crosses no stone wall and none of the tiles ``bases`` (the bases' tiles; the
    defending bot adds the bricks, which are passable otherwise: a tank can shoot them away);
    ``height * width`` on tiles from which no such path reaches ``point``."""
    height, width = scenario.height, scenario.width
    walls = (scenario.terrain == STONE).tolist()
    for where in bases:
        if where is not None:  # a team without a base
            walls[where[0]][where[1]] = True
    distance = [[height * width] * width for _ in range(height)]
    distance[point[0]][point[1]] = 0
    frontier = [point]
    while frontier:  # breadth first: every tile of the next ring is one tile further
        ring = []
        for r, c in frontier:
            step = distance[r][c] + 1
            for nr, nc in ((r - 1, c), (r, c + 1), (r + 1, c), (r, c - 1)):
                if 0 <= nr < height and 0 <= nc < width and not walls[nr][nc] and distance[nr][nc] > step:
                    distance[nr][nc] = step
                    ring.append((nr, nc))
        frontier = ring
    return np.array(distance, dtype=np.int64)


def masked_move(move_x: float, move_y: float, free) -> tuple[float, float]:
    """The paper's action mask, the one place it is written: ``(move_x, move_y)`` with the
    component pointing into a blocked direction set to 0; ``free`` (up, right, down, left, as
    :meth:`Game.move_mask` and ``infos[agent]["action_mask"]``) is truthy where moving is allowed.
    ``TankEnv(apply_action_mask=True)`` and ``MoveMaskedBox.sample(mask)`` apply it."""
    if (move_x > 0 and not free[RIGHT]) or (move_x < 0 and not free[LEFT]):
        move_x = 0.0
    if (move_y > 0 and not free[UP]) or (move_y < 0 and not free[DOWN]):
        move_y = 0.0
    return move_x, move_y


def checked_seed(seed, where: str) -> int | None:
    """``seed`` as a python int (or None); raise naming ``where`` (e.g. ``"reset(seed=...)"``).

    The one seed policy of the package: None, or a whole number >= 0 given as a python or
    numpy integer. A bool is no seed (``True`` would quietly be seed 1), nor is a float or text.
    """
    if seed is None:
        return None
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)):
        raise TypeError(f"{where}: a seed is None or a whole number >= 0, got {seed!r} ({type(seed).__name__})")
    if seed < 0:
        raise ValueError(f"{where}: a seed is None or a whole number >= 0, got {seed!r}")
    return int(seed)
