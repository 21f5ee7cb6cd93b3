"""Env-steps/s of mpe2's parallel_env vs cleanrl_marl.batched_mpe, in one process.

    python benchmark/batched_mpe_speed.py            # both tasks, num_envs 1, 8, 32
    python benchmark/batched_mpe_speed.py --seconds 3

One env-step is one step of one copy (a batched step of num_envs copies counts
num_envs). Both sides draw random float32 actions every step and reset at the end
of each 25-step episode, as a training loop would. Ratios are against the mpe2
run measured in the same process, because these machines are noisy.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from mpe2 import simple_speaker_listener_v4, simple_spread_v4

from cleanrl_marl.batched_mpe import make_batched_mpe

MPE2_MODULES = {"simple_spread": simple_spread_v4, "simple_speaker_listener": simple_speaker_listener_v4}
NUM_ENVS = (1, 8, 32)


def mpe2_env_steps_per_second(task: str, seconds: float) -> float:
    """Env-steps/s of one mpe2 parallel env with random actions and resets."""
    env = MPE2_MODULES[task].parallel_env(continuous_actions=True, max_cycles=25)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    sizes = {agent: env.action_space(agent).shape[0] for agent in env.possible_agents}
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        actions = {agent: rng.uniform(0.0, 1.0, size).astype(np.float32) for agent, size in sizes.items()}
        _, _, _, truncations, _ = env.step(actions)
        steps += 1
        if any(truncations.values()):
            env.reset()
    return steps / (time.perf_counter() - start)


def batched_env_steps_per_second(task: str, num_envs: int, seconds: float) -> float:
    """Env-steps/s of the batched env with num_envs copies, random actions and resets."""
    env = make_batched_mpe(task, num_envs)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    batches, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        actions = [rng.uniform(0.0, 1.0, (num_envs, size)).astype(np.float32) for size in env.action_sizes]
        _, _, truncated = env.step(actions)
        batches += 1
        if truncated.any():
            env.reset_envs(truncated)
    return batches * num_envs / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=2.0, help="time spent on each measurement")
    args = parser.parse_args()
    print(f"{'task':<24} {'env':<16} {'env-steps/s':>12} {'vs mpe2':>8}")
    for task in MPE2_MODULES:
        reference = mpe2_env_steps_per_second(task, args.seconds)
        print(f"{task:<24} {'mpe2 parallel':<16} {reference:>12,.0f} {1.0:>7.1f}x")
        for num_envs in NUM_ENVS:
            speed = batched_env_steps_per_second(task, num_envs, args.seconds)
            print(f"{task:<24} {f'batched x{num_envs}':<16} {speed:>12,.0f} {speed / reference:>7.1f}x")


if __name__ == "__main__":
    main()
