"""The bots that play as people do (``rush``, ``defend``) on hand-made maps, and the people's battle task."""

from __future__ import annotations

import numpy as np
import pytest
from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test

from tank import people_battle_v0
from tank.bots import DEFEND_RADIUS, DIFFICULTIES, ScriptedBot
from tank.env import TankEnv, shipped_scenario
from tank.game import LEFT, Game, path_distances
from tank.scenario import BRICK
from tank.tasks import TASKS
from tank.workbook import load_scenario

IDLE = [0.0, 0.0, -1.0]


def play(game: Game, bots: dict[int, ScriptedBot], steps: int, on_step=None) -> None:
    """Step ``game`` up to ``steps`` times: team -> bot drives that team, the other tanks stand idle;
    ``on_step(game, commands)`` after each step."""
    for _ in range(steps):
        if game.over or game.step_count >= game.max_steps:
            return
        commands = [list(IDLE) for _ in game.tanks]
        for team, bot in bots.items():
            mine = [tank.index for tank in game.tanks if tank.team == team]
            for index, command in zip(mine, bot.commands(game, mine)):
                commands[index] = list(command)
        game.step(commands)
        if on_step is not None:
            on_step(game, commands)


def blue_base(game: Game):
    return next(base for base in game.bases if base.team == 1)


# the blue tank is walled in by stone: nothing is ever in line with it
OPEN_MAP = """
SSS......
SBS......
SSS.b....
.........
.........
.........
.........
R.......r
"""


def test_the_rusher_takes_the_shortest_way_to_the_enemy_base_and_destroys_it(make_game):
    game = make_game(OPEN_MAP)
    base = blue_base(game)
    rusher = game.tanks[0]
    bases = [where for where in game.scenario.bases if where is not None]
    way = path_distances(game.scenario, (base.row, base.col), bases)[rusher.row, rusher.col]
    distances = []  # Manhattan distance to the base: on an open map the shortest path never grows it
    first_hit = []

    def watch(game, commands):
        distances.append(abs(rusher.row - base.row) + abs(rusher.col - base.col))
        if base.hp < base.max_hp and not first_hit:
            first_hit.append(game.step_count)

    play(game, {0: ScriptedBot("rush", seed=0)}, 60, watch)
    assert game.over and game.winner == 0 and game.end_reason == "base_destroyed"
    assert all(later <= earlier for earlier, later in zip(distances, distances[1:]))
    # next to the base after way - 1 moves at the latest, then the shot hits at once
    assert first_hit and first_hit[0] <= way
    assert game.step_count <= first_hit[0] + 4 * (base.max_hp - 1) + 4  # then a shot every fire_cooldown


BRICK_RING_MAP = """
SSS......
SBS.WWW..
SSS.WbW..
....WWW..
.........
R.......r
"""


def test_the_rusher_shoots_through_the_bricks_around_the_base(make_game):
    game = make_game(BRICK_RING_MAP)
    ring = [(1, 4), (1, 5), (1, 6), (2, 4), (2, 6), (3, 4), (3, 5), (3, 6)]
    assert all(game.terrain_rows[r][c] == BRICK for r, c in ring)
    play(game, {0: ScriptedBot("rush", seed=0)}, 80)
    assert game.over and game.winner == 0 and game.end_reason == "base_destroyed"
    assert any(game.terrain_rows[r][c] != BRICK for r, c in ring)  # the only shooter broke in


# a stone U between the rusher and the base: the straight line up is a dead end
DETOUR_MAP = """
SSS..b...
SBS......
SSS......
..SSSSS..
..S...S..
..S.R.S..
.........
........r
"""


def test_the_rusher_goes_around_stone_on_the_path_the_distance_tables_give(make_game):
    game = make_game(DETOUR_MAP)
    base = blue_base(game)
    bases = [where for where in game.scenario.bases if where is not None]
    table = path_distances(game.scenario, (base.row, base.col), bases).tolist()
    rusher = game.tanks[0]
    start = table[rusher.row][rusher.col]
    along = [start]
    play(game, {0: ScriptedBot("rush", seed=0)}, 60, lambda game, _: along.append(table[rusher.row][rusher.col]))
    assert game.over and game.winner == 0
    assert start > abs(rusher.row - base.row) + abs(rusher.col - base.col)  # the wall makes the way longer
    # every move shortens the path by one tile (a step without a move keeps it)
    assert all(earlier - later in (0, 1) for earlier, later in zip(along, along[1:]))


def test_the_rusher_fires_at_an_enemy_tank_in_line_on_its_path_and_not_at_one_off_it(make_game):
    # the way to the base runs right along row 2, then up column 4 and left along row 0
    corridor = """
b....
SSSS.
R.B..
.SSSS
....r
"""
    game = make_game(corridor)
    rusher, enemy = game.tanks
    assert ScriptedBot("rush", seed=0).command(game, 0) == (1.0, 0.0, 1.0)  # right, fire
    play(game, {0: ScriptedBot("rush", seed=0)}, 4)
    assert enemy.hp < enemy.max_hp
    # an enemy in line but off the way (the way goes up first): the rusher holds its fire and goes on
    game = make_game("b....\nSSSS.\n.....\n.SSSS\nR.B.r")
    assert ScriptedBot("rush", seed=0).command(game, 0) == (0.0, 1.0, -1.0)


DEFENCE_MAP = """
B.....b.....B
.............
....W.W.W....
.............
.S..SS.SS..S.
.............
......B......
.............
.............
..W..SSS..W..
.............
....WWWWW....
.....WrW.....
....R.R.R....
"""


@pytest.mark.parametrize("attacker", ["rush", "hard", "easy"])
@pytest.mark.parametrize("seed", [0, 1])
def test_the_defender_never_leaves_its_zone(make_game, attacker, seed):
    # tanks and base that outlast the round: the defenders are tested for all of it, under fire
    game = make_game(DEFENCE_MAP, {"max_steps": 400, "spawn_jitter": 1}, seed=seed,
                     tank={"hp": 1000.0}, base={"hp": 1000.0})
    red_base = next(base for base in game.bases if base.team == 0)
    zone = path_distances(game.scenario, (red_base.row, red_base.col), game.scenario.bases).tolist()
    defenders = [tank for tank in game.tanks if tank.team == 0]
    attackers = [tank for tank in game.tanks if tank.team == 1]
    assert all(zone[tank.row][tank.col] <= DEFEND_RADIUS for tank in defenders)

    def watch(game, commands):
        for tank in defenders:
            assert zone[tank.row][tank.col] <= DEFEND_RADIUS, (game.step_count, tank)

    play(game, {0: ScriptedBot("defend", seed=seed), 1: ScriptedBot(attacker, seed=seed)}, 400, watch)
    assert game.step_count == 400 and all(tank.alive for tank in game.tanks)
    if attacker != "easy":  # the attackers came in line, and the defenders fired on them
        assert sum(tank.max_hp - tank.hp for tank in attackers) > 0


def test_the_defender_fires_on_an_enemy_tank_in_line_and_not_through_stone(make_game):
    lane = """
.........
.........
.........
.........
.........
.b.......
.........
..B..R...
.....r...
"""
    game = make_game(lane)
    defender, enemy = game.tanks  # red at (7, 5) facing up; blue three tiles to its left, in its zone
    assert ScriptedBot("defend", seed=0).command(game, 0) == (-1.0, 0.0, 1.0)  # turn left, fire
    play(game, {0: ScriptedBot("defend", seed=0)}, 4)
    assert enemy.hp < enemy.max_hp
    walled = make_game(lane.replace("..B..R...", "..BS.R..."))
    assert ScriptedBot("defend", seed=0).command(walled, 0)[2] < 0
    facing = make_game(lane)
    facing.tanks[0].facing = LEFT  # already facing the enemy: it fires standing, no step toward it
    assert ScriptedBot("defend", seed=0).command(facing, 0) == (0.0, 0.0, 1.0)


def test_the_defender_takes_a_post_toward_the_enemy_and_holds_it(make_game):
    game = make_game(DEFENCE_MAP)
    red_base = next(base for base in game.bases if base.team == 0)
    zone = path_distances(game.scenario, (red_base.row, red_base.col), game.scenario.bases).tolist()
    enemy_base = blue_base(game)
    toward = path_distances(game.scenario, (enemy_base.row, enemy_base.col), game.scenario.bases).tolist()
    defenders = game.tanks[:3]
    start = [toward[t.row][t.col] for t in defenders]
    play(game, {0: ScriptedBot("defend", seed=0)}, 40)  # blue stands: nothing comes in line
    assert [t.alive for t in defenders] == [True] * 3
    assert all(toward[t.row][t.col] < before for t, before in zip(defenders, start))  # went forward
    assert all(zone[t.row][t.col] <= DEFEND_RADIUS for t in defenders)
    held = [(t.row, t.col) for t in defenders]
    play(game, {0: ScriptedBot("defend", seed=0)}, 20)
    assert [(t.row, t.col) for t in defenders] == held
    assert min(abs(a[0] - b[0]) + abs(a[1] - b[1]) for i, a in enumerate(held) for b in held[i + 1:]) >= 3


@pytest.mark.parametrize("kind", ["rush", "defend"])
def test_people_bots_draw_no_random_numbers_and_replay_from_a_seed(kind):
    scenario = load_scenario(shipped_scenario("people_battle.xlsx"))
    trails = []
    for _ in range(2):
        env = TankEnv(scenario, controlled_teams=("red",), bot_difficulty="hard")
        env.reset(seed=11)
        bot = ScriptedBot(kind, seed=5)
        before = bot.rng.bit_generator.state
        trail = []
        while env.agents:
            rows = [tank.index for tank in env.game.tanks if tank.agent in env.agents]
            commands = bot.commands(env.game, rows)
            env.step({agent: np.array(c, dtype=np.float32) for agent, c in zip(env.agents, commands)})
            trail.append([(t.row, t.col, t.hp) for t in env.game.tanks])
        assert bot.rng.bit_generator.state == before
        trails.append(trail)
    assert trails[0] == trails[1] and len(trails[0]) > 20


@pytest.mark.parametrize("kind", ["rush", "defend"])
def test_a_people_bot_s_commands_for_a_team_are_its_commands_one_tank_at_a_time(kind):
    games = [Game(load_scenario(shipped_scenario("people_battle.xlsx"))) for _ in range(2)]
    for game in games:
        game.reset(np.random.default_rng(3))
    together, one_by_one = ScriptedBot(kind, seed=5), ScriptedBot(kind, seed=5)
    everyone = list(range(games[0].n_tanks))
    while not games[0].over and games[0].step_count < 300:
        batch = together.commands(games[0], everyone)
        single = [one_by_one.command(games[1], i) for i in everyone]
        assert batch == single
        for game in games:
            game.step([list(c) for c in batch])


@pytest.mark.parametrize("kind", ["rush", "defend"])
def test_people_bots_drive_the_env_s_other_team(kind):
    assert kind in DIFFICULTIES
    parallel_api_test(people_battle_v0.parallel_env(bot_difficulty=kind), num_cycles=200)
    env = TankEnv(shipped_scenario("battle.xlsx"), bot_difficulty=kind)  # any map with bases
    env.reset(seed=0)
    for _ in range(10):  # red stands still: blue drives off to attack or to its posts
        env.step({agent: np.zeros(3, dtype=np.float32) for agent in env.agents})
    blue = [tank for tank in env.game.tanks if tank.team == 1]
    assert any((tank.row, tank.col) != spawn for tank, spawn in zip(blue, env.scenario.spawns[1]))


def test_the_people_s_battle_is_a_task():
    task = TASKS["people_battle"]
    assert (task.env_name, task.module, task.scenario) == ("tank_people_battle_v0", "tank.people_battle_v0",
                                                           "people_battle.xlsx")
    env = people_battle_v0.parallel_env()
    assert env.metadata["name"] == "tank_people_battle_v0" and env.scenario.name.startswith("people_battle")
    api_test(people_battle_v0.env(), num_cycles=100)
    parallel_seed_test(people_battle_v0.parallel_env, num_cycles=100)
