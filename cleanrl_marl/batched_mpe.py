"""Batched numpy versions of two mpe2 tasks, `num_envs` copies stepped at once.

mpe2's PettingZoo envs loop in Python over agents, entities and wrappers, which
caps training at a few thousand env steps per second. The classes here hold the
state of every copy in arrays shaped (num_envs, ...) and step all copies with
array operations. They reproduce mpe2 1.2 with continuous actions:

* `BatchedSimpleSpread`          == `mpe2.simple_spread_v4.parallel_env(continuous_actions=True)`
* `BatchedSimpleSpeakerListener` == `mpe2.simple_speaker_listener_v4.parallel_env(continuous_actions=True)`

tests/test_batched_mpe.py steps both side by side from the same state and checks
observations, rewards and truncation agree. See docs/batched_mpe.md.

Differences from mpe2, on purpose: actions are not checked here (``cleanrl_marl.envs``,
the layer the scripts use, checks them once for every backend; mpe2's wrapper clips them
with a warning), there is no rendering, the reset positions come from this class's own
random generator (same distributions), and ``get_state`` / ``set_state`` snapshot and
restore every copy exactly (the Q-bias tool rolls out from restored states).
"""

from __future__ import annotations

import inspect
from typing import Any, Sequence

import numpy as np

# World constants of mpe2's core.World / SimpleEnv, shared by both tasks.
DT = 0.1
DAMPING = 0.25
CONTACT_FORCE = 1e2
CONTACT_MARGIN = 1e-3
# SimpleEnv multiplies the movement action by this when an agent has no `accel`
# (no agent of these two tasks has one); entity mass is 1 everywhere.
SENSITIVITY = 5.0
# Continuous movement action layout: [no-op, -x, +x, -y, +y] (mpe2 takes
# u_x = a[2] - a[1], u_y = a[4] - a[3]; a[0] is ignored).
MOVE_ACTION_SIZE = 5


def movement_force(move_action: np.ndarray) -> np.ndarray:
    """Force (..., 2) of mpe2's continuous movement action (..., 5).

    The differences are taken in the action's own dtype, as mpe2 does on its
    float32 actions, then scaled in float64.
    """
    force_x = move_action[..., 2] - move_action[..., 1]
    force_y = move_action[..., 4] - move_action[..., 3]
    return np.stack([force_x, force_y], axis=-1).astype(np.float64) * SENSITIVITY


class AgentPairs:
    """The unordered pairs (a, b), a < b, of N agents, for pairwise physics without a Python loop."""

    def __init__(self, n: int) -> None:
        self.first, self.second = np.triu_indices(n, k=1)
        # incidence[i, p] = +1 if agent i is first in pair p, -1 if second: the
        # matrix that turns per-pair forces on `first` into per-agent forces.
        self.incidence = np.zeros((n, len(self.first)))
        self.incidence[self.first, np.arange(len(self.first))] = 1.0
        self.incidence[self.second, np.arange(len(self.first))] = -1.0

    def offsets(self, pos: np.ndarray) -> np.ndarray:
        """p_first - p_second for every pair, (E, P, 2), from positions (E, N, 2)."""
        return pos[:, self.first] - pos[:, self.second]

    def per_agent(self, pair_values: np.ndarray) -> np.ndarray:
        """Sum pair vectors (E, P, 2) onto agents, +value on first, -value on second: (E, N, 2)."""
        return self.incidence @ pair_values

    def count_per_agent(self, pair_flags: np.ndarray) -> np.ndarray:
        """For each agent, how many of its pairs are flagged: (E, P) bool -> (E, N) float."""
        return pair_flags.astype(np.float64) @ np.abs(self.incidence).T


def contact_forces(pos: np.ndarray, pairs: AgentPairs, size: float) -> np.ndarray:
    """Soft collision forces (E, N, 2) among N equally sized movable colliders at pos (E, N, 2).

    mpe2's softplus penetration: the force on a from b is
    contact_force * (p_a - p_b) / |p_a - p_b| * k * log(1 + exp(-(|p_a - p_b| - 2 size) / k)),
    and b gets its negative.
    """
    delta = pairs.offsets(pos)
    dist = norm(delta)
    penetration = np.logaddexp(0.0, -(dist - 2.0 * size) / CONTACT_MARGIN) * CONTACT_MARGIN
    pair_force = delta * (CONTACT_FORCE * penetration / dist)[..., None]
    return pairs.per_agent(pair_force)


def integrate(pos: np.ndarray, vel: np.ndarray, force: np.ndarray) -> None:
    """Advance movable entities one dt in place, in mpe2's order.

    Position moves with the old velocity, then velocity is damped and accelerated.
    (mpe2's max_speed clamp is skipped: no entity of these tasks sets max_speed.)
    """
    pos += vel * DT
    vel *= 1.0 - DAMPING
    vel += force * DT


def squared_norm(vectors: np.ndarray) -> np.ndarray:
    """x^2 + y^2 over the last axis (size 2): the same rounding as mpe2's
    sum(square(v)), without the overhead of a numpy reduction over two numbers."""
    x, y = vectors[..., 0], vectors[..., 1]
    return x * x + y * y


def norm(vectors: np.ndarray) -> np.ndarray:
    """Euclidean length over the last axis (size 2), rounded as mpe2's sqrt(sum(square(v)))."""
    return np.sqrt(squared_norm(vectors))


def pairwise_distances(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Euclidean distances (E, A, B) between points a (E, A, 2) and b (E, B, 2)."""
    return norm(a[:, :, None, :] - b[:, None, :, :])


def _require_positive_int(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"{name} must be a positive integer, got {value!r}")
    return int(value)


class _BatchedMPE:
    """What both tasks share: seeding, step counting, truncation, snapshots.

    Subclasses call this ``__init__`` with their agents and sizes, then allocate the state
    arrays named in ``STATE`` (each shaped (num_envs, ...)), and implement ``_sample_state`` (from the
    random generator it is given),
    ``_apply_actions`` (physics of one step), ``observations`` and ``_rewards``.
    """

    STATE: tuple[str, ...] = ()

    def __init__(self, num_envs: int, max_cycles: int, agents: list[str], observation_sizes: list[int],
                 action_sizes: list[int]) -> None:
        self.num_envs = _require_positive_int("num_envs", num_envs)
        self.max_cycles = _require_positive_int("max_cycles", max_cycles)
        self.agents = list(agents)
        self.observation_sizes = list(observation_sizes)
        self.action_sizes = list(action_sizes)
        self.action_lows = [np.zeros(size, dtype=np.float32) for size in self.action_sizes]
        self.action_highs = [np.ones(size, dtype=np.float32) for size in self.action_sizes]
        self._rngs = [np.random.default_rng()]  # one per group of copies (reset's seeds), in copy order
        self._steps = np.zeros(self.num_envs, dtype=np.int64)

    @property
    def num_agents(self) -> int:
        """Number of agents in every copy."""
        return len(self.agents)

    def reset(self, seed: int | Sequence[int] | None = None) -> list[np.ndarray]:
        """Re-sample every copy; with a seed, restart the random generator first.

        With several seeds the copies are that many equal groups in order, each drawn from its own generator:
        group g is what an env of ``num_envs / len(seed)`` copies reset with ``seed[g]`` would be (the seeds of
        a many-seed training run).
        """
        if seed is not None:
            seeds = [seed] if np.isscalar(seed) else list(seed)
            if not seeds or self.num_envs % len(seeds):
                raise ValueError(f"reset: {len(seeds)} seeds do not split {self.num_envs} copies into equal groups")
            self._rngs = [np.random.default_rng(one) for one in seeds]
        self.reset_envs(np.ones(self.num_envs, dtype=bool))
        return self.observations()

    def reset_envs(self, mask: np.ndarray) -> None:
        """Re-sample the copies where mask (num_envs,) is True; leave the others untouched."""
        mask = np.asarray(mask)
        if mask.shape != (self.num_envs,) or mask.dtype != np.bool_:
            raise ValueError(
                f"reset_envs: mask must be a bool array of shape ({self.num_envs},), "
                f"got dtype {mask.dtype} shape {mask.shape}"
            )
        group_size = self.num_envs // len(self._rngs)
        for g, rng in enumerate(self._rngs):
            group_mask = np.zeros_like(mask)
            group_mask[g * group_size : (g + 1) * group_size] = mask[g * group_size : (g + 1) * group_size]
            if group_mask.any():
                self._sample_state(group_mask, rng)
        self._steps[mask] = 0

    def step(self, actions: list[np.ndarray]) -> tuple[list[np.ndarray], np.ndarray, np.ndarray]:
        """Step every copy once.

        actions: per agent, (num_envs, action_size) within [0, 1] (not checked here).
        Returns (observations per agent, rewards (num_envs, num_agents) float32,
        truncated (num_envs,) bool). No automatic reset: a truncated copy stays
        truncated until `reset_envs` re-samples it.
        """
        self._apply_actions(actions)
        self._steps += 1
        rewards = self._rewards().astype(np.float32)
        return self.observations(), rewards, self._steps >= self.max_cycles

    def get_state(self) -> dict[str, np.ndarray]:
        """A copy of every copy's full state (positions, velocities, ..., ``steps``)."""
        state = {name: getattr(self, name).copy() for name in self.STATE}
        state["steps"] = self._steps.copy()
        return state

    def set_state(self, state: dict[str, np.ndarray]) -> None:
        """Restore a state taken by :meth:`get_state` (of this or another env of the same task and size)."""
        expected = {*self.STATE, "steps"}
        if set(state) != expected:
            raise ValueError(f"set_state: expected the keys {sorted(expected)}, got {sorted(state)}")
        current = self.get_state()
        for name, value in state.items():
            if np.shape(value) != current[name].shape:
                raise ValueError(f"set_state: {name!r} has shape {np.shape(value)}, expected {current[name].shape}")
        for name in self.STATE:
            getattr(self, name)[...] = state[name]
        self._steps[...] = state["steps"]

    # Task-specific parts.
    def _sample_state(self, mask: np.ndarray, rng: np.random.Generator) -> None:
        raise NotImplementedError

    def _apply_actions(self, actions: list[np.ndarray]) -> None:
        raise NotImplementedError

    def _rewards(self) -> np.ndarray:
        raise NotImplementedError

    def observations(self) -> list[np.ndarray]:
        """Per agent, the (num_envs, obs_size) float32 observations of the current state."""
        raise NotImplementedError


class BatchedSimpleSpread(_BatchedMPE):
    """mpe2 simple_spread_v4: N agents cover N landmarks without colliding.

    Reward of agent i: (1 - local_ratio) * global + local_ratio * local_i, with
    global = -sum over landmarks of the nearest agent's distance and
    local_i = -(number of other agents closer than two agent radii).
    Observation of agent i: [vel_i, pos_i, landmark_j - pos_i for all j,
    pos_k - pos_i for every other agent k, comm of every other agent (zeros:
    the agents are silent)].
    """

    AGENT_SIZE = 0.15
    DIM_C = 2
    STATE = ("agent_pos", "agent_vel", "landmark_pos")

    def __init__(self, num_envs: int, max_cycles: int = 25, N: int = 3, local_ratio: float = 0.5,
                 continuous_actions: bool = True) -> None:
        if not continuous_actions:
            raise ValueError("BatchedSimpleSpread supports continuous_actions=True only")
        if not 0.0 <= local_ratio <= 1.0:
            raise ValueError(f"local_ratio is a proportion in [0, 1], got {local_ratio!r}")
        n = self.n = _require_positive_int("N", N)
        super().__init__(num_envs, max_cycles, agents=[f"agent_{i}" for i in range(n)],
                         observation_sizes=[4 + 2 * n + (2 + self.DIM_C) * (n - 1)] * n,
                         action_sizes=[MOVE_ACTION_SIZE] * n)
        self.local_ratio = float(local_ratio)
        # others[i] = indices of the agents other than i, in world order.
        self._others = np.array([[k for k in range(n) if k != i] for i in range(n)], dtype=np.intp)
        self._pairs = AgentPairs(n)
        self.agent_pos = np.zeros((self.num_envs, n, 2))
        self.agent_vel = np.zeros((self.num_envs, n, 2))
        self.landmark_pos = np.zeros((self.num_envs, n, 2))

    def _sample_state(self, mask: np.ndarray, rng: np.random.Generator) -> None:
        count = int(mask.sum())
        self.agent_pos[mask] = rng.uniform(-1.0, 1.0, (count, self.n, 2))
        self.agent_vel[mask] = 0.0
        self.landmark_pos[mask] = rng.uniform(-1.0, 1.0, (count, self.n, 2))

    def _apply_actions(self, actions: list[np.ndarray]) -> None:
        force = movement_force(np.stack(actions, axis=1))
        force += contact_forces(self.agent_pos, self._pairs, self.AGENT_SIZE)
        integrate(self.agent_pos, self.agent_vel, force)

    def _rewards(self) -> np.ndarray:
        landmark_gap = pairwise_distances(self.agent_pos, self.landmark_pos)  # (E, agents, landmarks)
        global_reward = -landmark_gap.min(axis=1).sum(axis=1)
        pair_gap = norm(self._pairs.offsets(self.agent_pos))
        local_reward = -self._pairs.count_per_agent(pair_gap < 2 * self.AGENT_SIZE)
        return global_reward[:, None] * (1.0 - self.local_ratio) + local_reward * self.local_ratio

    def observations(self) -> list[np.ndarray]:
        num_envs, n, pos = self.num_envs, self.n, self.agent_pos
        to_landmarks = self.landmark_pos[:, None, :, :] - pos[:, :, None, :]  # (E, N, L, 2)
        to_others = pos[:, self._others] - pos[:, :, None, :]  # (E, N, N-1, 2)
        # Agent-major, so each agent's (E, obs) block is contiguous; the comm slots stay 0.
        obs = np.zeros((n, num_envs, self.observation_sizes[0]), dtype=np.float32)
        by_env = obs.transpose(1, 0, 2)
        by_env[..., 0:2] = self.agent_vel
        by_env[..., 2:4] = pos
        by_env[..., 4 : 4 + 2 * n] = to_landmarks.reshape(num_envs, n, -1)
        by_env[..., 4 + 2 * n : 2 + 4 * n] = to_others.reshape(num_envs, n, -1)
        return list(obs)



class BatchedSimpleSpeakerListener(_BatchedMPE):
    """mpe2 simple_speaker_listener_v4: a fixed speaker tells a listener which landmark to reach.

    Both agents get -|listener - goal landmark|^2. The speaker (action: a 3-d
    message in [0, 1]) observes the goal landmark's colour; the listener (action:
    movement) observes [own vel, landmark_j - own pos for all j, speaker message].
    Nothing collides and the speaker does not move.
    """

    NUM_LANDMARKS = 3
    DIM_C = 3
    LANDMARK_COLORS = np.array([[0.65, 0.15, 0.15], [0.15, 0.65, 0.15], [0.15, 0.15, 0.65]])
    STATE = ("speaker_pos", "listener_pos", "listener_vel", "landmark_pos", "landmark_colors", "goal", "message")

    def __init__(self, num_envs: int, max_cycles: int = 25, continuous_actions: bool = True) -> None:
        if not continuous_actions:
            raise ValueError("BatchedSimpleSpeakerListener supports continuous_actions=True only")
        super().__init__(num_envs, max_cycles, agents=["speaker_0", "listener_0"],
                         observation_sizes=[3, 2 + 2 * self.NUM_LANDMARKS + self.DIM_C],
                         action_sizes=[self.DIM_C, MOVE_ACTION_SIZE])
        num_envs = self.num_envs
        # The speaker's position is sampled (as in mpe2) but never observed or used.
        self.speaker_pos = np.zeros((num_envs, 2))
        self.listener_pos = np.zeros((num_envs, 2))
        self.listener_vel = np.zeros((num_envs, 2))
        self.landmark_pos = np.zeros((num_envs, self.NUM_LANDMARKS, 2))
        self.landmark_colors = np.zeros((num_envs, self.NUM_LANDMARKS, 3))
        self.goal = np.zeros(num_envs, dtype=np.intp)  # index of the listener's goal landmark
        self.message = np.zeros((num_envs, self.DIM_C))  # the speaker's state.c

    def _sample_state(self, mask: np.ndarray, rng: np.random.Generator) -> None:
        count = int(mask.sum())
        self.goal[mask] = rng.integers(self.NUM_LANDMARKS, size=count)
        self.landmark_colors[mask] = self.LANDMARK_COLORS
        self.speaker_pos[mask] = rng.uniform(-1.0, 1.0, (count, 2))
        self.listener_pos[mask] = rng.uniform(-1.0, 1.0, (count, 2))
        self.listener_vel[mask] = 0.0
        self.message[mask] = 0.0
        self.landmark_pos[mask] = rng.uniform(-1.0, 1.0, (count, self.NUM_LANDMARKS, 2))

    def _apply_actions(self, actions: list[np.ndarray]) -> None:
        speaker_action, listener_action = actions
        integrate(self.listener_pos, self.listener_vel, movement_force(listener_action))
        self.message[...] = speaker_action  # in place: get_state / set_state hold on to the arrays

    def _goal_pos(self) -> np.ndarray:
        return self.landmark_pos[np.arange(self.num_envs), self.goal]

    def _rewards(self) -> np.ndarray:
        reward = -squared_norm(self.listener_pos - self._goal_pos())
        return np.repeat(reward[:, None], self.num_agents, axis=1)

    def observations(self) -> list[np.ndarray]:
        goal_color = self.landmark_colors[np.arange(self.num_envs), self.goal]
        to_landmarks = self.landmark_pos - self.listener_pos[:, None, :]
        listener_obs = np.concatenate(
            [self.listener_vel, to_landmarks.reshape(self.num_envs, -1), self.message], axis=1
        )
        return [goal_color.astype(np.float32), listener_obs.astype(np.float32)]


BATCHED_TASKS: dict[str, type[_BatchedMPE]] = {
    "simple_spread": BatchedSimpleSpread,
    "simple_speaker_listener": BatchedSimpleSpeakerListener,
}


def make_batched_mpe(task: str, num_envs: int, max_cycles: int = 25, **kwargs: Any) -> _BatchedMPE:
    """Batched env of an mpe2 task by name ("simple_spread" or "simple_speaker_listener").

    kwargs go to the task (simple_spread: N, local_ratio; both: continuous_actions=True).
    """
    if task not in BATCHED_TASKS:
        raise ValueError(f"unknown batched mpe task {task!r}; choose from {sorted(BATCHED_TASKS)}")
    task_class = BATCHED_TASKS[task]
    accepted = set(inspect.signature(task_class).parameters) - {"num_envs", "max_cycles"}
    unknown = sorted(set(kwargs) - accepted)
    if unknown:
        raise ValueError(f"batched {task} does not take {unknown}; it takes {sorted(accepted)}")
    return task_class(num_envs, max_cycles, **kwargs)
