"""Environments by id, vectorised, with the same arrays for every algorithm script.

This is the one module the four algorithm scripts share. ``make_env(env_id, num_envs, ...)``
returns a :class:`MultiAgentVecEnv`: ``num_envs`` copies of a multi-agent task stepped together,
with auto-reset, that speaks in per-agent numpy arrays instead of PettingZoo's dicts:

- observations: a list with one ``(num_envs, obs_size_i)`` float32 array per agent,
- actions: a list with one ``(num_envs, action_size_i)`` array per agent, inside the env's bounds,
- rewards, terminations, truncations: ``(num_envs, n_agents)`` arrays.

Agents keep one fixed order (``possible_agents``), so heterogeneous agents (the speaker's 3
observations and actions, the listener's 11 and 5) need no padding. An agent that is gone from
PettingZoo's ``agents`` (a destroyed tank) is reported with zero observations, zero reward and
``termination=True`` until its episode ends (SuperSuit's "black death" convention).

When a copy's episode ends, ``step`` returns that copy's first observation of the next episode
and puts the real last observation in ``infos["final_observations"]``; finished episodes'
statistics are in ``infos["episodes"]`` (see :class:`EpisodeStats`). See docs/envs.md for the
reward conventions and what the logged return means.
"""

from __future__ import annotations

import importlib
import sys
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

MPE_TASKS = {
    "simple_spread": ("mpe2.simple_spread_v4", {"N": 3}),
    "simple_speaker_listener": ("mpe2.simple_speaker_listener_v4", {}),
}
TANK_TASKS = {
    "tank_scoring": "tank.scoring_v0",
    "tank_battle": "tank.battle_v0",
}
ENV_IDS = tuple(MPE_TASKS) + tuple(TANK_TASKS)
"""The env ids the scripts know by name; any ``package.module`` with a ``parallel_env()`` also works."""

# How the per-agent rewards of a task become the rewards every agent is trained on.
#   "sum":        each agent gets the sum of all agents' rewards (openai/maddpg's shared reward)
#   "shared":     the task already gives every agent the same reward; used as it is
#   "individual": each agent keeps its own reward
REWARD_MODES = ("sum", "shared", "individual")
DEFAULT_REWARD_MODE = {
    "simple_spread": "sum",
    "simple_speaker_listener": "shared",
    "tank_scoring": "individual",
    "tank_battle": "individual",
}

MPE_BACKENDS = ("batched", "mpe2")

# The scripts' defaults are the paper's MPE settings; these env ids change some of them.
# Tank (paper Sec. 6.2): lr 5e-4, batch 512, 2x128 layers, 120,000 steps, 20 evaluation
# episodes every 5,000 steps. The buffer, warm-up and update interval are not in the paper:
# the buffer is sized for a laptop (each tank transition holds ~23k floats, docs/envs.md).
_TANK_DEFAULTS = {
    "total_timesteps": 120_000, "actor_learning_rate": 5e-4, "critic_learning_rate": 5e-4,
    "batch_size": 512, "hidden_dim": 128, "buffer_size": 30_000, "learning_starts": 5_000,
    "eval_interval": 5_000, "eval_episodes": 20,
}
ENV_DEFAULTS: dict[str, dict[str, Any]] = {"tank_scoring": _TANK_DEFAULTS, "tank_battle": _TANK_DEFAULTS}


@dataclass
class EpisodeStats:
    """Statistics of the episodes that ended in one ``step`` call (one row per finished episode).

    ``team_return`` is the logged ``charts/episodic_return``: the sum over the episode of the
    team's reward. For "sum" and "individual" tasks that is the sum over steps and agents of the
    task's own per-agent rewards; for "shared" tasks (every agent gets the same reward) it is the
    sum over steps of that one reward, counted once. ``agent_returns`` are each agent's own task
    rewards summed over the episode, before any team-reward mixing.
    """

    team_return: np.ndarray
    agent_returns: np.ndarray
    length: np.ndarray


class MultiAgentVecEnv:
    """Common behaviour of the vector envs: bounds, action checks, reward mode, episode bookkeeping.

    Subclasses implement ``_reset_all(seed)`` and ``_step_all(actions)``.
    """

    def __init__(
        self,
        env_id: str,
        agents: list[str],
        num_envs: int,
        observation_sizes: list[int],
        action_lows: list[np.ndarray],
        action_highs: list[np.ndarray],
        reward_mode: str,
    ) -> None:
        if reward_mode not in REWARD_MODES:
            raise ValueError(f"reward_mode must be one of {REWARD_MODES}, got {reward_mode!r}")
        self.env_id = env_id
        self.agents = list(agents)
        self.num_envs = num_envs
        self.observation_sizes = [int(s) for s in observation_sizes]
        self.action_sizes = [int(np.prod(low.shape)) for low in action_lows]
        self.action_lows = [np.asarray(low, dtype=np.float32) for low in action_lows]
        self.action_highs = [np.asarray(high, dtype=np.float32) for high in action_highs]
        self.reward_mode = reward_mode
        self._episode_returns = np.zeros((num_envs, len(agents)), dtype=np.float64)
        self._episode_lengths = np.zeros(num_envs, dtype=np.int64)

    @property
    def n_agents(self) -> int:
        return len(self.agents)

    def reset(self, seed: int | None = None) -> list[np.ndarray]:
        """Reset every copy (copy k is seeded with ``seed + k``) and return the first observations."""
        self._episode_returns[:] = 0.0
        self._episode_lengths[:] = 0
        return self._reset_all(seed)

    def step(
        self, actions: list[np.ndarray]
    ) -> tuple[list[np.ndarray], np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Step every copy; finished copies are reset (see the module docstring)."""
        self._check_actions(actions)
        observations, rewards, terminations, truncations, final_observations = self._step_all(actions)
        self._episode_returns += rewards
        self._episode_lengths += 1
        done = np.all(terminations | truncations, axis=1)
        infos: dict[str, Any] = {"final_observations": final_observations, "done": done}
        if done.any():
            infos["episodes"] = EpisodeStats(
                team_return=self._team_return(self._episode_returns[done]),
                agent_returns=self._episode_returns[done].copy(),
                length=self._episode_lengths[done].copy(),
            )
            self._episode_returns[done] = 0.0
            self._episode_lengths[done] = 0
        return observations, self._training_rewards(rewards), terminations, truncations, infos

    def close(self) -> None:
        """Release the envs' resources."""

    def _training_rewards(self, rewards: np.ndarray) -> np.ndarray:
        if self.reward_mode == "sum":
            return np.repeat(rewards.sum(axis=1, keepdims=True), self.n_agents, axis=1).astype(np.float32)
        return np.asarray(rewards, dtype=np.float32)

    def _team_return(self, agent_returns: np.ndarray) -> np.ndarray:
        if self.reward_mode == "shared":
            return agent_returns.mean(axis=1)
        return agent_returns.sum(axis=1)

    def _check_actions(self, actions: list[np.ndarray]) -> None:
        if len(actions) != self.n_agents:
            raise ValueError(f"expected one action array per agent ({self.agents}), got {len(actions)}")
        for agent, action, size, low, high in zip(
            self.agents, actions, self.action_sizes, self.action_lows, self.action_highs
        ):
            expected = (self.num_envs, size)
            if np.shape(action) != expected:
                raise ValueError(
                    f"action for agent {agent!r} has shape {np.shape(action)}, expected {expected}"
                )
            # one pass each way: NaN fails both comparisons, so it lands in the error branch too
            if not (np.all(action >= low) and np.all(action <= high)):
                if not np.all(np.isfinite(action)):
                    raise ValueError(f"action for agent {agent!r} contains NaN or infinity: {action}")
                raise ValueError(
                    f"action for agent {agent!r} is outside the action space [{low.min()}, {high.max()}]: "
                    f"min {np.min(action)}, max {np.max(action)}"
                )

    def _reset_all(self, seed: int | None) -> list[np.ndarray]:
        raise NotImplementedError

    def _step_all(self, actions):
        raise NotImplementedError


class BatchedMPEVecEnv(MultiAgentVecEnv):
    """mpe2's dynamics for all copies at once in numpy (``cleanrl_marl.batched_mpe``).

    Tested equal to mpe2's own env step by step (tests/test_batched_mpe.py); far faster.
    """

    def __init__(self, env_id: str, num_envs: int, max_cycles: int, reward_mode: str) -> None:
        from cleanrl_marl.batched_mpe import make_batched_mpe

        self._batch = make_batched_mpe(env_id, num_envs=num_envs, max_cycles=max_cycles)
        super().__init__(
            env_id,
            self._batch.agents,
            num_envs,
            self._batch.observation_sizes,
            self._batch.action_low,
            self._batch.action_high,
            reward_mode,
        )

    def _reset_all(self, seed: int | None) -> list[np.ndarray]:
        return self._batch.reset(seed=seed)

    def _step_all(self, actions):
        observations, rewards, truncated = self._batch.step(actions)
        truncations = np.repeat(truncated[:, None], self.n_agents, axis=1)
        terminations = np.zeros_like(truncations)
        final_observations = observations
        if truncated.any():
            final_observations = [obs.copy() for obs in observations]
            self._batch.reset_envs(truncated)
            observations = self._batch.observations()
        return observations, rewards, terminations, truncations, final_observations


class PettingZooVecEnv(MultiAgentVecEnv):
    """``num_envs`` copies of any PettingZoo ParallelEnv, stepped one after another in this process.

    Agents absent from ``env.agents`` (dead) get zero observations, zero reward and
    ``termination=True`` until the episode ends. (SuperSuit's ``black_death_v3`` does not fit:
    it reports no agent's termination until the whole env is done, see docs/envs.md.)
    """

    def __init__(self, env_id: str, env_fns: list[Callable[[], Any]], reward_mode: str) -> None:
        self._envs = [env_fn() for env_fn in env_fns]
        first = self._envs[0]
        agents = list(first.possible_agents)
        spaces = [first.action_space(agent) for agent in agents]
        for agent, space in zip(agents, spaces):
            if not hasattr(space, "low") or len(space.shape) != 1:
                raise ValueError(
                    f"env {env_id!r}: agent {agent!r} has action space {space}; "
                    "these algorithms need a 1-D continuous Box"
                )
        observation_sizes = [int(np.prod(first.observation_space(agent).shape)) for agent in agents]
        super().__init__(
            env_id,
            agents,
            len(env_fns),
            observation_sizes,
            [space.low for space in spaces],
            [space.high for space in spaces],
            reward_mode,
        )

    def _reset_all(self, seed: int | None) -> list[np.ndarray]:
        per_env = [
            env.reset(seed=None if seed is None else seed + k)[0] for k, env in enumerate(self._envs)
        ]
        return self._stack(per_env)

    def _stack(self, per_env: list[dict[str, np.ndarray]]) -> list[np.ndarray]:
        return [
            np.stack([np.asarray(obs[agent], dtype=np.float32).reshape(-1) for obs in per_env])
            for agent in self.agents
        ]

    def _step_all(self, actions):
        n, m = self.num_envs, self.n_agents
        rewards = np.zeros((n, m), dtype=np.float32)
        terminations = np.zeros((n, m), dtype=bool)
        truncations = np.zeros((n, m), dtype=bool)
        final_obs_dicts, first_obs_of_reset = [], {}
        for k, env in enumerate(self._envs):
            live = env.agents
            step_actions = {agent: actions[j][k] for j, agent in enumerate(self.agents) if agent in live}
            obs, rew, term, trunc, _ = env.step(step_actions)
            for j, agent in enumerate(self.agents):
                rewards[k, j] = rew.get(agent, 0.0)
                terminations[k, j] = term.get(agent, agent not in live)
                truncations[k, j] = trunc.get(agent, False)
            final_obs_dicts.append(self._complete(obs))
            if not env.agents or np.all(terminations[k] | truncations[k]):
                first_obs_of_reset[k] = self._complete(env.reset()[0])
        final_observations = self._stack(final_obs_dicts)
        if not first_obs_of_reset:  # nothing ended: the next observations are the final ones
            return final_observations, rewards, terminations, truncations, final_observations
        observations = [obs.copy() for obs in final_observations]
        for k, obs in first_obs_of_reset.items():
            for j, agent in enumerate(self.agents):
                observations[j][k] = np.asarray(obs[agent], dtype=np.float32).reshape(-1)
        return observations, rewards, terminations, truncations, final_observations

    def _complete(self, obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Zero observations for agents missing from an observation dict."""
        return {
            agent: obs[agent] if agent in obs else np.zeros(size, dtype=np.float32)
            for agent, size in zip(self.agents, self.observation_sizes)
        }

    def close(self) -> None:
        for env in self._envs:
            env.close()


def env_defaults(args_class: type, argv: list[str] | None = None):
    """The script's ``Args`` with the defaults of the env that ``--env`` names in ``argv``.

    Used as ``tyro.cli(Args, default=env_defaults(Args))``: ``--env tank_scoring`` then starts
    from the paper's tank settings (``ENV_DEFAULTS``), and ``--env tank_scoring --help`` shows them.
    Flags given on the command line still win.
    """
    argv = sys.argv[1:] if argv is None else argv
    env_id = None
    for i, token in enumerate(argv):
        if token == "--env" and i + 1 < len(argv):
            env_id = argv[i + 1]
        elif token.startswith("--env="):
            env_id = token.split("=", 1)[1]
    return args_class(**ENV_DEFAULTS.get(env_id, {}))


def _import_task(module_path: str, env_id: str):
    try:
        return importlib.import_module(module_path)
    except ImportError as error:
        raise ValueError(f"env {env_id!r} needs module {module_path!r}, which failed to import: {error}") from error


def make_env(
    env_id: str,
    num_envs: int = 1,
    seed: int | None = None,
    reward_mode: str | None = None,
    mpe_backend: str = "batched",
    max_cycles: int | None = None,
    **env_kwargs: Any,
) -> MultiAgentVecEnv:
    """Make ``num_envs`` copies of the task ``env_id``, reset with ``seed``.

    Args:
        env_id: one of :data:`ENV_IDS`, or a module path such as ``"mpe2.simple_push_v3"`` whose
            ``parallel_env(**env_kwargs)`` makes a PettingZoo ParallelEnv with 1-D Box actions.
        num_envs: copies stepped together (>= 1).
        seed: reset seed; copy k gets ``seed + k``.
        reward_mode: "sum", "shared" or "individual" (see :data:`REWARD_MODES`); default per env id.
        mpe_backend: for the MPE ids, "batched" (numpy, all copies at once, tested equal to mpe2)
            or "mpe2" (mpe2's own PettingZoo env).
        max_cycles: episode length; ``None`` keeps the task's own (25 for the MPE tasks, the
            scenario's for tank).
        env_kwargs: passed to the task's ``parallel_env``.
    """
    if num_envs < 1:
        raise ValueError(f"num_envs must be >= 1, got {num_envs}")
    if max_cycles is not None and max_cycles < 1:
        raise ValueError(f"max_cycles must be >= 1, got {max_cycles}")
    reward_mode = reward_mode or DEFAULT_REWARD_MODE.get(env_id, "individual")
    if env_id in MPE_TASKS:
        if mpe_backend not in MPE_BACKENDS:
            raise ValueError(f"mpe_backend must be one of {MPE_BACKENDS}, got {mpe_backend!r}")
        max_cycles = max_cycles or 25
        if mpe_backend == "batched" and not env_kwargs:
            envs: MultiAgentVecEnv = BatchedMPEVecEnv(env_id, num_envs, max_cycles, reward_mode)
        else:
            module_path, defaults = MPE_TASKS[env_id]
            module = _import_task(module_path, env_id)
            kwargs = {**defaults, "continuous_actions": True, "max_cycles": max_cycles, **env_kwargs}
            envs = PettingZooVecEnv(
                env_id, [lambda: module.parallel_env(**kwargs) for _ in range(num_envs)], reward_mode
            )
    elif env_id in TANK_TASKS or "." in env_id:
        module = _import_task(TANK_TASKS.get(env_id, env_id), env_id)
        if not hasattr(module, "parallel_env"):
            raise ValueError(f"env module {env_id!r} has no parallel_env()")
        if max_cycles is not None:
            env_kwargs["max_cycles"] = max_cycles
        envs = PettingZooVecEnv(
            env_id, [lambda: module.parallel_env(**env_kwargs) for _ in range(num_envs)], reward_mode
        )
    else:
        raise ValueError(
            f"unknown env id {env_id!r}: use one of {', '.join(ENV_IDS)} "
            "or a PettingZoo module path such as 'mpe2.simple_push_v3'"
        )
    envs.reset(seed=seed)
    return envs
