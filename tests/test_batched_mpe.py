"""The batched mpe tasks step exactly like mpe2 from the same state, copy by copy."""

from __future__ import annotations

import numpy as np
import pytest
from mpe2 import simple_speaker_listener_v4, simple_spread_v4

from cleanrl_marl.batched_mpe import (
    BatchedSimpleSpeakerListener,
    BatchedSimpleSpread,
    make_batched_mpe,
)

MPE2_MODULES = {"simple_spread": simple_spread_v4, "simple_speaker_listener": simple_speaker_listener_v4}
NUM_ENVS = 4
EPISODES = 3
TOLERANCE = 1e-5


def make_mpe2(task: str, **task_kwargs):
    return MPE2_MODULES[task].parallel_env(continuous_actions=True, max_cycles=25, **task_kwargs)


def state_of_mpe2(batched, mpe2_envs) -> dict:
    """The batched env's state with copy k set to the world of ``mpe2_envs[k]`` (for ``set_state``)."""
    state = batched.get_state()
    for k, env in enumerate(mpe2_envs):
        world, raw = env.unwrapped.world, env.unwrapped
        assert [agent.name for agent in world.agents] == batched.agents
        state["steps"][k] = raw.steps
        if isinstance(batched, BatchedSimpleSpread):
            assert raw.local_ratio == batched.local_ratio
            state["agent_pos"][k] = [agent.state.p_pos for agent in world.agents]
            state["agent_vel"][k] = [agent.state.p_vel for agent in world.agents]
            state["landmark_pos"][k] = [landmark.state.p_pos for landmark in world.landmarks]
        else:
            speaker, listener = world.agents
            state["goal"][k] = world.landmarks.index(speaker.goal_b)
            state["speaker_pos"][k], state["message"][k] = speaker.state.p_pos, speaker.state.c
            state["listener_pos"][k], state["listener_vel"][k] = listener.state.p_pos, listener.state.p_vel
            state["landmark_pos"][k] = [landmark.state.p_pos for landmark in world.landmarks]
            state["landmark_colors"][k] = [landmark.color for landmark in world.landmarks]
    return state


def crowd_spread_agents(mpe2_env, rng: np.random.Generator) -> None:
    """Put spread agents almost on top of each other, so contact forces and penalties are exercised."""
    centre = rng.uniform(-0.5, 0.5, 2)
    for agent in mpe2_env.unwrapped.world.agents:
        agent.state.p_pos = centre + rng.uniform(-0.1, 0.1, 2)


def run_side_by_side(task: str, seed: int, crowd: bool = False, **task_kwargs) -> dict[str, int]:
    """Step NUM_ENVS mpe2 envs and one batched env with the same random actions for
    EPISODES full episodes; assert equality at every step; return a few statistics."""
    mpe2_envs = [make_mpe2(task, **task_kwargs) for _ in range(NUM_ENVS)]
    batched = make_batched_mpe(task, NUM_ENVS, **task_kwargs)
    assert batched.agents == mpe2_envs[0].possible_agents
    rng = np.random.default_rng(seed)
    stats = {"collision_steps": 0}
    for episode in range(EPISODES):
        observations = {}
        for index, env in enumerate(mpe2_envs):
            observations[index], _ = env.reset(seed=seed * 1000 + episode * NUM_ENVS + index)
            if crowd and index % 2 == 0:
                crowd_spread_agents(env, rng)
                observations[index] = {a: env.unwrapped.observe(a) for a in env.agents}
        batched.set_state(state_of_mpe2(batched, mpe2_envs))
        assert_observations_match(batched.observations(), observations, batched.agents, "after load")

        for step in range(1, batched.max_cycles + 1):
            actions = [
                rng.uniform(0.0, 1.0, (NUM_ENVS, size)).astype(np.float32) for size in batched.action_sizes
            ]
            batched_obs, batched_rewards, batched_truncated = batched.step(actions)
            assert batched_rewards.shape == (NUM_ENVS, batched.num_agents)
            assert batched_rewards.dtype == np.float32
            assert batched_truncated.dtype == np.bool_
            expected_rewards = np.zeros((NUM_ENVS, batched.num_agents))
            for index, env in enumerate(mpe2_envs):
                obs, rewards, terminations, truncations, _ = env.step(
                    {agent: actions[k][index] for k, agent in enumerate(batched.agents)}
                )
                observations[index] = obs
                expected_rewards[index] = [rewards[agent] for agent in batched.agents]
                for agent in batched.agents:
                    assert not terminations[agent]
                    assert batched_truncated[index] == truncations[agent], f"{task} step {step} env {index}"
                if task == "simple_spread":
                    stats["collision_steps"] += has_collision(env)
            where = f"{task} episode {episode} step {step}"
            np.testing.assert_allclose(batched_rewards, expected_rewards, atol=TOLERANCE, rtol=0, err_msg=where)
            assert_observations_match(batched_obs, observations, batched.agents, where)
            assert batched_truncated.all() == (step == batched.max_cycles)
    return stats


def has_collision(mpe2_env) -> bool:
    """Whether two spread agents overlap in the mpe2 world (so contact forces act)."""
    agents = mpe2_env.unwrapped.world.agents
    return any(
        np.linalg.norm(a.state.p_pos - b.state.p_pos) < a.size + b.size
        for i, a in enumerate(agents)
        for b in agents[i + 1 :]
    )


def assert_observations_match(batched_obs, mpe2_obs, agents, where: str) -> None:
    for k, agent in enumerate(agents):
        assert batched_obs[k].dtype == np.float32
        expected = np.stack([mpe2_obs[index][agent] for index in range(len(mpe2_obs))])
        np.testing.assert_allclose(batched_obs[k], expected, atol=TOLERANCE, rtol=0, err_msg=f"{agent} {where}")


@pytest.mark.parametrize("seed", [0, 1])
def test_simple_spread_matches_mpe2(seed):
    stats = run_side_by_side("simple_spread", seed, crowd=True)
    # The crowded starts must actually have produced collisions, or contact physics went untested.
    assert stats["collision_steps"] > 0


@pytest.mark.parametrize("task_kwargs", [{"N": 4}, {"N": 2, "local_ratio": 0.2}])
def test_simple_spread_options_match_mpe2(task_kwargs):
    run_side_by_side("simple_spread", 5, crowd=True, **task_kwargs)


@pytest.mark.parametrize("seed", [0, 1])
def test_simple_speaker_listener_matches_mpe2(seed):
    run_side_by_side("simple_speaker_listener", seed)


@pytest.mark.parametrize("task", sorted(MPE2_MODULES))
def test_spaces_match_mpe2(task):
    mpe2_env = make_mpe2(task)
    batched = make_batched_mpe(task, 2)
    assert batched.agents == mpe2_env.possible_agents
    for k, agent in enumerate(mpe2_env.possible_agents):
        action_space = mpe2_env.action_space(agent)
        assert batched.action_sizes[k] == action_space.shape[0]
        assert batched.observation_sizes[k] == mpe2_env.observation_space(agent).shape[0]
        np.testing.assert_array_equal(batched.action_lows[k], action_space.low)
        np.testing.assert_array_equal(batched.action_highs[k], action_space.high)
    observations = batched.reset(seed=3)
    assert [obs.shape for obs in observations] == [(2, size) for size in batched.observation_sizes]


@pytest.mark.parametrize("task", sorted(MPE2_MODULES))
def test_reset_envs_changes_only_masked_copies(task):
    batched = make_batched_mpe(task, 5)
    batched.reset(seed=7)
    move_up_right = np.tile(np.array([0, 0, 1, 0, 1], dtype=np.float32), (5, 1))
    message = np.full((5, 3), 0.7, dtype=np.float32)
    actions = [move_up_right if size == 5 else message for size in batched.action_sizes]
    for _ in range(3):
        batched.step(actions)
    before = batched.observations()
    mask = np.array([True, False, True, False, False])
    batched.reset_envs(mask)
    after = batched.observations()
    for old, new in zip(before, after):
        np.testing.assert_array_equal(old[~mask], new[~mask])
    # The listener's / spread agents' velocities are zero again only in the re-sampled copies.
    listener_or_first = after[-1] if task == "simple_speaker_listener" else after[0]
    np.testing.assert_array_equal(listener_or_first[mask, :2], 0.0)
    assert np.all(np.abs(listener_or_first[~mask, :2]) > 0)
    # Step counters restart only in the masked copies: they truncate later.
    truncated_at = {}
    for step in range(4, batched.max_cycles + 4):
        _, _, truncated = batched.step([np.zeros((5, size), dtype=np.float32) for size in batched.action_sizes])
        for index in np.flatnonzero(truncated):
            truncated_at.setdefault(int(index), step)
    assert truncated_at == {0: 28, 1: 25, 2: 28, 3: 25, 4: 25}


def test_reset_with_seed_is_repeatable():
    first = BatchedSimpleSpread(3).reset(seed=11)
    second = BatchedSimpleSpread(3).reset(seed=11)
    other = BatchedSimpleSpread(3).reset(seed=12)
    for a, b, c in zip(first, second, other):
        np.testing.assert_array_equal(a, b)
        assert not np.array_equal(a, c)


def test_reset_distributions_match_mpe2_ranges():
    spread = BatchedSimpleSpread(2000)
    spread.reset(seed=0)
    for positions in (spread.agent_pos, spread.landmark_pos):
        assert positions.min() >= -1 and positions.max() <= 1
        assert positions.min() < -0.99 and positions.max() > 0.99
    speaker_listener = BatchedSimpleSpeakerListener(2000)
    speaker_obs, _ = speaker_listener.reset(seed=0)
    colours, counts = np.unique(speaker_obs, axis=0, return_counts=True)
    expected = np.array([[0.15, 0.15, 0.65], [0.15, 0.65, 0.15], [0.65, 0.15, 0.15]], dtype=np.float32)
    np.testing.assert_array_equal(colours, expected)
    assert counts.min() > 600  # goal landmark drawn uniformly among the three


def test_bad_arguments_are_rejected():
    with pytest.raises(ValueError, match="unknown batched mpe task"):
        make_batched_mpe("simple_tag", 2)
    with pytest.raises(ValueError, match="does not take \\['radius'\\]"):
        make_batched_mpe("simple_spread", 2, radius=0.5)
    with pytest.raises(ValueError, match="continuous_actions=True only"):
        make_batched_mpe("simple_speaker_listener", 2, continuous_actions=False)
    with pytest.raises(ValueError, match="num_envs must be a positive integer, got 0"):
        make_batched_mpe("simple_spread", 0)
    with pytest.raises(ValueError, match="N must be a positive integer"):
        make_batched_mpe("simple_spread", 2, N=0)
    with pytest.raises(ValueError, match="local_ratio is a proportion"):
        make_batched_mpe("simple_spread", 2, local_ratio=1.5)
    with pytest.raises(ValueError, match="mask must be a bool array"):
        BatchedSimpleSpread(2).reset_envs(np.array([1, 0]))


def test_set_state_rejects_other_keys_and_shapes():
    spread = BatchedSimpleSpread(2)
    with pytest.raises(ValueError, match="expected the keys"):
        spread.set_state(BatchedSimpleSpeakerListener(2).get_state())
    wrong = BatchedSimpleSpread(3).get_state()
    with pytest.raises(ValueError, match="'agent_pos' has shape \\(3, 3, 2\\), expected \\(2, 3, 2\\)"):
        spread.set_state(wrong)


def test_local_ratio_mixes_rewards_like_mpe2():
    """With local_ratio 1 only collision penalties remain; with 0 only the global distance term."""
    for local_ratio in (0.0, 1.0):
        mpe2_env = simple_spread_v4.parallel_env(continuous_actions=True, local_ratio=local_ratio)
        mpe2_env.reset(seed=5)
        for index, agent in enumerate(mpe2_env.unwrapped.world.agents):
            agent.state.p_pos = np.array([0.1, 0.1 + 0.05 * index])  # all overlapping
        batched = BatchedSimpleSpread(1, local_ratio=local_ratio)
        batched.set_state(state_of_mpe2(batched, [mpe2_env]))
        action = np.zeros((1, 5), dtype=np.float32)
        _, rewards, _ = batched.step([action] * 3)
        _, expected, _, _, _ = mpe2_env.step({agent: action[0] for agent in batched.agents})
        np.testing.assert_allclose(rewards[0], [expected[a] for a in batched.agents], atol=TOLERANCE)
