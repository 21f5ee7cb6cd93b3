"""Environments by id, vectorised, with the same arrays for every algorithm script.

This is the one module the five algorithm scripts share. Every env id is one :class:`EnvSpec` in
:data:`REGISTRY`; ``make_env(env_id, num_envs)`` looks it up and returns a :class:`VecEnv`:
``num_envs`` copies of a multi-agent task stepped together, with auto-reset, that speaks in
per-agent numpy arrays instead of PettingZoo's dicts:

- observations: a list with one ``(num_envs, obs_size_i)`` float32 array per agent,
- actions: a list with one ``(num_envs, action_size_i)`` array per agent, **in [-1, 1]** (the
  actors' tanh range); the env layer rescales them to each agent's action bounds,
- rewards, terminations, truncations: ``(num_envs, num_agents)`` arrays.

Agents keep one fixed order (``possible_agents``), so heterogeneous agents (the speaker's 3
observations and actions, the listener's 11 and 5) need no padding. An agent that is gone from
PettingZoo's ``agents`` (a destroyed tank) is reported with zero observations, zero reward and
``termination=True`` until its episode ends (SuperSuit's "black death" convention).

When a copy's episode ends, ``step`` returns that copy's first observation of the next episode;
``infos["real_next_observations"]`` holds every copy's observation after the step, before any
auto-reset (the one a transition's ``next_obs`` must be). ``infos["executed_actions"]`` holds the
actions the env carried out, in [-1, 1] (an action mask may have changed them), and finished
episodes' statistics are in ``infos["episodes"]`` (:class:`EpisodeStats`). See docs/envs.md.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Callable, Mapping, Protocol, Sequence

import numpy as np

if TYPE_CHECKING:
    from tank.tasks import Task

# How the per-agent rewards of a task become the rewards every agent is trained on.
#   "sum":        each agent gets the sum of all agents' rewards (openai/maddpg's shared reward)
#   "shared":     the task already gives every agent the same reward; used as it is
#   "individual": each agent keeps its own reward
REWARD_MODES = ("sum", "shared", "individual")
MPE_BACKENDS = ("batched", "mpe2")


@dataclass(frozen=True)
class EnvSpec:
    """Everything the scripts need to know about one env id."""

    module: str
    """PettingZoo module whose ``parallel_env(**kwargs)`` makes the env"""
    kwargs: Mapping[str, Any] = field(default_factory=dict)
    """passed to ``parallel_env``"""
    reward_mode: str = "individual"
    """one of :data:`REWARD_MODES`"""
    max_cycles: int | None = None
    """default episode length (passed as ``max_cycles``); None keeps the env's own"""
    batched: str | None = None
    """the task's name in ``cleanrl_marl.batched_mpe``, when a batched numpy backend exists"""
    action_mask: bool | None = None
    """None: the env has no action mask; else it has one (``parallel_env(apply_action_mask=True)`` applies it, and
    the env reports what it carried out in ``infos[agent]["executed_action"]``), and this says whether it is
    applied by default (``make_env``'s and the scripts' ``--action-mask`` default)"""
    scenario_files: bool = False
    """whether ``parallel_env(scenario=path)`` takes a scenario workbook (``--scenario``)"""
    opponents: bool = False
    """whether ``opponent=`` picks who drives the other team (``--opponent``, cleanrl_marl.opponents)"""
    train_defaults: Mapping[str, Any] = field(default_factory=dict)
    """the algorithm scripts' ``Args`` defaults that differ for this env (``--help`` shows them)"""
    algorithm_defaults: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    """one algorithm's own ``Args`` defaults that differ for this env, by script name (over ``train_defaults``)"""

    def episode_length(self, max_cycles: int | None = None) -> int | None:
        """The episode length of envs made with ``--max-cycles`` ``max_cycles`` (None: not given): it, else the
        spec's; None: the env's own."""
        return max_cycles or self.max_cycles

    def applies_action_mask(self, action_mask: bool | None = None) -> bool:
        """Whether envs made with ``--action-mask`` ``action_mask`` (None: not given) apply the env's mask."""
        return self.action_mask is not None and (self.action_mask if action_mask is None else action_mask)


# Tank (paper Sec. 6.2): lr 5e-4, gamma 0.95, batch 512, 2x128 heads, 120,000 steps, 20 evaluation
# episodes every 5,000 steps. The rest (buffer, warm-up, update interval, noise, threads) is chosen
# by measurement: docs/matd3.md#tank.
TANK_TRAIN_DEFAULTS = {
    "total_timesteps": 120_000, "actor_learning_rate": 5e-4, "critic_learning_rate": 5e-4,
    "batch_size": 512, "hidden_dim": 128, "buffer_size": 120_000, "learning_starts": 5_000,
    "train_frequency": 30, "exploration_noise": 0.3, "eval_interval": 5_000, "eval_episodes": 20,
    "actor_regularization": 1e-3, "torch_threads": 2,
}
# the tank ids' action mask is off by default: the critics learn what a move into a wall does only if they
# see that move; with the paper's mask (--action-mask) they see the masked action, the actor's push into the
# wall is unknown to them, and the deterministic team stands at walls (docs/matd3.md#tank)
TANK_ACTION_MASK = False

REGISTRY: dict[str, EnvSpec] = {
    "simple_spread": EnvSpec(
        "mpe2.simple_spread_v4", {"N": 3, "continuous_actions": True}, reward_mode="sum", max_cycles=25,
        batched="simple_spread",
    ),
    "simple_speaker_listener": EnvSpec(
        "mpe2.simple_speaker_listener_v4", {"continuous_actions": True}, reward_mode="shared", max_cycles=25,
        batched="simple_speaker_listener",
    ),
    "tank_scoring": EnvSpec(
        "tank.scoring_v0", action_mask=TANK_ACTION_MASK, scenario_files=True,
        train_defaults=TANK_TRAIN_DEFAULTS,
        # M2ATD3's weight of the clipped double Q: the paper chose 0.5 on MPE (Fig. 7) and gives none for
        # the tank task; 0.8 (of Fig. 7's grid) was chosen by measurement here (docs/m2atd3.md#tank)
        algorithm_defaults={"m2atd3": {"alpha": 0.8}},
    ),
    "tank_battle": EnvSpec(
        # blue's tanks numbered from its own side, as a frozen team driving blue (--opponent pool:DIR) sees them
        "tank.battle_v0", {"mirror_blue": True}, action_mask=TANK_ACTION_MASK, scenario_files=True, opponents=True,
        train_defaults=TANK_TRAIN_DEFAULTS,
    ),
    "tank_people_battle": EnvSpec(
        # the battle game on the map and rules made for people (pvai's game); the options of tank_battle
        "tank.people_battle_v0", {"mirror_blue": True}, action_mask=TANK_ACTION_MASK, scenario_files=True,
        opponents=True, train_defaults=TANK_TRAIN_DEFAULTS,
    ),
}
"""The env ids the scripts know by name; any ``package.module`` with a ``parallel_env()`` also works."""


def env_spec(env_id: str) -> EnvSpec:
    """The :class:`EnvSpec` of ``env_id``: a registered id, or a PettingZoo module path."""
    if env_id in REGISTRY:
        return REGISTRY[env_id]
    if "." in env_id:
        return EnvSpec(env_id)
    raise ValueError(
        f"unknown env id {env_id!r}: use one of {', '.join(REGISTRY)} "
        "or a PettingZoo module path such as 'mpe2.simple_push_v3'"
    )


def tank_task(env_id: str) -> Task | None:
    """The tank task (a ``tank.tasks.Task``) whose module makes ``env_id``'s envs, or None (not a tank env, or the
    tank package not installed): the one mapping from env ids to tank tasks."""
    module = REGISTRY[env_id].module if env_id in REGISTRY else env_id
    try:
        from tank.tasks import TASKS  # the tank package is installed on its own; the MPE ids do without it
    except ImportError:
        return None
    return next((task for task in TASKS.values() if task.module == module), None)


def env_flag(argv: list[str]) -> str | None:
    """The env id that ``--env ID`` or ``--env=ID`` names in ``argv`` (the last one, as the parser takes), or None."""
    env_id = None
    for i, token in enumerate(argv):
        if token == "--env" and i + 1 < len(argv):
            env_id = argv[i + 1]
        elif token.startswith("--env="):
            env_id = token.split("=", 1)[1]
    return env_id


def env_defaults(env_id: str | None, algorithm: str = "") -> dict[str, Any]:
    """The ``Args`` defaults of ``env_id`` for the script ``algorithm`` (its action mask's default,
    ``EnvSpec.train_defaults``, and over them ``EnvSpec.algorithm_defaults[algorithm]``); none for an id outside
    the registry.

    The scripts parse with ``cleanrl_marl.cli.parse_args``, which starts ``Args`` from the defaults of the
    ``--env`` given, so ``--env tank_scoring`` starts from the paper's tank settings, ``--help`` shows the
    effective values, and flags given on the command line still win.
    """
    if env_id not in REGISTRY:
        return {}
    spec = REGISTRY[env_id]
    mask = {} if spec.action_mask is None else {"action_mask": spec.action_mask}
    return {**mask, **spec.train_defaults, **spec.algorithm_defaults.get(algorithm, {})}


def train_defaults(argv: list[str], algorithm: str = "") -> dict[str, Any]:
    """:func:`env_defaults` of the env that ``--env`` names in ``argv`` (an unknown id: none here; ``cleanrl_marl.cli``
    reports it)."""
    return env_defaults(env_flag(argv), algorithm)


@dataclass
class EpisodeStats:
    """Statistics of the episodes that ended in one ``step`` call (one row per finished episode).

    ``team_return`` is the logged ``charts/episodic_return``: the sum over the episode of the
    team's reward. For "sum" and "individual" tasks that is the sum over steps and agents of the
    task's own per-agent rewards; for "shared" tasks (every agent gets the same reward) it is the
    sum over steps of that one reward, counted once. ``agent_returns`` are each agent's own task
    rewards summed over the episode, before any team-reward mixing. ``outcomes`` are the
    episodes' ``infos[agent]["outcome"]`` where the env reports one (tank), else None. ``copies`` are the
    indices of the env copies whose episodes these were (None where they were not counted).
    """

    team_return: np.ndarray
    agent_returns: np.ndarray
    length: np.ndarray
    outcomes: list[Any]
    copies: np.ndarray | None = None

    def of_copies(self, first: int, stop: int) -> "EpisodeStats | None":
        """The episodes of copies ``first`` to ``stop - 1`` (one seed's group of a many-seed run); None if none ended."""
        rows = np.flatnonzero((self.copies >= first) & (self.copies < stop))
        if not len(rows):
            return None
        return EpisodeStats(self.team_return[rows], self.agent_returns[rows], self.length[rows],
                            [self.outcomes[r] for r in rows], self.copies[rows] - first)


class Backend(Protocol):
    """What :class:`VecEnv` needs from a way of running ``num_envs`` copies of a task."""

    agents: list[str]
    observation_sizes: list[int]
    action_lows: list[np.ndarray]
    action_highs: list[np.ndarray]
    observation_layouts: list[Any]

    def reset(self, seed: int | Sequence[int] | None) -> list[np.ndarray]:
        """Reset every copy; several seeds: one per group of copies (see :meth:`VecEnv.reset`)."""
        ...

    def step(self, actions: list[np.ndarray]) -> tuple:
        """Step every copy with env-scaled actions; reset the copies that ended.

        Returns (observations, rewards, terminations, truncations, real_next_observations,
        executed_actions, outcomes): executed_actions None where the envs carried the actions out as
        given, else the env-scaled actions carried out; outcomes maps a finished copy's index to its outcome info.
        """
        ...

    def render(self, index: int) -> Any: ...

    def close(self) -> None: ...


class VecEnv:
    """``num_envs`` copies of a task: one action check, reward modes, episode bookkeeping.

    Built by :func:`make_env`. Attributes: ``agents``, ``num_agents``, ``num_envs``, ``groups`` (of copies,
    one per seed of a many-seed run),
    ``observation_sizes``, ``action_sizes``, ``action_lows`` / ``action_highs`` (the env's own
    bounds), ``observation_layouts`` (per agent, the env's ``observation_layout`` or None) and
    ``reward_mode``.
    """

    def __init__(self, backend: Backend, num_envs: int, reward_mode: str, groups: int = 1) -> None:
        if reward_mode not in REWARD_MODES:
            raise ValueError(f"reward_mode must be one of {REWARD_MODES}, got {reward_mode!r}")
        self._backend = backend
        self.agents = list(backend.agents)
        self.num_envs = num_envs
        self.groups = groups
        self.observation_sizes = [int(size) for size in backend.observation_sizes]
        self.action_lows = [np.asarray(low, dtype=np.float32) for low in backend.action_lows]
        self.action_highs = [np.asarray(high, dtype=np.float32) for high in backend.action_highs]
        self.action_sizes = [int(low.shape[0]) for low in self.action_lows]
        self.observation_layouts = list(backend.observation_layouts)
        self.reward_mode = reward_mode
        self._half_ranges = [(high - low) * 0.5 for low, high in zip(self.action_lows, self.action_highs)]
        self._episode_returns = np.zeros((num_envs, len(self.agents)), dtype=np.float64)
        self._episode_lengths = np.zeros(num_envs, dtype=np.int64)

    @property
    def num_agents(self) -> int:
        return len(self.agents)

    def reset(self, seed: int | Sequence[int] | None = None) -> list[np.ndarray]:
        """Reset every copy (copy k is seeded with ``seed + k``) and return the first observations.

        Several seeds split the copies into that many equal groups, in order, each reset as an env of its own
        with its seed: group g's copy k as copy k of ``make_env(..., num_envs / len(seed))`` reset with
        ``seed[g]`` (on the batched MPE backend, each group draws from its own generator). A many-seed
        training run steps its seeds' envs so. An env made with ``groups=G`` > 1 takes G seeds (or None).
        """
        seeds = None if seed is None else [seed] if np.isscalar(seed) else list(seed)
        if self.groups > 1 and seeds is not None and len(seeds) != self.groups:
            raise ValueError(f"reset: this env has {self.groups} groups of copies (make_env(..., groups={self.groups})); "
                             f"give one seed per group, got {seed!r}")
        self._episode_returns[:] = 0.0
        self._episode_lengths[:] = 0
        return self._backend.reset(seed)

    def step(
        self, actions: list[np.ndarray]
    ) -> tuple[list[np.ndarray], np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Step every copy with per-agent actions in [-1, 1]; finished copies are reset."""
        self._check_actions(actions)
        observations, rewards, terminations, truncations, real_next, executed, outcomes = self._backend.step(
            self._to_env(actions)
        )
        self._episode_returns += rewards
        self._episode_lengths += 1
        infos: dict[str, Any] = {
            "real_next_observations": real_next,
            # None from the backend: nothing (no mask) changed the actions
            "executed_actions": actions if executed is None else self._to_unit(executed),
        }
        done = np.all(terminations | truncations, axis=1)
        if done.any():
            infos["episodes"] = EpisodeStats(
                team_return=self._team_return(self._episode_returns[done]),
                agent_returns=self._episode_returns[done].copy(),
                length=self._episode_lengths[done].copy(),
                outcomes=[outcomes.get(k) for k in np.flatnonzero(done)], copies=np.flatnonzero(done),
            )
            self._episode_returns[done] = 0.0
            self._episode_lengths[done] = 0
        return observations, self.training_rewards(rewards), terminations, truncations, infos

    def get_state(self) -> dict[str, np.ndarray]:
        """A snapshot of every copy's full state (the batched MPE backend only; see ``batched_mpe``)."""
        if not isinstance(self._backend, BatchedMPEBackend):
            raise ValueError("only the batched MPE backend snapshots its state (make_env(..., mpe_backend='batched'))")
        return self._backend.batch.get_state()

    def set_state(self, state: dict[str, np.ndarray]) -> None:
        """Restore a snapshot taken by :meth:`get_state`; episode statistics restart from zero."""
        if not isinstance(self._backend, BatchedMPEBackend):
            raise ValueError("only the batched MPE backend restores a state (make_env(..., mpe_backend='batched'))")
        self._backend.batch.set_state(state)
        self._episode_returns[:] = 0.0
        self._episode_lengths[:] = 0

    def render(self, index: int = 0) -> Any:
        """Copy ``index``'s frame (an RGB array for envs made with ``render_mode="rgb_array"``); after a
        step that ended its episode, that episode's last frame, not the start of the next one."""
        return self._backend.render(index)

    def close(self) -> None:
        """Release the envs' resources."""
        self._backend.close()

    # An action's one change of form on its way in: [-1, 1] (the actors' tanh) -> the env's bounds. An
    # action that the env changed (the tank mask) comes back the other way. The tank's bounds are
    # [-1, 1] already, yet the rescaling stays: low + (a + 1) * half rounds (float32) to a value the
    # runs so far were made with, and a and its round trip can differ in the last bits.
    def _to_env(self, actions: list[np.ndarray]) -> list[np.ndarray]:
        return [low + (a + 1.0) * half for a, low, half in zip(actions, self.action_lows, self._half_ranges)]

    def _to_unit(self, env_actions: list[np.ndarray]) -> list[np.ndarray]:
        return [((a - low) / half - 1.0).astype(np.float32)
                for a, low, half in zip(env_actions, self.action_lows, self._half_ranges)]

    def training_rewards(self, rewards: np.ndarray) -> np.ndarray:
        """The env's per-agent rewards (N, num_agents) as the agents are trained on them (``reward_mode``)."""
        if self.reward_mode == "sum":
            return np.repeat(rewards.sum(axis=1, keepdims=True), self.num_agents, axis=1).astype(np.float32)
        return np.asarray(rewards, dtype=np.float32)

    def _team_return(self, agent_returns: np.ndarray) -> np.ndarray:
        if self.reward_mode == "shared":
            return agent_returns.mean(axis=1)
        return agent_returns.sum(axis=1)

    def _check_actions(self, actions: list[np.ndarray]) -> None:
        if len(actions) != self.num_agents:
            raise ValueError(f"expected one action array per agent ({self.agents}), got {len(actions)}")
        for agent, action, size in zip(self.agents, actions, self.action_sizes):
            expected = (self.num_envs, size)
            if np.shape(action) != expected:
                raise ValueError(f"action for agent {agent!r} has shape {np.shape(action)}, expected {expected}")
            # one pass each way: NaN fails both comparisons, so it lands in the error branch too
            if not (np.all(action >= -1.0) and np.all(action <= 1.0)):
                if not np.all(np.isfinite(action)):
                    raise ValueError(f"action for agent {agent!r} contains NaN or infinity: {action}")
                raise ValueError(
                    f"action for agent {agent!r} is outside [-1, 1] (the env layer rescales [-1, 1] to the "
                    f"env's bounds): min {np.min(action)}, max {np.max(action)}"
                )


class BatchedMPEBackend:
    """mpe2's dynamics for all copies at once in numpy (``cleanrl_marl.batched_mpe``).

    Tested equal to mpe2's own env step by step (tests/test_batched_mpe.py); far faster.
    """

    def __init__(self, task: str, num_envs: int, max_cycles: int, task_kwargs: Mapping[str, Any]) -> None:
        from cleanrl_marl.batched_mpe import make_batched_mpe

        self.batch = make_batched_mpe(task, num_envs=num_envs, max_cycles=max_cycles, **task_kwargs)
        self.agents = self.batch.agents
        self.observation_sizes = self.batch.observation_sizes
        self.action_lows, self.action_highs = self.batch.action_lows, self.batch.action_highs
        self.observation_layouts = [None] * len(self.agents)

    def reset(self, seed: int | Sequence[int] | None) -> list[np.ndarray]:
        return self.batch.reset(seed=seed)

    def step(self, actions: list[np.ndarray]):
        observations, rewards, truncated = self.batch.step(actions)
        truncations = np.repeat(truncated[:, None], len(self.agents), axis=1)
        terminations = np.zeros_like(truncations)
        real_next = observations
        if truncated.any():
            real_next = [obs.copy() for obs in observations]
            self.batch.reset_envs(truncated)
            observations = self.batch.observations()
        return observations, rewards, terminations, truncations, real_next, None, {}

    def render(self, index: int) -> Any:
        raise ValueError("the batched MPE backend draws nothing: make the env with mpe_backend='mpe2' to render")

    def close(self) -> None:
        pass


class PettingZooBackend:
    """``num_envs`` copies of any PettingZoo ParallelEnv, stepped one after another in this process.

    Agents absent from ``env.agents`` (dead) get zero observations, zero reward and
    ``termination=True`` until the episode ends. (SuperSuit's ``black_death_v3`` does not fit:
    it reports no agent's termination until the whole env is done, see docs/envs.md.) An env that
    changes an action before carrying it out (the tank action mask) reports the action it carried
    out in ``infos[agent]["executed_action"]``; those are returned as the executed actions.
    Copies made with ``render_mode="rgb_array"`` keep the last frame of an episode that a step
    ended, drawn before the copy's reset, for :meth:`render`.
    """

    def __init__(self, env_id: str, env_fns: list[Callable[[], Any]]) -> None:
        self._envs = [env_fn() for env_fn in env_fns]
        self._final_frames: dict[int, Any] = {}  # copy -> the last frame of the episode the last step ended
        first = self._envs[0]
        self.agents = list(first.possible_agents)
        spaces = [first.action_space(agent) for agent in self.agents]
        for agent, space in zip(self.agents, spaces):
            if not hasattr(space, "low") or len(space.shape) != 1:
                raise ValueError(
                    f"env {env_id!r}: agent {agent!r} has action space {space}; "
                    "these algorithms need a 1-D continuous Box"
                )
        self.observation_sizes = [int(np.prod(first.observation_space(agent).shape)) for agent in self.agents]
        self.action_lows = [space.low for space in spaces]
        self.action_highs = [space.high for space in spaces]
        self.observation_layouts = [getattr(first, "observation_layout", None)] * len(self.agents)

    def reset(self, seed: int | Sequence[int] | None) -> list[np.ndarray]:
        self._final_frames.clear()
        seeds = [seed] if seed is None or np.isscalar(seed) else list(seed)
        if not seeds or len(self._envs) % len(seeds):
            raise ValueError(f"reset: {len(seeds)} seeds do not split {len(self._envs)} copies into equal groups")
        group_size = len(self._envs) // len(seeds)
        per_env = [self._reset_copy(k, None if seeds[k // group_size] is None else seeds[k // group_size] + k % group_size)
                   for k in range(len(self._envs))]
        return self._stack(per_env)

    def _reset_copy(self, k: int, seed: int | None) -> dict[str, np.ndarray]:
        obs, _ = self._envs[k].reset(seed=seed)
        return self._complete(obs)

    def _stack(self, per_env: list[dict[str, np.ndarray]]) -> list[np.ndarray]:
        return [
            np.stack([np.asarray(obs[agent], dtype=np.float32).reshape(-1) for obs in per_env])
            for agent in self.agents
        ]

    def step(self, actions: list[np.ndarray]):
        n, m = len(self._envs), len(self.agents)
        rewards = np.zeros((n, m), dtype=np.float32)
        terminations = np.zeros((n, m), dtype=bool)
        truncations = np.zeros((n, m), dtype=bool)
        executed = None  # the actions, copied when an env reports an action it carried out (the tank mask)
        real_next_dicts, first_obs_of_reset, outcomes = [], {}, {}
        if self._final_frames:  # the last step's ended episodes; most steps end none
            self._final_frames.clear()
        for k, env in enumerate(self._envs):
            live = env.agents
            step_actions = {agent: actions[j][k] for j, agent in enumerate(self.agents) if agent in live}
            obs, rew, term, trunc, infos = env.step(step_actions)
            for j, agent in enumerate(self.agents):
                if "executed_action" in infos.get(agent, ()):
                    if executed is None:
                        executed = [a.copy() for a in actions]
                    executed[j][k] = infos[agent]["executed_action"]
                rewards[k, j] = rew.get(agent, 0.0)
                terminations[k, j] = term.get(agent, agent not in live)
                truncations[k, j] = trunc.get(agent, False)
            real_next_dicts.append(self._complete(obs))
            if not env.agents or np.all(terminations[k] | truncations[k]):
                outcomes[k] = next((info["outcome"] for info in infos.values() if "outcome" in info), None)
                if getattr(env, "render_mode", None) == "rgb_array":  # a video's last frame, not the next start
                    self._final_frames[k] = env.render()
                first_obs_of_reset[k] = self._reset_copy(k, None)
        real_next = self._stack(real_next_dicts)
        if not first_obs_of_reset:  # nothing ended: the next observations are the real ones
            return real_next, rewards, terminations, truncations, real_next, executed, outcomes
        observations = [obs.copy() for obs in real_next]
        for k, obs in first_obs_of_reset.items():
            for j, agent in enumerate(self.agents):
                observations[j][k] = np.asarray(obs[agent], dtype=np.float32).reshape(-1)
        return observations, rewards, terminations, truncations, real_next, executed, outcomes

    def _complete(self, obs: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Zero observations for agents missing from an observation dict."""
        return {
            agent: obs[agent] if agent in obs else np.zeros(size, dtype=np.float32)
            for agent, size in zip(self.agents, self.observation_sizes)
        }

    def render(self, index: int) -> Any:
        if index in self._final_frames:
            return self._final_frames[index]
        return self._envs[index].render()

    def close(self) -> None:
        for env in self._envs:
            env.close()


def _import(path: str, env_id: str) -> Any:
    """``package.module`` or ``package.module:attribute``, with an error naming the env id."""
    module_path, _, attribute = path.partition(":")
    try:
        module = importlib.import_module(module_path)
    except ImportError as error:
        raise ValueError(f"env {env_id!r} needs module {module_path!r}, which failed to import: {error}") from error
    if attribute:
        return getattr(module, attribute)
    if not hasattr(module, "parallel_env"):
        raise ValueError(f"env module {module_path!r} (env {env_id!r}) has no parallel_env()")
    return module


def make_env(
    env_id: str,
    num_envs: int = 1,
    *,
    reward_mode: str | None = None,
    mpe_backend: str = "batched",
    max_cycles: int | None = None,
    scenario: str | None = None,
    action_mask: bool | None = None,
    opponent: str | None = None,
    own_checkpoints: str | Sequence[str] | None = None,
    groups: int = 1,
    **env_kwargs: Any,
) -> VecEnv:
    """Make ``num_envs`` copies of the task ``env_id`` (not yet reset: call ``reset(seed)``).

    Args:
        env_id: a key of :data:`REGISTRY`, or a module path such as ``"mpe2.simple_push_v3"`` whose
            ``parallel_env(**env_kwargs)`` makes a PettingZoo ParallelEnv with 1-D Box actions.
        num_envs: copies stepped together (>= 1).
        reward_mode: "sum", "shared" or "individual" (see :data:`REWARD_MODES`); default per env id.
        mpe_backend: for ids with a batched backend, "batched" (numpy, all copies at once, tested
            equal to mpe2) or "mpe2" (mpe2's own PettingZoo env); other ids ignore it.
        max_cycles: episode length; ``None`` keeps the spec's (25 for the MPE tasks) or the env's own.
        scenario: a scenario workbook, for ids that take one (tank).
        action_mask: for ids with an action mask (tank), whether to apply it (the paper's mask); None: the
            spec's default (``EnvSpec.action_mask``); ids without one ignore it. Actions the mask changed come
            back in ``infos["executed_actions"]``.
        opponent: for ids with an opponent team (the tank battles), who drives it: ``bot:easy``, ``bot:hard``,
            ``pool:DIR`` (frozen checkpoints), or several separated by commas, taken by the copies in
            turn, or a curriculum of such stages (``"bot:easy bot:hard@60000"``,
            :mod:`cleanrl_marl.opponents`); ``None`` keeps the env's own (the task's bot, ``tank.tasks``).
        own_checkpoints: the folder that ``pool:self`` names (a training run's own checkpoints); with
            ``groups``, one per group.
        groups: the copies form this many equal groups, in order, each made as ``make_env`` would make
            ``num_envs / groups`` copies (which copy plays which opponent, its own ``pool:self``) and reset with
            a seed of its own (:meth:`VecEnv.reset`): the envs of a run training several seeds at once.
        env_kwargs: passed to the task's ``parallel_env`` (or to the batched task).
    """
    spec = env_spec(env_id)
    if num_envs < 1:
        raise ValueError(f"num_envs must be >= 1, got {num_envs}")
    if groups < 1 or num_envs % groups:
        raise ValueError(f"groups must divide num_envs ({num_envs}) into equal groups, got {groups}")
    group_size = num_envs // groups
    own_folders = [own_checkpoints] * groups if own_checkpoints is None or isinstance(own_checkpoints, str) \
        else list(own_checkpoints)
    if len(own_folders) != groups:
        raise ValueError(f"own_checkpoints: one folder per group ({groups}), got {len(own_folders)}")
    if max_cycles is not None and max_cycles < 1:
        raise ValueError(f"max_cycles must be >= 1, got {max_cycles}")
    if mpe_backend not in MPE_BACKENDS:
        raise ValueError(f"mpe_backend must be one of {MPE_BACKENDS}, got {mpe_backend!r}")
    if scenario is not None:
        if not spec.scenario_files:
            raise ValueError(f"env {env_id!r} takes no scenario workbook (--scenario is for the tank ids)")
        env_kwargs["scenario"] = scenario
    max_cycles = spec.episode_length(max_cycles)
    if spec.batched and mpe_backend == "batched":
        task_kwargs = {k: v for k, v in {**spec.kwargs, **env_kwargs}.items() if k != "continuous_actions"}
        backend: Backend = BatchedMPEBackend(spec.batched, num_envs, max_cycles, task_kwargs)
    else:
        module = _import(spec.module, env_id)
        kwargs = {**spec.kwargs, **env_kwargs}
        if max_cycles is not None:
            kwargs["max_cycles"] = max_cycles
        if spec.applies_action_mask(action_mask):
            kwargs["apply_action_mask"] = True
        env_fns = []
        for own_folder in own_folders:  # each group's copies as make_env makes a run's (its opponents, pool:self)
            makers = [lambda: module.parallel_env(**kwargs)]
            if opponent is not None:
                if not spec.opponents:
                    takers = ", ".join(name for name, other in REGISTRY.items() if other.opponents)
                    raise ValueError(f"env {env_id!r} has no opponent team to choose (--opponent is for {takers})")
                from cleanrl_marl.opponents import opponent_env_makers  # torch: only when asked

                makers = opponent_env_makers(opponent, group_size, module.parallel_env, env_id, kwargs, own_folder)
            env_fns += [makers[k % len(makers)] for k in range(group_size)]
        backend = PettingZooBackend(env_id, env_fns)
    return VecEnv(backend, num_envs, reward_mode or spec.reward_mode, groups)
