"""The replay buffer the algorithm scripts import (as CleanRL's scripts import ``cleanrl_utils.buffers``).

One buffer serves every script: transitions of all agents as joint rows, each observation stored
once, the binary image planes of the tank observations packed 8 to a byte (docs/matd3.md#tank).

`slices_of` gives each agent's block of a joint row (observations, actions) from the per-agent sizes;
`encoder_inputs` lays a sampled batch out as the scripts' networks read it (tank: the images once per batch).
A tank batch's observations come out of the buffer as `StoredObservations` (the image planes as bytes), and
`encoder_inputs` turns their bytes straight into the float images the CNN reads: one pass over the images
instead of three (float rows, then the channels-last copy; docs/matd3.md#cost).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
from typing import NamedTuple, Sequence

import numpy as np
import torch


def slices_of(sizes: Sequence[int]) -> list[slice]:
    """Consecutive slices for blocks of the given sizes: [3, 11] -> [slice(0, 3), slice(3, 14)]."""
    ends = np.cumsum(sizes)
    return [slice(int(end - size), int(end)) for size, end in zip(sizes, ends)]


def keep_freed_memory() -> None:
    """Ask glibc's malloc to keep freed memory in the process instead of returning it to the system.

    Every update makes and frees tens of MB (the sampled batch, the activations and gradients). With
    glibc's default, adaptive thresholds the process gives that memory back after an update and faults it
    in again at the next, page by page, a noticeable share of a tank run's time (docs/matd3.md#cost).
    Allocations up to 32 MB (glibc's maximum) then come from the heap, and up to 1 GB of freed heap is kept.
    Process-wide, so the scripts call it once at the start of a run; it changes no result. Elsewhere than
    glibc: nothing.
    """
    libc_name = ctypes.util.find_library("c")
    libc = ctypes.CDLL(libc_name) if libc_name else None
    if libc is None or not hasattr(libc, "mallopt") or not hasattr(libc, "gnu_get_libc_version"):
        return
    m_trim_threshold, m_mmap_threshold = -1, -3  # glibc's malloc.h
    libc.mallopt(m_mmap_threshold, 32 * 2**20)
    libc.mallopt(m_trim_threshold, 2**30)


def whole_steps(capacity: int, num_envs: int) -> int:
    """The rows a buffer of ``capacity`` transitions holds: whole steps of ``num_envs`` rows (the next observation
    of a row is ``num_envs`` rows on)."""
    return -(-capacity // num_envs) * num_envs


class StoredObservations(NamedTuple):
    """A sampled batch of joint observations with binary parts (tank), as the buffer stores them, on the device.

    `dense` (B, n_agents * dense_size) float32: each agent's non-binary part (tank: its unit features) in turn;
    `binary` (B, n_agents, *pixels, channels) uint8: each agent's binary part (tank: its image planes, 0 or 1),
    pixel-major (channels last), the order the buffer keeps it in and the CPU convolutions read fastest.
    `joint_rows()` gives the env's flat rows; `encoder_inputs` reads the parts without making them.
    """

    dense: torch.Tensor
    binary: torch.Tensor

    def joint_rows(self) -> torch.Tensor:
        """The joint observations (B, joint_obs) as the env gave them: each agent's dense part, then its binary part."""
        batch_size, n_agents = self.binary.shape[:2]
        binary = self.binary.movedim(-1, 2).flatten(2)  # (B, n, channels * pixels), the env's order
        return torch.cat([self.dense.view(batch_size, n_agents, -1), binary.to(self.dense.dtype)], 2).view(batch_size, -1)


class ReplayBuffer:
    """Transitions of all agents as joint rows; each observation is stored once, binary image planes as bits.

    Row r holds copy k's joint observation of one step, r = (step * num_envs + k) % capacity. Its next
    observation is row r + num_envs, except for the newest step (kept in `latest_next_obs`) and for
    transitions that ended an episode (their real last observation is kept in `final_obs`). With a
    `binary_shape` (tank: the image's (channels, height, width)), every agent's observation has one size
    and ends with a part of that shape that holds only 0 and 1: it is stored as bits, pixel-major, and
    `sample` gives the observations as `StoredObservations`.
    """

    def __init__(self, capacity: int, observation_sizes: Sequence[int], binary_shape: Sequence[int] | None,
                 joint_action_size: int, n_agents: int, num_envs: int, device: str | torch.device):
        capacity = whole_steps(capacity, num_envs)
        if binary_shape is not None and len(set(observation_sizes)) > 1:
            raise ValueError(f"binary observation parts need one observation size for all agents; "
                             f"got {list(observation_sizes)}")
        self.capacity, self.num_envs, self.device, self.size, self.pos = capacity, num_envs, device, 0, 0
        self.n_agents, self.joint_obs_size = n_agents, sum(observation_sizes)
        self.has_bits = binary_shape is not None  # MPE: no binary parts, the dense rows are the observations
        self.binary_shape = tuple(binary_shape or ())
        self.binary_size = int(np.prod(self.binary_shape)) if self.has_bits else 0
        dense = self.joint_obs_size - n_agents * self.binary_size
        bits = n_agents * -(-self.binary_size // 8)
        needed = capacity * (4 * (dense + joint_action_size + 2 * n_agents) + bits)
        available = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
        if needed > 0.8 * available:  # fail now with advice, not later with the OOM killer
            raise MemoryError(f"a replay buffer of {capacity:,} transitions needs {needed / 2**30:.1f} GiB "
                              f"of {available / 2**30:.1f} GiB RAM: lower --buffer-size")
        self.dense = np.zeros((capacity, dense), dtype=np.float32)
        self.bits = np.zeros((capacity, bits), dtype=np.uint8)
        self.actions = np.zeros((capacity, joint_action_size), dtype=np.float32)
        self.rewards = np.zeros((capacity, n_agents), dtype=np.float32)
        self.terminations = np.zeros((capacity, n_agents), dtype=np.float32)
        self.latest_next_obs = np.zeros((num_envs, self.joint_obs_size), dtype=np.float32)  # packed when sampled
        self.final_obs = {}  # row -> packed real last observation of an episode that ended there
        self.has_final_obs = np.zeros(capacity, dtype=bool)

    @classmethod
    def for_envs(cls, capacity: int, envs, device: str | torch.device) -> "ReplayBuffer":
        """The buffer of a `VecEnv`'s transitions: the agents' images (their `observation_layout`, tank) stored as bits."""
        layout = envs.observation_layouts[0]
        return cls(capacity, envs.observation_sizes, layout.image_shape if layout else None, sum(envs.action_sizes),
                   envs.num_agents, envs.num_envs, device)

    def pack(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Joint observations (N, joint_obs) -> (dense floats, packed bits), new arrays; refuses non-binary image values."""
        if not self.has_bits:
            return np.array(obs, dtype=np.float32), np.zeros((len(obs), 0), dtype=np.uint8)
        per_agent = obs.reshape(len(obs), self.n_agents, -1)
        dense = per_agent[:, :, : -self.binary_size].reshape(len(obs), -1)
        binary = per_agent[:, :, -self.binary_size :].reshape(len(obs), self.n_agents, *self.binary_shape)
        binary = np.moveaxis(binary, 2, -1)  # pixel-major: (N, n, *pixels, channels)
        if not ((binary == 0.0) | (binary == 1.0)).all():
            raise ValueError("observation values stored as bits must be 0 or 1")
        bits = np.packbits(binary.astype(np.uint8).reshape(len(obs), self.n_agents, -1), axis=2)
        return dense, bits.reshape(len(obs), -1)

    def stored_observations(self, dense: np.ndarray, bits: np.ndarray) -> torch.Tensor | StoredObservations:
        """Packed rows (dense floats, bits) -> what `sample` gives: MPE's float rows, tank's bits as bytes."""
        as_tensor = lambda array: torch.as_tensor(array, device=self.device)
        if not self.has_bits:
            return as_tensor(dense)
        channels, *pixels = self.binary_shape
        binary = np.unpackbits(bits.reshape(len(bits), self.n_agents, -1), axis=2, count=self.binary_size)
        return StoredObservations(as_tensor(dense), as_tensor(binary.reshape(len(bits), self.n_agents, *pixels, channels)))

    def add(self, obs: np.ndarray, real_next_obs: np.ndarray, actions: np.ndarray, rewards: np.ndarray,
            terminations: np.ndarray, episode_ended: np.ndarray) -> None:
        """One step of every env copy: arrays (num_envs, ...) of joint observations, the real next
        observations (an ended episode's last, not the next one's first), executed joint actions,
        per-agent rewards and terminations, and whether each copy's episode ended at this step."""
        rows = self.pos + np.arange(self.num_envs)
        for row in rows[self.has_final_obs[rows]].tolist():
            del self.final_obs[row]
        self.has_final_obs[rows] = episode_ended
        self.dense[rows], self.bits[rows] = self.pack(obs)
        self.actions[rows], self.rewards[rows], self.terminations[rows] = actions, rewards, terminations
        for k in np.flatnonzero(episode_ended):  # the next row holds the next episode's first observation
            self.final_obs[int(rows[k])] = self.pack(real_next_obs[k : k + 1])
        self.latest_next_obs[:] = real_next_obs
        self.pos = (self.pos + self.num_envs) % self.capacity
        self.size = min(self.size + self.num_envs, self.capacity)

    def sample(self, batch_size: int, rng: np.random.Generator) -> tuple[torch.Tensor | StoredObservations, ...]:
        """(obs, next_obs) as (B, joint_obs) tensors (MPE) or `StoredObservations` (tank), actions as (B, joint),
        (rewards, terminations) as (n_agents, B)."""
        return self.sample_rows(rng.integers(0, self.size, size=batch_size))

    def sample_rows(self, rows: np.ndarray) -> tuple[torch.Tensor | StoredObservations, ...]:
        """The transitions of the given buffer rows, as :meth:`sample` gives them."""
        next_rows = (rows + self.num_envs) % self.capacity
        next_dense, next_bits = self.dense[next_rows], self.bits[next_rows]  # copies: replaced below where needed
        newest_start = (self.pos - self.num_envs) % self.capacity
        newest = np.flatnonzero((rows >= newest_start) & (rows < newest_start + self.num_envs))
        if len(newest):  # a few rows at most: packed here rather than at every step
            next_dense[newest], next_bits[newest] = self.pack(self.latest_next_obs[rows[newest] % self.num_envs])
        ended = np.flatnonzero(self.has_final_obs[rows])
        if len(ended):
            finals = [self.final_obs[row] for row in rows[ended].tolist()]
            next_dense[ended] = np.concatenate([dense for dense, _ in finals])
            next_bits[ended] = np.concatenate([bits for _, bits in finals])
        as_tensor = lambda array: torch.as_tensor(array, device=self.device)
        # rewards and terminations agent-first, (n_agents, B), like the critics' outputs
        return (self.stored_observations(self.dense[rows], self.bits[rows]),
                self.stored_observations(next_dense, next_bits), as_tensor(self.actions[rows]),
                as_tensor(self.rewards[rows]).T, as_tensor(self.terminations[rows]).T)


class SeedReplayBuffers:
    """The replay buffers of a run that trains several seeds at once: one buffer per seed, stored as one.

    Seed k's buffer holds the transitions of its own group of env copies (``make_env(..., groups=K)``: copies
    k * E to (k + 1) * E - 1) and is sampled with seed k's own generator, so each seed's batches are the ones its
    run alone samples. The seeds' rows are interleaved in one :class:`ReplayBuffer` of K * E copies (a step's
    rows: seed 0's E copies, then seed 1's, ...), so that a step is one write whatever K is: row i of seed k's
    own buffer is row (i // E) * K * E + k * E + i % E of the store, and its next observation, E rows on in its
    own buffer, is K * E rows on in the store. ``sample`` stacks the seeds' batches on a leading seed axis.
    """

    def __init__(self, capacity: int, observation_sizes: Sequence[int], binary_shape: Sequence[int] | None,
                 joint_action_size: int, n_agents: int, num_envs: int, num_seeds: int, device: str | torch.device):
        self.num_envs, self.num_seeds = num_envs, num_seeds  # each seed's env copies
        self.capacity = whole_steps(capacity, num_envs)  # each seed's, as its run alone has it
        self.store = ReplayBuffer(self.capacity * num_seeds, observation_sizes, binary_shape, joint_action_size,
                                  n_agents, num_envs * num_seeds, device)

    @classmethod
    def for_envs(cls, capacity: int, envs, num_seeds: int, device: str | torch.device) -> "SeedReplayBuffers":
        """One buffer of ``capacity`` transitions per seed for a `VecEnv` made with ``groups=num_seeds``."""
        layout = envs.observation_layouts[0]
        return cls(capacity, envs.observation_sizes, layout.image_shape if layout else None, sum(envs.action_sizes),
                   envs.num_agents, envs.num_envs // num_seeds, num_seeds, device)

    @property
    def size(self) -> int:
        """The transitions each seed's buffer holds."""
        return self.store.size // self.num_seeds

    def add(self, obs: np.ndarray, real_next_obs: np.ndarray, actions: np.ndarray, rewards: np.ndarray,
            terminations: np.ndarray, episode_ended: np.ndarray) -> None:
        """One step of every env copy (arrays (K * E, ...), as :meth:`ReplayBuffer.add`): seed k's rows into its buffer."""
        self.store.add(obs, real_next_obs, actions, rewards, terminations, episode_ended)

    def add_to_every_seed(self, obs: np.ndarray, real_next_obs: np.ndarray, actions: np.ndarray, rewards: np.ndarray,
                          terminations: np.ndarray, episode_ended: np.ndarray) -> None:
        """One step of E rows into every seed's buffer alike (recorded games, ``--demonstrations``)."""
        every = lambda array: np.concatenate([array] * self.num_seeds)
        self.store.add(every(obs), every(real_next_obs), every(actions), every(rewards), every(terminations),
                       every(episode_ended))

    def sample(self, batch_size: int, rngs: Sequence[np.random.Generator]) -> tuple:
        """Each seed's batch from its buffer with its generator, as :meth:`ReplayBuffer.sample` gives it, stacked:
        (seeds, B, ...) tensors (tank's observations a `StoredObservations` of such), (rewards, terminations)
        (seeds, n_agents, B)."""
        own_rows = np.stack([rng.integers(0, self.size, size=batch_size) for rng in rngs])  # (seeds, B), own order
        seed_offsets = np.arange(self.num_seeds)[:, None] * self.num_envs
        rows = (own_rows // self.num_envs) * self.store.num_envs + seed_offsets + own_rows % self.num_envs
        obs, next_obs, actions, rewards, terminations = self.store.sample_rows(rows.reshape(-1))
        by_seed = lambda x: x.unflatten(0, (self.num_seeds, batch_size))
        if isinstance(obs, StoredObservations):
            obs, next_obs = (StoredObservations(by_seed(o.dense), by_seed(o.binary)) for o in (obs, next_obs))
        else:
            obs, next_obs = by_seed(obs), by_seed(next_obs)
        per_agent = lambda x: x.unflatten(1, (self.num_seeds, batch_size)).transpose(0, 1)  # (n, K * B) -> (K, n, B)
        return obs, next_obs, by_seed(actions), per_agent(rewards), per_agent(terminations)


def encoder_inputs(joint_obs: torch.Tensor | StoredObservations, obs_slices: Sequence[slice],
                   encoder: torch.nn.Module):
    """A sampled batch as the networks read it: (each agent's input for its actor, the critics' input).

    The batch has a leading seed axis (seeds, B, ...), as :class:`SeedReplayBuffers` gives it. MPE (`encoder`
    is the identity): slices of the joint observation (seeds, B, joint_obs), views. Tank (the scripts'
    `Encoder`, with its `n_features`, `image_shape` and `seen_side`): each tank's unit features (seeds, B, F)
    and image, the images (the part the CNN sees, `Encoder.split`) made once per batch into one channels-last
    float block, every seed's channels side by side as the encoders' grouped convolutions read them: per tank
    (B, seeds * C, H, W) laid out (B, H, W, seeds * C). The CPU convolutions are faster on that layout, and
    every encoder of the update reads the one block instead of copying a strided view of the rows at every
    call, forward and backward (docs/matd3.md#tank). From the buffer's `StoredObservations` the block is made
    from the bytes in one pass; from flat float rows (seeds, B, joint_obs) it is copied out of them. Either
    gives the numbers every network reading the flat batch (`[joint_obs[..., s] for s in obs_slices],
    joint_obs`) gives (tests/test_tank_update.py). The critics' input is (units (seeds, n, B, F), images
    (n, B, seeds * C, H, W)).
    """
    if isinstance(encoder, torch.nn.Identity):
        return [joint_obs[..., s] for s in obs_slices], joint_obs
    n_agents = len(obs_slices)
    if isinstance(joint_obs, StoredObservations):  # bytes, pixel-major: (seeds, B, n, H, W, C)
        side = encoder.seen_side
        units = joint_obs.dense.unflatten(2, (n_agents, encoder.n_features)).transpose(1, 2)  # (seeds, n, B, F), a view
        images = joint_obs.binary[:, :, :, :side, :side].permute(2, 1, 3, 4, 0, 5)  # (n, B, H, W, seeds, C), a view
        images = images.to(units.dtype, memory_format=torch.contiguous_format)  # one pass: the view made floats
    else:
        seeds = joint_obs.shape[0]
        units, images = encoder.split(joint_obs.reshape(seeds, -1, joint_obs.shape[2] // n_agents))  # (seeds, B * n)
        units, images = units.unflatten(1, (-1, n_agents)).transpose(1, 2), images.unflatten(1, (-1, n_agents))
        images = images.permute(2, 1, 4, 5, 0, 3).contiguous()  # (n, B, H, W, seeds, C)
    images = images.flatten(-2).permute(0, 1, 4, 2, 3)  # read as (n, B, seeds * C, H, W): channels-last
    return [(units[:, j], images[j]) for j in range(n_agents)], (units, images)
