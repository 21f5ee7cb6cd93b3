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
        (np.array(["0.5", "0", "1"]), "real numbers"),  # numpy would convert these strings silently
        ("0.5", "real numbers"),
        (np.array([0.5 + 0.5j, 0, 0]), "real numbers"),  # and drop the imaginary part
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


def _until_a_death(env=None, seed: int = 3):
    """``env`` (default: a new battle env, hard bot) reset with ``seed`` and played with random
    red actions until a red tank left; returns env, its rng, the departed agents."""
    env = env or battle_v0.parallel_env(bot_difficulty="hard")
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    while len(env.agents) == len(env.possible_agents):
        env.step({agent: rng.uniform(-1, 1, 3).astype(np.float32) for agent in env.agents})
    assert env.agents, "the episode ended at the first death; pick another seed"
    return env, rng, [agent for agent in env.possible_agents if agent not in env.agents]


def test_actions_for_departed_agents_are_ignored_with_one_warning():
    """Trainers that send an action for every possible agent (PettingZoo's wrappers drop them)."""
    env, rng, departed = _until_a_death()
    twin, _, _ = _until_a_death()
    with pytest.warns(UserWarning, match=f"ignoring actions for agents \\{departed}.*left this episode") as caught:
        while env.agents:
            actions = {agent: rng.uniform(-1, 1, 3).astype(np.float32) for agent in env.possible_agents}
            expected = twin.step({agent: actions[agent] for agent in twin.agents})
            got = env.step(actions)  # with the departed agents' actions: the same step
            for want, have in zip(expected, got):
                assert want.keys() == have.keys()
                assert all(np.array_equal(want[a], have[a]) for a in want if not isinstance(want[a], dict))
    assert len([w for w in caught if "ignoring actions" in str(w.message)]) == 1  # once per episode
    assert caught[0].filename == __file__  # it points at the caller's step()
    _until_a_death(env)  # the next episode warns again
    with pytest.warns(UserWarning, match="ignoring actions"):
        env.step({agent: np.zeros(3, np.float32) for agent in env.possible_agents})


def test_departed_agents_do_not_excuse_unknown_or_missing_ones():
    env, _, _ = _until_a_death()
    actions = {agent: np.zeros(3, np.float32) for agent in env.possible_agents}
    with pytest.raises(ValueError, match="unknown agent 'red_9'"):
        env.step({**actions, "red_9": np.zeros(3, np.float32)})
    with pytest.raises(ValueError, match=f"missing actions for agents \\['{env.agents[0]}'\\]"):
        env.step({agent: a for agent, a in actions.items() if agent != env.agents[0]})


def _play_out(env, action=(0.0, 0.0, -1.0), seed=0):
    """Step ``env`` with one fixed action until it ends; returns every step's infos."""
    env.reset(seed=seed)
    steps = []
    while env.agents:
        steps.append(env.step({agent: np.array(action, np.float32) for agent in env.agents})[4])
    return steps


def test_outcome_is_in_every_infos_entry_of_the_last_step_only(make_scenario):
    steps = _play_out(scoring_v0.parallel_env(max_cycles=5))
    assert all("outcome" not in info for infos in steps[:-1] for info in infos.values())
    assert steps[-1] == {a: {"action_mask": steps[-1][a]["action_mask"], "outcome": {"winner": None,
                         "reason": "time_up"}} for a in ("red_0", "red_1", "red_2")}
    steps = _play_out(battle_v0.parallel_env(max_cycles=3))
    assert [info["outcome"] for info in steps[-1].values()] == [{"winner": "draw", "reason": "time_up"}] * 3
    # red destroys the blue base straight ahead (HP 1) at its second step
    scenario = make_scenario("..b..\n.....\n.....\n..R..\nB....", base={"hp": 1})
    steps = _play_out(TankEnv(scenario, controlled_teams=("red", "blue")), action=(0.0, 0.0, 1.0))
    assert len(steps) == 2 and steps[-1].keys() == {"red_0", "blue_0"}
    assert {info["outcome"]["winner"] for info in steps[-1].values()} == {"red"}
    assert {info["outcome"]["reason"] for info in steps[-1].values()} == {"base_destroyed"}


def test_outcome_when_a_team_loses_its_tanks():
    env = battle_v0.parallel_env(bot_difficulty="hard")
    steps = _play_out(env)  # red stands still and never fires: the hard bot wins
    game = env.game
    assert not any(tank.alive for tank in game.tanks if tank.team == 0)
    assert all(base.alive for base in game.bases)
    last = steps[-1]
    assert last and {str(info["outcome"]) for info in last.values()} == {str({"winner": "blue",
                                                                             "reason": "tanks_destroyed"})}
    assert env.outcome() == {"winner": "blue", "reason": "tanks_destroyed"}
    env.reset(seed=1)
    assert env.outcome() == {"winner": None, "reason": None}


def test_aec_refuses_a_bad_action_at_the_step_that_gives_it():
    aec = battle_v0.env()
    aec.reset(seed=0)
    first = aec.agent_selection
    with pytest.raises(ValueError, match=f"{first}.*outside"):
        aec.step(np.array([3.0, 0.0, 0.0], np.float32))
    assert aec.agent_selection == first  # nothing was stored: the agent still has its turn
    for _ in range(3 * len(aec.possible_agents)):  # full cycles: no leftover error
        aec.step(np.zeros(3, np.float32))
    assert aec.unwrapped.game.step_count == 3


def test_state_before_reset_is_an_error():
    with pytest.raises(RuntimeError, match=r"state\(\) called before reset\(\)"):
        battle_v0.parallel_env().state()


def test_sample_refuses_a_mask_of_the_wrong_form():
    space = scoring_v0.parallel_env().action_space("red_0")
    with pytest.raises(ValueError, match=r"mask must be 4 values.*shape \(3,\)"):
        space.sample(np.array([1, 1, 0], np.int8))
    with pytest.raises(ValueError, match=r"mask must be 4 values of 0 or 1"):
        space.sample(np.array([1, 2, 0, 1], np.int8))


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
    with pytest.raises(TypeError, match="apply_action_mask must be True or False, got 'no'"):
        battle_v0.parallel_env(apply_action_mask="no")
    with pytest.raises(TypeError, match="scenario must be the path of a scenario workbook.*got int 123"):
        battle_v0.parallel_env(scenario=123)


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
