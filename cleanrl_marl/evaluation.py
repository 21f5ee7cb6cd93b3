"""Load a checkpoint written by ``--save-model`` and evaluate its deterministic policy.

    python -m cleanrl_marl.evaluation runs/simple_spread__matd3__1__1700000000/matd3.cleanrl_model --episodes 20

A checkpoint is a ``torch.save`` dict with the keys ``algorithm`` (the script's name), ``args``
(the run's arguments), ``agents``, ``observation_sizes``, ``action_sizes``, ``actors`` (one
state dict per agent, in ``agents`` order) and the critics' state dicts (``qf1``, ``qf2`` or
``qf`` for MADDPG).
"""

from __future__ import annotations

import argparse
import importlib
from pathlib import Path
from typing import Callable

import numpy as np
import torch

from cleanrl_marl.envs import make_env

ALGORITHMS = ("maddpg", "matd3", "m2atd3", "mastd3")
REQUIRED_KEYS = ("algorithm", "args", "agents", "observation_sizes", "action_sizes", "actors")


def load_checkpoint(path: str | Path, device: str = "cpu") -> tuple[dict, list[torch.nn.Module]]:
    """Read a checkpoint and rebuild its actors (in eval mode) with the script's own ``Actor`` class."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no checkpoint at {path}")
    checkpoint = torch.load(path, map_location=device, weights_only=False)
    missing = [key for key in REQUIRED_KEYS if key not in checkpoint]
    if missing:
        raise ValueError(f"{path} is not a cleanrl-marl checkpoint: missing keys {missing}")
    if checkpoint["algorithm"] not in ALGORITHMS:
        raise ValueError(f"{path}: unknown algorithm {checkpoint['algorithm']!r}, expected one of {ALGORITHMS}")
    script = importlib.import_module(f"cleanrl_marl.{checkpoint['algorithm']}")
    hidden_dim = checkpoint["args"]["hidden_dim"]
    actors = []
    for obs_size, action_size, state in zip(
        checkpoint["observation_sizes"], checkpoint["action_sizes"], checkpoint["actors"]
    ):
        actor = script.Actor(obs_size, action_size, hidden_dim).to(device)
        actor.load_state_dict(state)
        actors.append(actor.eval())
    return checkpoint, actors


def policy_from_actors(actors: list[torch.nn.Module], action_lows, action_highs) -> Callable:
    """A callable mapping per-agent observation arrays (num_envs, obs_i) to env-scaled actions."""

    def policy(observations: list[np.ndarray]) -> list[np.ndarray]:
        with torch.no_grad():
            actions = [actor(torch.as_tensor(obs, dtype=torch.float32)).numpy() for actor, obs in zip(actors, observations)]
        return [low + (a + 1.0) * 0.5 * (high - low) for a, low, high in zip(actions, action_lows, action_highs)]

    return policy


def evaluate_checkpoint(
    path: str | Path, eval_episodes: int = 10, seed: int = 0, env_id: str | None = None
) -> list[float]:
    """Run the checkpoint's deterministic policy for ``eval_episodes`` episodes; returns the team returns."""
    if eval_episodes <= 0:
        raise ValueError(f"eval_episodes must be positive, got {eval_episodes}")
    checkpoint, actors = load_checkpoint(path)
    run_args = checkpoint["args"]
    envs = make_env(
        env_id or run_args["env"],
        num_envs=eval_episodes,
        seed=seed,
        reward_mode=run_args.get("reward_mode"),
        mpe_backend=run_args.get("mpe_backend", "batched"),
        max_cycles=run_args.get("max_cycles"),
    )
    if envs.agents != list(checkpoint["agents"]):
        raise ValueError(f"checkpoint agents {checkpoint['agents']} do not match the env's agents {envs.agents}")
    policy = policy_from_actors(actors, envs.action_lows, envs.action_highs)
    returns: list[float] = []
    obs = envs.reset(seed=seed)
    while len(returns) < eval_episodes:
        obs, _, _, _, infos = envs.step(policy(obs))
        if "episodes" in infos:
            returns.extend(infos["episodes"].team_return.tolist())
    envs.close()
    return returns[:eval_episodes]


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoint", help="path of a .cleanrl_model file written by --save-model")
    parser.add_argument("--episodes", type=int, default=10, help="number of evaluation episodes")
    parser.add_argument("--seed", type=int, default=0, help="seed of the evaluation envs")
    args = parser.parse_args(argv)
    returns = evaluate_checkpoint(args.checkpoint, args.episodes, args.seed)
    print(f"{len(returns)} episodes: mean team return {np.mean(returns):.2f} +- {np.std(returns):.2f} (std)")


if __name__ == "__main__":
    main()
