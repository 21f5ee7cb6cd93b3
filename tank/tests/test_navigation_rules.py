"""The rules that help a policy navigate: path-distance shaping and the own-status slot."""

from __future__ import annotations

import numpy as np
import pytest

from tank.game import Game
from tank.observation import SLOT_WIDTH, STATUS_NAMES, ObservationBuilder
from tank.rules import STALL_STEPS, ScenarioError

# joystick actions [move_x, move_y, shoot]
UP, RIGHT, DOWN, LEFT, STAY = (0, 1, -1), (1, 0, -1), (0, -1, -1), (-1, 0, -1), (0, 0, -1)

# the tank below a stone wall, the only candidate above it: straight up is blocked, the path goes
# around the wall's right end. Two candidates so that one point can be active.
WALL_MAP = """
P....
.....
SSS..
.R...
....P
"""


def game_on(make_scenario, text, rules, points=None) -> Game:
    """A reset game on ``text``; with ``points``, the first seed whose draw puts them on the map."""
    game = Game(make_scenario(text, rules={"active_points": 1, **rules}))
    for seed in range(100):
        game.reset(np.random.default_rng(seed))
        if points is None or game.points == list(points):
            return game
    raise AssertionError(f"no seed below 100 draws the points {points}")


def step(game, action) -> float:
    return game.step(np.array([action], dtype=np.float32))[0]


def test_path_distance_goes_around_stone_and_through_brick(make_scenario):
    manhattan = game_on(make_scenario, WALL_MAP, {"path_distance": 0})
    path = game_on(make_scenario, WALL_MAP, {"path_distance": 1})
    point = (0, 0)
    assert manhattan.point_distance(point, 3, 1) == 4
    # (3,1) -> (3,2) -> (3,3) -> (2,3) -> (1,3) -> (1,2) -> (1,1) -> (1,0) -> (0,0): 8 tiles around the wall
    assert path.point_distance(point, 3, 1) == 8
    assert path.point_distance(point, 1, 1) == 2  # above the wall both measures agree
    bricks = game_on(make_scenario, WALL_MAP.replace("SSS", "WWW"), {"path_distance": 1})
    assert bricks.point_distance(point, 3, 1) == 4  # a brick can be shot away: it is no detour


def test_path_distance_of_an_enclosed_tile_is_height_times_width(make_scenario):
    enclosed = """
P....
.....
SSS..
.RS..
SSS.P
"""
    game = game_on(make_scenario, enclosed, {"path_distance": 1})
    assert game.point_distance((0, 0), 3, 1) == 25
    assert game.point_distance((4, 4), 3, 1) == 25


def test_path_shaping_rewards_the_detour_that_manhattan_shaping_punishes(make_scenario):
    rules = {"reward_point": 0.0, "reward_point_distance": 1.0}
    for path_distance, expected in ((0, [-1.0, -1.0, 1.0, 1.0]), (1, [1.0, 1.0, 1.0, 1.0])):
        game = game_on(make_scenario, WALL_MAP, {**rules, "path_distance": path_distance}, points=[(0, 0)])
        rewards = [step(game, move) for move in (RIGHT, RIGHT, UP, UP)]  # to (3,3), then up beside the wall
        assert rewards == expected, path_distance


def nearest_point(game, builder=None) -> tuple[int, int]:
    builder = builder or ObservationBuilder(game.scenario)
    features, _ = builder.layout.split(builder.observe(game, [0]))
    row, col = features[0, builder.layout.slot_offset("points") // SLOT_WIDTH, 2:4]
    return round(row * (game.height - 1)), round(col * (game.width - 1))


def test_points_are_ordered_by_the_rule_s_distance(make_scenario):
    # from the tank at (3,1): (0,0) is 4 tiles Manhattan and 8 by path, (4,4) is 4 either way
    two_points = {"active_points": 2}
    for path_distance in (0, 1):
        for points in ([(0, 0), (4, 4)], [(4, 4), (0, 0)]):
            game = game_on(make_scenario, WALL_MAP.replace("P....\n.....", "P....\n...P."),
                           {**two_points, "path_distance": path_distance}, points=points)
            # Manhattan: a tie, the order of game.points stays; path: (4,4) is nearer
            assert nearest_point(game) == (points[0] if not path_distance else (4, 4)), (path_distance, points)


# a stone wall with a base (1 HP) in its gap: the way across goes around the wall's right end
# until the base falls, then over its ruin
RUIN_RULES = {"path_distance": 1, "win_destroy_base": 0, "reward_point": 0.0, "reward_base_damage": 0.0,
              "reward_base_destroyed": 0.0}
SHOOT = (0, 0, 1)


def ruin_game(make_scenario, text, rules, points=None) -> Game:
    """A reset game on ``text`` with 1-HP bases; with ``points``, the first seed that draws them."""
    game = Game(make_scenario(text, rules={**RUIN_RULES, **rules}, base={"hp": 1.0}))
    for seed in range(100):
        game.reset(np.random.default_rng(seed))
        if points is None or game.points == list(points):
            return game
    raise AssertionError(f"no seed below 100 draws the points {points}")


def play(game, actions) -> list[float]:
    """The red tank's (index 0) reward of each step of ``actions`` (one per tank)."""
    return [game.step(np.array(step_actions, dtype=np.float32))[0] for step_actions in actions]


def test_point_distances_follow_a_base_that_falls(make_scenario):
    text = """
P....P
......
SSb...
..R...
......
B....P
"""
    game = ruin_game(make_scenario, text, {"active_points": 2, "reward_point_distance": 1.0},
                     points=[(5, 5), (0, 0)])
    builder = ObservationBuilder(game.scenario)  # one builder throughout: what it keeps must follow the fall
    assert game.point_distance((0, 0), 3, 2) == 7  # around the wall
    assert game.point_distance((0, 0), 2, 2) == 36  # the standing base: no way through it
    assert nearest_point(game, builder) == (5, 5)  # 5 tiles, (0, 0) is 7
    rewards = play(game, [(SHOOT, STAY)])  # the red tank shoots the blue base down
    assert not game.bases[0].alive
    assert game.point_distance((0, 0), 3, 2) == 5 and game.point_distance((0, 0), 2, 2) == 4  # over the ruin
    rewards += play(game, [(UP, STAY)])  # onto the ruin
    assert nearest_point(game, builder) == (0, 0)  # 4 tiles up and left; (5, 5) is 6
    rewards += play(game, [(UP, STAY), (UP, STAY), (LEFT, STAY)])
    # one tile nearer each step, as the rule's 1.0 per tile says: no spike on the ruin (it was 36 tiles away)
    assert rewards == [0.0, 1.0, 1.0, 1.0, 1.0]
    game.reset(np.random.default_rng(0))  # the base stands again
    assert game.point_distance((0, 0), 2, 2) == 36


def test_base_distances_follow_a_base_that_falls(make_scenario):
    # blue shoots the red base in the wall's gap; red then drives over the ruin toward the blue base
    text = """
b.....
......
SSr.R.
..B...
......
......
"""
    game = ruin_game(make_scenario, text, {"reward_base_distance": 1.0})
    assert game.enemy_base_distance(game.tanks[0]) == 6
    rewards = play(game, [(STAY, SHOOT), (LEFT, STAY), (LEFT, STAY), (UP, STAY)])
    assert [base.alive for base in game.bases] == [False, True]
    assert rewards == [0.0, 1.0, 1.0, 1.0]  # (2,4) -> (2,3) -> the ruin (2,2) -> (1,2): 6 -> 5 -> 4 -> 3 tiles


def test_status_slot_holds_the_blocked_bits_of_the_mask_and_the_time_left(make_scenario):
    text = """
.....
.SW..
.SR..
..S..
....P
"""
    game = Game(make_scenario(text, rules={"observe_status": 1, "max_steps": 10}))
    game.reset(np.random.default_rng(0))
    builder = ObservationBuilder(game.scenario)
    assert builder.layout.slots[-1] == ("status", 1)
    offset = builder.layout.slot_offset("status")
    blocked = [(1, 0, 1, 1), (0, 0, 0, 0), (0, 0, 0, 1), (0, 0, 1, 0), (1, 0, 1, 0)]  # up, right, down, left
    for steps_done, (move, expected) in enumerate(zip((STAY, RIGHT, DOWN, DOWN, LEFT), blocked)):
        if steps_done:
            step(game, move)
        status = builder.observe(game, [0])[0, offset : offset + SLOT_WIDTH]
        np.testing.assert_array_equal(status[:4], 1 - game.move_mask(0))  # the mask's bits, inverted
        # the whole slot: without observe_stall / observe_lines their columns stay 0, and the relative
        # columns the other slots carry do not leak into it
        stalled_and_lines = [0.0] * (len(STATUS_NAMES) - 5)
        padding = [0.0] * (SLOT_WIDTH - len(STATUS_NAMES))
        np.testing.assert_array_equal(
            status, np.array([*expected, (10 - steps_done) / 10, *stalled_and_lines, *padding], dtype=np.float32))


def test_without_the_rules_the_observation_is_the_paper_s(make_scenario):
    game = Game(make_scenario(WALL_MAP, rules={"active_points": 1}))
    assert [kind for kind, _ in ObservationBuilder(game.scenario).layout.slots] == ["friendly_tanks", "points"]


def test_stall_count_grows_while_a_tank_stands_and_restarts_when_it_moves(make_scenario):
    text = """
.....
.SR..
..S..
.....
....P
"""
    game = Game(make_scenario(text, rules={"observe_status": 1, "observe_stall": 1, "max_steps": 40}))
    game.reset(np.random.default_rng(0))
    builder = ObservationBuilder(game.scenario)
    stalled_at = builder.layout.slot_offset("status") + STATUS_NAMES.index("stalled")

    def stalled():
        return builder.observe(game, [0])[0, stalled_at]

    assert stalled() == 0.0  # at the reset
    # into stone (left), into stone (down), stand, up a tile, into the map edge, right a tile
    counts = []
    for move in (LEFT, DOWN, STAY, UP, UP, RIGHT):
        step(game, move)
        counts.append(stalled())
    assert (game.tanks[0].row, game.tanks[0].col) == (0, 3)
    assert counts == [np.float32(n / STALL_STEPS) for n in (1, 2, 3, 0, 1, 0)]
    # it goes on growing past 1 (20 steps) while the tank stands: a stuck policy's input does not stop changing
    for _ in range(25):
        step(game, STAY)
    assert stalled() == np.float32(25 / STALL_STEPS)


def test_stall_count_needs_the_status_slot_and_is_zero_without_its_rule(make_scenario):
    with pytest.raises(ScenarioError, match="observe_stall is 1 but observe_status is 0"):
        make_scenario(WALL_MAP, rules={"observe_stall": 1})
    game = Game(make_scenario(WALL_MAP, rules={"observe_status": 1}))
    game.reset(np.random.default_rng(0))
    builder = ObservationBuilder(game.scenario)
    for _ in range(3):
        step(game, STAY)
    assert builder.observe(game, [0])[0, builder.layout.slot_offset("status") + STATUS_NAMES.index("stalled")] == 0.0
