"""cleanrl_marl.envs: ids, errors, reward modes, auto-reset, seeding, agent death."""

import importlib
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from gymnasium import spaces
from pettingzoo import ParallelEnv

from cleanrl_marl import envs as envs_module
from cleanrl_marl.envs import REGISTRY, PettingZooBackend, VecEnv, make_env

MPE_IDS = ["simple_spread", "simple_speaker_listener"]
BACKENDS = ["batched", "mpe2"]


def random_actions(envs, rng):
    """Uniform actions in [-1, 1], what the env layer takes."""
    return [rng.uniform(-1.0, 1.0, size=(envs.num_envs, size)).astype(np.float32) for size in envs.action_sizes]


def test_unknown_env_id_names_the_id_and_the_choices():
    with pytest.raises(ValueError, match=r"unknown env id 'simple_sprad'.*simple_spread"):
        make_env("simple_sprad")


def test_module_path_that_does_not_exist_is_a_clear_error():
    with pytest.raises(ValueError, match="no_such_package.no_env"):
        make_env("no_such_package.no_env")


def test_non_positive_num_envs_is_rejected():
    with pytest.raises(ValueError, match="num_envs"):
        make_env("simple_spread", num_envs=0)


@pytest.mark.parametrize("backend", BACKENDS)
def test_nan_and_wrong_shape_and_out_of_bounds_actions_name_the_agent(backend):
    envs = make_env("simple_speaker_listener", num_envs=2, mpe_backend=backend)
    envs.reset(seed=0)
    good = random_actions(envs, np.random.default_rng(0))
    nan = [good[0], good[1].copy()]
    nan[1][0, 2] = np.nan
    with pytest.raises(ValueError, match="listener_0.*NaN"):
        envs.step(nan)
    with pytest.raises(ValueError, match=r"speaker_0.*shape \(2, 5\).*expected \(2, 3\)"):
        envs.step([good[1], good[1]])
    with pytest.raises(ValueError, match=r"listener_0.*outside \[-1, 1\]"):
        envs.step([good[0], good[1] + 2.0])
    with pytest.raises(ValueError, match="one action array per agent"):
        envs.step(good[:1])


@pytest.mark.parametrize("backend", BACKENDS)
def test_speaker_listener_keeps_heterogeneous_sizes(backend):
    envs = make_env("simple_speaker_listener", num_envs=3, mpe_backend=backend)
    assert envs.agents == ["speaker_0", "listener_0"]
    assert envs.observation_sizes == [3, 11] and envs.action_sizes == [3, 5]
    obs = envs.reset(seed=1)
    assert [o.shape for o in obs] == [(3, 3), (3, 11)]
    next_obs, rewards, *_ = envs.step(random_actions(envs, np.random.default_rng(0)))
    assert [o.shape for o in next_obs] == [(3, 3), (3, 11)] and rewards.shape == (3, 2)


@pytest.mark.parametrize("backend", BACKENDS)
def test_episodes_auto_reset_after_25_steps_with_real_final_observation(backend):
    envs = make_env("simple_spread", num_envs=2, mpe_backend=backend)
    envs.reset(seed=0)
    rng = np.random.default_rng(0)
    for step in range(1, 26):
        actions = random_actions(envs, rng)
        obs, rewards, terminations, truncations, infos = envs.step(actions)
        assert ("episodes" in infos) == (step == 25)
    assert truncations.all() and not terminations.any()
    episodes = infos["episodes"]
    assert episodes.length.tolist() == [25, 25]
    # after the reset the returned observation is a new episode's, the final one is kept apart
    assert not np.allclose(infos["real_next_observations"][0], obs[0])
    assert infos["executed_actions"] is actions  # no action mask on MPE: executed as given


@pytest.mark.parametrize("env_id", ["tank_scoring", "tank_battle"])
def test_a_rendered_copy_shows_its_episode_s_last_frame_after_the_step_that_ended_it(env_id):
    # a video (--capture-video, tank_gif.py) ends on the episode's last frame, not on the next start
    spec = REGISTRY[env_id]
    envs = make_env(env_id, 1, max_cycles=4, render_mode="rgb_array")
    direct = importlib.import_module(spec.module).parallel_env(
        **spec.kwargs, max_cycles=4, render_mode="rgb_array", apply_action_mask=spec.applies_action_mask())
    envs.reset(seed=5)
    direct.reset(seed=5)
    right = np.array([1.0, 0.0, 1.0], dtype=np.float32)  # move right and shoot: the frames change
    for step in range(1, 5):
        _, _, _, _, infos = envs.step([right[None] for _ in envs.agents])
        direct.step({agent: right for agent in direct.agents})
        assert ("episodes" in infos) == (step == 4)
        np.testing.assert_array_equal(envs.render(), direct.render())


@pytest.mark.parametrize("backend", BACKENDS)
def test_team_reward_sum_mode_gives_every_agent_the_sum(backend):
    summed = make_env("simple_spread", num_envs=2, mpe_backend=backend)
    individual = make_env("simple_spread", num_envs=2, mpe_backend=backend, reward_mode="individual")
    summed.reset(seed=3), individual.reset(seed=3)
    rng_a, rng_b = np.random.default_rng(1), np.random.default_rng(1)
    team_return = np.zeros(2)
    for _ in range(25):
        _, team, *_ = summed.step(random_actions(summed, rng_a))
        _, own, _, _, infos = individual.step(random_actions(individual, rng_b))
        np.testing.assert_allclose(team, np.repeat(own.sum(1, keepdims=True), 3, 1), rtol=1e-5)
        team_return += own.sum(1)
    np.testing.assert_allclose(infos["episodes"].team_return, team_return, rtol=1e-5)


def test_speaker_listener_reward_is_shared_and_counted_once():
    envs = make_env("simple_speaker_listener", num_envs=2)
    envs.reset(seed=0)
    rng = np.random.default_rng(0)
    total = np.zeros(2)
    for _ in range(25):
        _, rewards, _, _, infos = envs.step(random_actions(envs, rng))
        np.testing.assert_allclose(rewards[:, 0], rewards[:, 1])
        total += rewards[:, 0]
    np.testing.assert_allclose(infos["episodes"].team_return, total, rtol=1e-5)


@pytest.mark.parametrize("backend", BACKENDS)
def test_same_seed_same_observations_different_seed_different(backend):
    a = make_env("simple_spread", num_envs=2, mpe_backend=backend).reset(seed=5)
    b = make_env("simple_spread", num_envs=2, mpe_backend=backend).reset(seed=5)
    c = make_env("simple_spread", num_envs=2, mpe_backend=backend).reset(seed=6)
    np.testing.assert_array_equal(a[0], b[0])
    assert not np.allclose(a[0], c[0])
    assert not np.allclose(a[0][0], a[0][1]), "copies of one vector env get different seeds"


def test_unit_actions_are_rescaled_to_the_env_bounds():
    """mpe2's Box(0, 1): -1 becomes 0, 1 becomes 1, 0 becomes 0.5; the batched backend sees the rescaled values."""
    envs = make_env("simple_speaker_listener", num_envs=4, max_cycles=1000)
    envs.reset(seed=0)
    state = envs.get_state()
    unit = [np.linspace(-1, 1, 4 * n, dtype=np.float32).reshape(4, n) for n in envs.action_sizes]
    after_unit, *_ = envs.step(unit)
    envs.set_state(state)
    backend = envs._backend.batch  # the raw dynamics take env-scaled actions
    after_scaled, *_ = backend.step([(a + 1.0) / 2.0 for a in unit])
    for x, y in zip(after_unit, after_scaled):
        np.testing.assert_array_equal(x, y)
    assert [low.tolist() for low in envs.action_lows] == [[0.0] * 3, [0.0] * 5]


def test_tank_action_mask_is_applied_and_the_executed_action_reported():
    """Every tank drives left and shoots: once a wall or the edge is on its left, the mask zeroes move_x
    (and nothing else), and the executed action is what the env layer reports."""
    envs = make_env("tank_scoring", num_envs=2, action_mask=True)
    envs.reset(seed=0)
    push = np.array([[-1.0, 0.0, 1.0]] * 2, np.float32)
    blocked_steps = 0
    for _ in range(60):
        _, _, _, _, infos = envs.step([push] * 3)
        for executed in infos["executed_actions"]:
            np.testing.assert_array_equal(executed[:, 1:], push[:, 1:])
            assert set(executed[:, 0].tolist()) <= {-1.0, 0.0}
            blocked_steps += int((executed[:, 0] == 0.0).sum())
    assert blocked_steps > 0, "driving left for 60 steps must reach a wall"
    unmasked = make_env("tank_scoring", num_envs=2, action_mask=False)
    unmasked.reset(seed=0)
    actions = [push] * 3
    _, _, _, _, infos = unmasked.step(actions)
    assert infos["executed_actions"] is actions



def test_the_action_mask_default_is_the_env_spec_s():
    """EnvSpec.action_mask is the one default: make_env's, and the scripts' --action-mask for that env."""
    for env_id, spec in REGISTRY.items():
        defaults = envs_module.env_defaults(env_id, "matd3")
        assert defaults.get("action_mask") is spec.action_mask  # None: no mask, nothing to default
        assert spec.applies_action_mask() is bool(spec.action_mask)
        assert spec.applies_action_mask(True) is (spec.action_mask is not None)
    assert REGISTRY["tank_scoring"].action_mask is False  # the tank ids train without it (docs/matd3.md#tank)
    envs = make_env("tank_scoring", num_envs=2)
    envs.reset(seed=0)
    actions = [np.array([[-1.0, 0.0, 1.0]] * 2, np.float32)] * 3
    assert envs.step(actions)[4]["executed_actions"] is actions  # not given: the spec's default, no mask


class DyingAgentsEnv(ParallelEnv):
    """Two agents; 'b' dies at step 2, the episode ends at step 4."""

    metadata = {"name": "dying_v0"}

    def __init__(self):
        self.possible_agents = ["a", "b"]

    def observation_space(self, agent):
        return spaces.Box(-10, 10, (2,), np.float32)

    def action_space(self, agent):
        return spaces.Box(-1, 1, (1,), np.float32)

    def reset(self, seed=None, options=None):
        self.agents, self.t = list(self.possible_agents), 0
        return {a: np.full(2, 1.0, np.float32) for a in self.agents}, {a: {} for a in self.agents}

    def step(self, actions):
        assert set(actions) == set(self.agents), "actions only for live agents"
        self.t += 1
        obs = {a: np.full(2, self.t + 1.0, np.float32) for a in self.agents}
        rewards = {a: 1.0 for a in self.agents}
        terminations = {a: (a == "b" and self.t == 2) for a in self.agents}
        truncations = {a: self.t == 4 for a in self.agents}
        self.agents = [a for a in self.agents if not (terminations[a] or truncations[a])]
        return obs, rewards, terminations, truncations, {a: {} for a in obs}


def test_dead_agent_gets_zero_observation_zero_reward_and_stays_terminated():
    envs = VecEnv(PettingZooBackend("dying", [DyingAgentsEnv]), num_envs=1, reward_mode="individual")
    envs.reset(seed=0)
    act = [np.zeros((1, 1), np.float32)] * 2
    history = [envs.step(act) for _ in range(4)]
    (_, rew2, term2, _, _), (obs3, rew3, term3, _, _) = history[1], history[2]
    assert term2[0].tolist() == [False, True] and rew2[0].tolist() == [1.0, 1.0]
    assert term3[0].tolist() == [False, True] and rew3[0].tolist() == [1.0, 0.0]
    np.testing.assert_array_equal(obs3[1], np.zeros((1, 2)))
    _, _, _, trunc4, infos = history[3]
    assert trunc4[0, 0] and "episodes" in infos
    assert infos["episodes"].agent_returns.tolist() == [[4.0, 2.0]]


def test_reward_modes_are_validated():
    with pytest.raises(ValueError, match="reward_mode"):
        make_env("simple_spread", reward_mode="team")
    assert {spec.reward_mode for spec in REGISTRY.values()} <= set(envs_module.REWARD_MODES)


def test_train_defaults_follow_the_env_named_on_the_command_line():
    from cleanrl_marl import m2atd3

    mpe = m2atd3.Args(**envs_module.train_defaults(["--env", "simple_spread", "--seed", "3"], "m2atd3"))
    tank = m2atd3.Args(**envs_module.train_defaults(["--seed", "3", "--env=tank_scoring"], "m2atd3"))
    battle = m2atd3.Args(**envs_module.train_defaults(["--env", "tank_battle"], "m2atd3"))
    assert (mpe.batch_size, mpe.hidden_dim, mpe.actor_learning_rate) == (1024, 64, 0.01)
    assert (tank.batch_size, tank.hidden_dim, tank.actor_learning_rate) == (512, 128, 5e-4)
    # M2ATD3's own tank_scoring default (measured there); the paper's 0.5 on MPE and on tank_battle
    assert tank.total_timesteps == 120_000 and tank.alpha == 0.8
    assert mpe.alpha == 0.5 and battle.alpha == 0.5 and battle.batch_size == 512
    assert envs_module.train_defaults([]) == {} and envs_module.train_defaults(["--env", "nope"]) == {}


def test_an_algorithms_own_defaults_reach_only_that_script():
    from cleanrl_marl import mathd3, matd3

    # alpha is M2ATD3's; MATHD3 has an alpha of its own meaning, which keeps its default
    assert "alpha" not in envs_module.train_defaults(["--env", "tank_scoring"], "matd3")
    assert mathd3.Args(**envs_module.train_defaults(["--env", "tank_scoring"], "mathd3")).alpha == 0.5
    shared = envs_module.train_defaults(["--env", "tank_scoring"], "matd3")
    assert matd3.Args(**shared).train_frequency == 30
    assert {k: v for k, v in envs_module.train_defaults(["--env", "tank_scoring"], "m2atd3").items()
            if k != "alpha"} == shared


def test_m2atd3_help_shows_its_tank_scoring_alpha():
    script = Path(envs_module.__file__).parent / "m2atd3.py"
    shown = {}
    for env in ("tank_scoring", "simple_spread"):
        help_text = subprocess.run([sys.executable, str(script), "--env", env, "--help"], capture_output=True,
                                   text=True, check=True, env={**os.environ, "COLUMNS": "200"}).stdout
        shown[env] = re.search(r"--alpha FLOAT.*?\(default: ([0-9.]+)\)", help_text, re.S).group(1)
    assert shown == {"tank_scoring": "0.8", "simple_spread": "0.5"}


def test_scenario_is_only_for_tank_and_reaches_the_env(tmp_path):
    with pytest.raises(ValueError, match="takes no scenario"):
        make_env("simple_spread", scenario="map.xlsx")
    from tank.env import shipped_scenario

    envs = make_env("tank_scoring", scenario=str(shipped_scenario("duel.xlsx")))
    assert envs.agents == ["red_0"]


def test_snapshot_restore_reproduces_the_batched_env_exactly():
    envs = make_env("simple_spread", num_envs=3, max_cycles=100)
    envs.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(5):
        envs.step(random_actions(envs, rng))
    state = envs.get_state()
    actions = [random_actions(envs, rng) for _ in range(10)]
    first = [envs.step(a)[:2] for a in actions]
    envs.set_state(state)
    again = [envs.step(a)[:2] for a in actions]
    for (obs_a, rew_a), (obs_b, rew_b) in zip(first, again):
        np.testing.assert_array_equal(rew_a, rew_b)
        for x, y in zip(obs_a, obs_b):
            np.testing.assert_array_equal(x, y)
    with pytest.raises(ValueError, match="only the batched MPE backend"):
        make_env("simple_spread", mpe_backend="mpe2").get_state()
