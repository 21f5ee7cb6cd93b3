"""Scripted bots that drive tanks not controlled from outside (and "bot" players in the play tool).

* ``easy``: wanders (keeps a random direction for a while, picks a new one when blocked)
  and fires, half of the time, when an enemy is straight ahead with no wall between.
* ``hard``: fires whenever an enemy is in line with no wall between (turning to it);
  otherwise heads for the nearest enemy tank or base, shooting bricks out of its way.
* ``rush``: plays as a person who attacks: takes the shortest path to the enemy base (around stone
  and bases, :func:`tank.game.path_distances`), shoots the bricks on it and an enemy tank in line
  ahead on it, and shoots the base once it is in line. Without an enemy base it plays as ``hard``.
* ``defend``: plays as a person who guards: holds a post in the zone of tiles at most
  :data:`DEFEND_RADIUS` tiles of path from its own base (the zone's tiles nearest the enemy base, one
  post per tank, :data:`POST_SPACING` apart), fires on an enemy tank in a clear line (standing if it
  faces it, else turning to it where the turn keeps it in the zone: a tank turns by driving), and
  drives at an enemy tank inside the zone. It never leaves the zone once in it (one that starts
  outside drives in first) and never shoots bricks (they cover its base): it keeps to ways around
  them. Without its own base it plays as ``hard``.

``rush`` and ``defend`` draw no random numbers: given the game, their actions are fixed.
"""

from __future__ import annotations

import numpy as np

from .game import COL_STEP, DOWN, LEFT, RIGHT, ROW_STEP, UP, Base, Game, Tank, checked_seed, path_distances
from .scenario import BRICK, EMPTY

LEVELS = ("easy", "hard")  # the difficulty levels, weakest first (the bots a training evaluation plays)
PEOPLE_STYLES = ("rush", "defend")  # bots that play as people do
DIFFICULTIES = LEVELS + PEOPLE_STYLES  # every kind of bot: what the env, tank.play and --opponent take
DEFAULT_DIFFICULTY = "easy"  # the level of a bot when none is named
# the defender's zone: tiles at most this many tiles of path from its own base. Five is a few tiles more
# than a base's ring of bricks, so the zone has room for a post per tank of a team of three, yet a
# defender never goes half way to the enemy (docs/tank.md, "Bots that play as people do")
DEFEND_RADIUS = 5
POST_SPACING = 3  # least Manhattan distance between two defenders' posts: each covers lines of its own
# joystick action [move_x, move_y] for each facing, and (0, 0) for None: stand (and keep the facing);
# move_y > 0 is up
_STICK = {UP: (0.0, 1.0), RIGHT: (1.0, 0.0), DOWN: (0.0, -1.0), LEFT: (-1.0, 0.0), None: (0.0, 0.0)}
_IDLE = (0.0, 0.0, 0.0)
# _tie_order's orders, [in the bottom half of the map]: toward the middle row first
_MIDDLE_FIRST = ((DOWN, RIGHT, UP, LEFT), (UP, RIGHT, DOWN, LEFT))


class ScriptedBot:
    """A rule-based tank driver: ``bot.act(game, tank_index)`` -> float32 (3,) action."""

    def __init__(self, difficulty: str = DEFAULT_DIFFICULTY, seed: int | None = None):
        if difficulty not in DIFFICULTIES:
            raise ValueError(f"unknown bot difficulty {difficulty!r} (known: {', '.join(DIFFICULTIES)})")
        self.difficulty = difficulty
        self.rng = np.random.default_rng(checked_seed(seed, "ScriptedBot(seed=...)"))
        self._heading: dict[int, int] = {}
        self._routes = _Routes()
        self._drive = {"easy": self._wander, "hard": self._hunt, "rush": self._rush, "defend": self._defend}[difficulty]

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
            direction, shoot = self._drive(game, tank, enemies)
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
        for direction in _toward(tank, target):
            ahead = _ahead(game, tank, direction)
            if ahead == BRICK:
                return direction, True  # shoot the brick out of the way
            if _free(game, tank, direction):
                return direction, False
        return int(self.rng.integers(4)), self.rng.random() < 0.2

    def _rush(self, game: Game, tank: Tank, enemies: list[tuple[int, int]]) -> tuple[int | None, bool]:
        base = _base(game, tank.team, enemy=True)
        if base is None:
            return self._hunt(game, tank, enemies)
        line = game.clear_line(tank, base.row, base.col)
        if line is not None:
            return line, True
        direction = _downhill(game, tank, self._routes.table(game, (base.row, base.col)))
        if direction is None:
            return None, False  # no path to the base
        # what blocks the path: a brick on the next tile, an enemy tank in line ahead (enemies: the base
        # is not in line, so every line found is a tank's)
        blocked = _ahead(game, tank, direction) == BRICK or direction in _lines(game, tank, enemies)
        return direction, blocked

    def _defend(self, game: Game, tank: Tank, enemies: list[tuple[int, int]]) -> tuple[int | None, bool]:
        base = _base(game, tank.team, enemy=False)
        if base is None:
            return self._hunt(game, tank, enemies)
        zone = self._routes.table(game, (base.row, base.col))
        inside = zone[tank.row][tank.col] <= DEFEND_RADIUS

        def keeps(direction: int) -> bool:  # a command that way leaves the tank in the zone (or outside it)
            return not inside or _stays(game, tank, direction, zone)

        tanks = _tanks_only(game, enemies)
        lines = _lines(game, tank, tanks)
        if tank.facing in lines:
            return None, True  # stand and fire: no step needed to turn
        for line in _tie_order(game, tank):
            if line in lines and keeps(line):
                return line, True
        intruders = [tile for tile in tanks if zone[tile[0]][tile[1]] <= DEFEND_RADIUS]
        if intruders:
            for direction in _toward(tank, _nearest(tank, intruders)):
                if _open(game, tank, direction) and keeps(direction):
                    return direction, False
        post = self._routes.posts(game, tank.team)[_rank_in_team(game, tank)]
        return _downhill(game, tank, self._routes.table(game, post, through_bricks=False), keeps), False


class _Routes:
    """What the path-following bots measure once per scenario: :func:`tank.game.path_distances` to the
    tiles they steer for (as ``[row][col]`` lists), and the defenders' posts per team."""

    def __init__(self) -> None:
        self._scenario = None
        self._tables: dict[tuple[tuple[int, int], bool], list[list[int]]] = {}
        self._posts: dict[int, list[tuple[int, int]]] = {}

    def _for(self, game: Game) -> None:
        if game.scenario is not self._scenario:
            self._scenario, self._tables, self._posts = game.scenario, {}, {}

    def table(self, game: Game, tile: tuple[int, int], through_bricks: bool = True) -> list[list[int]]:
        """Path distance from every tile to ``tile`` around stone and every base, and around the map's
        bricks too unless ``through_bricks`` (then they count as passable: a tank shoots them away)."""
        self._for(game)
        table = self._tables.get((tile, through_bricks))
        if table is None:
            sc = game.scenario
            walls = [where for where in sc.bases if where is not None]
            if not through_bricks:
                walls += [(int(r), int(c)) for r, c in np.argwhere(sc.terrain == BRICK)]
            table = self._tables[tile, through_bricks] = path_distances(sc, tile, walls).tolist()
        return table

    def posts(self, game: Game, team: int) -> list[tuple[int, int]]:
        """The post of each tank of ``team`` (in spawn order). Posts are the empty tiles of the base's zone
        nearest the enemy base by path (the farthest from their own base where there is none), the nearer
        to their own base first on a tie, each at least POST_SPACING from the others, that a tank reaches
        from its spawn without crossing bricks; each post in turn goes to the tank whose spawn is nearest
        to it that way (a tank that reaches none holds its spawn). A mirrored map gets mirrored posts."""
        self._for(game)
        posts = self._posts.get(team)
        if posts is None:
            sc = game.scenario
            zone = self.table(game, sc.bases[team])
            enemy = sc.bases[1 - team]
            toward = self.table(game, enemy) if enemy is not None else [[-d for d in row] for row in zone]
            spawns = sc.spawns[team]
            # the ways from each spawn around bricks (a path one way is a path back)
            ways = [self.table(game, spawn, through_bricks=False) for spawn in spawns]
            nowhere = sc.height * sc.width  # path_distances' value where no path leads
            candidates = sorted(
                ((r, c) for r in range(sc.height) for c in range(sc.width)
                 if zone[r][c] <= DEFEND_RADIUS and sc.terrain[r, c] == EMPTY and (r, c) not in sc.bases
                 and any(way[r][c] < nowhere for way in ways)),
                key=lambda tile: (toward[tile[0]][tile[1]], zone[tile[0]][tile[1]], tile[1]),
            )
            chosen: list[tuple[int, int]] = []
            for tile in candidates:
                if all(abs(tile[0] - r) + abs(tile[1] - c) >= POST_SPACING for r, c in chosen):
                    chosen.append(tile)
            posts = list(spawns)
            unassigned = set(range(len(spawns)))
            for k in range(len(spawns) if chosen else 0):
                r, c = chosen[k % len(chosen)]
                nearest = min(unassigned,
                              key=lambda i: (ways[i][r][c], spawns[i][1], zone[spawns[i][0]][spawns[i][1]]))
                unassigned.discard(nearest)
                if ways[nearest][r][c] < nowhere:
                    posts[nearest] = (r, c)
            self._posts[team] = posts
        return posts


def _ahead(game: Game, tank: Tank, direction: int) -> int | None:
    """Terrain code of the next tile in ``direction``, None off the map."""
    r, c = tank.row + ROW_STEP[direction], tank.col + COL_STEP[direction]
    if 0 <= r < game.height and 0 <= c < game.width:
        return game.terrain_rows[r][c]
    return None


def _free(game: Game, tank: Tank, direction: int) -> bool:
    """No wall, base or map edge in the way (tanks do not count: they move)."""
    return bool(game.free_directions(tank)[direction])


def _open(game: Game, tank: Tank, direction: int) -> bool:
    """:func:`_free`, and no tank on the next tile now: a command that way moves the tank."""
    r, c = tank.row + ROW_STEP[direction], tank.col + COL_STEP[direction]
    return _free(game, tank, direction) and game.tank_at[r][c] < 0


def _stays(game: Game, tank: Tank, direction: int, zone: list[list[int]]) -> bool:
    """A command in ``direction`` leaves ``tank`` within DEFEND_RADIUS of ``zone``: the next tile is in the
    zone, or the tank cannot enter it this step (a wall, base, tank or the edge: it only turns)."""
    if not _open(game, tank, direction):
        return True
    return zone[tank.row + ROW_STEP[direction]][tank.col + COL_STEP[direction]] <= DEFEND_RADIUS


def _downhill(game: Game, tank: Tank, table: list[list[int]], allowed=None) -> int | None:
    """The direction of the neighbour tile nearest by ``table`` (a path distance) among those nearer than
    the tank's own tile and ``allowed`` (a predicate on directions), or None (at the target, or stuck).
    A neighbour held by a team mate goes last (the tank waits behind it only when no other neighbour is
    nearer); ties go to the tank's facing, then :func:`_tie_order`."""
    here = table[tank.row][tank.col]
    best, best_key = None, None
    for direction in (tank.facing, *_tie_order(game, tank)):
        r, c = tank.row + ROW_STEP[direction], tank.col + COL_STEP[direction]
        if not (0 <= r < game.height and 0 <= c < game.width) or table[r][c] >= here:
            continue
        if allowed is not None and not allowed(direction):
            continue
        other = game.tank_at[r][c]
        key = (other >= 0 and game.tanks[other].team == tank.team, table[r][c])
        if best_key is None or key < best_key:
            best, best_key = direction, key
    return best


def _tie_order(game: Game, tank: Tank) -> tuple[int, int, int, int]:
    """The four directions in the order a path-following bot breaks ties: toward the middle row, right,
    away from the middle row, left; so both teams of a map mirrored top to bottom choose alike."""
    return _MIDDLE_FIRST[tank.row * 2 >= game.height - 1]


def _toward(tank: Tank, target: tuple[int, int]) -> list[int]:
    """The directions that bring ``tank`` nearer to ``target`` (Manhattan): the longer axis first (the
    vertical one on a tie)."""
    dr, dc = target[0] - tank.row, target[1] - tank.col
    vertical = (abs(dr), DOWN if dr > 0 else UP)
    horizontal = (abs(dc), RIGHT if dc > 0 else LEFT)
    by_distance = (vertical, horizontal) if vertical[0] >= horizontal[0] else (horizontal, vertical)
    return [direction for delta, direction in by_distance if delta]


def _enemies(game: Game, team: int) -> list[tuple[int, int]]:
    """Tiles of ``team``'s live enemy tanks, then of its live enemy base."""
    enemies = [(other.row, other.col) for other in game.live_tanks if other.team != team]
    enemies += [(base.row, base.col) for base in game.bases if base.alive and base.team != team]
    return enemies


def _tanks_only(game: Game, enemies: list[tuple[int, int]]) -> list[tuple[int, int]]:
    """The tank tiles of :func:`_enemies`' list (without the base's)."""
    return [tile for tile in enemies if game.tank_at[tile[0]][tile[1]] >= 0]


def _base(game: Game, team: int, enemy: bool) -> Base | None:
    """The live base of ``team`` (``enemy``: of its enemy), None if there is none."""
    owner = 1 - team if enemy else team
    return next((base for base in game.bases if base.team == owner and base.alive), None)


def _rank_in_team(game: Game, tank: Tank) -> int:
    """``tank``'s place among its team's tanks (0 for the first), live or not."""
    return sum(other.team == tank.team for other in game.tanks[: tank.index])


def _nearest(tank: Tank, tiles: list[tuple[int, int]]) -> tuple[int, int] | None:
    """The first of ``tiles`` at the smallest Manhattan distance from ``tank``, None if there are none."""
    row, col = tank.row, tank.col
    nearest, nearest_distance = None, None
    for tile in tiles:  # a loop, not min(key=...): one call fewer per tile
        distance = abs(tile[0] - row) + abs(tile[1] - col)
        if nearest_distance is None or distance < nearest_distance:
            nearest, nearest_distance = tile, distance
    return nearest


def _lines(game: Game, tank: Tank, tiles: list[tuple[int, int]]) -> list[int]:
    """The direction of each of ``tiles`` on a :meth:`Game.clear_line` from ``tank``, in ``tiles``' order."""
    return list(game.lines_to(tank, tiles))


def _enemy_in_line(game: Game, tank: Tank, enemies: list[tuple[int, int]]) -> int | None:
    """Direction of the first of ``enemies`` on a :meth:`Game.clear_line` from ``tank``, or None
    (:func:`_lines`' first, without looking further: the hard bot asks every step)."""
    return next(game.lines_to(tank, enemies), None)
