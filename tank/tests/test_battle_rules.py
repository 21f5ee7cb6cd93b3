"""What lets a battle team learn to attack and play either side: shaping toward the enemy base
(rule ``reward_base_distance``), the enemy-line bits (rule ``observe_lines``) and blue's mirrored
view (env option ``mirror_blue``)."""

from __future__ import annotations

import numpy as np
import pytest

from tank import battle_v0
from tank.env import TankEnv, shipped_scenario
from tank.observation import SLOT_WIDTH, STATUS_NAMES, ObservationBuilder
from tank.rules import ScenarioError
from tank.workbook import load_scenario

# joystick actions [move_x, move_y, shoot]
UP, RIGHT, DOWN, LEFT, STAY = (0, 1, -1), (1, 0, -1), (0, -1, -1), (-1, 0, -1), (0, 0, -1)

# red's tank below a stone wall, the blue base above it: straight up is no way there, the path
# goes around the wall's right end
BASE_BEHIND_WALL = """
b....
.....
SSS..
.R...
B...r
"""


def rewards_of(make_game, rules, moves) -> list[float]:
    game = make_game(BASE_BEHIND_WALL, {"reward_damage_taken": 0.0, **rules})
    red, blue = game.tanks[0].index, game.tanks[1].index
    rewards = []
    for move in moves:
        actions = [list(STAY), list(STAY)]
        actions[red] = list(move)
        rewards.append(game.step(np.array(actions, dtype=np.float32))[red])
    return rewards


def test_base_distance_shaping_follows_the_path_around_walls(make_game):
    rules = {"reward_base_distance": 1.0}
    # to (3,3), then up beside the wall: each move shortens the path (8 -> 4 tiles) ...
    assert rewards_of(make_game, {**rules, "path_distance": 1}, (RIGHT, RIGHT, UP, UP)) == [1.0] * 4
    # ... while the Manhattan distance to (0,0) first grows
    assert rewards_of(make_game, {**rules, "path_distance": 0}, (RIGHT, RIGHT, UP, UP)) == [-1.0, -1.0, 1.0, 1.0]
    assert rewards_of(make_game, {**rules, "path_distance": 1}, (LEFT, STAY, RIGHT)) == [-1.0, 0.0, 1.0]


def test_no_base_distance_shaping_by_default(make_game):
    game = make_game(BASE_BEHIND_WALL)
    assert game.rules.reward_base_distance == 0.0
    assert game.enemy_base_distance(game.tanks[0]) == 0
    assert rewards_of(make_game, {}, (RIGHT, RIGHT, UP)) == [0.0, 0.0, 0.0]


def test_each_team_is_shaped_toward_the_other_team_s_base(make_game):
    game = make_game(BASE_BEHIND_WALL, {"reward_base_distance": 1.0, "path_distance": 1})
    red, blue = game.tanks
    assert game.enemy_base_distance(red) == 8  # to the blue base at (0,0), around the wall
    assert game.enemy_base_distance(blue) == 4  # (4,0) to the red base at (4,4): along the bottom row


def shipped_battle(**options) -> TankEnv:
    """The shipped battle map with both teams controlled, every tank on its spawn cell (no ``spawn_jitter``)."""
    fixed_starts = load_scenario(shipped_scenario("battle.xlsx")).replace_rules(spawn_jitter=0)
    return battle_v0.parallel_env(scenario=fixed_starts, controlled_teams=("red", "blue"), **options)


def test_mirrored_blue_on_the_mirrored_map_sees_what_red_sees():
    # battle.xlsx is mirrored top to bottom and the teams start mirrored: at the start each blue tank's
    # mirrored observation is the mirror red tank's
    env = shipped_battle(mirror_blue=True)
    observations, infos = env.reset(seed=0)
    layout = env.observation_layout
    for k in range(3):
        red, blue = observations[f"red_{k}"], observations[f"blue_{k}"]
        np.testing.assert_allclose(blue, red, atol=1e-6)  # 1 - row rounds differently from row
        np.testing.assert_array_equal(infos[f"blue_{k}"]["action_mask"], infos[f"red_{k}"]["action_mask"])
    # without the option blue's tanks are numbered top down: the tank at (2, 10) is blue_2, not blue_0
    plain, _ = shipped_battle().reset(seed=0)
    _, plain_image = layout.split(plain["blue_2"])
    _, mirrored_image = layout.split(observations["blue_0"])
    np.testing.assert_array_equal(mirrored_image, plain_image[:, ::-1])
    assert not np.allclose(plain["blue_2"], observations["blue_0"])


def test_mirrored_blue_moves_up_the_mirrored_map():
    env = shipped_battle(mirror_blue=True)
    observations, _ = env.reset(seed=0)
    blue, red = env.game.tanks[4], env.game.tanks[1]  # blue_1 at (0, 0), red_1 at (20, 0)
    start = blue.row, red.row
    actions = {agent: np.array(STAY, dtype=np.float32) for agent in env.agents}
    actions["red_1"] = actions["blue_1"] = np.array(UP, dtype=np.float32)  # "up" in each one's own view
    observations, *_ = env.step(actions)
    assert (blue.row, red.row) == (start[0] + 1, start[1] - 1)  # blue went down the map, red up
    np.testing.assert_allclose(observations["blue_1"], observations["red_1"], atol=1e-6)


def test_mirrored_status_and_facing_swap_up_and_down():
    env = shipped_battle(mirror_blue=True)
    env.reset(seed=0)
    builder = env._observations
    layout = env.observation_layout
    observation = np.zeros((1, layout.size), dtype=np.float32)
    features, _ = layout.split(observation)
    features[0, 1, :] = [1, 1, 0.25, 0.5, 0.5, -0.25, 1, 0, 0, 0, 0]  # own tank facing up
    status = features[0, -1]
    status[:5] = [1, 0, 0, 1, 0.5]  # blocked up and left, half the episode left
    status[6:10] = [1, 1, 0, 0]  # enemies in line up and right
    mirrored, _ = layout.split(builder.mirror(observation.copy()))
    np.testing.assert_allclose(mirrored[0, 1], [1, 1, 0.75, 0.5, -0.5, -0.25, 0, 0, 1, 0, 0])
    assert dict(zip(STATUS_NAMES, mirrored[0, -1][:10])) == {
        "blocked_up": 0, "blocked_right": 0, "blocked_down": 1, "blocked_left": 1, "time_left": 0.5, "stalled": 0,
        "enemy_line_up": 0, "enemy_line_right": 1, "enemy_line_down": 1, "enemy_line_left": 0}
    assert mirrored[0, 0].tolist() == [0.0] * SLOT_WIDTH  # an absent unit stays all zeros


def test_mirror_blue_is_refused_unless_a_flag():
    with pytest.raises(TypeError, match="mirror_blue"):
        shipped_battle(mirror_blue="yes")


def test_the_keyboard_and_the_bot_still_steer_blue_by_the_map_when_its_view_is_mirrored():
    from tank.controllers import BotController, MapFrameController, PolicyController
    from tank.lineup import build_controllers

    env = shipped_battle(mirror_blue=True)
    env.reset(seed=0)

    def up_policy(agent, observation_space, action_space):
        return lambda observation: np.array(UP, dtype=np.float32)

    controllers, _ = build_controllers(env, mode="bvb", seed=0, policies={"red": (up_policy, "up")})
    assert all(isinstance(controllers[f"red_{k}"], PolicyController) for k in range(3))
    assert all(isinstance(controllers[f"blue_{k}"], MapFrameController) for k in range(3))
    bot = controllers["blue_0"].inner
    assert isinstance(bot, BotController) and controllers["blue_0"].name == "bot:easy"
    # the wrapper sends the bot's map-frame action with move_y turned, which the env turns back
    bot.bot.rng = np.random.default_rng(1)
    twin = BotController("easy", seed=0)
    twin.bot.rng = np.random.default_rng(1)
    np.testing.assert_array_equal(controllers["blue_0"].act("blue_0", None, env.game),
                                  twin.act("blue_0", None, env.game) * np.array([1, -1, 1], dtype=np.float32))
    plain_env = shipped_battle()
    plain_env.reset(seed=0)
    plain, _ = build_controllers(plain_env, mode="bvb", seed=0)
    assert not any(isinstance(c, MapFrameController) for c in plain.values())


def test_spawn_jitter_starts_tanks_near_their_spawns_on_free_tiles():
    from tank.views import UNIT_LAYER
    from tank.scenario import EMPTY

    scenario = load_scenario(shipped_scenario("battle.xlsx"))
    assert scenario.rules.spawn_jitter == 2  # the shipped battle map varies its starts
    spawns = [tile for team in (0, 1) for tile in scenario.spawns[team]]
    env = battle_v0.parallel_env()
    starts = []
    for seed in range(30):
        env.reset(seed=seed)
        game, pad = env.game, env.game.pad
        tiles = [(tank.row, tank.col) for tank in game.tanks]
        starts.append(tiles)
        assert len(set(tiles)) == len(tiles)
        for (r, c), (r0, c0), tank in zip(tiles, spawns, game.tanks):
            assert abs(r - r0) + abs(c - c0) <= 2
            assert scenario.terrain[r, c] == EMPTY and (r, c) not in scenario.bases
            assert game.tank_at[r][c] == tank.index
        for team in (0, 1):  # the red view's unit layers mark exactly the team's tanks and base
            marked = set(zip(*np.nonzero(game.views[0, UNIT_LAYER + team, pad:-pad, pad:-pad])))
            expected = {(t.row, t.col) for t in game.tanks if t.team == team} | {scenario.bases[team]}
            assert marked == expected
    assert all(len({tiles[i] for tiles in starts}) > 1 for i in range(len(spawns)))  # the starts vary
    env.reset(seed=3)
    again = [(tank.row, tank.col) for tank in env.game.tanks]
    assert again == starts[3]  # and repeat under a seed
    plain = battle_v0.parallel_env(scenario=scenario.replace_rules(spawn_jitter=0))  # without it: on the spawn cells
    plain.reset(seed=3)
    assert [(tank.row, tank.col) for tank in plain.game.tanks] == spawns


# red's tank in the middle: a blue tank straight up with an empty tile between, the blue base to the
# left, a blue tank straight down behind a brick, a brick to the right with nothing behind it
ENEMIES_AROUND = """
..B..
.....
b.R.W
..W..
..B.r
"""
LINE_BITS = slice(STATUS_NAMES.index("enemy_line_up"), STATUS_NAMES.index("enemy_line_left") + 1)


def enemy_line_bits(game) -> list[float]:
    builder = ObservationBuilder(game.scenario)
    red = next(tank.index for tank in game.tanks if tank.team == 0)
    status_at = builder.layout.slot_offset("status")
    return builder.observe(game, [red])[0, status_at : status_at + SLOT_WIDTH][LINE_BITS].tolist()


def test_enemy_line_bits_mark_enemy_tanks_and_base_with_no_wall_between(make_game):
    game = make_game(ENEMIES_AROUND, {"observe_status": 1, "observe_lines": 1})
    assert enemy_line_bits(game) == [1.0, 0.0, 0.0, 1.0]  # up: the tank; left: the base; down: behind the brick
    red = next(tank for tank in game.tanks if tank.team == 0)
    actions = np.array([(0, -1, 1) if tank is red else STAY for tank in game.tanks], dtype=np.float32)
    game.step(actions)  # red turns down and shoots the brick away
    assert game.terrain_rows[3][2] == 0 and red.row == 2
    assert enemy_line_bits(game) == [1.0, 0.0, 1.0, 1.0]
    # the hard bot fires on the same lines: the first enemy it sees in line is the tank up the column
    assert game.clear_line(red, 0, 2) == 0 and game.clear_line(red, 2, 4) == 1 and game.clear_line(red, 1, 3) is None


def test_enemy_line_bits_need_the_status_slot_and_are_zero_without_their_rule(make_game, make_scenario):
    with pytest.raises(ScenarioError, match="observe_lines is 1 but observe_status is 0"):
        make_scenario(ENEMIES_AROUND, rules={"observe_lines": 1})
    assert enemy_line_bits(make_game(ENEMIES_AROUND, {"observe_status": 1})) == [0.0, 0.0, 0.0, 0.0]
