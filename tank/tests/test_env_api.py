"""PettingZoo's own API checks, spaces, seeding and bad-input errors, for both tasks."""

from __future__ import annotations

import os

import numpy as np
import pytest
from pettingzoo.test import api_test, max_cycles_test, parallel_api_test, parallel_seed_test, render_test, seed_test

from tank import battle_v0, scoring_v0
from tank.env import TankEnv

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")

TASKS = [scoring_v0, battle_v0]
task = pytest.mark.parametrize("mod", TASKS, ids=["scoring", "battle"])


@task
def test_parallel_api(mod):
    parallel_api_test(mod.parallel_env(), num_cycles=300)


def test_api_battle_both_teams_controlled_with_wall_mask():
    parallel_api_test(battle_v0.parallel_env(controlled_teams=("red", "blue"), apply_action_mask=True), num_cycles=300)
    api_test(battle_v0.env(controlled_teams=("red", "blue"), apply_action_mask=True), num_cycles=200)


@task
def test_aec_api(mod):
    api_test(mod.env(), num_cycles=200)


@task
def test_parallel_seed(mod):
    parallel_seed_test(lambda: mod.parallel_env(bot_difficulty="hard"), num_cycles=100)


@task
def test_aec_seed(mod):
    seed_test(lambda: mod.env(bot_difficulty="hard"), num_cycles=100)


@task
def test_max_cycles(mod):
    max_cycles_test(mod)


@task
def test_render(mod):
    render_test(lambda render_mode=None: mod.env(render_mode=render_mode))


@task
def test_metadata_and_spaces(mod):
    env = mod.parallel_env()
    assert env.metadata["render_modes"] == ["human", "rgb_array"]
    assert env.metadata["is_parallelizable"] is True
    assert env.metadata["render_fps"] > 0
    layout = env.observation_layout
    observations, infos = env.reset(seed=1)
    for agent in env.agents:
        space = env.observation_space(agent)
        assert space.shape == (layout.size,) and space.dtype == np.float32
        assert env.action_space(agent).shape == (3,)
        features, image = layout.split(observations[agent])
        assert image.shape == (6, 25, 25)
        assert set(np.unique(image)) <= {0.0, 1.0}
        assert features[layout.slot_offset("friendly_tanks") // 11, 0] == 1.0  # own tank is alive
        mask = infos[agent]["action_mask"]
        assert mask.shape == (4,) and set(np.unique(mask)) <= {0, 1}
    state = env.state()
    assert env.state_space.contains(state)


def test_aec_form_exposes_game():
    aec = battle_v0.env()
    aec.reset(seed=0)
    assert isinstance(aec.unwrapped, TankEnv)
    assert aec.unwrapped.game.step_count == 0
    assert isinstance(battle_v0.raw_env(), battle_v0.raw_env)


def test_only_learning_team_is_an_agent():
    env = battle_v0.parallel_env()
    assert env.possible_agents == ["red_0", "red_1", "red_2"]
    both = battle_v0.parallel_env(controlled_teams=("red", "blue"))
    assert both.possible_agents == ["red_0", "red_1", "red_2", "blue_0", "blue_1", "blue_2"]
    blue = battle_v0.parallel_env(controlled_teams="blue")
    assert blue.possible_agents == ["blue_0", "blue_1", "blue_2"]


def _actions(env, value=(0.0, 0.0, 0.0)):
    return {agent: np.array(value, dtype=np.float32) for agent in env.agents}


@pytest.mark.parametrize(
    "bad, message",
    [
        (np.zeros(2, dtype=np.float32), "shape"),
        (np.zeros((1, 3), dtype=np.float32), "shape"),
        (np.array([np.nan, 0, 0], dtype=np.float32), "not finite"),
        (np.array([2.0, 0, 0], dtype=np.float32), "outside"),
    ],
)
def test_bad_action_is_an_error_naming_the_agent(bad, message):
    env = battle_v0.parallel_env()
    env.reset(seed=0)
    actions = _actions(env)
    actions["red_1"] = bad
    with pytest.raises(ValueError, match=f"red_1.*{message}|{message}.*red_1"):
        env.step(actions)


def test_unknown_or_missing_agent_is_an_error():
    env = battle_v0.parallel_env()
    env.reset(seed=0)
    actions = _actions(env)
    actions["green_0"] = np.zeros(3, dtype=np.float32)
    with pytest.raises(ValueError, match="unknown agent 'green_0'"):
        env.step(actions)
    actions = _actions(env)
    del actions["red_2"]
    with pytest.raises(ValueError, match="missing actions.*red_2"):
        env.step(actions)
    with pytest.raises(ValueError, match="unknown agent 'blue_0'"):
        env.observation_space("blue_0")


def test_bad_options_are_errors():
    with pytest.raises(ValueError, match="controlled_teams.*green"):
        battle_v0.parallel_env(controlled_teams=("green",))
    with pytest.raises(ValueError, match="controlled_teams.*'blue' has no tanks"):
        scoring_v0.parallel_env(controlled_teams=("blue",))
    with pytest.raises(ValueError, match="bot_difficulty"):
        battle_v0.parallel_env(bot_difficulty="nightmare")
    with pytest.raises(ValueError, match="max_cycles"):
        battle_v0.parallel_env(max_cycles=0)
    with pytest.raises(ValueError, match="render_mode"):
        battle_v0.parallel_env(render_mode="ansi")


def test_step_after_episode_end_is_an_error():
    env = scoring_v0.parallel_env(max_cycles=2)
    env.reset(seed=0)
    env.step(_actions(env))
    _, _, _, truncations, _ = env.step(_actions(env))
    assert all(truncations.values()) and env.agents == []
    with pytest.raises(RuntimeError, match="reset"):
        env.step({})
    with pytest.raises(RuntimeError, match="reset"):
        scoring_v0.parallel_env(render_mode="rgb_array").render()


def test_scenario_option_loads_another_map(tmp_path):
    from tank.env import shipped_scenario

    env = battle_v0.parallel_env(scenario=shipped_scenario("duel.xlsx"))
    assert env.possible_agents == ["red_0"]
    env.reset(seed=0)
    assert (env.game.height, env.game.width) == (13, 13)


def test_supersuit_vector_wrappers_take_the_env():
    import supersuit as ss

    env = scoring_v0.parallel_env(max_cycles=50)
    vec = ss.concat_vec_envs_v1(ss.pettingzoo_env_to_vec_env_v1(env), 2, num_cpus=0, base_class="gymnasium")
    observations, _ = vec.reset(seed=0)
    assert observations.shape == (6, env.observation_layout.size)
    rng = np.random.default_rng(0)
    for _ in range(60):  # crosses an episode end: the vector env resets itself
        observations, rewards, terminations, truncations, _ = vec.step(rng.uniform(-1, 1, (6, 3)).astype(np.float32))
        assert observations.shape == (6, env.observation_layout.size) and rewards.shape == (6,)
    vec.close()


def test_destroyed_agent_leaves_for_good():
    """PettingZoo's rule: a destroyed tank is terminated once, then absent from every dict."""
    env = battle_v0.parallel_env(bot_difficulty="hard")
    rng = np.random.default_rng(3)
    env.reset(seed=3)
    gone: set[str] = set()
    while env.agents:
        actions = {agent: rng.uniform(-1, 1, 3).astype(np.float32) for agent in env.agents}
        observations, rewards, terminations, truncations, infos = env.step(actions)
        assert not gone & set(observations) and not gone & set(rewards) and not gone & set(env.agents)
        for agent, terminated in terminations.items():
            if terminated and not env.game.over:
                assert not env.game.tanks[env._index[agent]].alive
                features, _ = env.observation_layout.split(observations[agent])
                assert features[env.observation_layout.slot_offset("friendly_tanks") // 11, 0] == 0.0
        gone |= {agent for agent in terminations if terminations[agent] or truncations[agent]}
    assert gone == set(env.possible_agents)


def test_apply_action_mask_zeroes_the_move_into_a_wall(make_scenario):
    scenario = make_scenario("R.S..\n.....\n.....\n.....\n....B")
    into_edge = np.array([0.0, 0.9, -1.0], dtype=np.float32)  # up, off the map
    for masked, expected_facing in ((False, 0), (True, 2)):
        env = TankEnv(scenario, apply_action_mask=masked)
        _, infos = env.reset(seed=0)
        assert infos["red_0"]["action_mask"].tolist() == [0, 1, 1, 0]
        env.game.tanks[0].facing = 2
        env.step({"red_0": into_edge})
        assert env.game.tanks[0].facing == expected_facing  # masked: the stick is centred, no turn
        # the masked space's sample() respects the mask (PettingZoo's helpers pass it)
        space = env.action_space("red_0")
        space.seed(0)
        for _ in range(50):
            x, y, _ = space.sample(np.array([0, 1, 1, 0], dtype=np.int8))
            assert y <= 0 and x >= 0


@pytest.mark.parametrize("name", ["duel", "maze_scoring", "skirmish"])
def test_other_shipped_scenarios_pass_the_parallel_api(name):
    from tank.env import shipped_scenario

    scenario = shipped_scenario(f"{name}.xlsx")
    teams = ("red",) if name == "maze_scoring" else ("red", "blue")
    parallel_api_test(battle_v0.parallel_env(scenario=scenario, controlled_teams=teams), num_cycles=300)
