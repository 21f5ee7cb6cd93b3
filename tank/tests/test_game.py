"""Game rules on small hand-made maps."""

from __future__ import annotations

import numpy as np
import pytest

from tank.game import DEAD_ZONE, action_direction, masked_move
from tank.game import DOWN as D
from tank.game import LEFT as L
from tank.game import RIGHT as R
from tank.game import UP as U
from tank.observation import ObservationBuilder
from tank.scenario import BRICK, EMPTY
from tank.workbook import load_scenario

# joystick actions [move_x, move_y, shoot]
UP, RIGHT, DOWN, LEFT = (0, 1, -1), (1, 0, -1), (0, -1, -1), (-1, 0, -1)
FIRE = (0, 0, 1)


def act(game, **per_agent) -> np.ndarray:
    """Action matrix for ``game`` with the named tanks' actions (the others stay still)."""
    matrix = np.zeros((game.n_tanks, 3), dtype=np.float32)
    names = [t.agent for t in game.tanks]
    for agent, action in per_agent.items():
        matrix[names.index(agent)] = action
    return matrix


def fire(direction):
    return (direction[0], direction[1], 1.0)


def test_action_direction_joystick():
    assert action_direction(0.0, 0.0) is None
    assert action_direction(DEAD_ZONE - 0.01, -(DEAD_ZONE - 0.01)) is None
    assert action_direction(DEAD_ZONE, 0.0) == R
    assert action_direction(-0.5, 0.4) == L
    assert action_direction(0.2, 0.9) == U  # move_y > 0 is up
    assert action_direction(0.1, -0.31) == D
    assert action_direction(0.5, -0.5) == R  # a tie goes to the horizontal axis


def test_tank_moves_one_tile_and_walls_block(make_game):
    game = make_game(
        """
.....
.R.W.
.S...
.....
....B
"""
    )
    red = game.tanks[0]
    game.step(act(game, red_0=RIGHT))
    assert (red.row, red.col, red.facing) == (1, 2, R)
    game.step(act(game, red_0=RIGHT))  # brick ahead: turns, stays
    assert (red.row, red.col) == (1, 2)
    game.step(act(game, red_0=UP))
    game.step(act(game, red_0=UP))  # map edge
    assert (red.row, red.col, red.facing) == (0, 2, U)
    game.step(act(game, red_0=LEFT))  # to (0, 1)
    game.step(act(game, red_0=DOWN))  # to (1, 1)
    game.step(act(game, red_0=DOWN))  # stone at (2, 1): faces down, stays
    assert (red.row, red.col, red.facing) == (1, 1, D)


def test_tanks_never_share_a_tile(make_game):
    game = make_game(
        """
R.B..
.....
.....
.....
.....
"""
    )
    red, blue = game.tanks
    game.step(act(game, red_0=LEFT, blue_0=RIGHT))  # (red into the map edge, blue to (0, 3))
    game.step(act(game, blue_0=LEFT))
    game.step(act(game, red_0=RIGHT))
    assert (red.col, blue.col) == (1, 2)
    game.step(act(game, red_0=RIGHT, blue_0=DOWN))  # blue leaves, but red may not enter a tile held at step start
    assert (red.col, blue.row, blue.col) == (1, 1, 2)


def test_a_contested_tile_goes_to_one_claimant_drawn_with_the_seed(make_game):
    winners = []
    for seed in range(12):
        game = make_game("R.B..\n.....\n.....\n.....\n.....", seed=seed)
        red, blue = game.tanks
        game.step(act(game, red_0=RIGHT, blue_0=LEFT))  # both want (0, 1): one of them gets it
        assert sorted((red.col, blue.col)) in ([0, 1], [1, 2]) and red.col != blue.col
        winner = "red" if red.col == 1 else "blue"
        winners.append(winner)
        again = make_game("R.B..\n.....\n.....\n.....\n.....", seed=seed)
        again.step(act(again, red_0=RIGHT, blue_0=LEFT))
        assert again.tanks[0].col == red.col  # the same seed, the same winner
    assert set(winners) == {"red", "blue"}  # both win sometimes: not the first in the list


def test_move_interval(make_game):
    game = make_game("R....\n.....\n.....\n.....\n....B", tank={"move_interval": 2})
    red = game.tanks[0]
    cols = []
    for _ in range(4):
        game.step(act(game, red_0=RIGHT))
        cols.append(red.col)
    assert cols == [1, 1, 2, 2]


def test_cooldown_and_bullet_speed(make_game):
    game = make_game("R....\n.....\n.....\n.....\n.....\n.....\n.....\n.....\n.....\n....B", tank={"fire_cooldown": 3})
    red = game.tanks[0]
    game.step(act(game, red_0=(0, -1, 1)))  # moves down to (1, 0), then fires down
    assert [(b.row, b.col) for b in game.bullets] == [(3, 0)]  # 2 tiles in its first step
    assert red.cooldown == 2
    shots = [True]
    for _ in range(6):
        game.step(act(game, red_0=FIRE))
        shots.append(any(b.row == 3 for b in game.bullets))  # only a bullet fired this step is at row 3
    assert shots == [True, False, False, True, False, False, True]  # every fire_cooldown = 3 steps


def test_bullet_destroys_brick_and_stone_stops_it(make_game):
    game = make_game(
        """
R.W.S.
......
......
......
......
.....B
"""
    )
    game.step(act(game, red_0=fire(RIGHT)))  # moves to (0,1), bullet hits the brick at (0,2)
    assert game.terrain[0, 2] == EMPTY and not game.bullets
    assert game.layers[1, 12, 14] == 0.0 and game.move_mask(0)[R] == 1
    for _ in range(6):  # the default cooldown of 4 lets it fire again at the 4th step
        game.step(act(game, red_0=FIRE))
    assert game.terrain[0, 4] != EMPTY and not game.bullets  # stone survives
    assert (game.tanks[0].row, game.tanks[0].col) == (0, 1)


def test_damage_kill_and_rewards(make_game):
    rules = {"reward_damage": 0.5, "reward_kill": 3.0, "reward_damage_taken": -0.25, "reward_death": -2.0,
             "reward_win": 10.0, "reward_loss": -10.0, "win_destroy_tanks": 1}
    game = make_game("R.B..\n.....\n.....\n.....\n.....", rules=rules, tank={"hp": 2.0, "bullet_damage": 1.5})
    red, blue = game.tanks
    rewards = game.step(act(game, red_0=fire(RIGHT)))
    assert blue.hp == 0.5
    assert rewards == pytest.approx([0.5 * 1.5, -0.25 * 1.5])
    for _ in range(4):
        rewards = game.step(act(game, red_0=FIRE))
    assert blue.hp == 0.0 and not blue.alive  # 1.5 damage on 0.5 HP: HP stops at 0
    assert game.tank_at[blue.row][blue.col] == -1
    # 0.5 HP of damage, the kill, and the win for red; blue: damage taken and death (no loss: it is dead)
    assert rewards == pytest.approx([0.5 * 0.5 + 3.0 + 10.0, -0.25 * 0.5 - 2.0])
    assert game.over and game.winner == 0


def test_friendly_fire_off_and_on(make_game):
    text = "R.R..\n.....\n.....\n.....\n....B"
    game = make_game(text)
    game.step(act(game, red_0=fire(RIGHT)))
    assert game.tanks[1].hp == game.tanks[1].max_hp and not game.bullets
    game = make_game(text, rules={"friendly_fire": 1})
    game.step(act(game, red_0=fire(RIGHT)))
    assert game.tanks[1].hp < game.tanks[1].max_hp


@pytest.mark.parametrize("collide", [1, 0])
def test_opposing_bullets_collide(make_game, collide):
    game = make_game("R.....B\n.......\n.......\n.......\n.......", rules={"bullets_collide": collide},
                     tank={"bullet_speed": 1})
    game.tanks[0].facing, game.tanks[1].facing = R, L
    game.step(act(game, red_0=FIRE, blue_0=FIRE))  # bullets at cols 1 and 5
    for _ in range(6):
        game.step(act(game))
    damaged = [t.hp < t.max_hp for t in game.tanks]
    assert damaged == ([False, False] if collide else [True, True])


def test_base_destruction_wins(make_game):
    game = make_game("R.b..\n.....\n.....\n.....\nB...r", rules={"reward_base_destroyed": 4.0, "reward_win": 1.0},
                     base={"hp": 1.0})
    rewards = game.step(act(game, red_0=fire(RIGHT)))
    assert not game.bases[1].alive and game.over and game.winner == 0
    assert rewards[0] == pytest.approx(0.2 * 1.0 + 4.0 + 1.0) and rewards[1] == pytest.approx(-5.0)
    assert game.blocked[1][3] == 0  # the ruin is passable


def test_every_tank_of_a_team_feels_an_attack_on_its_base(make_game):
    # blue's base at (0, 2), in line ahead of the red tank; the two blue tanks far away
    rules = {"reward_base_damage_taken": -0.5, "win_destroy_base": 1, "reward_loss": 0.0, "reward_win": 0.0}
    game = make_game("R.b..\n.....\n.....\nB....\nB...r", rules=rules, base={"hp": 3.0})
    rewards = game.step(act(game, red_0=fire(RIGHT)))  # one HP off blue's base
    assert game.bases[1].hp == 2.0
    assert rewards == pytest.approx([0.2, -0.5, -0.5])  # red: reward_base_damage; each blue tank: the rule
    game = make_game("R.b..\n.....\n.....\nB....\nB...r", rules={**rules, "reward_base_damage_taken": 0.0},
                     base={"hp": 3.0})
    assert game.step(act(game, red_0=fire(RIGHT))) == pytest.approx([0.2, 0.0, 0.0])


def test_draw_at_time_limit(make_game):
    game = make_game("R....\n.....\n.....\n.....\n....B", rules={"max_steps": 3, "reward_draw": -0.5})
    for _ in range(2):
        assert game.step(act(game)) == [0.0, 0.0]
    assert game.step(act(game)) == [-0.5, -0.5]
    assert game.truncated and not game.over and game.winner == -1
    with pytest.raises(RuntimeError, match="reset"):
        game.step(act(game))


def test_scoring_point_touch_and_respawn(make_game):
    game = make_game("RP..P\n.....\n..P..\n.....\n.....", rules={"active_points": 1, "reward_point": 2.0,
                                                                "reward_point_distance": 0.1}, seed=1)
    game.points[:] = [(0, 1)]
    game._point_distance[0] = 1
    rewards = game.step(act(game, red_0=RIGHT))
    assert rewards[0] == pytest.approx(2.0 + 0.1 * 1)
    assert game.points[0] in [(0, 4), (2, 2)]
    expected = min(abs(0 - r) + abs(1 - c) for r, c in game.points)
    rewards = game.step(act(game, red_0=LEFT))  # one tile away from the new point
    assert rewards[0] == pytest.approx(0.1 * (expected - (expected + 1)))


def test_point_respawns_on_a_free_candidate(make_game):
    for seed in range(10):
        game = make_game("RP.B.\n.....\n...P.\n..P..\n.....", rules={"active_points": 2}, seed=seed)
        game.points[:] = [(0, 1), (3, 2)]
        game.step(act(game, red_0=RIGHT))
        assert sorted(game.points) == [(2, 3), (3, 2)]  # not the collected tile, not an active point


def test_a_point_on_every_candidate_is_refused(make_scenario):
    """Otherwise a collected point could not move and a tank on it would score at every step."""
    from tank.game import Game

    scenario = make_scenario("RP..P\n.....\n..P..\n.....\n.....", rules={"active_points": 2})
    with pytest.raises(ValueError, match="active_points is 3 but the map has 3 point candidates"):
        Game(scenario.replace_rules(active_points=3))  # a Scenario changed in code, past the workbook check


def test_a_huge_bullet_speed_flies_like_one_that_crosses_the_map(make_game):
    """A bullet leaves a 7 x 7 map within 7 tiles, so speed 10**7 must play exactly like 7
    (and one step must not run ten million sub-steps)."""
    text = "..B....\n.W.S...\n.......\n...W..b\n.......\n.S...W.\nr...R.."
    rng = np.random.default_rng(0)
    fast = make_game(text, tank={"bullet_speed": 10**7, "fire_cooldown": 1})
    crossing = make_game(text, tank={"bullet_speed": 7, "fire_cooldown": 1})
    start_terrain = [row[:] for row in fast.terrain_rows]
    hits = 0
    for _ in range(60):
        actions = rng.uniform(-1, 1, (2, 3)).astype(np.float32)
        assert fast.step(actions) == crossing.step(actions)
        assert [(t.row, t.col, t.hp) for t in fast.tanks] == [(t.row, t.col, t.hp) for t in crossing.tanks]
        assert fast.terrain_rows == crossing.terrain_rows and np.array_equal(fast.views, crossing.views)
        hits += sum(t.hp < 3 for t in fast.tanks) + (fast.terrain_rows != start_terrain)
        if fast.over:
            break
    assert hits  # bullets did hit something


def test_move_mask_and_masked_action(make_game):
    game = make_game("SR...\n.W...\n.....\n.....\n....B")
    mask = game.move_mask(0)
    assert mask.tolist() == [0, 1, 0, 0]  # up: edge, right: free, down: brick, left: stone
    assert masked_move(-0.9, -0.5, mask) == (0.0, 0.0)
    assert masked_move(0.9, -0.5, mask) == (0.9, 0.0)
    assert masked_move(0.9, 0.5, [1, 1, 1, 1]) == (0.9, 0.5)


def _sides_from_the_map(game, row: int, col: int) -> list[int]:
    """1 where the map blocks the way out of (row, col) (up, right, down, left), read from the terrain and the
    bases themselves: the reference for the game's blocked sides and move masks."""
    live_bases = {(base.row, base.col) for base in game.bases if base.alive}
    terrain = game.terrain
    sides = []
    for dr, dc in ((-1, 0), (0, 1), (1, 0), (0, -1)):
        r, c = row + dr, col + dc
        on_map = 0 <= r < game.height and 0 <= c < game.width
        sides.append(int(not on_map or terrain[r, c] != EMPTY or (r, c) in live_bases))
    return sides


def test_blocked_sides_and_move_masks_follow_the_map_as_bricks_and_bases_fall(make_game):
    game = make_game(
        """
W.W..W.b
.R.W..W.
W..W.W.W
.W..R.W.
..W.W..W
W.B.W.W.
.W..W..r
W..W.B.W
"""
    )
    rng = np.random.default_rng(3)
    bricks_at_start, changed = int((game.terrain == BRICK).sum()), False
    for _ in range(150):
        if game.over or game.truncated:
            break
        game.step(rng.uniform(-1, 1, (game.n_tanks, 3)).astype(np.float32))
        live = [tank.index for tank in game.tanks if tank.alive]
        expected = [_sides_from_the_map(game, game.tanks[i].row, game.tanks[i].col) for i in live]
        tiles = [game.tanks[i].row * game.width + game.tanks[i].col for i in live]
        assert [list(game.blocked_sides_by_tile[tile]) for tile in tiles] == expected  # what the status slot reads
        assert (1 - game.move_masks(live)).tolist() == expected
        assert [list(1 - game.move_mask(i)) for i in live] == expected
        changed = changed or (game.terrain == BRICK).sum() < bricks_at_start
    assert changed  # bricks fell during the test, so the tables were updated


def test_observation_image_is_centred_and_off_map_is_stone(make_game):
    game = make_game("R.W..\n.....\n..S..\n.....\n....B")
    builder = ObservationBuilder(game.scenario)
    red_obs, blue_obs = builder.observe(game, [0, 1])
    features, image = builder.layout.split(red_obs)
    stone, brick, friends, enemies = image[0], image[1], image[2], image[3]
    assert friends[12, 12] == 1 and friends.sum() == 1
    assert enemies[12 + 4, 12 + 4] == 1 and enemies.sum() == 1
    assert brick[12, 14] == 1 and stone[14, 14] == 1
    assert stone[11, 12] == 1 and stone[12, 11] == 1  # off the map
    assert stone[12:17, 12:17].sum() == 1  # the map itself has one stone tile
    _, blue_image = builder.layout.split(blue_obs)
    assert blue_image[2, 12, 12] == 1 and blue_image[3, 8, 8] == 1  # channels follow the observer's team
    own, enemy = features[builder.layout.slot_offset("friendly_tanks") // 11], features[-1]
    assert own[:6].tolist() == [1, 1, 0, 0, 0, 0] and own[6:10].tolist() == [0, 0, 1, 0]
    assert enemy[:6].tolist() == [1, 1, 1, 1, 1, 1]


def test_point_slots_are_nearest_first_in_tiles(make_game):
    # 5 x 13 map, the tank at (0, 0): (2, 0) is 2 tiles away and (0, 3) is 3, although (0, 3) is
    # nearer in normalised units (3 / 12 against 2 / 4): the order counts tiles
    game = make_game("R..P.........\n.............\nP............\nP............\n............P",
                     rules={"active_points": 2})
    builder = ObservationBuilder(game.scenario)
    points = slice(builder.layout.slot_offset("points") // 11, None)

    def slot_tiles(active):
        game.points[:] = active
        features, _ = builder.layout.split(builder.observe(game, [0])[0])
        slots = features[points]
        np.testing.assert_allclose(slots[:, 4:6], slots[:, 2:4])  # the tank is at (0, 0): relative = absolute
        return [(round(r * 4), round(c * 12)) for r, c in slots[:, 2:4]]

    assert slot_tiles([(0, 3), (2, 0)]) == [(2, 0), (0, 3)]
    assert slot_tiles([(2, 0), (0, 3)]) == [(2, 0), (0, 3)]
    assert slot_tiles([(4, 12), (0, 3)]) == [(0, 3), (4, 12)]
    # both 3 tiles away: a tie keeps the order of game.points
    assert slot_tiles([(0, 3), (3, 0)]) == [(0, 3), (3, 0)]
    assert slot_tiles([(3, 0), (0, 3)]) == [(3, 0), (0, 3)]


def test_bullets_show_in_observation(make_game):
    game = make_game("R....\n.....\n.....\n.....\n.....\n.....\n....B", tank={"bullet_speed": 1})
    game.tanks[0].facing = D
    game.step(act(game, red_0=FIRE))
    builder = ObservationBuilder(game.scenario)
    _, image = builder.layout.split(builder.observe(game, [0])[0])
    assert image[4, 13, 12] == 1 and image[4].sum() == 1 and image[5].sum() == 0
    state = builder.state(game)
    assert state.shape == (builder.state_size,)
    assert game.terrain[1, 0] == EMPTY and game.terrain.dtype == np.int8 and BRICK == 1


def test_hard_bot_turns_to_an_enemy_in_line_and_fires(make_game):
    from tank.bots import ScriptedBot

    game = make_game("R...B\n.....\n..S..\n.....\n....b")
    action = ScriptedBot("hard", seed=0).act(game, 1)  # blue at (0, 4), red straight left
    assert action.dtype == np.float32 and action.tolist() == [-1.0, 0.0, 1.0]
    game = make_game("R.S.B\n.....\n.....\n.....\n.....")  # stone between: no shot, approach instead
    assert ScriptedBot("hard", seed=0).act(game, 1)[2] < 0


def test_bots_beat_random_play_and_hard_wins_faster():
    from tank import battle_v0

    wins, steps = {}, {}
    for difficulty in ("easy", "hard"):
        env = battle_v0.parallel_env(bot_difficulty=difficulty)
        rng = np.random.default_rng(0)
        wins[difficulty] = steps[difficulty] = 0
        for episode in range(6):
            env.reset(seed=episode)
            while env.agents:
                env.step({a: rng.uniform(-1, 1, 3).astype(np.float32) for a in env.agents})
            wins[difficulty] += env.game.winner == 1
            steps[difficulty] += env.game.step_count
    assert wins["hard"] == 6 and wins["easy"] >= 4
    assert steps["hard"] * 2 < steps["easy"]


@pytest.mark.parametrize("difficulty", ["easy", "hard"])
def test_a_bot_s_commands_for_a_team_are_its_commands_one_tank_at_a_time(difficulty):
    """``commands`` lists the enemies once per team; the decisions and the random draws are those of
    ``command`` called tank by tank, so a whole episode plays out the same."""
    from tank.bots import ScriptedBot
    from tank.env import shipped_scenario
    from tank.game import Game

    games = [Game(load_scenario(shipped_scenario("battle.xlsx"))) for _ in range(2)]
    for game in games:
        game.reset(np.random.default_rng(3))
    together, one_by_one = ScriptedBot(difficulty, seed=5), ScriptedBot(difficulty, seed=5)
    everyone = list(range(games[0].n_tanks))  # both teams: enemies listed for each
    while not games[0].over and games[0].step_count < 300:
        batch = together.commands(games[0], everyone)
        assert batch == [one_by_one.command(games[1], i) for i in everyone]
        for game in games:
            game.step([list(command) for command in batch])
    assert games[0].step_count > 20 and [t.hp for t in games[0].tanks] == [t.hp for t in games[1].tanks]


def test_unknown_bot_difficulty():
    from tank.bots import ScriptedBot

    with pytest.raises(ValueError, match="difficulty 'expert'"):
        ScriptedBot("expert")
