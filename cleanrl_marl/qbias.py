"""Q-value estimation bias (paper Sec. 5.1, Fig. 5): each checkpoint's critic estimate beside the true return.

    python cleanrl_marl/matd3.py --env simple_spread --checkpoint-interval 100000
    python -m cleanrl_marl.qbias runs/simple_spread__matd3__1__1700000000

For every ``checkpoints/step_<N>.cleanrl_model`` of a run (written by ``--checkpoint-interval``):

1. States: ``--states`` (200) copies of the run's env are reset and rolled out under the
   checkpoint's policy *with its exploration noise* (``exploration_noise``, Gaussian in [-1, 1]
   units, clamped), copy k for a uniformly random number of steps t_k in [0, episode length). That
   is the distribution of the states the replay buffer holds (an offline tool has no buffer).
2. At each sampled state s the noisy action a = clip(pi(o) + noise) is drawn, as the buffer stores
   it, and the critic's estimate Q_{i,1}(s, a) is computed for every agent i.
3. True value: the env's full state is snapshotted (``VecEnv.get_state``), restored into a
   batched env whose time limit lies beyond the horizon, and rolled out ``--horizon`` (100) steps,
   a first and then the deterministic policy, summing gamma^t times each agent's training reward.
   The critics bootstrap through the 25-step time limit, so they estimate an unlimited horizon;
   gamma^100 < 0.01 makes 100 steps enough.

The env is deterministic given its state and the actions, so the paper's "200 rounds" are 200
sampled (s, a) pairs, each rolled out once. Results go to TensorBoard at the checkpoint's step, in
the run's own folder (an event file of its own, ending in ``.qbias``, replaced on a rerun):
``qbias/estimate``, ``qbias/true_value``, ``qbias/bias`` (estimate - true value; means over the
agents and the states) and per agent ``qbias/estimate/<agent>``, .... docs/qbias.md has more.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol, Sequence

import numpy as np
import torch

from cleanrl_marl.envs import env_spec
from cleanrl_marl.checkpoints import Checkpoint, Policy, load_checkpoint, run_checkpoints, run_env_options
from cleanrl_marl.evaluation import make_eval_env

EVENT_SUFFIX = ".qbias"


class SnapshotEnv(Protocol):
    """What the true-value rollout needs of an env (a batched MPE ``VecEnv`` has it)."""

    def set_state(self, state: dict[str, np.ndarray]) -> None: ...

    def step(self, actions: list[np.ndarray]) -> tuple: ...


def discounted_return(rewards: np.ndarray, gamma: float) -> np.ndarray:
    """sum_t gamma^t * rewards[t] over the first axis: (T, ...) -> (...)."""
    discounts = gamma ** np.arange(len(rewards), dtype=np.float64)
    return np.tensordot(discounts, np.asarray(rewards, dtype=np.float64), axes=1)


def true_values(envs: SnapshotEnv, state: dict[str, np.ndarray], first_actions: list[np.ndarray], policy: Policy,
                horizon: int, gamma: float) -> np.ndarray:
    """The discounted return of each copy from ``state``: ``first_actions``, then ``policy``. (copies, agents).

    ``envs`` must not reach its time limit within ``horizon`` steps (no auto-reset may happen)."""
    if horizon < 1:
        raise ValueError(f"horizon must be >= 1, got {horizon}")
    envs.set_state(state)
    rewards, actions = [], first_actions
    for t in range(horizon):
        obs, reward, terminations, truncations, _ = envs.step(actions)
        if np.any(terminations | truncations):
            raise ValueError(f"the env ended an episode at rollout step {t + 1}: make it with a longer max_cycles")
        rewards.append(reward)
        actions = policy(obs)
    return discounted_return(np.stack(rewards), gamma)


def noisy_actions(checkpoint: Checkpoint, obs: list[np.ndarray], noise: float, generator: torch.Generator):
    """The policy's exploration actions, as the scripts take them: clip(pi(o) + N(0, noise^2), -1, 1)."""
    actions = []
    with torch.no_grad():
        for actor, o in zip(checkpoint.actors, obs):
            a = actor(torch.as_tensor(o, dtype=torch.float32))
            a = (a + torch.randn(a.shape, generator=generator) * noise).clamp(-1.0, 1.0)
            actions.append(a.numpy())
    return actions


@dataclass
class Sample:
    """Sampled (s, a): the env state of each copy, its per-agent observations and actions."""

    state: dict[str, np.ndarray]
    obs: list[np.ndarray]
    actions: list[np.ndarray]


def sample_states(checkpoint: Checkpoint, num_states: int, episode_length: int, seed: int) -> Sample:
    """Copy k rolled out t_k ~ U{0, ..., episode_length - 1} steps with exploration noise from a reset; the noisy
    action there. The states the replay buffer of the run holds at this point of training."""
    rng = np.random.default_rng(seed)
    generator = torch.Generator().manual_seed(seed)
    noise = float(checkpoint.args["exploration_noise"])
    envs = make_eval_env(checkpoint, num_states, mpe_backend="batched")
    stop_at = rng.integers(0, episode_length, size=num_states)
    obs = envs.reset(seed=seed)
    state = envs.get_state()
    sampled_obs = [o.copy() for o in obs]
    for t in range(int(stop_at.max())):
        obs, _, terminations, truncations, _ = envs.step(noisy_actions(checkpoint, obs, noise, generator))
        assert not np.any(terminations | truncations), "sampling stays within the first episode"
        now = stop_at == t + 1
        if now.any():
            current = envs.get_state()
            for name in state:
                state[name][now] = current[name][now]
            for j, o in enumerate(obs):
                sampled_obs[j][now] = o[now]
    envs.close()
    return Sample(state, sampled_obs, noisy_actions(checkpoint, sampled_obs, noise, generator))


@dataclass
class QBias:
    """One checkpoint's measurement, per agent, averaged over the sampled (s, a): estimate, true value."""

    agents: list[str]
    estimate: np.ndarray
    true_value: np.ndarray

    @property
    def bias(self) -> np.ndarray:
        return self.estimate - self.true_value

    def scalars(self) -> dict[str, float]:
        """The TensorBoard scalars: means over agents, and per agent."""
        out = {}
        for name, values in (("estimate", self.estimate), ("true_value", self.true_value), ("bias", self.bias)):
            out[f"qbias/{name}"] = float(values.mean())
            out.update({f"qbias/{name}/{agent}": float(v) for agent, v in zip(self.agents, values)})
        return out


def measure(checkpoint: Checkpoint, num_states: int = 200, horizon: int = 100, seed: int = 0) -> QBias:
    """The critic's Q_{i,1}(s, a) and the true discounted return from (s, a), per agent, for one checkpoint."""
    if num_states < 1:
        raise ValueError(f"num_states must be >= 1, got {num_states}")
    run_args = checkpoint.args
    spec = env_spec(checkpoint.env_id)
    if spec.batched is None:
        raise ValueError(f"env {run_args['env']!r}: the Q-bias tool needs env snapshots, which only the batched "
                         f"MPE backend has (simple_spread, simple_speaker_listener)")
    episode_length = int(spec.episode_length(run_env_options(run_args).get("max_cycles")))
    gamma = float(run_args["gamma"])
    sample = sample_states(checkpoint, num_states, episode_length, seed)
    with torch.no_grad():
        joint_obs = torch.as_tensor(np.concatenate(sample.obs, 1), dtype=torch.float32)
        joint_actions = torch.as_tensor(np.concatenate(sample.actions, 1), dtype=torch.float32)
        estimates = checkpoint.critic_1(joint_obs, joint_actions.expand(len(checkpoint.agents), -1, -1)).numpy()
    # a time limit beyond every rollout: the restored step counters are below episode_length
    rollout_envs = make_eval_env(checkpoint, num_states, mpe_backend="batched", max_cycles=episode_length + horizon)
    rollout_envs.reset(seed=seed)
    values = true_values(rollout_envs, sample.state, sample.actions, checkpoint.policy(), horizon, gamma)
    rollout_envs.close()
    return QBias(checkpoint.agents, estimates.mean(1), values.mean(0))


def run_folders(path: str | Path) -> list[Path]:
    """The run folders (holding ``checkpoints/``) at ``path``: a run folder itself, or a folder with
    ``runs/<run>/`` inside (the runner's scratch folder of one run), or a folder of run folders."""
    path = Path(path)
    if (path / "checkpoints").is_dir():
        return [path]
    found = sorted(p.parent for p in path.glob("*/checkpoints") if p.is_dir())
    found += sorted(p.parent for p in path.glob("runs/*/checkpoints") if p.is_dir())
    if not found:
        raise FileNotFoundError(f"no checkpoints/ folder in {path} (train with --checkpoint-interval N)")
    return found


def measure_run(run_dir: str | Path, num_states: int = 200, horizon: int = 100, seed: int = 0,
                log: Any = print) -> dict[int, QBias]:
    """Measure every checkpoint of a run and write the scalars into the run folder's own event file."""
    from torch.utils.tensorboard import SummaryWriter

    run_dir = Path(run_dir)
    checkpoints = run_checkpoints(run_dir)
    results = {}
    for step, path in checkpoints:
        results[step] = result = measure(load_checkpoint(path), num_states, horizon, seed)
        log(f"{run_dir.name} step {step:>9,}: estimate {result.estimate.mean():9.3f}  "
            f"true value {result.true_value.mean():9.3f}  bias {result.bias.mean():+8.3f}")
    for old in run_dir.glob(f"events.out.tfevents.*{EVENT_SUFFIX}"):  # a rerun replaces the earlier measurement
        old.unlink()
    writer = SummaryWriter(str(run_dir), filename_suffix=EVENT_SUFFIX)
    for step, result in results.items():
        for key, value in result.scalars().items():
            writer.add_scalar(key, value, step)
    writer.close()
    return results


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m cleanrl_marl.qbias", description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", help="run folders runs/<run> (or folders holding them, e.g. the runner's "
                                                "scratch folder of an experiment)")
    parser.add_argument("--states", type=int, default=200, help="sampled (s, a) pairs per checkpoint (the paper's 200)")
    parser.add_argument("--horizon", type=int, default=100, help="steps of each true-value rollout (the paper's 100)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the sampling (env resets, t_k, noise)")
    args = parser.parse_args(argv)
    try:
        folders = [folder for path in args.runs for folder in run_folders(path)]
        for folder in folders:
            measure_run(folder, args.states, args.horizon, args.seed)
    except (ValueError, FileNotFoundError) as error:
        raise SystemExit(f"error: {error}") from None


if __name__ == "__main__":
    main()
