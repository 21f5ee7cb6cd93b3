"""The replay buffer the scripts share (cleanrl_marl/buffers.py): wrap-around, agent-first samples, bit-packed images."""

import subprocess
import sys

import numpy as np
import pytest
import torch

from cleanrl_marl.buffers import ReplayBuffer, StoredObservations
from cleanrl_marl.envs import make_env


def test_replay_buffer_wraps_around_and_samples_agent_first():
    rb = ReplayBuffer(6, [1, 1], None, joint_action_size=1, n_agents=3, num_envs=2, device="cpu")
    for start in range(0, 8, 2):
        rows = np.arange(start, start + 2, dtype=np.float32)
        rb.add(np.stack([rows, rows], 1), np.stack([rows, rows], 1) + 2, rows[:, None],
               np.repeat(rows[:, None], 3, 1), np.zeros((2, 3)), episode_ended=np.zeros(2, bool))
    assert rb.size == 6
    assert sorted(rb.dense[:, 0].tolist()) == [2.0, 3.0, 4.0, 5.0, 6.0, 7.0]
    obs, next_obs, actions, rewards, terminations = rb.sample(64, np.random.default_rng(0))
    assert rewards.shape == (3, 64) and terminations.shape == (3, 64)
    assert set(obs[:, 0].tolist()) == {2.0, 3.0, 4.0, 5.0, 6.0, 7.0}  # the newest step included
    torch.testing.assert_close(next_obs[:, 0], obs[:, 0] + 2)
    torch.testing.assert_close(rewards[0], obs[:, 0])
    torch.testing.assert_close(actions[:, 0], obs[:, 0])


def test_replay_buffer_stores_images_as_bits_and_each_observation_once():
    """Two agents with 3 dense values and a 10-value binary image each, 2 env copies; copy 1's episode ends."""
    rng = np.random.default_rng(0)
    rb = ReplayBuffer(8, [13, 13], (10,), joint_action_size=2, n_agents=2, num_envs=2, device="cpu")
    assert rb.dense.shape == (8, 6) and rb.bits.shape == (8, 4) and rb.bits.dtype == np.uint8

    def observation():
        obs = rng.integers(0, 2, size=(2, 26)).astype(np.float32)
        obs[:, [0, 1, 2, 13, 14, 15]] = rng.normal(size=(2, 6))
        return obs

    obs, transitions = observation(), []
    for step in range(3):
        real_next = observation()
        ended = np.array([False, step == 1])
        next_obs = real_next.copy()
        if ended[1]:
            next_obs[1] = observation()[1]  # auto-reset: the next step starts a new episode
        rb.add(obs, real_next, np.zeros((2, 2)), np.zeros((2, 2)), np.zeros((2, 2)), episode_ended=ended)
        transitions += [(obs[k].copy(), real_next[k].copy()) for k in range(2)]
        obs = next_obs
    sampled_obs, sampled_next, *_ = rb.sample(200, np.random.default_rng(1))
    assert isinstance(sampled_obs, StoredObservations) and sampled_obs.binary.dtype == torch.uint8
    assert sampled_obs.dense.shape == (200, 6) and sampled_obs.binary.shape == (200, 2, 10)  # no pixels: 10 channels
    expected = {tuple(o): n for o, n in transitions}
    for o, n in zip(sampled_obs.joint_rows().numpy(), sampled_next.joint_rows().numpy()):
        np.testing.assert_array_equal(n, expected[tuple(o)])
    with pytest.raises(ValueError, match="0 or 1"):
        rb.add(np.full((2, 26), 0.5, np.float32), obs, np.zeros((2, 2)), np.zeros((2, 2)), np.zeros((2, 2)),
               episode_ended=np.zeros(2, bool))


def test_sampled_images_are_bytes_pixel_major():
    """One agent, 2 dense values and a (2 channels, 3 x 3) binary image: binary[b, 0, y, x, c] = image[c, y, x]."""
    rb = ReplayBuffer(2, [20], (2, 3, 3), joint_action_size=1, n_agents=1, num_envs=1, device="cpu")
    image = (np.arange(18).reshape(2, 3, 3) % 3 == 0).astype(np.float32)
    obs = np.concatenate([[0.5, -2.0], image.ravel()])[None].astype(np.float32)
    rb.add(obs, obs, np.zeros((1, 1)), np.zeros((1, 1)), np.zeros((1, 1)), episode_ended=np.zeros(1, bool))
    sampled, *_ = rb.sample(1, np.random.default_rng(0))
    assert sampled.binary.dtype == torch.uint8 and sampled.binary.shape == (1, 1, 3, 3, 2)
    np.testing.assert_array_equal(sampled.binary[0, 0].numpy(), image.transpose(1, 2, 0))
    np.testing.assert_array_equal(sampled.dense.numpy(), [[0.5, -2.0]])
    np.testing.assert_array_equal(sampled.joint_rows().numpy(), obs)


def test_replay_buffer_with_binary_parts_needs_one_observation_size():
    with pytest.raises(ValueError, match=r"one observation size for all agents; got \[13, 12\]"):
        ReplayBuffer(8, [13, 12], (10,), joint_action_size=2, n_agents=2, num_envs=2, device="cpu")


def test_replay_buffer_too_large_for_the_ram_fails_at_once_with_advice():
    with pytest.raises(MemoryError, match="lower --buffer-size"):
        ReplayBuffer(10**12, [100], None, joint_action_size=1, n_agents=1, num_envs=1, device="cpu")


@pytest.mark.parametrize("env_id, binary", [("simple_speaker_listener", False), ("tank_scoring", True)])
def test_the_buffer_of_an_env_stores_its_images_as_bits(env_id, binary):
    envs = make_env(env_id, num_envs=2)
    rb = ReplayBuffer.for_envs(10, envs, "cpu")
    image_sizes = [int(np.prod(layout.image_shape)) if binary else 0 for layout in envs.observation_layouts]
    assert rb.has_bits == binary and rb.num_envs == 2 and rb.actions.shape == (10, sum(envs.action_sizes))
    assert rb.dense.shape[1] == sum(envs.observation_sizes) - sum(image_sizes)
    assert rb.bits.shape[1] == sum(-(-size // 8) for size in image_sizes)
    envs.close()


FAULTS_OF_A_THIRD_ROUND = """
import resource, sys
import numpy as np
from cleanrl_marl.buffers import keep_freed_memory
if sys.argv[1] == "keep":
    keep_freed_memory()
for round in range(3):  # 15 arrays of 4 MB written, then all freed, as an update's tensors are
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    arrays = [np.ones(2**20, dtype=np.float32) for _ in range(15)]
    del arrays
print(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's malloc")
def test_freed_memory_is_kept_so_the_next_update_does_not_fault_it_in_again():
    faults = {mode: int(subprocess.run([sys.executable, "-c", FAULTS_OF_A_THIRD_ROUND, mode], capture_output=True,
                                       text=True, check=True).stdout) for mode in ("default", "keep")}
    assert faults["default"] > 2_000  # given back and faulted in again, 4 KB a fault (7,150 measured here)
    assert faults["keep"] < 200
