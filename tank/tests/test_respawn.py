"""Rule respawn_delay: a destroyed tank returns to its spawn cell and stays an agent while it waits."""

from __future__ import annotations

import copy

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

from tank.env import TankEnv
from tank.game import DOWN, RIGHT
from tank.recording import EpisodeRecorder

FIRE = (0.0, 0.0, 1.0)  # fire where the tank faces, without turning or moving
STAND = (0.0, 0.0, -1.0)
LEFT, RIGHT_, DOWN_ = (-1.0, 0.0, -1.0), (1.0, 0.0, -1.0), (0.0, -1.0, -1.0)

# red at (0, 0), blue at (0, 2) on its spawn cell, a second blue tank at (4, 4); the bases are far away
DUEL = "R.B..\n.....\n.....\n.....\nr.b.B"


def actions(game, **per_agent) -> np.ndarray:
    """An action matrix for ``game``: the named tanks' actions, the others stand."""
    matrix = np.tile(np.array(STAND, dtype=np.float32), (game.n_tanks, 1))
    for agent, action in per_agent.items():
        matrix[[t.agent for t in game.tanks].index(agent)] = action
    return matrix


def destroy(game, shooter: str, facing: int, target: str) -> None:
    """``shooter`` turns to ``facing`` and fires until ``target`` (one HP, in line) falls."""
    tanks = {t.agent: t for t in game.tanks}
    tanks[shooter].facing = facing
    for _ in range(10):
        game.step(actions(game, **{shooter: FIRE}))
        if not tanks[target].alive:
            return
    raise AssertionError(f"{target} was never destroyed")


def test_a_destroyed_tank_returns_to_its_spawn_after_the_delay(make_game):
    game = make_game("R...B\n.....\n.....\n.....\nr.b.B", rules={"respawn_delay": 3, "win_destroy_tanks": 1},
                     tank={"hp": 1.0})
    blue = game.tanks[1]
    game.step(actions(game, blue_0=LEFT))
    assert (blue.row, blue.col) == (0, 3)
    destroy(game, "red_0", RIGHT, "blue_0")
    assert not game.over  # blue_1 stands
    assert blue.respawn_wait == 3 and blue not in game.live_tanks and game.tank_at[0][3] == -1
    for wait_left in (2, 1):
        game.step(actions(game, blue_0=(-1.0, 0.0, 1.0)))  # ignored: blue is waiting
        assert not blue.alive and blue.respawn_wait == wait_left
        assert not [b for b in game.bullets if b.team == 1]
    game.step(actions(game))
    # back on its spawn cell, whole, facing the middle of the map, ready, on the map and in the views
    assert blue.alive and (blue.row, blue.col) == (0, 4) == blue.spawn and blue.hp == blue.max_hp
    assert blue.facing == DOWN and blue.cooldown == 0 and blue.move_wait == 0 and blue.respawn_wait == 0
    assert game.tank_at[0][4] == blue.index and blue in game.live_tanks
    blue_units = game.views[1][2, game.pad:-game.pad, game.pad:-game.pad]
    assert blue_units[0, 4] == 1 and blue_units[0, 3] == 0
    assert game.move_mask(blue.index).tolist() == [0, 0, 1, 1]


def test_a_returning_tank_waits_while_its_spawn_cell_is_held(make_game):
    game = make_game(DUEL, rules={"respawn_delay": 1}, tank={"hp": 1.0})
    red, blue = game.tanks[:2]
    destroy(game, "red_0", RIGHT, "blue_0")
    game.step(actions(game, red_0=RIGHT_))  # red onto (0, 1); blue's cell is free: it returns
    assert (red.row, red.col) == (0, 1) and blue.alive and (blue.row, blue.col) == (0, 2)

    game = make_game(DUEL, rules={"respawn_delay": 2}, tank={"hp": 1.0})
    red, blue = game.tanks[:2]
    destroy(game, "red_0", RIGHT, "blue_0")
    game.step(actions(game, red_0=RIGHT_))  # red to (0, 1)
    game.step(actions(game, red_0=RIGHT_))  # red onto blue's spawn cell as the wait ends
    assert (red.row, red.col) == (0, 2) and not blue.alive and blue.respawn_wait == 1
    game.step(actions(game))
    assert not blue.alive  # the cell is still held
    game.step(actions(game, red_0=DOWN_))  # red drives off it: moves come first, so blue returns this step
    assert (red.row, red.col) == (1, 2) and blue.alive and (blue.row, blue.col) == (0, 2)


def test_without_the_rule_a_destroyed_tank_stays_out(make_game):
    game = make_game(DUEL, rules={"win_destroy_tanks": 0}, tank={"hp": 1.0})
    blue = game.tanks[1]
    destroy(game, "red_0", RIGHT, "blue_0")
    for _ in range(20):
        game.step(actions(game))
    assert not blue.alive and blue.respawn_wait == 0 and game.tank_at[0][2] == -1


def test_a_team_whose_tanks_are_all_destroyed_at_once_loses_with_returns(make_game):
    game = make_game("R.B..\n.....\n.....\n.....\nr...b", rules={"respawn_delay": 5, "win_destroy_tanks": 1},
                     tank={"hp": 1.0})
    destroy(game, "red_0", RIGHT, "blue_0")
    assert game.over and game.winner == 0 and game.end_reason == "tanks_destroyed"


def test_every_tank_still_in_the_game_gets_the_end_reward(make_game):
    rewards_off = {key: 0.0 for key in ("reward_death", "reward_damage_taken", "reward_base_damage",
                                        "reward_base_destroyed", "reward_damage", "reward_kill")}
    rules = {"respawn_delay": 50, "win_destroy_tanks": 0, "reward_win": 4.0, "reward_loss": -3.0, **rewards_off}
    # blue's base below blue's spawn cell, red's in the bottom left corner
    game = make_game("R.B..\n..b..\n.....\n.....\nr....", rules=rules, tank={"hp": 1.0}, base={"hp": 1.0})
    blue = game.tanks[1]
    destroy(game, "red_0", RIGHT, "blue_0")
    game.step(actions(game, red_0=RIGHT_))  # red to (0, 1)
    game.step(actions(game, red_0=RIGHT_))  # red to (0, 2), above blue's base
    game.tanks[0].facing = DOWN
    rewards = game.step(actions(game, red_0=FIRE))  # still cooling down from the first shot
    assert not game.over
    rewards = game.step(actions(game, red_0=FIRE))  # the base falls
    assert game.over and game.winner == 0 and not blue.alive
    assert rewards == pytest.approx([4.0, -3.0])  # blue, waiting to return, is still in the game


def test_shaping_does_not_count_the_jump_home(make_game):
    rules = {"respawn_delay": 1, "win_destroy_tanks": 0, "reward_base_distance": 1.0, "reward_death": 0.0,
             "reward_damage_taken": 0.0, "reward_damage": 0.0, "reward_kill": 0.0}
    # blue starts at (0, 2), red's base is at (4, 0): blue's way to it goes down
    game = make_game("..B..\n.....\nR....\n.....\nr...b", rules=rules, tank={"hp": 1.0})
    blue = game.tanks[1]
    assert game.step(actions(game, blue_0=DOWN_))[1] == 1.0  # one tile nearer red's base
    assert game.step(actions(game, blue_0=DOWN_))[1] == 1.0
    assert (blue.row, blue.col) == (2, 2)  # in red's row
    destroy(game, "red_0", RIGHT, "blue_0")
    assert game.step(actions(game))[1] == 0.0  # it returns: four tiles further from red's base, not shaped
    assert blue.alive and (blue.row, blue.col) == (0, 2)
    assert game.step(actions(game))[1] == 0.0  # standing at home: the distance starts again from there
    assert game.step(actions(game, blue_0=DOWN_))[1] == 1.0


def test_the_env_keeps_a_waiting_tank_as_an_agent(make_scenario):
    stand = np.array(STAND, np.float32)
    fire_right = np.array((1.0, 0.0, 1.0), np.float32)  # turn right (and move) and fire
    scenario = make_scenario("R.B..\n.....\n.....\n.....\nr...b", rules={"respawn_delay": 2, "win_destroy_tanks": 1},
                             tank={"hp": 1.0})
    env = TankEnv(scenario, controlled_teams=("red", "blue"))
    env.reset(seed=0)
    env.step({"red_0": fire_right, "blue_0": stand})
    assert env.agents == []  # blue's only tank fell: blue has lost, returns or not

    env = TankEnv(make_scenario(DUEL, rules={"respawn_delay": 2, "win_destroy_tanks": 1}, tank={"hp": 1.0}),
                  controlled_teams=("red", "blue"))
    env.reset(seed=0)
    _, rewards, terminations, truncations, _ = env.step({"red_0": fire_right, "blue_0": stand, "blue_1": stand})
    assert not env.game.tanks[1].alive and not env.game.over and rewards["blue_0"] < 0
    assert env.agents == ["red_0", "blue_0", "blue_1"] and not any(terminations.values())
    assert not any(truncations.values())
    observations, *_ = env.step(dict.fromkeys(env.agents, stand))
    own_slot = env.observation_layout.slot_offset("friendly_tanks")  # the own tank first: "alive" reads 0
    assert not env.game.tanks[1].alive and observations["blue_0"][own_slot] == 0.0
    assert observations["blue_1"][own_slot] == 1.0
    env.step(dict.fromkeys(env.agents, stand))
    assert env.game.tanks[1].alive and env.agents == ["red_0", "blue_0", "blue_1"]


def test_parallel_api_with_returns(make_scenario):
    scenario = make_scenario("R...B\n.....\n..S..\n.....\nr.R.b\n..B..",
                             rules={"respawn_delay": 2, "max_steps": 80}, tank={"hp": 1.0})
    parallel_api_test(TankEnv(scenario, controlled_teams=("red", "blue")), num_cycles=200)


def test_a_recorded_game_with_returns_is_a_valid_record(make_scenario):
    scenario = make_scenario("R...B\n.....\n..S..\n.....\nr.R.b\n..B..",
                             rules={"respawn_delay": 2, "max_steps": 300, "win_destroy_tanks": 0}, tank={"hp": 1.0})
    env = TankEnv(scenario, controlled_teams=("red", "blue"))
    recorder = EpisodeRecorder(env.possible_agents, [agent.split("_")[0] for agent in env.possible_agents])
    observations, _ = env.reset(seed=3)
    recorder.reset(observations)
    rng = np.random.default_rng(3)
    returns = 0
    while env.agents:
        waiting = {t.index for t in env.game.tanks if not t.alive}
        actions_now = {agent: rng.uniform(-1, 1, 3).astype(np.float32) for agent in env.agents}
        recorder.step(actions_now, *env.step(actions_now)[:4])
        returns += sum(env.game.tanks[i].alive for i in waiting)
    episode = recorder.episode()
    episode.validate()
    assert returns > 0 and episode.alive[:-1].all()  # tanks fell and came back; every agent stayed to the end


def test_a_copy_made_while_a_tank_waits_steps_like_the_original(make_game):
    game = make_game(DUEL, rules={"respawn_delay": 3}, tank={"hp": 1.0})
    destroy(game, "red_0", RIGHT, "blue_0")
    twin = copy.deepcopy(game)
    rng = np.random.default_rng(0)
    for _ in range(40):
        if game.over or game.truncated:
            break
        step = rng.uniform(-1, 1, (game.n_tanks, 3)).astype(np.float32)
        assert game.step(step) == twin.step(step)
        assert [(t.row, t.col, t.hp, t.alive, t.respawn_wait) for t in game.tanks] == \
            [(t.row, t.col, t.hp, t.alive, t.respawn_wait) for t in twin.tanks]
        np.testing.assert_array_equal(game.views, twin.views)
    assert game.tanks[1].alive  # it came back in both
