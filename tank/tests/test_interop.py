"""The tank env as other libraries use it: copies, SuperSuit's vector envs, PettingZoo's
conversions, trainers that keep sending actions for departed agents. Everything is compared
value by value against a plain env stepped with the same actions."""

from __future__ import annotations

import copy
import pickle

import cloudpickle
import numpy as np
import pytest
import supersuit as ss
from pettingzoo import ParallelEnv
from pettingzoo.utils.conversions import aec_to_parallel

from tank import battle_v0, scoring_v0

COPIERS = {
    "deepcopy": copy.deepcopy,
    "pickle": lambda env: pickle.loads(pickle.dumps(env)),
    "cloudpickle": lambda env: cloudpickle.loads(cloudpickle.dumps(env)),
}


def random_actions(rng: np.random.Generator, agents) -> dict[str, np.ndarray]:
    return {agent: rng.uniform(-1, 1, 3).astype(np.float32) for agent in agents}


def assert_same_step(expected: tuple, got: tuple) -> None:
    """Two ``step`` (or ``reset``) results are equal: keys, every array bit for bit, every value."""
    assert len(expected) == len(got)
    for want, have in zip(expected, got):
        assert want.keys() == have.keys()
        for agent in want:
            if isinstance(want[agent], dict):  # infos
                assert want[agent].keys() == have[agent].keys()
                np.testing.assert_array_equal(want[agent]["action_mask"], have[agent]["action_mask"])
                assert want[agent].get("outcome") == have[agent].get("outcome")
            else:
                np.testing.assert_array_equal(want[agent], have[agent])


@pytest.mark.parametrize("how", sorted(COPIERS))
@pytest.mark.parametrize("make", [lambda: battle_v0.parallel_env(controlled_teams=("red", "blue"), max_cycles=150),
                                  lambda: scoring_v0.parallel_env(max_cycles=120)], ids=["battle", "scoring"])
def test_a_copy_steps_exactly_like_the_original(how, make):
    env = make()
    rng = np.random.default_rng(1)
    env.reset(seed=4)
    for _ in range(40):  # copy mid-episode: bullets in flight, tanks moved, bricks shot
        env.step(random_actions(rng, env.agents))
    twin = COPIERS[how](env)
    episodes_ended = 0
    for _ in range(300):  # several episodes: the copies' resets continue the same random stream
        if not env.agents:
            assert not twin.agents
            episodes_ended += 1
            assert_same_step(env.reset(), twin.reset())
        actions = random_actions(rng, env.agents)
        assert_same_step(env.step(actions), twin.step(actions))
        np.testing.assert_array_equal(env.state(), twin.state())
    assert episodes_ended >= 1


def test_a_copy_renders_the_same_frames():
    env = battle_v0.parallel_env(render_mode="rgb_array")
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    env.render()  # the renderer exists now; the copy draws with its own
    twin = copy.deepcopy(env)
    for _ in range(5):
        actions = random_actions(rng, env.agents)
        env.step(actions)
        twin.step(actions)
    np.testing.assert_array_equal(env.render(), twin.render())
    env.close()
    twin.close()


def _arrays_in(value, seen: set[int], found: list[np.ndarray]) -> None:
    """Every numpy array reachable from ``value`` through attributes, slots and containers."""
    if id(value) in seen or isinstance(value, (str, bytes, int, float, type)) or value is None:
        return
    seen.add(id(value))
    if isinstance(value, np.ndarray):
        found.append(value)
        return
    if isinstance(value, dict):
        children = list(value.values())
    elif isinstance(value, (list, tuple, set, frozenset)):
        children = list(value)
    elif hasattr(value, "__dict__") or hasattr(type(value), "__slots__"):
        children = list(getattr(value, "__dict__", {}).values())
        children += [getattr(value, name) for name in getattr(type(value), "__slots__", ()) if hasattr(value, name)]
    else:
        return
    for child in children:
        _arrays_in(child, seen, found)


def test_no_stored_array_is_a_view_of_another():
    """What broke copies: a stored view is copied as an array of its own and stops following
    its base. No two arrays held by the env may share memory."""
    env = battle_v0.parallel_env(controlled_teams=("red", "blue"))
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    for _ in range(30):
        env.step(random_actions(rng, env.agents))
    arrays: list[np.ndarray] = []
    _arrays_in(env, set(), arrays)
    assert any(a is env.game.views for a in arrays) and len(arrays) > 10
    for i, a in enumerate(arrays):
        for b in arrays[i + 1:]:
            assert not np.shares_memory(a, b), (a.shape, b.shape)


class FixedAgents(ParallelEnv):
    """What fixed-size trainers do: every possible agent stays until the episode ends, one that
    left reads zeros, and the policy's action for every agent is sent to the env."""

    def __init__(self, env: ParallelEnv):
        self.env = env
        self.possible_agents = env.possible_agents
        self.metadata = env.metadata
        self.render_mode = None
        self.agents: list[str] = []

    def observation_space(self, agent):
        return self.env.observation_space(agent)

    def action_space(self, agent):
        return self.env.action_space(agent)

    def reset(self, seed=None, options=None):
        self.agents = list(self.possible_agents)
        return self.env.reset(seed=seed, options=options)

    def step(self, actions):
        observations, rewards, terminations, truncations, infos = self.env.step(actions)
        for agent in self.possible_agents:
            if agent not in observations:
                observations[agent] = np.zeros(self.observation_space(agent).shape, np.float32)
                rewards[agent], terminations[agent], truncations[agent], infos[agent] = 0.0, True, False, {}
        if not self.env.agents:
            self.agents = []
        return observations, rewards, terminations, truncations, infos


def _plain_rows(env, observations) -> np.ndarray:
    """The rows a fixed-size vector env shows for ``observations`` (zeros for agents that left)."""
    zeros = np.zeros(env.observation_layout.size, np.float32)
    return np.stack([observations.get(agent, zeros) for agent in env.possible_agents])


@pytest.mark.filterwarnings("ignore:ignoring actions for agents")
def test_supersuit_vector_env_with_deaths_matches_plain_envs():
    """Battle against the hard bot (red tanks die every episode) through SuperSuit's
    ``pettingzoo_env_to_vec_env_v1`` and ``concat_vec_envs_v1`` (which cloudpickles a copy per
    env), against two plain envs given each live agent's action."""
    make = lambda: battle_v0.parallel_env(bot_difficulty="hard")  # noqa: E731
    vec = ss.concat_vec_envs_v1(ss.pettingzoo_env_to_vec_env_v1(FixedAgents(make())), 2, num_cpus=0,
                                base_class="gymnasium")
    plains = [make(), make()]
    observations, _ = vec.reset(seed=10)
    plain_obs = [plain.reset(seed=10 + k)[0] for k, plain in enumerate(plains)]
    n = len(plains[0].possible_agents)
    rng = np.random.default_rng(0)
    departed_before_the_end = episodes = 0
    for _ in range(300):
        np.testing.assert_array_equal(observations, np.concatenate([_plain_rows(p, o) for p, o in zip(plains, plain_obs)]))
        actions = rng.uniform(-1, 1, (2 * n, 3)).astype(np.float32)
        observations, rewards, terminations, truncations, infos = vec.step(actions)
        for k, plain in enumerate(plains):
            live = list(plain.agents)
            plain_obs[k], plain_rewards, plain_terms, _, plain_infos = plain.step(
                {agent: actions[k * n + i] for i, agent in enumerate(plain.possible_agents) if agent in live})
            expected = [plain_rewards.get(agent, 0.0) for agent in plain.possible_agents]
            np.testing.assert_array_equal(rewards[k * n:(k + 1) * n], np.float32(expected))
            departed_before_the_end += sum(plain_terms.values()) if plain.agents else 0
            if not plain.agents:
                episodes += 1
                outcome = plain_infos[live[0]]["outcome"]
                assert outcome["winner"] in ("red", "blue", "draw")
                assert infos[k * n + plain.possible_agents.index(live[0])]["outcome"] == outcome
                plain_obs[k], _ = plain.reset()
    assert episodes >= 4 and departed_before_the_end >= 3  # the case under test did happen
    vec.close()


def test_supersuit_scoring_route_gives_the_plain_observations():
    """The issue's reproduction: the own-tank slot read zeros in SuperSuit's copies."""
    vec = ss.concat_vec_envs_v1(ss.pettingzoo_env_to_vec_env_v1(scoring_v0.parallel_env()), 2, num_cpus=0,
                                base_class="gymnasium")
    plains = [scoring_v0.parallel_env(), scoring_v0.parallel_env()]
    observations, _ = vec.reset(seed=0)
    expected = [plain.reset(seed=k)[0] for k, plain in enumerate(plains)]
    layout = plains[0].observation_layout
    own_alive = layout.slot_offset("friendly_tanks")
    rng = np.random.default_rng(2)
    for _ in range(50):
        np.testing.assert_array_equal(observations, np.concatenate([_plain_rows(p, o) for p, o in zip(plains, expected)]))
        assert (observations[:, own_alive] == 1.0).all()
        _, image = layout.split(observations)
        assert (image[:, 2, 12, 12] == 1.0).all()  # the own-unit channel holds the tank at the centre
        actions = rng.uniform(-1, 1, (6, 3)).astype(np.float32)
        observations, *_ = vec.step(actions)
        expected = [plain.step({a: actions[3 * k + i] for i, a in enumerate(plain.agents)})[0]
                    for k, plain in enumerate(plains)]
    vec.close()


def test_pettingzoo_conversions_match_the_plain_env():
    """``aec_to_parallel(env())`` runs the parallel env through PettingZoo's parallel -> AEC ->
    parallel conversions; with deaths, every dict equals the plain env's."""
    converted = aec_to_parallel(battle_v0.env(bot_difficulty="hard"))
    plain = battle_v0.parallel_env(bot_difficulty="hard")
    rng = np.random.default_rng(5)
    deaths = 0
    assert_same_step(plain.reset(seed=3), converted.reset(seed=3))
    for _ in range(300):
        if not plain.agents:
            assert_same_step(plain.reset(), converted.reset())
        actions = random_actions(rng, plain.agents)
        expected = plain.step(actions)
        assert_same_step(expected, converted.step(actions))
        assert converted.agents == plain.agents
        deaths += sum(expected[2].values()) if plain.agents else 0
    assert deaths >= 3
