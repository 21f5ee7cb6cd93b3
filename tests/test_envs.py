"""cleanrl_marl.envs: ids, errors, reward modes, auto-reset, seeding, agent death."""

import numpy as np
import pytest
from gymnasium import spaces
from pettingzoo import ParallelEnv

from cleanrl_marl import envs as envs_module
from cleanrl_marl.envs import PettingZooVecEnv, make_env
from cleanrl_marl.matd3 import to_env_actions

MPE_IDS = ["simple_spread", "simple_speaker_listener"]
BACKENDS = ["batched", "mpe2"]


def random_actions(envs, rng):
    return [rng.uniform(low, high, size=(envs.num_envs, low.shape[0])).astype(np.float32)
            for low, high in zip(envs.action_lows, envs.action_highs)]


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
    envs = make_env("simple_speaker_listener", num_envs=2, seed=0, mpe_backend=backend)
    good = random_actions(envs, np.random.default_rng(0))
    nan = [good[0], good[1].copy()]
    nan[1][0, 2] = np.nan
    with pytest.raises(ValueError, match="listener_0.*NaN"):
        envs.step(nan)
    with pytest.raises(ValueError, match=r"speaker_0.*shape \(2, 5\).*expected \(2, 3\)"):
        envs.step([good[1], good[1]])
    with pytest.raises(ValueError, match="listener_0.*outside the action space"):
        envs.step([good[0], good[1] + 2.0])
    with pytest.raises(ValueError, match="one action array per agent"):
        envs.step(good[:1])


@pytest.mark.parametrize("backend", BACKENDS)
def test_speaker_listener_keeps_heterogeneous_sizes(backend):
    envs = make_env("simple_speaker_listener", num_envs=3, seed=0, mpe_backend=backend)
    assert envs.agents == ["speaker_0", "listener_0"]
    assert envs.observation_sizes == [3, 11] and envs.action_sizes == [3, 5]
    obs = envs.reset(seed=1)
    assert [o.shape for o in obs] == [(3, 3), (3, 11)]
    next_obs, rewards, *_ = envs.step(random_actions(envs, np.random.default_rng(0)))
    assert [o.shape for o in next_obs] == [(3, 3), (3, 11)] and rewards.shape == (3, 2)


@pytest.mark.parametrize("backend", BACKENDS)
def test_episodes_auto_reset_after_25_steps_with_real_final_observation(backend):
    envs = make_env("simple_spread", num_envs=2, seed=0, mpe_backend=backend)
    rng = np.random.default_rng(0)
    for step in range(1, 26):
        obs, rewards, terminations, truncations, infos = envs.step(random_actions(envs, rng))
        assert ("episodes" in infos) == (step == 25)
    assert truncations.all() and not terminations.any()
    episodes = infos["episodes"]
    assert episodes.length.tolist() == [25, 25]
    # after the reset the returned observation is a new episode's, the final one is kept apart
    assert not np.allclose(infos["final_observations"][0], obs[0])


@pytest.mark.parametrize("backend", BACKENDS)
def test_team_reward_sum_mode_gives_every_agent_the_sum(backend):
    summed = make_env("simple_spread", num_envs=2, seed=3, mpe_backend=backend)
    individual = make_env("simple_spread", num_envs=2, seed=3, mpe_backend=backend, reward_mode="individual")
    rng_a, rng_b = np.random.default_rng(1), np.random.default_rng(1)
    team_return = np.zeros(2)
    for _ in range(25):
        _, team, *_ = summed.step(random_actions(summed, rng_a))
        _, own, _, _, infos = individual.step(random_actions(individual, rng_b))
        np.testing.assert_allclose(team, np.repeat(own.sum(1, keepdims=True), 3, 1), rtol=1e-5)
        team_return += own.sum(1)
    np.testing.assert_allclose(infos["episodes"].team_return, team_return, rtol=1e-5)


def test_speaker_listener_reward_is_shared_and_counted_once():
    envs = make_env("simple_speaker_listener", num_envs=2, seed=0)
    rng = np.random.default_rng(0)
    total = np.zeros(2)
    for _ in range(25):
        _, rewards, _, _, infos = envs.step(random_actions(envs, rng))
        np.testing.assert_allclose(rewards[:, 0], rewards[:, 1])
        total += rewards[:, 0]
    np.testing.assert_allclose(infos["episodes"].team_return, total, rtol=1e-5)


@pytest.mark.parametrize("backend", BACKENDS)
def test_same_seed_same_observations_different_seed_different(backend):
    a = make_env("simple_spread", num_envs=2, seed=5, mpe_backend=backend).reset(seed=5)
    b = make_env("simple_spread", num_envs=2, seed=5, mpe_backend=backend).reset(seed=5)
    c = make_env("simple_spread", num_envs=2, seed=6, mpe_backend=backend).reset(seed=6)
    np.testing.assert_array_equal(a[0], b[0])
    assert not np.allclose(a[0], c[0])
    assert not np.allclose(a[0][0], a[0][1]), "copies of one vector env get different seeds"


def test_rescaled_actions_stay_in_bounds_even_with_huge_noise():
    envs = make_env("simple_speaker_listener", num_envs=4, seed=0)
    rng = np.random.default_rng(0)
    actor_out = [np.tanh(rng.normal(size=(4, n)) * 10).astype(np.float32) for n in envs.action_sizes]
    noisy = [np.clip(a + rng.normal(size=a.shape) * 5.0, -1, 1).astype(np.float32) for a in actor_out]
    for a, low, high in zip(to_env_actions(noisy, envs), envs.action_lows, envs.action_highs):
        assert (a >= low).all() and (a <= high).all()
    extremes = to_env_actions([np.full((4, n), -1.0, np.float32) for n in envs.action_sizes], envs)
    np.testing.assert_array_equal(extremes[1], np.zeros((4, 5)))
    envs.step(to_env_actions(noisy, envs))  # accepted: nothing out of bounds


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
    envs = PettingZooVecEnv("dying", [DyingAgentsEnv], reward_mode="individual")
    envs.reset(seed=0)
    act = [np.zeros((1, 1), np.float32)] * 2
    history = [envs.step(act) for _ in range(4)]
    (_, rew2, term2, _, _), (obs3, rew3, term3, _, _) = history[1], history[2]
    assert term2[0].tolist() == [False, True] and rew2[0].tolist() == [1.0, 1.0]
    assert term3[0].tolist() == [False, True] and rew3[0].tolist() == [1.0, 0.0]
    np.testing.assert_array_equal(obs3[1], np.zeros((1, 2)))
    _, _, _, trunc4, infos = history[3]
    assert trunc4[0, 0] and infos["done"][0]
    assert infos["episodes"].agent_returns.tolist() == [[4.0, 2.0]]


def test_reward_modes_are_validated():
    with pytest.raises(ValueError, match="reward_mode"):
        make_env("simple_spread", reward_mode="team")
    assert set(envs_module.DEFAULT_REWARD_MODE.values()) <= set(envs_module.REWARD_MODES)


def test_env_defaults_follow_the_env_named_on_the_command_line():
    from cleanrl_marl import m2atd3

    mpe = envs_module.env_defaults(m2atd3.Args, ["--env", "simple_spread", "--seed", "3"])
    tank = envs_module.env_defaults(m2atd3.Args, ["--seed", "3", "--env=tank_scoring"])
    assert (mpe.batch_size, mpe.hidden_dim, mpe.actor_learning_rate) == (1024, 64, 0.01)
    assert (tank.batch_size, tank.hidden_dim, tank.actor_learning_rate) == (512, 128, 5e-4)
    assert tank.total_timesteps == 120_000 and tank.alpha == 0.5
    assert envs_module.env_defaults(m2atd3.Args, []).batch_size == 1024
